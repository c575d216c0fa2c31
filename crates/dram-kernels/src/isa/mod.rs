//! The instruction-set abstraction the SIMD kernels are written over.
//!
//! A kernel body is written once as a [`SimdOp`] whose `run` is generic over
//! [`Isa`] and `#[inline(always)]`. It is entered through one trampoline per
//! tier: [`run_avx2`] and [`run_avx512`] carry `#[target_feature]`, so the
//! inlined body (and the intrinsics inside it) is compiled for that
//! instruction set in an ordinary `cargo build --release`; [`run_portable`]
//! runs it on `wide` vectors as compiled for the target.
//!
//! An [`Isa`] value is a proof that the CPU has its features: the x86 ones can
//! only be built by `unsafe fn new_unchecked`, which the dispatcher calls only
//! after run-time detection succeeded.

pub(crate) mod portable;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;

/// Vector operations on f32 lanes.
///
/// # Safety
///
/// A value of an implementing type may only exist when the running CPU
/// supports every instruction its methods use.
pub(crate) unsafe trait Isa: Copy {
    /// A vector of [`Isa::LANES`] f32 lanes.
    type V: Copy;
    /// The number of f32 lanes in a vector.
    const LANES: usize;

    /// All lanes `x`.
    fn splat(self, x: f32) -> Self::V;
    /// Loads `LANES` values from `p`.
    ///
    /// # Safety
    ///
    /// `p` must be valid for reading `LANES` f32 values (no alignment needed).
    unsafe fn load(self, p: *const f32) -> Self::V;
    /// Stores `LANES` values to `p`.
    ///
    /// # Safety
    ///
    /// `p` must be valid for writing `LANES` f32 values (no alignment needed).
    unsafe fn store(self, p: *mut f32, v: Self::V);
    /// `a + b`.
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a - b`.
    fn sub(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a * b`.
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a / b` (IEEE division).
    fn div(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a * b + c`, fused where the tier has FMA.
    fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// Lane-wise maximum (returns `b` where `a` is NaN, as `maxps`).
    fn max(self, a: Self::V, b: Self::V) -> Self::V;
    /// Lane-wise minimum (returns `b` where `a` is NaN, as `minps`).
    fn min(self, a: Self::V, b: Self::V) -> Self::V;
    /// `|a|`.
    fn abs(self, a: Self::V) -> Self::V;
    /// `|mag|` with the sign bit of `sign`.
    fn copysign(self, mag: Self::V, sign: Self::V) -> Self::V;
    /// `2^n` for lanes holding integers in `[-126, 127]`.
    fn pow2i(self, n: Self::V) -> Self::V;
    /// `a < b ? x : y`, lane-wise (false for NaN).
    fn select_lt(self, a: Self::V, b: Self::V, x: Self::V, y: Self::V) -> Self::V;
    /// `a > b ? x : y`, lane-wise (false for NaN).
    fn select_gt(self, a: Self::V, b: Self::V, x: Self::V, y: Self::V) -> Self::V;
    /// The sum of the lanes.
    fn hsum(self, a: Self::V) -> f32;

    /// All lanes 0.
    #[inline(always)]
    fn zero(self) -> Self::V {
        self.splat(0.0)
    }
}

/// A kernel body, generic over the instruction set.
pub(crate) trait SimdOp {
    /// What the kernel returns.
    type Output;
    /// Runs the body with the instruction set `isa`. Implementations mark this
    /// `#[inline(always)]` so that it is compiled inside the trampoline.
    fn run<I: Isa>(self, isa: I) -> Self::Output;
}

/// Runs `op` on `wide` vectors (SSE2 on x86-64, NEON on aarch64).
#[inline]
pub(crate) fn run_portable<Op: SimdOp>(op: Op) -> Op::Output {
    op.run(portable::Portable)
}

/// Runs `op` with AVX2 and FMA.
///
/// # Safety
///
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn run_avx2<Op: SimdOp>(op: Op) -> Op::Output {
    // Safety: the caller guarantees AVX2 and FMA.
    op.run(unsafe { avx2::Avx2::new_unchecked() })
}

/// Runs `op` with AVX-512F (plus AVX2 and FMA).
///
/// # Safety
///
/// The CPU must support AVX-512F, AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(crate) unsafe fn run_avx512<Op: SimdOp>(op: Op) -> Op::Output {
    // Safety: the caller guarantees AVX-512F, AVX2 and FMA.
    op.run(unsafe { avx512::Avx512::new_unchecked() })
}

/// Applies `f` to `x` in vectors of `I::LANES`, the tail through a
/// zero-padded stack buffer, so `f` always sees whole vectors.
#[inline(always)]
pub(crate) fn map_inplace<I: Isa>(isa: I, x: &mut [f32], f: impl Fn(I::V) -> I::V) {
    let n = x.len();
    let lanes = I::LANES;
    let body = n - n % lanes;
    let p = x.as_mut_ptr();
    let mut i = 0;
    while i < body {
        // Safety: i + lanes <= body <= n, so the lanes at p+i are in bounds.
        unsafe {
            let v = isa.load(p.add(i));
            isa.store(p.add(i), f(v));
        }
        i += lanes;
    }
    if body < n {
        let mut buf = [0.0f32; 16];
        let rest = n - body;
        buf[..rest].copy_from_slice(&x[body..]);
        // Safety: buf holds 16 >= LANES values.
        unsafe {
            let v = isa.load(buf.as_ptr());
            isa.store(buf.as_mut_ptr(), f(v));
        }
        x[body..].copy_from_slice(&buf[..rest]);
    }
}

/// Like [`map_inplace`] over three equal-length slices: `out[i] = f(out[i], a[i], b[i])`.
///
/// The caller guarantees `a.len() == b.len() == out.len()`.
#[inline(always)]
pub(crate) fn zip3_inplace<I: Isa>(
    isa: I,
    out: &mut [f32],
    a: &[f32],
    b: &[f32],
    f: impl Fn(I::V, I::V, I::V) -> I::V,
) {
    let n = out.len();
    debug_assert!(a.len() == n && b.len() == n);
    let n = n.min(a.len()).min(b.len());
    let lanes = I::LANES;
    let body = n - n % lanes;
    let (po, pa, pb) = (out.as_mut_ptr(), a.as_ptr(), b.as_ptr());
    let mut i = 0;
    while i < body {
        // Safety: i + lanes <= body <= n <= the length of every slice.
        unsafe {
            let r = f(isa.load(po.add(i)), isa.load(pa.add(i)), isa.load(pb.add(i)));
            isa.store(po.add(i), r);
        }
        i += lanes;
    }
    if body < n {
        let rest = n - body;
        let (mut bo, mut ba, mut bb) = ([0.0f32; 16], [0.0f32; 16], [0.0f32; 16]);
        bo[..rest].copy_from_slice(&out[body..n]);
        ba[..rest].copy_from_slice(&a[body..n]);
        bb[..rest].copy_from_slice(&b[body..n]);
        // Safety: the buffers hold 16 >= LANES values.
        unsafe {
            let r = f(isa.load(bo.as_ptr()), isa.load(ba.as_ptr()), isa.load(bb.as_ptr()));
            isa.store(bo.as_mut_ptr(), r);
        }
        out[body..n].copy_from_slice(&bo[..rest]);
    }
}
