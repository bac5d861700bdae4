//! The C allocator's settings for tensor workloads.

/// Let the process keep and reuse the memory it frees, instead of returning every large tensor
/// to the kernel and faulting fresh zeroed pages in for the next one.
///
/// With glibc's defaults, each tensor above the (adaptive) mmap threshold is its own mapping:
/// freeing it unmaps it (a TLB shootdown across cores) and the next tensor of that size faults
/// every page in again, about a sixth of a training step's time on two cores. This raises the
/// mmap threshold to its maximum (32 MiB), turns mmap off for the tensors at or above it (the
/// 16-channel full-resolution decoder tensors at 512×1024 are 32 MiB: each was still its own
/// mapping), stops trimming the heap, and keeps one arena so memory freed by one thread serves
/// the next allocation of another. Call it once at start-up, before the first large
/// allocation; elsewhere than glibc it does nothing. Measured with `cargo xtask bench train`:
/// lower peak memory, and no kernel time left in page faults; turning mmap off took the Equi
/// forward at 512×1024 from 0.78 to 0.64 s (medians of 4 alternating runs) at the same peak
/// RSS.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const MAX_MMAP_THRESHOLD: libc::c_int = 32 << 20;
        for (param, value) in [
            (libc::M_MMAP_THRESHOLD, MAX_MMAP_THRESHOLD),
            (libc::M_MMAP_MAX, 0),
            (libc::M_TRIM_THRESHOLD, libc::c_int::MAX),
            (libc::M_ARENA_MAX, 1),
        ] {
            // SAFETY: `mallopt` only changes allocator parameters; glibc applies it under its
            // own lock and rejects values out of range (a return of 0, which changes nothing).
            unsafe {
                libc::mallopt(param, value);
            }
        }
    }
}
