//! CSV output of an LLD matrix.
//!
//! Header `time,Loudness,alphaRatio,...` (the [`LLD_NAMES`](crate::LLD_NAMES));
//! one row per frame: its timestamp `t / fps` in seconds, then the 25 values
//! in Rust's shortest round-trip notation (so parsing the text gives back
//! the exact `f32`). Lines end in `\n`. The file is written to a temporary
//! file in the same directory and renamed into place, so a reader never
//! sees half a file.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use crate::error::AudioError;
use crate::extract::Features;

/// The CSV text of `f`.
pub fn to_csv_string(f: &Features) -> String {
    // Sized from the data written (`frames` is a public field that may
    // disagree with it).
    let mut s = String::with_capacity(64 + f.data.len().saturating_mul(12));
    s.push_str("time");
    for n in f.names {
        s.push(',');
        s.push_str(n);
    }
    s.push('\n');
    for (t, row) in f.data.chunks_exact(crate::NUM_LLD).enumerate() {
        // Writing to a String cannot fail.
        let _ = write!(s, "{}", f.time(t));
        for v in row {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    s
}

/// Writes `f` as CSV to `path`, atomically (temporary file + rename).
pub fn write_csv(path: &Path, f: &Features) -> Result<(), AudioError> {
    write_atomic(path, to_csv_string(f).as_bytes())
}

/// Writes `bytes` to `path` through a temporary file in the same directory.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), AudioError> {
    let io = |source| AudioError::Io { path: path.to_path_buf(), source };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".to_string());
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LLD_NAMES, NUM_LLD};

    #[test]
    fn header_rows_and_round_trip() {
        let mut data = vec![0.0f32; 2 * NUM_LLD];
        data[0] = 0.1;
        data[NUM_LLD + 24] = -201.5;
        data[3] = 1.0 / 3.0;
        let f = Features { data: data.clone(), frames: 2, fps: 90.0, names: LLD_NAMES };
        let s = to_csv_string(&f);
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("time,Loudness,alphaRatio,hammarbergIndex,slope0-500,"));
        assert!(lines[0].ends_with(",F3amplitudeLogRelF0"));
        let row: Vec<&str> = lines[2].split(',').collect();
        assert_eq!(row.len(), 26);
        assert_eq!(row[0].parse::<f64>().unwrap(), 1.0 / 90.0);
        assert_eq!(row[25].parse::<f32>().unwrap(), -201.5);
        let row0: Vec<f32> = lines[1].split(',').skip(1).map(|v| v.parse().unwrap()).collect();
        assert_eq!(row0, data[..NUM_LLD]);
        let dir = std::env::temp_dir().join(format!("dram-audio-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.csv");
        f.write_csv(&p).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), s);
        assert!(write_csv(&dir.join("no/such/dir/f.csv"), &f).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `frames` is a public field: one far larger than the data no longer
    /// sizes the text ("capacity overflow" panic); the rows written are the
    /// data's.
    #[test]
    fn frames_that_disagree_with_the_data_do_not_size_the_text() {
        let f = Features { data: vec![0.5; NUM_LLD], frames: usize::MAX / 4, fps: 100.0, names: LLD_NAMES };
        let s = to_csv_string(&f);
        assert_eq!(s.lines().count(), 2);
    }
}
