//! The stick figure of a skeleton: which points are drawn, which bones join
//! them, the head circle and its nose tick, and the points of every frame by
//! forward kinematics ([`dram_data::fk::Fk`]).
//!
//! Every joint's reported point (its FK tip, the distal end of the bone it
//! rotates) is a drawn point; a bone joins each joint's origin to its tip. A
//! joint's origin is its parent's tip when the skeleton says so (the offset
//! equals the parent's tip, as for the spine chain and the arms below the
//! shoulder); otherwise (the collars, which hang from the chest beside the
//! neck) the origin is an extra point with a short connector from the
//! parent's tip. The joint named `head` is drawn as a circle over its bone
//! with a nose tick along the head's forward (+Z) axis, so nods and turns are
//! visible; other terminal joints (the hands) get a dot. The root's origin is
//! fixed (root translation is not modelled) and carries a short pelvis bar
//! across the person's X axis as a visual anchor.

use dram_data::Skeleton;
use dram_data::fk::Fk;
use dram_data::quat::{add3, norm3};

use crate::error::RenderError;

/// How a per-frame point is computed from the FK of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    /// The reported point (tip) of a joint.
    Tip(usize),
    /// The origin of a joint.
    Origin(usize),
    /// A point fixed in a joint's local frame.
    Local(usize, [f64; 3]),
}

/// The head circle of a figure (indices into the figure's points).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Head {
    /// The head's origin (top of the neck).
    pub(crate) base: usize,
    /// The head's reported point (crown).
    pub(crate) tip: usize,
    /// The end of the nose tick, `1.35 r` ahead of the circle's centre.
    pub(crate) nose: usize,
    /// Radius in cm.
    pub(crate) radius: f64,
}

/// Length of the nose tick's end from the head centre, in head radii.
pub(crate) const NOSE_REACH: f64 = 1.35;

/// Drawn points and their connections. Points `0..dynamic` change per frame;
/// points `dynamic..` are `statics`, fixed in the person's frame.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Topology {
    sources: Vec<Source>,
    /// Fixed points (cm, the person's frame).
    pub(crate) statics: Vec<[f64; 3]>,
    /// Pairs of point indices.
    pub(crate) bones: Vec<(usize, usize)>,
    /// The head circle, when the skeleton has a `head` joint.
    pub(crate) head: Option<Head>,
    /// Points drawn as dots (hand tips).
    pub(crate) hands: Vec<usize>,
    /// Rest height: the highest rest point above the root origin (cm).
    pub(crate) rest_height: f64,
}

impl Topology {
    /// Number of per-frame points.
    pub(crate) fn dynamic(&self) -> usize {
        self.sources.len()
    }

    /// Number of points, per-frame and fixed.
    pub(crate) fn len(&self) -> usize {
        self.sources.len() + self.statics.len()
    }

    /// The stick figure of `skel`, which must pass [`Skeleton::validate`].
    pub(crate) fn new(skel: &Skeleton) -> Result<Topology, RenderError> {
        skel.validate().map_err(|e| RenderError::input("skeleton", e.to_string()))?;
        let j_count = skel.num_joints();
        let mut sources: Vec<Source> = (0..j_count).map(Source::Tip).collect();
        let mut bones = Vec::new();
        let head_joint = skel.index_of("head");
        let mut has_child = vec![false; j_count];
        // The point where each joint's bone starts; usize::MAX = root origin (fixed).
        let mut origin_point = vec![usize::MAX; j_count];
        for j in 1..j_count {
            let Some(p) = skel.parents.get(j).copied().flatten() else { continue };
            has_child[p] = true;
            let shared = norm3(dram_data::quat::sub3(skel.offsets[j], skel.tips[p])) < 1e-6;
            if shared {
                origin_point[j] = p;
            } else {
                sources.push(Source::Origin(j));
                let o = sources.len() - 1;
                origin_point[j] = o;
                bones.push((p, o));
            }
        }
        let mut head = None;
        if let Some(h) = head_joint {
            let tip = skel.tips[h];
            let radius = 0.55 * norm3(tip);
            if radius > 1e-6 {
                let centre = [tip[0] * 0.5, tip[1] * 0.5, tip[2] * 0.5];
                sources.push(Source::Local(h, [centre[0], centre[1], centre[2] + NOSE_REACH * radius]));
                let nose = sources.len() - 1;
                let base = if origin_point[h] == usize::MAX {
                    sources.push(Source::Origin(h));
                    sources.len() - 1
                } else {
                    origin_point[h]
                };
                head = Some(Head { base, tip: h, nose, radius });
            }
        }
        let dynamic = sources.len();
        let root_point = dynamic;
        let mut statics = vec![skel.offsets[0]];
        for j in 0..j_count {
            if head.is_some() && Some(j) == head_joint {
                continue;
            }
            let from = if origin_point[j] == usize::MAX { root_point } else { origin_point[j] };
            bones.push((from, j));
        }
        let hands = (0..j_count).filter(|&j| !has_child[j] && Some(j) != head_joint).collect();

        // Rest pose: height for spacing, shoulder width for the pelvis bar.
        let identity: Vec<f32> = (0..j_count).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect();
        let rest =
            dram_data::fk::positions(skel, &identity).map_err(|e| RenderError::input("skeleton", e.to_string()))?;
        let root = skel.offsets[0];
        let rest_height = rest.iter().map(|p| p[1] - root[1]).fold(0.0, f64::max);
        if let (Some(r), Some(l)) = (skel.index_of("r_collar"), skel.index_of("l_collar")) {
            let half = 0.4 * (rest[l][0] - rest[r][0]).abs();
            if half > 1e-6 {
                statics.push([root[0] - half, root[1], root[2]]);
                statics.push([root[0] + half, root[1], root[2]]);
                bones.push((dynamic + 1, dynamic + 2));
            }
        }
        Ok(Topology { sources, statics, bones, head, hands, rest_height })
    }

    /// The per-frame points of `poses` (`[T, 4J]`, checked by the caller to
    /// be finite and of whole frames): `[T, dynamic]` points in cm, in the
    /// person's frame.
    pub(crate) fn points(&self, skel: &Skeleton, poses: &[f32]) -> Result<Vec<[f64; 3]>, RenderError> {
        let p = skel.pose_dim();
        let j_count = skel.num_joints();
        let mut fk = Fk::new(skel).map_err(|e| RenderError::input("skeleton", e.to_string()))?;
        let mut tips = vec![[0.0; 3]; j_count];
        let frames = poses.len().checked_div(p).unwrap_or(0);
        let mut out = Vec::with_capacity(frames * self.sources.len());
        for (t, pose) in poses.chunks_exact(p.max(1)).enumerate() {
            fk.frame(pose, t, &mut tips).map_err(|e| RenderError::input("poses", e.to_string()))?;
            let origins = fk.origins();
            let globals = fk.globals();
            for s in &self.sources {
                out.push(match *s {
                    Source::Tip(j) => tips[j],
                    Source::Origin(j) => origins[j],
                    Source::Local(j, v) => add3(origins[j], globals[j].rotate(v)),
                });
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dram_data::quat::{Axis, Quat, sub3};

    fn identity(j: usize) -> Vec<f32> {
        (0..j).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect()
    }

    #[test]
    fn reference_figure_layout() {
        let s = Skeleton::reference();
        let t = Topology::new(&s).unwrap();
        // 12 tips, the two collar origins, the nose.
        assert_eq!(t.dynamic(), 15);
        // Root origin and the two pelvis ends.
        assert_eq!(t.statics.len(), 3);
        let head = t.head.unwrap();
        assert_eq!(head.tip, 3);
        assert_eq!(head.base, 2, "the head starts at the neck's tip");
        assert_eq!(t.hands, vec![7, 11]);
        // 11 joint bones (no head bone), two collar connectors, the pelvis bar.
        assert_eq!(t.bones.len(), 14);
        assert!(t.bones.contains(&(15, 0)), "root origin to the spine tip");
        assert!(t.bones.contains(&(6, 7)), "wrist to hand");
        assert!(t.bones.contains(&(1, 12)) && t.bones.contains(&(12, 4)), "neck base, collar origin, shoulder");
        assert!(t.bones.iter().all(|&(a, b)| a < t.len() && b < t.len()));
        assert!((t.rest_height - 70.0).abs() < 1e-9, "{}", t.rest_height);
    }

    #[test]
    fn points_follow_fk_and_the_nose_turns_with_the_head() {
        let s = Skeleton::reference();
        let t = Topology::new(&s).unwrap();
        let mut pose = identity(12);
        let rest = t.points(&s, &pose).unwrap();
        let fk = dram_data::fk::positions(&s, &pose).unwrap();
        for j in 0..12 {
            assert_eq!(rest[j], fk[j]);
        }
        let head = t.head.unwrap();
        let nose = rest[head.nose];
        let centre =
            [(rest[2][0] + rest[3][0]) / 2.0, (rest[2][1] + rest[3][1]) / 2.0, (rest[2][2] + rest[3][2]) / 2.0];
        let ahead = sub3(nose, centre);
        assert!(ahead[0].abs() < 1e-9 && ahead[1].abs() < 1e-9);
        assert!(ahead[2] > 0.99 * NOSE_REACH * head.radius, "the nose points forward (+Z): {ahead:?}");
        // Turn the head 90 degrees to the person's left (+Y rotation takes +Z to +X).
        pose[12..16].copy_from_slice(&Quat::about(Axis::Y, std::f64::consts::FRAC_PI_2).to_f32());
        let turned = t.points(&s, &pose).unwrap();
        let c2 = |p: &[[f64; 3]]| [(p[2][0] + p[3][0]) / 2.0, (p[2][1] + p[3][1]) / 2.0, (p[2][2] + p[3][2]) / 2.0];
        let ahead = sub3(turned[head.nose], c2(&turned));
        assert!(ahead[0] > 0.99 * NOSE_REACH * head.radius && ahead[2].abs() < 1e-3, "{ahead:?}");
        assert_eq!(turned.len(), 15);
    }

    #[test]
    fn a_skeleton_without_head_or_collars() {
        let s = Skeleton {
            joints: vec!["a".into(), "b".into()],
            parents: vec![None, Some(0)],
            offsets: vec![[0.0; 3], [0.0, 5.0, 0.0]],
            tips: vec![[0.0, 10.0, 0.0], [0.0, 5.0, 0.0]],
        };
        let t = Topology::new(&s).unwrap();
        assert_eq!(t.dynamic(), 3, "b's origin is not a's tip: an extra point");
        assert!(t.head.is_none());
        assert_eq!(t.statics.len(), 1);
        assert_eq!(t.hands, vec![1]);
        let pts = t.points(&s, &identity(2)).unwrap();
        assert_eq!(pts[2], [0.0, 5.0, 0.0]);
        let mut bad = s.clone();
        bad.parents[1] = Some(1);
        assert!(Topology::new(&bad).unwrap_err().to_string().starts_with("skeleton:"));
    }
}
