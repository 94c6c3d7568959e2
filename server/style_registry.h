// The server's style-bank cache: content-addressed styles (one clip, or a
// style library of several), built once, shared read-only by every stream,
// bounded in memory (LRU by bytes) and optionally persisted in a directory
// so that a restart or another replica sharing the directory can rebuild
// them; every rebuild is verified against the style's id.
#ifndef GESTYLE_SERVER_STYLE_REGISTRY_H_
#define GESTYLE_SERVER_STYLE_REGISTRY_H_

#include <cstdint>
#include <list>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/types/span.h"
#include "gestyle/model/model.h"
#include "gestyle/stylize/style.h"

namespace gestyle::server {

struct StyleRecord {
  std::string id;
  std::string name;
  int frames = 0;  // stylize::Style::frames: summed over the clips
  double fps = 0;  // the clips' rate when they share one, else 0
  double duration_seconds = 0;
  int clips = 0;
  int tokens = 0;
  // The cached bank and the clip text kept with it (for composition).
  uint64_t bank_bytes = 0;
  std::vector<std::string> clip_digests;  // sorted, unique (style_id.h)
};

// One clip handed to Register: its BVH text, and what to call it in error
// messages (a path, "clip 2", a request field; empty: a default).
struct ClipView {
  absl::string_view text;
  absl::string_view source;
};

// Longest style name, in bytes.
inline constexpr size_t kMaxStyleNameBytes = 256;

// OK for a name of at most kMaxStyleNameBytes bytes of valid UTF-8 (names
// go on the wire as proto strings) that is not a style id (IsStyleId: names
// and ids share every field that names a style, so none may pass for the
// other); else InvalidArgument naming `field`.
absl::Status CheckStyleName(absl::string_view name, absl::string_view field);

struct RegistryStats {
  uint64_t hits = 0;
  uint64_t misses = 0;  // rebuilt from --bank-dir, or not found
  uint64_t evictions = 0;
  uint64_t disk_evictions = 0;  // styles deleted for bank_dir_max_bytes
  uint64_t bytes = 0;
  uint64_t styles = 0;
};

class StyleRegistry {
 public:
  struct Options {
    std::string bank_dir;               // empty: no persistence
    uint64_t max_bytes = 256ull << 20;  // banks held in memory
    uint64_t max_clip_bytes = 64ull << 20;
    // Quota for bank_dir: the bytes of the manifests and clips this server
    // knows of (those loaded at start, written or rebuilt since); 0 for
    // none. Over it, whole styles are deleted, least recently used
    // (registered or fetched with Get) first, never the one just stored; a
    // clip goes only with the last known style using it. An evicted style
    // is gone as after Delete (open streams keep their copy). Styles from
    // RegisterDirectory (the operator's --styles-dir) are never evicted.
    uint64_t bank_dir_max_bytes = 0;
    // Servers that share bank_dir on purpose (replicas on one ReadWriteMany
    // volume, deploy/README.md) say so: they take its lock shared
    // (LockBankDirectory), so that they exclude, and are excluded by, a
    // server that takes it alone.
    bool bank_dir_shared = false;
  };

  StyleRegistry(std::shared_ptr<const model::Model> model, Options options);
  ~StyleRegistry();
  StyleRegistry(const StyleRegistry&) = delete;
  StyleRegistry& operator=(const StyleRegistry&) = delete;

  // Takes the bank directory's lock (flock on its kLockFile, which then
  // names this process): exclusive, or shared with Options::bank_dir_shared,
  // held until the registry is destroyed (or the process ends, however it
  // ends). Two servers writing one bank directory unawares both accepted
  // one name for different styles, and one lost it at restart (issue 29
  // item 8). FailedPrecondition naming the directory and the holder's pid
  // when another server holds it in a way that excludes this one;
  // Unavailable when the lock file cannot be opened or locked; OK without a
  // bank directory.
  absl::Status LockBankDirectory();
  static constexpr char kLockFile[] = ".lock";

  struct Registered {
    StyleRecord record;
    bool newly_created = false;
    // Registered already, under `previous_name`, and renamed by this call.
    bool renamed = false;
    std::string previous_name;
  };
  // Parses and builds a style library of `clips` plus the clips of the
  // registered styles `compose_style_ids` (outside the lock). The clips are
  // a set (a clip given twice counts once) and the id is StyleIdOf the model
  // id and their digests, so registration is idempotent whatever the order.
  // Names are unique on the server: a non-empty `name` another style holds
  // is AlreadyExists naming that style's id; when the style exists under
  // another name, it is renamed to `name` (in memory and in its manifest);
  // an empty name keeps the style's name. `compose_style_ids` may hold
  // names (Resolve).
  // Errors: InvalidArgument for a bad clip (naming its source and line), a
  // bad name or id, no clips, or more than stylize::kMaxStyleClips;
  // ResourceExhausted when the clips exceed max_clip_bytes in all; NotFound
  // naming a composed id or name that is not registered.
  // With `name_is_default` the name applies only to a new style, and only
  // when it is free (RegisterStyleRequest.Header.name_is_default). A style of
  // RegisterDirectory keeps its name: another one is FailedPrecondition.
  // With a bank directory and kRequired, a style (or a rename) that cannot
  // be stored there is not registered (not renamed): ResourceExhausted when
  // the disk is full, else Unavailable, with the system's reason (the path
  // goes to the log); with kBestEffort it is kept in memory and the failure
  // only logged (bank_write_failed).
  // Without `may_rename` (a caller whose token is not admin), a name that
  // would rename the registered style is PermissionDenied; naming a style
  // that has no name is not a rename.
  enum class Persistence { kRequired, kBestEffort };
  absl::StatusOr<Registered> Register(
      const std::string& name, absl::Span<const ClipView> clips,
      absl::Span<const std::string> compose_style_ids = {},
      bool name_is_default = false,
      Persistence persistence = Persistence::kRequired, bool may_rename = true);
  // One clip, named `name` (or "<request>") in errors.
  absl::StatusOr<Registered> Register(const std::string& name,
                                      const std::string& bvh_text);

  // Registers every *.bvh directly in `dir` as a one-clip style named by
  // its stem, and every subfolder (but hidden ones) as one style library,
  // named by the folder, of all the *.bvh directly in it. Errors name the
  // file (or the folder, for one without clips). A style of the directory
  // whose name a style from the bank directory holds takes the name (the
  // other style keeps its id, without a name; logged).
  absl::Status RegisterDirectory(const std::string& dir);

  // Rebuilds every style persisted in the bank directory (a restart, or a
  // directory shared by replicas), verifying each against its id. A corrupt
  // or foreign file, or a style registered under another model, is skipped
  // and reported in `skipped` ("path: reason", for the server's log).
  // Returns the number loaded. Names come back with their styles; where two
  // manifests give one name (written by replicas sharing the directory),
  // the first by id keeps it and the other loads without one (reported in
  // `skipped`).
  int LoadBankDirectory(std::vector<std::string>* skipped);

  // The id of the style `id_or_name` names: a well-formed id as it is
  // (whether registered or not: Get tells), else the style of that name.
  // InvalidArgument naming `field` for an empty value or one that is
  // neither an id nor a valid name; NotFound naming `field` when no style
  // has the name.
  absl::StatusOr<std::string> Resolve(absl::string_view id_or_name,
                                      absl::string_view field);

  // The built style; rebuilt (and verified against its id) from the bank
  // directory after eviction or a restart. NotFound naming the id when this
  // server has never seen it; InvalidArgument for a malformed id (Describe
  // too); DataLoss when the stored style does not match its id (the
  // details, with paths, go to the server's log, never to the caller).
  absl::StatusOr<std::shared_ptr<const stylize::Style>> Get(
      const std::string& id);
  // The style `id` built with `model`, another model this server serves
  // (the real-time one, issue 32): the registry's own model's is Get(id);
  // another's is built from the style's clips on first use and kept,
  // kOtherModelStyles styles per server, least recently used out (a style
  // deleted since is NotFound, as for Get). Errors as Get's.
  absl::StatusOr<std::shared_ptr<const stylize::Style>> GetFor(
      const std::string& id, const model::Model& model);
  static constexpr size_t kOtherModelStyles = 256;
  absl::StatusOr<StyleRecord> Describe(const std::string& id);
  std::vector<StyleRecord> List();
  // Where a page of List ends: the last style returned.
  struct ListCursor {
    std::string name;
    std::string id;
  };
  // At most `limit` (> 0) styles in List's (name, id) order, after `after`
  // when given; *more says whether any follow the page.
  std::vector<StyleRecord> ListPage(const std::optional<ListCursor>& after,
                                    size_t limit, bool* more);
  // Removes the style from memory and the bank directory (its manifest, and
  // the clips no other stored style uses); false when it was not registered.
  // InvalidArgument for anything but a well-formed id (style_id.h), before any
  // file is touched; FailedPrecondition for a style of RegisterDirectory (the
  // operator's --styles-dir is read-only to clients).
  absl::StatusOr<bool> Delete(const std::string& id);

  RegistryStats stats();
  // The bytes the bank-directory quota counts now.
  uint64_t bank_dir_bytes();
  uint64_t max_clip_bytes() const { return options_.max_clip_bytes; }

 private:
  using ClipText = std::shared_ptr<const std::string>;
  // A style's clips, in record.clip_digests order.
  using ClipTexts = std::vector<ClipText>;

  struct Entry {
    StyleRecord record;
    std::shared_ptr<const stylize::Style> style;  // null when evicted
    ClipTexts clips;                              // empty when evicted
    std::list<std::string>::iterator lru;         // valid when style != null
  };

  struct Candidate;  // a clip on its way into a style (style_registry.cc)
  struct Stored {    // a style read back from the bank directory
    StyleRecord record;
    ClipTexts clips;
    uint64_t manifest_bytes = 0;
  };
  // The bank directory as the quota counts it.
  struct StoredFiles {
    uint64_t manifest_bytes = 0;
    std::vector<std::string> clip_digests;
    std::list<std::string>::iterator lru;  // in disk_lru_
  };
  struct StoredClip {
    uint64_t bytes = 0;
    int styles = 0;  // known stored styles using it
  };

  // Parses `candidates` and builds their style into `record` (every field
  // but id and name), with the registry's model or another served one
  // (GetFor).
  absl::StatusOr<std::shared_ptr<const stylize::Style>> Build(
      const std::vector<Candidate>& candidates, StyleRecord* record) const {
    return Build(*model_, candidates, record);
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> Build(
      const model::Model& model, const std::vector<Candidate>& candidates,
      StyleRecord* record) const;
  // Register's clips: `clips` and those of the styles `compose_style_ids`,
  // each once (the style is the set of its clips, as its id is), sorted by
  // digest; refused over the size and clip limits.
  absl::StatusOr<std::vector<Candidate>> CandidatesOf(
      const std::string& name, absl::Span<const ClipView> clips,
      absl::Span<const std::string> compose_style_ids);
  // Register's end for a style `id` not in memory, `name` reserved for it
  // (released on failure): built from `candidates` (their texts moved out),
  // stored as `persistence` asks, and inserted.
  absl::StatusOr<Registered> BuildAndInsert(const std::string& id,
                                            const std::string& name,
                                            const std::string& previous_name,
                                            std::vector<Candidate>* candidates,
                                            Persistence persistence);
  // The clips of a registered style: from memory, else the bank directory.
  absl::StatusOr<ClipTexts> ClipsOf(const std::string& id,
                                    const std::string& field);
  std::string ManifestPath(const std::string& id) const;
  std::string ClipPath(const std::string& digest) const;
  // Writes the style's clips and manifest; on failure (logged) removes the
  // clips it added and returns WriteFileAtomically's error.
  absl::Status Persist(const StyleRecord& record, const ClipTexts& clips);
  // Removes `id`'s manifest, and its clips no other stored style uses
  // (scanning every manifest, so replicas sharing the directory keep
  // theirs); whether the manifest existed.
  bool RemoveFiles(const std::string& id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(files_mu_);
  // Quota accounting: a stored style known (again), used, or gone.
  void TrackStored(const std::string& id, uint64_t manifest_bytes,
                   const StyleRecord& record, const ClipTexts& clips);
  void TouchStored(const std::string& id);
  void UntrackStored(const std::string& id);
  // Deletes least recently used styles but `keep` until the directory is
  // within bank_dir_max_bytes.
  void EnforceQuota(const std::string& keep)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(files_mu_);
  // Reads `id`'s manifest and clips and checks them against the id.
  // NotFound when there is no manifest; other errors name paths and are
  // for the server's log only.
  absl::StatusOr<Stored> ReadStored(const std::string& id) const;
  // ReadStored and Build with errors fit for a client (paths logged).
  absl::StatusOr<std::shared_ptr<const stylize::Style>> Rebuild(
      const std::string& id, StyleRecord* record, ClipTexts* clips);
  // Drops `id` from memory (open streams keep their copy); whether it was
  // there.
  bool Forget(const std::string& id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Insert(StyleRecord record, std::shared_ptr<const stylize::Style> style,
              ClipTexts clips) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void EvictOverBudget(const std::string& keep)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Points names_ at `id` for `record->name` (dropping the entry's old name
  // `old_name`); clears record->name when another style holds it.
  void IndexName(const std::string& old_name, StyleRecord* record)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Drops `name` from names_ if it names `id`.
  void UnindexName(const std::string& name, const std::string& id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Rewrites `id`'s manifest with the name it has in memory now (after a
  // rename), if the manifest is there; a write's error is logged and
  // returned.
  absl::Status PersistName(const std::string& id);

  const std::shared_ptr<const model::Model> model_;
  const Options options_;
  int lock_fd_ = -1;  // the bank directory's lock file, once locked

  // Serializes this process's writes and deletions in the bank directory
  // (a clip file may be shared by several styles); held without mu_.
  absl::Mutex files_mu_;

  // The quota's view of the bank directory (short sections; taken after
  // files_mu_, never together with mu_).
  absl::Mutex disk_mu_;
  absl::flat_hash_map<std::string, StoredFiles> stored_
      ABSL_GUARDED_BY(disk_mu_);
  absl::flat_hash_map<std::string, StoredClip> stored_clips_
      ABSL_GUARDED_BY(disk_mu_);
  std::list<std::string> disk_lru_ ABSL_GUARDED_BY(disk_mu_);  // front: newest
  uint64_t disk_bytes_ ABSL_GUARDED_BY(disk_mu_) = 0;
  // Registered by RegisterDirectory: kept whatever the quota.
  absl::flat_hash_set<std::string> pinned_ ABSL_GUARDED_BY(disk_mu_);

  absl::Mutex mu_;
  absl::flat_hash_map<std::string, Entry> entries_ ABSL_GUARDED_BY(mu_);
  // Name -> id for every named entry, and for a name being registered
  // (reserved while its style builds, so two registrations cannot take it).
  absl::flat_hash_map<std::string, std::string> names_ ABSL_GUARDED_BY(mu_);
  std::list<std::string> lru_ ABSL_GUARDED_BY(mu_);  // front = most recent
  RegistryStats stats_ ABSL_GUARDED_BY(mu_);

  // GetFor's styles of other models, keyed by model id + style id (taken
  // without mu_).
  struct OtherStyle {
    std::shared_ptr<const stylize::Style> style;
    std::list<std::string>::iterator lru;
  };
  absl::Mutex other_mu_;
  absl::flat_hash_map<std::string, OtherStyle> other_
      ABSL_GUARDED_BY(other_mu_);
  std::list<std::string> other_lru_
      ABSL_GUARDED_BY(other_mu_);  // front: newest
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_STYLE_REGISTRY_H_
