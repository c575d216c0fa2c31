//! The paired two-tailed Student t-test, with the t distribution computed
//! here from the regularised incomplete beta function.
//!
//! For pairs `(a_i, b_i)`, `i = 1..n`, `n >= 2`: `d_i = a_i - b_i`,
//! `dbar = mean(d)`, `s = sqrt(sum (d_i - dbar)^2 / (n - 1))`,
//! `t = dbar / (s / sqrt(n))`, `df = n - 1`, and the two-tailed p-value
//! `p = P(|T_df| >= |t|) = I_{df / (df + t^2)}(df / 2, 1 / 2)`, where
//! `I_x(a, b)` is the regularised incomplete beta function. With `s = 0`,
//! `t = 0, p = 1` if every difference is 0, else `|t| = inf, p = 0`.
//! `t` is computed from the differences divided by the largest `|d_i|` (it
//! does not depend on their scale; their squares then neither overflow nor
//! underflow); a difference that is not finite is an error naming the pair.
//!
//! `I_x(a, b)` is evaluated by its continued fraction (modified Lentz), on
//! `x < (a + 1) / (a + b + 2)` directly and otherwise through
//! `I_x(a, b) = 1 - I_{1-x}(b, a)`, with `1 - x` passed exactly where the
//! caller knows it and `ln x` taken as `log1p(-(1 - x))` near 1. For
//! `a >= 15`, `b <= 1` and `1 - x < 0.29` (the t distribution with
//! `df >= 30` and `t^2 < 0.41 df`) the lower tail is instead DiDonato and
//! Morris' asymptotic expansion in `Gamma(b, z) / Gamma(b)`,
//! `z = -(a + (b - 1) / 2) ln x` (see `inc_beta_large_a`): there `x` is
//! within `~t^2 / df` of 1 and the continued fraction, fed the rounded `x`,
//! loses a relative `~df eps / t^2` (3.5e-10 at `df = 1e6`, `t = 1.7`).
//! `ln Gamma` is the Lanczos approximation (g = 7, 9 terms), and
//! `ln B(a, b)` for one large argument Stirling's series (see `ln_beta`).
//!
//! Accuracy, measured against mpmath (40 digits) on 5,663 points with `df`
//! in `[1, 1e6]` (whole and fractional), `|t|` in `[1e-3, 50]` and
//! `p >= 1e-300`: the relative error of the two-tailed p-value is below
//! `2e-13`, and below `6e-14` for `p >= 1e-100` (scipy 1.17's
//! `2 stdtr(df, -|t|)`: `2.7e-13` and `5.5e-14` on the same points). It
//! grows with `-ln p` as the problem's own conditioning does: a relative
//! change of `t` by `eps` moves `p` by about `t^2 eps`, 3e-13 at `t = 37`.

use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// From this `a` on (with `b <= 1`), the lower tail of `I_x(a, b)` for
/// `x > 0.71` is the asymptotic expansion (`inc_beta_large_a`).
const LARGE_A: f64 = 15.0;

const LANCZOS_G: f64 = 7.0;
const LANCZOS: [f64; 9] = [
    0.999_999_999_999_809_9,
    676.520_368_121_885_1,
    -1_259.139_216_722_402_8,
    771.323_428_777_653_1,
    -176.615_029_162_140_6,
    12.507_343_278_686_905,
    -0.138_571_095_265_720_12,
    9.984_369_578_019_572e-6,
    1.505_632_735_149_311_6e-7,
];

/// `ln Gamma(x)` for `x > 0` (Lanczos; reflection below 0.5).
pub fn ln_gamma(x: f64) -> f64 {
    if x < 0.5 {
        // Gamma(x) Gamma(1 - x) = pi / sin(pi x).
        let s = (std::f64::consts::PI * x).sin().abs();
        return (std::f64::consts::PI / s).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = LANCZOS[0];
    for (i, c) in LANCZOS.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    let t = x + LANCZOS_G + 0.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Stirling's correction `ln Gamma(x) - [(x - 1/2) ln x - x + ln(2 pi) / 2]`
/// for `x >= 10` (error below `1e-17`).
fn stirling_delta(x: f64) -> f64 {
    let r = 1.0 / x;
    let r2 = r * r;
    r * (1.0 / 12.0 - r2 * (1.0 / 360.0 - r2 * (1.0 / 1260.0 - r2 * (1.0 / 1680.0 - r2 / 1188.0))))
}

/// `ln B(a, b) = ln Gamma(a) + ln Gamma(b) - ln Gamma(a + b)`. When the larger
/// argument `g` is at least 10 and the other `s` is small,
/// `ln Gamma(g + s) - ln Gamma(g) = s ln g + (g + s - 1/2) log1p(s / g) - s +
/// delta(g + s) - delta(g)` avoids the cancellation of two huge `ln Gamma`s
/// (which costs `1e-10` relative at `g = 5e4`).
fn ln_beta(a: f64, b: f64) -> f64 {
    let (g, s) = if a >= b { (a, b) } else { (b, a) };
    if g < 10.0 || s >= 10.0 {
        return ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b);
    }
    let d = s * g.ln() + (g + s - 0.5) * (s / g).ln_1p() - s + stirling_delta(g + s) - stirling_delta(g);
    ln_gamma(s) - d
}

/// `Gamma(b, z) / (e^-z z^b)` by Legendre's continued fraction (modified
/// Lentz), for `0 < b <= 1` and `z >= 1`, where it converges quickly.
fn upper_gamma_cf(b: f64, z: f64) -> f64 {
    const TINY: f64 = 1e-300;
    const MAX_ITER: usize = 10_000;
    let mut bn = z + 1.0 - b;
    let mut c = 1.0 / TINY;
    let mut d = 1.0 / bn;
    let mut h = d;
    for i in 1..=MAX_ITER {
        let i = i as f64;
        let an = -i * (i - b);
        bn += 2.0;
        d = an * d + bn;
        if d.abs() < TINY {
            d = TINY;
        }
        c = bn + an / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < f64::EPSILON {
            break;
        }
    }
    h
}

/// `I_x(a, b)` for `a >= 15`, `b <= 1`, given `ln x`, by the asymptotic
/// expansion of DiDonato and Morris (1992, TOMS 708 `BGRAT`; DLMF 8.17.22):
/// with `nu = a + (b - 1) / 2`, `z = -nu ln x`,
/// `I_x(a, b) = Gamma(a + b) / (Gamma(a) nu^b) e^-z z^b / Gamma(b) sum_n d_n J_n`,
/// `J_0 = Gamma(b, z) / (e^-z z^b)` (the continued fraction), `J_n` and
/// `d_n` by their recurrences in `1 / (4 nu^2)` and `(ln x)^2 / 4`.
/// `None` where it does not apply (`z < 1`) or does not converge in 30 terms;
/// the caller then uses the continued fraction.
fn inc_beta_large_a(a: f64, b: f64, ln_x: f64) -> Option<f64> {
    const TERMS: usize = 30;
    let bm1 = b - 1.0;
    let nu = a + 0.5 * bm1;
    let z = -nu * ln_x;
    if !(z >= 1.0 && z.is_finite()) {
        return None;
    }
    let v = 0.25 / (nu * nu);
    let t2 = 0.25 * ln_x * ln_x;
    let mut j = upper_gamma_cf(b, z);
    let mut sum = j;
    // `pw` = t2^(n-1); `c[n-1]` = 1 / (2n + 1)!; `d[n-1]` = d_n.
    let mut pw = 1.0;
    let mut c = [0.0f64; TERMS];
    let mut d = [0.0f64; TERMS];
    let mut cn = 1.0;
    for n in 1..=TERMS {
        let n2 = 2.0 * (n - 1) as f64;
        let bp2n = b + n2;
        j = (bp2n * (bp2n + 1.0) * j + (z + bp2n + 1.0) * pw) * v;
        pw *= t2;
        cn /= (n2 + 2.0) * (n2 + 3.0);
        c[n - 1] = cn;
        let mut s = 0.0;
        let mut coef = b - n as f64;
        for i in 1..n {
            s += coef * c[i - 1] * d[n - i - 1];
            coef += b;
        }
        d[n - 1] = bm1 * cn + s / n as f64;
        let dj = d[n - 1] * j;
        sum += dj;
        if sum <= 0.0 {
            return None;
        }
        if dj.abs() <= 1e-17 * sum {
            // ln[e^-z z^b / Gamma(b) * Gamma(a + b) / (Gamma(a) nu^b)], with
            // ln(Gamma(a) / Gamma(a + b)) = ln B(a, b) - ln Gamma(b).
            let ln_u = -z + b * z.ln() - ln_beta(a, b) - b * nu.ln();
            return Some(ln_u.exp() * sum);
        }
    }
    None
}

/// The continued fraction of `I_x(a, b)` (Numerical Recipes' `betacf`, modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    const EPS: f64 = 1e-16;
    const MAX_ITER: usize = 200_000;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    // One Lentz step with the partial numerator `aa`: updates `d` and `c`
    // and returns the factor `d c` of `h`.
    let mut step = |aa: f64| {
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        d * c
    };
    for m in 1..=MAX_ITER {
        let m = m as f64;
        let m2 = 2.0 * m;
        h *= step(m * (b - m) * x / ((qam + m2) * (a + m2)));
        let del = step(-(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)));
        h *= del;
        if (del - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

/// `I_x(a, b)` with `y = 1 - x` given separately (exact for the caller's
/// complement), `a, b > 0`, `x` in `[0, 1]`.
fn inc_beta_xy(x: f64, y: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if y <= 0.0 {
        return 1.0;
    }
    // ln x and ln y from the smaller of the two (near 1, `x.ln()` of a
    // rounded `x` costs an absolute `eps`, times `a` in the exponent).
    let ln_x = if x > 0.5 { (-y).ln_1p() } else { x.ln() };
    let ln_y = if y > 0.5 { (-x).ln_1p() } else { y.ln() };
    let ln_front = a * ln_x + b * ln_y - ln_beta(a, b);
    if x < (a + 1.0) / (a + b + 2.0) {
        if a >= LARGE_A
            && b <= 1.0
            && y < 0.29
            && let Some(v) = inc_beta_large_a(a, b, ln_x)
        {
            return v.clamp(0.0, 1.0);
        }
        (ln_front.exp() * beta_cf(a, b, x) / a).clamp(0.0, 1.0)
    } else {
        (1.0 - ln_front.exp() * beta_cf(b, a, y) / b).clamp(0.0, 1.0)
    }
}

/// The regularised incomplete beta function `I_x(a, b)`, `a, b > 0`,
/// `x` clamped to `[0, 1]`; NaN for non-positive or non-finite parameters.
pub fn regularized_incomplete_beta(x: f64, a: f64, b: f64) -> f64 {
    if !(a > 0.0 && b > 0.0 && a.is_finite() && b.is_finite()) || x.is_nan() {
        return f64::NAN;
    }
    let x = x.clamp(0.0, 1.0);
    inc_beta_xy(x, 1.0 - x, a, b)
}

/// `P(|T| >= |t|)` for Student's t with `df > 0` degrees of freedom
/// (the two-tailed p-value of `t`).
pub fn student_t_two_tailed(t: f64, df: f64) -> f64 {
    if df.is_nan() || df <= 0.0 || t.is_nan() {
        return f64::NAN;
    }
    if t.is_infinite() {
        return 0.0;
    }
    let t2 = t * t;
    inc_beta_xy(df / (df + t2), t2 / (df + t2), 0.5 * df, 0.5)
}

/// The CDF `P(T <= t)` of Student's t with `df > 0` degrees of freedom.
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * student_t_two_tailed(t, df);
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The result of a paired t-test of `a` against `b`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TTest {
    /// Number of pairs.
    pub n: usize,
    /// Mean of `a`.
    pub mean_a: f64,
    /// Mean of `b`.
    pub mean_b: f64,
    /// Mean of `a - b`.
    pub mean_diff: f64,
    /// Sample standard deviation of `a - b` (divisor `n - 1`).
    pub sd_diff: f64,
    /// The t statistic; `None` when it is infinite (`sd_diff = 0` with a
    /// non-zero mean difference; its sign is that of `mean_diff`).
    pub t: Option<f64>,
    /// Degrees of freedom `n - 1`.
    pub df: f64,
    /// The two-tailed p-value.
    pub p_value: f64,
}

/// The paired two-tailed t-test of `a` against `b` (see the module documentation).
pub fn paired_t_test(a: &[f64], b: &[f64]) -> Result<TTest, EvalError> {
    if a.len() != b.len() {
        return Err(EvalError::Mismatch(format!(
            "a paired t-test needs samples of equal size, got {} and {}",
            a.len(),
            b.len()
        )));
    }
    let n = a.len();
    if n < 2 {
        return Err(EvalError::Mismatch(format!("a paired t-test needs at least 2 pairs, got {n}")));
    }
    if let Some(i) = a.iter().zip(b).position(|(x, y)| !(x.is_finite() && y.is_finite())) {
        return Err(EvalError::Mismatch(format!("pair {i} of the t-test is not finite")));
    }
    let nf = n as f64;
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    if let Some(i) = d.iter().position(|v| !v.is_finite()) {
        return Err(EvalError::Mismatch(format!("pair {i} of the t-test: its difference a - b is not finite")));
    }
    // t does not depend on the scale of the differences: they are divided
    // by the largest so that their squares neither overflow nor underflow.
    let scale = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let scale = if scale > 0.0 { scale } else { 1.0 };
    let mean_s = d.iter().map(|v| v / scale).sum::<f64>() / nf;
    let ss = d.iter().map(|v| (v / scale - mean_s) * (v / scale - mean_s)).sum::<f64>();
    let sd_s = (ss / (nf - 1.0)).sqrt();
    let (mean_diff, sd_diff) = (mean_s * scale, sd_s * scale);
    let df = nf - 1.0;
    let (t, p_value) = if sd_s == 0.0 {
        if mean_s == 0.0 { (Some(0.0), 1.0) } else { (None, 0.0) }
    } else {
        let t = mean_s / (sd_s / nf.sqrt());
        (Some(t), student_t_two_tailed(t, df))
    };
    Ok(TTest {
        n,
        mean_a: a.iter().sum::<f64>() / nf,
        mean_b: b.iter().sum::<f64>() / nf,
        mean_diff,
        sd_diff,
        t,
        df,
        p_value,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    #[test]
    fn ln_gamma_known_values() {
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-14);
        // ln (n-1)! for integers.
        let mut fact = 1.0f64;
        for n in 1..25 {
            let want = fact.ln();
            assert!((ln_gamma(n as f64) - want).abs() < 1e-13 * want.abs().max(1.0), "n {n}");
            fact *= n as f64;
        }
        // scipy.special.gammaln
        assert!(rel(ln_gamma(10.3), 13.482036786138359) < 1e-14);
        assert!(rel(ln_gamma(1e-3), 6.907178885383853) < 1e-13);
        assert!(rel(ln_gamma(171.5), 709.1431630309283) < 1e-14);
    }

    #[test]
    fn ln_beta_both_branches_agree() {
        // B(a, 1) = 1 / a exactly; the Stirling branch against the Lanczos one where both are accurate.
        for &a in &[0.5, 3.0, 12.0, 250.0, 5e4] {
            assert!((ln_beta(a, 1.0) + a.ln()).abs() < 1e-12 * a.ln().abs().max(1.0), "a {a}");
        }
        for &(a, b) in &[(10.0, 0.5), (37.5, 2.0), (0.5, 80.0)] {
            let lanczos = ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b);
            assert!((ln_beta(a, b) - lanczos).abs() < 1e-12, "{a} {b}");
        }
    }

    #[test]
    fn incomplete_beta_closed_forms_and_scipy() {
        for &x in &[0.0, 0.05, 0.3, 0.5, 0.77, 0.99, 1.0] {
            for &a in &[0.5, 1.0, 2.0, 7.5] {
                // I_x(a, 1) = x^a; I_x(1, b) = 1 - (1 - x)^b.
                assert!((regularized_incomplete_beta(x, a, 1.0) - x.powf(a)).abs() < 1e-13, "x {x} a {a}");
                assert!((regularized_incomplete_beta(x, 1.0, a) - (1.0 - (1.0 - x).powf(a))).abs() < 1e-13);
            }
        }
        for &a in &[0.5, 3.0, 40.0, 1000.0] {
            assert!((regularized_incomplete_beta(0.5, a, a) - 0.5).abs() < 1e-13);
        }
        // scipy.special.betainc(a, b, x)
        assert!(rel(regularized_incomplete_beta(0.3, 2.5, 3.5), 0.29675298929566646) < 1e-12);
        assert!(rel(regularized_incomplete_beta(0.01, 50.0, 0.5), 7.998227417904836e-102) < 1e-10);
        assert!(rel(regularized_incomplete_beta(0.999, 5000.0, 0.5), 0.0015615791602892836) < 1e-10);
        assert!(rel(regularized_incomplete_beta(0.7, 1e-3, 2.0), 0.9999432816736044) < 1e-12);
        assert!(regularized_incomplete_beta(0.5, 0.0, 1.0).is_nan());
        assert!(regularized_incomplete_beta(f64::NAN, 1.0, 1.0).is_nan());
    }

    #[test]
    fn student_t_closed_forms() {
        for &t in &[0.0f64, 0.1, 1.0, 2.5, 12.0, 300.0] {
            // df = 1 (Cauchy): p = 1 - 2 atan(|t|) / pi; df = 2: p = 1 - |t| / sqrt(2 + t^2).
            let cauchy = 1.0 - 2.0 * t.atan() / std::f64::consts::PI;
            assert!((student_t_two_tailed(t, 1.0) - cauchy).abs() < 1e-13, "t {t}");
            let two = 1.0 - t / (2.0 + t * t).sqrt();
            assert!((student_t_two_tailed(-t, 2.0) - two).abs() < 1e-13);
        }
        assert_eq!(student_t_two_tailed(1.0, 1.0), 0.5);
        assert_eq!(student_t_two_tailed(f64::INFINITY, 3.0), 0.0);
        assert!(student_t_two_tailed(1.0, 0.0).is_nan());
    }

    #[test]
    fn student_t_table_values() {
        // Published critical values (two-tailed 5 % and 1 %), here to the
        // digits of scipy.stats.t.ppf: df 10 -> 2.228138851986274,
        // df 30 -> 2.0422724563012378 (5 %), df 5 -> 4.032142983555228 (1 %).
        assert!((student_t_two_tailed(2.228138851986274, 10.0) - 0.05).abs() < 1e-13);
        assert!((student_t_two_tailed(2.0422724563012378, 30.0) - 0.05).abs() < 1e-13);
        assert!((student_t_two_tailed(4.032142983555228, 5.0) - 0.01).abs() < 1e-13);
        // The three-digit table entries give p within the table's rounding.
        assert!((student_t_two_tailed(2.228, 10.0) - 0.05).abs() < 1e-4);
        assert!((student_t_two_tailed(12.706, 1.0) - 0.05).abs() < 1e-4);
        // 2 * scipy.stats.t.sf(|t|, df) and scipy.stats.t.cdf(t, df).
        let cases = [
            (2.0, 10.0, 0.07338803477074037, 0.9633059826146299),
            (2.5, 7.0, 0.04099221858575289, 0.9795038907071235),
            (0.3, 3.0, 0.783763292039919, 0.6081183539800405),
            (10.0, 4.0, 0.000562003622715991, 0.999718998188642),
            (1.5, 1000.0, 0.13393003882208626, 0.9330349805889568),
            (3.0, 100000.0, 0.0027004608840647234, 0.9986497695579677),
            (-1.2, 15.0, 0.24874978738802267, 0.12437489369401133),
            (2.0, 0.5, 0.4455148901831313, 0.7772425549084343),
            (40.0, 3.0, 3.4380680789158506e-05, 0.9999828096596054),
        ];
        for (t, df, p, cdf) in cases {
            assert!(rel(student_t_two_tailed(t, df), p) < 1e-12, "t {t} df {df}: {}", student_t_two_tailed(t, df));
            assert!(rel(student_t_cdf(t, df), cdf) < 1e-12, "cdf t {t} df {df}");
        }
    }

    /// `I_x(df / 2, 1 / 2)` by mpmath (40 digits) at `x = df / (df + t^2)`
    /// of the exact f64 `t` and `df`, rounded to f64 (scipy 1.17's
    /// `2 stdtr(df, -t)` agrees to `1.1e-13`): `(t, df, p)`, the grid
    /// `df x |t|` without the points where `p < 1e-300`.
    const P_REFERENCE: [(f64, f64, f64); 138] = [
        (0.001, 1.0, 0.9993633804398389),
        (0.3, 1.0, 0.8144528418445153),
        (1.2, 1.0, 0.4422841232473911),
        (1.7, 1.0, 0.33850605466066536),
        (2.2, 1.0, 0.2715994975601837),
        (3.0, 1.0, 0.20483276469913345),
        (6.0, 1.0, 0.10513691342250686),
        (12.0, 1.0, 0.05292935211917975),
        (25.0, 1.0, 0.025451222695983662),
        (37.0, 1.0, 0.017201752210866308),
        (50.0, 1.0, 0.012730698201945593),
        (0.001, 2.5, 0.9992763827207849),
        (0.3, 2.5, 0.7873423714951973),
        (1.2, 2.5, 0.33143883766587756),
        (1.7, 2.5, 0.20561221715988384),
        (2.2, 2.5, 0.13291398541966903),
        (3.0, 2.5, 0.07257609554903184),
        (6.0, 2.5, 0.0152817298855229),
        (12.0, 2.5, 0.002836215030078324),
        (25.0, 2.5, 0.00045859385474060753),
        (37.0, 2.5, 0.00017246037445289408),
        (50.0, 2.5, 8.130495084958721e-05),
        (0.001, 10.0, 0.999221783374741),
        (0.3, 10.0, 0.7703206075657986),
        (1.2, 10.0, 0.2577963007243057),
        (1.7, 10.0, 0.1199693459090204),
        (2.2, 10.0, 0.05244106844935315),
        (3.0, 10.0, 0.013343655022569578),
        (6.0, 10.0, 0.0001321088603547856),
        (12.0, 10.0, 2.921408824769987e-07),
        (25.0, 10.0, 2.399392760063341e-10),
        (37.0, 10.0, 4.949890965397113e-12),
        (50.0, 10.0, 2.47431032930268e-13),
        (0.001, 29.0, 0.9992089629783623),
        (0.3, 29.0, 0.7663170933289678),
        (1.2, 29.0, 0.23985112726462537),
        (1.7, 29.0, 0.09983379148846938),
        (2.2, 29.0, 0.035926759150682636),
        (3.0, 29.0, 0.0054991921339034066),
        (6.0, 29.0, 1.5927908426174665e-06),
        (12.0, 29.0, 9.06070833313718e-13),
        (25.0, 29.0, 3.589984472170515e-21),
        (37.0, 29.0, 5.836741128543556e-26),
        (50.0, 29.0, 1.0748623985572457e-29),
        (0.001, 30.0, 0.9992087357664851),
        (0.3, 30.0, 0.7662461052843528),
        (1.2, 30.0, 0.2395303508896624),
        (1.7, 30.0, 0.09947787558851688),
        (2.2, 30.0, 0.03564843999683578),
        (3.0, 30.0, 0.005389964065651946),
        (6.0, 30.0, 1.3942768767204743e-06),
        (12.0, 30.0, 5.580185415199256e-13),
        (25.0, 30.0, 1.2091822381287026e-21),
        (37.0, 30.0, 1.3605806291419865e-26),
        (50.0, 30.0, 1.8715417659222714e-30),
        (0.001, 31.0, 0.9992085231464964),
        (0.3, 31.0, 0.7661796750110287),
        (1.2, 31.0, 0.2392300850483051),
        (1.7, 31.0, 0.09914485827904662),
        (2.2, 31.0, 0.035388510901398905),
        (3.0, 31.0, 0.005288746688991352),
        (6.0, 31.0, 1.2270961952866998e-06),
        (12.0, 31.0, 3.47792680041974e-13),
        (25.0, 31.0, 4.1372866662881924e-22),
        (37.0, 31.0, 3.2243628435323987e-27),
        (50.0, 31.0, 3.3139692338600494e-31),
        (0.001, 150.0, 0.9992034442630517),
        (0.3, 150.0, 0.764592494388359),
        (1.2, 150.0, 0.23203119430245006),
        (1.7, 150.0, 0.09120351313699825),
        (2.2, 150.0, 0.029336717806518465),
        (3.0, 150.0, 0.0031622766083229162),
        (6.0, 150.0, 1.4189209013246685e-08),
        (12.0, 150.0, 1.1118086554433662e-23),
        (25.0, 150.0, 2.3356895275959503e-55),
        (37.0, 150.0, 2.6634629400142638e-77),
        (50.0, 150.0, 1.9456116761595474e-95),
        (0.001, 1000.0, 0.9992023150184527),
        (0.3, 1000.0, 0.7642395041672441),
        (1.2, 1000.0, 0.23042355232446707),
        (1.7, 1000.0, 0.08944188695924005),
        (2.2, 1000.0, 0.028035025326697886),
        (3.0, 1000.0, 0.0027667090442381925),
        (6.0, 1000.0, 2.755369173377469e-09),
        (12.0, 1000.0, 4.324057386774527e-31),
        (25.0, 1000.0, 1.5203541383321278e-107),
        (37.0, 1000.0, 1.7300788809913061e-189),
        (50.0, 1000.0, 2.758672412325165e-274),
        (0.001, 10000.0, 0.9992021355190525),
        (0.3, 10000.0, 0.7641833912293323),
        (1.2, 10000.0, 0.23016776851689913),
        (1.7, 10000.0, 0.08916202272770504),
        (2.2, 10000.0, 0.02782968632673508),
        (3.0, 10000.0, 0.0027064481899976662),
        (6.0, 10000.0, 2.0416184729226155e-09),
        (12.0, 10000.0, 5.979779607811325e-33),
        (25.0, 10000.0, 7.443343762919751e-134),
        (37.0, 10000.0, 5.622631235279516e-281),
        (0.001, 50000.0, 0.9992021195615927),
        (0.3, 50000.0, 0.7641784027569097),
        (1.2, 50000.0, 0.23014502618050803),
        (1.7, 50000.0, 0.08913714497790576),
        (2.2, 50000.0, 0.027811452899559705),
        (3.0, 50000.0, 0.002701125791954043),
        (6.0, 50000.0, 1.986703524693797e-09),
        (12.0, 50000.0, 3.94597789171026e-33),
        (25.0, 50000.0, 4.2678204854892755e-137),
        (37.0, 50000.0, 1.1524139532427809e-295),
        (0.001, 100000.0, 0.9992021175668878),
        (0.3, 100000.0, 0.7641777791903377),
        (1.2, 100000.0, 0.2301421833196119),
        (1.7, 100000.0, 0.08913403524866291),
        (2.2, 100000.0, 0.02780917393906074),
        (3.0, 100000.0, 0.002700460884064719),
        (6.0, 100000.0, 1.9799294556017627e-09),
        (12.0, 100000.0, 3.744505811956351e-33),
        (25.0, 100000.0, 1.621776555207064e-137),
        (37.0, 100000.0, 1.197462824342466e-297),
        (0.001, 300000.0, 0.9992021162370818),
        (0.3, 300000.0, 0.7641773634783613),
        (1.2, 300000.0, 0.23014028807051493),
        (1.7, 300000.0, 0.08913196209453762),
        (2.2, 300000.0, 0.027807654658969748),
        (3.0, 300000.0, 0.0027000176605188808),
        (6.0, 300000.0, 1.975424470081029e-09),
        (12.0, 300000.0, 3.6157375986681046e-33),
        (25.0, 300000.0, 8.470514006277989e-138),
        (37.0, 300000.0, 5.445805870242962e-299),
        (0.001, 1000000.0, 0.9992021157716491),
        (0.3, 1000000.0, 0.7641772179789942),
        (1.2, 1000000.0, 0.23013962473172456),
        (1.7, 1000000.0, 0.08913123649034876),
        (2.2, 1000000.0, 0.02780712291602385),
        (3.0, 1000000.0, 0.002699862541421797),
        (6.0, 1000000.0, 1.9738498123544347e-09),
        (12.0, 1000000.0, 3.57168512476509e-33),
        (25.0, 1000000.0, 6.742358167543674e-138),
        (37.0, 1000000.0, 1.8299730861802262e-299),
    ];

    #[test]
    fn p_values_hold_the_documented_bound_over_df_and_t() {
        // The module's bound: 2e-13 relative, 6e-14 for p >= 1e-100. The
        // continued fraction alone, fed the rounded x = df / (df + t^2),
        // was off by 3.5e-10 at df = 1e6 and t = 1.7.
        for (t, df, p) in P_REFERENCE {
            let e = rel(student_t_two_tailed(t, df), p);
            assert!(
                e < if p >= 1e-100 { 6e-14 } else { 2e-13 },
                "t {t} df {df}: {} vs {p} ({e:.1e})",
                student_t_two_tailed(t, df)
            );
            assert_eq!(student_t_two_tailed(-t, df), student_t_two_tailed(t, df));
        }
    }

    #[test]
    fn paired_test_on_students_sleep_data() {
        // Cushny and Peebles' sleep data as published by Student (1908); R's
        // `t.test(extra ~ group, data = sleep, paired = TRUE)` reports
        // t = -4.0621, df = 9, p-value = 0.002833.
        let g1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0];
        let g2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4];
        let r = paired_t_test(&g1, &g2).unwrap();
        assert_eq!(r.n, 10);
        assert_eq!(r.df, 9.0);
        assert!((r.t.unwrap() + 4.062127683382037).abs() < 1e-12);
        assert!(rel(r.p_value, 0.002832890197384273) < 1e-10);
        assert!((r.mean_diff + 1.58).abs() < 1e-12);
        // Swapping the samples flips t and keeps p.
        let s = paired_t_test(&g2, &g1).unwrap();
        assert_eq!(s.p_value, r.p_value);
        assert!((s.t.unwrap() - 4.062127683382037).abs() < 1e-12);
    }

    #[test]
    fn degenerate_pairs() {
        let r = paired_t_test(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((r.t, r.p_value), (Some(0.0), 1.0));
        let r = paired_t_test(&[2.0, 3.0, 4.0], &[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((r.t, r.p_value), (None, 0.0));
        assert!(paired_t_test(&[1.0], &[2.0]).unwrap_err().to_string().contains("at least 2"));
        assert!(paired_t_test(&[1.0, 2.0], &[2.0]).is_err());
        assert!(paired_t_test(&[1.0, f64::NAN], &[2.0, 1.0]).unwrap_err().to_string().contains("pair 1"));
    }

    #[test]
    fn the_test_does_not_depend_on_the_scale_of_the_differences() {
        // scipy.stats.ttest_rel([1, 1.1, 0.9], [0, 0, 0]): t = 17.320508075688767,
        // p = 0.003316758722356862. The same differences times 1e200 or
        // 1e-200 are the same test: their squares overflowed (sd = inf, t = 0,
        // p = 1) or underflowed (sd = 0, "infinite" t, p = 0).
        for scale in [1.0, 1e200, 1e-200] {
            let a = [1.0 * scale, 1.1 * scale, 0.9 * scale];
            let r = paired_t_test(&a, &[0.0; 3]).unwrap();
            assert!(rel(r.t.unwrap(), 17.320508075688767) < 1e-12, "scale {scale}: {r:?}");
            assert!(rel(r.p_value, 0.003316758722356862) < 1e-10, "scale {scale}: {r:?}");
            assert!(rel(r.mean_diff, scale) < 1e-12 && rel(r.sd_diff, 0.1 * scale) < 1e-12, "scale {scale}: {r:?}");
        }
        // Finite samples whose difference overflows: an error naming the pair, not p = NaN.
        let e = paired_t_test(&[1.0, 1e308, 2.0], &[0.0, -1e308, 1.0]).unwrap_err().to_string();
        assert!(e.contains("pair 1"), "{e}");
        // A constant difference that is not a whole number is still exactly zero variance.
        let r = paired_t_test(&[1.1, 2.1, 3.1], &[1.0, 2.0, 3.0]).unwrap();
        assert!(r.sd_diff < 1e-15 && r.p_value < 1e-12, "{r:?}");
    }
}
