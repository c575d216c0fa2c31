//! Benchmarks of dram-data, named after real workloads: generating synthetic
//! conversation (throughput in seconds of conversation), parsing a BVH take
//! and importing a take (throughput in frames).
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

criterion_group!(benches, synth_one_minute, read_and_import);
criterion_main!(benches);
