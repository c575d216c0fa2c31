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
        self.data.get(r.checked_mul(self.cols)?..r.checked_add(1)?.checked_mul(self.cols)?)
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

/// What the header of a `.npy` file says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Header {
    rows: usize,
    cols: usize,
    itemsize: usize,
    data_start: usize,
}

impl Header {
    /// Bytes of data the shape needs (`None` past `u64`).
    fn data_len(&self) -> Option<usize> {
        self.rows.checked_mul(self.cols).and_then(|n| n.checked_mul(self.itemsize))
    }

    fn descr(&self) -> &'static str {
        if self.itemsize == 4 { "<f4" } else { "<f8" }
    }

    fn check_len(&self, have: usize) -> Result<(), DataError> {
        if self.data_len() != Some(have) {
            return Err(bad(format!(
                "shape ({}, {}) of {} needs {} data bytes, the file holds {have}",
                self.rows,
                self.cols,
                self.descr(),
                self.data_len().map(|e| e.to_string()).unwrap_or_else(|| "more than 2^64".into()),
            )));
        }
        Ok(())
    }
}

/// Bytes needed to know a header's length (magic, version, length field).
const PREFIX: usize = 12;

/// The header length and where it starts, from the first bytes of a file.
fn header_extent(bytes: &[u8]) -> Result<(usize, usize), DataError> {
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
    Ok((header_len, start))
}

/// Parses the header at the start of `bytes` (which must hold all of it).
fn parse_header(bytes: &[u8]) -> Result<Header, DataError> {
    let (header_len, start) = header_extent(bytes)?;
    let major = bytes[6];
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
    let rows = usize::try_from(shape[0]).map_err(|_| bad("shape too large"))?;
    let cols = usize::try_from(shape[1]).map_err(|_| bad("shape too large"))?;
    Ok(Header { rows, cols, itemsize, data_start })
}

/// Parses the bytes of a `.npy` file.
pub fn parse(bytes: &[u8]) -> Result<Array2, DataError> {
    let h = parse_header(bytes)?;
    let data = &bytes[h.data_start..];
    h.check_len(data.len())?;
    let (rows, cols, itemsize) = (h.rows, h.cols, h.itemsize);
    let mut values = vec![0.0f32; data.len() / itemsize];
    decode(data, itemsize, &mut values);
    Ok(Array2 { rows, cols, data: values })
}

/// Little-endian `<f4` or `<f8` (`itemsize` 4 or 8) bytes into f32 values.
fn decode(bytes: &[u8], itemsize: usize, out: &mut [f32]) {
    if itemsize == 4 {
        for (o, c) in out.iter_mut().zip(bytes.chunks_exact(4)) {
            *o = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
    } else {
        for (o, c) in out.iter_mut().zip(bytes.chunks_exact(8)) {
            *o = f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32;
        }
    }
}

/// Reads an `.npy` file.
pub fn read(path: &Path) -> Result<Array2, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse(&bytes).map_err(|e| e.at(path))
}

/// The largest header [`NpyFile::open`] reads (numpy writes under 100 bytes;
/// a hostile length must not make us allocate).
const MAX_HEADER: usize = 1 << 20;

/// An `.npy` file opened for reading rows on demand: only the header is read
/// at open, and [`NpyFile::read_rows`] reads a range of rows with one
/// positioned read, so memory does not grow with the file. The file's length
/// is checked against the header's shape at open; the values are not read
/// (and so not checked) until asked for.
#[derive(Debug)]
pub struct NpyFile {
    path: std::path::PathBuf,
    file: std::fs::File,
    header: Header,
}

impl NpyFile {
    /// Opens `path` and reads its header.
    pub fn open(path: &Path) -> Result<NpyFile, DataError> {
        use std::io::Read;
        let mut file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
        let len = file.metadata().map_err(|e| DataError::io(path, e))?.len();
        let mut prefix = Vec::with_capacity(PREFIX);
        (&mut file).take(PREFIX as u64).read_to_end(&mut prefix).map_err(|e| DataError::io(path, e))?;
        let (header_len, start) = header_extent(&prefix).map_err(|e| e.at(path))?;
        if header_len > MAX_HEADER || (start + header_len) as u64 > len {
            return Err(
                bad(format!("header of {header_len} bytes runs past the end of the file ({len} bytes)")).at(path)
            );
        }
        let mut head = prefix;
        head.resize(start + header_len, 0);
        read_at(&file, &mut head[start..], start as u64).map_err(|e| DataError::io(path, e))?;
        let header = parse_header(&head).map_err(|e| e.at(path))?;
        let have = usize::try_from(len - header.data_start as u64).unwrap_or(usize::MAX);
        header.check_len(have).map_err(|e| e.at(path))?;
        Ok(NpyFile { path: path.to_path_buf(), file, header })
    }

    /// Rows (the first dimension).
    pub fn rows(&self) -> usize {
        self.header.rows
    }

    /// Columns (the second dimension).
    pub fn cols(&self) -> usize {
        self.header.cols
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads rows `start..start + n` into `out[..n * cols]` (f64 files are
    /// converted). Errors name the file.
    pub fn read_rows(&self, start: usize, n: usize, out: &mut [f32]) -> Result<(), DataError> {
        let (rows, cols, item) = (self.header.rows, self.header.cols, self.header.itemsize);
        start.checked_add(n).filter(|&e| e <= rows).ok_or_else(|| {
            DataError::invalid_at(
                &self.path,
                format!("rows {start}..{} asked for, the file has {rows}", start.saturating_add(n)),
            )
        })?;
        let have = out.len();
        let out = out.get_mut(..n * cols).ok_or_else(|| {
            DataError::invalid_at(&self.path, format!("a buffer of {have} values for {n} rows of {cols}"))
        })?;
        let mut bytes = vec![0u8; n * cols * item];
        let off = (self.header.data_start + start * cols * item) as u64;
        read_at(&self.file, &mut bytes, off).map_err(|e| DataError::io(&self.path, e))?;
        decode(&bytes, item, out);
        Ok(())
    }
}

/// Fills `buf` from `file` at byte `off` without moving a shared cursor, so
/// several threads can read one file at once.
#[cfg(unix)]
fn read_at(file: &std::fs::File, buf: &mut [u8], off: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, off)
}

#[cfg(windows)]
fn read_at(file: &std::fs::File, mut buf: &mut [u8], mut off: u64) -> std::io::Result<()> {
    use std::os::windows::fs::FileExt;
    while !buf.is_empty() {
        match file.seek_read(buf, off) {
            Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => {
                buf = &mut buf[n..];
                off += n as u64;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

#[cfg(not(any(unix, windows)))]
fn read_at(file: &std::fs::File, buf: &mut [u8], off: u64) -> std::io::Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    // No positioned reads here: a cloned handle shares the cursor, so the
    // seek and the read must not interleave with another thread's.
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let mut f = file.try_clone()?;
    f.seek(SeekFrom::Start(off))?;
    f.read_exact(buf)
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
    fn row_reads_from_an_open_file_equal_the_whole_array() {
        let dir = tempfile::tempdir().unwrap();
        let a = Array2::new(7, 3, (0..21).map(|x| x as f32 * 0.5 - 3.0).collect()).unwrap();
        let p = dir.path().join("a.npy");
        write(&p, &a).unwrap();
        let f = NpyFile::open(&p).unwrap();
        assert_eq!((f.rows(), f.cols()), (7, 3));
        let mut out = vec![f32::NAN; 12];
        f.read_rows(2, 4, &mut out).unwrap();
        assert_eq!(out, a.data[6..18]);
        f.read_rows(7, 0, &mut out).unwrap();
        let e = f.read_rows(5, 3, &mut out).unwrap_err().to_string();
        assert!(e.contains("a.npy") && e.contains("rows 5..8") && e.contains("has 7"), "{e}");
        // f8 files are converted like `parse` converts them.
        let data: Vec<u8> = (0..6).flat_map(|x| (x as f64 * 1.5).to_le_bytes()).collect();
        let p8 = dir.path().join("b.npy");
        std::fs::write(&p8, with_header(1, "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 2), }", &data))
            .unwrap();
        let f = NpyFile::open(&p8).unwrap();
        f.read_rows(1, 2, &mut out).unwrap();
        assert_eq!(&out[..4], &parse(&std::fs::read(&p8).unwrap()).unwrap().data[2..6]);
    }

    #[test]
    fn opening_checks_the_header_and_length_without_reading_the_data() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.npy");
        let mut bytes = numpy_f4();
        bytes.truncate(bytes.len() - 1);
        std::fs::write(&p, &bytes).unwrap();
        let e = NpyFile::open(&p).unwrap_err().to_string();
        assert!(e.contains("t.npy") && e.contains("needs 24 data bytes, the file holds 23"), "{e}");
        // A hostile header length is refused before anything is allocated.
        let mut h = MAGIC.to_vec();
        h.extend_from_slice(&[2, 0]);
        h.extend_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&p, &h).unwrap();
        let e = NpyFile::open(&p).unwrap_err().to_string();
        assert!(e.contains("runs past the end"), "{e}");
        std::fs::write(&p, b"\x93NUM").unwrap();
        assert!(NpyFile::open(&p).unwrap_err().to_string().contains("not an npy file"));
        // The same verdicts as `parse` on the fuzz-style cases.
        for dict in [
            "{'descr': '>f4', 'fortran_order': False, 'shape': (2, 3), }",
            "{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }",
        ] {
            std::fs::write(&p, with_header(1, dict, &[0u8; 24])).unwrap();
            let want = parse(&std::fs::read(&p).unwrap()).unwrap_err().at(&p).to_string();
            assert_eq!(NpyFile::open(&p).unwrap_err().to_string(), want);
        }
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
