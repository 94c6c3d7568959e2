#include "gestyle/memory.h"

#include <malloc.h>

namespace gestyle {

void KeepFreedMemory() {
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
}

}  // namespace gestyle
