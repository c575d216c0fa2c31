//! The Rust model against PyTorch: the fixtures written by
//! `scripts/torch_fixtures.py` (MODEL.md's modules built in PyTorch, run in
//! float64) load here from files PyTorch wrote, and give the same
//! prediction (1e-5), loss (1e-5) and parameter gradients (1e-4 relative),
//! for all 7 kinds x TCN/LSTM. Files written here carry exactly the tensor
//! names and shapes of PyTorch's `state_dict`, so `load_state_dict(strict=True)`
//! accepts them (check by hand with the script's `--check`).

use dram_model::safetensors::{f32_values, parse};
use dram_model::{Inputs, Kind, Model, SeqDims, SessionStreams, Variant, Workspace, kernels};
use dram_testing::check_close;
use std::collections::BTreeMap;
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

type Tensors = BTreeMap<String, (Vec<usize>, Vec<f32>)>;

fn tensors(bytes: &[u8]) -> (Tensors, Vec<(String, String)>) {
    let p = parse(bytes).unwrap();
    let t = p.entries.iter().map(|e| (e.name.clone(), (e.shape.clone(), f32_values(bytes, e).unwrap()))).collect();
    (t, p.metadata)
}

#[test]
fn rust_matches_pytorch_for_every_kind_and_variant() {
    let k = kernels();
    let out_dir = std::env::var_os("DRAM_FIXTURE_OUT").map(PathBuf::from);
    for variant in [Variant::Tcn, Variant::Lstm] {
        for kind in Kind::ALL {
            let stem = format!("{kind}_{variant}");
            let model_bytes = std::fs::read(fixtures().join(format!("{stem}.safetensors"))).unwrap();
            let m = Model::from_safetensors(&model_bytes, &stem).unwrap_or_else(|e| panic!("{stem}: {e}")).model;
            let (exp, meta) = tensors(&std::fs::read(fixtures().join(format!("{stem}.expected.safetensors"))).unwrap());
            let stream = |n: &str| exp[n].1.as_slice();
            let frames = exp["avatar_pose"].0[0];
            let s = SessionStreams {
                frames,
                avatar_audio: stream("avatar_audio"),
                avatar_pose: stream("avatar_pose"),
                human_audio: stream("human_audio"),
                human_pose: stream("human_pose"),
            };
            // Forward.
            let b = m.session_batch(&s).unwrap();
            let mut out = vec![0.0f32; b.frames * m.config().p];
            let mut ws = Workspace::new();
            let inputs: Inputs<'_> = b.inputs();
            m.forward(k, SeqDims::new(1, b.frames), &inputs, &mut ws, &mut out).unwrap();
            check_close(&format!("{stem} out"), &out, stream("out"), 1e-5, 1e-5).unwrap();
            if kind == Kind::Dram {
                check_close(&format!("{stem} delta"), ws.delta(), stream("delta"), 1e-5, 1e-5).unwrap();
            }
            // Loss and gradients.
            let (loss, grads) = m.session_loss_and_grad(k, &s).unwrap();
            let want: f64 = meta.iter().find(|(k, _)| k == "loss").unwrap().1.parse().unwrap();
            assert!((loss - want).abs() <= 1e-5 * want.abs(), "{stem}: loss {loss} vs PyTorch {want}");
            for t in m.layout().tensors() {
                let (shape, g) = &exp[&format!("grad.{}", t.name)];
                assert_eq!(shape, &t.shape, "{stem}: {}", t.name);
                let scale = g.iter().fold(0.0f32, |a, v| a.max(v.abs())) as f64;
                check_close(&format!("{stem} grad {}", t.name), &grads[t.range()], g, 1e-5 * scale.max(1e-3), 1e-4)
                    .unwrap();
            }
            // Our file has exactly PyTorch's names and shapes (strict loading).
            let ours = m.to_safetensors(&[]).unwrap();
            let (mine, _) = tensors(&ours);
            let (theirs, _) = tensors(&model_bytes);
            let shapes = |t: &Tensors| t.iter().map(|(k, v)| (k.clone(), v.0.clone())).collect::<Vec<_>>();
            assert_eq!(shapes(&mine), shapes(&theirs), "{stem}: tensor names and shapes differ from the state_dict");
            for (name, (_, v)) in &theirs {
                assert_eq!(&mine[name].1, v, "{stem}: {name} changed on a load/save round trip");
            }
            if let Some(dir) = &out_dir {
                std::fs::create_dir_all(dir).unwrap();
                m.save(&dir.join(format!("{stem}.safetensors")), &[]).unwrap();
            }
        }
    }
}
