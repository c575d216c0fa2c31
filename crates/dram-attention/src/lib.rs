//! The DRAM tanh-residual combiner: delta = tanh|zd - zm|, y = (1 - delta) zm + delta zd, forward and backward.
