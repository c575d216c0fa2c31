//! Low-level-descriptor CSV files, in three forms:
//!
//! - SMILExtract (`-lldcsvoutput`): `;`-separated, header
//!   `name;frameTime;<feature>;...`, rows `'unknown';0.010000;...`, where
//!   `frameTime` is the start of the frame in seconds;
//! - Python `opensmile` (`DataFrame.to_csv`): `,`-separated, header
//!   `file,start,end,<feature>,...`, where `start` and `end` are seconds or
//!   pandas time deltas (`0 days 00:00:00.010000`);
//! - dram's own (`dram features --csv`, written by [`dram_audio::csv`]):
//!   `,`-separated, header `time,Loudness,alphaRatio,...` (the
//!   [`dram_audio::LLD_NAMES`]), where `time` is row `t`'s timestamp
//!   `t / fps` in seconds.
//!
//! Each row's time is its frame start (`frameTime`, `start` or `time`). For
//! dram's form that is what `time` is: dram-audio stamps its analysis frame
//! `k` (10 ms hop) with the start of its window, `k / 100` s (the window's
//! centre is 10 ms later), and its row `t` at `fps` is read at `t / fps` on
//! that clock, as openSMILE stamps `frameTime`; so the three forms are read
//! alike, none is shifted. Rows must be strictly increasing in time and
//! every value a finite 32-bit float.
//!
//! Column names are the file's. A table of dram's form also answers to the
//! eGeMAPS name of each of dram-audio's LLDs ([`EGEMAPS_LLD_COLUMNS`]:
//! `Loudness_sma3` finds `Loudness`, `F0semitoneFrom27.5Hz_sma3nz` finds
//! `F0semitoneFrom27.5Hz`), so [`OpenSmileCsv::egemaps_lld`] reads it: the
//! two lists name the same 25 descriptors in the same order, dram's without
//! openSMILE's `_sma3` / `_sma3nz` suffixes.
//!
//! Alignment onto the pose clock (see [`LldTable::align`]): pose frame `t`
//! covers `[t / fps, (t + 1) / fps)`; its value is the mean of the rows whose
//! time falls in that interval, or, when none does, the last row before it
//! (zero-order hold; the first row for frames before the first row). The
//! table must reach the end of the session: its last row time plus one hop
//! must be no earlier than `T / fps - tolerance`. A dram CSV written at the
//! pose clock's own fps therefore reads back bit for bit: its times are
//! printed so that they parse back to the very `t / fps` of pose frame `t`,
//! whose interval holds that one row, and its values parse back to the very
//! `f32`s written.
//!
//! [`OpenSmileCsv::egemaps_lld`]: crate::featurize::OpenSmileCsv::egemaps_lld

use std::path::Path;

use crate::error::{DataError, FileKind};
use crate::featurize::EGEMAPS_LLD_COLUMNS;

/// The three CSV forms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CsvForm {
    /// `name;frameTime;...`
    SmilExtract,
    /// `file,start,end,...`
    Python,
    /// `time,Loudness,...` (`dram features --csv`)
    Dram,
}

impl CsvForm {
    /// The name of the column holding each row's time.
    pub fn time_column(self) -> &'static str {
        match self {
            CsvForm::SmilExtract => "frameTime",
            CsvForm::Python => "start",
            CsvForm::Dram => "time",
        }
    }
}

/// dram-audio's name of the LLD that openSMILE calls `egemaps` (an entry of
/// [`EGEMAPS_LLD_COLUMNS`]), if it is one.
fn dram_lld_name(egemaps: &str) -> Option<&'static str> {
    let i = EGEMAPS_LLD_COLUMNS.iter().position(|c| *c == egemaps)?;
    dram_audio::LLD_NAMES.get(i).copied()
}

/// A parsed LLD table.
#[derive(Debug, Clone, PartialEq)]
pub struct LldTable {
    /// Which form the file had.
    pub form: CsvForm,
    /// Feature column names (without the leading name/time columns).
    pub columns: Vec<String>,
    /// Row start times, seconds.
    pub times: Vec<f64>,
    /// `rows x columns` values, row-major.
    pub values: Vec<f32>,
}

fn err(line: usize, msg: impl Into<String>) -> DataError {
    DataError::format(FileKind::Csv, Some(line), msg)
}

/// Splits a CSV line on `sep`, honouring double quotes (`""` inside quotes is
/// a quote) and stripping single quotes around a whole field.
fn split_fields(line: &str, sep: char, lno: usize) -> Result<Vec<String>, DataError> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut in_quotes = false;
    while let Some(c) = chars.next() {
        if in_quotes {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    cur.push('"');
                    chars.next();
                } else {
                    in_quotes = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == '"' && cur.is_empty() {
            in_quotes = true;
        } else if c == sep {
            out.push(std::mem::take(&mut cur));
        } else {
            cur.push(c);
        }
    }
    if in_quotes {
        return Err(err(lno, "unterminated quoted field"));
    }
    out.push(cur);
    Ok(out
        .into_iter()
        .map(|f| {
            let t = f.trim();
            let t = t.strip_prefix('\'').and_then(|s| s.strip_suffix('\'')).unwrap_or(t);
            t.to_string()
        })
        .collect())
}

/// Seconds from `1.25`, `00:00:01.25` or `0 days 00:00:01.250000`.
fn parse_time(s: &str) -> Option<f64> {
    if let Ok(v) = s.parse::<f64>() {
        return v.is_finite().then_some(v);
    }
    let (days, rest) = match s.split_once(" day") {
        Some((d, r)) => {
            let d: f64 = d.trim().parse().ok()?;
            let r = r.strip_prefix('s').unwrap_or(r).trim();
            (d, r)
        }
        None => (0.0, s.trim()),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    if parts.len() != 3 {
        return None;
    }
    let h: f64 = parts[0].parse().ok()?;
    let m: f64 = parts[1].parse().ok()?;
    let sec: f64 = parts[2].parse().ok()?;
    let v = days * 86400.0 + h * 3600.0 + m * 60.0 + sec;
    v.is_finite().then_some(v)
}

/// Parses an LLD CSV file's bytes.
pub fn parse_csv(bytes: &[u8]) -> Result<LldTable, DataError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let text = std::str::from_utf8(bytes).map_err(|_| err(1, "not UTF-8 text"))?;
    let mut lines =
        text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l)).enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (hl, header) = lines.next().ok_or_else(|| err(1, "empty file"))?;
    let hl = hl + 1;
    // `skip` leading columns, the time in column `tcol`.
    let (form, sep, skip, tcol) = if header.starts_with("name;frameTime") {
        (CsvForm::SmilExtract, ';', 2, 1)
    } else if header.starts_with("file,start,end") {
        (CsvForm::Python, ',', 3, 1)
    } else if header.starts_with("time,") {
        (CsvForm::Dram, ',', 1, 0)
    } else {
        return Err(err(
            hl,
            "unrecognised header: expected 'name;frameTime;...' (SMILExtract), 'file,start,end,...' (Python opensmile) or 'time,...' (dram features --csv)",
        ));
    };
    let tname = form.time_column();
    let head = split_fields(header, sep, hl)?;
    if head.len() <= skip {
        return Err(err(hl, "the header names no feature columns"));
    }
    let columns: Vec<String> = head[skip..].to_vec();
    for (i, c) in columns.iter().enumerate() {
        if c.is_empty() {
            return Err(err(hl, format!("feature column {} has no name", i + 1)));
        }
        if columns[..i].contains(c) {
            return Err(err(hl, format!("column '{c}' appears twice")));
        }
    }
    let ncol = columns.len();
    let mut times = Vec::new();
    let mut values = Vec::new();
    let mut first_file: Option<String> = None;
    for (li, line) in lines {
        let lno = li + 1;
        let f = split_fields(line, sep, lno)?;
        if f.len() != skip + ncol {
            return Err(err(lno, format!("{} fields, the header has {}", f.len(), skip + ncol)));
        }
        if form == CsvForm::Python {
            match &first_file {
                None => first_file = Some(f[0].clone()),
                Some(ff) if *ff != f[0] => {
                    return Err(err(lno, format!("rows of a second file '{}' (one file per CSV)", f[0])));
                }
                _ => {}
            }
        }
        let t = parse_time(&f[tcol])
            .ok_or_else(|| err(lno, format!("column '{tname}': bad time '{}' (expected seconds)", f[tcol])))?;
        if t < 0.0 {
            return Err(err(lno, format!("column '{tname}': negative time {t}")));
        }
        if let Some(&prev) = times.last()
            && t <= prev
        {
            return Err(err(lno, format!("column '{tname}': time {t} does not increase (previous row {prev})")));
        }
        if form == CsvForm::Python {
            let e = parse_time(&f[2]).ok_or_else(|| err(lno, format!("bad end time '{}'", f[2])))?;
            if e < t {
                return Err(err(lno, format!("end {e} before start {t}")));
            }
        }
        times.push(t);
        for (k, v) in f[skip..].iter().enumerate() {
            // Parsed as `f32` directly: correctly rounded (no double rounding
            // through `f64`), and a value beyond the `f32` range is infinite
            // here, so the finiteness check sees it.
            let x: f32 =
                v.parse().map_err(|_| err(lno, format!("column '{}': expected a number, found '{v}'", columns[k])))?;
            if !x.is_finite() {
                return Err(err(lno, format!("column '{}': value '{v}' is not finite as a 32-bit float", columns[k])));
            }
            values.push(x);
        }
    }
    if times.is_empty() {
        return Err(err(hl, "no data rows"));
    }
    Ok(LldTable { form, columns, times, values })
}

/// Reads an LLD CSV file.
pub fn read_csv(path: &Path) -> Result<LldTable, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_csv(&bytes).map_err(|e| e.at(path))
}

impl LldTable {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.times.len()
    }

    /// The index of a column by name; in a table of dram's form also by the
    /// eGeMAPS name of one of dram-audio's LLDs (`Loudness_sma3` for
    /// `Loudness`, see the module documentation).
    pub fn column(&self, name: &str) -> Option<usize> {
        let own = |n: &str| self.columns.iter().position(|c| c == n);
        own(name).or_else(|| match self.form {
            CsvForm::Dram => own(dram_lld_name(name)?),
            CsvForm::SmilExtract | CsvForm::Python => None,
        })
    }

    /// [`LldTable::column`], or an error naming the column and the columns
    /// the table has.
    pub fn require_column(&self, name: &str) -> Result<usize, DataError> {
        self.column(name).ok_or_else(|| {
            let alias = match (self.form, dram_lld_name(name)) {
                (CsvForm::Dram, Some(d)) => format!(" or '{d}' (its name in dram features' CSV)"),
                _ => String::new(),
            };
            DataError::invalid(format!("no column '{name}'{alias} (has {})", self.columns.join(", ")))
        })
    }

    /// The median time step between rows (0.01 s when there is one row).
    pub fn hop(&self) -> f64 {
        if self.times.len() < 2 {
            return 0.01;
        }
        let mut d: Vec<f64> = self.times.windows(2).map(|w| w[1] - w[0]).collect();
        d.sort_by(|a, b| a.total_cmp(b));
        d[d.len() / 2]
    }

    /// The selected columns aligned onto `frames` pose frames at `fps` (see
    /// the module documentation), as `[frames, columns.len()]`.
    pub fn align(&self, columns: &[usize], fps: f64, frames: usize, tolerance: f64) -> Result<Vec<f32>, DataError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(DataError::config(format!("fps {fps} must be a positive number")));
        }
        let ncol = self.columns.len();
        let n = self.times.len();
        if n == 0 || self.values.len() != n * ncol {
            return Err(DataError::invalid(format!(
                "table of {n} rows and {ncol} columns holds {} values",
                self.values.len()
            )));
        }
        if let Some(&c) = columns.iter().find(|&&c| c >= ncol) {
            return Err(DataError::config(format!("column index {c} out of {ncol}")));
        }
        let duration = frames as f64 / fps;
        let covered = self.times.last().copied().unwrap_or(0.0) + self.hop();
        if covered < duration - tolerance {
            return Err(DataError::invalid(format!(
                "the table covers {covered:.3} s but the session lasts {duration:.3} s"
            )));
        }
        let mut out = Vec::with_capacity(frames * columns.len());
        let mut i = 0usize; // first row with time >= frame start
        for t in 0..frames {
            let (a, b) = (t as f64 / fps, (t + 1) as f64 / fps);
            while i < n && self.times[i] < a {
                i += 1;
            }
            let mut j = i;
            while j < n && self.times[j] < b {
                j += 1;
            }
            if j > i {
                let k = (j - i) as f64;
                for &c in columns {
                    let s: f64 = (i..j).map(|r| self.values[r * ncol + c] as f64).sum();
                    out.push((s / k) as f32);
                }
            } else {
                let r = i.saturating_sub(1).min(n - 1);
                for &c in columns {
                    out.push(self.values[r * ncol + c]);
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMILE: &str = "name;frameTime;Loudness_sma3;F0semitoneFrom27.5Hz_sma3nz\n\
'unknown';0.000000;0.1;0\n'unknown';0.010000;0.2;30.5\n'unknown';0.020000;0.3;31\n'unknown';0.030000;0.4;0\n";

    const PYTHON: &str = "file,start,end,Loudness_sma3,F0semitoneFrom27.5Hz_sma3nz\r\n\
\"a, b.wav\",0 days 00:00:00,0 days 00:00:00.020000,0.1,0\r\n\
\"a, b.wav\",0 days 00:00:00.010000,0 days 00:00:00.030000,0.2,30.5\r\n\
\"a, b.wav\",0 days 00:00:00.020000,0 days 00:00:00.040000,0.3,31\r\n\
\"a, b.wav\",0 days 00:00:00.030000,0 days 00:00:00.050000,0.4,0\r\n";

    #[test]
    fn both_forms_parse_to_the_same_table() {
        let a = parse_csv(SMILE.as_bytes()).unwrap();
        let b = parse_csv(PYTHON.as_bytes()).unwrap();
        assert_eq!(a.form, CsvForm::SmilExtract);
        assert_eq!(b.form, CsvForm::Python);
        assert_eq!(a.columns, b.columns);
        assert_eq!(a.values, b.values);
        for (x, y) in a.times.iter().zip(&b.times) {
            assert!((x - y).abs() < 1e-12);
        }
        assert!((a.hop() - 0.01).abs() < 1e-9);
    }

    #[test]
    fn alignment_averages_and_holds() {
        let t = parse_csv(SMILE.as_bytes()).unwrap();
        // 50 fps: frame 0 covers [0, 0.02) -> rows 0, 1; frame 1 [0.02, 0.04) -> rows 2, 3.
        let v = t.align(&[0], 50.0, 2, 0.0).unwrap();
        assert!((v[0] - 0.15).abs() < 1e-6 && (v[1] - 0.35).abs() < 1e-6, "{v:?}");
        // 200 fps: frame 1 covers [0.005, 0.01): no row starts there -> hold row 0.
        let v = t.align(&[1, 0], 200.0, 4, 0.0).unwrap();
        assert_eq!(v, vec![0.0, 0.1, 0.0, 0.1, 30.5, 0.2, 30.5, 0.2]);
        // The table covers 0.04 s: 5 frames at 100 fps are fine, 10 are not.
        assert!(t.align(&[0], 100.0, 4, 0.0).is_ok());
        let e = t.align(&[0], 100.0, 10, 0.02).unwrap_err().to_string();
        assert!(e.contains("covers"), "{e}");
    }

    #[test]
    fn inconsistent_tables_are_errors_not_panics() {
        let mut t = parse_csv(SMILE.as_bytes()).unwrap();
        t.values.pop();
        assert!(t.align(&[0], 100.0, 2, 0.0).is_err());
        t.values.clear();
        t.times.clear();
        assert!(t.align(&[0], 100.0, 2, 0.0).is_err());
    }

    #[test]
    fn time_formats() {
        assert_eq!(parse_time("1.5"), Some(1.5));
        assert_eq!(parse_time("00:01:02.5"), Some(62.5));
        assert_eq!(parse_time("1 days 00:00:01"), Some(86401.0));
        assert_eq!(parse_time("0 day 00:00:00.010000"), Some(0.01));
        assert_eq!(parse_time("nope"), None);
        assert_eq!(parse_time("inf"), None);
    }

    #[test]
    fn errors_name_lines() {
        let bad = SMILE.replace("0.2;30.5", "0.2;nan");
        let e = parse_csv(bad.as_bytes()).unwrap_err();
        assert_eq!(e.line(), Some(3));
        assert!(e.to_string().contains("F0semitone"), "{e}");
        let bad = SMILE.replace("0.2;30.5", "0.2");
        assert_eq!(parse_csv(bad.as_bytes()).unwrap_err().line(), Some(3));
        let bad = SMILE.replace("0.020000", "0.005000");
        assert!(parse_csv(bad.as_bytes()).unwrap_err().to_string().contains("does not increase"));
        assert!(parse_csv(b"a;b;c\n1;2;3\n").unwrap_err().to_string().contains("unrecognised header"));
        assert!(parse_csv(b"name;frameTime;x\n").unwrap_err().to_string().contains("no data rows"));
        let two = PYTHON.replacen("\"a, b.wav\",0 days 00:00:00.030000", "other.wav,0 days 00:00:00.030000", 1);
        assert_eq!(parse_csv(two.as_bytes()).unwrap_err().line(), Some(5));
        // Finite as f64 but not as f32: an error, not an infinite feature.
        let bad = SMILE.replace("0.2;30.5", "0.2;1e39");
        let e = parse_csv(bad.as_bytes()).unwrap_err();
        assert_eq!(e.line(), Some(3));
        assert!(e.to_string().contains("F0semitone") && e.to_string().contains("not finite"), "{e}");
        let q = "file,start,end,x\n\"open,0,1,2\n";
        assert!(parse_csv(q.as_bytes()).unwrap_err().to_string().contains("unterminated"));
    }

    const DRAM: &str = "time,Loudness,F0semitoneFrom27.5Hz\n0,0.1,0\n0.01,0.2,30.5\n0.02,0.3,31\n0.03,0.4,0\n";

    /// dram's form reads to the same table as the openSMILE forms, and its
    /// LLDs answer to their eGeMAPS names (only in dram's form).
    #[test]
    fn dram_form_answers_to_egemaps_names() {
        let a = parse_csv(SMILE.as_bytes()).unwrap();
        let d = parse_csv(DRAM.as_bytes()).unwrap();
        assert_eq!(d.form, CsvForm::Dram);
        assert_eq!(d.columns, ["Loudness", "F0semitoneFrom27.5Hz"]);
        assert_eq!((d.times.clone(), d.values.clone()), (a.times.clone(), a.values.clone()));
        assert_eq!(d.column("F0semitoneFrom27.5Hz_sma3nz"), Some(1));
        assert_eq!(d.column("Loudness_sma3"), Some(0));
        assert_eq!(d.column("Loudness"), Some(0));
        assert_eq!(d.column("alphaRatio_sma3"), None);
        assert_eq!(a.column("Loudness"), None);
        // The two name lists pair up: dram's name plus openSMILE's suffix.
        for (i, e) in EGEMAPS_LLD_COLUMNS.iter().enumerate() {
            let n = dram_audio::LLD_NAMES[i];
            assert!(*e == format!("{n}_sma3") || *e == format!("{n}_sma3nz"), "{i}: {e} vs {n}");
            assert_eq!(dram_lld_name(e), Some(n));
        }
    }

    /// 1.5 s at 16 kHz: a voiced tone (160-220 Hz glide, five harmonics,
    /// loudness swelling), a pause, then noise.
    fn voice() -> dram_audio::Wav {
        let sr = 16_000usize;
        let mut seed = 12345u32;
        let s: Vec<f32> = (0..sr * 3 / 2)
            .map(|i| {
                let t = i as f64 / sr as f64;
                if t < 0.8 {
                    // Phase of f0 = 160 + 75 t Hz.
                    let ph = 2.0 * std::f64::consts::PI * (160.0 * t + 37.5 * t * t);
                    let amp = 0.1 + 0.3 * (std::f64::consts::PI * t / 0.8).sin();
                    let v: f64 = (1..=5).map(|h| (h as f64 * ph).sin() / h as f64).sum();
                    (0.5 * amp * v) as f32
                } else if t < 1.0 {
                    0.0
                } else {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    ((seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * 0.2
                }
            })
            .collect();
        dram_audio::Wav::from_samples(sr as u32, &s)
    }

    /// `dram features --csv` output (dram-audio's extractor and CSV writer)
    /// read back through the importer's eGeMAPS reader at the same fps is
    /// the features themselves, bit for bit; frames past its end hold the
    /// last row (as `--features egemaps` pads), and at half the fps each
    /// pose frame is the mean of the two rows that start in it.
    #[test]
    fn dram_features_csv_reads_back_bit_for_bit() {
        use crate::featurize::{AudioFeaturizer, OpenSmileCsv};
        let d = tempfile::tempdir().unwrap();
        let wav = d.path().join("take_main-agent.wav");
        let reader = OpenSmileCsv::egemaps_lld();
        let w = voice();
        for fps in [30.0, 90.0, 100.0] {
            let f = dram_audio::extract(&w, fps).unwrap();
            assert!(f.frames as f64 >= 1.3 * fps, "{} frames at {fps}", f.frames);
            // Voiced frames and unvoiced ones: every column is exercised.
            let f0 = f.column(10).unwrap();
            assert!(f0.iter().any(|v| *v > 0.0) && f0.contains(&0.0), "{fps}: {f0:?}");
            f.write_csv(d.path().join("take_main-agent.csv")).unwrap();
            let v = reader.features(&wav, None, fps, f.frames).unwrap();
            assert_eq!(v.len(), f.data.len());
            let differ = v.iter().zip(&f.data).position(|(a, b)| a.to_bits() != b.to_bits());
            assert_eq!(differ, None, "{fps} fps: first difference at value {differ:?}");
            let v = reader.features(&wav, None, fps, f.frames + 3).unwrap();
            let last = &f.data[(f.frames - 1) * 25..];
            for t in f.frames..f.frames + 3 {
                assert_eq!(&v[t * 25..(t + 1) * 25], last, "frame {t}");
            }
        }
        let f = dram_audio::extract(&w, 100.0).unwrap();
        f.write_csv(d.path().join("take_main-agent.csv")).unwrap();
        let v = reader.features(&wav, None, 50.0, f.frames / 2).unwrap();
        for t in 0..f.frames / 2 {
            for c in 0..25 {
                let (x, y) = (f.data[2 * t * 25 + c] as f64, f.data[(2 * t + 1) * 25 + c] as f64);
                assert_eq!(v[t * 25 + c], ((x + y) / 2.0) as f32, "frame {t} column {c}");
            }
        }
    }

    /// A dram CSV without a column the importer needs, or whose times do
    /// not increase, is an error naming the file, the line and the column.
    #[test]
    fn bad_dram_csvs_name_the_file_and_column() {
        use crate::featurize::{AudioFeaturizer, OpenSmileCsv};
        let d = tempfile::tempdir().unwrap();
        let wav = d.path().join("take_interloctr.wav");
        let csv = d.path().join("take_interloctr.csv");
        let f = dram_audio::extract(&voice(), 30.0).unwrap();
        let text = dram_audio::csv::to_csv_string(&f);
        // Without alphaRatio (the third field of every line).
        let cut: String = text
            .lines()
            .map(|l| {
                let mut v: Vec<&str> = l.split(',').collect();
                v.remove(2);
                v.join(",") + "\n"
            })
            .collect();
        std::fs::write(&csv, cut).unwrap();
        let e = OpenSmileCsv::egemaps_lld().features(&wav, None, 30.0, f.frames).unwrap_err().to_string();
        assert!(
            e.contains(&csv.display().to_string())
                && e.contains("no column 'alphaRatio_sma3' or 'alphaRatio'")
                && e.contains("has Loudness, hammarbergIndex,"),
            "{e}"
        );
        // Rows 2 and 3 (lines 4 and 5, at 2/30 and 3/30 s) swapped.
        let mut lines: Vec<&str> = text.lines().collect();
        lines.swap(3, 4);
        std::fs::write(&csv, lines.join("\n")).unwrap();
        let e = OpenSmileCsv::egemaps_lld().features(&wav, None, 30.0, f.frames).unwrap_err();
        assert_eq!(e.line(), Some(5));
        let e = e.to_string();
        assert!(
            e.contains(&csv.display().to_string())
                && e.contains("column 'time': time 0.06666666666666667 does not increase (previous row 0.1)"),
            "{e}"
        );
    }
}
