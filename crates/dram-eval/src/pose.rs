//! Per-frame pose errors and joint motion.
//!
//! - **Angle error** of a joint: the rotation angle between the predicted and
//!   the true *local* quaternion, each normalised first (a zero quaternion
//!   reads as the identity, as in FK): `2 atan2(|v|, |w|)` of `q^-1 q^`, in
//!   degrees, in `[0, 180]`. A frame's angle error is the mean over joints.
//! - **Frame APE**: the mean over joints of the Euclidean distance between
//!   predicted and true reported points (FK of `dram_data::fk`, cm): the
//!   per-frame terms whose mean over frames is `dram_data::metrics::ape`.
//! - **Joint motion** since a reference frame `r`: the rotation vector
//!   (radians) of `q_j(r)^-1 q_j(t)`, the joint's local rotation relative to
//!   its rotation at `r` (the logarithm map, angle in `[0, pi]`).

use dram_data::fk::positions;
use dram_data::quat::{Quat, norm3, sub3};
use dram_data::skeleton::Skeleton;

use crate::error::EvalError;

/// Joint `j` of a pose row as a unit quaternion (zero -> identity).
pub(crate) fn joint_quat(row: &[f32], j: usize) -> Quat {
    let q = Quat::new(row[4 * j] as f64, row[4 * j + 1] as f64, row[4 * j + 2] as f64, row[4 * j + 3] as f64);
    q.normalized().unwrap_or(Quat::IDENTITY)
}

/// The mean angle error (degrees) over the joints of one frame (0 for no
/// joints); rows of other lengths, or not of whole quaternions, are an error.
pub fn frame_angle_deg(pred: &[f32], truth: &[f32]) -> Result<f64, EvalError> {
    if pred.len() != truth.len() || !truth.len().is_multiple_of(4) {
        return Err(EvalError::Mismatch(format!(
            "angle error: the forecast row has {} values and the recorded row {}; expected equal multiples of 4",
            pred.len(),
            truth.len()
        )));
    }
    let j = truth.len() / 4;
    if j == 0 {
        return Ok(0.0);
    }
    let s: f64 = (0..j)
        .map(|k| {
            let (a, b) = (joint_quat(truth, k), joint_quat(pred, k));
            // Equal rotations are exactly no error (no rounding residue).
            if a == b { 0.0 } else { a.angle_to(b) }
        })
        .sum();
    Ok((s / j as f64).to_degrees())
}

/// Per-frame errors of aligned predicted and true poses `[n, p]`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FrameErrors {
    /// Mean point distance over joints, cm, per frame.
    pub(crate) ape_cm: Vec<f64>,
    /// Mean angle error over joints, degrees, per frame.
    pub(crate) angle_deg: Vec<f64>,
}

/// Per-frame APE and angle errors of `pred` against `truth` (`[n, p]`) on `skel`.
pub(crate) fn frame_errors(
    session: &str,
    skel: &Skeleton,
    pred: &[f32],
    truth: &[f32],
) -> Result<FrameErrors, EvalError> {
    let p = skel.pose_dim();
    if pred.len() != truth.len() || !truth.len().is_multiple_of(p.max(1)) {
        return Err(EvalError::session(
            session,
            "avatar_pose",
            format!(
                "forecast has {} values and the recording {}; expected equal multiples of {p}",
                pred.len(),
                truth.len()
            ),
        ));
    }
    let pp = positions(skel, pred).map_err(|e| EvalError::data(session, "forecast positions", e))?;
    let pt = positions(skel, truth).map_err(|e| EvalError::data(session, "recorded positions", e))?;
    let j = skel.num_joints();
    let n = truth.len() / p.max(1);
    let mut ape_cm = Vec::with_capacity(n);
    let mut angle_deg = Vec::with_capacity(n);
    for t in 0..n {
        let d: f64 = (0..j).map(|k| norm3(sub3(pp[t * j + k], pt[t * j + k]))).sum();
        ape_cm.push(d / j as f64);
        angle_deg.push(frame_angle_deg(&pred[t * p..(t + 1) * p], &truth[t * p..(t + 1) * p])?);
    }
    Ok(FrameErrors { ape_cm, angle_deg })
}

/// The motion of `joints` over rows `start..end` of `poses` (`[n, p]`)
/// relative to row `reference`: per row, per joint, the rotation vector of
/// `q_j(reference)^-1 q_j(t)`, flattened `[(end - start) * joints.len() * 3]`.
/// Rows past the end of `poses` are left out.
pub(crate) fn joint_motion(
    poses: &[f32],
    p: usize,
    reference: usize,
    start: usize,
    end: usize,
    joints: &[usize],
) -> Vec<f64> {
    let rows = poses.len() / p.max(1);
    let end = end.min(rows);
    let mut out = Vec::with_capacity(end.saturating_sub(start) * joints.len() * 3);
    if reference >= rows {
        return out;
    }
    let r = &poses[reference * p..(reference + 1) * p];
    let refs: Vec<Quat> = joints.iter().map(|&j| joint_quat(r, j)).collect();
    for t in start..end {
        let row = &poses[t * p..(t + 1) * p];
        for (k, &j) in joints.iter().enumerate() {
            let q = joint_quat(row, j);
            // An unchanged rotation is exactly no motion (the product would
            // leave rounding residues of 1e-17).
            let v = if q == refs[k] { [0.0; 3] } else { (refs[k].conj() * q).to_rotvec() };
            out.extend_from_slice(&v);
        }
    }
    out
}

/// `sum a_i b_i` over the common length.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use dram_data::metrics::ape;
    use dram_data::quat::Axis;

    fn identity(frames: usize) -> Vec<f32> {
        (0..frames * 12).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect()
    }

    #[test]
    fn angle_errors_by_hand() {
        let truth = identity(1);
        let mut pred = truth.clone();
        // 30 degrees about X on one joint of 12, 90 degrees about Y on another:
        // mean (30 + 90) / 12 = 10 degrees.
        pred[4..8].copy_from_slice(&Quat::about(Axis::X, 30f64.to_radians()).to_f32());
        pred[20..24].copy_from_slice(&Quat::about(Axis::Y, 90f64.to_radians()).to_f32());
        assert!((frame_angle_deg(&pred, &truth).unwrap() - 10.0).abs() < 1e-5);
        // q and -q are the same rotation; scale does not matter; zero reads as identity.
        let mut neg = pred.clone();
        neg[4..8].iter_mut().for_each(|v| *v = -*v * 3.0);
        assert!((frame_angle_deg(&neg, &truth).unwrap() - 10.0).abs() < 1e-5);
        let mut zero = truth.clone();
        zero[0..4].fill(0.0);
        assert_eq!(frame_angle_deg(&zero, &truth).unwrap(), 0.0);
        // Composition: the error of rotation b against a is the angle of a^-1 b.
        let a = Quat::about(Axis::Z, 0.4);
        let b = a * Quat::about(Axis::X, 0.25);
        let mut t1 = identity(1);
        let mut p1 = identity(1);
        t1[0..4].copy_from_slice(&a.to_f32());
        p1[0..4].copy_from_slice(&b.to_f32());
        assert!((frame_angle_deg(&p1, &t1).unwrap() - 0.25f64.to_degrees() / 12.0).abs() < 1e-4);
    }

    #[test]
    fn frame_ape_averages_to_the_metrics_ape() {
        let s = Skeleton::reference();
        let truth = identity(3);
        let mut pred = truth.clone();
        for (t, th) in [(0usize, 0.1f64), (2, 0.5)] {
            pred[t * 48 + 12..t * 48 + 16].copy_from_slice(&Quat::about(Axis::X, th).to_f32());
            pred[t * 48 + 24..t * 48 + 28].copy_from_slice(&Quat::about(Axis::Y, th).to_f32());
        }
        let fe = frame_errors("s", &s, &pred, &truth).unwrap();
        assert_eq!(fe.ape_cm[1], 0.0);
        let want = ape(&s, &pred, &truth).unwrap().mean;
        let got = fe.ape_cm.iter().sum::<f64>() / 3.0;
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        assert!(frame_errors("s", &s, &pred[..47], &truth[..47]).unwrap_err().to_string().contains("session `s`"));
    }

    #[test]
    fn motion_relative_to_the_reference() {
        let mut poses = identity(4);
        let base = Quat::about(Axis::Y, 0.7);
        for t in 0..4 {
            let q = base * Quat::about(Axis::X, 0.1 * t as f64);
            poses[t * 48 + 12..t * 48 + 16].copy_from_slice(&q.to_f32());
        }
        let m = joint_motion(&poses, 48, 1, 0, 4, &[3, 0]);
        assert_eq!(m.len(), 4 * 2 * 3);
        // Head (joint 3): rotation about local X by 0.1 (t - 1); joint 0 does not move.
        for t in 0..4 {
            let want = 0.1 * (t as f64 - 1.0);
            assert!((m[t * 6] - want).abs() < 1e-6 && m[t * 6 + 1].abs() < 1e-6, "{t}: {:?}", &m[t * 6..t * 6 + 3]);
            assert!(m[t * 6 + 3..t * 6 + 6].iter().all(|v| *v == 0.0));
        }
        // A still pose has exactly zero motion.
        let still = vec![poses[48..96].to_vec(); 3].concat();
        assert!(joint_motion(&still, 48, 0, 0, 3, &[3]).iter().all(|v| *v == 0.0));
        assert!(joint_motion(&still, 48, 5, 0, 3, &[3]).is_empty());
        assert_eq!(dot(&[1.0, 2.0], &[3.0, 4.0, 5.0]), 11.0);
    }

    #[test]
    fn angle_error_of_rows_of_other_lengths_is_an_error_not_a_panic() {
        let truth = identity(1);
        let r = std::panic::catch_unwind(|| frame_angle_deg(&truth[..44], &truth));
        let e = r.expect("no panic").unwrap_err().to_string();
        assert!(e.contains("forecast") && e.contains("44") && e.contains("48"), "{e}");
        assert!(frame_angle_deg(&truth, &truth[..46]).is_err());
        assert_eq!(frame_angle_deg(&[], &[]).unwrap(), 0.0);
    }
}
