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
