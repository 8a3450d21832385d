//! How the process's allocator treats the large, short-lived buffers of a forward pass.
//!
//! Every convolution's output, the phase planes and Winograd's transformed operands are fresh
//! buffers of 1–35 MB, freed a few layers later. glibc's `malloc` serves buffers above its
//! mmap threshold (dynamic, at most 32 MiB) with fresh pages from the kernel and gives back the
//! top of the heap beyond its trim threshold, so each inference wrote into about 27,000 fresh
//! 4 KiB pages (107 MB, minor faults counted by `/usr/bin/time` over 1 and 5 inferences of
//! `side_by_side --task infer`, 2026-12-22): a page fault and a page zeroed by the kernel
//! each, and an unmapping when the buffer is freed.
//!
//! [`keep_freed_memory`] fixes both thresholds (mmap at glibc's largest, 32 MiB; trim at
//! 1 GiB) so that freed buffers stay in the heap for the next call: 8,600 fresh pages per
//! inference, all of them the RoI head's 35 MB concatenated features, the one buffer above
//! 32 MiB. Six alternating pairs of the inference bench (same binary, the setting made through
//! `GLIBC_TUNABLES`, AMD EPYC, 2 threads, 2026-12-22): medians 0.707 → 0.649 s, faster in 4
//! of 6 pairs on a noisy machine; peak RSS 295 → 306 MiB (the heap's high-water mark stays).
//!
//! It is a process-wide setting, so the library never makes it on its own: the inference
//! entry points (`eval`, which serves the HTTP service too, and the inference bench) call it
//! first; a program embedding a [`Detector`](../../detector/struct.Detector.html) may do the
//! same (`detector::keep_freed_memory`). Training does not: keeping the high-water mark cost
//! 110–130 MiB of peak RSS there (batch 1: 778 → 886 MiB, batch 2: 926 → 1059 MiB, with a
//! 1 GiB mmap threshold) for a time gain inside the benchmark's noise.
#![allow(unsafe_code)]

/// Whether [`keep_freed_memory`] changed the allocator's settings: `false` where the
/// allocator is not glibc's (musl, macOS, Windows: nothing to do) or refused a value.
pub fn keep_freed_memory() -> bool {
    platform::keep_freed_memory()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod platform {
    /// glibc's largest mmap threshold (`HEAP_MAX_SIZE / 2` on 64-bit): buffers up to it
    /// come from the heap.
    const MMAP_THRESHOLD: i32 = 32 << 20;
    /// Free memory the heap keeps at its top before giving it back: 1 GiB.
    const TRIM_THRESHOLD: i32 = 1 << 30;

    pub(super) fn keep_freed_memory() -> bool {
        // SAFETY: mallopt only sets allocator parameters (two integers under malloc's own
        // lock); it reads and writes no memory of ours and is safe to call at any time, from
        // any thread, as often as wanted.
        let mmap = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) };
        let trim = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) };
        mmap == 1 && trim == 1
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
mod platform {
    pub(super) fn keep_freed_memory() -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_the_settings() {
        // The values are within glibc's bounds: it returns 0 for a threshold it refuses (an
        // mmap threshold above 32 MiB, say), and calling twice changes nothing.
        assert!(super::keep_freed_memory());
        assert!(super::keep_freed_memory());
    }
}
