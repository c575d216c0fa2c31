//! DRAM-TCN and DRAM-LSTM: the seven model kinds, flat parameters, safetensors model files, streaming forecaster.
