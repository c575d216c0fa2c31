//! Linear prediction by the autocorrelation method (Levinson-Durbin).

/// Autocorrelation `r[l] = sum_n x[n] x[n + l]` for `l = 0..r.len()`.
pub(crate) fn autocorrelation(x: &[f64], r: &mut [f64]) {
    let n = x.len();
    for (lag, out) in r.iter_mut().enumerate() {
        *out = if lag < n { dot4(&x[..n - lag], &x[lag..]) } else { 0.0 };
    }
}

/// Dot product in four independent lanes (so that it vectorises; the
/// summation order is fixed, so results are deterministic).
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let mut s = [0.0f64; 4];
    let mut ia = a[..n].chunks_exact(4);
    let mut ib = b[..n].chunks_exact(4);
    for (x, y) in (&mut ia).zip(&mut ib) {
        for l in 0..4 {
            s[l] += x[l] * y[l];
        }
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (x, y) in ia.remainder().iter().zip(ib.remainder()) {
        t += x * y;
    }
    t
}

/// Solves for the predictor `A(z) = 1 + a[1] z^-1 + ... + a[p] z^-p`
/// (`a[0] = 1`, `p = r.len() - 1 = a.len() - 1`) minimising the prediction
/// error for autocorrelation `r`. Returns the final error power, or `None`
/// when `r[0]` is not positive or the recursion breaks down (the signal is
/// then too close to silence or to a pure tone for this order).
pub(crate) fn levinson(r: &[f64], a: &mut [f64], tmp: &mut [f64]) -> Option<f64> {
    let p = r.len().saturating_sub(1);
    if a.len() != p + 1 || tmp.len() != p + 1 || !r[0].is_finite() || r[0] <= 0.0 {
        return None;
    }
    a.fill(0.0);
    a[0] = 1.0;
    let mut err = r[0];
    for i in 1..=p {
        let mut acc = r[i];
        for j in 1..i {
            acc += a[j] * r[i - j];
        }
        let k = -acc / err;
        if !k.is_finite() || k.abs() >= 1.0 {
            return None;
        }
        tmp[..=i].copy_from_slice(&a[..=i]);
        for j in 1..i {
            a[j] = tmp[j] + k * tmp[i - j];
        }
        a[i] = k;
        err *= 1.0 - k * k;
        if err.is_nan() || err <= 0.0 {
            return None;
        }
    }
    Some(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_an_ar2_process() {
        // x[n] = 1.3 x[n-1] - 0.8 x[n-2] + e[n]
        let mut x = vec![0.0f64; 20000];
        let mut s: u64 = 12345;
        for n in 2..x.len() {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let e = ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5;
            x[n] = 1.3 * x[n - 1] - 0.8 * x[n - 2] + e;
        }
        let mut r = [0.0; 3];
        autocorrelation(&x, &mut r);
        let (mut a, mut t) = ([0.0; 3], [0.0; 3]);
        levinson(&r, &mut a, &mut t).unwrap();
        assert!((a[1] + 1.3).abs() < 0.02 && (a[2] - 0.8).abs() < 0.02, "{a:?}");
    }

    #[test]
    fn silence_has_no_predictor() {
        let (mut a, mut t) = ([0.0; 5], [0.0; 5]);
        assert!(levinson(&[0.0; 5], &mut a, &mut t).is_none());
        assert!(levinson(&[f64::NAN; 5], &mut a, &mut t).is_none());
    }
}
