//! Drift of free-running forecasts: error against the time since the seed,
//! next to the "hold the last pose" baseline (issue 9, item 2).
//!
//! For each horizon `H` (default 60 s and 600 s) and session of `T` frames,
//! with `S = max(1, round(seed_s fps))` seed frames and `N = round(H fps)`:
//! windows start at `k (S + N)`, `k = 0, 1, ..`, and each full window
//! (`k (S + N) + S + N <= T`) is forecast autoregressively from its own
//! first `S` recorded frames; a session too short for one full window
//! contributes one window `0..T` (what is there). Frame `S + i` of a window
//! is `i / fps` seconds after the seed; it falls in bin `floor(i / B)`, `B =
//! max(1, round(bin_s fps))` whole frames (bin `k` starts `k B / fps`
//! seconds after the seed). A bin's value is the mean over all windows' frames in it of the
//! per-frame errors of `crate::pose` (the mean joint-angle error in degrees,
//! the APE in cm); the overall means are over all free-running frames. The
//! baseline holds row `S - 1` of each window. Windows of several horizons
//! with the same start share one forecast (forecasts are causal: the shorter
//! window's is a prefix of the longer one's).

use dram_model::ForecastMode;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::eval::seed_frames;
use crate::forecaster::{Forecaster, ForecasterInfo, HoldLastPose};
use crate::pose::frame_errors;
use crate::session::{SessionRef, SessionSource};
use dram_data::skeleton::Skeleton;

/// Options of [`drift`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftOptions {
    /// The horizons, seconds. Default 60 and 600.
    pub horizons_s: Vec<f64>,
    /// Seed seconds. Default 1.
    pub seed_s: f64,
    /// Curve bin width, seconds. Default 1.
    pub bin_s: f64,
    /// A skeleton for FK instead of each session's.
    pub skeleton: Option<Skeleton>,
}

impl Default for DriftOptions {
    fn default() -> Self {
        DriftOptions { horizons_s: vec![60.0, 600.0], seed_s: 1.0, bin_s: 1.0, skeleton: None }
    }
}

/// One bin of a drift curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftBin {
    /// Start of the bin, seconds after the seed.
    pub t_s: f64,
    /// Frames (over all windows) in the bin.
    pub frames: usize,
    /// Mean joint-angle error, degrees.
    pub angle_deg: f64,
    /// APE, cm.
    pub ape_cm: f64,
}

/// A drift curve and its overall means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftCurve {
    /// Bins from the seed on.
    pub bins: Vec<DriftBin>,
    /// Mean joint-angle error over all free-running frames, degrees.
    pub mean_angle_deg: f64,
    /// Mean APE over all free-running frames, cm.
    pub mean_ape_cm: f64,
}

/// A forecast window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftWindow {
    /// The session.
    pub session: String,
    /// First frame (of the seed).
    pub start: usize,
    /// Free-running frames.
    pub frames: usize,
}

/// Drift over one horizon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftHorizon {
    /// The horizon asked for, seconds.
    pub horizon_s: f64,
    /// The longest free run actually made, seconds (shorter than the
    /// horizon when no session is long enough).
    pub covered_s: f64,
    /// The windows.
    pub windows: Vec<DriftWindow>,
    /// The forecaster's curve.
    pub model: DriftCurve,
    /// Holding the last seed pose.
    pub hold: DriftCurve,
}

impl DriftHorizon {
    /// The two curves (mean joint-angle error in degrees against seconds
    /// since the seed) as a plot, the forecaster labelled `label`.
    pub fn plot(&self, label: &str) -> crate::svg::LinePlot {
        let mut p = crate::svg::LinePlot::new(
            &format!("Drift over {} s", self.horizon_s),
            "seconds since the seed",
            "mean joint-angle error (degrees)",
        );
        let pts = |c: &DriftCurve| c.bins.iter().map(|b| (b.t_s, b.angle_deg)).collect();
        p.series.push(crate::svg::Series { label: label.to_string(), points: pts(&self.model) });
        p.series.push(crate::svg::Series { label: "hold the last pose".into(), points: pts(&self.hold) });
        p
    }
}

/// The drift report of one forecaster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftReport {
    /// What was evaluated.
    pub forecaster: ForecasterInfo,
    /// The options used.
    pub options: DriftOptions,
    /// One entry per horizon.
    pub horizons: Vec<DriftHorizon>,
}

impl DriftReport {
    /// The entry of horizon `h` seconds.
    pub fn horizon(&self, h: f64) -> Option<&DriftHorizon> {
        self.horizons.iter().find(|x| (x.horizon_s - h).abs() < 1e-9)
    }
}

/// Per-frame errors of one window: (angle, ape) per free frame.
type WindowErrors = (Vec<f64>, Vec<f64>);

fn window_errors(
    f: &dyn Forecaster,
    s: &SessionRef<'_>,
    skel: &Skeleton,
    start: usize,
    end: usize,
    seed: usize,
) -> Result<WindowErrors, EvalError> {
    let p = s.p();
    let fc = f
        .forecast(&s.streams(start, end)?, ForecastMode::Autoregressive { seed_frames: seed })
        .map_err(|e| EvalError::model(s.name, e))?;
    let n = end - start;
    if fc.pose.len() != n * p {
        return Err(EvalError::session(s.name, "forecast", format!("{} values, expected {}", fc.pose.len(), n * p)));
    }
    let fe = frame_errors(s.name, skel, &fc.pose[seed * p..], s.pose_rows(start + seed, end)?)?;
    Ok((fe.angle_deg, fe.ape_cm))
}

/// Per bin of `bin_frames` frames: (frames, sum of angle errors, sum of APE).
type BinSums = Vec<(usize, f64, f64)>;

/// The bin sums of the first `n` frames of a window's errors.
fn bin_sums(e: &WindowErrors, n: usize, bin_frames: usize) -> BinSums {
    let n = n.min(e.0.len()).min(e.1.len());
    let bf = bin_frames.max(1);
    let mut out = vec![(0usize, 0.0f64, 0.0f64); n.div_ceil(bf)];
    for (i, (a, c)) in e.0[..n].iter().zip(&e.1[..n]).enumerate() {
        let b = &mut out[i / bf];
        b.0 += 1;
        b.1 += a;
        b.2 += c;
    }
    out
}

/// The curve of windows given by their bin sums, summed in the given order.
fn curve<'a>(windows: impl Iterator<Item = &'a BinSums>, bin_frames: usize, fps: f64) -> DriftCurve {
    let mut sums: BinSums = Vec::new();
    for w in windows {
        if sums.len() < w.len() {
            sums.resize(w.len(), (0, 0.0, 0.0));
        }
        for (s, b) in sums.iter_mut().zip(w) {
            s.0 += b.0;
            s.1 += b.1;
            s.2 += b.2;
        }
    }
    let n: usize = sums.iter().map(|b| b.0).sum();
    let (sa, sc) = sums.iter().fold((0.0, 0.0), |(x, y), b| (x + b.1, y + b.2));
    let nf = n.max(1) as f64;
    DriftCurve {
        bins: sums
            .iter()
            .enumerate()
            .map(|(k, &(c, a, e))| DriftBin {
                t_s: (k * bin_frames) as f64 / fps,
                frames: c,
                angle_deg: a / c.max(1) as f64,
                ape_cm: e / c.max(1) as f64,
            })
            .collect(),
        mean_angle_deg: sa / nf,
        mean_ape_cm: sc / nf,
    }
}

/// Drift of `forecaster` on `sessions` (see the module documentation).
/// Windows run in parallel, each read from `sessions` as it runs.
pub fn drift<S: SessionSource + ?Sized>(
    forecaster: &dyn Forecaster,
    sessions: &S,
    opts: &DriftOptions,
) -> Result<DriftReport, EvalError> {
    if opts.horizons_s.is_empty() || opts.horizons_s.iter().any(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(EvalError::options("horizons_s", format!("{:?} must be positive durations", opts.horizons_s)));
    }
    if !(opts.seed_s.is_finite() && opts.seed_s >= 0.0) {
        return Err(EvalError::options("seed_s", format!("{} is not a non-negative number of seconds", opts.seed_s)));
    }
    if !(opts.bin_s.is_finite() && opts.bin_s > 0.0) {
        return Err(EvalError::options("bin_s", format!("{} is not a positive duration", opts.bin_s)));
    }
    if sessions.count() == 0 {
        return Err(EvalError::Mismatch("no sessions for the drift evaluation".into()));
    }
    let headers: Vec<SessionRef<'_>> = (0..sessions.count()).map(|i| sessions.header(i)).collect();
    let fps = headers[0].fps();
    for s in &headers {
        s.check_shapes()?;
        forecaster.check(s)?;
        s.skeleton(opts.skeleton.as_ref())?;
        if (s.fps() - fps).abs() > 1e-9 * fps {
            return Err(EvalError::session(
                s.name,
                "meta.json: fps",
                format!(
                    "{} fps, but session `{}` has {fps}; drift curves need one frame rate",
                    s.fps(),
                    headers[0].name
                ),
            ));
        }
    }
    let seed = seed_frames(opts.seed_s, fps);
    let bin_frames = ((opts.bin_s * fps).round() as usize).max(1);
    // The windows of every horizon: (session index, start, end).
    let mut plans: Vec<Vec<(usize, usize, usize)>> = Vec::new();
    for &h in &opts.horizons_s {
        let nh = ((h * fps).round() as usize).max(1);
        let mut plan = Vec::new();
        for (si, s) in headers.iter().enumerate() {
            let t = s.frames();
            if t <= seed {
                return Err(EvalError::session(
                    s.name,
                    "avatar_pose",
                    format!("{t} frames; a drift window seeded with {seed} frames needs more"),
                ));
            }
            // Saturating: a horizon longer than any session is no window.
            let win = seed.saturating_add(nh);
            let mut k = 0;
            while (k + 1usize).checked_mul(win).is_some_and(|e| e <= t) {
                plan.push((si, k * win, (k + 1) * win));
                k += 1;
            }
            if k == 0 {
                plan.push((si, 0, t));
            }
        }
        plans.push(plan);
    }
    // Forecasts are causal, so windows with the same session and start share
    // one run: the longest, whose prefix is each shorter one.
    let mut runs_needed: Vec<(usize, usize, usize)> = Vec::new();
    for &(si, a, b) in plans.iter().flatten() {
        match runs_needed.iter_mut().find(|r| r.0 == si && r.1 == a) {
            Some(r) => r.2 = r.2.max(b),
            None => runs_needed.push((si, a, b)),
        }
    }
    // Each run is reduced to the bin sums of the windows it serves as soon as
    // it is done, so memory holds one run's per-frame errors per thread.
    let served: Vec<Vec<(usize, usize, usize)>> = runs_needed
        .iter()
        .map(|&(si, a, _)| {
            let mut v = Vec::new();
            for (hi, plan) in plans.iter().enumerate() {
                for (pi, &(s2, a2, b2)) in plan.iter().enumerate() {
                    if s2 == si && a2 == a {
                        v.push((hi, pi, b2 - a2 - seed));
                    }
                }
            }
            v
        })
        .collect();
    let reduced: Vec<Vec<(usize, usize, BinSums, BinSums)>> = runs_needed
        .par_iter()
        .zip(&served)
        .map(|(&(si, a, b), serves)| {
            let rows = sessions.rows(si, a, b)?;
            let s = rows.session()?;
            s.check_shapes()?;
            let skel = s.skeleton(opts.skeleton.as_ref())?;
            let model = window_errors(forecaster, &s, skel, a, b, seed)?;
            let hold = window_errors(&HoldLastPose, &s, skel, a, b, seed)?;
            Ok(serves
                .iter()
                .map(|&(hi, pi, n)| (hi, pi, bin_sums(&model, n, bin_frames), bin_sums(&hold, n, bin_frames)))
                .collect())
        })
        .collect::<Result<_, EvalError>>()?;
    // Per horizon, the windows' bin sums in plan order.
    let mut per_window: Vec<Vec<Option<(BinSums, BinSums)>>> = plans.iter().map(|p| vec![None; p.len()]).collect();
    for (hi, pi, m, h) in reduced.into_iter().flatten() {
        per_window[hi][pi] = Some((m, h));
    }
    let mut horizons = Vec::new();
    for ((&h, plan), sums) in opts.horizons_s.iter().zip(&plans).zip(&per_window) {
        let model = curve(sums.iter().flatten().map(|w| &w.0), bin_frames, fps);
        let hold = curve(sums.iter().flatten().map(|w| &w.1), bin_frames, fps);
        let windows: Vec<DriftWindow> = plan
            .iter()
            .map(|&(si, a, b)| DriftWindow { session: headers[si].name.to_string(), start: a, frames: b - a - seed })
            .collect();
        let covered = windows.iter().map(|w| w.frames).max().unwrap_or(0) as f64 / fps;
        horizons.push(DriftHorizon { horizon_s: h, covered_s: covered, windows, model, hold });
    }
    Ok(DriftReport { forecaster: forecaster.info(), options: opts.clone(), horizons })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecaster::Recording;
    use crate::session::testutil::nod_session;

    #[test]
    fn windows_bins_and_baselines() {
        // 25 s at 10 fps; horizon 10 s, seed 1 s: windows 0..110, 110..220.
        let a = nod_session(25.0, 10.0, &[3.0, 14.0], 0.3, 0.8, 0.4, "a");
        let ss = [SessionRef::new("a", &a)];
        let opts = DriftOptions { horizons_s: vec![10.0, 100.0], ..DriftOptions::default() };
        let r = drift(&HoldLastPose, &ss, &opts).unwrap();
        let h = r.horizon(10.0).unwrap();
        assert_eq!(h.windows.len(), 2);
        assert_eq!((h.windows[1].start, h.windows[1].frames), (110, 100));
        assert_eq!(h.covered_s, 10.0);
        assert_eq!(h.model.bins.len(), 10);
        assert_eq!(h.model.bins[3].t_s, 3.0);
        assert_eq!(h.model.bins[0].frames, 20);
        // The forecaster here is the baseline itself: identical curves.
        assert_eq!(h.model, h.hold);
        // Nods at 3.3-4.1 s and 14.3-15.1 s: 2.3 s and 3.3 s after the seeds.
        assert!(h.hold.bins[2].angle_deg > 0.0 && h.hold.bins[3].angle_deg > 0.0);
        assert_eq!(h.hold.bins[5].angle_deg, 0.0);
        // By hand: bin 2 holds frames 2.0-2.9 s after each seed; window 0 has
        // frames of its nod at 3.3..4.1 s = 2.3..3.1 s after its seed.
        let mut want = 0.0;
        for t in 0..2 {
            let base = t * 110 + 10;
            for i in 20..30 {
                let f = base + i;
                let held = &a.avatar_pose.data[(base - 1) * 48..base * 48];
                want += crate::pose::frame_angle_deg(held, &a.avatar_pose.data[f * 48..(f + 1) * 48]).unwrap();
            }
        }
        assert!((h.hold.bins[2].angle_deg - want / 20.0).abs() < 1e-9);
        // A horizon beyond the session: one window of what is there.
        let long = r.horizon(100.0).unwrap();
        assert_eq!(long.windows.len(), 1);
        assert_eq!(long.windows[0].frames, 240);
        assert_eq!(long.covered_s, 24.0);
        // Shared runs: each horizon alone gives the same curves.
        let alone = drift(&HoldLastPose, &ss, &DriftOptions { horizons_s: vec![100.0], ..opts.clone() }).unwrap();
        assert_eq!(alone.horizons[0], *r.horizon(100.0).unwrap());
        let m = crate::session::testutil::nod_session(25.0, 10.0, &[3.0, 14.0], 0.3, 0.8, 0.4, "m");
        let ms = [SessionRef::new("m", &m)];
        let five = drift(&HoldLastPose, &ms, &DriftOptions { horizons_s: vec![5.0, 10.0], ..opts.clone() }).unwrap();
        let ten = drift(&HoldLastPose, &ms, &DriftOptions { horizons_s: vec![10.0], ..opts.clone() }).unwrap();
        assert_eq!(five.horizons[1], ten.horizons[0]);
        assert_eq!(five.horizons[0].windows.len(), 4);
        let svg = h.plot("hold").to_svg();
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert_eq!(svg.matches("<circle").count(), 20);
        let rec = drift(&Recording, &ss, &opts).unwrap();
        assert_eq!(rec.horizons[0].model.mean_angle_deg, 0.0);
        assert!(rec.horizons[0].hold.mean_angle_deg > 0.0);
        assert!(drift(&Recording, &ss, &DriftOptions { bin_s: 0.0, ..opts.clone() }).is_err());
    }

    #[test]
    fn a_horizon_too_long_for_any_session_gives_one_window_of_what_is_there() {
        // round(1e300 fps) saturates to usize::MAX frames; seed + N wrapped
        // to 9 frames (release), windows shorter than their seed.
        let a = nod_session(25.0, 10.0, &[3.0, 14.0], 0.3, 0.8, 0.4, "a");
        let ss = [SessionRef::new("a", &a)];
        let opts = DriftOptions { horizons_s: vec![1e300, 100.0], ..DriftOptions::default() };
        let r = std::panic::catch_unwind(|| drift(&HoldLastPose, &ss, &opts)).expect("no panic").unwrap();
        assert_eq!(r.horizons[0].windows, r.horizons[1].windows);
        assert_eq!(r.horizons[0].windows[0].frames, 240);
        assert_eq!(r.horizons[0].hold, r.horizons[1].hold);
    }
}
