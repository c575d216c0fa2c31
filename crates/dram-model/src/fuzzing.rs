//! Harness functions shared by the fuzz targets (`fuzz/fuzz_targets/`) and
//! the corpus replay test: each takes arbitrary bytes and returns an error
//! only when an invariant breaks (a panic is a failure by itself).

use crate::json::Json;
use crate::{Model, ModelConfig};

/// A model file from arbitrary bytes: loading must fail cleanly or give a
/// model that saves and reloads to the same parameters, and that steps.
pub fn model_file(bytes: &[u8]) -> Result<(), String> {
    let Ok(l) = Model::from_safetensors(bytes, "fuzz") else { return Ok(()) };
    let m = l.model;
    let again = Model::from_safetensors(&m.to_safetensors(&[]).map_err(|e| e.to_string())?, "again")
        .map_err(|e| format!("reload: {e}"))?;
    if again.model.params() != m.params() {
        return Err("a saved model reloads with other parameters".into());
    }
    let c = m.config();
    let mut st = m.new_state();
    let (x, y) = (vec![0.5f32; c.a], vec![0.25f32; c.p]);
    m.step(crate::kernels(), &mut st, &x, &x, &y).map_err(|e| format!("step of a loaded model failed: {e}"))?;
    Ok(())
}

/// A `dram.config` JSON text from arbitrary bytes: parsing must fail cleanly
/// or give a config that round-trips through JSON.
pub fn config_json(bytes: &[u8]) -> Result<(), String> {
    let Ok(text) = std::str::from_utf8(bytes) else { return Ok(()) };
    let Ok(j) = Json::parse(text) else { return Ok(()) };
    let Ok(c) = ModelConfig::from_json(&j) else { return Ok(()) };
    let back = ModelConfig::from_json(&Json::parse(&c.to_json().to_string_compact()).map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())?;
    if back != c {
        return Err("a config does not round-trip through JSON".into());
    }
    // The layout of any valid config is computable without allocating it.
    Model::layout_of(&c).map_err(|e| e.to_string())?;
    Ok(())
}
