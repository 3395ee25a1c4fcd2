//! How the process hands freed memory back to the system.
//!
//! glibc's `malloc` serves blocks under its mmap threshold (which it raises to the size of
//! every mmapped block freed, up to 32 MiB) from its heaps, and keeps their pages resident after
//! they are freed: a pass that makes and drops many mid-sized temporaries (a BVH build's
//! per-subtree node arrays, an import's parse, the triangle order's classification) leaves
//! the process at that pass's peak. [`release_free_pages`] after such a pass gives them back.
//!
//! A fixed, low mmap threshold was tried instead (`mallopt(M_MMAP_THRESHOLD, 4 MiB)`): it
//! lowered the 1M-vertex benchmark's peak by ~36 bytes a vertex, but every stroke update's
//! temporaries above 4 MiB were then mapped and faulted afresh each frame (`bench --mesh
//! generated --vertices 1000000 --reach 0.1`: stroke update 2.7–5.2 → 5.2 ms, the end's worker
//! 41 → 53 ms) and it did nothing at 10M vertices, whose arrays are above 32 MiB anyway.

/// Hands the free pages of the allocator's heaps back to the system (on Linux with glibc;
/// elsewhere a no-op). A few milliseconds; call it after a pass with large temporaries, not
/// per frame.
pub fn release_free_pages() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: `malloc_trim` only returns unused memory of the allocator's own arenas to the
        // system (glibc locks each arena while it does); no allocation is touched.
        #[allow(unsafe_code)]
        unsafe {
            libc::malloc_trim(0);
        }
    }
}
