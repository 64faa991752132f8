#pragma once
// Process-wide allocator policy for programs (the CLI, benchmarks); libraries never call it.

namespace underloc {

// Keeps freed large buffers in the heap for reuse instead of returning them to the kernel.
// glibc serves allocations above its mmap threshold (128 KiB, adapting upwards) with fresh
// mmap()s and trims freed heap tops: every image's pyramids, descriptor matrices and distance
// blocks are then page-faulted in anew. Measured on the query path (docs/benchmarks.md, with
// the command): kernel time 2.5 s -> 0.27 s, wall 15.3 s -> 13.5 s for 80 queries. Raises the
// mmap threshold to 32 MiB (glibc's maximum) and the trim threshold to 1 GiB: the heap keeps up
// to 1 GiB of freed memory. glibc mallopt; no effect with other C libraries.
void KeepLargeAllocationsInHeap();

}  // namespace underloc
