//! The L2 training loss of MODEL.md: mean squared error over frames,
//! dimensions and batch, in normalised space, with an optional per-frame mask
//! (for padded windows).
//!
//! ```text
//! L = sum_{b,t} m[b,t] sum_d (pred[b,t,d] - target[b,t,d])^2 / (D sum_{b,t} m[b,t])
//! ```
//!
//! Without a mask `m = 1` and `L` is the plain mean over `B*T*D` elements.
//! Mask weights must be finite and `>= 0` (0 drops a frame; fractional
//! weights are allowed). If no frame has weight (all masked, or `B*T*D = 0`),
//! `L = 0` and the gradient is 0, not NaN. Sums are accumulated in f64.
//!
//! Backward: `dpred[b,t,d] += dloss * 2 m[b,t] (pred - target) / (D sum m)`;
//! optionally `dtarget` receives the negation (for objectives whose targets
//! depend on parameters).
//!
//! [`Loss`] (in `penalty.rs`) generalises the squared error to a robust
//! pseudo-Huber [`Penalty`] and optional per-dimension weights, with the same
//! masking and normaliser ([`loss_forward`], [`loss_backward`]); plain L2
//! without weights is this MSE.
//!
//! Depends only on `dram-kernels` (for [`ShapeError`] and [`Real`]); must
//! not depend on any other dram crate.

use dram_kernels::Real;
pub use dram_kernels::ShapeError;

mod penalty;
pub use penalty::{Loss, Penalty, loss_backward, loss_forward};

/// The shape `[batch, time, dim]` of predictions and targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LossDims {
    /// Sequences.
    pub batch: usize,
    /// Frames per sequence.
    pub time: usize,
    /// Dimensions per frame.
    pub dim: usize,
}

impl LossDims {
    /// `[batch, time, dim]`.
    pub fn new(batch: usize, time: usize, dim: usize) -> LossDims {
        LossDims { batch, time, dim }
    }

    fn check(
        &self,
        op: &'static str,
        pred: usize,
        target: usize,
        mask: Option<&[impl Real]>,
    ) -> Result<usize, ShapeError> {
        let n = ShapeError::product(op, "pred", &[self.batch, self.time, self.dim])?;
        ShapeError::check_len(op, "pred", n, pred)?;
        ShapeError::check_len(op, "target", n, target)?;
        if let Some(m) = mask {
            ShapeError::check_len(op, "mask", self.batch * self.time, m.len())?;
            if let Some(i) = m.iter().position(|w| !(w.is_finite() && *w >= <_>::default())) {
                return Err(ShapeError::Dim {
                    op,
                    arg: "mask",
                    value: i,
                    requirement: "finite and >= 0 at every frame (value at the index shown is not)",
                });
            }
        }
        Ok(n)
    }

    /// `D * sum m` (or `B*T*D`), in f64.
    fn denom<T: Real>(&self, mask: Option<&[T]>) -> f64 {
        match mask {
            None => (self.batch * self.time * self.dim) as f64,
            Some(m) => self.dim as f64 * m.iter().map(|w| w.to_f64()).sum::<f64>(),
        }
    }

    /// Checks a backward call's buffers (`dtarget`: its length, if given)
    /// and returns `D * sum m`, or `None` when no frame counts.
    fn backward_denom<T: Real>(
        &self,
        op: &'static str,
        pred: usize,
        target: usize,
        mask: Option<&[T]>,
        dpred: usize,
        dtarget: Option<usize>,
    ) -> Result<Option<f64>, ShapeError> {
        let n = self.check(op, pred, target, mask)?;
        ShapeError::check_len(op, "dpred", n, dpred)?;
        if let Some(dt) = dtarget {
            ShapeError::check_len(op, "dtarget", n, dt)?;
        }
        let denom = self.denom(mask);
        #[cfg(test)]
        let denom = if mutation::active() { denom * 2.0 } else { denom };
        Ok((denom > 0.0).then_some(denom))
    }

    /// The frames that count, `(f, m[f])` with `m[f] != 0` (all with weight
    /// 1 without a mask).
    fn counted<'m, T: Real>(&self, mask: Option<&'m [T]>) -> impl Iterator<Item = (usize, f64)> + 'm {
        (0..self.batch * self.time).map(move |f| (f, mask.map_or(1.0, |m| m[f].to_f64()))).filter(|&(_, w)| w != 0.0)
    }
}

/// The loss `L` (see the crate doc). `mask` is `[batch, time]`.
pub fn mse_forward<T: Real>(dims: LossDims, pred: &[T], target: &[T], mask: Option<&[T]>) -> Result<f64, ShapeError> {
    dims.check("mse_forward", pred.len(), target.len(), mask)?;
    let denom = dims.denom(mask);
    if denom <= 0.0 {
        return Ok(0.0);
    }
    let mut total = 0.0f64;
    for (f, w) in dims.counted(mask) {
        let r = f * dims.dim..(f + 1) * dims.dim;
        let s: f64 = pred[r.clone()].iter().zip(&target[r]).map(|(&p, &t)| (p - t).to_f64().powi(2)).sum();
        total += w * s;
    }
    Ok(total / denom)
}

/// Accumulates `dpred += dloss * dL/dpred` and, if given, `dtarget += dloss * dL/dtarget`.
pub fn mse_backward<T: Real>(
    dims: LossDims,
    pred: &[T],
    target: &[T],
    mask: Option<&[T]>,
    dloss: f64,
    dpred: &mut [T],
    mut dtarget: Option<&mut [T]>,
) -> Result<(), ShapeError> {
    let dt_len = dtarget.as_ref().map(|d| d.len());
    let Some(denom) = dims.backward_denom("mse_backward", pred.len(), target.len(), mask, dpred.len(), dt_len)? else {
        return Ok(());
    };
    for (f, w) in dims.counted(mask) {
        let scale = T::from_f64(2.0 * dloss * w / denom);
        for i in f * dims.dim..(f + 1) * dims.dim {
            let g = scale * (pred[i] - target[i]);
            dpred[i] += g;
            if let Some(dt) = dtarget.as_deref_mut() {
                dt[i] -= g;
            }
        }
    }
    Ok(())
}

/// A test-only switch that halves the gradient (a wrong normaliser), to show
/// the finite-difference properties (here and in `penalty.rs`) reject it.
#[cfg(test)]
mod mutation {
    use std::cell::Cell;
    thread_local!(static ON: Cell<bool> = const { Cell::new(false) });
    pub(crate) fn active() -> bool {
        ON.with(|c| c.get())
    }
    pub(crate) fn with<R>(f: impl FnOnce() -> R) -> R {
        ON.with(|c| c.set(true));
        let r = f();
        ON.with(|c| c.set(false));
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dram_testing::{Rng, check_close, check_gradient};
    use proptest::prelude::*;

    #[test]
    fn hand_cases() {
        // Two frames of dim 2: errors (1, 1) and (2, 0) -> L = (1 + 1 + 4 + 0) / 4.
        let d = LossDims::new(1, 2, 2);
        let pred = [1.0f64, 1.0, 2.0, 0.0];
        let tgt = [0.0f64; 4];
        assert_eq!(mse_forward(d, &pred, &tgt, None).unwrap(), 1.5);
        // Masking the second frame: (1 + 1) / 2.
        assert_eq!(mse_forward(d, &pred, &tgt, Some(&[1.0, 0.0])).unwrap(), 1.0);
        let mut g = [1.0f64; 4];
        mse_backward(d, &pred, &tgt, None, 1.0, &mut g, None).unwrap();
        assert_eq!(g, [1.5, 1.5, 2.0, 1.0]); // 1 + 2 e / 4
        let mut g = [0.0f64; 4];
        let mut gt = [0.0f64; 4];
        mse_backward(d, &pred, &tgt, Some(&[1.0, 0.0]), 2.0, &mut g, Some(&mut gt)).unwrap();
        assert_eq!(g, [2.0, 2.0, 0.0, 0.0]); // 2 * 2 e / 2
        assert_eq!(gt, [-2.0, -2.0, 0.0, 0.0]);
    }

    #[test]
    fn empty_and_fully_masked_give_zero() {
        let d = LossDims::new(0, 5, 3);
        assert_eq!(mse_forward::<f32>(d, &[], &[], None).unwrap(), 0.0);
        let d = LossDims::new(1, 2, 1);
        assert_eq!(mse_forward(d, &[1.0f32, 2.0], &[0.0, 0.0], Some(&[0.0, 0.0])).unwrap(), 0.0);
        let mut g = [0.0f32; 2];
        mse_backward(d, &[1.0f32, 2.0], &[0.0, 0.0], Some(&[0.0, 0.0]), 1.0, &mut g, None).unwrap();
        assert_eq!(g, [0.0, 0.0]);
    }

    #[test]
    fn bad_shapes_and_masks_are_errors() {
        let d = LossDims::new(1, 2, 2);
        let e = mse_forward(d, &[0.0f32; 4], &[0.0; 3], None).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "mse_forward", arg: "target", expected: 4, got: 3 });
        assert!(mse_forward(d, &[0.0f32; 4], &[0.0; 4], Some(&[1.0])).is_err());
        let e = mse_forward(d, &[0.0f32; 4], &[0.0; 4], Some(&[1.0, f32::NAN])).unwrap_err();
        assert!(e.to_string().contains("mask"), "{e}");
        assert!(mse_forward(d, &[0.0f32; 4], &[0.0; 4], Some(&[-1.0, 1.0])).is_err());
    }

    fn fd(dims: LossDims, pred: &[f64], target: &[f64], mask: Option<&[f64]>) -> Result<(), String> {
        let n = pred.len();
        let (mut dp, mut dt) = (vec![0.0; n], vec![0.0; n]);
        mse_backward(dims, pred, target, mask, 1.0, &mut dp, Some(&mut dt)).map_err(|e| e.to_string())?;
        check_gradient("dpred", |p| mse_forward(dims, p, target, mask).unwrap(), pred, &dp)?;
        check_gradient("dtarget", |t| mse_forward(dims, pred, t, mask).unwrap(), target, &dt)
    }

    proptest! {
        #[test]
        fn gradients_match_finite_differences(b in 1usize..4, t in 1usize..12, d in 1usize..6, masked in any::<bool>(), seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let dims = LossDims::new(b, t, d);
            let n = b * t * d;
            let mask: Option<Vec<f64>> = masked.then(|| (0..b * t).map(|_| if rng.unit() < 0.3 { 0.0 } else { rng.uniform(0.5, 1.0) }).collect());
            fd(dims, &rng.vec(n, -2.0, 2.0), &rng.vec(n, -2.0, 2.0), mask.as_deref()).map_err(TestCaseError::fail)?;
        }

        #[test]
        fn f32_matches_f64(b in 0usize..4, t in 0usize..20, d in 0usize..50, seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let dims = LossDims::new(b, t, d);
            let n = b * t * d;
            let (p, y) = (rng.vec_f32(n, -2.0, 2.0), rng.vec_f32(n, -2.0, 2.0));
            let up = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
            let want = mse_forward(dims, &up(&p), &up(&y), None).unwrap();
            let got = mse_forward(dims, &p, &y, None).unwrap();
            prop_assert!((got - want).abs() <= 1e-6 * want.abs() + 1e-12);
            let (mut g32, mut g64) = (vec![0.0f32; n], vec![0.0f64; n]);
            mse_backward(dims, &p, &y, None, 1.0, &mut g32, None).unwrap();
            mse_backward(dims, &up(&p), &up(&y), None, 1.0, &mut g64, None).unwrap();
            check_close("dpred", &g32, &g64, 1e-9, 1e-6).map_err(TestCaseError::fail)?;
        }
    }

    /// `dpred` and `dtarget` are accumulated onto what they hold: from
    /// random start values the result is the start plus the gradient from
    /// zero, exactly, with and without a mask. (The other cases start
    /// `dtarget` at zero, where `dt = -g` and `dt -= g` agree.)
    #[test]
    fn both_gradients_accumulate_onto_existing_values() {
        let mut rng = Rng::new(9);
        let dims = LossDims::new(2, 3, 5);
        let (p, y) = (rng.vec(30, -2.0, 2.0), rng.vec(30, -2.0, 2.0));
        let mask = [1.0, 0.0, 0.5, 2.0, 1.0, 0.25];
        for m in [None, Some(&mask[..])] {
            let (mut gp0, mut gt0) = (vec![0.0; 30], vec![0.0; 30]);
            mse_backward(dims, &p, &y, m, 0.7, &mut gp0, Some(&mut gt0)).unwrap();
            let (sp, st) = (rng.vec(30, -1.0, 1.0), rng.vec(30, -1.0, 1.0));
            let (mut gp, mut gt) = (sp.clone(), st.clone());
            mse_backward(dims, &p, &y, m, 0.7, &mut gp, Some(&mut gt)).unwrap();
            for i in 0..30 {
                assert_eq!(gp[i], sp[i] + gp0[i], "dpred[{i}] masked {}", m.is_some());
                assert_eq!(gt[i], st[i] + gt0[i], "dtarget[{i}] masked {}", m.is_some());
            }
        }
    }

    #[test]
    fn gradient_check_rejects_the_mutation() {
        let mut rng = Rng::new(2);
        let dims = LossDims::new(2, 3, 2);
        let (p, y) = (rng.vec(12, -1.0, 1.0), rng.vec(12, -1.0, 1.0));
        assert!(fd(dims, &p, &y, None).is_ok());
        assert!(mutation::with(|| fd(dims, &p, &y, None)).is_err());
    }
}
