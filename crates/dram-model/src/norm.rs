//! Per-dimension normalisation of the four streams (MODEL.md): every stream is
//! mapped to `(v - mean) / std` before it enters a network, with the
//! statistics of the training sessions; a dimension whose training std is
//! below `1e-6` stores `std = 1`. Outputs are mapped back with the avatar-pose
//! statistics. The statistics are part of the model file.

use crate::error::ModelError;
use dram_kernels::Kernels;

/// The floor below which a training std is replaced by 1.
pub const STD_FLOOR: f64 = 1e-6;

/// The least std of a quaternion component used for normalisation
/// (about 1 degree of rotation); see [`StatsAccumulator::finish_with_floor`].
pub const POSE_STD_FLOOR: f64 = 0.01;

/// Mean and standard deviation per dimension of one stream: as many of one
/// as of the other (the constructors see to it, so no method indexes past
/// either). A model checks the values (finite, `std > 0`) and the
/// dimension when it takes them ([`Normalization::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    mean: Vec<f32>,
    std: Vec<f32>,
}

impl Stats {
    /// Mean 0, std 1: normalisation is the identity.
    pub fn identity(dim: usize) -> Stats {
        Stats { mean: vec![0.0; dim], std: vec![1.0; dim] }
    }

    /// Per-dimension `mean` and `std` `[dim]` each; of other lengths, an
    /// error naming both.
    pub fn new(mean: Vec<f32>, std: Vec<f32>) -> Result<Stats, ModelError> {
        if mean.len() != std.len() {
            return Err(ModelError::Incompatible(format!(
                "normalisation statistics: mean has {} values and std {}; they must have one per dimension each",
                mean.len(),
                std.len()
            )));
        }
        Ok(Stats { mean, std })
    }

    /// Per-dimension mean `[dim]`.
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }

    /// Per-dimension standard deviation `[dim]` (from
    /// [`StatsAccumulator::finish`]: never below [`STD_FLOOR`]).
    pub fn std(&self) -> &[f32] {
        &self.std
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `out = (raw - mean) / std`, frame by frame over `[frames, dim]`.
    pub fn normalize(&self, raw: &[f32], out: &mut [f32]) {
        let d = self.dim();
        if d == 0 {
            return;
        }
        for (o, r) in out.chunks_exact_mut(d).zip(raw.chunks_exact(d)) {
            for i in 0..d {
                o[i] = (r[i] - self.mean[i]) / self.std[i];
            }
        }
    }

    /// `v = (v - mean) / std` in place, frame by frame over `[frames, dim]`.
    pub fn normalize_in_place(&self, v: &mut [f32]) {
        let d = self.dim();
        if d == 0 {
            return;
        }
        for row in v.chunks_exact_mut(d) {
            for i in 0..d {
                row[i] = (row[i] - self.mean[i]) / self.std[i];
            }
        }
    }

    /// Normalises the dimensions `offset..offset + raw.len()` of one frame
    /// (`offset + raw.len() <= dim`, `out` as long as `raw`).
    pub(crate) fn normalize_dims(&self, raw: &[f32], offset: usize, out: &mut [f32]) {
        for (i, (o, r)) in out.iter_mut().zip(raw).enumerate() {
            *o = (r - self.mean[offset + i]) / self.std[offset + i];
        }
    }

    /// `out = v * std + mean`, frame by frame (one rounding).
    pub fn denormalize(&self, v: &[f32], out: &mut [f32]) {
        let d = self.dim();
        if d == 0 {
            return;
        }
        for (o, r) in out.chunks_exact_mut(d).zip(v.chunks_exact(d)) {
            for i in 0..d {
                o[i] = r[i].mul_add(self.std[i], self.mean[i]);
            }
        }
    }

    /// [`Stats::denormalize`] of one frame (`v`, `out` of [`Stats::dim`]
    /// values) on `k`'s vectors: the same values, without a math-library
    /// call per value.
    pub(crate) fn denormalize_frame(&self, k: &Kernels, v: &[f32], out: &mut [f32]) {
        out.copy_from_slice(&self.std);
        if k.mul_add(out, v, &self.mean).is_err() {
            self.denormalize(v, out);
        }
    }

    /// Checks dimension, finiteness, and `std > 0`; the error names `what`.
    pub(crate) fn validate(&self, what: &str, dim: usize) -> Result<(), String> {
        if self.mean.len() != dim || self.std.len() != dim {
            return Err(format!("{what}: mean/std have {}/{} values, expected {dim}", self.mean.len(), self.std.len()));
        }
        if let Some(i) = self.mean.iter().position(|v| !v.is_finite()) {
            return Err(format!("{what}.mean[{i}] is not finite"));
        }
        if let Some(i) = self.std.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(format!("{what}.std[{i}] = {} is not a positive finite number", self.std[i]));
        }
        Ok(())
    }
}

/// Accumulates mean and variance per dimension in f64 (Chan et al.'s
/// parallel form, so per-session accumulators can be merged in a fixed order).
#[derive(Debug, Clone)]
pub struct StatsAccumulator {
    n: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl StatsAccumulator {
    /// An empty accumulator of dimension `dim`.
    pub fn new(dim: usize) -> StatsAccumulator {
        StatsAccumulator { n: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim] }
    }

    /// Adds frames `[frames, dim]`.
    pub fn add(&mut self, data: &[f32]) {
        let d = self.mean.len();
        if d == 0 {
            return;
        }
        for row in data.chunks_exact(d) {
            self.n += 1.0;
            for i in 0..d {
                let x = row[i] as f64;
                let delta = x - self.mean[i];
                self.mean[i] += delta / self.n;
                self.m2[i] += delta * (x - self.mean[i]);
            }
        }
    }

    /// Merges another accumulator of the same dimension (order matters only
    /// in the last bits); of another, an error naming both (and `self` is
    /// unchanged).
    pub fn merge(&mut self, other: &StatsAccumulator) -> Result<(), ModelError> {
        if other.mean.len() != self.mean.len() {
            return Err(ModelError::Incompatible(format!(
                "statistics of dimension {} cannot be merged into statistics of dimension {}",
                other.mean.len(),
                self.mean.len()
            )));
        }
        if other.n == 0.0 {
            return Ok(());
        }
        let n = self.n + other.n;
        for i in 0..self.mean.len() {
            let delta = other.mean[i] - self.mean[i];
            self.mean[i] += delta * other.n / n;
            self.m2[i] += other.m2[i] + delta * delta * self.n * other.n / n;
        }
        self.n = n;
        Ok(())
    }

    /// Frames seen.
    pub fn count(&self) -> f64 {
        self.n
    }

    /// The statistics (population std; below [`STD_FLOOR`] stored as 1).
    pub fn finish(&self) -> Stats {
        self.finish_with_floor(0.0)
    }

    /// [`StatsAccumulator::finish`], with every std that is not replaced by 1
    /// raised to at least `floor`. For quaternion streams ([`POSE_STD_FLOOR`]):
    /// a component that barely moves in training (std 1e-5, say) would
    /// otherwise turn any small error of a fed-back pose into tens of
    /// standard deviations at the next input.
    pub fn finish_with_floor(&self, floor: f64) -> Stats {
        let std = self
            .m2
            .iter()
            .map(|&m2| {
                let s = if self.n > 0.0 { (m2 / self.n).sqrt() } else { 0.0 };
                if s < STD_FLOOR { 1.0 } else { s.max(floor) as f32 }
            })
            .collect();
        Stats { mean: self.mean.iter().map(|&m| m as f32).collect(), std }
    }
}

/// The statistics of the four streams.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalization {
    /// `norm.avatar_audio` `[a]`.
    pub avatar_audio: Stats,
    /// `norm.avatar_pose` `[p]`.
    pub avatar_pose: Stats,
    /// `norm.human_audio` `[a]`.
    pub human_audio: Stats,
    /// `norm.human_pose` `[p]`.
    pub human_pose: Stats,
}

impl Normalization {
    /// Identity statistics for audio dimension `a` and pose dimension `p`.
    pub fn identity(a: usize, p: usize) -> Normalization {
        Normalization {
            avatar_audio: Stats::identity(a),
            avatar_pose: Stats::identity(p),
            human_audio: Stats::identity(a),
            human_pose: Stats::identity(p),
        }
    }

    /// The four streams with their MODEL.md names, in file order.
    pub fn streams(&self) -> [(&'static str, &Stats); 4] {
        [
            ("avatar_audio", &self.avatar_audio),
            ("avatar_pose", &self.avatar_pose),
            ("human_audio", &self.human_audio),
            ("human_pose", &self.human_pose),
        ]
    }

    /// Checks dimensions and values.
    pub fn validate(&self, a: usize, p: usize) -> Result<(), ModelError> {
        let dims = [a, p, a, p];
        for ((name, s), d) in self.streams().into_iter().zip(dims) {
            s.validate(&format!("norm.{name}"), d).map_err(ModelError::Incompatible)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accumulator_matches_two_pass_and_merges() {
        let data: Vec<f32> = (0..40).map(|i| ((i * 37) % 11) as f32 * 0.5 - 1.0).collect(); // 20 frames x 2
        let mut acc = StatsAccumulator::new(2);
        acc.add(&data);
        let s = acc.finish();
        for d in 0..2 {
            let col: Vec<f64> = data.iter().skip(d).step_by(2).map(|&v| v as f64).collect();
            let m = col.iter().sum::<f64>() / 20.0;
            let v = col.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 20.0;
            assert!((s.mean[d] as f64 - m).abs() < 1e-6);
            assert!((s.std[d] as f64 - v.sqrt()).abs() < 1e-6);
        }
        let (mut a, mut b) = (StatsAccumulator::new(2), StatsAccumulator::new(2));
        a.add(&data[..14]);
        b.add(&data[14..]);
        a.merge(&b).unwrap();
        let m = a.finish();
        for d in 0..2 {
            assert!((m.mean[d] - s.mean[d]).abs() < 1e-6 && (m.std[d] - s.std[d]).abs() < 1e-6);
        }
    }

    #[test]
    fn constant_dimensions_get_unit_std_and_round_trip() {
        let mut acc = StatsAccumulator::new(2);
        acc.add(&[3.0, 1.0, 3.0, 2.0, 3.0, 3.0]);
        let s = acc.finish();
        assert_eq!(s.std[0], 1.0);
        assert_eq!(s.mean[0], 3.0);
        let raw = [3.0f32, 2.5];
        let mut n = [0.0; 2];
        s.normalize(&raw, &mut n);
        assert_eq!(n[0], 0.0);
        let mut back = [0.0; 2];
        s.denormalize(&n, &mut back);
        assert!((back[1] - 2.5).abs() < 1e-6);
        assert!(s.validate("x", 2).is_ok());
        // A barely moving component is floored; an exactly constant one still gets 1.
        let mut acc = StatsAccumulator::new(2);
        acc.add(&[0.5, 1.0, 0.50001, 1.0, 0.49999, 1.0]);
        let f = acc.finish_with_floor(POSE_STD_FLOOR);
        assert_eq!(f.std, vec![0.01, 1.0]);
        assert!(acc.finish().std[0] < 1e-4);
        assert!(Stats { mean: vec![0.0], std: vec![0.0] }.validate("x", 1).unwrap_err().contains("x.std[0]"));
    }

    /// Statistics of mismatched lengths cannot be made (a `Stats { mean:
    /// [2 values], std: [1] }` built by hand made `normalize` index past
    /// `std`), nor accumulators of two dimensions merged (it indexed past
    /// the smaller one); both are errors naming the sizes.
    #[test]
    fn mismatched_statistics_are_refused_not_indexed() {
        let e = Stats::new(vec![0.0, 1.0], vec![1.0]).unwrap_err().to_string();
        assert!(e.contains("mean has 2 values and std 1"), "{e}");
        let s = Stats::new(vec![1.0, 2.0], vec![2.0, 4.0]).unwrap();
        assert_eq!((s.mean(), s.std(), s.dim()), (&[1.0, 2.0][..], &[2.0, 4.0][..], 2));
        let mut out = [0.0; 2];
        s.normalize(&[3.0, 6.0], &mut out);
        assert_eq!(out, [1.0, 1.0]);
        let mut a = StatsAccumulator::new(3);
        a.add(&[1.0, 2.0, 3.0]);
        let mut b = StatsAccumulator::new(2);
        b.add(&[1.0, 2.0, 3.0, 4.0]);
        let before = a.finish();
        let e = a.merge(&b).unwrap_err().to_string();
        assert!(e.contains("dimension 2") && e.contains("dimension 3"), "{e}");
        assert_eq!(a.finish(), before);
        let e = b.merge(&a).unwrap_err().to_string();
        assert!(e.contains("dimension 3") && e.contains("dimension 2"), "{e}");
    }
}
