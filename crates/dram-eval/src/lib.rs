//! Evaluation of DRAM models (under construction).
