//! Drawing between model frames: `dram_pose_interpolate`, the per-joint
//! slerp of two poses (`dram_model::clock`). A model trained at 30 fps
//! steps every 1/30 s; a host drawing at 60, 90 or 144 Hz keeps the last two
//! forecasts and draws the pose between them. Because step `t` forecasts
//! frame `t` from the inputs of frame `t-1`, the newest forecast is always
//! of a frame still to come, so this adds no latency.

use crate::guard;
use crate::model::DramModel;
use crate::ptr;
use crate::session::POSE;
use crate::status::{CapiError, DramStatus};

/// `pose_out [p] = slerp(from [p], to [p], phase)` per joint: the pose a
/// share `phase` (clamped to [0, 1]) of the way from `from` to `to`, each
/// quaternion unit length and along the shorter arc (a zero quaternion
/// reads as the identity). With `from` the previous step's forecast and
/// `to` the latest one, `phase = (now - time of the latest step's inputs) *
/// fps`. Allocates nothing; `pose_out` must not overlap the inputs.
///
/// # Safety
/// `model` is NULL or a live model handle; `from` and `to` are NULL or
/// valid for reads of their lengths in floats; `pose_out` is NULL or valid
/// for writes of `pose_out_len` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_pose_interpolate(
    model: *const DramModel,
    from: *const f32,
    from_len: usize,
    to: *const f32,
    to_len: usize,
    phase: f32,
    pose_out: *mut f32,
    pose_out_len: usize,
) -> DramStatus {
    guard::call("dram_pose_interpolate", || {
        // Safety: per this function's contract, for every pointer below.
        let (a, b, mut out) = unsafe {
            let m = ptr::handle("model", model)?;
            let p = m.model().config().p;
            (
                ptr::input_exact("from", from, from_len, p, &POSE)?,
                ptr::input_exact("to", to, to_len, p, &POSE)?,
                ptr::out_exact("pose_out", pose_out, pose_out_len, p, &POSE)?,
            )
        };
        for (name, v) in [("from", a), ("to", b)] {
            if out.overlaps(v) {
                return Err(CapiError::invalid(format!("`pose_out` overlaps `{name}`: use a separate output buffer")));
            }
        }
        // Every check before the first write: a failed call writes nothing.
        for (arg, v) in [("from", a), ("to", b)] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(CapiError::from_model(dram_model::ModelError::NonFinite { arg, index }));
            }
        }
        if !phase.is_finite() {
            return Err(CapiError::from_model(dram_model::ModelError::NonFinite { arg: "phase", index: 0 }));
        }
        // Joint by joint through a 4-float buffer: nothing is allocated.
        let mut q = [0.0f32; 4];
        for (j, (qa, qb)) in a.chunks_exact(4).zip(b.chunks_exact(4)).enumerate() {
            dram_model::slerp_pose(qa, qb, phase, &mut q).map_err(CapiError::from_model)?;
            out.write(4 * j, &q)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{ModelHandle, last_error, tiny_model};
    use dram_model::{Kind, Variant};
    use std::ptr::{null, null_mut};

    fn about_y(angle: f32) -> [f32; 4] {
        [(angle / 2.0).cos(), 0.0, (angle / 2.0).sin(), 0.0]
    }

    /// One call. Safety of the callers: `model` is NULL or live, and each
    /// pointer is NULL or valid for its length (all tests below pass live
    /// handles or NULL and buffers at least as long as the lengths given).
    #[allow(clippy::too_many_arguments)]
    fn call(
        model: *const DramModel,
        from: *const f32,
        from_len: usize,
        to: *const f32,
        to_len: usize,
        phase: f32,
        out: *mut f32,
        out_len: usize,
    ) -> DramStatus {
        // Safety: see above.
        unsafe { dram_pose_interpolate(model, from, from_len, to, to_len, phase, out, out_len) }
    }

    #[test]
    fn interpolates_like_the_rust_clock_and_names_bad_arguments() {
        let m = tiny_model(Kind::Dram, Variant::Tcn, 1);
        let p = m.config().p;
        let h = ModelHandle::from_model(&m);
        let from: Vec<f32> = (0..p / 4).flat_map(|j| about_y(0.1 * j as f32)).collect();
        let to: Vec<f32> = (0..p / 4).flat_map(|j| about_y(0.1 * j as f32 + 0.6).map(|v| -2.0 * v)).collect();
        let mut out = vec![0.0f32; p];
        for phase in [0.0f32, 0.3, 1.0, 4.0] {
            assert_eq!(call(h.0, from.as_ptr(), p, to.as_ptr(), p, phase, out.as_mut_ptr(), p), DramStatus::Ok);
            let mut want = vec![0.0f32; p];
            dram_model::slerp_pose(&from, &to, phase, &mut want).unwrap();
            assert_eq!(out, want, "phase {phase}");
            let a = 2.0 * out[6].atan2(out[4]);
            assert!((a - (0.1 + 0.6 * phase.min(1.0))).abs() < 1e-5, "joint 1 at {phase}: {a}");
        }
        let st = call(h.0, from.as_ptr(), p - 1, to.as_ptr(), p, 0.5, out.as_mut_ptr(), p);
        assert_eq!(st, DramStatus::BadLength);
        assert!(
            last_error().contains("from_len") && last_error().contains("dram_pose_interpolate"),
            "{}",
            last_error()
        );
        let st = call(h.0, from.as_ptr(), p, null(), p, 0.5, out.as_mut_ptr(), p);
        assert_eq!(st, DramStatus::NullPointer);
        assert!(last_error().contains("`to`"), "{}", last_error());
        let st = call(null(), from.as_ptr(), p, to.as_ptr(), p, 0.5, out.as_mut_ptr(), p);
        assert_eq!(st, DramStatus::NullPointer);
        let st = call(h.0, from.as_ptr(), p, to.as_ptr(), p, f32::NAN, out.as_mut_ptr(), p);
        assert_eq!(st, DramStatus::NonFinite);
        assert!(last_error().contains("phase"), "{}", last_error());
        let mut bad = to.clone();
        bad[5] = f32::INFINITY;
        let before = out.clone();
        let st = call(h.0, from.as_ptr(), p, bad.as_ptr(), p, 0.5, out.as_mut_ptr(), p);
        assert_eq!(st, DramStatus::NonFinite);
        assert!(last_error().contains("`to`") && last_error().contains("index 5"), "{}", last_error());
        assert_eq!(out, before, "a failed call writes nothing");
        let mut inplace = from.clone();
        let st = call(h.0, inplace.as_ptr(), p, to.as_ptr(), p, 0.5, inplace.as_mut_ptr(), p);
        assert_eq!(st, DramStatus::InvalidArgument);
        assert!(last_error().contains("overlaps `from`"), "{}", last_error());
        let st = call(h.0, from.as_ptr(), p, to.as_ptr(), p, 0.5, null_mut(), p);
        assert_eq!(st, DramStatus::NullPointer);
        assert_eq!(out, before, "a failed call writes nothing");
    }
}
