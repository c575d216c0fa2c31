//! Forward kinematics: local joint rotations to the positions of the joints'
//! reported points, in centimetres, relative to the fixed root (root
//! translation is not modelled, as in the paper).
//!
//! For joint `j` with parent `p`: global rotation `G_j = G_p * q_j`, origin
//! `O_j = O_p + G_p(offset_j)`, reported point `P_j = O_j + G_j(tip_j)`; the
//! root has `G = q_root`, `O = offset_root`. Each quaternion is normalised
//! first (predicted poses need not be unit); a zero quaternion is read as the
//! identity, a non-finite one is an error.

use crate::error::DataError;
use crate::quat::{Quat, add3};
use crate::skeleton::Skeleton;

/// Reads joint `j`'s quaternion from a pose row, normalised.
fn joint_quat(pose: &[f32], j: usize, frame: usize) -> Result<Quat, DataError> {
    let q = Quat::new(pose[4 * j] as f64, pose[4 * j + 1] as f64, pose[4 * j + 2] as f64, pose[4 * j + 3] as f64);
    if !q.is_finite() {
        return Err(DataError::invalid(format!("pose frame {frame}, joint {j}: non-finite quaternion")));
    }
    Ok(q.normalized().unwrap_or(Quat::IDENTITY))
}

/// Reusable buffers for FK over many frames.
#[derive(Debug, Clone)]
pub struct Fk<'a> {
    skel: &'a Skeleton,
    global: Vec<Quat>,
    origin: Vec<[f64; 3]>,
}

impl<'a> Fk<'a> {
    /// FK for `skel`, which must pass [`Skeleton::validate`].
    pub fn new(skel: &'a Skeleton) -> Result<Self, DataError> {
        skel.validate()?;
        let j = skel.num_joints();
        Ok(Fk { skel, global: vec![Quat::IDENTITY; j], origin: vec![[0.0; 3]; j] })
    }

    /// Reported points of one frame: `pose` is `4J` values `(w, x, y, z)` per
    /// joint, `out` receives `J` points. `frame` only labels errors.
    pub fn frame(&mut self, pose: &[f32], frame: usize, out: &mut [[f64; 3]]) -> Result<(), DataError> {
        let j_count = self.skel.num_joints();
        if pose.len() != 4 * j_count || out.len() != j_count {
            return Err(DataError::invalid(format!(
                "FK needs a pose of {} values and room for {} points, got {} and {}",
                4 * j_count,
                j_count,
                pose.len(),
                out.len()
            )));
        }
        for j in 0..j_count {
            let q = joint_quat(pose, j, frame)?;
            match self.skel.parents.get(j).copied().flatten() {
                Some(p) if p < j => {
                    let gp = self.global[p];
                    self.origin[j] = add3(self.origin[p], gp.rotate(self.skel.offsets[j]));
                    self.global[j] = gp * q;
                }
                _ => {
                    self.origin[j] = self.skel.offsets[j];
                    self.global[j] = q;
                }
            }
            out[j] = add3(self.origin[j], self.global[j].rotate(self.skel.tips[j]));
        }
        Ok(())
    }

    /// The joint origins of the last frame computed.
    pub fn origins(&self) -> &[[f64; 3]] {
        &self.origin
    }

    /// The global rotations of the last frame computed.
    pub fn globals(&self) -> &[Quat] {
        &self.global
    }
}

/// Reported points of every frame: `poses` is `[frames, 4J]`; the result is
/// `[frames, J]` points (cm).
pub fn positions(skel: &Skeleton, poses: &[f32]) -> Result<Vec<[f64; 3]>, DataError> {
    skel.validate()?;
    let p = skel.pose_dim();
    if !poses.len().is_multiple_of(p) {
        return Err(DataError::invalid(format!(
            "pose array of {} values is not a whole number of {}-value frames",
            poses.len(),
            p
        )));
    }
    let frames = poses.len() / p;
    let j = skel.num_joints();
    let mut out = vec![[0.0; 3]; frames * j];
    let mut fk = Fk::new(skel)?;
    for t in 0..frames {
        fk.frame(&poses[t * p..(t + 1) * p], t, &mut out[t * j..(t + 1) * j])?;
    }
    Ok(out)
}

/// Normalises every quaternion of a `[T, 4J]` array in place (zero ones
/// become the identity, non-finite ones are left as they are).
pub fn normalize_poses(poses: &mut [f32]) {
    for q in poses.chunks_exact_mut(4) {
        let v = Quat::new(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64);
        if !v.is_finite() {
            continue;
        }
        let n = v.normalized().unwrap_or(Quat::IDENTITY);
        q.copy_from_slice(&n.to_f32());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quat::{Axis, norm3, sub3};
    use crate::skeleton::MODEL_JOINTS;
    use std::f64::consts::FRAC_PI_2;

    fn identity_pose(j: usize) -> Vec<f32> {
        (0..j).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect()
    }

    fn set(pose: &mut [f32], j: usize, q: Quat) {
        pose[4 * j..4 * j + 4].copy_from_slice(&q.to_f32());
    }

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        norm3(sub3(a, b)) < tol
    }

    /// A three-joint chain along +Y: root at 0, joint 1 at 10, joint 2 at 20, tip at 25.
    fn chain() -> Skeleton {
        Skeleton {
            joints: vec!["a".into(), "b".into(), "c".into()],
            parents: vec![None, Some(0), Some(1)],
            offsets: vec![[0.0; 3], [0.0, 10.0, 0.0], [0.0, 10.0, 0.0]],
            tips: vec![[0.0, 10.0, 0.0], [0.0, 10.0, 0.0], [0.0, 5.0, 0.0]],
        }
    }

    #[test]
    fn identity_pose_gives_rest_positions() {
        let s = chain();
        let p = positions(&s, &identity_pose(3)).unwrap();
        assert!(close(p[0], [0.0, 10.0, 0.0], 1e-12));
        assert!(close(p[1], [0.0, 20.0, 0.0], 1e-12));
        assert!(close(p[2], [0.0, 25.0, 0.0], 1e-12));
    }

    #[test]
    fn hand_computed_chain_rotations() {
        let s = chain();
        let mut pose = identity_pose(3);
        // Root +90 deg about Z: +Y goes to -X; everything lies along -X.
        set(&mut pose, 0, Quat::about(Axis::Z, FRAC_PI_2));
        let p = positions(&s, &pose).unwrap();
        assert!(close(p[0], [-10.0, 0.0, 0.0], 1e-9));
        assert!(close(p[2], [-25.0, 0.0, 0.0], 1e-9));
        // Then joint b bends +90 deg about X (in its parent's frame, now rotated):
        // b's local +Y goes to local +Z, which the root's Z-rotation leaves alone.
        set(&mut pose, 1, Quat::about(Axis::X, FRAC_PI_2));
        let p = positions(&s, &pose).unwrap();
        assert!(close(p[0], [-10.0, 0.0, 0.0], 1e-9), "{:?}", p[0]);
        assert!(close(p[1], [-10.0, 0.0, 10.0], 1e-9), "{:?}", p[1]);
        assert!(close(p[2], [-10.0, 0.0, 15.0], 1e-9), "{:?}", p[2]);
    }

    #[test]
    fn unnormalised_and_zero_quaternions() {
        let s = chain();
        let mut pose = identity_pose(3);
        let q = Quat::about(Axis::Z, FRAC_PI_2);
        pose[0..4].copy_from_slice(&[q.w as f32 * 3.0, 0.0, 0.0, q.z as f32 * 3.0]);
        pose[4..8].copy_from_slice(&[0.0, 0.0, 0.0, 0.0]);
        let p = positions(&s, &pose).unwrap();
        assert!(close(p[2], [-25.0, 0.0, 0.0], 1e-5));
        pose[9] = f32::NAN;
        let e = positions(&s, &pose).unwrap_err().to_string();
        assert!(e.contains("frame 0, joint 2"), "{e}");
    }

    #[test]
    fn reference_rest_points() {
        let s = Skeleton::reference();
        let p = positions(&s, &identity_pose(12)).unwrap();
        let idx = |n: &str| MODEL_JOINTS.iter().position(|j| *j == n).unwrap();
        // spine tip = chest origin; chest tip = neck origin.
        assert!(close(p[idx("spine")], [0.0, 18.0, 0.0], 1e-12));
        assert!(close(p[idx("chest")], [0.0, 42.0, -1.0], 1e-12));
        // r_elbow's point is the wrist: chest 18 + collar 20 + 1 in y; x -3-15-28-25.
        assert!(close(p[idx("r_elbow")], [-71.0, 39.0, -2.0], 1e-12));
        assert!(close(p[idx("l_wrist")], [81.0, 38.0, 0.5], 1e-12));
    }

    /// Every joint's rotation, about any axis, must move at least one reported
    /// point (from the rest pose and from an arms-down posture).
    #[test]
    fn every_joint_rotation_is_visible() {
        let s = Skeleton::reference();
        let mut arms_down = identity_pose(12);
        set(&mut arms_down, 5, Quat::about(Axis::Z, 1.3));
        set(&mut arms_down, 9, Quat::about(Axis::Z, -1.3));
        set(&mut arms_down, 6, Quat::about(Axis::Y, 0.6));
        set(&mut arms_down, 10, Quat::about(Axis::Y, -0.6));
        for base in [identity_pose(12), arms_down] {
            let p0 = positions(&s, &base).unwrap();
            for j in 0..12 {
                for axis in [Axis::X, Axis::Y, Axis::Z] {
                    let mut pose = base.clone();
                    let q = Quat::from_f32(&[pose[4 * j], pose[4 * j + 1], pose[4 * j + 2], pose[4 * j + 3]]);
                    set(&mut pose, j, q * Quat::about(axis, 0.35));
                    let p1 = positions(&s, &pose).unwrap();
                    let moved = p0.iter().zip(&p1).map(|(a, b)| norm3(sub3(*a, *b))).fold(0.0, f64::max);
                    assert!(moved > 0.5, "joint {} about {:?} moves points by {moved} cm", MODEL_JOINTS[j], axis);
                }
            }
        }
    }

    #[test]
    fn normalize_poses_in_place() {
        let mut p = vec![2.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        normalize_poses(&mut p);
        assert_eq!(p, vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let s = chain();
        assert!(positions(&s, &[1.0; 13]).is_err());
        let mut fk = Fk::new(&s).unwrap();
        let mut out = [[0.0; 3]; 2];
        assert!(fk.frame(&identity_pose(3), 0, &mut out).is_err());
    }
}
