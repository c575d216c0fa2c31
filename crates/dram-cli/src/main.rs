//! The `dram` command-line tool.

fn main() {}
