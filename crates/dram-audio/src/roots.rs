//! Roots of a polynomial with real coefficients: Laguerre's method with
//! deflation, each root polished by Newton steps on the full polynomial.

use realfft::num_complex::Complex64;

const MAX_ITER: usize = 80;

/// Principal square root without trigonometry (`num_complex`'s goes
/// through polar form, which costs an `atan2` and a `sincos`).
fn csqrt(z: Complex64) -> Complex64 {
    let (x, y) = (z.re, z.im);
    if x == 0.0 && y == 0.0 {
        return Complex64::new(0.0, 0.0);
    }
    let r = (x * x + y * y).sqrt();
    let t = ((r + x.abs()) * 0.5).sqrt();
    if x >= 0.0 {
        Complex64::new(t, y / (2.0 * t))
    } else {
        Complex64::new(y.abs() / (2.0 * t), if y >= 0.0 { t } else { -t })
    }
}

/// Evaluates `p(x)`, `p'(x)`, `p''(x)/2` for the real polynomial
/// `p = c[0] x^m + ... + c[m]` at a complex `x`.
fn eval3(c: &[f64], x: Complex64) -> (Complex64, Complex64, Complex64) {
    let mut b = Complex64::new(c[0], 0.0);
    let mut d = Complex64::new(0.0, 0.0);
    let mut f = Complex64::new(0.0, 0.0);
    for &cj in &c[1..] {
        f = f * x + d;
        d = d * x + b;
        b = b * x + cj;
    }
    (b, d, f)
}

/// One root of `c` (degree `m = c.len() - 1 >= 1`) by Laguerre's method,
/// started at `x`.
fn laguerre(c: &[f64], mut x: Complex64) -> Complex64 {
    let m = (c.len() - 1) as f64;
    // Fractional steps that break rare limit cycles.
    const FRAC: [f64; 8] = [0.5, 0.25, 0.75, 0.13, 0.38, 0.62, 0.88, 1.0];
    for it in 1..=MAX_ITER {
        let (b, d, f) = eval3(c, x);
        let f = f * 2.0;
        if b.norm_sqr() == 0.0 {
            return x;
        }
        let g = d / b;
        let g2 = g * g;
        let h = g2 - f / b;
        let sq = csqrt((h * m - g2) * (m - 1.0));
        let (gp, gm) = (g + sq, g - sq);
        let den = if gp.norm_sqr() >= gm.norm_sqr() { gp } else { gm };
        let dx = if den.norm_sqr() > 0.0 {
            Complex64::new(m, 0.0) / den
        } else {
            Complex64::from_polar(1.0 + x.norm(), it as f64)
        };
        let x1 = x - dx;
        if dx.norm_sqr() <= 1e-28 * x1.norm_sqr().max(1e-28) {
            return x1;
        }
        x = if it % 10 == 0 { x - dx * FRAC[(it / 10) % FRAC.len()] } else { x1 };
    }
    x
}

/// Finds the `m` roots of the real polynomial `coeffs[0] x^m + ... +
/// coeffs[m]` into `roots[..m]`; `work` needs `m + 1` entries. A complex
/// root found brings its conjugate, removed together by a real quadratic
/// deflation. `hints` (possibly empty) are starting points for the
/// successive searches, e.g. the previous frame's roots; the roots come out
/// in the order they were found, so passing them back as hints follows
/// tracks. Returns `m`, or 0 when the leading coefficient is 0 or a
/// coefficient is not finite.
pub(crate) fn poly_roots(coeffs: &[f64], roots: &mut [Complex64], work: &mut [f64], hints: &[Complex64]) -> usize {
    let m = coeffs.len().saturating_sub(1);
    if m == 0 || roots.len() < m || work.len() < m + 1 || coeffs[0] == 0.0 || coeffs.iter().any(|c| !c.is_finite()) {
        return 0;
    }
    work[..=m].copy_from_slice(coeffs);
    let mut j = m; // degree of the deflated polynomial in work[..=j]
    let mut found = 0;
    while j >= 1 {
        let start = match hints.get(found) {
            Some(h) if h.re.is_finite() && h.im.is_finite() => *h,
            _ => Complex64::new(0.0, 0.0),
        };
        let x = laguerre(&work[..=j], start);
        if j >= 2 && x.im.abs() > 1e-9 * x.norm().max(1e-300) {
            // Divide by z^2 - p z - q with p = 2 Re x, q = -|x|^2.
            let (p, q) = (2.0 * x.re, -x.norm_sqr());
            let (mut b1, mut b2) = (0.0f64, 0.0f64); // b[k-1], b[k-2]
            for k in 0..=j - 2 {
                let b = work[k] + p * b1 + q * b2;
                b2 = b1;
                b1 = b;
                work[k] = b;
            }
            roots[found] = x;
            roots[found + 1] = x.conj();
            found += 2;
            j -= 2;
        } else {
            let r = x.re;
            let mut b = 0.0f64;
            for k in 0..j {
                b = work[k] + b * r;
                work[k] = b;
            }
            roots[found] = Complex64::new(r, 0.0);
            found += 1;
            j -= 1;
        }
    }
    // Polish on the original polynomial (one Newton step undoes the
    // rounding that deflation accumulated).
    for r in roots[..m].iter_mut() {
        let x = *r;
        let mut b = Complex64::new(coeffs[0], 0.0);
        let mut d = Complex64::new(0.0, 0.0);
        for &c in &coeffs[1..] {
            d = d * x + b;
            b = b * x + c;
        }
        if d.norm_sqr() > 0.0 {
            let y = x - b / d;
            if y.re.is_finite() && y.im.is_finite() {
                *r = y;
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn poly_from_roots(rs: &[Complex64]) -> Vec<f64> {
        let mut c = vec![Complex64::new(1.0, 0.0)];
        for &r in rs {
            let mut n = vec![Complex64::new(0.0, 0.0); c.len() + 1];
            for (i, &v) in c.iter().enumerate() {
                n[i] += v;
                n[i + 1] -= v * r;
            }
            c = n;
        }
        c.iter().map(|v| v.re).collect()
    }

    #[test]
    fn finds_conjugate_pairs_of_an_lpc_like_polynomial() {
        let mut want = Vec::new();
        for &(f, bw) in &[(500.0f64, 60.0), (1500.0, 90.0), (2500.0, 150.0), (3500.0, 200.0), (6000.0, 400.0)] {
            let r = (-std::f64::consts::PI * bw / 16000.0).exp();
            let th = 2.0 * std::f64::consts::PI * f / 16000.0;
            want.push(Complex64::from_polar(r, th));
            want.push(Complex64::from_polar(r, -th));
        }
        want.push(Complex64::new(0.9, 0.0));
        want.push(Complex64::new(-0.5, 0.0));
        let c = poly_from_roots(&want);
        let mut roots = vec![Complex64::new(0.0, 0.0); 12];
        let mut work = vec![0.0; 13];
        assert_eq!(poly_roots(&c, &mut roots, &mut work, &[]), 12);
        for w in &want {
            let best = roots.iter().map(|r| (r - w).norm()).fold(f64::INFINITY, f64::min);
            assert!(best < 1e-8, "root {w} missed by {best}");
        }
        // Warm-started from the roots themselves (slightly moved): same set.
        let hints: Vec<Complex64> = roots.iter().map(|r| r * 1.01).collect();
        let mut again = vec![Complex64::new(0.0, 0.0); 12];
        assert_eq!(poly_roots(&c, &mut again, &mut work, &hints), 12);
        for w in &want {
            let best = again.iter().map(|r| (r - w).norm()).fold(f64::INFINITY, f64::min);
            assert!(best < 1e-8, "warm start: root {w} missed by {best}");
        }
    }

    #[test]
    fn csqrt_matches_the_polar_form() {
        for &(x, y) in &[(4.0, 0.0), (-4.0, 0.0), (0.0, 2.0), (0.0, -2.0), (3.0, -4.0), (-3.0, 4.0), (-1e-9, -5.0)] {
            let z = Complex64::new(x, y);
            let a = csqrt(z);
            let b = z.sqrt();
            assert!((a - b).norm() < 1e-12 * (1.0 + b.norm()), "{z}: {a} vs {b}");
        }
    }

    #[test]
    fn degenerate_inputs() {
        let mut roots = vec![Complex64::new(0.0, 0.0); 4];
        let mut work = vec![0.0; 5];
        assert_eq!(poly_roots(&[0.0, 1.0, 2.0], &mut roots, &mut work, &[]), 0);
        assert_eq!(poly_roots(&[1.0, f64::NAN], &mut roots, &mut work, &[]), 0);
        assert_eq!(poly_roots(&[1.0, -2.0], &mut roots, &mut work, &[]), 1);
        assert!((roots[0].re - 2.0).abs() < 1e-12);
        // x^4 = 0: all roots at 0.
        assert_eq!(poly_roots(&[1.0, 0.0, 0.0, 0.0, 0.0], &mut roots, &mut work, &[]), 4);
        assert!(roots.iter().all(|r| r.norm() < 1e-3));
    }
}
