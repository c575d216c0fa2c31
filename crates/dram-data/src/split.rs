//! Session-level train / validation / test splits, reproducible from a seed.
//!
//! The session names are sorted, shuffled with our seeded PRNG, and cut:
//! `n_test = round(n * test_fraction)` and `n_val = round(n * val_fraction)`,
//! each raised to 1 when its fraction is positive and `n >= 3` (so a small
//! demo set still has a validation and a test session), the rest train.
//! At least one session always trains: the test count is cut first to leave
//! one for training (and, when validation asks for sessions and `n >= 3`,
//! one for validation), then the validation count to leave one for
//! training.
//! Each list is written sorted. `split.json`:
//! `{"seed": 0, "validation_fraction": 0.1, "test_fraction": 0.1, "train": [...], "validation": [...], "test": [...]}`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, FileKind};
use crate::rng::Rng;

/// How to split.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitConfig {
    /// Shuffle seed.
    pub seed: u64,
    /// Fraction of sessions for validation.
    pub validation_fraction: f64,
    /// Fraction of sessions for test.
    pub test_fraction: f64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitConfig { seed: 0, validation_fraction: 0.1, test_fraction: 0.1 }
    }
}

/// A split of session names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// The seed used.
    pub seed: u64,
    /// Requested validation fraction.
    pub validation_fraction: f64,
    /// Requested test fraction.
    pub test_fraction: f64,
    /// Training sessions.
    pub train: Vec<String>,
    /// Validation sessions.
    pub validation: Vec<String>,
    /// Test sessions.
    pub test: Vec<String>,
}

/// Splits `names` (which must be distinct).
pub fn make_split(names: &[String], cfg: &SplitConfig) -> Result<Split, DataError> {
    let ok = |f: f64| f.is_finite() && (0.0..1.0).contains(&f);
    if !ok(cfg.validation_fraction) || !ok(cfg.test_fraction) || cfg.validation_fraction + cfg.test_fraction >= 1.0 {
        return Err(DataError::config(format!(
            "split fractions {} (validation) and {} (test) must be in [0, 1) and sum below 1",
            cfg.validation_fraction, cfg.test_fraction
        )));
    }
    let mut sorted: Vec<String> = names.to_vec();
    sorted.sort();
    for w in sorted.windows(2) {
        if w[0] == w[1] {
            return Err(DataError::config(format!("session '{}' listed twice", w[0])));
        }
    }
    let n = sorted.len();
    let count = |f: f64| {
        let c = (n as f64 * f).round() as usize;
        if f > 0.0 && n >= 3 { c.max(1) } else { c }
    };
    let keep_val = usize::from(cfg.validation_fraction > 0.0 && n >= 3);
    let n_test = count(cfg.test_fraction).min(n.saturating_sub(1 + keep_val));
    let n_val = count(cfg.validation_fraction).min(n.saturating_sub(n_test + 1));
    let mut rng = Rng::stream(cfg.seed, 0x5911_7000);
    rng.shuffle(&mut sorted);
    let mut test: Vec<String> = sorted[..n_test.min(n)].to_vec();
    let mut validation: Vec<String> = sorted[n_test.min(n)..(n_test + n_val).min(n)].to_vec();
    let mut train: Vec<String> = sorted[(n_test + n_val).min(n)..].to_vec();
    test.sort();
    validation.sort();
    train.sort();
    Ok(Split {
        seed: cfg.seed,
        validation_fraction: cfg.validation_fraction,
        test_fraction: cfg.test_fraction,
        train,
        validation,
        test,
    })
}

/// Reads a `split.json`.
pub fn read_split(path: &Path) -> Result<Split, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| DataError::Format {
        kind: FileKind::Json,
        path: Some(path.to_path_buf()),
        line: Some(e.line()),
        message: e.to_string(),
    })
}

/// Writes a `split.json` atomically.
pub fn write_split(path: &Path, split: &Split) -> Result<(), DataError> {
    let text = serde_json::to_vec_pretty(split).map_err(|e| DataError::invalid_at(path, e.to_string()))?;
    crate::atomic::write_bytes(path, &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("s{i:02}")).collect()
    }

    #[test]
    fn reproducible_disjoint_and_complete() {
        let cfg = SplitConfig::default();
        let a = make_split(&names(40), &cfg).unwrap();
        let mut shuffled = names(40);
        shuffled.reverse();
        let b = make_split(&shuffled, &cfg).unwrap();
        assert_eq!(a, b, "input order must not matter");
        assert_eq!((a.train.len(), a.validation.len(), a.test.len()), (32, 4, 4));
        let mut all: Vec<String> = a.train.iter().chain(&a.validation).chain(&a.test).cloned().collect();
        all.sort();
        assert_eq!(all, names(40));
        let c = make_split(&names(40), &SplitConfig { seed: 1, ..cfg }).unwrap();
        assert_ne!(a.test, c.test);
    }

    #[test]
    fn small_sets_keep_one_of_each() {
        let s = make_split(&names(8), &SplitConfig::default()).unwrap();
        assert_eq!((s.train.len(), s.validation.len(), s.test.len()), (6, 1, 1));
        let s = make_split(&names(2), &SplitConfig::default()).unwrap();
        assert_eq!(s.train.len(), 2);
        let s = make_split(&names(1), &SplitConfig { validation_fraction: 0.0, test_fraction: 0.0, seed: 3 }).unwrap();
        assert_eq!(s.train, names(1));
    }

    #[test]
    fn large_fractions_still_leave_a_training_session() {
        // (names, validation, test) -> (train, validation, test) counts.
        for (n, v, t, want) in [
            (3, 0.05, 0.9, (1, 1, 1)),
            (3, 0.0, 0.84, (1, 0, 2)),
            (3, 0.45, 0.5, (1, 1, 1)),
            (2, 0.0, 0.75, (1, 0, 1)),
            (1, 0.0, 0.6, (1, 0, 0)),
            (10, 0.45, 0.5, (1, 4, 5)),
            (0, 0.1, 0.1, (0, 0, 0)),
        ] {
            let s = make_split(&names(n), &SplitConfig { validation_fraction: v, test_fraction: t, seed: 0 }).unwrap();
            assert_eq!((s.train.len(), s.validation.len(), s.test.len()), want, "{n} names, {v} / {t}");
        }
    }

    #[test]
    fn bad_configs_and_json() {
        assert!(make_split(&names(5), &SplitConfig { test_fraction: 0.6, validation_fraction: 0.5, seed: 0 }).is_err());
        assert!(make_split(&["a".into(), "a".into()], &SplitConfig::default()).is_err());
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("split.json");
        let s = make_split(&names(10), &SplitConfig::default()).unwrap();
        write_split(&p, &s).unwrap();
        assert_eq!(read_split(&p).unwrap(), s);
    }
}
