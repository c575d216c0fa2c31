//! The portable tier: `wide::f32x8` as compiled for the target (two SSE2
//! registers on a default x86-64 build, NEON on aarch64).

use super::Isa;
use wide::{f32x8, i32x8};

/// The portable instruction set; every CPU has it.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Portable;

// Safety: `wide` only emits instructions the compilation target guarantees.
unsafe impl Isa for Portable {
    type V = f32x8;
    const LANES: usize = 8;

    #[inline(always)]
    fn splat(self, x: f32) -> f32x8 {
        f32x8::splat(x)
    }
    #[inline(always)]
    unsafe fn load(self, p: *const f32) -> f32x8 {
        // Safety: the caller guarantees 8 readable values at `p`.
        f32x8::new(unsafe { core::ptr::read_unaligned(p as *const [f32; 8]) })
    }
    #[inline(always)]
    unsafe fn load_partial(self, p: *const f32, n: usize) -> f32x8 {
        let mut buf = [0.0f32; 8];
        // Safety: the caller guarantees n readable values at `p`; n < 8.
        unsafe { core::ptr::copy_nonoverlapping(p, buf.as_mut_ptr(), n.min(8)) };
        f32x8::new(buf)
    }
    #[inline(always)]
    unsafe fn load_f16(self, p: *const u16) -> f32x8 {
        // Safety: the caller guarantees 8 readable values at `p`.
        let h = unsafe { core::ptr::read_unaligned(p as *const [u16; 8]) };
        f32x8::new(h.map(crate::half::f16_to_f32))
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, v: f32x8) {
        // Safety: the caller guarantees 8 writable values at `p`.
        unsafe { core::ptr::write_unaligned(p as *mut [f32; 8], v.to_array()) }
    }
    #[inline(always)]
    fn add(self, a: f32x8, b: f32x8) -> f32x8 {
        a + b
    }
    #[inline(always)]
    fn sub(self, a: f32x8, b: f32x8) -> f32x8 {
        a - b
    }
    #[inline(always)]
    fn mul(self, a: f32x8, b: f32x8) -> f32x8 {
        a * b
    }
    #[inline(always)]
    fn div(self, a: f32x8, b: f32x8) -> f32x8 {
        a / b
    }
    #[inline(always)]
    fn fma(self, a: f32x8, b: f32x8, c: f32x8) -> f32x8 {
        a.mul_add(b, c)
    }
    #[inline(always)]
    fn max(self, a: f32x8, b: f32x8) -> f32x8 {
        // maxps semantics: a > b ? a : b (b where either is NaN).
        a.simd_gt(b).select(a, b)
    }
    #[inline(always)]
    fn min(self, a: f32x8, b: f32x8) -> f32x8 {
        a.simd_lt(b).select(a, b)
    }
    #[inline(always)]
    fn abs(self, a: f32x8) -> f32x8 {
        a.abs()
    }
    #[inline(always)]
    fn copysign(self, mag: f32x8, sign: f32x8) -> f32x8 {
        let sign_bit = f32x8::splat(-0.0);
        mag.abs() | (sign & sign_bit)
    }
    #[inline(always)]
    fn pow2i(self, n: f32x8) -> f32x8 {
        let e = (n.round_int() + i32x8::splat(127)) << 23;
        bytemuck::cast::<i32x8, f32x8>(e)
    }
    #[inline(always)]
    fn select_lt(self, a: f32x8, b: f32x8, x: f32x8, y: f32x8) -> f32x8 {
        a.simd_lt(b).select(x, y)
    }
    #[inline(always)]
    fn select_gt(self, a: f32x8, b: f32x8, x: f32x8, y: f32x8) -> f32x8 {
        a.simd_gt(b).select(x, y)
    }
    #[inline(always)]
    fn hsum(self, a: f32x8) -> f32 {
        let v = a.to_array();
        ((v[0] + v[4]) + (v[1] + v[5])) + ((v[2] + v[6]) + (v[3] + v[7]))
    }
}
