//! IEEE 754 half precision (binary16) for the opt-in half-precision weight
//! store: conversions, and [`Kernels::gemv_f16`], the matrix-vector product
//! with f16 weights and f32 inputs, sums and outputs.
//!
//! Half the bytes of f32 weights: a paper-preset DRAM-LSTM's 2 MB of
//! weights become 1 MB and stay resident in a 2 MiB L2. Each weight carries
//! a relative rounding error of at most `2^-11` (about 4.9e-4); values below
//! `6.1e-5` in magnitude are subnormal (absolute error at most `3e-8`).

use crate::error::ShapeError;
use crate::gemv::GemvDims;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::{Kernels, Tier};

/// f32 to f16 bits, rounding to nearest (ties to even); beyond the f16 range
/// gives infinity; NaN stays NaN.
pub fn f32_to_f16(x: f32) -> u16 {
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32;
    let man = b & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if man != 0 { 0x200 | (man >> 13) as u16 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        // Subnormal (or zero) in f16.
        if e < -10 {
            return sign;
        }
        let m = man | 0x80_0000;
        let shift = (14 - e) as u32;
        let half = 1u32 << (shift - 1);
        let rest = m & ((1u32 << shift) - 1);
        let mut v = m >> shift;
        if rest > half || (rest == half && (v & 1) == 1) {
            v += 1;
        }
        return sign | v as u16;
    }
    let mut v = ((e as u32) << 10) | (man >> 13);
    let rest = man & 0x1fff;
    if rest > 0x1000 || (rest == 0x1000 && (v & 1) == 1) {
        v += 1; // may carry into the exponent, up to infinity: correct rounding
    }
    sign | v as u16
}

/// f16 bits to f32 (exact).
pub fn f16_to_f32(h: u16) -> f32 {
    let sign = ((h & 0x8000) as u32) << 16;
    let exp = ((h >> 10) & 0x1f) as u32;
    let man = (h & 0x3ff) as u32;
    let bits = if exp == 0 {
        if man == 0 {
            sign
        } else {
            // Subnormal: normalise.
            let lz = man.leading_zeros() - 22; // leading zeros within the 10 mantissa bits
            let m = (man << (lz + 1)) & 0x3ff;
            let e = 127 - 15 - lz;
            sign | (e << 23) | (m << 13)
        }
    } else if exp == 0x1f {
        sign | 0x7f80_0000 | (man << 13)
    } else {
        sign | ((exp + 127 - 15) << 23) | (man << 13)
    };
    f32::from_bits(bits)
}

/// Converts a slice to f16 bits.
pub fn to_f16(v: &[f32]) -> Vec<u16> {
    v.iter().map(|&x| f32_to_f16(x)).collect()
}

/// Reference: `y = A x + beta y` with `A` in f16 bits, sums in `T`.
pub fn gemv_f16_ref<T: Real>(beta: T, y: &mut [T], a: &[u16], x: &[T], dims: GemvDims) {
    for i in 0..dims.rows {
        let mut s = T::ZERO;
        for j in 0..dims.cols {
            s += T::from_f32(f16_to_f32(a[i * dims.cols + j])) * x[j];
        }
        y[i] = if beta == T::ZERO { s } else { s + beta * y[i] };
    }
}

struct GemvF16Op<'a> {
    beta: f32,
    y: &'a mut [f32],
    a: &'a [u16],
    x: &'a [f32],
    dims: GemvDims,
}

impl SimdOp for GemvF16Op<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let GemvDims { rows, cols } = self.dims;
        let l = I::LANES;
        let body = cols - cols % l;
        let (pa, px) = (self.a.as_ptr(), self.x.as_ptr());
        let mut i = 0;
        while i < rows {
            let nr = (rows - i).min(4);
            // Four rows, two vectors per row per step: 8 independent FMA chains.
            let mut acc0 = [isa.zero(); 4];
            let mut acc1 = [isa.zero(); 4];
            let mut j = 0;
            while j + 2 * l <= body {
                // Safety: j + 2l <= body <= cols; rows i..i+nr < rows; the
                // caller checked a[rows*cols] and x[cols].
                unsafe {
                    let x0 = isa.load(px.add(j));
                    let x1 = isa.load(px.add(j + l));
                    for r in 0..nr {
                        let row = pa.add((i + r) * cols + j);
                        acc0[r] = isa.fma(isa.load_f16(row), x0, acc0[r]);
                        acc1[r] = isa.fma(isa.load_f16(row.add(l)), x1, acc1[r]);
                    }
                }
                j += 2 * l;
            }
            if j < body {
                // Safety: j + l <= body <= cols, rows in range as above.
                unsafe {
                    let x0 = isa.load(px.add(j));
                    for r in 0..nr {
                        acc0[r] = isa.fma(isa.load_f16(pa.add((i + r) * cols + j)), x0, acc0[r]);
                    }
                }
            }
            if body < cols {
                let rest = cols - body;
                // Safety: the last `rest` values of x and of each row are in bounds.
                unsafe {
                    let xv = isa.load_partial(px.add(body), rest);
                    for r in 0..nr {
                        acc1[r] = isa.fma(isa.load_f16_partial(pa.add((i + r) * cols + body), rest), xv, acc1[r]);
                    }
                }
            }
            for r in 0..nr {
                let s = isa.hsum(isa.add(acc0[r], acc1[r]));
                let y = &mut self.y[i + r];
                *y = if self.beta == 0.0 { s } else { self.beta.mul_add(*y, s) };
            }
            i += nr;
        }
    }
}

impl Kernels {
    /// `y = A x + beta y` with `A[rows, cols]` row-major in f16 bits (see
    /// [`f32_to_f16`]), `x` and `y` f32; `beta == 0` overwrites `y`.
    pub fn gemv_f16(&self, beta: f32, y: &mut [f32], a: &[u16], x: &[f32], dims: GemvDims) -> Result<(), ShapeError> {
        dims.check("gemv_f16", y.len(), a.len(), x.len())?;
        if self.tier() == Tier::Scalar {
            gemv_f16_ref(beta, y, a, x, dims)
        } else {
            self.simd(GemvF16Op { beta, y, a, x, dims })
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;
    use dram_testing::{Rng, check_close};

    #[test]
    fn conversions_are_exact_on_every_half_and_round_to_nearest_even() {
        // Every f16 value round-trips exactly.
        for h in 0..=u16::MAX {
            let f = f16_to_f32(h);
            if f.is_nan() {
                assert!(f16_to_f32(f32_to_f16(f)).is_nan());
            } else {
                assert_eq!(f32_to_f16(f), h, "{h:#06x} -> {f}");
            }
        }
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        // Ties to even: 1 + 2^-11 is halfway between 1 and 1 + 2^-10.
        assert_eq!(f32_to_f16(1.0 + 2f32.powi(-11)), 0x3c00);
        assert_eq!(f32_to_f16(1.0 + 3.0 * 2f32.powi(-11)), 0x3c02);
        assert_eq!(f32_to_f16(70000.0), 0x7c00);
        assert_eq!(f32_to_f16(-1e-9), 0x8000);
        // The rounding error bound on random values.
        let mut rng = Rng::new(1);
        for _ in 0..100_000 {
            let x = rng.uniform(-10.0, 10.0) as f32;
            let back = f16_to_f32(f32_to_f16(x));
            assert!(((back - x) as f64).abs() <= (x.abs() as f64) * 2f64.powi(-11) + 3e-8, "{x} -> {back}");
        }
    }

    #[test]
    fn gemv_f16_matches_reference_on_every_tier() {
        let mut rng = Rng::new(2);
        for (rows, cols) in [(0usize, 3usize), (1, 1), (5, 7), (64, 192), (512, 201), (9, 33)] {
            let a = to_f16(&rng.vec_f32(rows * cols, -1.0, 1.0));
            let x = rng.vec_f32(cols, -1.0, 1.0);
            let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
            let mut want = vec![0.0f64; rows];
            gemv_f16_ref(0.0, &mut want, &a, &x64, GemvDims::new(rows, cols));
            for tier in supported_tiers() {
                let mut y = vec![f32::NAN; rows];
                Kernels::for_tier(tier).unwrap().gemv_f16(0.0, &mut y, &a, &x, GemvDims::new(rows, cols)).unwrap();
                check_close(&format!("{tier} {rows}x{cols}"), &y, &want, 2e-7 * (cols as f64 + 1.0), 1e-6).unwrap();
            }
        }
        let mut y = vec![0.0; 2];
        assert!(crate::kernels().gemv_f16(0.0, &mut y, &[0; 5], &[0.0; 3], GemvDims::new(2, 3)).is_err());
    }
}
