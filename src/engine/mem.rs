//! Memory of the event loop: allocation of its large arrays, and the cache prefetch hint
//! that the cell lists (sim.rs) and the event queue (queue.rs) share.
//!
//! With 10⁶ disks the disks, events, cell lists and queue take ~130 MB and every event touches them at random places; on 4 KiB
//! pages nearly each of those touches also misses the TLB (32 000 pages against a
//! second-level TLB of ~2 000 entries). Asking the kernel for transparent huge pages
//! (2 MiB, `madvise(MADV_HUGEPAGE)`, Linux's `transparent_hugepage=madvise` default)
//! before the pages are first touched puts the whole working set in ~70 TLB entries.
//! The advice changes no result, only speed; where it is refused or unknown, nothing
//! happens.

/// Arrays smaller than this gain nothing from huge pages (they sit in one or two).
const MIN_BYTES: usize = 4 << 20;

/// `n` copies of `v`, in memory the kernel may back with huge pages.
pub fn big_vec<T: Clone>(n: usize, v: T) -> Vec<T> {
    let mut out: Vec<T> = Vec::with_capacity(n);
    advise_huge(out.as_mut_ptr() as *mut u8, n * std::mem::size_of::<T>());
    out.resize(n, v);
    out
}

#[cfg(target_os = "linux")]
fn advise_huge(ptr: *mut u8, bytes: usize) {
    const MADV_HUGEPAGE: i32 = 14; // <asm-generic/mman-common.h>
    extern "C" {
        fn madvise(addr: *mut std::ffi::c_void, len: usize, advice: i32) -> i32;
    }
    if bytes < MIN_BYTES {
        return;
    }
    // Whole pages inside the allocation only (madvise wants a page-aligned start).
    let page = 4096;
    let start = (ptr as usize).next_multiple_of(page);
    let end = (ptr as usize + bytes) & !(page - 1);
    if end > start {
        // SAFETY: [start, end) lies inside the allocation just made for `bytes` bytes;
        // MADV_HUGEPAGE only changes how the kernel backs it, never its contents.
        // The return value is ignored on purpose: the advice is optional.
        unsafe {
            madvise(start as *mut std::ffi::c_void, end - start, MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge(_ptr: *mut u8, _bytes: usize) {}

/// Hint that the line at p is wanted soon. A prefetch never faults, so p may point
/// anywhere (a list's NONE end is passed unchecked).
#[inline(always)]
pub(super) fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: PREFETCHT0 reads nothing architecturally and cannot fault.
    unsafe {
        std::arch::x86_64::_mm_prefetch(p as *const i8, std::arch::x86_64::_MM_HINT_T0);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

#[cfg(test)]
mod tests {
    #[test]
    fn big_vec_holds_copies_at_every_size() {
        for n in [0, 1, 1000, (5 << 20) / 8] {
            let v = super::big_vec(n, 7u64);
            assert_eq!(v.len(), n);
            assert!(v.iter().all(|&x| x == 7));
        }
    }
}
