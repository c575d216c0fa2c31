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
use crate::exp::exp_n;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::sigmoid::recip_one_plus;
use crate::tanh::{tanh_exp_arg, tanh_finish, tanh_n};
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

/// Pass 1 of the cell on `N` vectors at `j, j + LANES, ..` (`M = 4N`): the
/// four gates' activations (written over the pre-activations) and `c`. The
/// `M` exponentials run in lockstep (see [`exp_n`]): one gate's chain of
/// exponential and division is long and serial, and a vector at a time
/// leaves most of the core idle (measured: the cell in one pass, two vectors
/// at a time, took 1.25 times as long). Each lane computes
/// exactly what the vector sigmoid and tanh of this crate compute.
///
/// # Safety
///
/// `N LANES` values must be readable and writable at `pg`, `pg + hs`,
/// `pg + 2hs`, `pg + 3hs` (gate blocks `i | f | g | o`) and `pc`, and
/// readable at `pc_prev`.
#[inline(always)]
unsafe fn cell_gates<I: Isa, const N: usize, const M: usize>(
    isa: I,
    pg: *mut f32,
    hs: usize,
    pc_prev: *const f32,
    pc: *mut f32,
) {
    const { assert!(M == 4 * N) };
    let l = I::LANES;
    // Gate vector k is gate k / N (0 i, 1 f, 2 g, 3 o), vector k % N.
    let off = |k: usize| (k / N) * hs + (k % N) * l;
    // Safety: every load and store below is at `j * LANES` (j < N) into
    // the blocks the caller guarantees.
    unsafe {
        let a: [I::V; M] = lockstep!(isa, M, |k| isa.load(pg.add(off(k))));
        // The sigmoid gates need e^-a, the cell gate g needs e^{2|a|}.
        let u: [I::V; M] =
            lockstep!(isa, M, |k| if k / N == 2 { tanh_exp_arg(isa, a[k]) } else { isa.sub(isa.zero(), a[k]) });
        let e = exp_n(isa, u);
        let r: [I::V; M] = lockstep!(isa, M, |k| recip_one_plus(isa, e[k]));
        let g: [I::V; N] = lockstep!(isa, N, |j| tanh_finish(isa, a[2 * N + j], r[2 * N + j]));
        for j in 0..N {
            let (i, f, o) = (r[j], r[N + j], r[3 * N + j]);
            isa.store(pg.add(j * l), i);
            isa.store(pg.add(hs + j * l), f);
            isa.store(pg.add(2 * hs + j * l), g[j]);
            isa.store(pg.add(3 * hs + j * l), o);
            isa.store(pc.add(j * l), isa.fma(f, isa.load(pc_prev.add(j * l)), isa.mul(i, g[j])));
        }
    }
}

/// Pass 2 of the cell on `N` vectors: `h = o * tanh(c)`, the `tanh`s in lockstep.
///
/// # Safety
///
/// `N LANES` values must be readable at `pc` and `po` and writable at `ph`.
#[inline(always)]
unsafe fn cell_out<I: Isa, const N: usize>(isa: I, pc: *const f32, po: *const f32, ph: *mut f32) {
    let l = I::LANES;
    // Safety: every load and store below is at `k * LANES` (k < N), within
    // what the caller guarantees.
    unsafe {
        let c: [I::V; N] = lockstep!(isa, N, |k| isa.load(pc.add(k * l)));
        let t = tanh_n(isa, c);
        for (k, &t) in t.iter().enumerate() {
            isa.store(ph.add(k * l), isa.mul(isa.load(po.add(k * l)), t));
        }
    }
}

/// Vectors per block in the cell's pass 1 (measured: 2 about 2% faster than 1).
const GATE_BLOCK: usize = 2;
/// Vectors per block in the cell's pass 2.
const OUT_BLOCK: usize = 4;

impl SimdOp for LstmCellOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let hs = self.c.len();
        let l = I::LANES;
        let body = hs - hs % l;
        let pg = self.gates.as_mut_ptr();
        let (pcp, pc, ph) = (self.c_prev.as_ptr(), self.c.as_mut_ptr(), self.h.as_mut_ptr());
        // The blocks of both passes end at or before `body <= hs`; gates has
        // 4 hs elements, c_prev, c and h have hs (checked by the caller).
        let mut j = 0;
        while j + GATE_BLOCK * l <= body {
            // Safety: j + GATE_BLOCK LANES <= body; see above.
            unsafe { cell_gates::<I, GATE_BLOCK, { 4 * GATE_BLOCK }>(isa, pg.add(j), hs, pcp.add(j), pc.add(j)) };
            j += GATE_BLOCK * l;
        }
        while j < body {
            // Safety: j + LANES <= body; see above.
            unsafe { cell_gates::<I, 1, 4>(isa, pg.add(j), hs, pcp.add(j), pc.add(j)) };
            j += l;
        }
        // Safety: the o block of gates starts at 3 hs <= 4 hs.
        let po = unsafe { pg.add(3 * hs) }.cast_const();
        let mut j = 0;
        while j + OUT_BLOCK * l <= body {
            // Safety: j + OUT_BLOCK LANES <= body; the o block ends at 4 hs.
            unsafe { cell_out::<I, OUT_BLOCK>(isa, pc.add(j), po.add(j), ph.add(j)) };
            j += OUT_BLOCK * l;
        }
        while j < body {
            // Safety: j + LANES <= body; the o block ends at 4 hs.
            unsafe { cell_out::<I, 1>(isa, pc.add(j), po.add(j), ph.add(j)) };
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
                cell_gates::<I, 1, 4>(isa, g.as_mut_ptr(), 16, cp.as_ptr(), c.as_mut_ptr());
                cell_out::<I, 1>(isa, c.as_ptr(), g[48..].as_ptr(), h.as_mut_ptr());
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

    /// Every lane of the SIMD cell, whichever block of its two passes it
    /// falls in, computes exactly the vector sigmoid and tanh of this crate:
    /// the gates and `h = o * tanh(c)` have their bits, and `c` is
    /// `f c_prev + i g` to an f32 rounding.
    #[test]
    fn lstm_cell_lanes_are_the_vector_sigmoid_and_tanh() {
        let mut rng = Rng::new(22);
        for tier in supported_tiers().into_iter().filter(|&t| t != Tier::Scalar) {
            let k = Kernels::for_tier(tier).unwrap();
            for hs in [1usize, 8, 16, 17, 24, 40, 72, 128, 131] {
                let pre = rng.vec_f32(4 * hs, -6.0, 6.0);
                let cp = rng.vec_f32(hs, -3.0, 3.0);
                let (mut g, mut c, mut h) = (pre.clone(), vec![f32::NAN; hs], vec![f32::NAN; hs]);
                k.lstm_cell_forward(&mut g, &cp, &mut c, &mut h).unwrap();
                let mut want = pre.clone();
                k.sigmoid(&mut want[..2 * hs]);
                k.tanh(&mut want[2 * hs..3 * hs]);
                k.sigmoid(&mut want[3 * hs..]);
                let mut tc = c.clone();
                k.tanh(&mut tc);
                for j in 0..4 * hs {
                    assert_eq!(g[j].to_bits(), want[j].to_bits(), "{tier} H={hs} gate {j}");
                }
                for j in 0..hs {
                    let (i, f, gg, o) = (g[j], g[hs + j], g[2 * hs + j], g[3 * hs + j]);
                    let exact = f as f64 * cp[j] as f64 + i as f64 * gg as f64;
                    let tol = 2.0 * f32::EPSILON as f64 * (f as f64 * cp[j] as f64).abs().max((i * gg).abs() as f64);
                    assert!((c[j] as f64 - exact).abs() <= tol, "{tier} H={hs} c {j}: {} vs {exact}", c[j]);
                    assert_eq!(h[j].to_bits(), (o * tc[j]).to_bits(), "{tier} H={hs} h {j}");
                }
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
