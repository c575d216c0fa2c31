//! [`AVec`]: a fixed-length buffer of plain values whose first element is
//! 64-byte aligned, one cache line. The int8 weights and the int8 frame
//! histories live in these, so that a 64-byte row that starts at a multiple
//! of 64 bytes is one cache line (one 512-bit load that does not split
//! lines, one line to fetch instead of two).

use bytemuck::{Pod, Zeroable};
use core::marker::PhantomData;
use core::ops::{Deref, DerefMut};

/// The alignment of [`AVec`]'s first element, in bytes.
pub const LINE: usize = 64;

/// One cache line of bytes.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u8; LINE]);

// Safety: `Line` is 64 bytes of `u8` with no padding (its size equals its
// alignment), so the all-zero pattern and every other bit pattern are valid.
unsafe impl Zeroable for Line {}
// Safety: as above; `Copy`, `'static`, `repr(C)`, no padding, no pointers.
unsafe impl Pod for Line {}

/// `len` values of `T` on whole cache lines (zero past `len`), the first one
/// 64-byte aligned. Dereferences to `[T]`.
pub struct AVec<T> {
    lines: Vec<Line>,
    len: usize,
    _t: PhantomData<T>,
}

impl<T: Pod> AVec<T> {
    /// `len` zero values. `T`'s size must divide 64 (every `Pod` number type
    /// does): another `T` does not compile.
    pub fn zeroed(len: usize) -> AVec<T> {
        const {
            assert!(size_of::<T>() > 0 && LINE.is_multiple_of(size_of::<T>()), "AVec holds types whose size divides 64")
        };
        AVec { lines: vec![Line([0; LINE]); (len * size_of::<T>()).div_ceil(LINE)], len, _t: PhantomData }
    }

    /// A copy of `v`.
    pub fn from_slice(v: &[T]) -> AVec<T> {
        let mut a = AVec::zeroed(v.len());
        a.copy_from_slice(v);
        a
    }
}

impl<T: Pod> Deref for AVec<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &bytemuck::cast_slice::<Line, T>(&self.lines)[..self.len]
    }
}

impl<T: Pod> DerefMut for AVec<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut bytemuck::cast_slice_mut::<Line, T>(&mut self.lines)[..self.len]
    }
}

impl<T: Pod> Clone for AVec<T> {
    fn clone(&self) -> AVec<T> {
        AVec { lines: self.lines.clone(), len: self.len, _t: PhantomData }
    }
}

impl<T: Pod + PartialEq> PartialEq for AVec<T> {
    fn eq(&self, other: &AVec<T>) -> bool {
        **self == **other
    }
}

impl<T: Pod + core::fmt::Debug> core::fmt::Debug for AVec<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<T: Pod> Default for AVec<T> {
    fn default() -> AVec<T> {
        AVec::zeroed(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligned_zeroed_and_copied() {
        for len in [0usize, 1, 63, 64, 65, 1000] {
            let v: Vec<i8> = (0..len).map(|i| (i % 251) as i8).collect();
            let a = AVec::from_slice(&v);
            assert_eq!(&a[..], &v[..]);
            assert_eq!(a.as_ptr() as usize % LINE, 0, "len {len}");
            let f: AVec<f32> = AVec::zeroed(len);
            assert_eq!(f.len(), len);
            assert!(f.iter().all(|&x| x == 0.0));
            assert_eq!(f.as_ptr() as usize % LINE, 0);
            let mut c = a.clone();
            assert_eq!(c, a);
            if len > 0 {
                c[len - 1] = 7;
                assert_ne!(c, a);
            }
        }
    }
}
