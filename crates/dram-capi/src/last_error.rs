//! The thread-local last error: the message of the most recent call on this
//! thread (empty after a success), copied out into a caller's buffer.
//!
//! Only the three error-reporting functions (`dram_last_error_length`,
//! `dram_last_error`, `dram_status_name`) and `dram_abi_version` leave it as
//! it is, so a caller can read the status name and the message after a
//! failure in either order.

use crate::guard;
use crate::status::{CapiError, DramStatus};
use crate::strings::copy_out;
use std::cell::RefCell;
use std::ffi::c_char;

thread_local! {
    static LAST: RefCell<String> = const { RefCell::new(String::new()) };
}

/// Sets the last error to `"{name}: {message}"` (reusing its allocation).
pub(crate) fn set(name: &str, message: &str) {
    let _ = LAST.try_with(|l| {
        if let Ok(mut l) = l.try_borrow_mut() {
            l.clear();
            l.push_str(name);
            l.push_str(": ");
            l.push_str(message);
        }
    });
}

/// Empties the last error (keeps its allocation: no work on the hot path).
pub(crate) fn clear() {
    let _ = LAST.try_with(|l| {
        if let Ok(mut l) = l.try_borrow_mut() {
            l.clear();
        }
    });
}

/// Runs `f` on the last error (`""` while the thread is being torn down).
/// Reads copy the message: they are rare, and the copy keeps this panic-free.
fn with<R>(f: impl FnOnce(&str) -> R) -> R {
    let copy = LAST.try_with(|l| l.try_borrow().map(|s| s.clone()).ok()).ok().flatten().unwrap_or_default();
    f(&copy)
}

/// A copy of the last error (tests).
#[cfg(test)]
pub(crate) fn get() -> String {
    with(str::to_string)
}

/// The length in bytes of the last error of this thread, without the
/// terminating NUL (0 after a success). A buffer of `length + 1` bytes holds it.
#[unsafe(no_mangle)]
pub extern "C" fn dram_last_error_length() -> usize {
    guard::value("dram_last_error_length", 0, || with(str::len))
}

/// Copies the last error of this thread (UTF-8, NUL-terminated) into `buf`.
/// See `dram.h` for the string rules. Does not change the last error.
///
/// # Safety
/// `buf` is NULL or valid for writes of `buf_size` bytes; `length` is NULL
/// or valid for a write of one `size_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_last_error(buf: *mut c_char, buf_size: usize, length: *mut usize) -> DramStatus {
    guard::call_quiet("dram_last_error", || {
        with(|m| {
            // Safety: `buf`, `buf_size` and `length` come from our caller, who
            // guarantees what this function's contract asks.
            unsafe { copy_out("the last error", m, buf, buf_size, length) }
        })
    })
}

/// Copies the C name of a status (e.g. `"DRAM_STATUS_NULL_POINTER"`) into
/// `buf`; `DRAM_STATUS_INVALID_ARGUMENT` for a value that is no status.
/// Does not change the last error.
///
/// # Safety
/// As [`dram_last_error`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_status_name(
    status: i32,
    buf: *mut c_char,
    buf_size: usize,
    length: *mut usize,
) -> DramStatus {
    guard::call_quiet("dram_status_name", || {
        let s = DramStatus::from_value(status)
            .ok_or_else(|| CapiError::invalid(format!("{status} is not a DramStatus value")))?;
        // Safety: forwarded from our caller, as above.
        unsafe { copy_out("the status name", s.c_name(), buf, buf_size, length) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ptr::null_mut;

    fn read_last_error(size: usize) -> (DramStatus, String, usize) {
        let mut buf = vec![0x55u8; size];
        let mut len = usize::MAX;
        // Safety: `buf` is valid for `size` bytes and `len` for one write.
        let st = unsafe { dram_last_error(buf.as_mut_ptr().cast(), size, &mut len) };
        let end = buf.iter().position(|&b| b == 0).unwrap_or(size);
        (st, String::from_utf8_lossy(&buf[..end]).into_owned(), len)
    }

    #[test]
    fn last_error_is_per_thread_copied_out_and_not_erased_by_reading() {
        set("dram_x", "bad thing");
        assert_eq!(dram_last_error_length(), "dram_x: bad thing".len());
        assert_eq!(read_last_error(64), (DramStatus::Ok, "dram_x: bad thing".into(), 17));
        // Too small: a truncated, NUL-terminated prefix and the full length.
        assert_eq!(read_last_error(7), (DramStatus::BufferTooSmall, "dram_x".into(), 17));
        let mut name = [0u8; 32];
        // Safety: `name` is valid for 32 bytes; `length` may be NULL.
        let st = unsafe { dram_status_name(3, name.as_mut_ptr().cast(), 32, null_mut()) };
        assert_eq!(st, DramStatus::Ok);
        assert!(name.starts_with(b"DRAM_STATUS_NON_FINITE\0"));
        // Safety: as above.
        let st = unsafe { dram_status_name(99, name.as_mut_ptr().cast(), 32, null_mut()) };
        assert_eq!(st, DramStatus::InvalidArgument);
        assert_eq!(get(), "dram_x: bad thing", "reading the error does not change it");
        std::thread::spawn(|| assert_eq!(dram_last_error_length(), 0)).join().unwrap();
        clear();
        assert_eq!(read_last_error(4), (DramStatus::Ok, String::new(), 0));
    }
}
