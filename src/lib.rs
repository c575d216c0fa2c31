//! Workspace-level integration tests and criterion benchmarks of dram; no code of its own.
