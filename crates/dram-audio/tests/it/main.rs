//! The integration tests of dram-audio, in one binary (one link instead of
//! five). `tests/no_alloc.rs` is separate: it installs a counting global
//! allocator.

mod common;
mod fuzz_corpus;
mod opensmile_fixture;
mod streaming;
mod synthetic;
mod wav_files;
