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

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;
pub(crate) mod portable;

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
    /// Loads `n < LANES` values from `p`, the other lanes 0.
    ///
    /// # Safety
    ///
    /// `p` must be valid for reading `n` f32 values; nothing past them is read.
    unsafe fn load_partial(self, p: *const f32, n: usize) -> Self::V;
    /// Loads `LANES` IEEE half-precision values from `p`, widened to f32.
    ///
    /// # Safety
    ///
    /// `p` must be valid for reading `LANES` u16 values.
    unsafe fn load_f16(self, p: *const u16) -> Self::V;
    /// Loads `n < LANES` half-precision values from `p`, the other lanes 0.
    ///
    /// # Safety
    ///
    /// `p` must be valid for reading `n` u16 values; nothing past them is read.
    unsafe fn load_f16_partial(self, p: *const u16, n: usize) -> Self::V {
        let mut buf = [0u16; 16];
        // Safety: the caller guarantees n readable values; n < LANES <= 16.
        unsafe { core::ptr::copy_nonoverlapping(p, buf.as_mut_ptr(), n.min(16)) };
        // Safety: buf holds 16 >= LANES values.
        unsafe { self.load_f16(buf.as_ptr()) }
    }
    /// Stores `LANES` values to `p`.
    ///
    /// # Safety
    ///
    /// `p` must be valid for writing `LANES` f32 values (no alignment needed).
    unsafe fn store(self, p: *mut f32, v: Self::V);
    /// Stores the first `n < LANES` lanes of `v` to `p`.
    ///
    /// # Safety
    ///
    /// `p` must be valid for writing `n` f32 values; nothing past them is written.
    unsafe fn store_partial(self, p: *mut f32, v: Self::V, n: usize) {
        let mut buf = [0.0f32; 16];
        // Safety: buf holds 16 >= LANES values.
        unsafe { self.store(buf.as_mut_ptr(), v) };
        // Safety: the caller guarantees n writable values; n < LANES <= 16.
        unsafe { core::ptr::copy_nonoverlapping(buf.as_ptr(), p, n.min(16)) };
    }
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

/// Runs `op` with AVX2, FMA and F16C.
///
/// # Safety
///
/// The CPU must support AVX2, FMA and F16C.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
pub(crate) unsafe fn run_avx2<Op: SimdOp>(op: Op) -> Op::Output {
    // Safety: the caller guarantees AVX2, FMA and F16C.
    op.run(unsafe { avx2::Avx2::new_unchecked() })
}

/// Runs `op` with AVX-512F (plus AVX2 and FMA).
///
/// # Safety
///
/// The CPU must support AVX-512F, AVX2, FMA and F16C.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma,f16c")]
pub(crate) unsafe fn run_avx512<Op: SimdOp>(op: Op) -> Op::Output {
    // Safety: the caller guarantees AVX-512F, AVX2, FMA and F16C.
    op.run(unsafe { avx512::Avx512::new_unchecked() })
}

/// `[body(0), .., body(n - 1)]` for vectors: the array `lockstep!(isa, n, |k|
/// body)` of `n` vectors, each step of a lockstep method over `n` independent
/// vectors (see `exp_n`). A macro and a plain loop rather than
/// `core::array::from_fn`, for the reason given at [`map_inplace`]: its
/// closure would be a function of its own without the target features
/// (measured: 12x slower).
macro_rules! lockstep {
    ($isa:expr, $n:expr, |$k:ident| $body:expr) => {{
        let mut out = [$isa.zero(); $n];
        for $k in 0..$n {
            out[$k] = $body;
        }
        out
    }};
}

/// Applies a lockstep function `|vs| body` (`[V; n]` to `[V; n]`, see
/// `exp_n`) to the slice `x` in blocks of `n` vectors, then `|v| one` to the
/// rest as [`map_inplace`] does. Each lane gets what `one` gives it as long as
/// `body` computes, lane by lane, what `one` computes.
macro_rules! map_inplace_lockstep {
    ($isa:expr, $x:expr, $n:expr, |$vs:ident| $body:expr, |$v:ident| $one:expr) => {{
        let isa = $isa;
        let x: &mut [f32] = $x;
        let l = lanes_of(&isa);
        let blocks_end = x.len() / ($n * l) * ($n * l);
        let p = x.as_mut_ptr();
        let mut i = 0;
        while i < blocks_end {
            // Safety: i + n LANES <= blocks_end <= len, so the lanes at p+i.. are in bounds.
            unsafe {
                let $vs: [_; $n] = lockstep!(isa, $n, |k| isa.load(p.add(i + k * l)));
                let ys: [_; $n] = $body;
                for (k, &y) in ys.iter().enumerate() {
                    isa.store(p.add(i + k * l), y);
                }
            }
            i += $n * l;
        }
        map_inplace!(isa, &mut x[blocks_end..], |$v| $one);
    }};
}

/// Applies `|v| body` to the slice `x` in vectors of `LANES`, the tail through
/// a zero-padded stack buffer, so the body always sees whole vectors.
///
/// A macro rather than a function taking a closure: a closure is compiled as
/// its own function, without the trampoline's target features, and the
/// intrinsics inside it would not be inlined (measured: 15x slower).
macro_rules! map_inplace {
    ($isa:expr, $x:expr, |$v:ident| $body:expr) => {{
        let isa = $isa;
        let x: &mut [f32] = $x;
        let n = x.len();
        let body_end = n - n % lanes_of(&isa);
        let p = x.as_mut_ptr();
        let mut i = 0;
        while i < body_end {
            // Safety: i + LANES <= body_end <= n, so the lanes at p+i are in bounds.
            unsafe {
                let $v = isa.load(p.add(i));
                isa.store(p.add(i), $body);
            }
            i += lanes_of(&isa);
        }
        if body_end < n {
            let mut buf = [0.0f32; 16];
            let rest = n - body_end;
            buf[..rest].copy_from_slice(&x[body_end..]);
            // Safety: buf holds 16 >= LANES values.
            unsafe {
                let $v = isa.load(buf.as_ptr());
                isa.store(buf.as_mut_ptr(), $body);
            }
            x[body_end..].copy_from_slice(&buf[..rest]);
        }
    }};
}

/// `out[i] = body(out[i], a[i], b[i])` over three slices of the caller-checked
/// equal length, in vectors; see [`map_inplace!`] for why this is a macro.
macro_rules! zip3_inplace {
    ($isa:expr, $out:expr, $a:expr, $b:expr, |$vo:ident, $va:ident, $vb:ident| $body:expr) => {{
        let isa = $isa;
        let out: &mut [f32] = $out;
        let a: &[f32] = $a;
        let b: &[f32] = $b;
        let n = out.len().min(a.len()).min(b.len());
        let lanes = lanes_of(&isa);
        let body_end = n - n % lanes;
        let (po, pa, pb) = (out.as_mut_ptr(), a.as_ptr(), b.as_ptr());
        let mut i = 0;
        while i < body_end {
            // Safety: i + LANES <= body_end <= n <= the length of every slice.
            unsafe {
                let ($vo, $va, $vb) = (isa.load(po.add(i)), isa.load(pa.add(i)), isa.load(pb.add(i)));
                isa.store(po.add(i), $body);
            }
            i += lanes;
        }
        if body_end < n {
            let rest = n - body_end;
            let (mut bo, mut ba, mut bb) = ([0.0f32; 16], [0.0f32; 16], [0.0f32; 16]);
            bo[..rest].copy_from_slice(&out[body_end..n]);
            ba[..rest].copy_from_slice(&a[body_end..n]);
            bb[..rest].copy_from_slice(&b[body_end..n]);
            // Safety: the buffers hold 16 >= LANES values.
            unsafe {
                let ($vo, $va, $vb) = (isa.load(bo.as_ptr()), isa.load(ba.as_ptr()), isa.load(bb.as_ptr()));
                isa.store(bo.as_mut_ptr(), $body);
            }
            out[body_end..n].copy_from_slice(&bo[..rest]);
        }
    }};
}

/// The lane count of an ISA value (for the macros above).
#[inline(always)]
pub(crate) fn lanes_of<I: Isa>(_: &I) -> usize {
    I::LANES
}

#[cfg(test)]
mod tests {
    use crate::tier::supported_tiers;
    use crate::{Kernels, Tier};
    use dram_testing::Rng;

    /// The lockstep maps (blocks of several vectors, then the rest a vector at
    /// a time) give every element the bits it gets when it is mapped alone
    /// (through the one-vector path), wherever it sits in the slice.
    #[test]
    fn lockstep_maps_give_the_bits_of_one_vector_at_a_time() {
        type Map = fn(&Kernels, &mut [f32]);
        let maps: [(&str, Map); 3] =
            [("exp", |k, x| k.exp(x)), ("sigmoid", |k, x| k.sigmoid(x)), ("tanh", |k, x| k.tanh(x))];
        let mut rng = Rng::new(8);
        for tier in supported_tiers().into_iter().filter(|&t| t != Tier::Scalar) {
            let k = Kernels::for_tier(tier).unwrap();
            for (name, map) in maps {
                for n in [1usize, 31, 32, 33, 64, 65, 100, 129] {
                    let x = rng.vec_f32(n, -9.0, 9.0);
                    let mut all = x.clone();
                    map(&k, &mut all);
                    for (i, (&xi, &yi)) in x.iter().zip(&all).enumerate() {
                        let mut one = [xi];
                        map(&k, &mut one);
                        assert_eq!(yi.to_bits(), one[0].to_bits(), "{tier} {name} n={n} at {i}: x={xi}");
                    }
                }
            }
        }
    }
}
