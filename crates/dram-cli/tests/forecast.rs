//! `dram forecast`: the files it writes, what its summary names, and, for
//! DRAM, the networks' own forecasts whose mixture is the pose it writes.

mod common;

use common::{TINY_TRAINING, dram, forecast, ok, small_dataset};
use dram_data::npy;

#[test]
fn forecast_writes_the_pose_delta_and_each_networks_forecast() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = small_dataset(d, 4, "data", 30.0);
    let session = std::fs::read_dir(data.join("sessions")).unwrap().next().unwrap().unwrap().path();
    let recorded = npy::read(&session.join("avatar_pose.npy")).unwrap();
    let (t, p) = (recorded.rows, recorded.cols);
    for kind in ["dram", "dram_no_attention", "avatar_monadic"] {
        let model = d.join(format!("{kind}.st"));
        ok(dram()
            .args(["train", "--sessions"])
            .arg(&data)
            .args(["--kind", kind])
            .args(TINY_TRAINING)
            .arg("--out")
            .arg(&model));
        for (mode, extra, first) in
            [("autoregressive", &["--seed-frames", "20"][..], 20), ("teacher_forced", &["--teacher-forced"][..], 1)]
        {
            let out = d.join(format!("fc_{kind}_{mode}"));
            let j = forecast(&model, &session, &out, extra);
            assert_eq!(j["mode"], mode);
            assert_eq!(j["frames"], t);
            assert_eq!(j["first_forecast"], first);
            let load = |name: &str| {
                let a = npy::read(&out.join(name)).unwrap();
                assert_eq!((a.rows, a.cols), (t, p), "{kind} {name}");
                a.data
            };
            let pose = load("avatar_pose.npy");
            assert_eq!(&pose[..first * p], &recorded.data[..first * p], "{kind}: the recorded rows");
            let networks = kind != "avatar_monadic";
            for (key, file) in [("monadic_pose", "monadic_pose.npy"), ("dyadic_pose", "dyadic_pose.npy")] {
                assert_eq!(out.join(file).exists(), networks, "{kind} {file}");
                assert_eq!(j[key].as_str().map(|s| s.ends_with(file)), networks.then_some(true), "{kind}: {j}");
            }
            assert_eq!(out.join("delta.npy").exists(), kind == "dram", "{kind}");
            if !networks {
                continue;
            }
            let (zm, zd) = (load("monadic_pose.npy"), load("dyadic_pose.npy"));
            assert_eq!(&zm[..first * p], &recorded.data[..first * p]);
            assert_ne!(&zm[first * p..], &zd[first * p..], "{kind}: the two networks agree to the bit");
            // The mixture is affine per dimension, so it holds in raw units:
            // y - zm = delta (zd - zm) (DRAM), y = zd (DRAM w/o attention).
            let delta = if kind == "dram" { load("delta.npy") } else { vec![1.0; t * p] };
            for i in first * p..t * p {
                let want = zm[i] + delta[i] * (zd[i] - zm[i]);
                assert!(
                    (pose[i] - want).abs() <= 1e-5 * (1.0 + want.abs()),
                    "{kind} {mode} value {i}: {} against {want}",
                    pose[i]
                );
            }
        }
    }
}

/// `--bvh-onto RIG`: the forecast written onto the take's own avatar BVH
/// keeps every joint of the rig (its names, offsets and channels) and reads
/// back, through the joint map the session was imported with, as the
/// forecast's poses; the root keeps the rig's first frame. A rig without
/// the model's joints is refused naming the rig, and `--bvh-onto` needs
/// `--bvh`.
#[test]
fn forecast_onto_the_takes_own_bvh_reads_back_as_the_forecast() {
    use dram_data::jointmap::{MapChoice, resolve};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = small_dataset(d, 5, "data", 30.0);
    let session = data.join("sessions/synth_000");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(session.join("meta.json")).unwrap()).unwrap();
    let rig = std::path::PathBuf::from(meta["source"]["avatar"]["bvh"].as_str().unwrap());
    let model = d.join("m.st");
    ok(dram()
        .args(["train", "--sessions"])
        .arg(&data)
        .args(["--kind", "avatar_monadic"])
        .args(TINY_TRAINING)
        .arg("--out")
        .arg(&model));
    let out = d.join("fc");
    let written = d.join("onto.bvh");
    let j = forecast(
        &model,
        &session,
        &out,
        &["--seed-frames", "20", "--bvh", written.to_str().unwrap(), "--bvh-onto", rig.to_str().unwrap()],
    );
    assert_eq!(j["bvh_onto"].as_str(), rig.to_str(), "{j}");
    // The BVH inside the --out directory, which does not exist yet: the
    // forecast creates it first (this was refused as 'the directory ... does
    // not exist'), and writes the same motion there.
    let out2 = d.join("fc2");
    let inside = out2.join("onto.bvh");
    forecast(
        &model,
        &session,
        &out2,
        &["--seed-frames", "20", "--bvh", inside.to_str().unwrap(), "--bvh-onto", rig.to_str().unwrap()],
    );
    assert_eq!(std::fs::read(&inside).unwrap(), std::fs::read(&written).unwrap());
    let pose = npy::read(&out.join("avatar_pose.npy")).unwrap();
    let template = dram_data::bvh::read(&rig).unwrap();
    let back = dram_data::bvh::read(&written).unwrap();
    let names = |b: &dram_data::bvh::Bvh| b.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&back), names(&template));
    assert_eq!(back.frames, pose.rows);
    assert!((back.frame_time - 1.0 / 30.0).abs() < 1e-9, "{}", back.frame_time);
    // The root's channels (position and rotation) are the rig's first frame.
    let c = template.channel_count();
    let root = template.joints[0].channels.len();
    for t in [0, back.frames / 2, back.frames - 1] {
        for k in 0..root {
            assert!((back.motion[t * c + k] - template.motion[k]).abs() < 1e-3, "frame {t}, root channel {k}");
        }
    }
    let map = resolve(&back, &MapChoice::Auto, 1.0).unwrap();
    let got = map.model_poses(&back).unwrap();
    assert_eq!(got.len(), pose.data.len());
    let mut q = pose.data.clone();
    dram_data::fk::normalize_poses(&mut q);
    for (i, (a, b)) in got.chunks(4).zip(q.chunks(4)).enumerate() {
        let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        assert!(dot.abs() > 1.0 - 1e-4, "frame {}, joint {}: {a:?} against the forecast's {b:?}", i / 12, i % 12);
    }
    // A rig without the model's joints, and --bvh-onto without --bvh.
    let run = |out: &str, extra: &[&std::ffi::OsStr]| {
        let mut cmd = dram();
        cmd.args(["forecast", "--model"]).arg(&model).arg("--session").arg(&session).arg("--out").arg(d.join(out));
        cmd.args(extra).output().unwrap()
    };
    let bad = d.join("bad.bvh");
    let text = std::fs::read_to_string(&rig).unwrap().replace("r_wrist", "r_hand_x").replace("r_elbow", "r_forearm_x");
    std::fs::write(&bad, text).unwrap();
    let x = d.join("x.bvh");
    let o = run("fc_bad", &["--bvh".as_ref(), x.as_os_str(), "--bvh-onto".as_ref(), bad.as_os_str()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("bad.bvh") && err.contains("joint map"), "{err}");
    assert!(!x.exists() && !d.join("fc_bad").exists(), "checked before anything is written");
    let o = run("fc_nobvh", &["--bvh-onto".as_ref(), rig.as_os_str()]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
}
