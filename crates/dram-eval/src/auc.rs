//! The exact area under the ROC curve, by the Mann-Whitney statistic with
//! ties.
//!
//! For `n+` positive and `n-` negative scores, rank all `n+ + n-` scores
//! ascending, tied scores sharing the mean of their ranks (mid-ranks); with
//! `R+` the sum of the positives' ranks,
//! `AUC = (R+ - n+ (n+ + 1) / 2) / (n+ n-)`. This equals the probability
//! that a random positive scores above a random negative, ties counting
//! one half, i.e. the trapezoidal area under the empirical ROC curve.

use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// An AUC with its sample sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Auc {
    /// Number of positives.
    pub positives: usize,
    /// Number of negatives.
    pub negatives: usize,
    /// The AUC; `None` when either class is empty.
    pub auc: Option<f64>,
}

/// The AUC of scores labelled positive (`true`) or negative.
pub fn roc_auc(scores: &[f64], labels: &[bool]) -> Result<Auc, EvalError> {
    if scores.len() != labels.len() {
        return Err(EvalError::Mismatch(format!("ROC AUC: {} scores but {} labels", scores.len(), labels.len())));
    }
    if let Some(i) = scores.iter().position(|s| s.is_nan()) {
        return Err(EvalError::Mismatch(format!("ROC AUC: score {i} is NaN")));
    }
    let positives = labels.iter().filter(|&&l| l).count();
    let negatives = labels.len() - positives;
    if positives == 0 || negatives == 0 {
        return Ok(Auc { positives, negatives, auc: None });
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&i, &j| scores[i].total_cmp(&scores[j]));
    let mut rank_sum_pos = 0.0f64;
    let mut i = 0;
    while i < order.len() {
        let mut j = i + 1;
        while j < order.len() && scores[order[j]] == scores[order[i]] {
            j += 1;
        }
        // Ranks i+1..=j share the mid-rank (i + 1 + j) / 2.
        let mid = (i + 1 + j) as f64 / 2.0;
        let pos_in_tie = order[i..j].iter().filter(|&&k| labels[k]).count();
        rank_sum_pos += mid * pos_in_tie as f64;
        i = j;
    }
    let (np, nn) = (positives as f64, negatives as f64);
    let u = rank_sum_pos - np * (np + 1.0) / 2.0;
    Ok(Auc { positives, negatives, auc: Some(u / (np * nn)) })
}

/// The AUC of separate positive and negative scores.
pub fn roc_auc_split(positives: &[f64], negatives: &[f64]) -> Result<Auc, EvalError> {
    let scores: Vec<f64> = positives.iter().chain(negatives).copied().collect();
    let labels: Vec<bool> = (0..scores.len()).map(|i| i < positives.len()).collect();
    roc_auc(&scores, &labels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// The definition: P(pos > neg) + P(pos = neg) / 2 over all pairs.
    fn brute(pos: &[f64], neg: &[f64]) -> f64 {
        let mut s = 0.0;
        for p in pos {
            for n in neg {
                s += if p > n {
                    1.0
                } else if p == n {
                    0.5
                } else {
                    0.0
                };
            }
        }
        s / (pos.len() * neg.len()) as f64
    }

    #[test]
    fn hand_cases() {
        let a = |p: &[f64], n: &[f64]| roc_auc_split(p, n).unwrap().auc.unwrap();
        assert_eq!(a(&[1.0, 2.0, 3.0], &[0.0]), 1.0);
        assert_eq!(a(&[0.0], &[1.0, 2.0]), 0.0);
        assert_eq!(a(&[0.5, 0.5], &[0.5, 0.5, 0.5]), 0.5);
        // One positive tied with one of two negatives, above the other: (0.5 + 1) / 2.
        assert_eq!(a(&[0.5], &[0.5, 0.2]), 0.75);
        // Positives 2, 4 against negatives 1, 3: pairs won 2>1, 4>1, 4>3 = 3 of 4.
        assert_eq!(a(&[2.0, 4.0], &[1.0, 3.0]), 0.75);
        let r = roc_auc(&[1.0, 2.0], &[true, true]).unwrap();
        assert_eq!((r.positives, r.negatives, r.auc), (2, 0, None));
        assert!(roc_auc(&[1.0], &[true, false]).is_err());
        assert!(roc_auc(&[f64::NAN, 1.0], &[true, false]).unwrap_err().to_string().contains("score 0"));
    }

    #[test]
    fn equals_the_pairwise_definition_with_many_ties() {
        let mut g = SplitMix64::new(5);
        for case in 0..50 {
            let np = 1 + g.below(30);
            let nn = 1 + g.below(30);
            let levels = 1 + g.below(6); // few distinct values: many ties
            let draw = |g: &mut SplitMix64| g.below(levels) as f64 * 0.25;
            let pos: Vec<f64> = (0..np).map(|_| draw(&mut g) + 0.25).collect();
            let neg: Vec<f64> = (0..nn).map(|_| draw(&mut g)).collect();
            let got = roc_auc_split(&pos, &neg).unwrap().auc.unwrap();
            assert!((got - brute(&pos, &neg)).abs() < 1e-12, "case {case}");
        }
    }
}
