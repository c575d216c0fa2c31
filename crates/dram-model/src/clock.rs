//! From the model's clock to the display's: a model may run at a lower rate
//! than the host draws (issue 9 measured 30 fps learning the reactions that
//! 90 fps does not), and the pose between two model frames is the per-joint
//! slerp of the two.
//!
//! **No added latency.** Step `t` of the streaming forecaster reads the
//! inputs of frame `t-1` and forecasts frame `t` (see [`crate::Model::step`]).
//! So once the inputs of model frame `k` have arrived (host time `tau >=
//! k / fps`), the forecast of frame `k+1` can be made, and the pose at any
//! `tau` in `[k / fps, (k+1) / fps)` is between two known forecasts:
//! `slerp(pose_k, pose_{k+1}, tau * fps - k)`. A host that draws at `r`
//! times the model rate draws row `u` as
//! `slerp(row[u / r], row[u / r + 1], (u % r) / r)`, which still reads
//! only inputs of frames before `u` (those of model frame `u / r` at most).
//!
//! Poses are `[p]` with `p = 4 J`, quaternions `(w, x, y, z)` per joint,
//! raw or unit; every interpolated quaternion is unit length (a zero one
//! reads as the identity) and takes the shorter arc. The per-frame calls
//! ([`slerp_pose`], [`PoseClock::push`], [`PoseClock::pose_at`]) allocate
//! nothing.

use crate::error::{ModelError, check_finite};
use dram_kernels::ShapeError;

fn unit(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 && n.is_finite() { [q[0] / n, q[1] / n, q[2] / n, q[3] / n] } else { [1.0, 0.0, 0.0, 0.0] }
}

/// The slerp of two quaternions at `w` in `[0, 1]`, both normalised first,
/// along the shorter arc; unit length.
fn slerp_quat(a: [f64; 4], b: [f64; 4], w: f64) -> [f64; 4] {
    let a = unit(a);
    let mut b = unit(b);
    let mut d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if d < 0.0 {
        d = -d;
        b = [-b[0], -b[1], -b[2], -b[3]];
    }
    if d > 0.9995 {
        // Nearly parallel: the normalised lerp is exact to rounding.
        return unit([0, 1, 2, 3].map(|i| a[i] + w * (b[i] - a[i])));
    }
    let theta = d.min(1.0).acos();
    let s = theta.sin();
    let (wa, wb) = (((1.0 - w) * theta).sin() / s, (w * theta).sin() / s);
    unit([0, 1, 2, 3].map(|i| wa * a[i] + wb * b[i]))
}

fn check_pose_len(op: &'static str, arg: &'static str, len: usize, p: usize) -> Result<(), ModelError> {
    Ok(ShapeError::check_len(op, arg, p, len)?)
}

/// `p` values per pose: a positive multiple of 4 (quaternions).
fn check_p(op: &'static str, arg: &'static str, p: usize) -> Result<(), ModelError> {
    if p == 0 || !p.is_multiple_of(4) {
        return Err(ShapeError::Dim { op, arg, value: p, requirement: "a positive multiple of 4" }.into());
    }
    Ok(())
}

/// `out[p] = slerp(a[p], b[p], w)` per joint: the pose a share `w` of the
/// way from `a` to `b` (`w = 0`: `a`, normalised; `1`: `b`). `p` must be a
/// positive multiple of 4; `w` is clamped to `[0, 1]`. Allocates nothing.
pub fn slerp_pose(a: &[f32], b: &[f32], w: f32, out: &mut [f32]) -> Result<(), ModelError> {
    let p = a.len();
    check_p("slerp_pose", "a", p)?;
    check_pose_len("slerp_pose", "b", b.len(), p)?;
    check_pose_len("slerp_pose", "out", out.len(), p)?;
    check_finite("a", a)?;
    check_finite("b", b)?;
    if !w.is_finite() {
        return Err(ModelError::NonFinite { arg: "w", index: 0 });
    }
    let w = f64::from(w.clamp(0.0, 1.0));
    for ((qa, qb), qo) in a.chunks_exact(4).zip(b.chunks_exact(4)).zip(out.chunks_exact_mut(4)) {
        let f = |q: &[f32]| [q[0], q[1], q[2], q[3]].map(f64::from);
        let q = slerp_quat(f(qa), f(qb), w);
        for (o, v) in qo.iter_mut().zip(q) {
            *o = v as f32;
        }
    }
    Ok(())
}

/// Where row `u` drawn at `ratio` times the model rate falls among `n`
/// model rows: `(k, k1, w)`, the row drawn being `w` of the way from model
/// row `k = u / ratio` to `k1 = k + 1` (`w = (u % ratio) / ratio`); past the
/// last row, `k = k1 = n - 1` and `w = 0`. `ratio` and `n` are taken as at
/// least 1 (0 divided by zero, or pointed past an empty range).
pub fn draw_position(u: usize, ratio: usize, n: usize) -> (usize, usize, f32) {
    let (ratio, n) = (ratio.max(1), n.max(1));
    let k = (u / ratio).min(n - 1);
    let k1 = (k + 1).min(n - 1);
    let w = if k1 == k { 0.0 } else { (u % ratio) as f32 / ratio as f32 };
    (k, k1, w)
}

/// Rows `[n, p]` at the model rate drawn at `ratio` times that rate:
/// `out_rows` rows, row `u` being `slerp(rows[u / ratio], rows[u / ratio +
/// 1], (u % ratio) / ratio)` (the module doc: no added latency); where
/// `u / ratio + 1` is past the last row, the last row (normalised) is held.
/// `ratio = 1` normalises each row.
pub fn upsample_poses(rows: &[f32], p: usize, ratio: usize, out_rows: usize) -> Result<Vec<f32>, ModelError> {
    check_p("upsample_poses", "p", p)?;
    if ratio == 0 {
        return Err(ModelError::Config { field: "ratio".into(), message: "must be at least 1".into() });
    }
    if rows.is_empty() || !rows.len().is_multiple_of(p) {
        return Err(ShapeError::Dim {
            op: "upsample_poses",
            arg: "rows",
            value: rows.len(),
            requirement: "a positive whole number of p-value rows",
        }
        .into());
    }
    let n = rows.len() / p;
    let len = ShapeError::product("upsample_poses", "out_rows x p", &[out_rows, p])?;
    let mut out = Vec::new();
    out.try_reserve_exact(len).map_err(|_| ShapeError::Overflow { op: "upsample_poses", arg: "out_rows x p" })?;
    out.resize(len, 0.0f32);
    for (u, o) in out.chunks_exact_mut(p).enumerate() {
        let (k, k1, w) = draw_position(u, ratio, n);
        slerp_pose(&rows[k * p..(k + 1) * p], &rows[k1 * p..(k1 + 1) * p], w, o)?;
    }
    Ok(out)
}

/// The last two poses of a model stream, for a host that draws between
/// model frames: [`push`](Self::push) each step's forecast, then
/// [`pose_at`](Self::pose_at) the share of the model period that has
/// passed. Lives apart from the model and its [`crate::ForecastState`].
///
/// ```
/// use dram_model::{Kind, Model, ModelConfig, PoseClock, Preset, Variant, kernels};
/// # fn main() -> Result<(), dram_model::ModelError> {
/// let joints: Vec<String> = (0..12).map(|j| format!("j{j}")).collect();
/// let model = Model::init(ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 25, joints, 30.0)?, 1)?;
/// let (mut state, mut clock) = (model.new_state(), PoseClock::new(48, model.config().fps)?);
/// let (audio, human_audio, human_pose) = ([0.0f32; 25], [0.0f32; 25], [0.0f32; 48]);
/// let mut drawn = [0.0f32; 48];
/// for k in 0..30u64 {
///     // The inputs of model frame k are in: forecast frame k + 1...
///     let out = model.step(kernels(), &mut state, &audio, &human_audio, &human_pose)?;
///     clock.push(out.pose)?;
///     // ...and draw the three 90 Hz frames until the next inputs arrive.
///     for d in 0..3 {
///         let now = (k as f64 + d as f64 / 3.0) / 30.0;
///         clock.pose_at_time(now, k + 1, &mut drawn)?;
///     }
/// }
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PoseClock {
    fps: f64,
    prev: Vec<f32>,
    next: Vec<f32>,
    pushed: u64,
}

impl PoseClock {
    /// A clock for `[p]` poses (`p` a positive multiple of 4) from a model
    /// stepping at `fps` frames per second.
    pub fn new(p: usize, fps: f64) -> Result<PoseClock, ModelError> {
        check_p("PoseClock::new", "p", p)?;
        if !(fps.is_finite() && fps > 0.0) {
            return Err(ModelError::Config { field: "fps".into(), message: format!("= {fps} must be positive") });
        }
        Ok(PoseClock { fps, prev: vec![0.0; p], next: vec![0.0; p], pushed: 0 })
    }

    /// The model rate.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Poses pushed since creation or [`reset`](Self::reset).
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Forgets the poses.
    pub fn reset(&mut self) {
        self.pushed = 0;
    }

    /// Adds the newest forecast `[p]` (the one of model frame `k + 1`, made
    /// once the inputs of frame `k` arrived). Allocates nothing; on an error
    /// nothing changes.
    pub fn push(&mut self, pose: &[f32]) -> Result<(), ModelError> {
        check_pose_len("PoseClock::push", "pose", pose.len(), self.next.len())?;
        check_finite("pose", pose)?;
        std::mem::swap(&mut self.prev, &mut self.next);
        self.next.copy_from_slice(pose);
        if self.pushed == 0 {
            self.prev.copy_from_slice(pose);
        }
        self.pushed += 1;
        Ok(())
    }

    /// `out[p]`: the pose a share `phase` (clamped to `[0, 1]`) of the model
    /// period after the previous forecast, towards the newest:
    /// `phase = tau * fps - k` at host time `tau` once frame `k`'s inputs
    /// are in and frame `k + 1` forecast. With one pose pushed, that pose;
    /// with none, an error. Allocates nothing.
    pub fn pose_at(&self, phase: f32, out: &mut [f32]) -> Result<(), ModelError> {
        if self.pushed == 0 {
            return Err(ModelError::Incompatible("PoseClock::pose_at: no pose pushed yet".into()));
        }
        slerp_pose(&self.prev, &self.next, phase, out)
    }

    /// `out[p]` at host time `tau_s` seconds on the model's clock (model
    /// frame `k` at `k / fps`), given that the newest pushed pose is that
    /// of model frame `newest_frame`: the phase is `tau_s * fps -
    /// (newest_frame - 1)`, clamped, so a host that fell behind holds the
    /// newest pose rather than extrapolating.
    pub fn pose_at_time(&self, tau_s: f64, newest_frame: u64, out: &mut [f32]) -> Result<(), ModelError> {
        if !tau_s.is_finite() {
            return Err(ModelError::NonFinite { arg: "tau_s", index: 0 });
        }
        let phase = tau_s * self.fps - (newest_frame as f64 - 1.0);
        self.pose_at(phase.clamp(0.0, 1.0) as f32, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Arguments out of range: a ratio or row count of 0 is taken as 1 (it
    /// divided by zero, or pointed past an empty range); an output too large
    /// to count is an error (it wrapped to an empty vector).
    #[test]
    fn draw_position_and_upsample_at_the_edges() {
        assert_eq!(draw_position(3, 0, 5), draw_position(3, 1, 5));
        assert_eq!(draw_position(3, 1, 0), (0, 0, 0.0));
        let e = upsample_poses(&[1.0, 0.0, 0.0, 0.0], 4, 1, 1 << 62).unwrap_err().to_string();
        assert!(e.contains("out_rows x p"), "{e}");
        assert_eq!(upsample_poses(&[1.0, 0.0, 0.0, 0.0], 4, 2, 3).unwrap().len(), 12);
    }

    fn about_y(angle: f64) -> [f32; 4] {
        [(angle / 2.0).cos() as f32, 0.0, (angle / 2.0).sin() as f32, 0.0]
    }

    fn angle_y(q: &[f32]) -> f64 {
        2.0 * f64::from(q[2]).atan2(f64::from(q[0]))
    }

    #[test]
    fn slerp_moves_uniformly_in_angle_and_takes_the_short_way() {
        // Joint 0 from 0.2 to 0.8 rad; joint 1 from 0.1 to 0.4 with b's sign
        // flipped (the same rotation) and a's scaled by 3 (a raw output).
        let a: Vec<f32> = about_y(0.2).into_iter().chain(about_y(0.1).map(|v| 3.0 * v)).collect();
        let b: Vec<f32> = about_y(0.8).into_iter().chain(about_y(0.4).map(|v| -v)).collect();
        let mut out = [0.0f32; 8];
        for (w, e0, e1) in [(0.0, 0.2, 0.1), (0.25, 0.35, 0.175), (0.5, 0.5, 0.25), (1.0, 0.8, 0.4)] {
            slerp_pose(&a, &b, w, &mut out).unwrap();
            let (g0, g1) = (angle_y(&out[..4]), angle_y(&out[4..]));
            assert!((g0 - e0).abs() < 1e-6 && (g1 - e1).abs() < 1e-6, "w {w}: {g0} {g1}");
            for q in out.chunks(4) {
                let n: f32 = q.iter().map(|v| v * v).sum();
                assert!((n - 1.0).abs() < 1e-6);
            }
        }
        // Outside [0, 1] clamps; a zero quaternion reads as the identity.
        slerp_pose(&a, &b, 7.0, &mut out).unwrap();
        assert!((angle_y(&out[..4]) - 0.8).abs() < 1e-6);
        let z = [0.0f32; 4];
        let mut o4 = [0.0f32; 4];
        slerp_pose(&z, &z, 0.5, &mut o4).unwrap();
        assert_eq!(o4, [1.0, 0.0, 0.0, 0.0]);
        // Nearly parallel quaternions (the lerp branch) still interpolate.
        slerp_pose(&about_y(0.3), &about_y(0.31), 0.5, &mut o4).unwrap();
        assert!((angle_y(&o4) - 0.305).abs() < 1e-6);
    }

    #[test]
    fn slerp_names_bad_arguments() {
        let q = about_y(0.1);
        let mut out = [0.0f32; 4];
        let e = slerp_pose(&q[..3], &q[..3], 0.5, &mut out[..3]).unwrap_err().to_string();
        assert!(e.contains("slerp_pose") && e.contains("`a`"), "{e}");
        let e = slerp_pose(&q, &q[..3], 0.5, &mut out).unwrap_err().to_string();
        assert!(e.contains("`b`"), "{e}");
        let e = slerp_pose(&q, &q, 0.5, &mut out[..2]).unwrap_err().to_string();
        assert!(e.contains("`out`"), "{e}");
        let nan = [f32::NAN, 0.0, 0.0, 0.0];
        assert!(slerp_pose(&nan, &q, 0.5, &mut out).unwrap_err().to_string().contains("`a`"));
        assert!(slerp_pose(&q, &q, f32::NAN, &mut out).unwrap_err().to_string().contains("`w`"));
    }

    #[test]
    fn upsampling_by_three_reads_the_next_model_frame() {
        let rows: Vec<f32> = [0.0, 0.3, 0.9].iter().flat_map(|&a| about_y(a)).collect();
        let out = upsample_poses(&rows, 4, 3, 8).unwrap();
        let want = [0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 0.9];
        for (u, e) in want.iter().enumerate() {
            let g = angle_y(&out[4 * u..4 * u + 4]);
            assert!((g - e).abs() < 1e-6, "row {u}: {g} vs {e}");
        }
        // Ratio 1 is the rows, normalised.
        let scaled: Vec<f32> = rows.iter().map(|v| 2.0 * v).collect();
        let one = upsample_poses(&scaled, 4, 1, 3).unwrap();
        for (g, w) in one.iter().zip(&rows) {
            assert!((g - w).abs() < 1e-6);
        }
        assert!(upsample_poses(&rows, 4, 0, 8).is_err());
        assert!(upsample_poses(&rows[..5], 4, 3, 8).is_err());
        assert!(upsample_poses(&rows, 3, 3, 8).is_err());
    }

    #[test]
    fn the_clock_interpolates_between_its_last_two_pushes() {
        let mut c = PoseClock::new(4, 30.0).unwrap();
        let mut out = [0.0f32; 4];
        assert!(c.pose_at(0.5, &mut out).unwrap_err().to_string().contains("no pose"));
        c.push(&about_y(0.3)).unwrap();
        c.pose_at(0.5, &mut out).unwrap();
        assert!((angle_y(&out) - 0.3).abs() < 1e-6, "one pose is held");
        c.push(&about_y(0.6)).unwrap();
        c.push(&about_y(0.9)).unwrap();
        c.pose_at(1.0 / 3.0, &mut out).unwrap();
        assert!((angle_y(&out) - 0.7).abs() < 1e-6);
        // Newest is model frame 3 (0.9): at 2.5 / 30 s half way from frame 2.
        c.pose_at_time(2.5 / 30.0, 3, &mut out).unwrap();
        assert!((angle_y(&out) - 0.75).abs() < 1e-6);
        // A host behind the model holds the newest; one ahead the previous.
        c.pose_at_time(10.0, 3, &mut out).unwrap();
        assert!((angle_y(&out) - 0.9).abs() < 1e-6);
        c.pose_at_time(0.0, 3, &mut out).unwrap();
        assert!((angle_y(&out) - 0.6).abs() < 1e-6);
        // A bad push changes nothing.
        assert!(c.push(&[f32::NAN, 0.0, 0.0, 0.0]).is_err());
        assert!(c.push(&[1.0, 0.0, 0.0]).is_err());
        assert_eq!(c.pushed(), 3);
        c.pose_at(1.0, &mut out).unwrap();
        assert!((angle_y(&out) - 0.9).abs() < 1e-6);
        c.reset();
        assert!(c.pose_at(0.0, &mut out).is_err());
        assert!(PoseClock::new(6, 30.0).is_err());
        assert!(PoseClock::new(4, 0.0).is_err());
        assert!(c.pose_at_time(f64::NAN, 3, &mut out).is_err());
    }
}
