//! Raw pointers from C turned into references, slices and checked output
//! buffers: every pointer dereference of the crate is in this file.
//!
//! Each function checks what can be checked (NULL, alignment, a length that
//! could not describe a real buffer, a handle's type tag) and returns an
//! error naming the argument; what cannot be checked (that a pointer really
//! points at `len` live elements) is the caller's contract, stated in each
//! function's `# Safety` section and in `dram.h`.

use crate::status::{CapiError, DramStatus};
use std::ffi::{CStr, c_char};
use std::fmt::Display;
use std::marker::PhantomData;
use std::ptr::NonNull;

/// A handle type: `#[repr(C)]` with a `u64` type tag as its first field.
///
/// # Safety
/// Implementors must be `#[repr(C)]` structs whose first field is
/// `magic: u64`, set to [`Handle::MAGIC`] while the handle is live.
pub(crate) unsafe trait Handle {
    /// The type tag of a live handle.
    const MAGIC: u64;
    /// The C type name, for messages.
    const TYPE: &'static str;
}

fn null(name: &str) -> CapiError {
    CapiError::new(DramStatus::NullPointer, format!("`{name}` is NULL"))
}

fn check_aligned<T>(name: &str, p: *const T) -> Result<(), CapiError> {
    if !(p as usize).is_multiple_of(align_of::<T>()) {
        return Err(CapiError::invalid(format!(
            "`{name}` ({p:p}) is not aligned to {} bytes as its element type needs",
            align_of::<T>()
        )));
    }
    Ok(())
}

fn check_len<T>(name: &str, len: usize) -> Result<(), CapiError> {
    if len > isize::MAX as usize / size_of::<T>().max(1) {
        return Err(CapiError::new(
            DramStatus::BadLength,
            format!("the length of `{name}` ({len}) cannot describe a buffer (a negative value converted to size_t?)"),
        ));
    }
    Ok(())
}

/// A caller's input buffer of `len` elements. NULL is accepted only with
/// `len == 0` (an empty slice).
///
/// # Safety
/// `p` is NULL or valid for reads of `len` elements of `T` for `'a`, and not
/// written during `'a`.
pub(crate) unsafe fn input<'a, T>(name: &str, p: *const T, len: usize) -> Result<&'a [T], CapiError> {
    if len == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(null(name));
    }
    check_aligned(name, p)?;
    check_len::<T>(name, len)?;
    // Safety: non-NULL, aligned, `len` elements fit in `isize`; validity for
    // `len` reads during `'a` is the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(p, len) })
}

/// Checks a caller's length argument: `{name}_len` must be `expected`
/// (`what` says where `expected` comes from, e.g. "p, the model's pose
/// dimension"; formatted only on an error, so the happy path allocates nothing).
pub(crate) fn expect_len(name: &str, len: usize, expected: usize, what: &dyn Display) -> Result<(), CapiError> {
    if len != expected {
        return Err(CapiError::new(
            DramStatus::BadLength,
            format!("`{name}_len` is {len}, expected {expected} ({what})"),
        ));
    }
    Ok(())
}

/// An input of exactly `expected` elements: NULL only if `expected` is 0.
///
/// # Safety
/// As [`input`].
pub(crate) unsafe fn input_exact<'a, T>(
    name: &str,
    p: *const T,
    len: usize,
    expected: usize,
    what: &dyn Display,
) -> Result<&'a [T], CapiError> {
    if p.is_null() && expected > 0 {
        return Err(null(name));
    }
    expect_len(name, len, expected, what)?;
    // Safety: forwarded contract.
    unsafe { input(name, p, len) }
}

/// An optional input of exactly `expected` elements: `None` for NULL with
/// `len == 0`, else as [`input_exact`].
///
/// # Safety
/// As [`input`].
pub(crate) unsafe fn optional_input_exact<'a, T>(
    name: &str,
    p: *const T,
    len: usize,
    expected: usize,
    what: &dyn Display,
) -> Result<Option<&'a [T]>, CapiError> {
    if p.is_null() && len == 0 {
        return Ok(None);
    }
    // Safety: forwarded contract.
    unsafe { input_exact(name, p, len, expected, what) }.map(Some)
}

/// A checked output buffer of `len` elements of `T`: writes go through
/// [`OutBuf::write`], bounds-checked; nothing else touches the memory.
#[derive(Debug)]
pub(crate) struct OutBuf<'a, T> {
    ptr: NonNull<T>,
    len: usize,
    _buf: PhantomData<&'a mut [T]>,
}

impl<T: Copy> OutBuf<'_, T> {
    /// Copies `src` to elements `at .. at + src.len()`.
    pub(crate) fn write(&mut self, at: usize, src: &[T]) -> Result<(), CapiError> {
        if at.checked_add(src.len()).is_none_or(|end| end > self.len) {
            return Err(CapiError::invalid(format!(
                "internal: a write of {} elements at {at} overruns an output buffer of {}",
                src.len(),
                self.len
            )));
        }
        // Safety: the range is inside the `len` elements the caller said are
        // writable (constructor contract); `src` is Rust memory, and the
        // caller's buffer is not aliased by any reference of ours.
        unsafe { std::ptr::copy_nonoverlapping(src.as_ptr(), self.ptr.as_ptr().add(at), src.len()) };
        Ok(())
    }

    /// Whether the buffer shares a byte with `other`.
    pub(crate) fn overlaps<U>(&self, other: &[U]) -> bool {
        let (a0, a1) = self.byte_range();
        let (b0, b1) = (other.as_ptr() as usize, other.as_ptr() as usize + size_of_val(other));
        a0 < b1 && b0 < a1
    }

    /// Whether the buffer shares a byte with another output buffer.
    pub(crate) fn overlaps_out<U>(&self, other: &OutBuf<'_, U>) -> bool {
        let ((a0, a1), (b0, b1)) = (self.byte_range(), other.byte_range());
        a0 < b1 && b0 < a1
    }
}

impl<T> OutBuf<'_, T> {
    /// The addresses `[start, end)` of the buffer's bytes.
    fn byte_range(&self) -> (usize, usize) {
        let start = self.ptr.as_ptr() as usize;
        (start, start + self.len * size_of::<T>())
    }
}

/// A caller's output buffer of `len` elements (NULL is an error unless
/// `len == 0`, when nothing will be written).
///
/// # Safety
/// `p` is NULL or valid for writes of `len` elements of `T` for `'a`, and
/// not accessed otherwise during `'a`.
pub(crate) unsafe fn out_buf<'a, T>(name: &str, p: *mut T, len: usize) -> Result<OutBuf<'a, T>, CapiError> {
    let ptr = match NonNull::new(p) {
        Some(ptr) => ptr,
        None if len == 0 => NonNull::dangling(),
        None => return Err(null(name)),
    };
    check_aligned(name, ptr.as_ptr())?;
    check_len::<T>(name, len)?;
    Ok(OutBuf { ptr, len, _buf: PhantomData })
}

/// An output buffer of exactly `expected` elements: NULL only if `expected` is 0.
///
/// # Safety
/// As [`out_buf`].
pub(crate) unsafe fn out_exact<'a, T>(
    name: &str,
    p: *mut T,
    len: usize,
    expected: usize,
    what: &dyn Display,
) -> Result<OutBuf<'a, T>, CapiError> {
    if p.is_null() && expected > 0 {
        return Err(null(name));
    }
    expect_len(name, len, expected, what)?;
    // Safety: forwarded contract.
    unsafe { out_buf(name, p, len) }
}

/// A required out-parameter `T*` (`*p = value`).
#[derive(Debug)]
pub(crate) struct Out<'a, T>(OutBuf<'a, T>);

impl<T: Copy> Out<'_, T> {
    /// Writes the value.
    pub(crate) fn set(&mut self, v: T) {
        // A one-element write into a one-element buffer cannot fail.
        let _ = self.0.write(0, std::slice::from_ref(&v));
    }

    /// The one-element buffer (for overlap checks).
    pub(crate) fn buf(&self) -> &OutBuf<'_, T> {
        &self.0
    }
}

/// A required out-parameter; NULL is an error.
///
/// # Safety
/// `p` is NULL or valid for a write of one `T` for `'a`.
pub(crate) unsafe fn out<'a, T>(name: &str, p: *mut T) -> Result<Out<'a, T>, CapiError> {
    if p.is_null() {
        return Err(null(name));
    }
    // Safety: forwarded contract, one element.
    unsafe { out_buf(name, p, 1) }.map(Out)
}

/// An optional out-parameter: `None` for NULL.
///
/// # Safety
/// As [`out`].
pub(crate) unsafe fn optional_out<'a, T>(name: &str, p: *mut T) -> Result<Option<Out<'a, T>>, CapiError> {
    if p.is_null() {
        return Ok(None);
    }
    // Safety: forwarded contract.
    unsafe { out(name, p) }.map(Some)
}

/// A NUL-terminated C string argument.
///
/// # Safety
/// `p` is NULL or points at a NUL-terminated string that stays unchanged for `'a`.
pub(crate) unsafe fn c_str<'a>(name: &str, p: *const c_char) -> Result<&'a CStr, CapiError> {
    if p.is_null() {
        return Err(null(name));
    }
    // Safety: non-NULL and NUL-terminated per the contract.
    Ok(unsafe { CStr::from_ptr(p) })
}

/// Reads the type tag of a possible handle (after the NULL and alignment checks).
///
/// # Safety
/// `p` is non-NULL, aligned, and points at readable memory of at least 8 bytes.
unsafe fn tag<T: Handle>(name: &str, p: *const T) -> Result<(), CapiError> {
    // Safety: contract of this function; every handle type starts with a
    // `u64` (trait contract), and any initialised 8 bytes are a valid `u64`.
    let magic = unsafe { p.cast::<u64>().read() };
    if magic != T::MAGIC {
        return Err(CapiError::new(
            DramStatus::InvalidHandle,
            format!("`{name}` is not a live {} handle (another handle type, freed, or not a handle)", T::TYPE),
        ));
    }
    Ok(())
}

fn check_handle_ptr<T: Handle>(name: &str, p: *const T) -> Result<(), CapiError> {
    if p.is_null() {
        return Err(null(name));
    }
    if !(p as usize).is_multiple_of(align_of::<T>()) {
        return Err(CapiError::new(
            DramStatus::InvalidHandle,
            format!("`{name}` ({p:p}) is not a {} handle (misaligned)", T::TYPE),
        ));
    }
    Ok(())
}

/// A shared reference to a live handle.
///
/// # Safety
/// `p` is NULL or a handle of some dram type that was returned by this
/// library and not yet freed, not mutated during `'a`.
pub(crate) unsafe fn handle<'a, T: Handle>(name: &str, p: *const T) -> Result<&'a T, CapiError> {
    check_handle_ptr(name, p)?;
    // Safety: non-NULL, aligned, and (contract) a dram handle of at least 8 bytes.
    unsafe { tag(name, p) }?;
    // Safety: the tag says it is a live `T` (contract + trait contract).
    Ok(unsafe { &*p })
}

/// An exclusive reference to a live handle.
///
/// # Safety
/// As [`handle`], and not accessed otherwise during `'a`.
pub(crate) unsafe fn handle_mut<'a, T: Handle>(name: &str, p: *mut T) -> Result<&'a mut T, CapiError> {
    check_handle_ptr(name, p)?;
    // Safety: as in `handle`.
    unsafe { tag(name, p) }?;
    // Safety: a live `T` (as in `handle`), exclusively ours per the contract.
    Ok(unsafe { &mut *p })
}

/// Moves a value to the heap and returns it as a handle.
pub(crate) fn into_handle<T: Handle>(v: T) -> *mut T {
    Box::into_raw(Box::new(v))
}

/// Frees a handle; NULL is a no-op.
///
/// # Safety
/// `p` is NULL or a live handle of this library, not used again by the caller.
pub(crate) unsafe fn free_handle<T: Handle>(name: &str, p: *mut T) -> Result<(), CapiError> {
    if p.is_null() {
        return Ok(());
    }
    check_handle_ptr(name, p)?;
    // Safety: as in `handle`.
    unsafe { tag(name, p) }?;
    // Safety: a live `T` created by `into_handle` (`Box::into_raw`), given
    // back by its owner. The tag is cleared first so that a second free of
    // the same pointer is likely caught (best effort: the memory is released).
    unsafe {
        p.cast::<u64>().write(0);
        drop(Box::from_raw(p));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ptr::{null, null_mut};

    #[repr(C)]
    #[derive(Debug)]
    struct Thing {
        magic: u64,
        value: u32,
    }
    // Safety: `#[repr(C)]` with the `u64` tag first.
    unsafe impl Handle for Thing {
        const MAGIC: u64 = 0x1234_5678_9abc_def0;
        const TYPE: &'static str = "Thing";
    }
    #[repr(C)]
    #[derive(Debug)]
    struct Other {
        magic: u64,
    }
    // Safety: as above.
    unsafe impl Handle for Other {
        const MAGIC: u64 = 7;
        const TYPE: &'static str = "Other";
    }

    #[test]
    fn inputs_check_null_alignment_and_length() {
        let v = [1.0f32, 2.0, 3.0];
        // Safety: every pointer below is NULL, or valid for the length given.
        unsafe {
            assert_eq!(input("x", v.as_ptr(), 3).unwrap(), &v);
            assert!(input::<f32>("x", null(), 0).unwrap().is_empty());
            assert_eq!(input::<f32>("x", null(), 2).unwrap_err().status, DramStatus::NullPointer);
            let odd = v.as_ptr().cast::<u8>().add(1).cast::<f32>();
            let e = input("x", odd, 1).unwrap_err();
            assert!(e.status == DramStatus::InvalidArgument && e.message.contains("aligned"), "{e}");
            let e = input("x", v.as_ptr(), usize::MAX).unwrap_err();
            assert!(e.status == DramStatus::BadLength && e.message.contains("`x`"), "{e}");
            assert_eq!(c_str("s", null()).unwrap_err().status, DramStatus::NullPointer);
            assert_eq!(input_exact("x", v.as_ptr(), 3, 3, &"three").unwrap(), &v);
            let e = input_exact("x", v.as_ptr(), 2, 3, &"three").unwrap_err();
            assert_eq!((e.status, e.message.as_str()), (DramStatus::BadLength, "`x_len` is 2, expected 3 (three)"));
            // NULL is a NULL error (not a length error) whenever elements are expected.
            assert_eq!(input_exact::<f32>("x", null(), 0, 3, &"").unwrap_err().status, DramStatus::NullPointer);
            assert!(input_exact::<f32>("x", null(), 0, 0, &"").unwrap().is_empty());
            assert_eq!(optional_input_exact::<f32>("x", null(), 0, 3, &"").unwrap(), None);
            assert_eq!(optional_input_exact("x", v.as_ptr(), 1, 3, &"").unwrap_err().status, DramStatus::BadLength);
            assert_eq!(out_exact::<f32>("o", null_mut(), 0, 2, &"").unwrap_err().status, DramStatus::NullPointer);
            assert_eq!(c_str("s", c"abc".as_ptr()).unwrap().to_bytes(), b"abc");
        }
    }

    #[test]
    fn outputs_are_bounds_checked_and_overlap_is_detected() {
        let mut v = [0.0f32; 4];
        let other = [0.0f32; 2];
        {
            // Safety: `v` is valid for 4 writes and not otherwise used while `o` lives.
            let mut o = unsafe { out_buf("o", v.as_mut_ptr(), 4) }.unwrap();
            o.write(1, &[5.0, 6.0]).unwrap();
            assert!(o.write(3, &[1.0, 2.0]).is_err());
            assert!(o.write(usize::MAX, &[1.0]).is_err());
            assert!(!o.overlaps(&other));
        }
        assert_eq!(v, [0.0, 5.0, 6.0, 0.0]);
        let whole: &[f32] = &v;
        // Safety: as above (the overlap test only compares addresses).
        let o = unsafe { out_buf("o", v.as_ptr().cast_mut(), 2) }.unwrap();
        assert!(o.overlaps(&whole[1..]));
        assert!(!o.overlaps(&whole[2..]));
        // Safety: NULL with a zero length, and NULL with a non-zero one.
        unsafe {
            let mut empty = out_buf::<f32>("o", null_mut(), 0).unwrap();
            assert!(empty.write(0, &[]).is_ok() && empty.write(0, &[1.0]).is_err());
            assert_eq!(out_buf::<f32>("o", null_mut(), 1).unwrap_err().status, DramStatus::NullPointer);
            assert_eq!(out::<usize>("n", null_mut()).unwrap_err().status, DramStatus::NullPointer);
            assert!(optional_out::<usize>("n", null_mut()).unwrap().is_none());
        }
        let mut n = 0usize;
        // Safety: `n` is valid for one write.
        unsafe { out("n", &mut n) }.unwrap().set(9);
        assert_eq!(n, 9);
    }

    #[test]
    fn handles_check_their_tag_and_free_clears_it() {
        let t = into_handle(Thing { magic: Thing::MAGIC, value: 3 });
        let o = into_handle(Other { magic: Other::MAGIC });
        // Safety: `t` and `o` are live handles until freed below; the
        // mistyped uses only read the 8-byte tag, which both have.
        unsafe {
            assert_eq!(handle("t", t).unwrap().value, 3);
            handle_mut("t", t).unwrap().value = 4;
            assert_eq!((*t).value, 4);
            let e = handle::<Thing>("t", o.cast()).unwrap_err();
            assert!(e.status == DramStatus::InvalidHandle && e.message.contains("live Thing handle"), "{e}");
            assert_eq!(handle::<Thing>("t", null()).unwrap_err().status, DramStatus::NullPointer);
            let e = handle::<Thing>("t", t.cast::<u8>().add(4).cast()).unwrap_err();
            assert_eq!(e.status, DramStatus::InvalidHandle);
            assert_eq!(free_handle::<Thing>("t", o.cast()).unwrap_err().status, DramStatus::InvalidHandle);
            free_handle::<Thing>("t", null_mut()).unwrap();
            free_handle("t", t).unwrap();
            free_handle("o", o).unwrap();
        }
    }
}
