//! C ABI of the dram streaming forecaster, for game engines and any C or
//! C++ host (Unity through P/Invoke, Unreal through a ThirdParty module).
//!
//! Built as a `cdylib` (`libdram_capi.so` / `dram_capi.dll` /
//! `libdram_capi.dylib`) and a `staticlib` (`libdram_capi.a` /
//! `dram_capi.lib`); the rlib is for Rust tests and benchmarks. The C
//! declarations are the committed header `include/dram.h` at the workspace
//! root; `abi_check` (a test) parses it and this crate's source and fails
//! when a function, a parameter, a status value or the ABI version differ.
//!
//! The contract of every exported function:
//! - it returns a [`DramStatus`] (only `dram_abi_version` and
//!   `dram_last_error_length` return a value instead: they cannot fail);
//! - a failure's message becomes the calling thread's last error
//!   (`dram_last_error`), a success clears it; the error-reporting calls
//!   and `dram_abi_version` leave it as it is;
//! - a panic is caught and reported as `DRAM_STATUS_PANIC` (a panic escaping
//!   `extern "C"` would abort the host);
//! - no memory allocated here crosses the boundary except the opaque
//!   handles (`DramModel`, `DramSession`), freed by their `_free` function;
//!   strings are copied into the caller's buffers (see `strings`);
//! - a failed call changes nothing: no session moves and no output is
//!   written, except that out-handles are set to NULL and a too-small string
//!   buffer receives a truncated prefix.
//!
//! Unsafe code is pointer and slice conversion only, in `ptr`, and the calls
//! into it. This crate depends on `dram-model` and std only: no C library,
//! and none of the data, audio, training or CLI crates.

mod batch;
#[doc(hidden)]
pub mod fuzzing;
mod guard;
mod last_error;
mod model;
mod pose;
mod ptr;
mod session;
mod status;
mod strings;

#[cfg(test)]
mod abi_check;
#[cfg(test)]
mod testing;

pub use batch::dram_session_step_batch;
pub use last_error::{dram_last_error, dram_last_error_length, dram_status_name};
pub use model::{
    DramModel, dram_model_dims, dram_model_fps, dram_model_free, dram_model_joint_name, dram_model_kind,
    dram_model_load, dram_model_load_from_memory, dram_model_variant, dram_model_weight_precision,
    dram_model_with_weight_precision,
};
pub use pose::dram_pose_interpolate;
pub use session::{
    DramSession, dram_session_clone, dram_session_delta, dram_session_frames, dram_session_free, dram_session_new,
    dram_session_reset, dram_session_step, dram_session_step_observed,
};
pub use status::DramStatus;

use std::ffi::c_char;

/// The ABI version: `DRAM_ABI_VERSION` in `dram.h`. Incremented on any
/// incompatible change of a signature, a type or a status value's meaning;
/// a host checks `dram_abi_version() == DRAM_ABI_VERSION` at start-up.
pub const DRAM_ABI_VERSION: u32 = 1;

/// The ABI version of the loaded library (compare with `DRAM_ABI_VERSION`
/// of the header the host was compiled with).
#[unsafe(no_mangle)]
pub extern "C" fn dram_abi_version() -> u32 {
    guard::value("dram_abi_version", DRAM_ABI_VERSION, || DRAM_ABI_VERSION)
}

/// The SIMD tier the kernels run on this CPU (`"avx512vnni"`, `"avx512"`,
/// `"avx2"`, `"portable"` or `"scalar"`; `DRAM_SIMD` in the environment
/// forces one),
/// under the string rules.
///
/// # Safety
/// `buf` is NULL or valid for writes of `buf_size` bytes; `length` is NULL
/// or valid for a write of one `size_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_simd_tier(buf: *mut c_char, buf_size: usize, length: *mut usize) -> DramStatus {
    guard::call("dram_simd_tier", || {
        let tier = dram_model::kernels().tier().name();
        // Safety: per this function's contract.
        unsafe { strings::copy_out("the tier name", tier, buf, buf_size, length) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::read_string;

    #[test]
    fn version_and_tier() {
        assert_eq!(dram_abi_version(), DRAM_ABI_VERSION);
        // Safety: `read_string` passes valid buffers.
        let tier = read_string(|b, n, l| unsafe { dram_simd_tier(b, n, l) });
        assert_eq!(tier, dram_model::kernels().tier().name());
        assert!(["scalar", "portable", "avx2", "avx512", "avx512vnni"].contains(&tier.as_str()), "{tier}");
    }

    /// `dram_abi_version` (like the error-reporting calls) leaves the last
    /// error as it is, as `dram.h` says; `dram_simd_tier` clears it.
    #[test]
    fn abi_version_keeps_the_last_error_and_other_successes_clear_it() {
        crate::last_error::set("dram_x", "kept");
        assert_eq!(dram_abi_version(), DRAM_ABI_VERSION);
        assert_eq!(crate::testing::last_error(), "dram_x: kept");
        let mut len = 0;
        // Safety: a length query (`buf_size` 0) with a valid `length`.
        assert_eq!(unsafe { dram_simd_tier(std::ptr::null_mut(), 0, &mut len) }, DramStatus::Ok);
        assert_eq!(crate::testing::last_error(), "");
    }
}
