//! Large zeroed buffers that the kernel may back with transparent huge pages.
//!
//! On the VMs this project runs on, the first write to freshly mapped memory costs a page
//! fault per 4 KiB page: writing a fresh 40 MB `Vec<f64>` took 20.5 ms (~2 GB/s) and 7.4–8.9
//! ms once the range was advised `MADV_HUGEPAGE` (2 MiB pages, one fault per 512 small ones;
//! a standalone test program, 2026-12-21; 29–57 ms against 16–24 ms at load 4–5). Builders of
//! large models allocate their arrays here.

/// Buffers smaller than this are allocated plainly (they span too few huge pages to matter).
pub const HUGE_PAGE_MIN_BYTES: usize = 4 << 20;

/// `vec![T::default(); n]` (zeroed memory for numbers, which the allocator maps lazily), with
/// [`advise_huge_pages`] applied before any page is touched.
pub fn zeroed_vec<T: Clone + Default>(n: usize) -> Vec<T> {
    let v = vec![T::default(); n];
    advise_huge_pages(&v);
    v
}

/// Asks the kernel to back the pages of `buf` not yet touched with transparent huge pages:
/// Linux's `madvise(MADV_HUGEPAGE)` on the 2 MiB-aligned part of the buffer. Only a hint: a
/// no-op on other systems, for buffers under [`HUGE_PAGE_MIN_BYTES`], when transparent huge
/// pages are off, or when the call fails. The contents are unchanged.
pub fn advise_huge_pages<T>(buf: &[T]) {
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let bytes = std::mem::size_of_val(buf);
        if bytes < HUGE_PAGE_MIN_BYTES {
            return;
        }
        let start = buf.as_ptr() as usize;
        let lo = start.next_multiple_of(HUGE);
        let hi = (start + bytes) & !(HUGE - 1);
        if hi > lo {
            // SAFETY: MADV_HUGEPAGE only changes how the kernel backs the range (a hint); it
            // neither reads nor writes the memory, the range lies inside `buf`'s allocation,
            // and a failure (e.g. EINVAL where THP is compiled out) is harmless and ignored.
            unsafe {
                libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = buf;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_vec_is_zeroed_and_writable_at_any_size() {
        for n in [0, 1, 1000, (HUGE_PAGE_MIN_BYTES / 8) + 12_345] {
            let mut v: Vec<f64> = zeroed_vec(n);
            assert_eq!(v.len(), n);
            assert!(v.iter().all(|&x| x == 0.0));
            for (i, x) in v.iter_mut().enumerate() {
                *x = i as f64;
            }
            assert!(v.iter().enumerate().all(|(i, &x)| x == i as f64));
            let w: Vec<u32> = zeroed_vec(n);
            assert!(w.iter().all(|&x| x == 0));
        }
    }
}
