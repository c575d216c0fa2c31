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
//! caller knows it; `ln Gamma` by the Lanczos approximation (g = 7, 9 terms),
//! and `ln B(a, b)` for one large argument by Stirling's series (see `ln_beta`).
//! Accuracy against scipy is better than `1e-12` relative on the tested range.

use serde::{Deserialize, Serialize};

use crate::error::EvalError;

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
    let ln_front = a * x.ln() + b * y.ln() - ln_beta(a, b);
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        (front * beta_cf(a, b, x) / a).clamp(0.0, 1.0)
    } else {
        (1.0 - front * beta_cf(b, a, y) / b).clamp(0.0, 1.0)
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
