//! Strings out: copied into the caller's buffer, NUL-terminated, with the
//! full length reported and truncation a status of its own.
//!
//! The rules (the same for every string-returning call):
//! - `buf_size` is the size of `buf` in bytes, terminating NUL included;
//! - `length`, when not NULL, receives the string's full length in bytes
//!   (without the NUL), whether it fit or not;
//! - `buf_size == 0` is a length query: nothing is written to `buf` (which
//!   may be NULL), `length` must not be NULL, and the call succeeds;
//! - otherwise `buf` must not be NULL (and `length` must not point into
//!   it: `DRAM_STATUS_INVALID_ARGUMENT`); the longest prefix that fits in
//!   `buf_size - 1` bytes and ends on a UTF-8 character boundary is copied,
//!   followed by a NUL; if that is not the whole string the call returns
//!   `DRAM_STATUS_BUFFER_TOO_SMALL`.

use crate::ptr;
use crate::status::{CapiError, DramStatus};
use std::ffi::c_char;

/// The longest prefix of `s` of at most `max` bytes that ends on a character boundary.
fn fitting_prefix(s: &str, max: usize) -> &str {
    let mut n = max.min(s.len());
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    &s[..n]
}

/// Copies `s` (described as `what` in messages) under the rules above.
///
/// # Safety
/// `buf` is NULL or valid for writes of `buf_size` bytes; `length` is NULL
/// or valid for a write of one `usize`.
pub(crate) unsafe fn copy_out(
    what: &str,
    s: &str,
    buf: *mut c_char,
    buf_size: usize,
    length: *mut usize,
) -> Result<(), CapiError> {
    // Safety: forwarded contract.
    let length = unsafe { ptr::optional_out("length", length) }?;
    if buf_size == 0 {
        return match length {
            Some(mut l) => {
                l.set(s.len());
                Ok(())
            }
            None => Err(CapiError::new(
                DramStatus::NullPointer,
                "`length` is NULL and `buf_size` is 0: a length query needs `length`",
            )),
        };
    }
    // Safety: forwarded contract (`buf_size > 0`, so NULL is rejected).
    let mut out = unsafe { ptr::out_buf("buf", buf.cast::<u8>(), buf_size) }?;
    if length.as_ref().is_some_and(|l| out.overlaps_out(l.buf())) {
        return Err(CapiError::invalid("`length` overlaps `buf`: pass a separate `size_t` for the length"));
    }
    if let Some(mut l) = length {
        l.set(s.len());
    }
    let prefix = fitting_prefix(s, buf_size - 1);
    out.write(0, prefix.as_bytes())?;
    out.write(prefix.len(), &[0])?;
    if prefix.len() < s.len() {
        return Err(CapiError::new(
            DramStatus::BufferTooSmall,
            format!(
                "{what} needs a buffer of {} bytes (with its NUL), got {buf_size}: truncated to {} bytes",
                s.len() + 1,
                prefix.len()
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ptr::{null_mut, with_exposed_provenance_mut};

    fn copy(s: &str, size: usize) -> (Result<(), CapiError>, Vec<u8>, usize) {
        let mut buf = vec![0xAAu8; size];
        let mut len = 12345;
        // Safety: `buf` is valid for `size` bytes, `len` for one write.
        let r = unsafe { copy_out("s", s, buf.as_mut_ptr().cast(), size, &mut len) };
        (r, buf, len)
    }

    #[test]
    fn copies_whole_strings_and_truncates_on_char_boundaries() {
        let (r, buf, len) = copy("head", 8);
        assert!(r.is_ok());
        assert_eq!((&buf[..5], len), (&b"head\0"[..], 4));
        assert_eq!(buf[5], 0xAA, "nothing written past the NUL");
        let (r, buf, len) = copy("head", 5);
        assert!(r.is_ok() && &buf[..] == b"head\0" && len == 4);
        let (r, buf, len) = copy("head", 4);
        assert_eq!(r.unwrap_err().status, DramStatus::BufferTooSmall);
        assert_eq!((&buf[..], len), (&b"hea\0"[..], 4));
        let (r, buf, _) = copy("h", 1);
        assert_eq!(r.unwrap_err().status, DramStatus::BufferTooSmall);
        assert_eq!(buf, b"\0");
        // "é" is two bytes: a 3-byte buffer holds "a" and the NUL, not half of it.
        let (r, buf, len) = copy("aé", 3);
        assert!(r.is_err());
        assert_eq!((&buf[..2], len), (&b"a\0"[..], 3));
    }

    #[test]
    fn zero_size_is_a_length_query_and_nulls_are_rejected() {
        let mut len = 0;
        // Safety: `buf_size` is 0 (buf is never touched) and `len` is valid;
        // the non-NULL dangling `buf` of the second call is never written either.
        unsafe {
            assert!(copy_out("s", "neck", null_mut(), 0, &mut len).is_ok());
            assert_eq!(len, 4);
            assert!(copy_out("s", "neck", with_exposed_provenance_mut(8), 0, &mut len).is_ok());
            let e = copy_out("s", "neck", null_mut(), 0, null_mut()).unwrap_err();
            assert_eq!(e.status, DramStatus::NullPointer);
            let e = copy_out("s", "neck", null_mut(), 5, &mut len).unwrap_err();
            assert!(e.status == DramStatus::NullPointer && e.message.contains("`buf`"), "{e}");
        }
        let mut buf = [0u8; 8];
        // Safety: `buf` is valid for 8 bytes; `length` may be NULL.
        assert!(unsafe { copy_out("s", "neck", buf.as_mut_ptr().cast(), 8, null_mut()) }.is_ok());
        assert!(buf.starts_with(b"neck\0"));
    }

    /// `length` pointing into `buf` is refused (the string would overwrite
    /// the length, or the length the string), and nothing is written.
    #[test]
    fn a_length_inside_the_buffer_is_refused() {
        let mut words = [0u64; 4];
        let buf = words.as_mut_ptr().cast::<c_char>();
        for at in [0usize, 8, 24] {
            // Safety: `buf` is valid for 32 bytes and `length` (8-aligned,
            // inside them) for one `usize`; the call is refused before any write.
            let r = unsafe { copy_out("s", "a string of 23 bytes..", buf, 32, buf.add(at).cast::<usize>()) };
            let e = r.unwrap_err();
            assert_eq!(e.status, DramStatus::InvalidArgument, "{e}");
            assert!(e.message.contains("`length` overlaps `buf`"), "{e}");
            assert_eq!(words, [0; 4], "nothing written (length at byte {at})");
        }
        // Just past the buffer is fine.
        // Safety: `buf` valid for 24 bytes, `length` for the 8 after them.
        let r = unsafe { copy_out("s", "short", buf, 24, buf.add(24).cast::<usize>()) };
        assert!(r.is_ok());
        assert_eq!(words[3], 5);
    }
}
