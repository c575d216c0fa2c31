//! Writes what the C example (`examples/c/stream.c`) checks itself against:
//! two paper-preset DRAM models (TCN and LSTM; random weights and
//! normalisation statistics, seeded) and, for each, a fixture of inputs and
//! the Rust forecaster's outputs, computed with `dram-model` directly (not
//! through the C ABI).
//!
//! Usage: `cargo run -p dram-capi --release --example write_fixture -- DIR`
//! writes `DIR/dram_{tcn,lstm}.safetensors` and `DIR/dram_{tcn,lstm}.fixture`.
//!
//! The fixture, little-endian:
//!
//! ```text
//! "DRAMFIX1"
//! u32 a, p, sessions, frames, reset_session, reset_frame
//! u32 seed_frames[sessions]
//! u32 len, kind name bytes; u32 len, variant name bytes
//! u32 joint count; per joint: u32 len, name bytes
//! f32 avatar_audio[sessions][frames][a], avatar_pose[sessions][frames][p],
//!     human_audio[sessions][frames][a], human_pose[sessions][frames][p],
//!     pose[sessions][frames][p], delta[sessions][frames][p],
//!     pose8[frames][p]
//! ```
//!
//! The protocol both sides follow, for each frame `t` and session `s`: if
//! `(s, t) == (reset_session, reset_frame)`, reset the session to the pose
//! `avatar_pose[s][t]` first; then step it with the inputs of row `t`,
//! observed (with `avatar_pose[s][t]`) if `t < seed_frames[s]` and
//! `(s, t)` is not the reset, free-running otherwise. `pose[s][t]` is the
//! step's forecast and `delta[s][t]` its DRAM residual vector. `pose8` is
//! session 0 stepped the same way with int8 weights.

use dram_model::{
    Kind, Model, ModelConfig, Normalization, Preset, Stats, Variant, WeightPrecision, atomic_write, kernels,
};
use std::path::{Path, PathBuf};

const SESSIONS: usize = 5;
const FRAMES: usize = 300;
const SEEDS: [u32; SESSIONS] = [20, 1, 45, FRAMES as u32, 0];
const RESET: (u32, u32) = (0, 150);
const JOINTS: [&str; 12] = [
    "Hips",
    "Spine",
    "Spine1",
    "Spine2",
    "Neck",
    "Head",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
];

/// SplitMix64 values uniform in `[lo, hi)`.
fn values(n: usize, seed: u64, lo: f32, hi: f32) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            lo + (hi - lo) * ((z >> 40) as f32 / (1u64 << 24) as f32)
        })
        .collect()
}

fn model(variant: Variant, seed: u64) -> Result<Model, Box<dyn std::error::Error>> {
    let joints = JOINTS.iter().map(|j| j.to_string()).collect();
    let cfg = ModelConfig::new(Kind::Dram, variant, Preset::Paper, 25, joints, 90.0)?;
    let mut m = Model::init(cfg, seed)?;
    let (a, p) = (m.config().a, m.config().p);
    let stats = |d: usize, s: u64| Stats::new(values(d, s, -0.3, 0.3), values(d, s + 1, 0.5, 1.5)).unwrap();
    m.set_norm(Normalization {
        avatar_audio: stats(a, seed + 1),
        avatar_pose: stats(p, seed + 3),
        human_audio: stats(a, seed + 5),
        human_pose: stats(p, seed + 7),
    })?;
    Ok(m)
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    put_u32(out, s.len() as u32);
    out.extend_from_slice(s.as_bytes());
}

fn put_f32s(out: &mut Vec<u8>, v: &[f32]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn write(dir: &Path, variant: Variant, seed: u64) -> Result<(), Box<dyn std::error::Error>> {
    let m = model(variant, seed)?;
    let name = format!("dram_{}", variant.name());
    m.save(&dir.join(format!("{name}.safetensors")), &[])?;
    let (a, p) = (m.config().a, m.config().p);
    let n = SESSIONS * FRAMES;
    let aa = values(n * a, seed + 11, -1.0, 1.0);
    let ap = values(n * p, seed + 12, -1.0, 1.0);
    let ha = values(n * a, seed + 13, -1.0, 1.0);
    let hp = values(n * p, seed + 14, -1.0, 1.0);
    let k = kernels();
    // Session `s` stepped alone on model `m`: its poses and residual vectors.
    let run = |m: &Model, s: usize| -> Result<(Vec<f32>, Vec<f32>), Box<dyn std::error::Error>> {
        let (mut pose, mut delta) = (vec![0.0f32; FRAMES * p], vec![0.0f32; FRAMES * p]);
        let mut st = m.new_state();
        for t in 0..FRAMES {
            let r = s * FRAMES + t;
            let (xa, y, xh, yh) =
                (&aa[r * a..(r + 1) * a], &ap[r * p..(r + 1) * p], &ha[r * a..(r + 1) * a], &hp[r * p..(r + 1) * p]);
            let reset = (s as u32, t as u32) == RESET;
            if reset {
                st.reset_with_pose(m, y)?;
            }
            let out = if (t as u32) < SEEDS[s] && !reset {
                m.step_observed(k, &mut st, xa, y, xh, yh)?
            } else {
                m.step(k, &mut st, xa, xh, yh)?
            };
            pose[t * p..(t + 1) * p].copy_from_slice(out.pose);
            delta[t * p..(t + 1) * p].copy_from_slice(out.delta.ok_or("a dram model gives a delta")?);
        }
        Ok((pose, delta))
    };
    let (mut pose, mut delta) = (Vec::with_capacity(n * p), Vec::with_capacity(n * p));
    for s in 0..SESSIONS {
        let (ps, ds) = run(&m, s)?;
        pose.extend_from_slice(&ps);
        delta.extend_from_slice(&ds);
    }
    // Session 0 again with int8 weights (`dram_model_with_weight_precision`).
    let mut m8 = m.clone();
    m8.set_weight_precision(WeightPrecision::Int8);
    let (pose8, _) = run(&m8, 0)?;
    let mut f = b"DRAMFIX1".to_vec();
    for v in [a as u32, p as u32, SESSIONS as u32, FRAMES as u32, RESET.0, RESET.1] {
        put_u32(&mut f, v);
    }
    SEEDS.iter().for_each(|&s| put_u32(&mut f, s));
    put_str(&mut f, m.config().kind.name());
    put_str(&mut f, variant.name());
    put_u32(&mut f, JOINTS.len() as u32);
    JOINTS.iter().for_each(|j| put_str(&mut f, j));
    for v in [&aa, &ap, &ha, &hp, &pose, &delta, &pose8] {
        put_f32s(&mut f, v);
    }
    atomic_write(&dir.join(format!("{name}.fixture")), &f)?;
    Ok(())
}

fn main() {
    let Some(dir) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: write_fixture DIR");
        std::process::exit(2);
    };
    for (variant, seed) in [(Variant::Tcn, 101), (Variant::Lstm, 202)] {
        if let Err(e) = write(&dir, variant, seed) {
            eprintln!("write_fixture: {}: {e}", dir.display());
            std::process::exit(1);
        }
    }
}
