// The server's style-bank cache: content-addressed styles, built once,
// shared read-only by every stream, bounded in memory (LRU by bytes) and
// optionally persisted in a directory so that a restart or another replica
// sharing the directory can rebuild them.
#ifndef GESTYLE_SERVER_STYLE_REGISTRY_H_
#define GESTYLE_SERVER_STYLE_REGISTRY_H_

#include <cstdint>
#include <list>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "gestyle/model/model.h"
#include "gestyle/stylize/style.h"

namespace gestyle::server {

struct StyleRecord {
  std::string id;
  std::string name;
  int frames = 0;
  double fps = 0;
  int tokens = 0;
  uint64_t bank_bytes = 0;
};

struct RegistryStats {
  uint64_t hits = 0;
  uint64_t misses = 0;  // rebuilt from --bank-dir, or not found
  uint64_t evictions = 0;
  uint64_t bytes = 0;
  uint64_t styles = 0;
};

class StyleRegistry {
 public:
  struct Options {
    std::string bank_dir;               // empty: no persistence
    uint64_t max_bytes = 256ull << 20;  // banks held in memory
    uint64_t max_clip_bytes = 64ull << 20;
  };

  StyleRegistry(std::shared_ptr<const model::Model> model, Options options);

  struct Registered {
    StyleRecord record;
    bool newly_created = false;
  };
  // Parses and builds the style (outside the lock); idempotent: the id is a
  // hash of the model id and the clip bytes. InvalidArgument for a bad clip
  // (message names the line), ResourceExhausted for an oversized one.
  absl::StatusOr<Registered> Register(const std::string& name,
                                      const std::string& bvh_text);

  // Registers every *.bvh in `dir` (name = file stem); errors name the file.
  absl::Status RegisterDirectory(const std::string& dir);

  // Rebuilds every style persisted in the bank directory (a restart, or a
  // directory shared by replicas). A corrupt clip, or one registered under
  // another model, is skipped and reported in `skipped` ("path: reason").
  // Returns the number loaded.
  int LoadBankDirectory(std::vector<std::string>* skipped);

  // The built style; rebuilt from the bank directory after eviction or a
  // restart. NotFound naming the id when this server has never seen it.
  absl::StatusOr<std::shared_ptr<const stylize::Style>> Get(
      const std::string& id);
  absl::StatusOr<StyleRecord> Describe(const std::string& id);
  std::vector<StyleRecord> List();
  // Removes the style from memory and the bank directory.
  bool Delete(const std::string& id);

  RegistryStats stats();
  uint64_t max_clip_bytes() const { return options_.max_clip_bytes; }

 private:
  struct Entry {
    StyleRecord record;
    std::shared_ptr<const stylize::Style> style;  // null when evicted
    std::list<std::string>::iterator lru;         // valid when style != null
  };

  absl::StatusOr<std::shared_ptr<const stylize::Style>> Build(
      const std::string& bvh_text, const std::string& source,
      StyleRecord* record) const;
  std::string ClipPath(const std::string& id) const;
  std::string NamePath(const std::string& id) const;
  void Persist(const StyleRecord& record, const std::string& bvh_text);
  absl::StatusOr<StyleRecord> LoadPersisted(const std::string& id,
                                            std::string* bvh_text) const;
  void Insert(StyleRecord record, std::shared_ptr<const stylize::Style> style)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void EvictOverBudget(const std::string& keep)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::shared_ptr<const model::Model> model_;
  const Options options_;

  absl::Mutex mu_;
  absl::flat_hash_map<std::string, Entry> entries_ ABSL_GUARDED_BY(mu_);
  std::list<std::string> lru_ ABSL_GUARDED_BY(mu_);  // front = most recent
  RegistryStats stats_ ABSL_GUARDED_BY(mu_);
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_STYLE_REGISTRY_H_
