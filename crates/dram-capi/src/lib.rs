//! C ABI of the dram streaming forecaster for game engines.
