//! Workspace-level integration tests (`tests/`) and criterion benchmarks
//! (`benches/`) of dram; no code of its own. It depends on the layer crates
//! the benchmarks drive (and, as dev-dependencies, on the model, training,
//! data and audio crates); nothing depends on it.
