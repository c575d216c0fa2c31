//! Test support shared by the dram crates (a dev-dependency only; never a
//! dependency of a library's normal build): a seeded PRNG, `atol + rtol*|ref|`
//! comparisons that report the first mismatch, central finite differences
//! in f64 for gradient checks, and a counting allocator ([`alloc`]).
//!
//! Must not depend on any other crate.

pub mod alloc;

/// SplitMix64: small, fast, and stable across versions of everything else.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in `lo..=hi`.
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.next_u64() % ((hi - lo + 1) as u64)) as usize
    }

    /// A standard normal sample (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.unit().max(1e-300);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }

    /// `n` values uniform in `[lo, hi)`, as f64.
    pub fn vec(&mut self, n: usize, lo: f64, hi: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform(lo, hi)).collect()
    }

    /// `n` values uniform in `[lo, hi)`, as f32.
    pub fn vec_f32(&mut self, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| self.uniform(lo as f64, hi as f64) as f32).collect()
    }

    /// `n` small integers in `lo..=hi`, as f64 (for exactly representable hand cases).
    pub fn ints(&mut self, n: usize, lo: i64, hi: i64) -> Vec<f64> {
        (0..n).map(|_| (lo + (self.next_u64() % ((hi - lo + 1) as u64)) as i64) as f64).collect()
    }
}

/// Checks `|got - want| <= atol + rtol * |want|` elementwise; the error names
/// `what`, the first failing index and both values. NaN never passes.
pub fn check_close<A: Copy + Into<f64>, B: Copy + Into<f64>>(
    what: &str,
    got: &[A],
    want: &[B],
    atol: f64,
    rtol: f64,
) -> Result<(), String> {
    if got.len() != want.len() {
        return Err(format!("{what}: length {} but reference has {}", got.len(), want.len()));
    }
    let mut worst: Option<(usize, f64, f64, f64)> = None;
    for (i, (&g, &w)) in got.iter().zip(want.iter()).enumerate() {
        let (g, w): (f64, f64) = (g.into(), w.into());
        let tol = atol + rtol * w.abs();
        let err = (g - w).abs();
        let bad = err.is_nan() || err > tol || g.is_nan() != w.is_nan();
        if bad {
            let excess = if err.is_nan() { f64::INFINITY } else { err / tol };
            if worst.is_none_or(|(_, _, _, e)| excess > e) {
                worst = Some((i, g, w, excess));
            }
        }
    }
    match worst {
        None => Ok(()),
        Some((i, g, w, _)) => Err(format!(
            "{what}[{i}]: got {g:e}, want {w:e} (|diff| = {:e} > atol {atol:e} + rtol {rtol:e} * |want|)",
            (g - w).abs()
        )),
    }
}

/// Central finite differences of a scalar function in f64:
/// `(f(x + eps e_i) - f(x - eps e_i)) / (2 eps)` for every coordinate `i`.
pub fn central_diff(mut f: impl FnMut(&[f64]) -> f64, x: &[f64], eps: f64) -> Vec<f64> {
    let mut x = x.to_vec();
    let mut g = vec![0.0; x.len()];
    for i in 0..x.len() {
        let orig = x[i];
        x[i] = orig + eps;
        let fp = f(&x);
        x[i] = orig - eps;
        let fm = f(&x);
        x[i] = orig;
        g[i] = (fp - fm) / (2.0 * eps);
    }
    g
}

/// The finite-difference step and tolerances used for f64 gradient checks,
/// after PyTorch's `gradcheck` (eps 1e-6, atol 1e-5, rtol 1e-3).
pub const FD_EPS: f64 = 1e-6;
/// Absolute tolerance of f64 gradient checks.
pub const FD_ATOL: f64 = 1e-5;
/// Relative tolerance of f64 gradient checks.
pub const FD_RTOL: f64 = 1e-3;

/// Checks an analytic gradient against central differences of `f` at `x`.
pub fn check_gradient(what: &str, f: impl FnMut(&[f64]) -> f64, x: &[f64], analytic: &[f64]) -> Result<(), String> {
    let numeric = central_diff(f, x, FD_EPS);
    check_close(what, analytic, &numeric, FD_ATOL, FD_RTOL)
}

/// `sum(a * b)`: the scalar loss `<w, y>` used to turn a vector output into a
/// scalar for gradient checks (its gradient with respect to `y` is `w`).
pub fn weighted_sum(a: &[f64], w: &[f64]) -> f64 {
    a.iter().zip(w).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_deterministic_and_in_range() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        for _ in 0..1000 {
            let x = a.uniform(-2.0, 3.0);
            assert_eq!(x, b.uniform(-2.0, 3.0));
            assert!((-2.0..3.0).contains(&x));
            let k = a.int(3, 5);
            b.int(3, 5);
            assert!((3..=5).contains(&k));
        }
    }

    #[test]
    fn check_close_rejects_nan_and_far_values() {
        assert!(check_close("x", &[1.0f64], &[1.0 + 1e-9], 1e-8, 0.0).is_ok());
        assert!(check_close("x", &[f64::NAN], &[1.0f64], 1.0, 1.0).is_err());
        let e = check_close("x", &[1.0f64, 2.0], &[1.0f64, 2.5], 1e-3, 1e-3).unwrap_err();
        assert!(e.starts_with("x[1]"), "{e}");
        assert!(check_close("x", &[1.0f64], &[1.0f64, 2.0], 1.0, 1.0).is_err());
    }

    #[test]
    fn central_diff_of_a_cubic() {
        let g = central_diff(|x| x[0].powi(3) + 2.0 * x[1], &[2.0, 5.0], 1e-5);
        assert!((g[0] - 12.0).abs() < 1e-6 && (g[1] - 2.0).abs() < 1e-6);
        assert!(check_gradient("cubic", |x| x[0].powi(3), &[2.0], &[12.0]).is_ok());
        assert!(check_gradient("cubic", |x| x[0].powi(3), &[2.0], &[12.1]).is_err());
    }
}
