//! Fuzz-harness entry points, shared by the cargo-fuzz targets in `fuzz/` and
//! by the corpus replay in `cargo test` (so CI needs no fuzzer).
//!
//! Each function feeds arbitrary bytes to one reader and checks its
//! invariants: no panic, and on success the result is consistent (it
//! re-serialises and re-reads to the same value, its derived computations
//! stay in bounds). `Err` names a broken invariant: a bug. Readers rejecting
//! the bytes is the normal outcome and returns `Ok`.

use std::path::Path;

use crate::{bvh, jointmap, manifest, npy, opensmile, wav};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0)
}

/// The BVH reader: a parsed file validates, writes, re-reads to the same
/// hierarchy and (to print precision) the same numbers; a joint map that
/// resolves gives finite unit quaternions for every frame.
pub fn bvh(data: &[u8]) -> Result<(), String> {
    let Ok(b) = bvh::parse(data) else { return Ok(()) };
    b.validate().map_err(|e| format!("parsed BVH does not validate: {e}"))?;
    if let Ok(text) = bvh::to_string(&b, 6) {
        let back = bvh::parse(text.as_bytes()).map_err(|e| format!("written BVH does not re-read: {e}"))?;
        if back.joints.len() != b.joints.len() || back.frames != b.frames {
            return Err("re-read BVH differs in size".into());
        }
        for (x, y) in b.joints.iter().zip(&back.joints) {
            if x.name != y.name || x.parent != y.parent || x.channels != y.channels {
                return Err(format!("re-read joint '{}' differs", x.name));
            }
            let (xe, ye) = (x.end_site.is_some(), y.end_site.is_some());
            if xe != ye || !x.offset.iter().zip(&y.offset).all(|(a, b)| close(*a, *b)) {
                return Err(format!("re-read offset of '{}' differs", x.name));
            }
        }
        if !b.motion.iter().zip(&back.motion).all(|(a, b)| close(*a as f64, *b as f64)) {
            return Err("re-read motion differs".into());
        }
    }
    if b.frames <= 64
        && let Ok(map) = jointmap::resolve(&b, &jointmap::MapChoice::Auto, 1.0)
    {
        let poses = map.model_poses(&b).map_err(|e| format!("model poses failed: {e}"))?;
        if poses.len() != b.frames * 48 {
            return Err("model poses have the wrong length".into());
        }
        for q in poses.chunks_exact(4) {
            let n: f32 = q.iter().map(|v| v * v).sum();
            if !n.is_finite() || (n - 1.0).abs() >= 1e-3 {
                return Err(format!("model quaternion norm^2 {n}"));
            }
        }
    }
    Ok(())
}

/// The npy reader: a parsed array has `rows * cols` values and round-trips
/// through the writer.
pub fn npy(data: &[u8]) -> Result<(), String> {
    let Ok(a) = npy::parse(data) else { return Ok(()) };
    if a.rows.checked_mul(a.cols) != Some(a.data.len()) {
        return Err("array data does not match its shape".into());
    }
    if a.data.len() * 4 > data.len() {
        return Err("array larger than its file".into());
    }
    let back = npy::parse(&npy::to_bytes(&a)).map_err(|e| format!("written npy does not re-read: {e}"))?;
    let same = back.rows == a.rows
        && back.cols == a.cols
        && back.data.iter().zip(&a.data).all(|(x, y)| x.to_bits() == y.to_bits());
    if !same {
        return Err("npy round trip differs".into());
    }
    Ok(())
}

/// The openSMILE CSV reader: parsed tables are rectangular with increasing
/// times, and aligning every column onto a pose clock stays in bounds.
pub fn csv(data: &[u8]) -> Result<(), String> {
    let Ok(t) = opensmile::parse_csv(data) else { return Ok(()) };
    if t.values.len() != t.rows() * t.columns.len() {
        return Err("table is not rectangular".into());
    }
    if t.times.windows(2).any(|w| w[1] <= w[0]) {
        return Err("times do not increase".into());
    }
    let cols: Vec<usize> = (0..t.columns.len()).collect();
    let last = t.times.last().copied().unwrap_or(0.0);
    let frames = ((last * 90.0) as usize).min(2000);
    if let Ok(v) = t.align(&cols, 90.0, frames, 1e9)
        && v.len() != frames * cols.len()
    {
        return Err("aligned features have the wrong length".into());
    }
    Ok(())
}

/// The manifest reader: parsed takes have safe, distinct names.
pub fn manifest(data: &[u8]) -> Result<(), String> {
    let Ok(takes) = manifest::parse_manifest(data, Path::new("/base")) else { return Ok(()) };
    for (i, t) in takes.iter().enumerate() {
        if !manifest::valid_take_name(&t.name) || takes[..i].iter().any(|o| o.name == t.name) {
            return Err(format!("take name '{}' accepted", t.name));
        }
    }
    Ok(())
}

/// The WAV header reader and decoder agree: a decoded file has as many
/// samples as the header's frames, all finite.
pub fn wav_header(data: &[u8]) -> Result<(), String> {
    let Ok(info) = wav::parse_header_bytes(data) else { return Ok(()) };
    if info.data_offset > data.len() as u64 {
        return Err("data offset past the end".into());
    }
    match wav::decode_mono(data) {
        Ok(w) => {
            if w.samples.len() as u64 != info.frames {
                return Err("decoded length differs from the header".into());
            }
            if w.samples.iter().any(|s| !s.is_finite()) {
                return Err("non-finite decoded sample".into());
            }
        }
        Err(e) => {
            // Only float data may be rejected after a good header (NaN samples).
            if info.format != wav::SampleFormat::Float {
                return Err(format!("integer data rejected after a good header: {e}"));
            }
        }
    }
    Ok(())
}
