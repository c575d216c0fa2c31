//! Model poses back to BVH: on the model skeleton itself, or on the skeleton
//! of a given BVH file (the one the joint map was resolved against).
//!
//! The model-skeleton file has a root joint (default `hips`, six channels
//! `Xposition Yposition Zposition Zrotation Xrotation Yrotation`) at a fixed
//! position with zero rotation, then the 12 model joints with channels
//! `Zrotation Xrotation Yrotation` and `End Site`s at the tips of the terminal
//! joints: the form Blender's BVH importer and most tools read.

use crate::bvh::{Bvh, BvhJoint, Channel};
use crate::error::DataError;
use crate::jointmap::ResolvedMap;
use crate::quat::{Axis, Quat, from_euler, is_tait_bryan, to_euler};
use crate::skeleton::Skeleton;

/// The rotation order written for model joints.
pub const MODEL_ROTATION_ORDER: [Axis; 3] = [Axis::Z, Axis::X, Axis::Y];

/// Options for [`model_bvh`].
#[derive(Debug, Clone, PartialEq)]
pub struct ModelBvhOptions {
    /// Name of the root joint placed above the model's first joint.
    pub root_name: String,
    /// The root's fixed position (cm).
    pub root_position: [f64; 3],
    /// Offset of the model's first joint from the root (cm).
    pub spine_offset: [f64; 3],
}

impl Default for ModelBvhOptions {
    fn default() -> Self {
        ModelBvhOptions { root_name: "hips".into(), root_position: [0.0, 100.0, 0.0], spine_offset: [0.0, 0.0, 0.0] }
    }
}

/// The BVH hierarchy of a model skeleton (see the module documentation).
pub fn model_hierarchy(skel: &Skeleton, opts: &ModelBvhOptions) -> Result<Vec<BvhJoint>, DataError> {
    skel.validate()?;
    if skel.index_of(&opts.root_name).is_some() {
        return Err(DataError::config(format!("root name '{}' is also a skeleton joint", opts.root_name)));
    }
    let mut joints = vec![BvhJoint {
        name: opts.root_name.clone(),
        parent: None,
        offset: [0.0; 3],
        channels: vec![
            Channel::Xposition,
            Channel::Yposition,
            Channel::Zposition,
            Channel::Zrotation,
            Channel::Xrotation,
            Channel::Yrotation,
        ],
        end_site: None,
    }];
    let has_child: Vec<bool> = (0..skel.num_joints()).map(|j| skel.parents.contains(&Some(j))).collect();
    for j in 0..skel.num_joints() {
        let parent = skel.parents[j].map(|p| p + 1).unwrap_or(0);
        joints.push(BvhJoint {
            name: skel.joints[j].clone(),
            parent: Some(parent),
            offset: if skel.parents[j].is_none() { opts.spine_offset } else { skel.offsets[j] },
            channels: Channel::rotations(MODEL_ROTATION_ORDER).to_vec(),
            end_site: (!has_child[j]).then_some(skel.tips[j]),
        });
    }
    Ok(joints)
}

fn check_poses(poses: &[f32], p: usize, fps: f64) -> Result<usize, DataError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(DataError::config(format!("fps {fps} must be a positive number")));
    }
    if p == 0 || !poses.len().is_multiple_of(p) || poses.is_empty() {
        return Err(DataError::invalid(format!(
            "pose array of {} values is not a non-empty whole number of {p}-value frames",
            poses.len()
        )));
    }
    if let Some(k) = poses.iter().position(|v| !v.is_finite()) {
        return Err(DataError::invalid(format!("pose frame {}, value {}: not finite", k / p, k % p)));
    }
    Ok(poses.len() / p)
}

fn quat_at(poses: &[f32], t: usize, p: usize, j: usize) -> Quat {
    let o = t * p + 4 * j;
    Quat::new(poses[o] as f64, poses[o + 1] as f64, poses[o + 2] as f64, poses[o + 3] as f64)
        .normalized()
        .unwrap_or(Quat::IDENTITY)
}

/// `[T, 4J]` model poses at `fps` as a BVH on the model skeleton.
pub fn model_bvh(skel: &Skeleton, poses: &[f32], fps: f64, opts: &ModelBvhOptions) -> Result<Bvh, DataError> {
    let joints = model_hierarchy(skel, opts)?;
    let p = skel.pose_dim();
    let frames = check_poses(poses, p, fps)?;
    let c: usize = joints.iter().map(|j| j.channels.len()).sum();
    let mut motion = Vec::with_capacity(frames * c);
    for t in 0..frames {
        motion.extend(opts.root_position.iter().map(|&v| v as f32));
        motion.extend([0.0f32; 3]);
        for j in 0..skel.num_joints() {
            let e = to_euler(quat_at(poses, t, p, j), MODEL_ROTATION_ORDER).unwrap_or([0.0; 3]);
            motion.extend(e.iter().map(|a| a.to_degrees() as f32));
        }
    }
    let bvh = Bvh { joints, frame_time: 1.0 / fps, frames, motion };
    bvh.validate()?;
    Ok(bvh)
}

/// `[T, 48]` model poses at `fps` written onto `template`'s skeleton, using
/// the map resolved against it: each mapped joint gets its model rotation in
/// its own channel order; every other channel (the skipped joints between
/// mapped ones, the joints above the mapped spine, the root position, legs,
/// fingers) keeps the template's first frame, and each mapped joint's local
/// rotation undoes that of the skipped joints above it, so that its rotation
/// relative to its mapped parent is the model's.
pub fn retarget_bvh(template: &Bvh, map: &ResolvedMap, poses: &[f32], fps: f64) -> Result<Bvh, DataError> {
    template.validate()?;
    map.check_fits(template)?;
    let frames = check_poses(poses, 48, fps)?;
    let starts = template.channel_starts();
    let c = template.channel_count();
    // Per mapped joint: (model index, channel slots of its three rotations, order).
    let mut mapped = Vec::with_capacity(12);
    for (j, &src) in map.source.iter().enumerate() {
        let joint = template
            .joints
            .get(src)
            .ok_or_else(|| DataError::invalid("joint map was resolved against a different skeleton".to_string()))?;
        let mut slots = Vec::new();
        let mut order = Vec::new();
        for (i, ch) in joint.channels.iter().enumerate() {
            if let Some(a) = ch.rotation_axis() {
                slots.push(starts[src] + i);
                order.push(a);
            }
        }
        if order.len() != 3 || !is_tait_bryan([order[0], order[1], order[2]]) {
            return Err(DataError::invalid(format!(
                "joint '{}' has rotation channels {:?}; writing a model rotation needs three different axes",
                joint.name, order
            )));
        }
        mapped.push((j, [slots[0], slots[1], slots[2]], [order[0], order[1], order[2]]));
    }
    // The skipped joints of each path (above the mapped spine: the root,
    // world nodes; between mapped joints: a Spine1, a clavicle) keep the
    // template's first frame, as the limbs hanging off them do; the mapped
    // joint's local rotation undoes theirs so that its rotation relative to
    // its mapped parent is the model's. (Zeroing them turned every unmapped
    // limb hanging off them, and moved the joints below them.)
    let base: Vec<f32> = if template.frames > 0 { template.motion[..c].to_vec() } else { vec![0.0; c] };
    let base_rotation = |k: usize| -> Quat {
        let (axes, angles): (Vec<Axis>, Vec<f64>) = template.joints[k]
            .channels
            .iter()
            .enumerate()
            .filter_map(|(i, ch)| ch.rotation_axis().map(|a| (a, (base[starts[k] + i] as f64).to_radians())))
            .unzip();
        from_euler(&axes, &angles)
    };
    let skipped_inv: Vec<Quat> = map
        .paths
        .iter()
        .map(|path| {
            let skipped = &path[..path.len().saturating_sub(1)];
            let q = skipped.iter().fold(Quat::IDENTITY, |q, &k| q * base_rotation(k));
            q.normalized().unwrap_or(Quat::IDENTITY).conj()
        })
        .collect();
    let mut motion = Vec::with_capacity(frames * c);
    let mut row = base.clone();
    for t in 0..frames {
        row.copy_from_slice(&base);
        for (j, slots, order) in &mapped {
            let q = skipped_inv[*j] * quat_at(poses, t, 48, *j);
            let e = to_euler(q, *order).unwrap_or([0.0; 3]);
            for k in 0..3 {
                row[slots[k]] = e[k].to_degrees() as f32;
            }
        }
        motion.extend_from_slice(&row);
    }
    let bvh = Bvh { joints: template.joints.clone(), frame_time: 1.0 / fps, frames, motion };
    bvh.validate()?;
    Ok(bvh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{parse, to_string};
    use crate::fk::positions;
    use crate::jointmap::{MapChoice, resolve};
    use crate::quat::{norm3, sub3};
    use crate::rng::Rng;

    fn random_poses(frames: usize, seed: u64) -> Vec<f32> {
        let mut r = Rng::new(seed);
        let mut out = Vec::new();
        for _ in 0..frames * 12 {
            let v = [r.range(-1.2, 1.2), r.range(-1.2, 1.2), r.range(-1.2, 1.2)];
            out.extend_from_slice(&Quat::from_rotvec(v).to_f32());
        }
        out
    }

    fn max_point_error(skel: &Skeleton, a: &[f32], b: &[f32]) -> f64 {
        let pa = positions(skel, a).unwrap();
        let pb = positions(skel, b).unwrap();
        pa.iter().zip(&pb).map(|(x, y)| norm3(sub3(*x, *y))).fold(0.0, f64::max)
    }

    #[test]
    fn model_bvh_round_trips_through_text_and_import() {
        let skel = Skeleton::reference_scaled(0.95);
        let poses = random_poses(20, 3);
        let bvh = model_bvh(&skel, &poses, 90.0, &ModelBvhOptions::default()).unwrap();
        let text = to_string(&bvh, 6).unwrap();
        let back = parse(text.as_bytes()).unwrap();
        let map = resolve(&back, &MapChoice::Auto, 1.0).unwrap();
        assert_eq!(map.map_name, "dram");
        for j in 0..12 {
            for k in 0..3 {
                assert!((map.skeleton.offsets[j][k] - skel.offsets[j][k]).abs() < 1e-6);
                assert!((map.skeleton.tips[j][k] - skel.tips[j][k]).abs() < 1e-6);
            }
        }
        let again = map.model_poses(&back).unwrap();
        assert!(max_point_error(&skel, &poses, &again) < 1e-3);
        assert!((back.fps() - 90.0).abs() < 1e-9);
    }

    #[test]
    fn retarget_onto_a_foreign_skeleton_round_trips() {
        let text = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n\
JOINT Spine\n{\nOFFSET 0 10 0\nCHANNELS 3 Yrotation Xrotation Zrotation\n\
JOINT Spine1\n{\nOFFSET 0 10 0\nCHANNELS 3 Yrotation Xrotation Zrotation\n\
JOINT Spine2\n{\nOFFSET 0 10 0\nCHANNELS 3 Xrotation Zrotation Yrotation\n\
JOINT Neck\n{\nOFFSET 0 15 0\nCHANNELS 3 Zrotation Yrotation Xrotation\n\
JOINT Head\n{\nOFFSET 0 10 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 15 5\n}\n}\n}\n\
JOINT RightShoulder\n{\nOFFSET -4 12 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n\
JOINT RightArm\n{\nOFFSET -12 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n\
JOINT RightForeArm\n{\nOFFSET -27 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n\
JOINT RightHand\n{\nOFFSET -25 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET -9 0 2\n}\n}\n}\n}\n}\n\
JOINT LeftShoulder\n{\nOFFSET 4 12 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n\
JOINT LeftArm\n{\nOFFSET 12 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n\
JOINT LeftForeArm\n{\nOFFSET 27 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n\
JOINT LeftHand\n{\nOFFSET 25 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 9 0 2\n}\n}\n}\n}\n}\n}\n}\n}\n\
JOINT LeftUpLeg\n{\nOFFSET 9 -5 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 -40 0\n}\n}\n}\n\
MOTION\nFrames: 1\nFrame Time: 0.0333333\n1 95 2 10 20 30 5 5 5 4 4 4 3 3 3 2 2 2 1 1 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 7 8 9\n";
        let template = parse(text.as_bytes()).unwrap();
        let map = resolve(&template, &MapChoice::Auto, 1.0).unwrap();
        assert_eq!(map.map_name, "mixamo");
        let poses = random_poses(5, 11);
        let out = retarget_bvh(&template, &map, &poses, 90.0).unwrap();
        // Legs keep the template's first frame, the root keeps its position.
        let last = out.frame(4).unwrap();
        assert_eq!(&last[last.len() - 3..], &[7.0, 8.0, 9.0]);
        assert_eq!(&last[..3], &[1.0, 95.0, 2.0]);
        // The root keeps its rotation (the leg hangs off it), and so do
        // skipped joints between mapped ones (Spine1).
        assert_eq!(&last[3..6], &[10.0, 20.0, 30.0]);
        assert_eq!(&last[9..12], &[4.0, 4.0, 4.0]);
        let back = parse(to_string(&out, 6).unwrap().as_bytes()).unwrap();
        let again = map.model_poses(&back).unwrap();
        assert!(max_point_error(&map.skeleton, &poses, &again) < 1e-3);
    }

    #[test]
    fn bad_inputs() {
        let skel = Skeleton::reference();
        assert!(model_bvh(&skel, &[1.0; 47], 90.0, &ModelBvhOptions::default()).is_err());
        assert!(model_bvh(&skel, &[1.0; 48], 0.0, &ModelBvhOptions::default()).is_err());
        let mut p = vec![0.0f32; 48];
        p[5] = f32::INFINITY;
        assert!(model_bvh(&skel, &p, 90.0, &ModelBvhOptions::default()).is_err());
        let opts = ModelBvhOptions { root_name: "chest".into(), ..ModelBvhOptions::default() };
        assert!(model_bvh(&skel, &[1.0; 48], 90.0, &opts).is_err());
    }

    #[test]
    fn retarget_keeps_a_rotated_root_so_unmapped_limbs_stay_put() {
        // A Z-up recording: the root carries a constant -90 degree X rotation
        // (its offsets are Z up) and a leg hangs off it. Retargeting the
        // file's own model poses must give back the same pose everywhere:
        // zeroing the root rotation kept the upper body (composed into
        // spine) but turned the unmapped leg by 90 degrees.
        let skel = Skeleton::reference();
        let mut b = model_bvh(&skel, &random_poses(3, 5), 30.0, &ModelBvhOptions::default()).unwrap();
        b.joints.push(BvhJoint {
            name: "l_leg".into(),
            parent: Some(0),
            offset: [9.0, 0.0, -5.0],
            channels: Channel::rotations(MODEL_ROTATION_ORDER).to_vec(),
            end_site: Some([0.0, 0.0, -40.0]),
        });
        let c = b.channel_count();
        let old = c - 3;
        let mut motion = Vec::new();
        for t in 0..b.frames {
            motion.extend_from_slice(&b.motion[t * old..(t + 1) * old]);
            motion.extend_from_slice(&[5.0, 10.0, -15.0]);
            // Root channels: X Y Z position, then Z X Y rotation.
            motion[t * c + 3..t * c + 6].copy_from_slice(&[0.0, -90.0, 0.0]);
        }
        b.motion = motion;
        let map = resolve(&b, &MapChoice::Named("dram".into()), 1.0).unwrap();
        let poses = map.model_poses(&b).unwrap();
        let out = retarget_bvh(&b, &map, &poses, 30.0).unwrap();
        for t in 0..b.frames {
            let (g0, o0) = b.global_pose(t).unwrap();
            let (g1, o1) = out.global_pose(t).unwrap();
            for k in 0..b.joints.len() {
                assert!(g0[k].angle_to(g1[k]) < 1e-5, "frame {t}, {}: rotation differs", b.joints[k].name);
                assert!(norm3(sub3(o0[k], o1[k])) < 1e-3, "frame {t}, {}: origin differs", b.joints[k].name);
            }
        }
    }

    #[test]
    fn retarget_keeps_rotated_joints_between_mapped_ones_so_their_limbs_stay_put() {
        // Mixamo-like, with two unmapped joints between mapped ones, each
        // with a constant rotation and an unmapped child of its own: Spine1
        // (between spine and chest) carrying a pack, and a clavicle (between
        // chest and the mapped RightShoulder) carrying a scapula. Retargeting
        // the file's own model poses must give back the same pose for every
        // joint: zeroing the in-between joints kept the mapped joints' global
        // rotations (theirs composed in) but turned the pack and the scapula,
        // and moved every joint below them.
        let zxy = Channel::rotations(MODEL_ROTATION_ORDER).to_vec();
        // (name, parent, offset, end site)
        type Spec = (&'static str, Option<usize>, [f64; 3], Option<[f64; 3]>);
        let spec: [Spec; 20] = [
            ("Hips", None, [0.0, 100.0, 0.0], None),
            ("Spine", Some(0), [0.0, 10.0, 0.0], None),
            ("Spine1", Some(1), [0.0, 10.0, 0.0], None),
            ("Pack", Some(2), [0.0, 5.0, -15.0], Some([0.0, 20.0, 0.0])),
            ("Spine2", Some(2), [0.0, 10.0, 0.0], None),
            ("Neck", Some(4), [0.0, 15.0, 0.0], None),
            ("Head", Some(5), [0.0, 10.0, 0.0], Some([0.0, 15.0, 5.0])),
            ("RightClavicle", Some(4), [-3.0, 10.0, 0.0], None),
            ("RightScapula", Some(7), [-2.0, 0.0, -6.0], Some([-8.0, -3.0, 0.0])),
            ("RightShoulder", Some(7), [-6.0, 2.0, 0.0], None),
            ("RightArm", Some(9), [-10.0, 0.0, 0.0], None),
            ("RightForeArm", Some(10), [-27.0, 0.0, 0.0], None),
            ("RightHand", Some(11), [-25.0, 0.0, 0.0], Some([-9.0, 0.0, 2.0])),
            ("LeftShoulder", Some(4), [4.0, 12.0, 0.0], None),
            ("LeftArm", Some(13), [12.0, 0.0, 0.0], None),
            ("LeftForeArm", Some(14), [27.0, 0.0, 0.0], None),
            ("LeftHand", Some(15), [25.0, 0.0, 0.0], Some([9.0, 0.0, 2.0])),
            ("RightUpLeg", Some(0), [-9.0, -5.0, 0.0], None),
            ("RightLeg", Some(17), [0.0, -40.0, 0.0], Some([0.0, -40.0, 0.0])),
            ("LeftUpLeg", Some(0), [9.0, -5.0, 0.0], Some([0.0, -40.0, 0.0])),
        ];
        let joints: Vec<BvhJoint> = spec
            .iter()
            .map(|&(name, parent, offset, end_site)| {
                let mut channels = zxy.clone();
                if parent.is_none() {
                    channels.splice(0..0, [Channel::Xposition, Channel::Yposition, Channel::Zposition]);
                }
                BvhJoint { name: name.into(), parent, offset, channels, end_site }
            })
            .collect();
        let unmapped =
            ["Hips", "Spine1", "Pack", "RightClavicle", "RightScapula", "RightUpLeg", "RightLeg", "LeftUpLeg"];
        let frames = 6;
        let mut r = Rng::new(17);
        let mut motion = Vec::new();
        for _ in 0..frames {
            motion.extend_from_slice(&[1.0, 95.0, 2.0]);
            for (k, j) in joints.iter().enumerate() {
                if unmapped.contains(&j.name.as_str()) {
                    // Constant (the template's first frame is what they keep).
                    motion.extend_from_slice(&[8.0 + k as f32, -25.0 + 3.0 * k as f32, 12.0 - 2.0 * k as f32]);
                } else {
                    motion.extend((0..3).map(|_| r.range(-60.0, 60.0) as f32));
                }
            }
        }
        let b = Bvh { joints, frame_time: 1.0 / 30.0, frames, motion };
        b.validate().unwrap();
        let map = resolve(&b, &MapChoice::Auto, 1.0).unwrap();
        assert_eq!(map.map_name, "mixamo");
        assert_eq!(map.paths[1].iter().map(|&k| b.joints[k].name.as_str()).collect::<Vec<_>>(), ["Spine1", "Spine2"]);
        assert_eq!(
            map.paths[4].iter().map(|&k| b.joints[k].name.as_str()).collect::<Vec<_>>(),
            ["RightClavicle", "RightShoulder"]
        );
        let poses = map.model_poses(&b).unwrap();
        let out = retarget_bvh(&b, &map, &poses, 30.0).unwrap();
        let out = parse(to_string(&out, 6).unwrap().as_bytes()).unwrap();
        for t in 0..frames {
            let (g0, o0) = b.global_pose(t).unwrap();
            let (g1, o1) = out.global_pose(t).unwrap();
            for k in 0..b.joints.len() {
                let name = &b.joints[k].name;
                assert!(
                    g0[k].angle_to(g1[k]) < 1e-4,
                    "frame {t}, {name}: rotation differs by {}",
                    g0[k].angle_to(g1[k])
                );
                let d = norm3(sub3(o0[k], o1[k]));
                assert!(d < 1e-3, "frame {t}, {name}: origin differs by {d}");
            }
        }
        // And the forecast read back is the model's.
        assert!(max_point_error(&map.skeleton, &poses, &map.model_poses(&out).unwrap()) < 1e-3);
    }
}
