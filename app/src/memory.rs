//! How the process hands large arrays' memory back.
//!
//! glibc's `malloc` raises its mmap threshold to the size of every mmapped block that is freed
//! (up to 32 MiB): after a mesh's first 12 MB array is dropped, arrays of that size come from
//! the heap, and their pages stay resident after they are freed too, so every pass that
//! allocates a temporary array of the mesh (a BVH build, the viewport's triangle order, an
//! export) leaves its size behind. A fixed threshold keeps large arrays mmapped, returned to the
//! system when freed. 4 MiB is above the stroke end's per-piece scratch (under 1 MB a piece),
//! which keeps reusing heap memory: a 128 KiB threshold made that end twice as slow (page
//! faults on fresh pages). Measured with `bench --mesh generated --vertices 1000000 --reach
//! 0.01 --memory-phases`: peak 537 → 491 bytes a vertex, resident after the BVH builds 354 →
//! 298 MiB.

/// Hands the free pages of the allocator's heaps back to the system, after a pass that made
/// and dropped many mid-sized temporaries (a BVH build's per-subtree node arrays, an import's
/// parse): glibc keeps them resident otherwise, and the process's size stays at that pass's
/// peak (10M vertices: 250 MiB after the BVH builds). A few milliseconds; nothing elsewhere.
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

/// Applies the policy of the module docs (on Linux with glibc; elsewhere the allocators
/// already return large blocks).
pub fn return_large_arrays_to_the_system() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: `mallopt` only changes a tuning parameter of the allocator; it is called
        // before any thread of ours allocates concurrently (first thing in `main`), though
        // glibc also takes its own lock for it.
        #[allow(unsafe_code)]
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 4 << 20);
        }
    }
}
