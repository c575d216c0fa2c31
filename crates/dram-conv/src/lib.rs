//! Dilated causal 1-D convolution: batch forward, backward, and allocation-free streaming step.
