//! APE and PCK on forward-kinematics positions, as the paper defines them.
//!
//! Both compare predicted and true poses `[T, 4J]` (quaternions normalised
//! before FK) through the reported points of [`crate::fk`], in centimetres.
//!
//! **APE** (eq. 10): for joint `j`, `APE_j = (1/T) sum_t |p^_tj - p_tj|`, the
//! mean Euclidean distance. A group's APE is the mean over its joints (all
//! groups of the reference skeleton have equal frame counts, so this is also
//! the mean over its joints and frames); the overall APE is the mean over all
//! joints.
//!
//! **PCK(sigma)** (eq. 11): the fraction of (frame, joint) pairs whose
//! predicted point lies within `sigma * max(h, w)` of the true one, where `h`
//! and `w` are the height and width of the axis-aligned bounding box of the
//! *true* pose's reported points in that frame. Our reading for 3-D: `h` is
//! the extent along Y (up) and `w` the larger of the extents along X and Z,
//! so the threshold does not depend on which way the person faces. Per group
//! the fraction is taken over the group's joints.
//!
//! The functions work for forecasts of any kind (teacher-forced or
//! autoregressive): pass the predicted frames and the true frames they
//! predict, aligned.

use crate::error::DataError;
use crate::fk::Fk;
use crate::offset::{Offset, constant_offset};
use crate::quat::{norm3, sub3};
use crate::skeleton::{Group, Skeleton};

/// The sigmas of a default PCK curve: 0.01 to 0.5.
pub const DEFAULT_SIGMAS: [f64; 10] = [0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5];

/// APE results (cm).
#[derive(Debug, Clone, PartialEq)]
pub struct ApeReport {
    /// Frames compared.
    pub frames: usize,
    /// APE of each joint, in skeleton order.
    pub per_joint: Vec<f64>,
    /// APE of each Table-1 group present.
    pub per_group: Vec<(Group, f64)>,
    /// Mean over all joints.
    pub mean: f64,
    /// Root-mean-square error of each joint along each axis of the
    /// skeleton's frame, `[x, y, z]` in cm (x sideways, the person's left;
    /// y up; z forward, see [`crate::skeleton`]).
    pub per_joint_rms: Vec<[f64; 3]>,
    /// The same per Table-1 group: the root of the mean square over the
    /// group's joints.
    pub per_group_rms: Vec<(Group, [f64; 3])>,
    /// Each joint's constant offset ([`crate::offset`]), cm, and the APE
    /// left once it is taken out of every frame; empty unless the
    /// accumulator was made [`MetricAccumulator::with_offsets`].
    pub per_joint_offset: Vec<crate::offset::Offset>,
    /// Per Table-1 group: the mean over its joints of the length of their
    /// offsets, cm; empty without offsets.
    pub per_group_offset: Vec<(Group, f64)>,
    /// Per Table-1 group: the mean over its joints of the APE left once
    /// each joint's offset is taken out, cm; empty without offsets.
    pub per_group_offset_free: Vec<(Group, f64)>,
}

/// A PCK curve.
#[derive(Debug, Clone, PartialEq)]
pub struct PckReport {
    /// Frames compared.
    pub frames: usize,
    /// The thresholds sigma.
    pub sigmas: Vec<f64>,
    /// PCK over all joints, one value per sigma.
    pub overall: Vec<f64>,
    /// PCK per group, one value per sigma.
    pub per_group: Vec<(Group, Vec<f64>)>,
}

/// `max(h, w)` of a set of points (see the module documentation).
pub fn bbox_scale(points: &[[f64; 3]]) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if points.is_empty() {
        return 0.0;
    }
    let h = hi[1] - lo[1];
    let w = (hi[0] - lo[0]).max(hi[2] - lo[2]);
    h.max(w)
}

/// Accumulates APE and PCK over any number of sequences (frame-weighted).
#[derive(Debug, Clone)]
pub struct MetricAccumulator {
    skel: Skeleton,
    sigmas: Vec<f64>,
    frames: usize,
    dist_sum: Vec<f64>,
    /// Per joint, the sum of squared errors along x, y, z.
    sq_sum: Vec<[f64; 3]>,
    /// `[sigma][joint]` counts of hits.
    hits: Vec<Vec<u64>>,
    /// Per joint, every frame's error vector, kept for the constant
    /// offsets (`None` unless asked for: it grows with the frames; f32, cm,
    /// a diagnostic's precision at half the memory).
    errors: Option<Vec<Vec<[f32; 3]>>>,
}

impl MetricAccumulator {
    /// An accumulator for `skel` and the PCK thresholds `sigmas`.
    pub fn new(skel: &Skeleton, sigmas: &[f64]) -> Result<Self, DataError> {
        skel.validate()?;
        if let Some(s) = sigmas.iter().find(|s| !(s.is_finite() && **s >= 0.0)) {
            return Err(DataError::config(format!("PCK sigma {s} must be a non-negative number")));
        }
        let j = skel.num_joints();
        Ok(MetricAccumulator {
            skel: skel.clone(),
            sigmas: sigmas.to_vec(),
            frames: 0,
            dist_sum: vec![0.0; j],
            sq_sum: vec![[0.0; 3]; j],
            hits: vec![vec![0; j]; sigmas.len()],
            errors: None,
        })
    }

    /// The same accumulator, keeping every frame's error vectors so that
    /// [`MetricAccumulator::ape`] reports each joint's constant offset
    /// ([`crate::offset`]) over everything added (12 bytes per joint and
    /// frame: 47 MB for an hour at 90 fps).
    pub fn with_offsets(mut self) -> Self {
        self.errors = Some(vec![Vec::new(); self.skel.num_joints()]);
        self
    }

    /// Adds aligned predicted and true poses `[T, 4J]`; errors name a frame
    /// by its place among all the frames added so far.
    pub fn add(&mut self, pred: &[f32], truth: &[f32]) -> Result<(), DataError> {
        self.add_at(pred, truth, self.frames)
    }

    /// [`MetricAccumulator::add`] of poses whose first row is frame `first`
    /// of their sequence (errors name frames by it: a forecast scored from
    /// its seed on names the session's frame).
    /// A frame that fails (a non-finite or zero quaternion) is an error and
    /// leaves the accumulator as it was before the call.
    pub fn add_at(&mut self, pred: &[f32], truth: &[f32], first: usize) -> Result<(), DataError> {
        let p = self.skel.pose_dim();
        if pred.len() != truth.len() || !pred.len().is_multiple_of(p) {
            return Err(DataError::invalid(format!(
                "predicted ({} values) and true ({} values) poses must be the same whole number of {p}-value frames",
                pred.len(),
                truth.len()
            )));
        }
        let frames = pred.len() / p;
        // A frame that fails leaves the accumulator as it was before the
        // call: the sums are small, so they are kept and put back.
        let before = (self.dist_sum.clone(), self.sq_sum.clone(), self.hits.clone());
        let kept: Option<Vec<usize>> = self.errors.as_ref().map(|e| e.iter().map(Vec::len).collect());
        let r = self.add_frames(pred, truth, first);
        if r.is_err() {
            (self.dist_sum, self.sq_sum, self.hits) = before;
            if let (Some(errors), Some(kept)) = (&mut self.errors, kept) {
                for (e, n) in errors.iter_mut().zip(kept) {
                    e.truncate(n);
                }
            }
            return r;
        }
        self.frames += frames;
        Ok(())
    }

    fn add_frames(&mut self, pred: &[f32], truth: &[f32], first: usize) -> Result<(), DataError> {
        let p = self.skel.pose_dim();
        let j = self.skel.num_joints();
        let mut fk_p = Fk::new(&self.skel)?;
        let mut fk_t = Fk::new(&self.skel)?;
        let mut pp = vec![[0.0; 3]; j];
        let mut pt = vec![[0.0; 3]; j];
        for t in 0..pred.len() / p {
            fk_p.frame(&pred[t * p..(t + 1) * p], first + t, &mut pp)
                .map_err(|e| DataError::invalid(format!("predicted poses: {e}")))?;
            fk_t.frame(&truth[t * p..(t + 1) * p], first + t, &mut pt)
                .map_err(|e| DataError::invalid(format!("true poses: {e}")))?;
            let scale = bbox_scale(&pt);
            for k in 0..j {
                let e = sub3(pp[k], pt[k]);
                let d = norm3(e);
                self.dist_sum[k] += d;
                for (acc, v) in self.sq_sum[k].iter_mut().zip(e) {
                    *acc += v * v;
                }
                if let Some(errors) = &mut self.errors {
                    errors[k].push(e.map(|v| v as f32));
                }
                for (s, sigma) in self.sigmas.iter().enumerate() {
                    if d <= sigma * scale {
                        self.hits[s][k] += 1;
                    }
                }
            }
        }
        Ok(())
    }

    /// Frames added so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The APE over everything added (zeros before any frame).
    pub fn ape(&self) -> ApeReport {
        let n = self.frames.max(1) as f64;
        let per_joint: Vec<f64> = self.dist_sum.iter().map(|s| s / n).collect();
        let per_group = self
            .skel
            .groups()
            .into_iter()
            .map(|(g, m)| (g, m.iter().map(|&k| per_joint[k]).sum::<f64>() / m.len() as f64))
            .collect();
        let mean = per_joint.iter().sum::<f64>() / per_joint.len().max(1) as f64;
        let ms: Vec<[f64; 3]> = self.sq_sum.iter().map(|q| q.map(|v| v / n)).collect();
        let per_joint_rms = ms.iter().map(|q| q.map(f64::sqrt)).collect();
        let per_group_rms = self
            .skel
            .groups()
            .into_iter()
            .map(|(g, m)| (g, [0, 1, 2].map(|a| (m.iter().map(|&k| ms[k][a]).sum::<f64>() / m.len() as f64).sqrt())))
            .collect();
        let per_joint_offset: Vec<Offset> = self.errors.as_ref().map_or(Vec::new(), |e| {
            e.iter().map(|v| constant_offset(&v.iter().map(|x| x.map(f64::from)).collect::<Vec<_>>())).collect()
        });
        let (per_group_offset, per_group_offset_free) = if per_joint_offset.is_empty() {
            (Vec::new(), Vec::new())
        } else {
            let groups = self.skel.groups();
            let over = |f: &dyn Fn(&Offset) -> f64| -> Vec<(Group, f64)> {
                groups
                    .iter()
                    .map(|(g, m)| (*g, m.iter().map(|&k| f(&per_joint_offset[k])).sum::<f64>() / m.len() as f64))
                    .collect()
            };
            (over(&|o| norm3(o.offset)), over(&|o| o.mean_distance))
        };
        ApeReport {
            frames: self.frames,
            per_joint,
            per_group,
            mean,
            per_joint_rms,
            per_group_rms,
            per_joint_offset,
            per_group_offset,
            per_group_offset_free,
        }
    }

    /// The PCK curve over everything added (zeros before any frame).
    pub fn pck(&self) -> PckReport {
        let n = self.frames.max(1) as f64;
        let j = self.skel.num_joints();
        let overall = self.hits.iter().map(|h| h.iter().sum::<u64>() as f64 / (n * j as f64)).collect();
        let per_group = self
            .skel
            .groups()
            .into_iter()
            .map(|(g, m)| {
                let v = self
                    .hits
                    .iter()
                    .map(|h| m.iter().map(|&k| h[k]).sum::<u64>() as f64 / (n * m.len() as f64))
                    .collect();
                (g, v)
            })
            .collect();
        PckReport { frames: self.frames, sigmas: self.sigmas.clone(), overall, per_group }
    }
}

/// APE of aligned predicted and true poses `[T, 4J]`.
pub fn ape(skel: &Skeleton, pred: &[f32], truth: &[f32]) -> Result<ApeReport, DataError> {
    let mut acc = MetricAccumulator::new(skel, &[])?;
    acc.add(pred, truth)?;
    Ok(acc.ape())
}

/// PCK curve of aligned predicted and true poses `[T, 4J]`.
pub fn pck(skel: &Skeleton, pred: &[f32], truth: &[f32], sigmas: &[f64]) -> Result<PckReport, DataError> {
    let mut acc = MetricAccumulator::new(skel, sigmas)?;
    acc.add(pred, truth)?;
    Ok(acc.pck())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fk::positions;
    use crate::quat::{Axis, Quat};

    fn identity(frames: usize) -> Vec<f32> {
        (0..frames * 12).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect()
    }

    #[test]
    fn identical_poses_have_zero_ape_and_full_pck() {
        let s = Skeleton::reference();
        let p = identity(3);
        let a = ape(&s, &p, &p).unwrap();
        assert_eq!(a.mean, 0.0);
        assert_eq!(a.frames, 3);
        let c = pck(&s, &p, &p, &[0.0, 0.1]).unwrap();
        assert_eq!(c.overall, vec![1.0, 1.0]);
    }

    /// A call whose frames fail part-way adds nothing: the sums, hits and
    /// kept errors are those before it (frames 0-1 of the bad call used to
    /// stay in the sums while `frames` did not count them).
    #[test]
    fn a_failing_add_leaves_the_accumulator_as_it_was() {
        let s = Skeleton::reference();
        let truth = identity(3);
        let mut pred = truth.clone();
        pred[12..16].copy_from_slice(&Quat::about(Axis::X, 0.3).to_f32());
        for offsets in [false, true] {
            let mut acc = MetricAccumulator::new(&s, &[0.01, 0.1]).unwrap();
            if offsets {
                acc = acc.with_offsets();
            }
            acc.add(&pred, &truth).unwrap();
            let (ape0, pck0) = (acc.ape(), acc.pck());
            let mut bad = pred.clone();
            bad[..12].iter_mut().for_each(|v| *v *= 2.0);
            bad[2 * 48 + 5] = f32::NAN;
            let e = acc.add(&bad, &truth).unwrap_err().to_string();
            assert!(e.contains("predicted poses") && e.contains("frame 5"), "{e}");
            assert_eq!(acc.frames(), 3);
            assert_eq!(acc.ape(), ape0);
            assert_eq!(acc.pck(), pck0);
            // And it goes on from there as if the bad call never happened.
            acc.add(&pred, &truth).unwrap();
            let mut twice = MetricAccumulator::new(&s, &[0.01, 0.1]).unwrap();
            if offsets {
                twice = twice.with_offsets();
            }
            twice.add(&pred, &truth).unwrap();
            twice.add(&pred, &truth).unwrap();
            assert_eq!(acc.ape(), twice.ape());
            assert_eq!(acc.pck(), twice.pck());
        }
    }

    #[test]
    fn head_rotation_gives_the_chord_length() {
        // Rotating the head by theta about X moves only the head's tip, by the
        // chord 2 r sin(theta / 2), r = |tip| = |(0, 18, 5)|.
        let s = Skeleton::reference();
        let truth = identity(2);
        let mut pred = truth.clone();
        let theta = 0.4f64;
        let q = Quat::about(Axis::X, theta).to_f32();
        pred[12..16].copy_from_slice(&q);
        pred[48 + 12..48 + 16].copy_from_slice(&q);
        let a = ape(&s, &pred, &truth).unwrap();
        let r = (18.0f64 * 18.0 + 25.0).sqrt();
        let chord = 2.0 * r * (theta / 2.0).sin();
        assert!((a.per_joint[3] - chord).abs() < 1e-5, "{} vs {chord}", a.per_joint[3]);
        for j in [0, 1, 2, 4, 7, 11] {
            assert!(a.per_joint[j] < 1e-9);
        }
        assert!((a.mean - chord / 12.0).abs() < 1e-6);
        let head = a.per_group.iter().find(|(g, _)| *g == Group::Head).unwrap().1;
        assert!((head - chord).abs() < 1e-5);
        let torso = a.per_group.iter().find(|(g, _)| *g == Group::Torso).unwrap().1;
        assert!(torso < 1e-9);
    }

    #[test]
    fn per_axis_errors_of_a_head_pitch_by_hand() {
        // Pitching the head by theta about X moves its tip (0, 18, 5) to
        // (0, 18 cos - 5 sin, 18 sin + 5 cos): no sideways error. Pitched in
        // one frame of two, each axis' RMS is its error over sqrt(2).
        let s = Skeleton::reference();
        let truth = identity(2);
        let mut pred = truth.clone();
        let theta = 0.3f64;
        pred[12..16].copy_from_slice(&Quat::about(Axis::X, theta).to_f32());
        let a = ape(&s, &pred, &truth).unwrap();
        let (dy, dz) = (18.0 * (theta.cos() - 1.0) - 5.0 * theta.sin(), 18.0 * theta.sin() + 5.0 * (theta.cos() - 1.0));
        let want = [0.0, dy.abs() / 2f64.sqrt(), dz.abs() / 2f64.sqrt()];
        for (g, w) in a.per_joint_rms[3].iter().zip(want) {
            assert!((g - w).abs() < 1e-5, "{:?} vs {want:?}", a.per_joint_rms[3]);
        }
        let head = a.per_group_rms.iter().find(|(g, _)| *g == Group::Head).unwrap().1;
        assert_eq!(head, a.per_joint_rms[3]);
        // A group's RMS is the root of its joints' mean square.
        let (g, m) = s.groups().into_iter().find(|(g, _)| *g == Group::RArm).unwrap();
        let mut pred = truth.clone();
        pred[4 * m[0]..4 * m[0] + 4].copy_from_slice(&Quat::about(Axis::Z, 0.5).to_f32());
        let a = ape(&s, &pred, &truth).unwrap();
        let rms = a.per_group_rms.iter().find(|(h, _)| *h == g).unwrap().1;
        for ax in 0..3 {
            let ms = m.iter().map(|&k| a.per_joint_rms[k][ax].powi(2)).sum::<f64>() / m.len() as f64;
            assert!((rms[ax] - ms.sqrt()).abs() < 1e-12);
        }
        assert!(m.len() > 1 && rms[0] > 0.1, "{g:?} {m:?} {rms:?}");
    }

    #[test]
    fn a_pose_held_off_is_all_offset_and_a_nod_is_not() {
        // Truth: the head still (identity) for 20 frames. A forecast with
        // the head pitched by theta in every frame is off by the chord in
        // every frame, along one constant vector: APE = chord, offset =
        // chord, APE left 0.
        let s = Skeleton::reference();
        let truth = identity(20);
        let theta = 0.4f64;
        let q = Quat::about(Axis::X, theta).to_f32();
        let mut held = truth.clone();
        for t in 0..20 {
            held[48 * t + 12..48 * t + 16].copy_from_slice(&q);
        }
        let r = (18.0f64 * 18.0 + 25.0).sqrt();
        let chord = 2.0 * r * (theta / 2.0).sin();
        let mut acc = MetricAccumulator::new(&s, &[]).unwrap().with_offsets();
        acc.add(&held, &truth).unwrap();
        let a = acc.ape();
        let head = |v: &[(Group, f64)]| v.iter().find(|(g, _)| *g == Group::Head).unwrap().1;
        assert!((head(&a.per_group) - chord).abs() < 1e-5);
        assert!((head(&a.per_group_offset) - chord).abs() < 1e-5, "{:?}", a.per_group_offset);
        assert!(head(&a.per_group_offset_free) < 1e-9, "{:?}", a.per_group_offset_free);
        assert!(a.per_joint_offset[0].mean_distance == 0.0 && norm3(a.per_joint_offset[0].offset) == 0.0);
        // A nod, pitched by +theta and -theta in alternate frames: two error
        // vectors, mirror images across the head's sagittal axis of the
        // still tip. No constant vector takes them away: what is left is
        // half their distance, |tip(+theta) - tip(-theta)| / 2.
        let mut nod = truth.clone();
        let q_neg = Quat::about(Axis::X, -theta).to_f32();
        for t in 0..20 {
            nod[48 * t + 12..48 * t + 16].copy_from_slice(if t % 2 == 0 { &q } else { &q_neg });
        }
        let mut acc = MetricAccumulator::new(&s, &[]).unwrap().with_offsets();
        acc.add(&nod, &truth).unwrap();
        let a = acc.ape();
        let tip = |th: f64| [18.0 * th.cos() - 5.0 * th.sin(), 18.0 * th.sin() + 5.0 * th.cos()];
        let (p, m) = (tip(theta), tip(-theta));
        let half = ((p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2)).sqrt() / 2.0;
        assert!((head(&a.per_group) - chord).abs() < 1e-5);
        assert!((head(&a.per_group_offset_free) - half).abs() < 1e-4, "{:?} vs {half}", a.per_group_offset_free);
        // Without with_offsets nothing is kept or reported.
        let plain = ape(&s, &nod, &truth).unwrap();
        assert!(plain.per_joint_offset.is_empty() && plain.per_group_offset_free.is_empty());
        assert_eq!(plain.per_group, a.per_group);
    }

    #[test]
    fn pck_threshold_uses_the_true_bounding_box() {
        let s = Skeleton::reference();
        let truth = identity(1);
        let pts = positions(&s, &truth).unwrap();
        let scale = bbox_scale(&pts);
        // T-pose: width = hand to hand = 2 * 81 = 162 cm (larger than the height).
        assert!((scale - 162.0).abs() < 1e-9, "{scale}");
        let mut pred = truth.clone();
        let theta = 0.4f64;
        pred[12..16].copy_from_slice(&Quat::about(Axis::X, theta).to_f32());
        let r = (18.0f64 * 18.0 + 25.0).sqrt();
        let d = 2.0 * r * (theta / 2.0).sin();
        let just_below = d / scale * 0.999;
        let just_above = d / scale * 1.001;
        let c = pck(&s, &pred, &truth, &[just_below, just_above]).unwrap();
        assert!((c.overall[0] - 11.0 / 12.0).abs() < 1e-12);
        assert!((c.overall[1] - 1.0).abs() < 1e-12);
        let head = &c.per_group.iter().find(|(g, _)| *g == Group::Head).unwrap().1;
        assert_eq!(head, &vec![0.0, 1.0]);
    }

    #[test]
    fn bbox_reading() {
        let pts = [[0.0, 0.0, 0.0], [10.0, 40.0, 0.0], [0.0, 5.0, 60.0]];
        assert_eq!(bbox_scale(&pts), 60.0);
        assert_eq!(bbox_scale(&pts[..2]), 40.0);
        assert_eq!(bbox_scale(&[]), 0.0);
    }

    #[test]
    fn accumulator_weights_frames_and_checks_inputs() {
        let s = Skeleton::reference();
        let mut acc = MetricAccumulator::new(&s, &DEFAULT_SIGMAS).unwrap();
        let t = identity(3);
        let mut p = t.clone();
        p[12..16].copy_from_slice(&Quat::about(Axis::X, 0.4).to_f32());
        acc.add(&p[..48], &t[..48]).unwrap();
        acc.add(&t[48..], &t[48..]).unwrap();
        assert_eq!(acc.frames(), 3);
        let one = ape(&s, &p[..48], &t[..48]).unwrap().per_joint[3];
        assert!((acc.ape().per_joint[3] - one / 3.0).abs() < 1e-9);
        assert!(acc.add(&t[..47], &t[..47]).is_err());
        assert!(acc.add(&t[..48], &t[..96]).is_err());
        let mut nan = t.clone();
        nan[0] = f32::NAN;
        assert!(acc.add(&nan, &t).unwrap_err().to_string().contains("predicted"));
        // Frames are named by their place in the sequence: the 3 added
        // before, or where the caller says the rows start.
        let mut nan = t.clone();
        nan[48 + 4] = f32::NAN;
        let e = acc.add(&nan, &t).unwrap_err().to_string();
        assert!(e.contains("frame 4, joint 1"), "{e}");
        let e = acc.add_at(&nan, &t, 40).unwrap_err().to_string();
        assert!(e.contains("frame 41, joint 1"), "{e}");
        assert!(MetricAccumulator::new(&s, &[-0.1]).is_err());
    }
}
