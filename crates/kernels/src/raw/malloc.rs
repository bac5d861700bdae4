//! The C allocator's settings for tensor workloads.

/// Let the process keep and reuse the memory it frees, instead of returning every large tensor
/// to the kernel and faulting fresh zeroed pages in for the next one.
///
/// With glibc's defaults, each tensor above the (adaptive) mmap threshold is its own mapping:
/// freeing it unmaps it (a TLB shootdown across cores) and the next tensor of that size faults
/// every page in again, about a sixth of a training step's time on two cores. This raises the
/// mmap threshold to its maximum (32 MiB), stops trimming the heap, and keeps one arena so
/// memory freed by one thread serves the next allocation of another. Call it once at start-up,
/// before the first large allocation; elsewhere than glibc it does nothing. Measured with
/// `cargo xtask bench train`: lower peak memory, and no kernel time left in page faults.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const MAX_MMAP_THRESHOLD: libc::c_int = 32 << 20;
        for (param, value) in [
            (libc::M_MMAP_THRESHOLD, MAX_MMAP_THRESHOLD),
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
