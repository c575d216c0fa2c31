//! BVH files in the conventions other tools write (channel orders ZXY, XYZ,
//! YXZ, ZYX, ...; six channels on every joint as MotionBuilder writes; CRLF,
//! tabs or spaces) read to the same rotations; and property tests that
//! write -> read gives the same rotations and positions.

use dram_data::bvh::{self, Bvh, BvhJoint, Channel};
use dram_data::fk::positions;
use dram_data::jointmap::{MapChoice, resolve};
use dram_data::quat::{Axis, Quat, from_euler, norm3, sub3, to_euler};
use dram_data::retarget::{ModelBvhOptions, model_bvh};
use dram_data::rng::Rng;
use dram_data::skeleton::{MODEL_JOINTS, MODEL_PARENTS, Skeleton};
use proptest::prelude::*;

const ORDERS: [[Axis; 3]; 6] = [
    [Axis::Z, Axis::X, Axis::Y],
    [Axis::X, Axis::Y, Axis::Z],
    [Axis::Y, Axis::X, Axis::Z],
    [Axis::Z, Axis::Y, Axis::X],
    [Axis::Y, Axis::Z, Axis::X],
    [Axis::X, Axis::Z, Axis::Y],
];

fn axis_name(a: Axis) -> &'static str {
    match a {
        Axis::X => "X",
        Axis::Y => "Y",
        Axis::Z => "Z",
    }
}

/// Writes the model skeleton as BVH text by hand (not with our writer), with
/// joint `j` using rotation order `orders[j % 6 + shift]`, optionally six
/// channels everywhere, and the given line end and indent.
fn hand_written(poses: &[Vec<Quat>], shift: usize, six: bool, eol: &str, indent: &str) -> String {
    let skel = Skeleton::reference();
    let order = |j: usize| ORDERS[(j + shift) % 6];
    let mut s = format!(
        "HIERARCHY{eol}ROOT Hips{eol}{{{eol}{indent}OFFSET 0.0 0.0 0.0{eol}{indent}CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation{eol}"
    );
    // Depth-first over the model tree.
    fn emit(
        s: &mut String,
        j: usize,
        depth: usize,
        skel: &Skeleton,
        order: &dyn Fn(usize) -> [Axis; 3],
        six: bool,
        eol: &str,
        indent: &str,
    ) {
        let ind = indent.repeat(depth);
        let o = skel.offsets[j];
        s.push_str(&format!("{ind}JOINT {}{eol}{ind}{{{eol}", MODEL_JOINTS[j]));
        s.push_str(&format!("{ind}{indent}OFFSET {} {} {}{eol}", o[0], o[1], o[2]));
        let rot: Vec<String> = order(j).iter().map(|a| format!("{}rotation", axis_name(*a))).collect();
        if six {
            s.push_str(&format!("{ind}{indent}CHANNELS 6 Xposition Yposition Zposition {}{eol}", rot.join(" ")));
        } else {
            s.push_str(&format!("{ind}{indent}CHANNELS 3 {}{eol}", rot.join(" ")));
        }
        let kids: Vec<usize> = (0..12).filter(|&k| MODEL_PARENTS[k] == Some(j)).collect();
        if kids.is_empty() {
            let t = skel.tips[j];
            s.push_str(&format!(
                "{ind}{indent}End Site{eol}{ind}{indent}{{{eol}{ind}{indent}{indent}OFFSET {} {} {}{eol}{ind}{indent}}}{eol}",
                t[0], t[1], t[2]
            ));
        }
        for k in kids {
            emit(s, k, depth + 1, skel, order, six, eol, indent);
        }
        s.push_str(&format!("{ind}}}{eol}"));
    }
    emit(&mut s, 0, 1, &skel, &order, six, eol, indent);
    s.push_str(&format!("}}{eol}MOTION{eol}Frames: {}{eol}Frame Time: 0.0111111{eol}", poses.len()));
    for frame in poses {
        let mut vals =
            vec!["1.5".to_string(), "92.0".to_string(), "-3.0".to_string(), "0".into(), "0".into(), "0".into()];
        for (j, q) in frame.iter().enumerate() {
            let o = order(j);
            let e = to_euler(*q, o).unwrap();
            if six {
                let off = skel.offsets[j];
                vals.extend(off.iter().map(|v| format!("{v}")));
            }
            vals.extend(e.iter().map(|a| format!("{:.9}", a.to_degrees())));
        }
        s.push_str(&vals.join(" "));
        s.push_str(eol);
    }
    s
}

fn random_frames(n: usize, seed: u64) -> Vec<Vec<Quat>> {
    let mut r = Rng::new(seed);
    (0..n)
        .map(|_| {
            (0..12).map(|_| Quat::from_rotvec([r.range(-1.5, 1.5), r.range(-1.5, 1.5), r.range(-1.5, 1.5)])).collect()
        })
        .collect()
}

#[test]
fn every_channel_order_and_layout_reads_the_same_rotations() {
    let frames = random_frames(6, 42);
    let skel = Skeleton::reference();
    let mut reference_points: Option<Vec<[f64; 3]>> = None;
    for shift in 0..6 {
        for (six, eol, indent) in [(false, "\n", "\t"), (true, "\r\n", "  "), (false, "\r\n", "\t"), (true, "\n", " ")]
        {
            let text = hand_written(&frames, shift, six, eol, indent);
            let b = bvh::parse(text.as_bytes()).unwrap_or_else(|e| panic!("order shift {shift}, six {six}: {e}"));
            let map = resolve(&b, &MapChoice::Auto, 1.0).unwrap();
            assert_eq!(map.map_name, "dram");
            let poses = map.model_poses(&b).unwrap();
            for (t, frame) in frames.iter().enumerate() {
                for (j, q) in frame.iter().enumerate() {
                    let got = Quat::from_f32(&[
                        poses[t * 48 + 4 * j],
                        poses[t * 48 + 4 * j + 1],
                        poses[t * 48 + 4 * j + 2],
                        poses[t * 48 + 4 * j + 3],
                    ]);
                    assert!(got.angle_to(*q) < 1e-5, "shift {shift}, frame {t}, joint {j}: {}", got.angle_to(*q));
                }
            }
            let pts = positions(&map.skeleton, &poses).unwrap();
            match &reference_points {
                None => reference_points = Some(pts),
                Some(r) => {
                    let worst = r.iter().zip(&pts).map(|(a, b)| norm3(sub3(*a, *b))).fold(0.0, f64::max);
                    assert!(worst < 1e-4, "positions differ by {worst} cm");
                }
            }
            for j in 0..12 {
                for k in 0..3 {
                    assert!((map.skeleton.offsets[j][k] - skel.offsets[j][k]).abs() < 1e-12 || j == 0);
                }
            }
        }
    }
}

#[test]
fn cmu_style_zyx_file_with_inches() {
    // A CMU-like file (Zrotation Yrotation Xrotation, lengths in inches).
    let frames = random_frames(2, 7);
    let text = hand_written(&frames, 3, false, "\n", "\t")
        .replace("JOINT spine", "JOINT LowerBack")
        .replace("JOINT chest", "JOINT Spine1")
        .replace("JOINT neck", "JOINT Neck")
        .replace("JOINT head", "JOINT Head")
        .replace("JOINT r_collar", "JOINT RightShoulder")
        .replace("JOINT r_shoulder", "JOINT RightArm")
        .replace("JOINT r_elbow", "JOINT RightForeArm")
        .replace("JOINT r_wrist", "JOINT RightHand")
        .replace("JOINT l_collar", "JOINT LeftShoulder")
        .replace("JOINT l_shoulder", "JOINT LeftArm")
        .replace("JOINT l_elbow", "JOINT LeftForeArm")
        .replace("JOINT l_wrist", "JOINT LeftHand");
    let b = bvh::parse(text.as_bytes()).unwrap();
    let map = resolve(&b, &MapChoice::Auto, 2.54).unwrap();
    assert_eq!(map.map_name, "cmu");
    let r = Skeleton::reference();
    assert!((map.skeleton.offsets[6][0] - r.offsets[6][0] * 2.54).abs() < 1e-9);
    let poses = map.model_poses(&b).unwrap();
    let q = Quat::from_f32(&[poses[48 + 4 * 6], poses[48 + 4 * 6 + 1], poses[48 + 4 * 6 + 2], poses[48 + 4 * 6 + 3]]);
    assert!(q.angle_to(frames[1][6]) < 1e-5);
}

/// A random BVH: a tree of `n` joints, random channel lists (any order, with
/// or without translations), end sites on some leaves, random values.
fn random_bvh(seed: u64, n: usize, frames: usize) -> Bvh {
    let mut r = Rng::new(seed);
    let all = [
        Channel::Xposition,
        Channel::Yposition,
        Channel::Zposition,
        Channel::Xrotation,
        Channel::Yrotation,
        Channel::Zrotation,
    ];
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut open: Vec<usize> = Vec::new();
    for i in 0..n {
        let parent = if i == 0 {
            None
        } else {
            // Depth-first: the parent is on the current path.
            let keep = 1 + r.below(open.len());
            open.truncate(keep);
            open.last().copied()
        };
        let mut channels: Vec<Channel> = all.to_vec();
        r.shuffle(&mut channels);
        channels.truncate(r.below(7));
        joints.push(BvhJoint {
            name: format!("j{i} part"),
            parent,
            offset: [r.range(-30.0, 30.0), r.range(-30.0, 30.0), r.range(-30.0, 30.0)],
            channels,
            end_site: None,
        });
        open.push(i);
    }
    if joints.iter().map(|j| j.channels.len()).sum::<usize>() == 0 {
        joints[0].channels = vec![Channel::Yrotation];
    }
    for i in 0..n {
        if !joints.iter().any(|j| j.parent == Some(i)) && r.chance(0.7) {
            joints[i].end_site = Some([r.range(-9.0, 9.0), r.range(-9.0, 9.0), r.range(-9.0, 9.0)]);
        }
    }
    let c: usize = joints.iter().map(|j| j.channels.len()).sum();
    let motion = (0..frames * c).map(|_| r.range(-180.0, 180.0) as f32).collect();
    Bvh { joints, frame_time: 1.0 / 30.0, frames, motion }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn write_read_same_rotations_and_positions(seed in 0u64..1_000_000, n in 1usize..25, frames in 0usize..6) {
        let b = random_bvh(seed, n, frames);
        b.validate().unwrap();
        let text = bvh::to_string(&b, 6).unwrap();
        let back = bvh::parse(text.as_bytes()).unwrap();
        prop_assert_eq!(back.joints.len(), b.joints.len());
        for (x, y) in b.joints.iter().zip(&back.joints) {
            prop_assert_eq!(&x.name, &y.name);
            prop_assert_eq!(x.parent, y.parent);
            prop_assert_eq!(&x.channels, &y.channels);
            prop_assert_eq!(x.end_site.is_some(), y.end_site.is_some());
        }
        for t in 0..frames {
            let (ga, oa) = b.global_pose(t).unwrap();
            let (gb, ob) = back.global_pose(t).unwrap();
            for j in 0..n {
                prop_assert!(ga[j].angle_to(gb[j]) < 1e-5, "rotation of joint {} differs", j);
                prop_assert!(norm3(sub3(oa[j], ob[j])) < 1e-4, "position of joint {} differs", j);
            }
        }
    }

    #[test]
    fn model_poses_round_trip_through_bvh(seed in 0u64..1_000_000, scale in 0.8f64..1.2) {
        let skel = Skeleton::reference_scaled(scale);
        let frames = random_frames(4, seed);
        let poses: Vec<f32> = frames.iter().flatten().flat_map(|q| q.to_f32()).collect();
        let b = model_bvh(&skel, &poses, 90.0, &ModelBvhOptions::default()).unwrap();
        let back = bvh::parse(bvh::to_string(&b, 6).unwrap().as_bytes()).unwrap();
        let map = resolve(&back, &MapChoice::Named("dram".into()), 1.0).unwrap();
        let again = map.model_poses(&back).unwrap();
        let pa = positions(&skel, &poses).unwrap();
        let pb = positions(&map.skeleton, &again).unwrap();
        for (a, b) in pa.iter().zip(&pb) {
            prop_assert!(norm3(sub3(*a, *b)) < 1e-3);
        }
        for k in 0..poses.len() / 4 {
            let qa = Quat::from_f32(&[poses[4 * k], poses[4 * k + 1], poses[4 * k + 2], poses[4 * k + 3]]);
            let qb = Quat::from_f32(&[again[4 * k], again[4 * k + 1], again[4 * k + 2], again[4 * k + 3]]);
            prop_assert!(qa.angle_to(qb) < 1e-5);
        }
    }
}

#[test]
fn euler_channels_compose_in_file_order() {
    // A joint with channels "Yrotation Xrotation" (two axes) means Ry * Rx.
    let text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 2 Yrotation Xrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n90 90\n";
    let b = bvh::parse(text.as_bytes()).unwrap();
    let q = b.local_rotations(0).unwrap()[0];
    let want = from_euler(&[Axis::Y, Axis::X], &[std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2]);
    assert!(q.angle_to(want) < 1e-9);
    // Rx first takes +Y to +Z, then Ry takes +Z to +X.
    let v = q.rotate([0.0, 1.0, 0.0]);
    assert!(norm3(sub3(v, [1.0, 0.0, 0.0])) < 1e-9, "{v:?}");
}

#[test]
fn euler_convention_matches_scipy_intrinsic_rotations() {
    // Fixture written by tests/data/make_fixtures.py with scipy's
    // Rotation.from_euler(<upper-case order>, degrees): intrinsic rotations.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/scipy_euler.json");
    let cases: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let cases = cases.as_array().unwrap();
    assert_eq!(cases.len(), 64);
    for c in cases {
        let order: Vec<Axis> = c["order"]
            .as_str()
            .unwrap()
            .chars()
            .map(|ch| match ch {
                'X' => Axis::X,
                'Y' => Axis::Y,
                _ => Axis::Z,
            })
            .collect();
        let angles: Vec<f64> =
            c["degrees"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap().to_radians()).collect();
        let w: Vec<f64> = c["wxyz"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let want = Quat::new(w[0], w[1], w[2], w[3]);
        let got = from_euler(&order, &angles);
        assert!(got.angle_to(want) < 1e-9, "{c}: {got:?}");
        if order.len() == 3 {
            let back = from_euler(&order, &to_euler(want, [order[0], order[1], order[2]]).unwrap());
            assert!(back.angle_to(want) < 1e-9);
        }
    }
}

#[test]
fn resampling_recorded_rates_takes_the_short_arc_across_sign_flips() {
    // 120 fps and 30 fps as BVH files print them (0.0083333 s, 0.033333 s) to
    // the model's 90 fps, with q and -q alternating between neighbouring
    // frames and the angle passing pi (where w changes sign): every output
    // frame is the short-arc interpolation of its two input frames.
    use dram_data::resample::resample_poses;
    for frame_time in [0.0083333, 0.033333] {
        let fps = 1.0 / frame_time;
        let n = 40;
        let angle = |s: f64| 3.0 + 0.05 * s;
        let mut poses = Vec::new();
        for t in 0..n {
            let q = Quat::about(Axis::Y, angle(t as f64));
            poses.extend_from_slice(&if t % 2 == 1 { -q } else { q }.to_f32());
        }
        let out = resample_poses(&poses, 1, fps, 90.0).unwrap();
        assert_eq!(out.len() / 4, (n as f64 * 90.0 / fps).round() as usize);
        for k in 0..out.len() / 4 {
            let s = (k as f64 * fps / 90.0).min((n - 1) as f64);
            let got = Quat::from_f32(&[out[4 * k], out[4 * k + 1], out[4 * k + 2], out[4 * k + 3]]);
            let err = got.angle_to(Quat::about(Axis::Y, angle(s)));
            assert!(err < 1e-5, "{fps} fps, output frame {k}: {err} rad off the short arc");
            if k > 0 {
                let prev = Quat::from_f32(&[out[4 * k - 4], out[4 * k - 3], out[4 * k - 2], out[4 * k - 1]]);
                assert!(prev.dot(got) > 0.0, "output frame {k} is not sign-continuous");
            }
        }
    }
}
