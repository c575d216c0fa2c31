//! Analysis windows.

/// Hamming window of length `n`: `0.54 - 0.46 cos(2 pi i / (n - 1))`.
pub(crate) fn hamming(n: usize) -> Vec<f32> {
    let d = (n.max(2) - 1) as f64;
    (0..n).map(|i| (0.54 - 0.46 * (2.0 * std::f64::consts::PI * i as f64 / d).cos()) as f32).collect()
}

/// Gaussian window of length `n` with standard deviation `sigma` times half
/// the length: `exp(-0.5 ((i - (n-1)/2) / (sigma (n-1)/2))^2)`.
pub(crate) fn gaussian(n: usize, sigma: f64) -> Vec<f32> {
    let c = (n.max(2) - 1) as f64 / 2.0;
    (0..n)
        .map(|i| {
            let t = (i as f64 - c) / (sigma * c);
            (-0.5 * t * t).exp() as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hamming_end_points_and_symmetry() {
        let w = hamming(400);
        assert!((w[0] - 0.08).abs() < 1e-6 && (w[399] - 0.08).abs() < 1e-6);
        assert!((w[199] - w[200]).abs() < 1e-6 && w[200] > 0.99);
    }

    #[test]
    fn gaussian_width() {
        let w = gaussian(961, 0.4);
        assert!((w[480] - 1.0).abs() < 1e-7);
        // At 0.4 of the half length from the centre the value is exp(-1/2).
        assert!((w[480 + 192] - (-0.5f32).exp()).abs() < 1e-6);
    }
}
