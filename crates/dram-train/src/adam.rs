//! Adam (Kingma and Ba 2015) over one flat buffer, with global-norm gradient
//! clipping and optional decoupled weight decay (AdamW, Loshchilov and
//! Hutter 2019). The moments live in flat buffers of the parameters' layout.

/// Adam's hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// `beta1` (0.9).
    pub beta1: f64,
    /// `beta2` (0.999).
    pub beta2: f64,
    /// `eps` (1e-8).
    pub eps: f64,
    /// Decoupled weight decay per unit learning rate (0: plain Adam): each
    /// step first shrinks every parameter by `lr * weight_decay` of itself,
    /// as PyTorch's `AdamW`.
    pub weight_decay: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 }
    }
}

/// Adam's state: first and second moments and the step count.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Hyper-parameters.
    pub config: AdamConfig,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

impl Adam {
    /// Zero moments for `n` parameters.
    pub fn new(n: usize, config: AdamConfig) -> Adam {
        Adam { config, m: vec![0.0; n], v: vec![0.0; n], t: 0 }
    }

    /// One update of `params` with gradient `grad` and learning rate `lr`.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32], lr: f64) {
        self.t += 1;
        let AdamConfig { beta1, beta2, eps, weight_decay } = self.config;
        // `1 - lr * wd`; skipped without decay, so plain Adam keeps its bits.
        let keep = (1.0 - lr * weight_decay) as f32;
        let c1 = 1.0 - beta1.powi(self.t.min(i32::MAX as u64) as i32);
        let c2 = 1.0 - beta2.powi(self.t.min(i32::MAX as u64) as i32);
        let step = (lr / c1) as f32;
        let (b1, b2) = (beta1 as f32, beta2 as f32);
        let c2s = c2.sqrt() as f32;
        let eps = eps as f32;
        for i in 0..params.len() {
            let g = grad[i];
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * g;
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * g * g;
            if weight_decay > 0.0 {
                params[i] *= keep;
            }
            params[i] -= step * self.m[i] / (self.v[i].sqrt() / c2s + eps);
        }
    }
}

/// The global L2 norm of `g` (accumulated in f64, in index order).
pub fn global_norm(g: &[f32]) -> f64 {
    g.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>().sqrt()
}

/// Scales `g` so its global norm is at most `max_norm`; returns the norm before.
pub fn clip_global_norm(g: &mut [f32], max_norm: f64) -> f64 {
    let n = global_norm(g);
    if n > max_norm && n.is_finite() && max_norm > 0.0 {
        let s = (max_norm / n) as f32;
        g.iter_mut().for_each(|v| *v *= s);
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_each_parameter_by_lr_against_the_gradient_sign() {
        // With bias correction, step 1 is lr * g / (|g| + eps') = lr * sign(g).
        let mut a = Adam::new(3, AdamConfig::default());
        let mut p = vec![1.0f32, 1.0, 1.0];
        a.step(&mut p, &[0.5, -2.0, 0.0], 0.1);
        assert!((p[0] - 0.9).abs() < 1e-6 && (p[1] - 1.1).abs() < 1e-6 && p[2] == 1.0, "{p:?}");
        assert_eq!(a.t, 1);
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut a = Adam::new(2, AdamConfig::default());
        let mut p = vec![3.0f32, -2.0];
        for _ in 0..2000 {
            let g = vec![2.0 * p[0], 8.0 * p[1]];
            a.step(&mut p, &g, 0.05);
        }
        assert!(p[0].abs() < 1e-2 && p[1].abs() < 1e-2, "{p:?}");
    }

    #[test]
    fn weight_decay_shrinks_by_lr_times_decay_before_the_adam_step() {
        // By hand: step 1 of AdamW is p (1 - lr wd) - lr sign(g).
        let cfg = AdamConfig { weight_decay: 0.5, ..AdamConfig::default() };
        let mut a = Adam::new(3, cfg);
        let mut p = vec![2.0f32, -4.0, 1.0];
        a.step(&mut p, &[1.0, 0.0, -3.0], 0.1);
        let want = [2.0 * 0.95 - 0.1, -4.0 * 0.95, 0.95 + 0.1];
        for (got, w) in p.iter().zip(want) {
            assert!((got - w).abs() < 1e-6, "{p:?} against {want:?}");
        }
        // With a zero gradient it only decays: (1 - lr wd)^n.
        let mut a = Adam::new(1, cfg);
        let mut q = vec![1.0f32];
        for _ in 0..10 {
            a.step(&mut q, &[0.0], 0.1);
        }
        assert!((q[0] - 0.95f32.powi(10)).abs() < 1e-6, "{q:?}");
    }

    #[test]
    fn clipping_bounds_the_norm_and_keeps_direction() {
        let mut g = vec![3.0f32, 4.0];
        assert_eq!(clip_global_norm(&mut g, 1.0), 5.0);
        assert!((g[0] - 0.6).abs() < 1e-6 && (g[1] - 0.8).abs() < 1e-6);
        let mut small = vec![0.3f32, 0.4];
        clip_global_norm(&mut small, 1.0);
        assert_eq!(small, vec![0.3, 0.4]);
    }
}
