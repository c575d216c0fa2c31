//! Mean squared error over [batch, time, dim] with an optional per-frame mask, forward and backward.
