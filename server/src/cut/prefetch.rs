//! A cache hint for the refinement pass: the nodes it will test a few entries ahead are known
//! from their entries alone, and their culling data lies scattered through the shared model
//! (88 MB for autzen-full's 2 M nodes), so each test would otherwise wait for its own miss.
//! Asking for those lines early lets the misses overlap.

/// Asks the processor to bring the cache lines of `value` in: its first and its last, which
/// covers a value of up to 65 bytes (a 44-byte `NodeBounds` straddles two lines more often than
/// not). A hint only: nothing is read architecturally, and where the target has no such
/// instruction it does nothing.
#[inline(always)]
pub(super) fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    // SAFETY: PREFETCHT0 never faults and changes no architectural state, whatever the
    // address; both addresses lie inside a live reference in any case.
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let first = std::ptr::from_ref(value).cast::<i8>();
        _mm_prefetch::<_MM_HINT_T0>(first);
        if size_of::<T>() > 1 {
            _mm_prefetch::<_MM_HINT_T0>(first.wrapping_add(size_of::<T>() - 1));
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}
