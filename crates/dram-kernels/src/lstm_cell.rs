//! The fused pointwise part of an LSTM cell (PyTorch gate order `i, f, g, o`).
//!
//! Given the gate pre-activations `a = W_ih x + b_ih + W_hh h + b_hh` (length
//! `4H`, blocks `i | f | g | o`) and the previous cell state:
//!
//! ```text
//! i = sigmoid(a_i)  f = sigmoid(a_f)  g = tanh(a_g)  o = sigmoid(a_o)
//! c = f * c_prev + i * g
//! h = o * tanh(c)
//! ```
//!
//! The activated gates overwrite `a` (that is what BPTT keeps). Accuracy is
//! that of the vector sigmoid and tanh of this crate.

use crate::error::ShapeError;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::sigmoid::sigmoid_v;
use crate::tanh::tanh_v;
use crate::{Kernels, Tier};

/// Reference of [`Kernels::lstm_cell_forward`], over `T`.
pub fn lstm_cell_forward_ref<T: Real>(gates: &mut [T], c_prev: &[T], c: &mut [T], h: &mut [T]) {
    let hs = c.len();
    for j in 0..hs {
        let i = gates[j].sigmoid();
        let f = gates[hs + j].sigmoid();
        let g = gates[2 * hs + j].tanh();
        let o = gates[3 * hs + j].sigmoid();
        gates[j] = i;
        gates[hs + j] = f;
        gates[2 * hs + j] = g;
        gates[3 * hs + j] = o;
        c[j] = f * c_prev[j] + i * g;
        h[j] = o * c[j].tanh();
    }
}

struct LstmCellOp<'a> {
    gates: &'a mut [f32],
    c_prev: &'a [f32],
    c: &'a mut [f32],
    h: &'a mut [f32],
}

/// One vector of the cell at pointers `pg` (gates, block stride `hs`), `pc_prev`, `pc`, `ph`.
///
/// # Safety
///
/// `LANES` values must be readable and writable at `pg`, `pg + hs`, `pg + 2hs`,
/// `pg + 3hs`, `pc`, `ph`, and readable at `pc_prev`.
#[inline(always)]
unsafe fn cell_vec<I: Isa>(isa: I, pg: *mut f32, hs: usize, pc_prev: *const f32, pc: *mut f32, ph: *mut f32) {
    // Safety: guaranteed by the caller.
    unsafe {
        let i = sigmoid_v(isa, isa.load(pg));
        let f = sigmoid_v(isa, isa.load(pg.add(hs)));
        let g = tanh_v(isa, isa.load(pg.add(2 * hs)));
        let o = sigmoid_v(isa, isa.load(pg.add(3 * hs)));
        isa.store(pg, i);
        isa.store(pg.add(hs), f);
        isa.store(pg.add(2 * hs), g);
        isa.store(pg.add(3 * hs), o);
        let c = isa.fma(f, isa.load(pc_prev), isa.mul(i, g));
        isa.store(pc, c);
        isa.store(ph, isa.mul(o, tanh_v(isa, c)));
    }
}

/// Two vectors of the cell, at `j` and `j + LANES` (pointers as in
/// [`cell_vec`]), written as one block so that the two independent chains
/// of exponentials and divisions interleave: one vector's chain is long and
/// serial, and alone it leaves most of the core idle. Each lane computes
/// exactly what [`cell_vec`] computes.
///
/// # Safety
///
/// As [`cell_vec`], for `2 LANES` values at each pointer.
#[inline(always)]
unsafe fn cell_vec2<I: Isa>(isa: I, pg: *mut f32, hs: usize, pc_prev: *const f32, pc: *mut f32, ph: *mut f32) {
    let l = I::LANES;
    // Safety: guaranteed by the caller.
    unsafe {
        let (a0, a1) = (isa.load(pg), isa.load(pg.add(l)));
        let (i0, i1) = (sigmoid_v(isa, a0), sigmoid_v(isa, a1));
        let (a0, a1) = (isa.load(pg.add(hs)), isa.load(pg.add(hs + l)));
        let (f0, f1) = (sigmoid_v(isa, a0), sigmoid_v(isa, a1));
        let (a0, a1) = (isa.load(pg.add(2 * hs)), isa.load(pg.add(2 * hs + l)));
        let (g0, g1) = (tanh_v(isa, a0), tanh_v(isa, a1));
        let (a0, a1) = (isa.load(pg.add(3 * hs)), isa.load(pg.add(3 * hs + l)));
        let (o0, o1) = (sigmoid_v(isa, a0), sigmoid_v(isa, a1));
        for (b, v0, v1) in [(0, i0, i1), (hs, f0, f1), (2 * hs, g0, g1), (3 * hs, o0, o1)] {
            isa.store(pg.add(b), v0);
            isa.store(pg.add(b + l), v1);
        }
        let c0 = isa.fma(f0, isa.load(pc_prev), isa.mul(i0, g0));
        let c1 = isa.fma(f1, isa.load(pc_prev.add(l)), isa.mul(i1, g1));
        isa.store(pc, c0);
        isa.store(pc.add(l), c1);
        let (t0, t1) = (tanh_v(isa, c0), tanh_v(isa, c1));
        isa.store(ph, isa.mul(o0, t0));
        isa.store(ph.add(l), isa.mul(o1, t1));
    }
}

impl SimdOp for LstmCellOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let hs = self.c.len();
        let l = I::LANES;
        let body = hs - hs % l;
        let pg = self.gates.as_mut_ptr();
        let mut j = 0;
        while j + 2 * l <= body {
            // Safety: j + 2l <= body <= hs, and gates has 4 hs elements,
            // c_prev, c, h have hs (checked by the caller).
            unsafe {
                cell_vec2(
                    isa,
                    pg.add(j),
                    hs,
                    self.c_prev.as_ptr().add(j),
                    self.c.as_mut_ptr().add(j),
                    self.h.as_mut_ptr().add(j),
                );
            }
            j += 2 * l;
        }
        while j < body {
            // Safety: j + l <= body <= hs, and gates has 4 hs elements, c_prev,
            // c, h have hs (checked by the caller).
            unsafe {
                cell_vec(
                    isa,
                    pg.add(j),
                    hs,
                    self.c_prev.as_ptr().add(j),
                    self.c.as_mut_ptr().add(j),
                    self.h.as_mut_ptr().add(j),
                );
            }
            j += l;
        }
        if body < hs {
            let rest = hs - body;
            // Tail through zero-padded buffers laid out like the real ones (block stride 16).
            let mut g = [0.0f32; 64];
            let mut cp = [0.0f32; 16];
            let mut c = [0.0f32; 16];
            let mut h = [0.0f32; 16];
            for b in 0..4 {
                g[b * 16..b * 16 + rest].copy_from_slice(&self.gates[b * hs + body..b * hs + hs]);
            }
            cp[..rest].copy_from_slice(&self.c_prev[body..]);
            // Safety: each buffer block holds 16 >= LANES values.
            unsafe {
                cell_vec(isa, g.as_mut_ptr(), 16, cp.as_ptr(), c.as_mut_ptr(), h.as_mut_ptr());
            }
            for b in 0..4 {
                self.gates[b * hs + body..b * hs + hs].copy_from_slice(&g[b * 16..b * 16 + rest]);
            }
            self.c[body..].copy_from_slice(&c[..rest]);
            self.h[body..].copy_from_slice(&h[..rest]);
        }
    }
}

impl Kernels {
    /// The fused pointwise LSTM cell (see the module doc): `gates[4H]` holds
    /// the pre-activations `i | f | g | o` and receives the activations;
    /// `c_prev[H]` is read; `c[H]` and `h[H]` are written. `H = c.len()`.
    pub fn lstm_cell_forward(
        &self,
        gates: &mut [f32],
        c_prev: &[f32],
        c: &mut [f32],
        h: &mut [f32],
    ) -> Result<(), ShapeError> {
        let op = "lstm_cell_forward";
        let hs = c.len();
        ShapeError::check_len(op, "gates", 4 * hs, gates.len())?;
        ShapeError::check_len(op, "c_prev", hs, c_prev.len())?;
        ShapeError::check_len(op, "h", hs, h.len())?;
        if self.tier() == Tier::Scalar {
            lstm_cell_forward_ref(gates, c_prev, c, h)
        } else {
            self.simd(LstmCellOp { gates, c_prev, c, h })
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;
    use dram_testing::{Rng, check_close};

    #[test]
    fn lstm_cell_hand_case() {
        // All pre-activations 0: i = f = o = 0.5, g = 0; c = 0.5 c_prev; h = 0.5 tanh(c).
        let mut g = vec![0.0f64; 4];
        let (mut c, mut h) = (vec![0.0f64], vec![0.0f64]);
        lstm_cell_forward_ref(&mut g, &[2.0], &mut c, &mut h);
        assert_eq!(g, vec![0.5, 0.5, 0.0, 0.5]);
        assert_eq!(c, vec![1.0]);
        assert_eq!(h, vec![0.5 * 1.0f64.tanh()]);
    }

    #[test]
    fn lstm_cell_matches_reference_on_every_tier() {
        let mut rng = Rng::new(21);
        for hs in [0usize, 1, 3, 8, 15, 16, 17, 33, 128] {
            let g0 = rng.vec_f32(4 * hs, -4.0, 4.0);
            let cp = rng.vec_f32(hs, -2.0, 2.0);
            let g64: Vec<f64> = g0.iter().map(|&v| v as f64).collect();
            let cp64: Vec<f64> = cp.iter().map(|&v| v as f64).collect();
            let (mut wg, mut wc, mut wh) = (g64.clone(), vec![0.0f64; hs], vec![0.0f64; hs]);
            lstm_cell_forward_ref(&mut wg, &cp64, &mut wc, &mut wh);
            for tier in supported_tiers() {
                let k = Kernels::for_tier(tier).unwrap();
                let (mut g, mut c, mut h) = (g0.clone(), vec![f32::NAN; hs], vec![f32::NAN; hs]);
                k.lstm_cell_forward(&mut g, &cp, &mut c, &mut h).unwrap();
                check_close(&format!("{tier} gates H={hs}"), &g, &wg, 1e-6, 1e-6).unwrap();
                check_close(&format!("{tier} c H={hs}"), &c, &wc, 1e-6, 1e-6).unwrap();
                check_close(&format!("{tier} h H={hs}"), &h, &wh, 1e-6, 1e-6).unwrap();
            }
        }
    }

    #[test]
    fn lstm_cell_checks_lengths() {
        let k = crate::kernels();
        let (mut g, mut c, mut h) = (vec![0.0; 7], vec![0.0; 2], vec![0.0; 2]);
        assert_eq!(
            k.lstm_cell_forward(&mut g, &[0.0; 2], &mut c, &mut h).unwrap_err(),
            ShapeError::Len { op: "lstm_cell_forward", arg: "gates", expected: 8, got: 7 }
        );
    }
}
