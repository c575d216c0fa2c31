//! The harness of the C ABI fuzz target (`fuzz/fuzz_targets/fuzz_capi.rs`),
//! shared with the corpus replay test: outside bytes through the entry points
//! that take them. The bytes are a model file for `dram_model_load_from_memory`;
//! when they load, the same bytes also choose the lengths and values of a few
//! single and batched steps (every buffer really has the length passed, so
//! the library must check the lengths against the model, not trust them).
//! Returns an error only when an invariant breaks; a crash is a failure by
//! itself.

use crate::{
    DramModel, DramSession, DramStatus, dram_model_dims, dram_model_free, dram_model_load_from_memory,
    dram_session_free, dram_session_new, dram_session_step, dram_session_step_batch,
};
use std::ptr::null_mut;

/// A small deterministic reader of the fuzz input.
struct Bytes<'a>(&'a [u8], usize);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let v = self.0.get(self.1).copied().unwrap_or(0);
        self.1 = self.1.wrapping_add(1);
        v
    }

    fn f32(&mut self) -> f32 {
        let b = [self.u8(), self.u8(), self.u8(), self.u8()];
        f32::from_le_bytes(b)
    }

    fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.f32()).collect()
    }
}

/// Loads `data` as a model; if it loads, steps it with lengths and values
/// taken from `data`.
pub fn load_and_step(data: &[u8]) -> Result<(), String> {
    let mut model: *mut DramModel = null_mut();
    // Safety: data is valid for data.len() bytes; out is a valid pointer.
    let st = unsafe { dram_model_load_from_memory(data.as_ptr(), data.len(), &mut model) };
    if st != DramStatus::Ok {
        if !model.is_null() {
            return Err(format!("failed load ({st:?}) left a handle"));
        }
        // The guard turns a panic into a status: it is a bug all the same.
        if st == DramStatus::Panic {
            return Err("dram_model_load_from_memory panicked (DRAM_STATUS_PANIC)".into());
        }
        return Ok(());
    }
    let (mut a, mut p, mut j) = (0usize, 0usize, 0usize);
    // Safety: model is a live handle; the outputs are valid pointers.
    if unsafe { dram_model_dims(model, &mut a, &mut p, &mut j) } != DramStatus::Ok {
        return Err("dims of a loaded model failed".into());
    }
    let mut sessions: Vec<*mut DramSession> = vec![null_mut(); 3];
    for s in sessions.iter_mut() {
        // Safety: model is live; s is a valid out-pointer.
        if unsafe { dram_session_new(model, s) } != DramStatus::Ok {
            return Err("session_new failed".into());
        }
    }
    let mut r = Bytes(data, data.len() / 2);
    for _ in 0..4 {
        // Lengths near the right ones, sometimes wrong; values from the input.
        let jitter = |r: &mut Bytes<'_>, n: usize| match r.u8() % 4 {
            0 => n.saturating_sub(1),
            1 => n + 1,
            _ => n,
        };
        let (la, lh, lp, lo) = (jitter(&mut r, a), jitter(&mut r, a), jitter(&mut r, p), jitter(&mut r, p));
        let (xa, xh, yh) = (r.vec(la), r.vec(lh), r.vec(lp));
        let mut out = vec![0.0f32; lo];
        let right = la == a && lh == a && lp == p && lo == p;
        // Safety: every buffer is valid for the length passed with it.
        let st = unsafe {
            dram_session_step(
                model,
                sessions[0],
                xa.as_ptr(),
                la,
                xh.as_ptr(),
                lh,
                yh.as_ptr(),
                lp,
                out.as_mut_ptr(),
                lo,
            )
        };
        let finite = xa.iter().chain(&xh).chain(&yh).all(|v| v.is_finite());
        match (right, finite, st) {
            (true, true, DramStatus::Ok) => {}
            (true, false, DramStatus::NonFinite) => {}
            (false, _, DramStatus::BadLength) => {}
            (_, _, other) => {
                return Err(format!(
                    "step with lengths ({la},{lh},{lp},{lo}) for a={a}, p={p}, finite={finite}: {other:?}"
                ));
            }
        }
        // A batch of the three sessions with the right lengths.
        let n = 3;
        let (ba, bh, bp) = (r.vec(n * a), r.vec(n * a), r.vec(n * p));
        let mut bout = vec![0.0f32; n * p];
        // Safety: every buffer is valid for the length passed with it; the
        // optional pose and mask are NULL with length 0.
        let st = unsafe {
            dram_session_step_batch(
                model,
                sessions.as_ptr(),
                n,
                ba.as_ptr(),
                ba.len(),
                std::ptr::null(),
                0,
                std::ptr::null(),
                0,
                bh.as_ptr(),
                bh.len(),
                bp.as_ptr(),
                bp.len(),
                bout.as_mut_ptr(),
                bout.len(),
            )
        };
        let finite = ba.iter().chain(&bh).chain(&bp).all(|v| v.is_finite());
        if !(st == DramStatus::Ok || (!finite && st == DramStatus::NonFinite)) {
            return Err(format!("batch step: {st:?} (finite inputs: {finite})"));
        }
    }
    for s in sessions {
        // Safety: s is a live session handle, freed once.
        let st = unsafe { dram_session_free(s) };
        if st != DramStatus::Ok {
            return Err(format!("dram_session_free: {st:?}"));
        }
    }
    // Safety: model is a live handle, freed once.
    let st = unsafe { dram_model_free(model) };
    if st != DramStatus::Ok {
        return Err(format!("dram_model_free: {st:?}"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::load_and_step;
    use crate::guard::hooks;
    use dram_model::{Kind, Model, ModelConfig, Preset, Variant};

    /// A panic inside any entry point the harness calls is an error of the
    /// harness (so a crash of the fuzz target), though the guard returns it
    /// as `DRAM_STATUS_PANIC`.
    #[test]
    fn a_caught_panic_is_an_error() {
        let joints = (0..2).map(|i| format!("j{i}")).collect();
        let c = ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 2, joints, 30.0).unwrap();
        let bytes = Model::init(c, 1).unwrap().to_safetensors(&[]).unwrap();
        assert_eq!(load_and_step(&bytes), Ok(()));
        for point in [
            "dram_model_load_from_memory",
            "dram_model_dims",
            "dram_session_new",
            "dram_session_step",
            "dram_session_step_batch",
            "dram_session_free",
            "dram_model_free",
        ] {
            hooks::panic_at(point);
            let r = load_and_step(&bytes);
            assert!(!hooks::armed(), "{point} was not reached");
            assert!(r.is_err(), "a panic in {point} went unreported");
        }
    }
}
