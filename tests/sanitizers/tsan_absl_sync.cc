// ThreadSanitizer builds only (GESTYLE_TSAN): makes absl::Mutex,
// absl::CondVar and absl::Notification visible to TSan, and the hand-over
// of a read message from a reactor to gRPC and back (at the end).
//
// Debian's Abseil is not built with -fsanitize=thread, so its Mutex is, to
// TSan, a few atomics and futex calls in an uninstrumented library: TSan
// sees no happens-before edge from an Unlock to the next Lock, and reports
// every field guarded by an absl::Mutex as a data race (a counter bumped
// under a MutexLock by two threads is reported). Suppressing those reports
// would hide our own races too. Instead, this file defines the Mutex and
// CondVar entry points in the test executable itself: calls from our code
// bind to these at link time, and gRPC's (gpr_mu is an absl::Mutex) bind to
// them at load time, since an executable's definitions come first. Each
// calls the library's own function (found with dlsym(RTLD_NEXT)) and tells
// TSan what it did: __tsan_release on the mutex before it is given up,
// __tsan_acquire once it is held again. That is all TSan needs to order the
// accesses; it does not make TSan check absl's lock order (absl's own
// deadlock detection does that, in Debian's build).
#include <dlfcn.h>
#include <sanitizer/tsan_interface.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "google/protobuf/io/zero_copy_stream.h"
#include "google/protobuf/message_lite.h"
#include "grpc/grpc.h"

#define GESTYLE_TSAN_STR2(x) #x
#define GESTYLE_TSAN_STR(x) GESTYLE_TSAN_STR2(x)

namespace {

// The definition of `mangled` in the libraries after this executable;
// aborts, naming it, when there is none (another library version).
template <typename F>
F RealSymbol(const std::string& mangled) {
  void* f = dlsym(RTLD_NEXT, mangled.c_str());
  if (f == nullptr) {
    std::fprintf(stderr,
                 "tsan_absl_sync: %s not found; update "
                 "tests/sanitizers/tsan_absl_sync.cc for this library "
                 "version\n",
                 mangled.c_str());
    std::abort();
  }
  return reinterpret_cast<F>(f);
}

// Abseil's definition of absl::<ns>::<suffix>, where `suffix` is the rest
// of the Itanium mangled name ("5Mutex4LockEv"; `is_const` for a const
// member function).
template <typename F>
F Real(const char* suffix, bool is_const = false) {
  std::string name = is_const ? "_ZNK4absl" : "_ZN4absl";
#if ABSL_OPTION_USE_INLINE_NAMESPACE
  const std::string ns = GESTYLE_TSAN_STR(ABSL_OPTION_INLINE_NAMESPACE_NAME);
  name += std::to_string(ns.size()) + ns;
#endif
  return RealSymbol<F>(name + suffix);
}

// A condition as the waiting functions are given it. absl evaluates it
// with the mutex held, but in its own code (in the waiter, or in the thread
// that unlocks) after a lock and before an unlock TSan does not see: the
// wrapper acquires before and releases after.
struct HeldCondition {
  void* mu;
  const absl::Condition* cond;
};
bool EvalHeld(HeldCondition* c) {
  __tsan_acquire(c->mu);
  const bool met = c->cond->Eval();
  __tsan_release(c->mu);
  return met;
}

}  // namespace

namespace absl {
ABSL_NAMESPACE_BEGIN

void Mutex::Lock() {
  static const auto real = Real<void (*)(Mutex*)>("5Mutex4LockEv");
  real(this);
  __tsan_acquire(this);
}

void Mutex::ReaderLock() {
  static const auto real = Real<void (*)(Mutex*)>("5Mutex10ReaderLockEv");
  real(this);
  __tsan_acquire(this);
}

void Mutex::Unlock() {
  static const auto real = Real<void (*)(Mutex*)>("5Mutex6UnlockEv");
  __tsan_release(this);
  real(this);
}

void Mutex::ReaderUnlock() {
  static const auto real = Real<void (*)(Mutex*)>("5Mutex12ReaderUnlockEv");
  __tsan_release(this);
  real(this);
}

bool Mutex::TryLock() {
  static const auto real = Real<bool (*)(Mutex*)>("5Mutex7TryLockEv");
  const bool held = real(this);
  if (held) __tsan_acquire(this);
  return held;
}

bool Mutex::ReaderTryLock() {
  static const auto real = Real<bool (*)(Mutex*)>("5Mutex13ReaderTryLockEv");
  const bool held = real(this);
  if (held) __tsan_acquire(this);
  return held;
}

void Mutex::LockWhen(const Condition& cond) {
  static const auto real = Real<void (*)(Mutex*, const Condition&)>(
      "5Mutex8LockWhenERKNS0_9ConditionE");
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  real(this, wrapped);
  __tsan_acquire(this);
}

void Mutex::ReaderLockWhen(const Condition& cond) {
  static const auto real = Real<void (*)(Mutex*, const Condition&)>(
      "5Mutex14ReaderLockWhenERKNS0_9ConditionE");
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  real(this, wrapped);
  __tsan_acquire(this);
}

bool Mutex::LockWhenWithTimeout(const Condition& cond, Duration timeout) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Duration)>(
      "5Mutex19LockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  const bool met = real(this, wrapped, timeout);
  __tsan_acquire(this);  // held either way
  return met;
}

bool Mutex::LockWhenWithDeadline(const Condition& cond, Time deadline) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Time)>(
      "5Mutex20LockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  const bool met = real(this, wrapped, deadline);
  __tsan_acquire(this);
  return met;
}

bool Mutex::ReaderLockWhenWithTimeout(const Condition& cond, Duration timeout) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Duration)>(
      "5Mutex25ReaderLockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  const bool met = real(this, wrapped, timeout);
  __tsan_acquire(this);
  return met;
}

bool Mutex::ReaderLockWhenWithDeadline(const Condition& cond, Time deadline) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Time)>(
      "5Mutex26ReaderLockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  const bool met = real(this, wrapped, deadline);
  __tsan_acquire(this);
  return met;
}

// Await and the condition-variable waits give the mutex up while they wait
// and hold it again when they return.
void Mutex::Await(const Condition& cond) {
  static const auto real = Real<void (*)(Mutex*, const Condition&)>(
      "5Mutex5AwaitERKNS0_9ConditionE");
  // Made before the release: other threads evaluate it.
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  __tsan_release(this);
  real(this, wrapped);
  __tsan_acquire(this);
}

bool Mutex::AwaitWithTimeout(const Condition& cond, Duration timeout) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Duration)>(
      "5Mutex16AwaitWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  // Made before the release: other threads evaluate it.
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  __tsan_release(this);
  const bool met = real(this, wrapped, timeout);
  __tsan_acquire(this);
  return met;
}

bool Mutex::AwaitWithDeadline(const Condition& cond, Time deadline) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Time)>(
      "5Mutex17AwaitWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  // Made before the release: other threads evaluate it.
  HeldCondition held{this, &cond};
  const Condition wrapped(&EvalHeld, &held);
  __tsan_release(this);
  const bool met = real(this, wrapped, deadline);
  __tsan_acquire(this);
  return met;
}

void CondVar::Wait(Mutex* mu) {
  static const auto real =
      Real<void (*)(CondVar*, Mutex*)>("7CondVar4WaitEPNS0_5MutexE");
  __tsan_release(mu);
  real(this, mu);
  __tsan_acquire(mu);
}

bool CondVar::WaitWithTimeout(Mutex* mu, Duration timeout) {
  static const auto real = Real<bool (*)(CondVar*, Mutex*, Duration)>(
      "7CondVar15WaitWithTimeoutEPNS0_5MutexENS0_8DurationE");
  __tsan_release(mu);
  const bool timed_out = real(this, mu, timeout);
  __tsan_acquire(mu);
  return timed_out;
}

bool CondVar::WaitWithDeadline(Mutex* mu, Time deadline) {
  static const auto real = Real<bool (*)(CondVar*, Mutex*, Time)>(
      "7CondVar16WaitWithDeadlineEPNS0_5MutexENS0_4TimeE");
  __tsan_release(mu);
  const bool timed_out = real(this, mu, deadline);
  __tsan_acquire(mu);
  return timed_out;
}

// Notify publishes what its thread did before; a wait that returns true has
// seen it. (HasBeenNotified is inline in the header, so a thread that only
// polls it is not ordered: the tests wait instead.)
void Notification::Notify() {
  static const auto real =
      Real<void (*)(Notification*)>("12Notification6NotifyEv");
  __tsan_release(this);
  real(this);
}

void Notification::WaitForNotification() const {
  static const auto real = Real<void (*)(const Notification*)>(
      "12Notification19WaitForNotificationEv", /*is_const=*/true);
  real(this);
  __tsan_acquire(const_cast<Notification*>(this));
}

bool Notification::WaitForNotificationWithTimeout(Duration timeout) const {
  static const auto real = Real<bool (*)(const Notification*, Duration)>(
      "12Notification30WaitForNotificationWithTimeoutENS0_8DurationE",
      /*is_const=*/true);
  const bool notified = real(this, timeout);
  if (notified) __tsan_acquire(const_cast<Notification*>(this));
  return notified;
}

bool Notification::WaitForNotificationWithDeadline(Time deadline) const {
  static const auto real = Real<bool (*)(const Notification*, Time)>(
      "12Notification31WaitForNotificationWithDeadlineENS0_4TimeE",
      /*is_const=*/true);
  const bool notified = real(this, deadline);
  if (notified) __tsan_acquire(const_cast<Notification*>(this));
  return notified;
}

ABSL_NAMESPACE_END
}  // namespace absl

// gRPC core runs an op's completion (a reactor's OnReadDone, OnWriteDone,
// OnDone) on another thread than the one that started the op, and orders
// the two through its own uninstrumented code: a response a reactor hands
// to StartWrite is serialized by the starting thread and destroyed by the
// one that runs OnWriteDone. gRPC's C++ layer (in this executable, through
// libgrpc++) starts every op with grpc_call_start_batch and, completing it,
// drops the op's reference with grpc_call_unref before the reaction runs:
// the first releases the call and the second acquires it. This is coarser
// than gRPC's guarantee (an op's start before its own completion): any op
// started on a call is ordered before any completion on that call after it,
// which can hide a race between two reactions of one call when their timing
// happened to order them; races between a call and other threads (workers,
// the reaper, other calls) are unaffected.
extern "C" grpc_call_error grpc_call_start_batch(grpc_call* call,
                                                 const grpc_op* ops,
                                                 size_t nops, void* tag,
                                                 void* reserved) {
  static const auto real =
      RealSymbol<grpc_call_error (*)(grpc_call*, const grpc_op*, size_t, void*,
                                     void*)>("grpc_call_start_batch");
  __tsan_release(call);
  return real(call, ops, nops, tag, reserved);
}

extern "C" void grpc_call_unref(grpc_call* call) {
  static const auto real = RealSymbol<void (*)(grpc_call*)>("grpc_call_unref");
  __tsan_acquire(call);
  real(call);
}

// gRPC fills a message a reactor gave to StartRead on another thread, and
// orders that read's OnReadDone after the StartRead, all in uninstrumented
// code. The server marks the message just before each StartRead
// (gestyle::server::MarkUnread releases it); gRPC's C++ layer, compiled
// into this executable, parses a received message with
// ParseFromZeroCopyStream, which acquires it here: what the reactor did
// before StartRead is then ordered before its OnReadDone, as gRPC
// guarantees. (A read that ends the stream parses nothing;
// ReadFailedToParse acquires the message then.)
bool google::protobuf::MessageLite::ParseFromZeroCopyStream(
    io::ZeroCopyInputStream* input) {
  static const auto real =
      RealSymbol<bool (*)(MessageLite*, io::ZeroCopyInputStream*)>(
          "_ZN6google8protobuf11MessageLite23ParseFromZeroCopyStreamEPNS0_"
          "2io19ZeroCopyInputStreamE");
  __tsan_acquire(this);
  return real(this, input);
}
