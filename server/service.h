// The gRPC adapter: converts between the wire and core types, owns the
// reactors; no model maths here.
#ifndef GESTYLE_SERVER_SERVICE_H_
#define GESTYLE_SERVER_SERVICE_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_set.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "auth.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/skeleton.h"
#include "gestyle/stylize/style.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "grpcpp/support/server_interceptor.h"
#include "metrics.h"
#include "status.h"
#include "style_registry.h"
#include "worker_pool.h"

namespace gestyle::server {

// A model the server serves beside its default one (issue 32: the
// real-time model), under the name StreamConfig.model chooses it by.
struct NamedModel {
  std::string name;
  std::shared_ptr<const model::Model> model;
};

struct ServiceOptions {
  int max_streams = 4096;
  absl::Duration idle_timeout = absl::Seconds(60);
  int max_frames_per_block = 4096;
  // Output a stream may have waiting to be written before the server stops
  // reading its input (backpressure); see StylizeReactor.
  int64_t max_unsent_bytes = 1 << 20;
  int workers = 2;
  // Pose blocks of at most this many frames are processed on the gRPC
  // thread that read them instead of a worker (0: every block on a worker).
  int inline_max_frames = 16;
  // Whole-clip work (StylizeClip): its own threads, at most this many
  // calls waiting for one (more are RESOURCE_EXHAUSTED), run at nice
  // clip_nice so the streams keep their CPU.
  int clip_workers = 1;
  int clip_queue = 4;
  int clip_nice = 10;
  // Most a stream may hold at once: the pose block it is working on, that
  // block's output, and output waiting to be written. A block whose bytes
  // and output alone pass it is refused (RESOURCE_EXHAUSTED); the unsent
  // output is held under max_unsent_bytes by pausing the reads. So a stream
  // holds at most about max_unsent_bytes + max_stream_bytes, whatever its
  // skeleton (issue 29 item 3: 1022-joint x 900-frame blocks from clients
  // that never read took 20 MB per stream).
  int64_t max_stream_bytes = 4 << 20;
  // Stream set-up (parsing a skeleton_bvh, building or rebuilding a style's
  // bank) runs on threads of its own, so a large config delays no running
  // stream's frames.
  int setup_workers = 1;
  // Style registration (RegisterStyle's parse and build, GetStyle's
  // rebuild): its own threads, at most register_queue calls waiting (more
  // are RESOURCE_EXHAUSTED), at nice register_nice, as StylizeClip's.
  int register_workers = 1;
  int register_queue = 8;
  int register_nice = 10;
  // RegisterStyle uploads: at most max_uploads open at once, holding at most
  // max_upload_bytes of clip text between them (both RESOURCE_EXHAUSTED
  // beyond), and each cancelled (DEADLINE_EXCEEDED) when it has not
  // half-closed within upload_timeout or has sent nothing for idle_timeout.
  // A cancelled upload is never registered, and its bytes are freed.
  int max_uploads = 16;
  int64_t max_upload_bytes = 256ll << 20;
  absl::Duration upload_timeout = absl::Seconds(120);
  // ListStyles: styles per page when the request gives no page_size, and
  // the most it may ask for.
  int list_page_size = 100;
  int max_list_page_size = 1000;
  // When non-empty, every RPC but health must carry the metadata
  // "authorization: Bearer <token>" with one of these tokens
  // (UNAUTHENTICATED otherwise), and what it may do is the token's scope.
  std::vector<AuthToken> auth_tokens;
  // Streams echo their poses without model work (measures the transport
  // ceiling beside a real run; see gestyle-client load): the same reactor,
  // worker hand-off, coalescing and, at the model rate, message sizes as a
  // real stream, and a stated latency of one token stride less a frame.
  bool echo = false;
  // Models served beside the default one ("default"); names unique, not
  // "default" or empty. Styles serve every model (StyleRegistry::GetFor).
  std::vector<NamedModel> other_models;
  // Echo only: CPU microseconds spent per echoed frame, in the batch's
  // place of the model work (a busy loop on the thread that would run the
  // model), so that the echo ceiling can be read for a model of any cost.
  double echo_work_us = 0;
  // Tests only: a pause between a stream deciding to read its next message
  // and starting the read. It widens the window in which a cancellation
  // once finished the call and freed the reactor before the read started
  // (StylizeReactor::StartReadGuarded), so that a test can hit it at will.
  absl::Duration read_start_delay_for_testing = absl::ZeroDuration();
  // Tests only: run by the reaper on its own thread just before it cancels
  // a call it expired (see ExpiredCall).
  std::function<void()> before_reaper_cancels_for_testing;
};

// A call the service's reaper cancels once it has released its lock, and
// the status it cancels it with. Ending a call runs gRPC's pending work on
// the calling thread, which can include a new call's handler (a call that
// arrived meanwhile on the same connection: gRPC runs its handler inline),
// and the handlers of Stylize and RegisterStyle take the reaper's lock
// (Track, OpenUpload): under that lock it would wait for itself. The
// reference keeps the call valid whatever has become of its reactor
// (grpc_call_unref when done).
struct ExpiredCall {
  grpc_call* call;
  grpc_status_code code;
  std::string why;
};

// Counters a metrics exporter or test can read.
struct ServiceCounters {
  std::atomic<int64_t> active_streams{0};
  std::atomic<int64_t> streams_total{0};
  std::atomic<int64_t> frames_in{0};
  std::atomic<int64_t> frames_out{0};
  // StylizeClip calls accepted and not yet answered (running or queued),
  // and of those the ones a --clip-workers thread has taken.
  std::atomic<int64_t> clips_in_progress{0};
  std::atomic<int64_t> clips_running{0};
  // RegisterStyle calls open (not yet answered) and the clip bytes they
  // hold (ServiceOptions::max_uploads, max_upload_bytes).
  std::atomic<int64_t> uploads_open{0};
  std::atomic<int64_t> upload_bytes{0};
  std::atomic<int64_t> errors[17] = {};  // by grpc::StatusCode
  // Streams started, by model (GestyleServiceImpl::models() order).
  static constexpr int kMaxModels = 8;
  std::atomic<int64_t> streams_by_model[kMaxModels] = {};
  // grpc_server_handled_total: every GestyleService call's final status, by
  // method (kHandledMethods order) and grpc::StatusCode; counted by
  // HandledInterceptorFactory, Stylize by its reactor's OnDone.
  std::atomic<int64_t> handled[7][17] = {};
  LatencyHistogram frame_latency;
  // Per output frame: its input's arrival -> its output's write done.
  ResidenceHistogram frame_residence;
  // Where a stream's time goes (gestyle_stream_stage_seconds): per input
  // block, its wait for a worker and its task (the config's apart); per output
  // message, its wait for the stream's previous write and its own write; per
  // output frame, from the read of the block that completed it to its write
  // done.
  LatencyHistogram stage_queued;
  LatencyHistogram stage_configure;
  LatencyHistogram stage_model;
  LatencyHistogram stage_write_wait;
  LatencyHistogram stage_write;
  LatencyHistogram stage_total;
  DepthHistogram worker_queue;      // tasks ahead of each new stream task
  DepthHistogram writes_in_flight;  // seen by each write as it starts
  std::atomic<int64_t> writes_in_flight_now{0};
};

class StylizeReactor;
class RegisterStyleReactor;

class GestyleServiceImpl final
    : public gestyle::v1::GestyleService::CallbackService {
 public:
  GestyleServiceImpl(std::shared_ptr<const model::Model> model,
                     motion::Skeleton default_skeleton, StyleRegistry* registry,
                     ServiceOptions options);
  ~GestyleServiceImpl() override;

  grpc::ServerReadReactor<v1::RegisterStyleRequest>* RegisterStyle(
      grpc::CallbackServerContext* context, v1::StyleInfo* response) override;
  grpc::ServerUnaryReactor* ListStyles(
      grpc::CallbackServerContext* context,
      const v1::ListStylesRequest* request,
      v1::ListStylesResponse* response) override;
  grpc::ServerUnaryReactor* GetStyle(grpc::CallbackServerContext* context,
                                     const v1::GetStyleRequest* request,
                                     v1::StyleInfo* response) override;
  grpc::ServerUnaryReactor* DeleteStyle(
      grpc::CallbackServerContext* context,
      const v1::DeleteStyleRequest* request,
      v1::DeleteStyleResponse* response) override;
  grpc::ServerBidiReactor<v1::StylizeRequest, v1::StylizeResponse>* Stylize(
      grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* StylizeClip(
      grpc::CallbackServerContext* context,
      const v1::StylizeClipRequest* request,
      v1::StylizeClipResponse* response) override;
  grpc::ServerUnaryReactor* GetModelInfo(grpc::CallbackServerContext* context,
                                         const v1::GetModelInfoRequest* request,
                                         v1::ModelInfo* response) override;

  const ServiceCounters& counters() const { return counters_; }
  StyleRegistry& registry() { return *registry_; }

  // Shared with the reactors.
  const std::shared_ptr<const model::Model>& model() const { return model_; }
  // Every model served, the default first ("default", then
  // ServiceOptions::other_models).
  const std::vector<NamedModel>& models() const { return models_; }
  // The model `name` chooses (StreamConfig.model, StylizeClipRequest.model,
  // GetModelInfoRequest.model): "" or "default" the default one, else a
  // served model's name or id; InvalidArgument naming `field` and the
  // served names otherwise.
  absl::StatusOr<const NamedModel*> ModelNamed(absl::string_view name,
                                               absl::string_view field) const;
  const motion::Skeleton& default_skeleton() const { return default_skeleton_; }
  const ServiceOptions& options() const { return options_; }
  WorkerPool& pool() { return pool_; }
  ServiceCounters& mutable_counters() { return counters_; }
  void CountError(grpc::StatusCode code);
  // A unary call's error: counted (CountError), then the call finished
  // with it.
  void FinishRefused(grpc::ServerUnaryReactor* reactor,
                     const grpc::Status& status);
  // OK, or UNAUTHENTICATED when a token is required and not presented.
  grpc::Status Authorize(const grpc::CallbackServerContext* context);
  // The scope of the token the call presented: admin when the server
  // requires none; read for a call without a valid one (Authorize refuses
  // it anyway).
  TokenScope ScopeOf(const grpc::CallbackServerContext* context) const;
  // The presented token's id in audit lines ("sha256:" and 12 hex digits of
  // its hash), "" when the server requires no token.
  std::string TokenId(const grpc::CallbackServerContext* context) const;
  // For unary RPCs: a reactor already finished with UNAUTHENTICATED, or
  // null when the call may proceed.
  grpc::ServerUnaryReactor* RejectUnauthorized(
      grpc::CallbackServerContext* context);
  int64_t NextStreamId() { return ++next_stream_id_; }
  // Refuses new streams (UNAVAILABLE) from now on; open ones continue.
  void BeginDrain() { draining_ = true; }
  // The drain's deadline has passed: the streams still open are about to be
  // cut (their clients see UNAVAILABLE), and their log lines say so.
  void DrainDeadlinePassed() { drain_deadline_passed_ = true; }
  bool drain_deadline_passed() const { return drain_deadline_passed_; }
  void Track(StylizeReactor* reactor);
  void Untrack(StylizeReactor* reactor);
  // RegisterStyle uploads: counted in (false, and nothing counted, when
  // max_uploads are open) and out; tracked for the reaper's deadlines.
  bool OpenUpload(RegisterStyleReactor* reactor);
  void CloseUpload(RegisterStyleReactor* reactor);
  // Counts `bytes` more clip text held by uploads; false (nothing counted)
  // when that would pass max_upload_bytes.
  bool ReserveUploadBytes(int64_t bytes);
  void ReleaseUploadBytes(int64_t bytes);
  WorkerPool& setup_pool() { return setup_pool_; }
  WorkerPool& register_pool() { return register_pool_; }
  // Tests only: whether the lock the reaper and the handlers share
  // (Track, OpenUpload) can be taken now, tried a few times over ~10 ms so
  // that another thread's short hold does not count; false when the
  // calling thread holds it.
  bool ReaperLockFreeForTesting();

 private:
  void ReapIdleStreams();

  const std::shared_ptr<const model::Model> model_;
  std::vector<NamedModel> models_;
  const motion::Skeleton default_skeleton_;
  StyleRegistry* const registry_;
  const ServiceOptions options_;
  ServiceCounters counters_;
  std::atomic<int64_t> next_stream_id_{0};
  std::atomic<bool> draining_{false};
  std::atomic<bool> drain_deadline_passed_{false};

  absl::Mutex streams_mu_;
  absl::flat_hash_set<StylizeReactor*> streams_ ABSL_GUARDED_BY(streams_mu_);
  absl::flat_hash_set<RegisterStyleReactor*> uploads_
      ABSL_GUARDED_BY(streams_mu_);
  bool stopping_ ABSL_GUARDED_BY(streams_mu_) = false;
  std::thread reaper_;
  // Last members: destroyed (drained and joined) first.
  WorkerPool pool_;
  WorkerPool clip_pool_;
  WorkerPool setup_pool_;
  WorkerPool register_pool_;
};

// gRPC's callback API reports a message that fails to parse exactly as the
// end of the stream (OnReadDone(false)). A reactor calls MarkUnread on its
// message before each StartRead; after OnReadDone(false),
// ReadFailedToParse tells a parse failure (parsing clears the message,
// marker included) from a clean end (the message is untouched).
void MarkUnread(google::protobuf::Message* message);
bool ReadFailedToParse(const google::protobuf::Message& message);

// The GestyleService methods as grpc_server_handled_total names them, in
// ServiceCounters::handled order.
inline constexpr const char* kHandledMethods[7] = {
    "RegisterStyle", "ListStyles",  "GetStyle",    "DeleteStyle",
    "Stylize",       "StylizeClip", "GetModelInfo"};
inline constexpr char kServiceName[] = "gestyle.v1.GestyleService";
// Stylize streams are counted by their reactor when they end, not by the
// interceptor: an interceptor on a stream runs on every message's batch.
inline constexpr int kStylizeHandledIndex = 4;
static_assert(std::string_view(kHandledMethods[kStylizeHandledIndex]) ==
              "Stylize");

// Counts the final status of every GestyleService call into
// counters->handled (the go-grpc-prometheus grpc_server_handled_total),
// whatever ends it: a handler, the token check, or a cancellation.
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
HandledInterceptorFactory(ServiceCounters* counters);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_SERVICE_H_
