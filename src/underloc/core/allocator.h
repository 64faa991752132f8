#pragma once
// Process-wide allocator policy for programs (the CLI, benchmarks); libraries never call it.

namespace underloc {

// Keeps freed large buffers in the heap for reuse instead of returning them to the kernel.
// glibc serves allocations above its mmap threshold (128 KiB, adapting upwards) with fresh
// mmap()s and trims freed heap tops: every image's pyramids, descriptor matrices and distance
// blocks are then page-faulted in anew. Measured on the query path (docs/benchmarks.md): kernel
// time fell from 2.6 s to 0.1 s and user time by 14 % for 80 queries. Raises the mmap threshold
// to 32 MiB (glibc's maximum) and the trim threshold to 1 GiB: the heap keeps up to 1 GiB of
// freed memory. glibc mallopt; no effect with other C libraries.
void KeepLargeAllocationsInHeap();

}  // namespace underloc
