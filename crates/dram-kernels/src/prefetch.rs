//! A hint to bring memory into the cache ahead of use. It has no observable
//! effect, so it has no unit test: the batched step's equality tests cover its
//! callers and the criterion `batch_step` bench measures what it buys.

/// Asks the CPU to bring the cache lines of `data` into L1 (x86-64: one
/// `prefetcht0` per 64-byte line; elsewhere nothing). A hint only: it never
/// faults, changes no value and may be ignored.
#[inline]
pub fn prefetch<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = data.as_ptr().cast::<i8>();
        let bytes = std::mem::size_of_val(data);
        let mut off = 0;
        while off < bytes {
            // Safety: `p + off` lies inside `data` (off < its length in
            // bytes); a prefetch reads nothing architecturally and cannot fault.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(off)) };
            off += 64;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}
