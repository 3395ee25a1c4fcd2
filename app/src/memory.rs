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

/// Reserves room for `len` elements in `v` and makes the pages of its unused capacity
/// resident before they are written, split over the rayon threads (on Linux; elsewhere it
/// only reserves).
///
/// A fresh large allocation is untouched address space: its first writes fault every 4 KiB
/// page in, one trap each. On the KVM guests measured here that was about 4 µs a page (560 MB
/// of BVH build records: 530–600 ms of a single thread's first writes), while
/// `MADV_POPULATE_WRITE` (Linux 5.14) maps the same pages in the kernel in 300–340 ms, and
/// here on several threads at once. The contents are not touched; a kernel without it
/// refuses the call, and the pages fault in as before. Returns whether the pages were made
/// resident (not for less than a MiB of them, which fault in in microseconds anyway).
pub fn prefault<T>(v: &mut Vec<T>, len: usize) -> bool {
    v.reserve(len.saturating_sub(v.len()));
    #[cfg(target_os = "linux")]
    {
        let std::ops::Range { start, end } = spare_pages(v);
        // a small region faults in in microseconds; the calls would cost more
        if end < start + (1 << 20) {
            return false;
        }
        let pages = (end - start) / PAGE;
        let parts = rayon::current_num_threads().clamp(1, pages);
        let per = pages.div_ceil(parts) * PAGE;
        use rayon::prelude::*;
        return (start..end).step_by(per).par_bridge().all(|at| {
            let len = per.min(end - at);
            // SAFETY: `[at, at + len)` is whole pages inside `v`'s allocation, past its
            // initialised elements: memory this process owns and nothing reads. Populating
            // only maps pages (already resident ones are left as they are); it writes no
            // data, so no value in the allocation changes.
            #[allow(unsafe_code)]
            let done =
                unsafe { libc::madvise(at as *mut libc::c_void, len, libc::MADV_POPULATE_WRITE) };
            done == 0
        });
    }
    #[allow(unreachable_code)]
    false
}

/// Bytes a page, as [`prefault`] assumes (where pages are larger, its unaligned call is
/// refused and they fault in as before).
#[cfg(target_os = "linux")]
const PAGE: usize = 4096;

/// The addresses of the whole pages in `v`'s unused capacity.
#[cfg(target_os = "linux")]
fn spare_pages<T>(v: &Vec<T>) -> std::ops::Range<usize> {
    let (base, size) = (v.as_ptr() as usize, size_of::<T>());
    let start = (base + v.len() * size).next_multiple_of(PAGE);
    let end = (base + v.capacity() * size) / PAGE * PAGE;
    start..end.max(start)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Prefaulting reserves the room asked for and changes nothing in the vector; where it
    /// says it made the pages resident, the kernel's page table agrees (`mincore`).
    #[test]
    fn prefault_reserves_keeps_the_contents_and_maps_the_pages() {
        let mut v: Vec<u32> = (0..1000).collect();
        let populated = prefault(&mut v, 4 << 20);
        assert!(v.capacity() >= 4 << 20);
        assert_eq!(v, (0..1000).collect::<Vec<u32>>());
        #[cfg(target_os = "linux")]
        if populated {
            let std::ops::Range { start, end } = spare_pages(&v);
            let mut resident = vec![0u8; (end - start) / PAGE];
            // SAFETY: `[start, end)` is whole pages of `v`'s allocation; `mincore` only
            // reads the page table into `resident`, one byte a page.
            #[allow(unsafe_code)]
            let rc = unsafe {
                libc::mincore(
                    start as *mut libc::c_void,
                    end - start,
                    resident.as_mut_ptr(),
                )
            };
            assert_eq!(rc, 0);
            assert!(
                resident.iter().all(|r| r & 1 == 1),
                "a page was not resident"
            );
        }
        let _ = populated;
        // the reserved room is ordinary memory
        v.resize(4 << 20, 7);
        assert_eq!(v[1000..].iter().filter(|&&x| x != 7).count(), 0);
        // nothing to reserve: nothing to do
        let mut full = vec![1u8; 10];
        prefault(&mut full, 5);
        assert_eq!(full, [1u8; 10]);
    }
}
