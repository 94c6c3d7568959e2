// Process-wide allocator settings for gestyle's binaries (server, bench).
#ifndef GESTYLE_MEMORY_H_
#define GESTYLE_MEMORY_H_

namespace gestyle {

// Keeps freed heap memory for reuse instead of returning it to the kernel
// (glibc mallopt: trim threshold 512 MiB, mmap threshold 64 MiB). Otherwise
// glibc trims the heap's top, and maps large blocks afresh, by thresholds
// that adapt to the allocation history, so whether a request pays for
// faulting a few megabytes of pages back in (for a clip, several times the
// model's compute) depends on unrelated allocations before it. The cost is
// that the resident size stays at its peak. Call once, before other threads
// start.
void KeepFreedMemory();

}  // namespace gestyle

#endif  // GESTYLE_MEMORY_H_
