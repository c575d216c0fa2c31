//! Training of DRAM models from feature sessions: minibatches, Adam, clipping, early stopping, checkpoints.
