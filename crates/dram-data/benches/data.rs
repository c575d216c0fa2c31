//! Benchmarks of dram-data, named after real workloads: generating synthetic
//! conversation (throughput in seconds of conversation), parsing a BVH take
//! and importing a take, and the APE of a session with and without its
//! constant offsets (throughput in frames).
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dram_data::featurize::LogEnergy;
use dram_data::import::{ImportOptions, ImportSource, import_take};
use dram_data::manifest::discover;
use dram_data::synth::{SynthConfig, generate};

fn synth_one_minute(c: &mut Criterion) {
    let mut g = c.benchmark_group("synth");
    g.sample_size(10);
    g.throughput(Throughput::Elements(60));
    g.bench_function("generate_1_session_1_min_90fps_16khz", |b| {
        b.iter(|| {
            let d = tempfile::tempdir().unwrap();
            let cfg = SynthConfig { sessions: 1, minutes: 1.0, ..SynthConfig::default() };
            generate(&cfg, &d.path().join("out")).unwrap()
        })
    });
    g.finish();
}

fn read_and_import(c: &mut Criterion) {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data");
    let cfg = SynthConfig { sessions: 1, minutes: 1.0, ..SynthConfig::default() };
    generate(&cfg, &data).unwrap();
    let bvh_bytes = std::fs::read(data.join("synth_000_main-agent.bvh")).unwrap();
    let takes = discover(&data).unwrap();
    let opts = ImportOptions::new(ImportSource::Directory(data.clone()), d.path().join("unused"));

    let mut g = c.benchmark_group("data");
    g.sample_size(10);
    g.throughput(Throughput::Elements(5400));
    g.bench_function("bvh_parse_1_min_90fps", |b| b.iter(|| dram_data::bvh::parse(&bvh_bytes).unwrap()));
    g.bench_function("import_take_1_min_90fps_log_energy", |b| {
        b.iter(|| import_take(&takes[0], &opts, &LogEnergy).unwrap())
    });
    g.finish();
}

/// The APE of one minute at 90 fps against the same minute 10 frames
/// later (a forecast off by a sixth of a second), as `dram eval` takes it:
/// plain, and keeping the error vectors for the constant offsets.
fn ape_with_offsets(c: &mut Criterion) {
    use dram_data::metrics::MetricAccumulator;
    use dram_data::skeleton::Skeleton;
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data");
    let cfg = SynthConfig { sessions: 1, minutes: 1.0, ..SynthConfig::default() };
    generate(&cfg, &data).unwrap();
    let takes = discover(&data).unwrap();
    let opts = ImportOptions::new(ImportSource::Directory(data.clone()), d.path().join("unused"));
    let session = import_take(&takes[0], &opts, &LogEnergy).unwrap();
    let pose = &session.avatar_pose.data;
    let (p, lag) = (48, 10);
    let n = pose.len() / p - lag;
    let (pred, truth) = (&pose[lag * p..], &pose[..n * p]);
    let skel = Skeleton::reference();
    let mut g = c.benchmark_group("metrics");
    g.sample_size(20);
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("ape_1_min_90fps", |b| {
        b.iter(|| {
            let mut acc = MetricAccumulator::new(&skel, &[]).unwrap();
            acc.add(pred, truth).unwrap();
            acc.ape()
        })
    });
    g.bench_function("ape_1_min_90fps_with_offsets", |b| {
        b.iter(|| {
            let mut acc = MetricAccumulator::new(&skel, &[]).unwrap().with_offsets();
            acc.add(pred, truth).unwrap();
            acc.ape()
        })
    });
    g.finish();
}

criterion_group!(benches, synth_one_minute, read_and_import, ape_with_offsets);
criterion_main!(benches);
