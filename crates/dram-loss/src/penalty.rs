//! The per-element penalty of the training loss: MODEL.md's squared error, or
//! a robust pseudo-Huber penalty (issue 9).
//!
//! ```text
//! L2:            rho(r) = r^2
//! pseudo-Huber:  rho(r) = 2 c^2 (sqrt(1 + (r/c)^2) - 1) = 2 r^2 / (s + 1),  s = sqrt(1 + (r/c)^2)
//!                rho'(r) = 2 r / s
//! ```
//!
//! with `r = pred - target` and scale `c > 0`. The pseudo-Huber penalty is
//! `r^2` for `|r| << c` and `2 c |r|` for `|r| >> c`: smooth everywhere (so
//! finite differences check it), and for small `c` close to an absolute
//! error, whose minimiser is the conditional median rather than the mean.
//! That matters for responses that come with a probability: an L2 model
//! forecasts a nod that follows its cause 85% of the time at 85% of its
//! amplitude, a median model at full amplitude.
//!
//! A [`Loss`] is a penalty and optional per-dimension weights `v[d]` (`>= 0`,
//! e.g. to weigh some joints more). The loss over a batch is the masked,
//! weighted mean of `rho`, with the same frame weights and normaliser as
//! [`crate::mse_forward`]:
//!
//! ```text
//! L = sum_{b,t} m[b,t] sum_d v[d] rho(pred[b,t,d] - target[b,t,d]) / (D sum_{b,t} m[b,t])
//! ```
//!
//! (`v = 1` without weights). An L2 loss without weights calls
//! [`crate::mse_forward`] / [`crate::mse_backward`], so its results are those
//! bit for bit.

use crate::{LossDims, ShapeError, mse_backward, mse_forward};
use dram_kernels::Real;

/// The per-element penalty `rho` (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Penalty {
    /// `r^2`: MODEL.md's L2 loss.
    #[default]
    L2,
    /// `2 c^2 (sqrt(1 + (r/c)^2) - 1)` with scale `c` (normalised units).
    PseudoHuber {
        /// The scale `c`: squared below it, absolute above it. Finite, `> 0`.
        scale: f64,
    },
}

impl Penalty {
    /// `Err` with what is wrong unless the penalty's parameters are valid.
    pub fn check(&self) -> Result<(), String> {
        match *self {
            Penalty::L2 => Ok(()),
            Penalty::PseudoHuber { scale } if scale.is_finite() && scale > 0.0 => Ok(()),
            Penalty::PseudoHuber { scale } => Err(format!("pseudo-Huber scale {scale} must be a finite number > 0")),
        }
    }

    /// A short name: `l2` or `pseudo_huber(c=0.1)` (for reports and checkpoint fingerprints).
    pub fn describe(&self) -> String {
        match self {
            Penalty::L2 => "l2".into(),
            Penalty::PseudoHuber { scale } => format!("pseudo_huber(c={scale})"),
        }
    }

    /// `rho(r)` in f64.
    pub fn value(&self, r: f64) -> f64 {
        match *self {
            Penalty::L2 => r * r,
            Penalty::PseudoHuber { scale } => {
                let s = (1.0 + (r / scale).powi(2)).sqrt();
                2.0 * r * r / (s + 1.0)
            }
        }
    }

    /// `rho'(r)` in f64.
    pub fn slope(&self, r: f64) -> f64 {
        match *self {
            Penalty::L2 => 2.0 * r,
            Penalty::PseudoHuber { scale } => 2.0 * r / (1.0 + (r / scale).powi(2)).sqrt(),
        }
    }
}

/// A penalty and optional per-dimension weights (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Loss<'a> {
    /// The per-element penalty.
    pub penalty: Penalty,
    /// `[dim]` weights `v[d]`, finite and `>= 0` (`None`: all 1).
    pub dim_weights: Option<&'a [f64]>,
}

impl Loss<'_> {
    /// `penalty` without weights.
    pub fn new(penalty: Penalty) -> Loss<'static> {
        Loss { penalty, dim_weights: None }
    }

    /// Whether this is MODEL.md's plain MSE.
    fn is_mse(&self) -> bool {
        self.penalty == Penalty::L2 && self.dim_weights.is_none()
    }

    fn check(&self, op: &'static str, dims: LossDims) -> Result<(), ShapeError> {
        self.penalty.check().map_err(|_| ShapeError::Dim {
            op,
            arg: "penalty",
            value: 0,
            requirement: "a pseudo-Huber scale that is finite and > 0",
        })?;
        if let Some(v) = self.dim_weights {
            ShapeError::check_len(op, "dim_weights", dims.dim, v.len())?;
            if let Some(i) = v.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
                return Err(ShapeError::Dim {
                    op,
                    arg: "dim_weights",
                    value: i,
                    requirement: "finite and >= 0 in every dimension (value at the index shown is not)",
                });
            }
        }
        Ok(())
    }

    fn weight(&self, d: usize) -> f64 {
        self.dim_weights.map_or(1.0, |v| v[d])
    }

    /// `sum_i v[i mod D] rho(pred_i - target_i)` in f64 over whole frames of
    /// `D = dim` values, unnormalised and unmasked: the sum behind
    /// [`loss_forward`], for callers that accumulate it over chunks. `pred`
    /// and `target` are `[n, dim]`. Errors: lengths that differ or are not
    /// whole frames, a bad dimension weight, invalid penalty parameters.
    pub fn sum<T: Real>(&self, dim: usize, pred: &[T], target: &[T]) -> Result<f64, ShapeError> {
        let op = "Loss::sum";
        let dims = LossDims::new(1, pred.len().checked_div(dim).unwrap_or(0), dim);
        self.check(op, dims)?;
        dims.check(op, pred.len(), target.len(), None::<&[T]>)?;
        Ok(self.sum_unchecked(dim, pred, target))
    }

    /// [`Loss::sum`] on checked arguments.
    fn sum_unchecked<T: Real>(&self, dim: usize, pred: &[T], target: &[T]) -> f64 {
        pred.iter()
            .zip(target)
            .enumerate()
            .map(|(i, (&p, &t))| self.weight(i % dim) * self.penalty.value((p - t).to_f64()))
            .sum()
    }
}

/// The loss `L` (see the module doc); `pred` and `target` are `[batch, time,
/// dim]`, `mask` is `[batch, time]`. Errors: wrong lengths, a bad mask or
/// dimension weight, or invalid penalty parameters.
pub fn loss_forward<T: Real>(
    loss: Loss<'_>,
    dims: LossDims,
    pred: &[T],
    target: &[T],
    mask: Option<&[T]>,
) -> Result<f64, ShapeError> {
    let op = "loss_forward";
    if loss.is_mse() {
        return mse_forward(dims, pred, target, mask);
    }
    loss.check(op, dims)?;
    dims.check(op, pred.len(), target.len(), mask)?;
    let denom = dims.denom(mask);
    if denom <= 0.0 {
        return Ok(0.0);
    }
    let mut total = 0.0f64;
    for (f, w) in dims.counted(mask) {
        let r = f * dims.dim..(f + 1) * dims.dim;
        total += w * loss.sum_unchecked(dims.dim, &pred[r.clone()], &target[r]);
    }
    Ok(total / denom)
}

/// Accumulates `dpred += dloss * dL/dpred` and, if given,
/// `dtarget += dloss * dL/dtarget` (`[batch, time, dim]` each).
#[allow(clippy::too_many_arguments)]
pub fn loss_backward<T: Real>(
    loss: Loss<'_>,
    dims: LossDims,
    pred: &[T],
    target: &[T],
    mask: Option<&[T]>,
    dloss: f64,
    dpred: &mut [T],
    mut dtarget: Option<&mut [T]>,
) -> Result<(), ShapeError> {
    let op = "loss_backward";
    if loss.is_mse() {
        return mse_backward(dims, pred, target, mask, dloss, dpred, dtarget);
    }
    loss.check(op, dims)?;
    let dt_len = dtarget.as_ref().map(|d| d.len());
    let Some(denom) = dims.backward_denom(op, pred.len(), target.len(), mask, dpred.len(), dt_len)? else {
        return Ok(());
    };
    for (f, w) in dims.counted(mask) {
        let scale = dloss * w / denom;
        for (d, i) in (f * dims.dim..(f + 1) * dims.dim).enumerate() {
            let g = T::from_f64(scale * loss.weight(d) * loss.penalty.slope((pred[i] - target[i]).to_f64()));
            dpred[i] += g;
            if let Some(dt) = dtarget.as_deref_mut() {
                dt[i] -= g;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dram_testing::{Rng, check_close, check_gradient};
    use proptest::prelude::*;

    const PH: Penalty = Penalty::PseudoHuber { scale: 0.5 };
    const L: Loss<'static> = Loss { penalty: PH, dim_weights: None };

    #[test]
    fn hand_cases() {
        // c = 0.5, r = 1.5: s = sqrt(1 + 9) = sqrt(10), rho = 2 * 0.25 (sqrt(10) - 1).
        let want = 0.5 * (10f64.sqrt() - 1.0);
        assert!((PH.value(1.5) - want).abs() < 1e-15);
        assert!((PH.slope(1.5) - 3.0 / 10f64.sqrt()).abs() < 1e-15);
        assert_eq!(PH.value(0.0), 0.0);
        // Small residuals: rho ~ r^2; large: rho ~ 2 c |r| (slope -> 2c).
        assert!((PH.value(1e-4) / 1e-8 - 1.0).abs() < 1e-6);
        assert!((PH.slope(-1e6) + 1.0).abs() < 1e-6);
        // Two frames of dim 1, errors 1.5 and 0, the second frame weighted 3: L = rho(1.5) / 4.
        let d = LossDims::new(1, 2, 1);
        let l = loss_forward(L, d, &[1.5f64, 2.0], &[0.0, 2.0], Some(&[1.0, 3.0])).unwrap();
        assert!((l - want / 4.0).abs() < 1e-15);
        let mut g = [1.0f64, 1.0];
        let mut gt = [0.0f64; 2];
        loss_backward(L, d, &[1.5f64, 2.0], &[0.0, 2.0], Some(&[1.0, 3.0]), 2.0, &mut g, Some(&mut gt)).unwrap();
        let slope = 2.0 * (3.0 / 10f64.sqrt()) / 4.0;
        assert!((g[0] - (1.0 + slope)).abs() < 1e-15 && g[1] == 1.0, "{g:?}"); // accumulated
        assert!((gt[0] + slope).abs() < 1e-15 && gt[1] == 0.0, "{gt:?}");
    }

    #[test]
    fn l2_is_the_mse_bit_for_bit() {
        let mut rng = Rng::new(4);
        let d = LossDims::new(2, 5, 3);
        let (p, y) = (rng.vec_f32(30, -2.0, 2.0), rng.vec_f32(30, -2.0, 2.0));
        let m: Vec<f32> = (0..10).map(|i| (i % 3) as f32 * 0.5).collect();
        assert_eq!(
            loss_forward(Loss::new(Penalty::L2), d, &p, &y, Some(&m)).unwrap().to_bits(),
            mse_forward(d, &p, &y, Some(&m)).unwrap().to_bits()
        );
        let (mut a, mut b) = (vec![0.5f32; 30], vec![0.5f32; 30]);
        loss_backward(Loss::new(Penalty::L2), d, &p, &y, Some(&m), 0.7, &mut a, None).unwrap();
        mse_backward(d, &p, &y, Some(&m), 0.7, &mut b, None).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn bad_parameters_and_shapes_are_errors() {
        let d = LossDims::new(1, 2, 2);
        for scale in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(Penalty::PseudoHuber { scale }.check().is_err(), "{scale}");
            let bad = Loss::new(Penalty::PseudoHuber { scale });
            let e = loss_forward(bad, d, &[0.0f32; 4], &[0.0; 4], None).unwrap_err();
            assert!(e.to_string().contains("penalty"), "{e}");
            assert!(loss_backward(bad, d, &[0.0f32; 4], &[0.0; 4], None, 1.0, &mut [0.0; 4], None).is_err());
        }
        let e = loss_forward(L, d, &[0.0f32; 4], &[0.0; 3], None).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "loss_forward", arg: "target", expected: 4, got: 3 });
        assert!(loss_backward(L, d, &[0.0f32; 4], &[0.0; 4], None, 1.0, &mut [0.0; 3], None).is_err());
        assert!(loss_forward(L, d, &[0.0f32; 4], &[0.0; 4], Some(&[1.0, -1.0])).is_err());
        for v in [&[1.0, 1.0][..], &[1.0, -1.0], &[1.0, 1.0, 1.0], &[1.0, f64::NAN]] {
            let lw = Loss { penalty: Penalty::L2, dim_weights: Some(v) };
            let e = loss_forward(lw, d, &[0.0f32; 4], &[0.0; 4], None);
            assert_eq!(e.is_ok(), v == [1.0, 1.0], "{v:?}: {e:?}");
            if let Err(e) = e {
                assert!(e.to_string().contains("dim_weights"), "{e}");
            }
        }
        // Fully masked: 0, not NaN.
        assert_eq!(loss_forward(L, d, &[1.0f32; 4], &[0.0; 4], Some(&[0.0, 0.0])).unwrap(), 0.0);
    }

    fn fd(penalty: Loss<'_>, dims: LossDims, pred: &[f64], target: &[f64], mask: Option<&[f64]>) -> Result<(), String> {
        let n = pred.len();
        let (mut dp, mut dt) = (vec![0.0; n], vec![0.0; n]);
        loss_backward(penalty, dims, pred, target, mask, 1.0, &mut dp, Some(&mut dt)).map_err(|e| e.to_string())?;
        check_gradient("dpred", |p| loss_forward(penalty, dims, p, target, mask).unwrap(), pred, &dp)?;
        check_gradient("dtarget", |t| loss_forward(penalty, dims, pred, t, mask).unwrap(), target, &dt)
    }

    proptest! {
        #[test]
        fn gradients_match_finite_differences(
            b in 1usize..4, t in 1usize..12, d in 1usize..6, masked in any::<bool>(),
            scale in 0.05f64..3.0, seed in any::<u64>(),
        ) {
            let mut rng = Rng::new(seed);
            let dims = LossDims::new(b, t, d);
            let n = b * t * d;
            let mask: Option<Vec<f64>> = masked.then(|| (0..b * t).map(|_| if rng.unit() < 0.3 { 0.0 } else { rng.uniform(0.5, 1.0) }).collect());
            let v = rng.vec(d, 0.0, 3.0);
            for penalty in [Penalty::PseudoHuber { scale }, Penalty::L2] {
                let loss = Loss { penalty, dim_weights: Some(&v) };
                fd(loss, dims, &rng.vec(n, -2.0, 2.0), &rng.vec(n, -2.0, 2.0), mask.as_deref()).map_err(TestCaseError::fail)?;
            }
            let penalty = Loss::new(Penalty::PseudoHuber { scale });
            fd(penalty, dims, &rng.vec(n, -2.0, 2.0), &rng.vec(n, -2.0, 2.0), mask.as_deref()).map_err(TestCaseError::fail)?;
        }

        #[test]
        fn f32_matches_f64(b in 0usize..4, t in 0usize..20, d in 0usize..50, scale in 0.05f64..3.0, seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let dims = LossDims::new(b, t, d);
            let n = b * t * d;
            let v = rng.vec(d, 0.0, 3.0);
            let penalty = Loss { penalty: Penalty::PseudoHuber { scale }, dim_weights: Some(&v) };
            let (p, y) = (rng.vec_f32(n, -2.0, 2.0), rng.vec_f32(n, -2.0, 2.0));
            let up = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
            let want = loss_forward(penalty, dims, &up(&p), &up(&y), None).unwrap();
            let got = loss_forward(penalty, dims, &p, &y, None).unwrap();
            prop_assert!((got - want).abs() <= 1e-6 * want.abs() + 1e-12);
            let (mut g32, mut g64) = (vec![0.0f32; n], vec![0.0f64; n]);
            loss_backward(penalty, dims, &p, &y, None, 1.0, &mut g32, None).unwrap();
            loss_backward(penalty, dims, &up(&p), &up(&y), None, 1.0, &mut g64, None).unwrap();
            check_close("dpred", &g32, &g64, 1e-9, 1e-6).map_err(TestCaseError::fail)?;
        }
    }

    #[test]
    fn gradient_check_rejects_the_mutation() {
        let mut rng = Rng::new(2);
        let dims = LossDims::new(2, 3, 2);
        let (p, y) = (rng.vec(12, -1.0, 1.0), rng.vec(12, -1.0, 1.0));
        assert!(fd(L, dims, &p, &y, None).is_ok());
        assert!(crate::mutation::with(|| fd(L, dims, &p, &y, None)).is_err());
    }

    /// `dpred` and `dtarget` of the general loss (pseudo-Huber, and L2 with
    /// dimension weights: not the MSE path) are accumulated onto what they
    /// hold: from random start values the result is the start plus the
    /// gradient from zero, exactly, with and without a mask.
    #[test]
    fn both_gradients_accumulate_onto_existing_values() {
        let mut rng = Rng::new(12);
        let dims = LossDims::new(2, 3, 4);
        let (p, y) = (rng.vec(24, -2.0, 2.0), rng.vec(24, -2.0, 2.0));
        let v = [0.5, 1.0, 2.0, 0.0];
        let mask = [1.0, 0.0, 0.5, 2.0, 1.0, 0.25];
        for loss in
            [L, Loss { penalty: Penalty::L2, dim_weights: Some(&v) }, Loss { penalty: PH, dim_weights: Some(&v) }]
        {
            for m in [None, Some(&mask[..])] {
                let (mut gp0, mut gt0) = (vec![0.0; 24], vec![0.0; 24]);
                loss_backward(loss, dims, &p, &y, m, 0.7, &mut gp0, Some(&mut gt0)).unwrap();
                let (sp, st) = (rng.vec(24, -1.0, 1.0), rng.vec(24, -1.0, 1.0));
                let (mut gp, mut gt) = (sp.clone(), st.clone());
                loss_backward(loss, dims, &p, &y, m, 0.7, &mut gp, Some(&mut gt)).unwrap();
                for i in 0..24 {
                    assert_eq!(gp[i], sp[i] + gp0[i], "{loss:?} dpred[{i}] masked {}", m.is_some());
                    assert_eq!(gt[i], st[i] + gt0[i], "{loss:?} dtarget[{i}] masked {}", m.is_some());
                }
            }
        }
    }

    /// The minimiser over a constant forecast: the mean for L2, near the
    /// median for a small pseudo-Huber scale (why the penalty exists).
    #[test]
    fn small_scale_moves_the_minimiser_to_the_median() {
        // 85% of targets at 1 (a nod), 15% at 0 (none): mean 0.85, median 1.
        let target: Vec<f64> = (0..20).map(|i| if i < 17 { 1.0 } else { 0.0 }).collect();
        let dims = LossDims::new(1, 20, 1);
        let best = |penalty: Penalty| {
            let penalty = Loss::new(penalty);
            (0..=1000).map(|i| i as f64 / 1000.0).min_by(|a, b| {
                let la = loss_forward(penalty, dims, &[*a; 20], &target, None).unwrap();
                let lb = loss_forward(penalty, dims, &[*b; 20], &target, None).unwrap();
                la.total_cmp(&lb)
            })
        };
        assert!((best(Penalty::L2).unwrap() - 0.85).abs() < 1e-9);
        assert!(best(Penalty::PseudoHuber { scale: 0.05 }).unwrap() > 0.97);
    }

    /// Dimension weights: weight 0 drops a dimension, 2 counts it twice, and
    /// with all weights 1 the result is the unweighted one.
    #[test]
    fn dim_weights_hand_case() {
        let d = LossDims::new(1, 1, 2);
        let (p, t) = ([1.0f64, 3.0], [0.0f64, 0.0]);
        for penalty in [Penalty::L2, PH] {
            let at = |v: &[f64]| loss_forward(Loss { penalty, dim_weights: Some(v) }, d, &p, &t, None).unwrap();
            let (r0, r1) = (penalty.value(1.0), penalty.value(3.0));
            assert!((at(&[0.0, 2.0]) - 2.0 * r1 / 2.0).abs() < 1e-12);
            assert!((at(&[1.0, 1.0]) - (r0 + r1) / 2.0).abs() < 1e-12);
            let mut g = [0.0f64; 2];
            loss_backward(Loss { penalty, dim_weights: Some(&[0.0, 2.0]) }, d, &p, &t, None, 1.0, &mut g, None)
                .unwrap();
            assert_eq!(g[0], 0.0);
            assert!((g[1] - penalty.slope(3.0)).abs() < 1e-12, "{g:?}");
            // The unnormalised sum over two frames: each frame's weighted sum.
            let lw = Loss { penalty, dim_weights: Some(&[0.0, 2.0]) };
            assert_eq!(lw.sum(2, &[1.0f64, 3.0, 3.0, 1.0], &[0.0; 4]).unwrap(), 2.0 * r1 + 2.0 * r0);
            assert!(lw.sum(2, &[1.0f64; 3], &[0.0; 3]).is_err(), "not whole frames");
            assert!(lw.sum(3, &[1.0f64; 3], &[0.0; 3]).is_err(), "weights of another dim");
            assert!(Loss::new(penalty).sum(2, &[1.0f64; 2], &[0.0; 4]).is_err(), "lengths differ");
        }
    }
}
