//! A strict reader and writer of the safetensors format (our own; the
//! `safetensors` crate needs serde, and the embeddable runtime does not
//! carry it).
//!
//! Layout: an 8-byte little-endian header length `N`, `N` bytes of JSON
//! (`{"__metadata__": {str: str}, name: {"dtype", "shape", "data_offsets"}}`),
//! then the data buffer. The reader checks, before allocating anything: the
//! header length against the file and a 100 MB cap; every entry's dtype,
//! shape and offsets (in range, size matching `shape` and dtype, tensors
//! contiguous without overlap or hole, covering the buffer exactly).

use crate::json::Json;

/// The largest header accepted (far beyond any real model's).
pub const MAX_HEADER: u64 = 100 << 20;

/// One tensor entry of a parsed file; the data stays in the caller's bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// Tensor name.
    pub name: String,
    /// The dtype string, e.g. `"F32"`.
    pub dtype: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Byte range within the file.
    pub bytes: std::ops::Range<usize>,
}

/// A parsed file: metadata and entries, in offset order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Parsed {
    /// `__metadata__` (string to string), in file order.
    pub metadata: Vec<(String, String)>,
    /// Tensor entries sorted by offset.
    pub entries: Vec<Entry>,
    /// The file's length in bytes: where the last tensor's data ends.
    pub file_len: usize,
}

impl Parsed {
    /// The metadata value of `key`.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// The entry named `name`.
    pub fn entry(&self, name: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.name == name)
    }
}

fn dtype_size(d: &str) -> Option<usize> {
    Some(match d {
        "F64" | "I64" | "U64" => 8,
        "F32" | "I32" | "U32" => 4,
        "F16" | "BF16" | "I16" | "U16" => 2,
        "I8" | "U8" | "BOOL" | "F8_E4M3" | "F8_E5M2" => 1,
        _ => return None,
    })
}

/// Parses and validates the header of `bytes`. Errors are one-line messages
/// naming the field or tensor.
pub fn parse(bytes: &[u8]) -> Result<Parsed, String> {
    let n = header_len(bytes, bytes.len() as u64)?;
    parse_header(&bytes[..8 + n], Some(bytes.len() as u64))
}

/// The header length `N` of a file of `file_len` bytes that starts with
/// `first` (at least its first 8 bytes), checked against the file and
/// [`MAX_HEADER`]; the header is then `first[8..8 + N]`.
pub fn header_len(first: &[u8], file_len: u64) -> Result<usize, String> {
    if file_len < 8 || first.len() < 8 {
        return Err(format!("file has {file_len} bytes; a safetensors file starts with an 8-byte header length"));
    }
    let mut n8 = [0u8; 8];
    n8.copy_from_slice(&first[..8]);
    let n = u64::from_le_bytes(n8);
    if n > MAX_HEADER {
        return Err(format!("header length {n} exceeds the {MAX_HEADER}-byte limit (not a safetensors file?)"));
    }
    if n > file_len - 8 {
        return Err(format!("header length {n} runs past the end of the file ({file_len} bytes)"));
    }
    Ok(n as usize)
}

/// Parses and validates a header read on its own, so that a caller can
/// refuse a file before reading its data: `head` is the file's first
/// `8 + N` bytes, `file_len` the length of the whole file. With the length,
/// every check of [`parse`] runs (offsets inside the data buffer the length
/// implies, the buffer covered exactly). Without it (a pipe), the buffer is
/// taken to end where the last tensor does ([`Parsed::file_len`]); the
/// caller checks the file holds exactly that.
pub fn parse_header(head: &[u8], file_len: Option<u64>) -> Result<Parsed, String> {
    let n = header_len(head, file_len.unwrap_or(u64::MAX))?;
    if head.len() != 8 + n {
        return Err(format!("header holds {} bytes, but its length field says {n}", head.len().saturating_sub(8)));
    }
    let total = match file_len {
        Some(len) => Some(usize::try_from(len).map_err(|_| format!("file of {len} bytes is too large"))?),
        None => None,
    };
    let text = std::str::from_utf8(&head[8..8 + n]).map_err(|e| format!("header is not UTF-8: {e}"))?;
    let json = Json::parse(text).map_err(|e| format!("header JSON: {e}"))?;
    let Json::Obj(fields) = json else {
        return Err("header is not a JSON object".into());
    };
    let data_start = 8 + n;
    let data_len = total.map_or(usize::MAX - data_start, |t| t - data_start);
    let mut metadata = Vec::new();
    let mut entries = Vec::new();
    for (name, v) in fields {
        if name == "__metadata__" {
            let Json::Obj(m) = v else { return Err("__metadata__ is not an object".into()) };
            for (k, val) in m {
                match val {
                    Json::Str(s) => metadata.push((k, s)),
                    _ => return Err(format!("__metadata__ value of {k:?} is not a string")),
                }
            }
            continue;
        }
        let bad = |what: &str| format!("tensor {name:?}: {what}");
        let dtype =
            v.get("dtype").and_then(Json::as_str).ok_or_else(|| bad("missing or non-string dtype"))?.to_string();
        let size = dtype_size(&dtype).ok_or_else(|| bad(&format!("unknown dtype {dtype:?}")))?;
        let shape = match v.get("shape") {
            Some(Json::Arr(a)) => a
                .iter()
                .map(|d| d.as_usize().ok_or_else(|| bad("shape entry is not a non-negative integer")))
                .collect::<Result<Vec<_>, _>>()?,
            _ => return Err(bad("missing shape")),
        };
        let off = match v.get("data_offsets") {
            Some(Json::Arr(a)) if a.len() == 2 => {
                let b = a[0].as_usize().ok_or_else(|| bad("data_offsets[0] is not a non-negative integer"))?;
                let e = a[1].as_usize().ok_or_else(|| bad("data_offsets[1] is not a non-negative integer"))?;
                (b, e)
            }
            _ => return Err(bad("data_offsets is not a pair of integers")),
        };
        if off.0 > off.1 || off.1 > data_len {
            return Err(bad(&format!("data_offsets [{}, {}] outside the {data_len}-byte data buffer", off.0, off.1)));
        }
        let elems = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(|| bad("shape overflows"))?;
        let want = elems.checked_mul(size).ok_or_else(|| bad("size overflows"))?;
        if off.1 - off.0 != want {
            return Err(bad(&format!(
                "data_offsets span {} bytes, but shape {shape:?} of {dtype} needs {want}",
                off.1 - off.0
            )));
        }
        entries.push(Entry { name, dtype, shape, bytes: data_start + off.0..data_start + off.1 });
    }
    entries.sort_by_key(|e| (e.bytes.start, e.bytes.end));
    let mut pos = data_start;
    for e in &entries {
        if e.bytes.start != pos {
            return Err(format!(
                "tensor {:?}: data starts at byte {} but the previous tensor ends at {} (overlapping or non-contiguous data)",
                e.name,
                e.bytes.start - data_start,
                pos - data_start
            ));
        }
        pos = e.bytes.end;
    }
    match total {
        Some(total) if pos != total => {
            Err(format!("{} bytes after the last tensor are not covered by any tensor", total - pos))
        }
        _ => Ok(Parsed { metadata, entries, file_len: pos }),
    }
}

/// What [`read_checked`] met: the file could not be read, it is not a valid
/// safetensors file (a one-line message), or the caller's check refused its
/// header.
#[derive(Debug)]
pub enum ReadError<E> {
    /// Reading the file failed.
    Io(std::io::Error),
    /// The file is not a valid safetensors file.
    Format(String),
    /// The caller's check of the header refused it.
    Check(E),
}

/// Reads the safetensors file at `path` header first: the header is parsed
/// and handed to `check`, and only if it passes is the data read, so a
/// wrong file (a video, another model, a device) is refused after its
/// header instead of being read into memory whole. A regular file's length
/// is checked against the header (all of [`parse`]'s checks); a pipe is
/// read to where its tensors end and refused if it ends early or runs on.
/// Returns the whole file and its parsed header.
pub fn read_checked<E>(
    path: &std::path::Path,
    check: impl FnOnce(&Parsed) -> Result<(), E>,
) -> Result<(Vec<u8>, Parsed), ReadError<E>> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(ReadError::Io)?;
    let meta = f.metadata().map_err(ReadError::Io)?;
    // A regular file's length is known up front; a pipe's is not, and its
    // header then says where the data ends.
    let len = meta.is_file().then_some(meta.len());
    let mut bytes = vec![0u8; 8];
    let got = read_full(&mut f, &mut bytes).map_err(ReadError::Io)?;
    let n = header_len(&bytes[..got], len.unwrap_or(if got < 8 { got as u64 } else { u64::MAX }))
        .map_err(ReadError::Format)?;
    grow(&mut bytes, 8 + n).map_err(ReadError::Format)?;
    if read_full(&mut f, &mut bytes[8..]).map_err(ReadError::Io)? != n {
        return Err(ReadError::Format(format!("header length {n} runs past the end of the file")));
    }
    let parsed = parse_header(&bytes, len).map_err(ReadError::Format)?;
    check(&parsed).map_err(ReadError::Check)?;
    let end = parsed.file_len;
    grow(&mut bytes, end).map_err(ReadError::Format)?;
    let got = 8 + n + read_full(&mut f, &mut bytes[8 + n..]).map_err(ReadError::Io)?;
    if got != end {
        return Err(ReadError::Format(format!("the file ends at byte {got}, but its tensors run to byte {end}")));
    }
    if f.read(&mut [0u8; 1]).map_err(ReadError::Io)? != 0 {
        return Err(ReadError::Format(format!("the file runs on past byte {end}, where its tensors end")));
    }
    Ok((bytes, parsed))
}

/// Reads into `buf` until it is full or the reader ends; the bytes read.
fn read_full(r: &mut impl std::io::Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// Grows `bytes` to `len` zeroed bytes, reporting a length it cannot hold.
fn grow(bytes: &mut Vec<u8>, len: usize) -> Result<(), String> {
    bytes
        .try_reserve_exact(len.saturating_sub(bytes.len()))
        .map_err(|_| format!("cannot hold the file's {len} bytes in memory"))?;
    bytes.resize(len, 0);
    Ok(())
}

/// The values of an F32 entry (little-endian, any alignment).
pub fn f32_values(bytes: &[u8], e: &Entry) -> Result<Vec<f32>, String> {
    if e.dtype != "F32" {
        return Err(format!("tensor {:?} has dtype {}, expected F32", e.name, e.dtype));
    }
    let raw = bytes.get(e.bytes.clone()).ok_or_else(|| format!("tensor {:?}: data out of range", e.name))?;
    Ok(raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// A tensor to write.
#[derive(Debug, Clone, Copy)]
pub struct TensorRef<'a> {
    /// Name.
    pub name: &'a str,
    /// Shape (its product must equal `data.len()`).
    pub shape: &'a [usize],
    /// Values, written as little-endian F32.
    pub data: &'a [f32],
}

/// Serialises tensors (in the given order) and string metadata.
pub fn serialize(tensors: &[TensorRef<'_>], metadata: &[(String, String)]) -> Result<Vec<u8>, String> {
    let mut fields = Vec::new();
    let mut keys = std::collections::HashSet::new();
    if let Some((k, _)) = metadata.iter().find(|(k, _)| !keys.insert(k.as_str())) {
        return Err(format!("metadata key {k:?} appears twice"));
    }
    if !metadata.is_empty() {
        fields.push((
            "__metadata__".to_string(),
            Json::Obj(metadata.iter().map(|(k, v)| (k.clone(), Json::Str(v.clone()))).collect()),
        ));
    }
    let mut off = 0usize;
    for t in tensors {
        let n: usize = t.shape.iter().product();
        if n != t.data.len() {
            return Err(format!(
                "tensor {:?}: shape {:?} holds {n} values, data has {}",
                t.name,
                t.shape,
                t.data.len()
            ));
        }
        if t.name == "__metadata__" {
            return Err("a tensor cannot be named \"__metadata__\" (the header's metadata field)".into());
        }
        if fields.iter().any(|(k, _)| k == t.name) {
            return Err(format!("tensor {:?} appears twice", t.name));
        }
        let end = off + 4 * n;
        fields.push((
            t.name.to_string(),
            Json::Obj(vec![
                ("dtype".into(), Json::Str("F32".into())),
                ("shape".into(), Json::Arr(t.shape.iter().map(|&d| Json::Num(d as f64)).collect())),
                ("data_offsets".into(), Json::Arr(vec![Json::Num(off as f64), Json::Num(end as f64)])),
            ]),
        ));
        off = end;
    }
    let mut header = Json::Obj(fields).to_string_compact().into_bytes();
    while !header.len().is_multiple_of(8) {
        header.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + header.len() + off);
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(&header);
    for t in tensors {
        for v in t.data {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        serialize(
            &[
                TensorRef { name: "a", shape: &[2, 2], data: &[1.0, 2.0, 3.0, 4.0] },
                TensorRef { name: "b", shape: &[3], data: &[5.0, 6.0, -0.5] },
            ],
            &[("k".into(), "v".into())],
        )
        .unwrap()
    }

    #[test]
    fn round_trip() {
        let bytes = sample();
        let p = parse(&bytes).unwrap();
        assert_eq!(p.meta("k"), Some("v"));
        assert_eq!(p.entries.len(), 2);
        assert_eq!(f32_values(&bytes, p.entry("b").unwrap()).unwrap(), vec![5.0, 6.0, -0.5]);
        assert_eq!(p.entry("a").unwrap().shape, vec![2, 2]);
        assert_eq!((8 + u64::from_le_bytes(bytes[..8].try_into().unwrap())) % 8, 0, "header padded to 8 bytes");
    }

    fn with_header(h: &str, data: usize) -> Vec<u8> {
        let mut b = (h.len() as u64).to_le_bytes().to_vec();
        b.extend_from_slice(h.as_bytes());
        b.extend(std::iter::repeat_n(0u8, data));
        b
    }

    #[test]
    fn hostile_files_are_errors() {
        let ok = sample();
        assert!(parse(&ok[..5]).unwrap_err().contains("8-byte"));
        for cut in [9, 20, ok.len() - 1] {
            assert!(parse(&ok[..cut]).is_err(), "truncated at {cut}");
        }
        let mut huge = ok.clone();
        huge[..8].copy_from_slice(&(u64::MAX).to_le_bytes());
        assert!(parse(&huge).unwrap_err().contains("limit"));
        let mut past = ok.clone();
        past[..8].copy_from_slice(&((ok.len() as u64) - 4).to_le_bytes());
        assert!(parse(&past).unwrap_err().contains("past the end"));
        let cases = [
            (r#"{"t":{"dtype":"F32","shape":[2],"data_offsets":[0,4]}}"#, 4, "needs 8"),
            (r#"{"t":{"dtype":"Q7","shape":[1],"data_offsets":[0,4]}}"#, 4, "unknown dtype"),
            (r#"{"t":{"dtype":"F32","shape":[1],"data_offsets":[0,8]}}"#, 4, "outside"),
            (
                r#"{"t":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},"u":{"dtype":"F32","shape":[1],"data_offsets":[2,6]}}"#,
                8,
                "overlapping",
            ),
            (r#"{"t":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}"#, 8, "not covered"),
            (r#"{"t":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}}"#, 4, "shape entry"),
            (
                r#"{"t":{"dtype":"F32","shape":[4294967296,4294967296,4294967296],"data_offsets":[0,4]}}"#,
                4,
                "overflows",
            ),
            (r#"{"__metadata__":{"a":1}}"#, 0, "not a string"),
            (r#"[1]"#, 0, "not a JSON object"),
            (r#"{"t":{"dtype":"F32","shape":[1]}}"#, 4, "data_offsets"),
        ];
        for (h, d, msg) in cases {
            let e = parse(&with_header(h, d)).unwrap_err();
            assert!(e.contains(msg), "{h}: {e}");
        }
        let p = parse(&with_header(r#"{"t":{"dtype":"F64","shape":[1],"data_offsets":[0,8]}}"#, 8)).unwrap();
        assert!(f32_values(&with_header("", 0), &p.entries[0]).unwrap_err().contains("expected F32"));
    }

    #[test]
    fn serialize_checks_shapes_and_names() {
        assert!(serialize(&[TensorRef { name: "a", shape: &[3], data: &[1.0] }], &[]).is_err());
        let t = TensorRef { name: "a", shape: &[1], data: &[1.0] };
        assert!(serialize(&[t, t], &[]).unwrap_err().contains("twice"));
        // What the reader would refuse is refused when written.
        let m = TensorRef { name: "__metadata__", ..t };
        assert!(serialize(&[m], &[]).unwrap_err().contains("cannot be named"));
        let meta = [("note".to_string(), "a".to_string()), ("note".to_string(), "b".to_string())];
        assert!(serialize(&[t], &meta).unwrap_err().contains("metadata key \"note\" appears twice"));
        parse(&serialize(&[t], &meta[..1]).unwrap()).unwrap();
    }
}
