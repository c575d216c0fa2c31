//! The dyadic residual attention of DRAM (equations 3-7 of the paper, MODEL.md):
//!
//! ```text
//! delta = tanh(|zd - zm|)                  per dimension
//! y     = (1 - delta) * zm + delta * zd  =  zm + delta * (zd - zm)
//! ```
//!
//! `zm` is the monadic forecast, `zd` the dyadic one. With `r = zd - zm` and
//! `s = sign(r)` (`s = 0` at `r = 0`: MODEL.md takes the derivative of `|.|`
//! at the kink as 0), the backward pass is
//!
//! ```text
//! dy/dzd = delta + |r| (1 - delta^2)        dy/dzm = 1 - dy/dzd
//! ddelta/dzd = s (1 - delta^2)              ddelta/dzm = -ddelta/dzd
//! ```
//!
//! `y` is continuously differentiable even at `r = 0` (the kink is multiplied
//! by `r`); `delta` itself is not, which only matters for a loss on `delta`.
//! Buffers are flat and elementwise (any `[batch, time, dim]` layout, or one
//! frame for streaming); gradients are accumulated with `+=`.
//!
//! Depends only on `dram-kernels`; must not depend on any other dram crate.

pub use dram_kernels::ShapeError;
use dram_kernels::{Kernels, Real};

fn check(op: &'static str, n: usize, args: &[(&'static str, usize)]) -> Result<(), ShapeError> {
    for &(arg, len) in args {
        ShapeError::check_len(op, arg, n, len)?;
    }
    Ok(())
}

/// Forward: writes `delta` and `y` (all buffers have `zm.len()` elements).
pub fn attention_forward(
    k: &Kernels,
    zm: &[f32],
    zd: &[f32],
    delta: &mut [f32],
    y: &mut [f32],
) -> Result<(), ShapeError> {
    check("attention_forward", zm.len(), &[("zd", zd.len()), ("delta", delta.len()), ("y", y.len())])?;
    // y = zd - zm, delta = tanh|y|, then y = delta y + zm (fused).
    for ((y, &m), &v) in y.iter_mut().zip(zm).zip(zd) {
        *y = v - m;
    }
    for (d, &r) in delta.iter_mut().zip(y.iter()) {
        *d = r.abs();
    }
    k.tanh(delta);
    k.mul_add(y, delta, zm)
}

/// Backward: from `dy` (and optionally `ddelta`, the gradient of a loss on
/// `delta`) and the forward's `zm`, `zd`, `delta`, accumulates `dzm` and `dzd`.
pub fn attention_backward(
    zm: &[f32],
    zd: &[f32],
    delta: &[f32],
    dy: &[f32],
    ddelta: Option<&[f32]>,
    dzm: &mut [f32],
    dzd: &mut [f32],
) -> Result<(), ShapeError> {
    let op = "attention_backward";
    check(
        op,
        zm.len(),
        &[("zd", zd.len()), ("delta", delta.len()), ("dy", dy.len()), ("dzm", dzm.len()), ("dzd", dzd.len())],
    )?;
    if let Some(dd) = ddelta {
        ShapeError::check_len(op, "ddelta", zm.len(), dd.len())?;
    }
    backward_generic(zm, zd, delta, dy, ddelta, dzm, dzd);
    Ok(())
}

fn backward_generic<T: Real>(
    zm: &[T],
    zd: &[T],
    delta: &[T],
    dy: &[T],
    ddelta: Option<&[T]>,
    dzm: &mut [T],
    dzd: &mut [T],
) {
    for i in 0..zm.len() {
        let r = zd[i] - zm[i];
        let d = delta[i];
        let slope = T::ONE - d * d;
        let gd = dy[i] * (d + r.abs() * slope);
        #[cfg(test)]
        let gd = if mutation::active() { dy[i] * d } else { gd };
        let mut to_zd = gd;
        let mut to_zm = dy[i] - gd;
        if let Some(dd) = ddelta {
            let s = if r > T::ZERO {
                T::ONE
            } else if r < T::ZERO {
                -T::ONE
            } else {
                T::ZERO
            };
            let g = dd[i] * s * slope;
            to_zd += g;
            to_zm -= g;
        }
        dzd[i] += to_zd;
        dzm[i] += to_zm;
    }
}

/// The naive reference, generic over f32/f64.
pub mod reference {
    use super::*;

    /// Reference forward: `delta = tanh|zd - zm|`, `y = (1 - delta) zm + delta zd`.
    pub fn attention_forward<T: Real>(zm: &[T], zd: &[T], delta: &mut [T], y: &mut [T]) -> Result<(), ShapeError> {
        check("attention_forward_ref", zm.len(), &[("zd", zd.len()), ("delta", delta.len()), ("y", y.len())])?;
        for i in 0..zm.len() {
            let d = (zd[i] - zm[i]).abs().tanh();
            delta[i] = d;
            y[i] = (T::ONE - d) * zm[i] + d * zd[i];
        }
        Ok(())
    }

    /// Reference backward (same contract as [`super::attention_backward`]).
    pub fn attention_backward<T: Real>(
        zm: &[T],
        zd: &[T],
        delta: &[T],
        dy: &[T],
        ddelta: Option<&[T]>,
        dzm: &mut [T],
        dzd: &mut [T],
    ) -> Result<(), ShapeError> {
        let op = "attention_backward_ref";
        check(
            op,
            zm.len(),
            &[("zd", zd.len()), ("delta", delta.len()), ("dy", dy.len()), ("dzm", dzm.len()), ("dzd", dzd.len())],
        )?;
        if let Some(dd) = ddelta {
            ShapeError::check_len(op, "ddelta", zm.len(), dd.len())?;
        }
        backward_generic(zm, zd, delta, dy, ddelta, dzm, dzd);
        Ok(())
    }
}

/// A test-only switch that drops the `|r| (1 - delta^2)` term (the gradient
/// through `delta`), to show the finite-difference property rejects it.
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
    use dram_testing::{Rng, check_close, check_gradient, weighted_sum};
    use proptest::prelude::*;

    #[test]
    fn hand_cases() {
        // zd = zm: delta = 0, y = zm, dy flows entirely to zm.
        let (zm, zd) = ([2.0f64, -1.0], [2.0, 3.0]);
        let (mut delta, mut y) = ([0.0; 2], [0.0; 2]);
        reference::attention_forward(&zm, &zd, &mut delta, &mut y).unwrap();
        assert_eq!(delta[0], 0.0);
        assert_eq!(y[0], 2.0);
        let t = 4.0f64.tanh();
        assert_eq!(delta[1], t);
        assert_eq!(y[1], -(1.0 - t) + t * 3.0);
        let (mut dzm, mut dzd) = ([1.0; 2], [0.0; 2]);
        reference::attention_backward(&zm, &zd, &delta, &[1.0, 1.0], Some(&[5.0, 0.0]), &mut dzm, &mut dzd).unwrap();
        // At the kink: dzd = delta + 0 = 0, dzm = 1 (+ the 1 already there); ddelta has no effect (sign 0).
        assert_eq!((dzm[0], dzd[0]), (2.0, 0.0));
        let g = t + 4.0 * (1.0 - t * t);
        assert!((dzd[1] - g).abs() < 1e-15 && (dzm[1] - (2.0 - g)).abs() < 1e-15);
    }

    fn loss(zm: &[f64], zd: &[f64], wy: &[f64], wd: &[f64]) -> f64 {
        let n = zm.len();
        let (mut delta, mut y) = (vec![0.0; n], vec![0.0; n]);
        reference::attention_forward(zm, zd, &mut delta, &mut y).unwrap();
        weighted_sum(&y, wy) + weighted_sum(&delta, wd)
    }

    fn fd_check(zm: &[f64], zd: &[f64], wy: &[f64], wd: &[f64]) -> Result<(), String> {
        let n = zm.len();
        let (mut delta, mut y) = (vec![0.0; n], vec![0.0; n]);
        reference::attention_forward(zm, zd, &mut delta, &mut y).unwrap();
        let (mut dzm, mut dzd) = (vec![0.0; n], vec![0.0; n]);
        reference::attention_backward(zm, zd, &delta, wy, Some(wd), &mut dzm, &mut dzd).unwrap();
        check_gradient("dzm", |p| loss(p, zd, wy, wd), zm, &dzm)?;
        check_gradient("dzd", |p| loss(zm, p, wy, wd), zd, &dzd)
    }

    proptest! {
        /// Finite differences in f64, with inputs kept at least 1e-3 from the
        /// kink (where `delta` is not differentiable), through `y` and `delta`.
        #[test]
        fn gradients_match_finite_differences(n in 1usize..64, seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let zm = rng.vec(n, -3.0, 3.0);
            let zd: Vec<f64> = zm.iter().map(|&m| {
                let r = rng.uniform(1e-3, 3.0);
                if rng.unit() < 0.5 { m + r } else { m - r }
            }).collect();
            fd_check(&zm, &zd, &rng.vec(n, -1.0, 1.0), &rng.vec(n, -1.0, 1.0)).map_err(TestCaseError::fail)?;
        }

        /// Through `y` alone the gradient is correct at the kink too (`zd == zm`).
        #[test]
        fn y_gradient_is_correct_at_the_kink(n in 1usize..16, seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let zm = rng.vec(n, -3.0, 3.0);
            fd_check(&zm, &zm.clone(), &rng.vec(n, -1.0, 1.0), &vec![0.0; n]).map_err(TestCaseError::fail)?;
        }

        #[test]
        fn f32_path_matches_reference_on_every_tier(n in 0usize..100, seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let zm = rng.vec_f32(n, -3.0, 3.0);
            let zd = rng.vec_f32(n, -3.0, 3.0);
            let dy = rng.vec_f32(n, -1.0, 1.0);
            let z64 = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
            let (mut d64, mut y64) = (vec![0.0; n], vec![0.0; n]);
            reference::attention_forward(&z64(&zm), &z64(&zd), &mut d64, &mut y64).unwrap();
            let (mut gm64, mut gd64) = (vec![0.0; n], vec![0.0; n]);
            reference::attention_backward(&z64(&zm), &z64(&zd), &d64, &z64(&dy), None, &mut gm64, &mut gd64).unwrap();
            for k in Kernels::all_supported() {
                let (mut d, mut y) = (vec![f32::NAN; n], vec![f32::NAN; n]);
                attention_forward(&k, &zm, &zd, &mut d, &mut y).unwrap();
                check_close("delta", &d, &d64, 2e-7, 1e-6).map_err(TestCaseError::fail)?;
                check_close("y", &y, &y64, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
                let (mut gm, mut gd) = (vec![0.0f32; n], vec![0.0f32; n]);
                attention_backward(&zm, &zd, &d, &dy, None, &mut gm, &mut gd).unwrap();
                check_close("dzm", &gm, &gm64, 1e-5, 1e-5).map_err(TestCaseError::fail)?;
                check_close("dzd", &gd, &gd64, 1e-5, 1e-5).map_err(TestCaseError::fail)?;
            }
        }
    }

    #[test]
    fn gradient_check_rejects_the_mutation() {
        let mut rng = Rng::new(4);
        let zm = rng.vec(8, -1.0, 1.0);
        let zd = rng.vec(8, 1.5, 2.5);
        let (wy, wd) = (rng.vec(8, -1.0, 1.0), vec![0.0; 8]);
        assert!(fd_check(&zm, &zd, &wy, &wd).is_ok());
        let err = mutation::with(|| fd_check(&zm, &zd, &wy, &wd)).expect_err("dropped term not caught");
        assert!(err.starts_with("dzm"), "{err}");
    }

    /// Both gradients are accumulated (`+=`) onto what the buffers already
    /// hold: from random start values the result is the start plus the
    /// gradient computed from zero, exactly (with and without `ddelta`, f64
    /// reference and f32 path). Every other test starts `dzd` at zero, where
    /// `dzd = g` and `dzd += g` agree.
    #[test]
    fn gradients_accumulate_onto_existing_values() {
        let mut rng = Rng::new(17);
        let n = 37;
        let zm = rng.vec(n, -2.0, 2.0);
        let zd = rng.vec(n, -2.0, 2.0);
        let (dy, dd) = (rng.vec(n, -1.0, 1.0), rng.vec(n, -1.0, 1.0));
        let (sm, sd) = (rng.vec(n, -1.0, 1.0), rng.vec(n, -1.0, 1.0));
        let (mut delta, mut y) = (vec![0.0; n], vec![0.0; n]);
        reference::attention_forward(&zm, &zd, &mut delta, &mut y).unwrap();
        for ddelta in [None, Some(&dd[..])] {
            let (mut gm0, mut gd0) = (vec![0.0; n], vec![0.0; n]);
            reference::attention_backward(&zm, &zd, &delta, &dy, ddelta, &mut gm0, &mut gd0).unwrap();
            let (mut gm, mut gd) = (sm.clone(), sd.clone());
            reference::attention_backward(&zm, &zd, &delta, &dy, ddelta, &mut gm, &mut gd).unwrap();
            for i in 0..n {
                assert_eq!(gm[i], sm[i] + gm0[i], "dzm[{i}] ddelta {}", ddelta.is_some());
                assert_eq!(gd[i], sd[i] + gd0[i], "dzd[{i}] ddelta {}", ddelta.is_some());
            }
        }
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let (zm, zd, dy, dd, sm, sd) = (f(&zm), f(&zd), f(&dy), f(&dd), f(&sm), f(&sd));
        let (mut delta, mut y) = (vec![0.0f32; n], vec![0.0f32; n]);
        attention_forward(dram_kernels::kernels(), &zm, &zd, &mut delta, &mut y).unwrap();
        for ddelta in [None, Some(&dd[..])] {
            let (mut gm0, mut gd0) = (vec![0.0f32; n], vec![0.0f32; n]);
            attention_backward(&zm, &zd, &delta, &dy, ddelta, &mut gm0, &mut gd0).unwrap();
            let (mut gm, mut gd) = (sm.clone(), sd.clone());
            attention_backward(&zm, &zd, &delta, &dy, ddelta, &mut gm, &mut gd).unwrap();
            for i in 0..n {
                assert_eq!(gm[i], sm[i] + gm0[i], "f32 dzm[{i}] ddelta {}", ddelta.is_some());
                assert_eq!(gd[i], sd[i] + gd0[i], "f32 dzd[{i}] ddelta {}", ddelta.is_some());
            }
        }
    }

    #[test]
    fn lengths_are_checked() {
        let k = dram_kernels::kernels();
        let e = attention_forward(k, &[0.0; 3], &[0.0; 2], &mut [0.0; 3], &mut [0.0; 3]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "attention_forward", arg: "zd", expected: 3, got: 2 });
        assert!(
            attention_backward(
                &[0.0; 2],
                &[0.0; 2],
                &[0.0; 2],
                &[0.0; 2],
                Some(&[0.0; 1]),
                &mut [0.0; 2],
                &mut [0.0; 2]
            )
            .is_err()
        );
        attention_forward(k, &[], &[], &mut [], &mut []).unwrap();
    }
}
