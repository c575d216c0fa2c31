//! Test support: small models with non-trivial statistics, owning wrappers
//! of the C handles, deterministic inputs.

use crate::model::{DramModel, dram_model_free, dram_model_load_from_memory};
use crate::session::{
    DramSession, dram_session_clone, dram_session_frames, dram_session_free, dram_session_new, dram_session_reset,
    dram_session_step, dram_session_step_observed,
};
use crate::status::DramStatus;
use dram_model::{Kind, Model, ModelConfig, Normalization, Preset, Stats, Variant};
use std::ffi::c_char;
use std::path::PathBuf;
use std::ptr::{null, null_mut};

/// SplitMix64 values uniform in `[lo, hi)`.
pub(crate) fn values(n: usize, seed: u64, lo: f32, hi: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            lo + (hi - lo) * ((z >> 40) as f32 / (1u64 << 24) as f32)
        })
        .collect()
}

/// A tiny-preset model (`a = 3`, `p = 8`, joints `joint_0`, `joint_1`) with
/// random weights and statistics, so normalisation is exercised.
pub(crate) fn tiny_model(kind: Kind, variant: Variant, seed: u64) -> Model {
    let joints = vec!["joint_0".to_string(), "joint_1".to_string()];
    let cfg = ModelConfig::new(kind, variant, Preset::Tiny, 3, joints, 90.0).unwrap();
    let mut m = Model::init(cfg, seed).unwrap();
    let stats = |d: usize, s: u64| Stats::new(values(d, s, -0.5, 0.5), values(d, s + 1, 0.5, 2.0)).unwrap();
    let norm = Normalization {
        avatar_audio: stats(3, seed + 10),
        avatar_pose: stats(8, seed + 20),
        human_audio: stats(3, seed + 30),
        human_pose: stats(8, seed + 40),
    };
    m.set_norm(norm).unwrap();
    m
}

/// A scratch directory of this process, named after the test.
pub(crate) fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dram-capi-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The calling thread's last error, through the C API.
pub(crate) fn last_error() -> String {
    read_string(|b, n, l| {
        // Safety: `read_string` passes a buffer valid for `n` bytes and a valid `l`.
        unsafe { crate::last_error::dram_last_error(b, n, l) }
    })
}

/// Calls a string-returning function: first a length query, then a copy.
pub(crate) fn read_string(f: impl Fn(*mut c_char, usize, *mut usize) -> DramStatus) -> String {
    let mut len = 0usize;
    assert_eq!(f(null_mut(), 0, &mut len), DramStatus::Ok, "length query");
    let mut buf = vec![0xAAu8; len + 1];
    let mut len2 = 0usize;
    assert_eq!(f(buf.as_mut_ptr().cast(), buf.len(), &mut len2), DramStatus::Ok);
    assert_eq!((len2, buf[len]), (len, 0), "length and NUL terminator");
    String::from_utf8(buf[..len].to_vec()).unwrap()
}

/// A model handle that frees itself.
#[derive(Debug)]
pub(crate) struct ModelHandle(pub(crate) *const DramModel);

impl ModelHandle {
    /// Loads `m` through `dram_model_load_from_memory`.
    pub(crate) fn from_model(m: &Model) -> ModelHandle {
        let bytes = m.to_safetensors(&[]).unwrap();
        let mut h = null_mut();
        // Safety: `bytes` is valid for its length; `h` for one write.
        let st = unsafe { dram_model_load_from_memory(bytes.as_ptr(), bytes.len(), &mut h) };
        assert_eq!(st, DramStatus::Ok);
        ModelHandle(h)
    }

    /// A new handle of the same model reading its weights at `precision`.
    pub(crate) fn at_precision(&self, precision: dram_model::WeightPrecision) -> ModelHandle {
        let (_, code, _) = crate::model::WEIGHT_PRECISIONS.iter().find(|(_, _, p)| *p == precision).unwrap();
        let mut h = null_mut();
        // Safety: a live model handle; `h` valid for one write.
        let st = unsafe { crate::model::dram_model_with_weight_precision(self.0, *code, &mut h) };
        assert_eq!(st, DramStatus::Ok);
        ModelHandle(h)
    }

    /// The Rust side of the handle.
    pub(crate) fn get(&self) -> &DramModel {
        // Safety: a live handle owned by `self`.
        unsafe { &*self.0 }
    }
}

impl Drop for ModelHandle {
    fn drop(&mut self) {
        // Safety: a live handle owned by `self`, freed once.
        assert_eq!(unsafe { dram_model_free(self.0.cast_mut()) }, DramStatus::Ok);
    }
}

/// One step's inputs `(aa [a], ap [p], ha [a], hp [p])`, random.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Inputs {
    pub(crate) aa: Vec<f32>,
    pub(crate) ap: Vec<f32>,
    pub(crate) ha: Vec<f32>,
    pub(crate) hp: Vec<f32>,
}

impl Inputs {
    pub(crate) fn random(a: usize, p: usize, seed: u64) -> Inputs {
        let s = seed * 4;
        Inputs {
            aa: values(a, s, -1.0, 1.0),
            ap: values(p, s + 1, -1.0, 1.0),
            ha: values(a, s + 2, -1.0, 1.0),
            hp: values(p, s + 3, -1.0, 1.0),
        }
    }
}

/// A session handle that frees itself, with safe wrappers of the calls.
#[derive(Debug)]
pub(crate) struct SessionHandle(pub(crate) *mut DramSession);

impl SessionHandle {
    pub(crate) fn new(m: &ModelHandle) -> SessionHandle {
        let mut s = null_mut();
        // Safety: a live model handle; `s` valid for one write.
        assert_eq!(unsafe { dram_session_new(m.0, &mut s) }, DramStatus::Ok);
        SessionHandle(s)
    }

    pub(crate) fn try_clone(&self) -> Result<SessionHandle, DramStatus> {
        let mut s = null_mut();
        // Safety: a live session handle; `s` valid for one write.
        match unsafe { dram_session_clone(self.0, &mut s) } {
            DramStatus::Ok => Ok(SessionHandle(s)),
            e => Err(e),
        }
    }

    pub(crate) fn step(&mut self, m: &ModelHandle, x: &Inputs, out: &mut [f32]) -> DramStatus {
        // Safety: live handles; every buffer valid for its length.
        unsafe {
            dram_session_step(
                m.0,
                self.0,
                x.aa.as_ptr(),
                x.aa.len(),
                x.ha.as_ptr(),
                x.ha.len(),
                x.hp.as_ptr(),
                x.hp.len(),
                out.as_mut_ptr(),
                out.len(),
            )
        }
    }

    pub(crate) fn step_observed(&mut self, m: &ModelHandle, x: &Inputs, out: &mut [f32]) -> DramStatus {
        // Safety: live handles; every buffer valid for its length.
        unsafe {
            dram_session_step_observed(
                m.0,
                self.0,
                x.aa.as_ptr(),
                x.aa.len(),
                x.ap.as_ptr(),
                x.ap.len(),
                x.ha.as_ptr(),
                x.ha.len(),
                x.hp.as_ptr(),
                x.hp.len(),
                out.as_mut_ptr(),
                out.len(),
            )
        }
    }

    pub(crate) fn reset(&mut self, m: &ModelHandle, pose: Option<&[f32]>) -> DramStatus {
        let (p, n) = pose.map_or((null(), 0), |v| (v.as_ptr(), v.len()));
        // Safety: live handles; `pose` NULL with 0 or valid for its length.
        unsafe { dram_session_reset(m.0, self.0, p, n) }
    }

    /// The residual vector of the last step (`p = 8`; DRAM only).
    pub(crate) fn delta(&self, m: &ModelHandle) -> Vec<f32> {
        let mut d = vec![f32::NAN; 8];
        // Safety: live handles; `d` valid for 8 floats.
        assert_eq!(unsafe { crate::session::dram_session_delta(m.0, self.0, d.as_mut_ptr(), 8) }, DramStatus::Ok);
        d
    }

    pub(crate) fn frames(&self) -> u64 {
        let mut f = u64::MAX;
        // Safety: a live handle; `f` valid for one write.
        assert_eq!(unsafe { dram_session_frames(self.0, &mut f) }, DramStatus::Ok);
        f
    }
}

impl Drop for SessionHandle {
    fn drop(&mut self) {
        // Safety: a live handle owned by `self`, freed once.
        assert_eq!(unsafe { dram_session_free(self.0) }, DramStatus::Ok);
    }
}
