//! Evaluation of one generated 2-minute session (10 800 frames at 90 fps,
//! LogEnergy audio features, a = 2) with an untrained paper-preset DRAM
//! (TCN C 64, K 3, L 6; LSTM H 128, 2 layers), and with the hold-the-last-pose
//! baseline (the cost of the metrics alone):
//!
//! - `evaluate/<forecaster>/2min`: `dram eval` (autoregressive seeded with
//!   1 s, and teacher-forced: two full forecasts, APE/PCK/angles, delta
//!   statistics and AUC); throughput in forecast frames.
//! - `drift/<forecaster>/2min`: 60 s and 600 s horizons (the 600 s one is the
//!   whole session); throughput in forecast frames.
//! - `reaction/<forecaster>/2min`: the probes of the session and its swap
//!   partner (probe clips, controls and swapped clips); throughput in probes.

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dram_data::featurize::LogEnergy;
use dram_data::import::{ImportOptions, ImportSource, import_dataset};
use dram_data::session::{FeatureSession, read_session};
use dram_data::synth::{SynthConfig, generate};
use dram_eval::drift::{DriftOptions, drift};
use dram_eval::eval::{EvalOptions, evaluate};
use dram_eval::forecaster::{Forecaster, HoldLastPose, ModelForecaster};
use dram_eval::reaction::{ReactionOptions, plan_probes, reaction_score};
use dram_eval::session::SessionRef;
use dram_model::{Kind, Model, ModelConfig, Preset, Variant};

fn sessions() -> (tempfile::TempDir, Vec<(String, FeatureSession)>) {
    let dir = tempfile::tempdir().expect("temp dir");
    let raw = dir.path().join("raw");
    let cfg = SynthConfig { seed: 1, sessions: 2, minutes: 2.0, interlocutors: 2, ..SynthConfig::default() };
    generate(&cfg, &raw).expect("synth");
    let out = dir.path().join("features");
    let r = import_dataset(&ImportOptions::new(ImportSource::Directory(raw), &out), &LogEnergy).expect("import");
    let s = r
        .sessions
        .iter()
        .map(|s| (s.name.clone(), read_session(&out.join("sessions").join(&s.name)).expect("read")))
        .collect();
    (dir, s)
}

fn paper(variant: Variant, joints: Vec<String>) -> Model {
    Model::init(ModelConfig::new(Kind::Dram, variant, Preset::Paper, 2, joints, 90.0).expect("config"), 1)
        .expect("init")
}

fn benches(c: &mut Criterion) {
    let (_dir, data) = sessions();
    let all: Vec<SessionRef<'_>> = data.iter().map(|(n, s)| SessionRef::new(n, s)).collect();
    let one = &all[..1];
    let joints = data[0].1.meta.joints.clone();
    let tcn = paper(Variant::Tcn, joints.clone());
    let lstm = paper(Variant::Lstm, joints);
    let forecasters: Vec<(&str, Box<dyn Forecaster + '_>)> = vec![
        ("hold_last_pose", Box::new(HoldLastPose)),
        ("dram_tcn_paper", Box::new(ModelForecaster::new(&tcn, true))),
        ("dram_lstm_paper", Box::new(ModelForecaster::new(&lstm, true))),
    ];
    let frames = one[0].frames() as u64;
    let mut g = c.benchmark_group("evaluate");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(2 * frames));
    for (name, f) in &forecasters {
        g.bench_function(BenchmarkId::new(*name, "2min"), |b| {
            b.iter(|| evaluate(f.as_ref(), one, &EvalOptions::default()).expect("evaluate"))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("drift");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(2 * frames));
    for (name, f) in &forecasters {
        g.bench_function(BenchmarkId::new(*name, "2min"), |b| {
            b.iter(|| drift(f.as_ref(), one, &DriftOptions::default()).expect("drift"))
        });
    }
    g.finish();
    let plan = plan_probes(&all, &ReactionOptions::default()).expect("plan");
    let mut g = c.benchmark_group("reaction");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(plan.probes.len() as u64));
    for (name, f) in &forecasters {
        g.bench_function(BenchmarkId::new(*name, format!("2x2min_{}probes", plan.probes.len())), |b| {
            b.iter(|| reaction_score(f.as_ref(), &all, &plan).expect("reaction"))
        });
    }
    g.finish();
}

criterion_group!(eval, benches);
criterion_main!(eval);
