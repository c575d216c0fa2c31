//! LSTM layers with PyTorch semantics: cell step, sequence forward, hand-written BPTT, streaming step.
