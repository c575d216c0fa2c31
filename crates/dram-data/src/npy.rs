//! A strict reader and writer of 2-D numpy `.npy` arrays.
//!
//! Reads format versions 1.0, 2.0 and 3.0, dtype `<f4` (and `<f8`, converted
//! to f32), C order, 2-D shapes only. The header dictionary must hold exactly
//! `descr`, `fortran_order` and `shape`. The data must be exactly
//! `rows * cols * itemsize` bytes; the size is checked against the bytes
//! actually present before anything is allocated, so a hostile header cannot
//! make the reader allocate more than the file's real size. Writes version
//! 1.0, `<f4`, with the header padded to a multiple of 64 bytes, atomically.

use std::path::Path;

use crate::error::{DataError, FileKind};

/// A 2-D f32 array in row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct Array2 {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// `rows * cols` values, row-major.
    pub data: Vec<f32>,
}

impl Array2 {
    /// An array from its parts; errors unless `data.len() == rows * cols`.
    pub fn new(rows: usize, cols: usize, data: Vec<f32>) -> Result<Self, DataError> {
        if rows.checked_mul(cols) != Some(data.len()) {
            return Err(DataError::invalid(format!(
                "array of {} values cannot have shape ({rows}, {cols})",
                data.len()
            )));
        }
        Ok(Array2 { rows, cols, data })
    }

    /// An array of zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Array2 { rows, cols, data: vec![0.0; rows * cols] }
    }

    /// Row `r` (`None` past the data).
    pub fn row(&self, r: usize) -> Option<&[f32]> {
        self.data.get(r.checked_mul(self.cols)?..(r + 1).checked_mul(self.cols)?)
    }
}

const MAGIC: &[u8] = b"\x93NUMPY";

fn bad(msg: impl Into<String>) -> DataError {
    DataError::format(FileKind::Npy, None, msg)
}

#[derive(Debug)]
enum PyValue {
    Str(String),
    Bool(bool),
    Tuple(Vec<u64>),
}

/// A parser for the header's Python dict literal.
struct DictParser<'a> {
    s: &'a [u8],
    i: usize,
}

impl<'a> DictParser<'a> {
    fn ws(&mut self) {
        while self.i < self.s.len() && matches!(self.s[self.i], b' ' | b'\t' | b'\n' | b'\r') {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) -> bool {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    fn string(&mut self) -> Result<String, DataError> {
        self.ws();
        let q = match self.s.get(self.i) {
            Some(&q @ (b'\'' | b'"')) => q,
            _ => return Err(bad(format!("header: expected a quoted string at byte {}", self.i))),
        };
        self.i += 1;
        let start = self.i;
        while self.i < self.s.len() && self.s[self.i] != q {
            if self.s[self.i] == b'\\' {
                return Err(bad("header: escapes in strings are not supported"));
            }
            self.i += 1;
        }
        if self.i >= self.s.len() {
            return Err(bad("header: unterminated string"));
        }
        let out = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
        self.i += 1;
        Ok(out)
    }

    fn value(&mut self) -> Result<PyValue, DataError> {
        self.ws();
        let rest = &self.s[self.i.min(self.s.len())..];
        if rest.starts_with(b"True") {
            self.i += 4;
            return Ok(PyValue::Bool(true));
        }
        if rest.starts_with(b"False") {
            self.i += 5;
            return Ok(PyValue::Bool(false));
        }
        match rest.first() {
            Some(b'\'' | b'"') => Ok(PyValue::Str(self.string()?)),
            Some(b'(') => {
                self.i += 1;
                let mut dims = Vec::new();
                loop {
                    if self.eat(b')') {
                        break;
                    }
                    self.ws();
                    let start = self.i;
                    while self.i < self.s.len() && self.s[self.i].is_ascii_digit() {
                        self.i += 1;
                    }
                    if start == self.i {
                        return Err(bad("header: shape must be a tuple of non-negative integers"));
                    }
                    let text = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
                    let n: u64 =
                        text.parse().map_err(|_| bad(format!("header: shape dimension {text} is too large")))?;
                    if self.s.get(self.i) == Some(&b'L') {
                        self.i += 1;
                    }
                    dims.push(n);
                    if dims.len() > 32 {
                        return Err(bad("header: more than 32 dimensions"));
                    }
                    if self.eat(b',') {
                        continue;
                    }
                    if self.eat(b')') {
                        break;
                    }
                    return Err(bad("header: expected ',' or ')' in shape"));
                }
                Ok(PyValue::Tuple(dims))
            }
            _ => Err(bad(format!("header: unexpected value at byte {}", self.i))),
        }
    }
}

/// Parses the bytes of a `.npy` file.
pub fn parse(bytes: &[u8]) -> Result<Array2, DataError> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(bad("not an npy file (missing the \\x93NUMPY magic)"));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("truncated header length"));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12usize)
        }
        _ => return Err(bad(format!("unsupported format version {major}.{minor} (expected 1.0, 2.0 or 3.0)"))),
    };
    if minor != 0 {
        return Err(bad(format!("unsupported format version {major}.{minor} (expected 1.0, 2.0 or 3.0)")));
    }
    let data_start = start.checked_add(header_len).filter(|&e| e <= bytes.len()).ok_or_else(|| {
        bad(format!("header of {header_len} bytes runs past the end of the file ({} bytes)", bytes.len()))
    })?;
    let header = &bytes[start..data_start];
    if major == 3 && std::str::from_utf8(header).is_err() {
        return Err(bad("version 3.0 header is not UTF-8"));
    }
    let mut p = DictParser { s: header, i: 0 };
    if !p.eat(b'{') {
        return Err(bad("header is not a dict"));
    }
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        if p.eat(b'}') {
            break;
        }
        let key = p.string()?;
        if !p.eat(b':') {
            return Err(bad(format!("header: expected ':' after '{key}'")));
        }
        let v = p.value()?;
        match (key.as_str(), v) {
            ("descr", PyValue::Str(s)) if descr.is_none() => descr = Some(s),
            ("fortran_order", PyValue::Bool(b)) if fortran.is_none() => fortran = Some(b),
            ("shape", PyValue::Tuple(t)) if shape.is_none() => shape = Some(t),
            (k @ ("descr" | "fortran_order" | "shape"), _) => {
                return Err(bad(format!("header: bad or repeated value for '{k}'")));
            }
            (k, _) => return Err(bad(format!("header: unknown key '{k}'"))),
        }
        if p.eat(b',') {
            continue;
        }
        if p.eat(b'}') {
            break;
        }
        return Err(bad("header: expected ',' or '}'"));
    }
    p.ws();
    if p.i != header.len() {
        return Err(bad("header: unexpected bytes after the dict"));
    }
    let descr = descr.ok_or_else(|| bad("header has no 'descr'"))?;
    let fortran = fortran.ok_or_else(|| bad("header has no 'fortran_order'"))?;
    let shape = shape.ok_or_else(|| bad("header has no 'shape'"))?;
    let itemsize = match descr.as_str() {
        "<f4" => 4usize,
        "<f8" => 8usize,
        other => return Err(bad(format!("unsupported dtype '{other}' (expected '<f4' or '<f8')"))),
    };
    if fortran {
        return Err(bad("Fortran-order arrays are not supported (expected C order)"));
    }
    if shape.len() != 2 {
        return Err(bad(format!("expected a 2-D array, found shape {shape:?}")));
    }
    let data = &bytes[data_start..];
    let rows = usize::try_from(shape[0]).map_err(|_| bad("shape too large"))?;
    let cols = usize::try_from(shape[1]).map_err(|_| bad("shape too large"))?;
    let expected = rows.checked_mul(cols).and_then(|n| n.checked_mul(itemsize));
    if expected != Some(data.len()) {
        return Err(bad(format!(
            "shape ({rows}, {cols}) of {descr} needs {} data bytes, the file holds {}",
            expected.map(|e| e.to_string()).unwrap_or_else(|| "more than 2^64".into()),
            data.len()
        )));
    }
    let values: Vec<f32> = if itemsize == 4 {
        data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    } else {
        data.chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
            .collect()
    };
    Ok(Array2 { rows, cols, data: values })
}

/// Reads an `.npy` file.
pub fn read(path: &Path) -> Result<Array2, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse(&bytes).map_err(|e| e.at(path))
}

/// The bytes of `a` as a version-1.0 `<f4` file.
pub fn to_bytes(a: &Array2) -> Vec<u8> {
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}", a.rows, a.cols);
    let unpadded = MAGIC.len() + 4 + dict.len() + 1;
    let total = unpadded.div_ceil(64) * 64;
    let header_len = total - MAGIC.len() - 4;
    let mut out = Vec::with_capacity(total + 4 * a.data.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header_len as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(total - 1, b' ');
    out.push(b'\n');
    for v in &a.data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Writes `a` to `path` atomically.
pub fn write(path: &Path, a: &Array2) -> Result<(), DataError> {
    if a.rows.checked_mul(a.cols) != Some(a.data.len()) {
        return Err(DataError::invalid_at(path, "array data does not match its shape"));
    }
    crate::atomic::write_bytes(path, &to_bytes(a))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bytes numpy 2.x writes for `np.save(f, np.arange(6, dtype='<f4').reshape(2, 3))`.
    fn numpy_f4() -> Vec<u8> {
        let mut v = b"\x93NUMPY\x01\x00v\x00{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }".to_vec();
        v.resize(127, b' ');
        v.push(b'\n');
        for x in 0..6 {
            v.extend_from_slice(&(x as f32).to_le_bytes());
        }
        v
    }

    fn with_header(major: u8, dict: &str, data: &[u8]) -> Vec<u8> {
        let mut v = MAGIC.to_vec();
        v.push(major);
        v.push(0);
        if major == 1 {
            v.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        } else {
            v.extend_from_slice(&(dict.len() as u32).to_le_bytes());
        }
        v.extend_from_slice(dict.as_bytes());
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn reads_numpy_output() {
        let a = parse(&numpy_f4()).unwrap();
        assert_eq!((a.rows, a.cols), (2, 3));
        assert_eq!(a.data, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(a.row(1).unwrap(), &[3.0, 4.0, 5.0]);
        assert!(a.row(2).is_none());
    }

    #[test]
    fn writer_matches_numpy_layout_and_round_trips() {
        let a = Array2::new(2, 3, (0..6).map(|x| x as f32).collect()).unwrap();
        let b = to_bytes(&a);
        assert_eq!(b, numpy_f4());
        assert_eq!((b.len() - 24) % 64, 0);
        assert_eq!(parse(&b).unwrap(), a);
        let empty = Array2::zeros(0, 25);
        assert_eq!(parse(&to_bytes(&empty)).unwrap(), empty);
    }

    #[test]
    fn versions_2_and_3_and_f8() {
        let data: Vec<u8> = [1.5f64, -2.25].iter().flat_map(|v| v.to_le_bytes()).collect();
        for major in [2, 3] {
            let b = with_header(major, "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2)}\n", &data);
            let a = parse(&b).unwrap();
            assert_eq!(a.data, vec![1.5, -2.25]);
        }
        let b = with_header(1, "{\"descr\":\"<f4\",\"shape\":(1L,1L),\"fortran_order\":False}", &[0, 0, 128, 63]);
        assert_eq!(parse(&b).unwrap().data, vec![1.0]);
    }

    #[test]
    fn rejects_bad_files() {
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (b"NUMPY".to_vec(), "magic"),
            (with_header(4, "{}", &[]), "version"),
            (with_header(1, "{'descr': '>f4', 'fortran_order': False, 'shape': (1, 1), }", &[0; 4]), "dtype"),
            (with_header(1, "{'descr': '<f4', 'fortran_order': True, 'shape': (1, 1), }", &[0; 4]), "Fortran"),
            (with_header(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }", &[0; 16]), "2-D"),
            (with_header(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }", &[0; 12]), "needs 16"),
            (with_header(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }", &[0; 20]), "needs 16"),
            (with_header(1, "{'descr': '<f4', 'fortran_order': False}", &[]), "no 'shape'"),
            (
                with_header(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1), 'x': (1,)}", &[0; 4]),
                "unknown key",
            ),
            (
                with_header(1, "{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (1, 1)}", &[0; 4]),
                "repeated",
            ),
        ];
        for (bytes, what) in cases {
            let e = parse(&bytes).unwrap_err().to_string();
            assert!(e.contains(what), "expected '{what}' in: {e}");
        }
    }

    #[test]
    fn hostile_shapes_do_not_allocate() {
        let huge = with_header(
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (18446744073709551615, 18446744073709551615), }",
            &[0; 8],
        );
        assert!(parse(&huge).unwrap_err().to_string().contains("more than 2^64"));
        let big = with_header(1, "{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000, 3), }", &[0; 8]);
        assert!(parse(&big).is_err());
        let overflow =
            with_header(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999, 1)}", &[]);
        assert!(parse(&overflow).unwrap_err().to_string().contains("too large"));
        // A header length past the end of the file.
        let mut b = numpy_f4();
        b[8] = 0xff;
        b[9] = 0xff;
        assert!(parse(&b).unwrap_err().to_string().contains("past the end"));
    }

    #[test]
    fn file_errors_name_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("avatar_pose.npy");
        std::fs::write(&p, b"junk").unwrap();
        assert!(read(&p).unwrap_err().to_string().contains("avatar_pose.npy"));
        write(&p, &Array2::zeros(3, 4)).unwrap();
        assert_eq!(read(&p).unwrap(), Array2::zeros(3, 4));
    }
}
