//! The model's skeleton: the 12 upper-body joints in pose order, their parents,
//! their Table-1 reporting groups, bone offsets and the reported point (tip)
//! of each joint.
//!
//! Frame convention: centimetres, Y up, the person faces +Z, so +X is the
//! person's left (the usual BVH rest frame). Offsets and tips are given at the
//! rest pose, where every local rotation is the identity, and are expressed in
//! the parent's (for offsets) or the joint's own (for tips) local frame.

use serde::{Deserialize, Serialize};

use crate::error::DataError;

/// The model joints in pose order (`p = 4 * 12 = 48`).
pub const MODEL_JOINTS: [&str; 12] = [
    "spine",
    "chest",
    "neck",
    "head",
    "r_collar",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "l_collar",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
];

/// Parent of each model joint (index into [`MODEL_JOINTS`]); `spine` is the
/// root. The arms hang from `chest`.
pub const MODEL_PARENTS: [Option<usize>; 12] =
    [None, Some(0), Some(1), Some(2), Some(1), Some(4), Some(5), Some(6), Some(1), Some(8), Some(9), Some(10)];

/// For each model joint, the model child whose origin is its reported point
/// (the distal end of the bone it rotates); `None` for the three terminal
/// joints (head, wrists), whose point is an end site.
pub const MODEL_TIP_CHILD: [Option<usize>; 12] =
    [Some(1), Some(2), Some(3), None, Some(5), Some(6), Some(7), None, Some(9), Some(10), Some(11), None];

/// The reporting groups of the paper's Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Group {
    /// `spine`, `chest`.
    Torso,
    /// `head`.
    Head,
    /// `neck`.
    Neck,
    /// `r_collar`, `r_shoulder`, `r_elbow`.
    RArm,
    /// `l_collar`, `l_shoulder`, `l_elbow`.
    LArm,
    /// `r_wrist`.
    RWrist,
    /// `l_wrist`.
    LWrist,
}

impl Group {
    /// All groups in the paper's column order.
    pub const ALL: [Group; 7] =
        [Group::Torso, Group::Head, Group::Neck, Group::RArm, Group::LArm, Group::RWrist, Group::LWrist];

    /// The name used in reports (`Torso`, `Head`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Group::Torso => "Torso",
            Group::Head => "Head",
            Group::Neck => "Neck",
            Group::RArm => "RArm",
            Group::LArm => "LArm",
            Group::RWrist => "RWrist",
            Group::LWrist => "LWrist",
        }
    }

    /// The group of a model joint name, `None` for other names.
    pub fn of_joint(name: &str) -> Option<Group> {
        Some(match name {
            "spine" | "chest" => Group::Torso,
            "neck" => Group::Neck,
            "head" => Group::Head,
            "r_collar" | "r_shoulder" | "r_elbow" => Group::RArm,
            "r_wrist" => Group::RWrist,
            "l_collar" | "l_shoulder" | "l_elbow" => Group::LArm,
            "l_wrist" => Group::LWrist,
            _ => return None,
        })
    }
}

/// The largest offset or tip a skeleton may have, in cm (10 km).
pub const MAX_OFFSET_CM: f64 = 1e6;

/// A skeleton for forward kinematics: joints in pose order, each with its
/// parent (earlier in the list), the offset of its origin from the parent's
/// origin in the parent's frame, and its tip (the reported point) in its own
/// frame. Lengths in centimetres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    /// Joint names in pose order.
    pub joints: Vec<String>,
    /// Parent index of each joint (`null` for the root).
    pub parents: Vec<Option<usize>>,
    /// Origin of each joint relative to its parent's origin, in the parent's
    /// rest frame (cm). The root's offset places it relative to the world
    /// origin (0 for imported skeletons: root translation is not modelled).
    pub offsets: Vec<[f64; 3]>,
    /// The reported point of each joint in its own rest frame (cm).
    pub tips: Vec<[f64; 3]>,
}

impl Skeleton {
    /// Number of joints `J`.
    pub fn num_joints(&self) -> usize {
        self.joints.len()
    }

    /// Pose dimension `p = 4J`.
    pub fn pose_dim(&self) -> usize {
        4 * self.joints.len()
    }

    /// The index of a joint by name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j == name)
    }

    /// Checks the lengths agree, parents come first, names are unique and all
    /// numbers are finite.
    pub fn validate(&self) -> Result<(), DataError> {
        let j = self.joints.len();
        if j == 0 {
            return Err(DataError::invalid("skeleton has no joints"));
        }
        if self.parents.len() != j || self.offsets.len() != j || self.tips.len() != j {
            return Err(DataError::invalid(format!(
                "skeleton lists {} joints but {} parents, {} offsets and {} tips",
                j,
                self.parents.len(),
                self.offsets.len(),
                self.tips.len()
            )));
        }
        for (i, p) in self.parents.iter().enumerate() {
            match p {
                None if i != 0 => {
                    return Err(DataError::invalid(format!(
                        "skeleton joint '{}' has no parent; only the first joint may be the root",
                        self.joints[i]
                    )));
                }
                Some(_) if i == 0 => {
                    return Err(DataError::invalid(format!("skeleton root '{}' must have no parent", self.joints[0])));
                }
                Some(p) if *p >= i => {
                    return Err(DataError::invalid(format!(
                        "skeleton joint '{}' has parent index {} which does not come before it",
                        self.joints[i], p
                    )));
                }
                _ => {}
            }
        }
        for (i, name) in self.joints.iter().enumerate() {
            if self.joints[..i].contains(name) {
                return Err(DataError::invalid(format!("skeleton joint name '{name}' appears twice")));
            }
            let finite = self.offsets[i].iter().chain(&self.tips[i]).all(|v| v.is_finite());
            if !finite {
                return Err(DataError::invalid(format!("skeleton joint '{name}' has a non-finite offset or tip")));
            }
            // Far past any body (10 km): the joint positions, sums of
            // offsets, would overflow to infinity and NaN in FK.
            if let Some(v) = self.offsets[i].iter().chain(&self.tips[i]).find(|v| v.abs() > MAX_OFFSET_CM) {
                return Err(DataError::invalid(format!(
                    "skeleton joint '{name}' has an offset or tip of {v:e} cm, beyond +-{MAX_OFFSET_CM:e} cm"
                )));
            }
        }
        Ok(())
    }

    /// The joints of each reporting group present in this skeleton, in the
    /// order of [`Group::ALL`] (groups without joints are left out).
    pub fn groups(&self) -> Vec<(Group, Vec<usize>)> {
        Group::ALL
            .iter()
            .filter_map(|&g| {
                let members: Vec<usize> = self
                    .joints
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| Group::of_joint(n) == Some(g))
                    .map(|(i, _)| i)
                    .collect();
                (!members.is_empty()).then_some((g, members))
            })
            .collect()
    }

    /// The reference adult of the synthetic data (height scale 1): a T-pose
    /// with arms along -X (right) and +X (left).
    pub fn reference() -> Skeleton {
        Skeleton::reference_scaled(1.0)
    }

    /// The reference skeleton with every length multiplied by `scale`.
    pub fn reference_scaled(scale: f64) -> Skeleton {
        let s = |v: [f64; 3]| [v[0] * scale, v[1] * scale, v[2] * scale];
        let m = |v: [f64; 3]| [-v[0], v[1], v[2]];
        let chest = [0.0, 18.0, 0.0];
        let neck = [0.0, 24.0, -1.0];
        let head = [0.0, 10.0, 1.5];
        let head_tip = [0.0, 18.0, 5.0];
        let r_collar = [-3.0, 20.0, 0.0];
        let r_shoulder = [-15.0, 1.0, -2.0];
        let r_elbow = [-28.0, 0.0, 0.0];
        let r_wrist = [-25.0, 0.0, 0.0];
        let r_hand = [-10.0, -1.0, 2.5];
        let offsets = [
            [0.0, 0.0, 0.0],
            chest,
            neck,
            head,
            r_collar,
            r_shoulder,
            r_elbow,
            r_wrist,
            m(r_collar),
            m(r_shoulder),
            m(r_elbow),
            m(r_wrist),
        ];
        let mut tips = [[0.0; 3]; 12];
        for (j, child) in MODEL_TIP_CHILD.iter().enumerate() {
            if let Some(c) = child {
                tips[j] = offsets[*c];
            }
        }
        tips[3] = head_tip;
        tips[7] = r_hand;
        tips[11] = m(r_hand);
        Skeleton {
            joints: MODEL_JOINTS.iter().map(|s| s.to_string()).collect(),
            parents: MODEL_PARENTS.to_vec(),
            offsets: offsets.iter().map(|&v| s(v)).collect(),
            tips: tips.iter().map(|&v| s(v)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_tables_are_consistent() {
        for (j, p) in MODEL_PARENTS.iter().enumerate() {
            if let Some(p) = p {
                assert!(*p < j);
            }
        }
        for (j, c) in MODEL_TIP_CHILD.iter().enumerate() {
            if let Some(c) = c {
                assert_eq!(MODEL_PARENTS[*c], Some(j), "tip child of {j} must be its child");
            }
        }
    }

    #[test]
    fn groups_cover_every_model_joint_once() {
        let s = Skeleton::reference();
        let groups = s.groups();
        assert_eq!(groups.len(), 7);
        let mut seen = vec![0; 12];
        for (_, members) in &groups {
            for &m in members {
                seen[m] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "{seen:?}");
        assert_eq!(groups[0], (Group::Torso, vec![0, 1]));
        assert_eq!(groups[3], (Group::RArm, vec![4, 5, 6]));
        assert_eq!(Group::of_joint("l_wrist"), Some(Group::LWrist));
        assert_eq!(Group::of_joint("hips"), None);
    }

    #[test]
    fn reference_is_valid_and_symmetric() {
        let s = Skeleton::reference_scaled(1.1);
        s.validate().unwrap();
        assert_eq!(s.pose_dim(), 48);
        for (r, l) in [(4, 8), (5, 9), (6, 10), (7, 11)] {
            assert_eq!(s.offsets[r][0], -s.offsets[l][0]);
            assert_eq!(s.tips[r][1], s.tips[l][1]);
        }
        assert!((s.offsets[6][0] + 28.0 * 1.1).abs() < 1e-12);
    }

    /// An offset of -1e308 is finite, but positions summed from it are not:
    /// a session's skeleton with one drew 480 `NaN` coordinates in an SVG.
    #[test]
    fn validate_rejects_offsets_past_any_body() {
        let mut s = Skeleton::reference();
        s.offsets[5][0] = -1e308;
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains(&format!("'{}'", s.joints[5])) && e.contains("-1e308 cm"), "{e}");
        let mut s = Skeleton::reference();
        s.tips[2][1] = 2e6;
        assert!(s.validate().unwrap_err().to_string().contains("beyond +-1e6 cm"));
        s.tips[2][1] = 1e6;
        s.validate().unwrap();
    }

    #[test]
    fn validate_rejects_bad_skeletons() {
        let mut s = Skeleton::reference();
        s.parents[3] = Some(5);
        assert!(s.validate().unwrap_err().to_string().contains("head"));
        let mut s = Skeleton::reference();
        s.tips.pop();
        assert!(s.validate().is_err());
        let mut s = Skeleton::reference();
        s.offsets[2][1] = f64::NAN;
        assert!(s.validate().unwrap_err().to_string().contains("neck"));
        let mut s = Skeleton::reference();
        s.joints[4] = "spine".into();
        assert!(s.validate().unwrap_err().to_string().contains("twice"));
    }

    #[test]
    fn skeleton_json_round_trip() {
        let s = Skeleton::reference();
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"parents\":[null,0,1,2,1"));
        let back: Skeleton = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
    }
}
