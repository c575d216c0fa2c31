//! The model handle: load (from a path or a memory buffer), free, and the
//! queries (dimensions, frame rate, kind, variant, joint names).
//!
//! A model is immutable once loaded: one handle may be used from any number
//! of threads at once. `dram_model_with_weight_precision` makes a new handle
//! whose single steps read f16 or int8 weights. Each handle has an id of its own (never reused in
//! the process), which the sessions created from it carry.

use crate::guard;
use crate::ptr::{self, Handle};
use crate::status::{CapiError, DramStatus};
use crate::strings::copy_out;
use dram_model::{LoadedModel, Model, WeightPrecision};
use std::ffi::c_char;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// An opaque, immutable, loaded model (C: `DramModel`).
#[repr(C)]
#[derive(Debug)]
pub struct DramModel {
    magic: u64,
    id: u64,
    model: Model,
}

// Safety: `#[repr(C)]`, `magic: u64` first, set to `MAGIC` by `DramModel::new`.
unsafe impl Handle for DramModel {
    const MAGIC: u64 = u64::from_le_bytes(*b"dramMODL");
    const TYPE: &'static str = "DramModel";
}

static NEXT_ID: AtomicU64 = AtomicU64::new(1);

impl DramModel {
    /// Wraps a model; joint names with a NUL byte cannot be C strings and are rejected.
    pub(crate) fn new(model: Model, origin: &str) -> Result<DramModel, CapiError> {
        if let Some(j) = model.config().joints.iter().position(|j| j.contains('\0')) {
            return Err(CapiError::new(
                DramStatus::BadModelFile,
                format!("{origin}: joint name {j} contains a NUL byte (it could not be a C string)"),
            ));
        }
        // The process-wide kernel choice (it reads `DRAM_SIMD`, and keeps a
        // copy when set) is made here, so that no step makes it: every
        // step's model handle was created first.
        dram_model::kernels();
        Ok(DramModel { magic: Self::MAGIC, id: NEXT_ID.fetch_add(1, Ordering::Relaxed), model })
    }

    /// The Rust model behind the handle (for Rust code that links the rlib,
    /// e.g. to compare the two APIs on one set of weights).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The handle's id (distinct for every handle ever created in this process).
    pub(crate) fn id(&self) -> u64 {
        self.id
    }
}

/// A path from the bytes of a C string: any bytes on Unix, UTF-8 elsewhere.
fn os_path(bytes: &[u8]) -> Result<PathBuf, CapiError> {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(PathBuf::from(std::ffi::OsStr::from_bytes(bytes)))
    }
    #[cfg(not(unix))]
    {
        std::str::from_utf8(bytes)
            .map(PathBuf::from)
            .map_err(|e| CapiError::invalid(format!("`path` is not UTF-8 ({e})")))
    }
}

/// Loads a model file (safetensors, MODEL.md) from a NUL-terminated path
/// (any bytes on Unix, UTF-8 elsewhere). `*out` receives the new handle, or
/// NULL on failure: `DRAM_STATUS_IO` if the file cannot be read,
/// `DRAM_STATUS_BAD_MODEL_FILE` if it is not a dram model file.
///
/// # Safety
/// `path` is NULL or a NUL-terminated string; `out` is NULL or valid for a
/// write of one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_load(path: *const c_char, out: *mut *mut DramModel) -> DramStatus {
    guard::call("dram_model_load", || {
        // Safety: `out` per this function's contract.
        let mut out = unsafe { ptr::out("out", out) }?;
        out.set(std::ptr::null_mut());
        // Safety: `path` per this function's contract.
        let path = unsafe { ptr::c_str("path", path) }?;
        let path = os_path(path.to_bytes())?;
        let LoadedModel { model, .. } = Model::load(&path).map_err(CapiError::from_model)?;
        let m = DramModel::new(model, &path.display().to_string())?;
        out.set(ptr::into_handle(m));
        Ok(())
    })
}

/// Loads a model file from memory (`len` bytes at `data`, which the call
/// does not keep). `*out` as for `dram_model_load`.
///
/// # Safety
/// `data` is NULL or valid for reads of `len` bytes; `out` is NULL or valid
/// for a write of one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_load_from_memory(
    data: *const u8,
    len: usize,
    out: *mut *mut DramModel,
) -> DramStatus {
    guard::call("dram_model_load_from_memory", || {
        // Safety: `out` per this function's contract.
        let mut out = unsafe { ptr::out("out", out) }?;
        out.set(std::ptr::null_mut());
        // Safety: `data` and `len` per this function's contract.
        let bytes = unsafe { ptr::input("data", data, len) }?;
        let origin = "<memory>";
        let LoadedModel { model, .. } = Model::from_safetensors(bytes, origin).map_err(CapiError::from_model)?;
        out.set(ptr::into_handle(DramModel::new(model, origin)?));
        Ok(())
    })
}

/// Frees a model handle; NULL is a no-op. Sessions created from it stay
/// valid to free, but stepping them is then `DRAM_STATUS_WRONG_MODEL`.
///
/// # Safety
/// `model` is NULL or a live model handle, not in use by another thread and
/// not used again after this call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_free(model: *mut DramModel) -> DramStatus {
    guard::call("dram_model_free", || {
        // Safety: per this function's contract.
        unsafe { ptr::free_handle("model", model) }
    })
}

/// The model's stream dimensions: audio features `a` (per person), pose
/// values `p = 4 J`, and joints `J`.
///
/// # Safety
/// `model` is NULL or a live model handle; each out-pointer is NULL or valid
/// for a write of one `size_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_dims(
    model: *const DramModel,
    audio_dim: *mut usize,
    pose_dim: *mut usize,
    joint_count: *mut usize,
) -> DramStatus {
    guard::call("dram_model_dims", || {
        // Safety: per this function's contract, for every pointer.
        let (m, mut a, mut p, mut j) = unsafe {
            (
                ptr::handle("model", model)?,
                ptr::out("audio_dim", audio_dim)?,
                ptr::out("pose_dim", pose_dim)?,
                ptr::out("joint_count", joint_count)?,
            )
        };
        let outs = [("audio_dim", a.buf()), ("pose_dim", p.buf()), ("joint_count", j.buf())];
        for (i, (name, buf)) in outs.iter().enumerate() {
            if let Some((other, _)) = outs[..i].iter().find(|(_, o)| buf.overlaps_out(o)) {
                return Err(CapiError::invalid(format!(
                    "`{name}` overlaps `{other}`: pass a separate `size_t` for each"
                )));
            }
        }
        let c = m.model.config();
        a.set(c.a);
        p.set(c.p);
        j.set(c.joint_count());
        Ok(())
    })
}

/// The frame rate the model was trained at (frames per second; one step is one frame).
///
/// # Safety
/// `model` is NULL or a live model handle; `fps` is NULL or valid for a write of one `double`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_fps(model: *const DramModel, fps: *mut f64) -> DramStatus {
    guard::call("dram_model_fps", || {
        // Safety: per this function's contract.
        let (m, mut fps) = unsafe { (ptr::handle("model", model)?, ptr::out("fps", fps)?) };
        fps.set(m.model.config().fps);
        Ok(())
    })
}

/// The model kind's MODEL.md name (`"dram"`, `"dram_no_attention"`,
/// `"early_fusion"`, `"avatar_monadic"`, ...), under the string rules.
///
/// # Safety
/// `model` is NULL or a live model handle; `buf` is NULL or valid for writes
/// of `buf_size` bytes; `length` is NULL or valid for a write of one `size_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_kind(
    model: *const DramModel,
    buf: *mut c_char,
    buf_size: usize,
    length: *mut usize,
) -> DramStatus {
    guard::call("dram_model_kind", || {
        // Safety: per this function's contract.
        let m = unsafe { ptr::handle("model", model) }?;
        // Safety: per this function's contract.
        unsafe { copy_out("the kind name", m.model.config().kind.name(), buf, buf_size, length) }
    })
}

/// The temporal network variant's name, `"tcn"` or `"lstm"`, under the string rules.
///
/// # Safety
/// As [`dram_model_kind`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_variant(
    model: *const DramModel,
    buf: *mut c_char,
    buf_size: usize,
    length: *mut usize,
) -> DramStatus {
    guard::call("dram_model_variant", || {
        // Safety: per this function's contract.
        let m = unsafe { ptr::handle("model", model) }?;
        // Safety: per this function's contract.
        unsafe { copy_out("the variant name", m.model.config().variant().name(), buf, buf_size, length) }
    })
}

/// The name of joint `index` (`0 <= index < J`, in pose order: values
/// `4 index .. 4 index + 3` of a pose are its quaternion `(w, x, y, z)`),
/// under the string rules; `DRAM_STATUS_INVALID_ARGUMENT` for an index out of range.
///
/// # Safety
/// As [`dram_model_kind`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_joint_name(
    model: *const DramModel,
    index: usize,
    buf: *mut c_char,
    buf_size: usize,
    length: *mut usize,
) -> DramStatus {
    guard::call("dram_model_joint_name", || {
        // Safety: per this function's contract.
        let m = unsafe { ptr::handle("model", model) }?;
        let joints = &m.model.config().joints;
        let name = joints.get(index).ok_or_else(|| {
            CapiError::invalid(format!("joint index {index} is out of range: the model has {} joints", joints.len()))
        })?;
        // Safety: per this function's contract.
        unsafe { copy_out("the joint name", name, buf, buf_size, length) }
    })
}

/// The weight precisions of `dram_model_with_weight_precision`: each
/// `DRAM_WEIGHTS_<NAME>` of `dram.h` with its value (checked against the
/// header by the ABI test).
pub(crate) const WEIGHT_PRECISIONS: [(&str, u32, WeightPrecision); 3] =
    [("F32", 0, WeightPrecision::F32), ("F16", 1, WeightPrecision::F16), ("INT8", 2, WeightPrecision::Int8)];

/// A new handle for the same model whose single streaming steps read its
/// weights at `precision`: `DRAM_WEIGHTS_F32` (the trained weights, the
/// default of every loaded model), `DRAM_WEIGHTS_F16` (half the bytes;
/// forecasts move by ~0.05% of their range) or `DRAM_WEIGHTS_INT8` (a
/// quarter of the bytes and integer dot products; ~1.5%). Batched steps
/// stay f32 at F16; at INT8 they run batched int8 products and equal the
/// single int8 steps bit for bit. `*out` receives the handle (free it with `dram_model_free`), or
/// NULL on failure; another value of `precision` is
/// `DRAM_STATUS_INVALID_ARGUMENT`. Sessions belong to the handle they were
/// created from.
///
/// # Safety
/// `model` is NULL or a live model handle; `out` is NULL or valid for a
/// write of one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_with_weight_precision(
    model: *const DramModel,
    precision: u32,
    out: *mut *mut DramModel,
) -> DramStatus {
    guard::call("dram_model_with_weight_precision", || {
        // Safety: `out` per this function's contract.
        let mut out = unsafe { ptr::out("out", out) }?;
        out.set(std::ptr::null_mut());
        // Safety: `model` per this function's contract.
        let m = unsafe { ptr::handle("model", model) }?;
        let (_, _, p) = WEIGHT_PRECISIONS.iter().find(|(_, v, _)| *v == precision).ok_or_else(|| {
            CapiError::invalid(format!(
                "`precision` is {precision}: expected DRAM_WEIGHTS_F32 (0), DRAM_WEIGHTS_F16 (1) or DRAM_WEIGHTS_INT8 (2)"
            ))
        })?;
        let mut model = m.model.clone();
        model.set_weight_precision(*p);
        out.set(ptr::into_handle(DramModel::new(model, "dram_model_with_weight_precision")?));
        Ok(())
    })
}

/// The precision single steps of this handle read its weights at
/// (a `DRAM_WEIGHTS_*` value).
///
/// # Safety
/// `model` is NULL or a live model handle; `precision` is NULL or valid for
/// a write of one `uint32_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_model_weight_precision(model: *const DramModel, precision: *mut u32) -> DramStatus {
    guard::call("dram_model_weight_precision", || {
        // Safety: per this function's contract.
        let (m, mut out) = unsafe { (ptr::handle("model", model)?, ptr::out("precision", precision)?) };
        let p = m.model.weight_precision();
        out.set(WEIGHT_PRECISIONS.iter().find(|(_, _, q)| *q == p).map_or(0, |(_, v, _)| *v));
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{ModelHandle, last_error, read_string, temp_dir, tiny_model};
    use dram_model::{Kind, Variant};
    use std::ffi::CString;
    use std::ptr::{null, null_mut};

    #[test]
    fn loads_from_a_path_and_from_memory_and_answers_queries() {
        let m = tiny_model(Kind::Dram, Variant::Lstm, 3);
        let dir = temp_dir("load");
        let path = dir.join("m.safetensors");
        m.save(&path, &[]).unwrap();
        let c_path = CString::new(path.to_str().unwrap()).unwrap();
        let mut h = null_mut();
        // Safety: a NUL-terminated path and a valid out-pointer.
        assert_eq!(unsafe { dram_model_load(c_path.as_ptr(), &mut h) }, DramStatus::Ok);
        let from_file = ModelHandle(h);
        let from_mem = ModelHandle::from_model(&m);
        assert_ne!(from_file.get().id(), from_mem.get().id());
        for h in [&from_file, &from_mem] {
            assert_eq!(h.get().model().params(), m.params());
            let (mut a, mut p, mut j, mut fps) = (0, 0, 0, 0.0);
            // Safety: a live handle and valid out-pointers.
            unsafe {
                assert_eq!(dram_model_dims(h.0, &mut a, &mut p, &mut j), DramStatus::Ok);
                assert_eq!(dram_model_fps(h.0, &mut fps), DramStatus::Ok);
            }
            assert_eq!((a, p, j, fps), (3, 8, 2, 90.0));
            // Safety: a live handle; `read_string` passes a valid buffer.
            let kind = read_string(|b, n, l| unsafe { dram_model_kind(h.0, b, n, l) });
            // Safety: as above.
            let variant = read_string(|b, n, l| unsafe { dram_model_variant(h.0, b, n, l) });
            // Safety: as above.
            let j1 = read_string(|b, n, l| unsafe { dram_model_joint_name(h.0, 1, b, n, l) });
            assert_eq!((kind.as_str(), variant.as_str(), j1.as_str()), ("dram", "lstm", "joint_1"));
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_handle_at_another_weight_precision_steps_close_to_the_f32_one() {
        use crate::session::{dram_session_free, dram_session_new, dram_session_step};
        let m = tiny_model(Kind::Dram, Variant::Tcn, 5);
        let base = ModelHandle::from_model(&m);
        let (a, p) = (m.config().a, m.config().p);
        for (name, value, precision) in WEIGHT_PRECISIONS {
            let mut h = std::ptr::dangling_mut::<DramModel>();
            // Safety: a live handle and a valid out-pointer.
            assert_eq!(unsafe { dram_model_with_weight_precision(base.0, value, &mut h) }, DramStatus::Ok, "{name}");
            let low = ModelHandle(h);
            assert_ne!(low.get().id(), base.get().id());
            assert_eq!(low.get().model().weight_precision(), precision);
            assert_eq!(low.get().model().params(), m.params());
            let mut got = u32::MAX;
            // Safety: a live handle and a valid out-pointer.
            assert_eq!(unsafe { dram_model_weight_precision(low.0, &mut got) }, DramStatus::Ok);
            assert_eq!(got, value);
            // Both handles step; the outputs are close (and equal at F32).
            let (mut s0, mut s1) = (null_mut(), null_mut());
            // Safety: live handles and valid out-pointers.
            unsafe {
                assert_eq!(dram_session_new(base.0, &mut s0), DramStatus::Ok);
                assert_eq!(dram_session_new(low.0, &mut s1), DramStatus::Ok);
            }
            let (x, xh, yh) = (vec![0.3f32; a], vec![-0.2f32; a], vec![0.1f32; p]);
            let (mut y0, mut y1) = (vec![0.0f32; p], vec![0.0f32; p]);
            for _ in 0..20 {
                // Safety: live handles and buffers of the stated lengths.
                unsafe {
                    let st0 = dram_session_step(
                        base.0,
                        s0,
                        x.as_ptr(),
                        a,
                        xh.as_ptr(),
                        a,
                        yh.as_ptr(),
                        p,
                        y0.as_mut_ptr(),
                        p,
                    );
                    let st1 =
                        dram_session_step(low.0, s1, x.as_ptr(), a, xh.as_ptr(), a, yh.as_ptr(), p, y1.as_mut_ptr(), p);
                    assert_eq!((st0, st1), (DramStatus::Ok, DramStatus::Ok));
                }
            }
            let worst = y0.iter().zip(&y1).map(|(u, v)| (u - v).abs()).fold(0.0f32, f32::max);
            let range = y0.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
            match precision {
                WeightPrecision::F32 => assert_eq!(worst, 0.0),
                _ => assert!(worst > 0.0 && worst <= 0.05 * range, "{name}: {worst} of {range}"),
            }
            // A session of one handle is refused by the other.
            let mut y = vec![0.0f32; p];
            // Safety: live handles and buffers of the stated lengths.
            let st = unsafe {
                dram_session_step(base.0, s1, x.as_ptr(), a, xh.as_ptr(), a, yh.as_ptr(), p, y.as_mut_ptr(), p)
            };
            assert_eq!(st, DramStatus::WrongModel);
            // Safety: live session handles, not used again.
            unsafe {
                assert_eq!(dram_session_free(s0), DramStatus::Ok);
                assert_eq!(dram_session_free(s1), DramStatus::Ok);
            }
        }
        let mut h = std::ptr::dangling_mut::<DramModel>();
        // Safety: a live handle and a valid out-pointer.
        assert_eq!(unsafe { dram_model_with_weight_precision(base.0, 3, &mut h) }, DramStatus::InvalidArgument);
        assert!(h.is_null());
        assert!(last_error().contains("`precision` is 3: expected DRAM_WEIGHTS_F32 (0)"), "{}", last_error());
        // Safety: NULL handle / out-pointer.
        unsafe {
            assert_eq!(dram_model_with_weight_precision(null(), 0, &mut h), DramStatus::NullPointer);
            assert_eq!(dram_model_with_weight_precision(base.0, 0, null_mut()), DramStatus::NullPointer);
            assert_eq!(dram_model_weight_precision(base.0, null_mut()), DramStatus::NullPointer);
        }
    }

    #[test]
    fn load_failures_have_their_own_status_and_name_the_file() {
        let mut h = std::ptr::dangling_mut::<DramModel>();
        let missing = c"/nonexistent/dir/model.safetensors";
        // Safety: a NUL-terminated path and a valid out-pointer.
        assert_eq!(unsafe { dram_model_load(missing.as_ptr(), &mut h) }, DramStatus::Io);
        assert!(h.is_null(), "the out-pointer is cleared on failure");
        assert!(last_error().starts_with("dram_model_load: /nonexistent/dir/model.safetensors:"), "{}", last_error());
        let junk = b"this is not a safetensors file";
        // Safety: `junk` is valid for its length.
        let st = unsafe { dram_model_load_from_memory(junk.as_ptr(), junk.len(), &mut h) };
        assert_eq!(st, DramStatus::BadModelFile);
        assert!(last_error().contains("<memory>"), "{}", last_error());
        let mut good = tiny_model(Kind::Dram, Variant::Tcn, 1).to_safetensors(&[]).unwrap();
        good.truncate(good.len() - 1);
        // Safety: as above.
        assert_eq!(unsafe { dram_model_load_from_memory(good.as_ptr(), good.len(), &mut h) }, DramStatus::BadModelFile);
        // A directory is not a file.
        let dir = temp_dir("dir");
        let c_dir = CString::new(dir.to_str().unwrap()).unwrap();
        // Safety: as above.
        assert_eq!(unsafe { dram_model_load(c_dir.as_ptr(), &mut h) }, DramStatus::Io);
        std::fs::remove_dir_all(dir).unwrap();
        // Safety: NULL arguments are what is tested.
        unsafe {
            assert_eq!(dram_model_load(null(), &mut h), DramStatus::NullPointer);
            assert_eq!(dram_model_load(missing.as_ptr(), null_mut()), DramStatus::NullPointer);
            assert_eq!(dram_model_load_from_memory(null(), 10, &mut h), DramStatus::NullPointer);
            assert_eq!(dram_model_load_from_memory(null(), 0, &mut h), DramStatus::BadModelFile);
        }
        assert!(h.is_null());
    }

    #[test]
    fn joint_names_with_nul_are_rejected_at_load() {
        let mut m = tiny_model(Kind::AvatarAudio, Variant::Tcn, 1);
        let mut cfg = m.config().clone();
        cfg.joints[0] = "bad\0name".into();
        m = Model::from_parts(cfg, m.params().to_vec(), m.norm().clone()).unwrap();
        let bytes = m.to_safetensors(&[]).unwrap();
        let mut h = null_mut();
        // Safety: `bytes` is valid for its length.
        let st = unsafe { dram_model_load_from_memory(bytes.as_ptr(), bytes.len(), &mut h) };
        assert_eq!(st, DramStatus::BadModelFile);
        assert!(last_error().contains("joint name 0 contains a NUL"), "{}", last_error());
    }

    #[test]
    fn query_errors() {
        let h = ModelHandle::from_model(&tiny_model(Kind::EarlyFusion, Variant::Tcn, 2));
        let (mut a, mut p, mut j, mut buf) = (0, 0, 0, [0u8; 3]);
        let mut len = 0;
        // Safety: a live handle, NULL or valid pointers.
        unsafe {
            assert_eq!(dram_model_dims(null(), &mut a, &mut p, &mut j), DramStatus::NullPointer);
            assert_eq!(dram_model_dims(h.0, &mut a, null_mut(), &mut j), DramStatus::NullPointer);
            assert!(last_error().contains("`pose_dim` is NULL"), "{}", last_error());
            assert_eq!(dram_model_fps(h.0, null_mut()), DramStatus::NullPointer);
            let st = dram_model_joint_name(h.0, 2, buf.as_mut_ptr().cast(), 3, &mut len);
            assert_eq!(st, DramStatus::InvalidArgument);
            assert!(last_error().contains("joint index 2 is out of range: the model has 2 joints"), "{}", last_error());
            let st = dram_model_kind(h.0, buf.as_mut_ptr().cast(), 3, &mut len);
            assert_eq!((st, &buf, len), (DramStatus::BufferTooSmall, b"ea\0", "early_fusion".len()));
            assert_eq!(dram_model_kind(h.0, null_mut(), 0, &mut len), DramStatus::Ok);
            assert_eq!(len, 12);
        }
    }

    #[test]
    fn free_accepts_null_and_rejects_other_handles() {
        let h = ModelHandle::from_model(&tiny_model(Kind::HumanAudio, Variant::Lstm, 2));
        let s = crate::testing::SessionHandle::new(&h);
        // Safety: NULL, and a session handle passed as a model (only its tag is read).
        unsafe {
            assert_eq!(dram_model_free(null_mut()), DramStatus::Ok);
            assert_eq!(dram_model_free(s.0.cast()), DramStatus::InvalidHandle);
            let (mut a, mut p, mut j) = (0, 0, 0);
            assert_eq!(dram_model_dims(s.0.cast(), &mut a, &mut p, &mut j), DramStatus::InvalidHandle);
        }
        assert!(last_error().contains("not a live DramModel handle"), "{}", last_error());
    }

    /// Two out-parameters of `dram_model_dims` at one address are refused
    /// (the caller would read the last value written as both), and nothing
    /// is written.
    #[test]
    fn dims_refuse_one_variable_for_two_outputs() {
        let h = ModelHandle::from_model(&tiny_model(Kind::Dram, Variant::Tcn, 2));
        let (mut a, mut j) = (7usize, 7usize);
        let (pa, pj) = (&raw mut a, &raw mut j);
        for (args, msg) in [
            ((pa, pa, pj), "`pose_dim` overlaps `audio_dim`"),
            ((pa, pj, pa), "`joint_count` overlaps `audio_dim`"),
            ((pj, pa, pa), "`joint_count` overlaps `pose_dim`"),
        ] {
            // Safety: a live handle; every out-pointer valid for one `size_t`.
            let st = unsafe { dram_model_dims(h.0, args.0, args.1, args.2) };
            assert_eq!(st, DramStatus::InvalidArgument, "{msg}");
            assert!(last_error().contains(msg), "{}", last_error());
            assert_eq!((a, j), (7, 7), "nothing written ({msg})");
        }
    }
}
