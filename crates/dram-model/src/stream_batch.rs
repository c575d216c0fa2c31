//! Batched streaming: `N` avatars of one model advance one frame together.
//!
//! Every layer stacks the `N` streams' inputs into a matrix and multiplies
//! it by the weight once (GEMM instead of `N` matrix-vector products, so
//! the weights are read once per frame, not `N` times); the per-avatar
//! states stay separate objects, so avatars join and leave between frames by
//! passing another set of states. With the `parallel` feature,
//! [`BatchStepper::with_threads`] splits the avatars across rayon workers.
//! The result equals stepping each avatar alone up to summation order
//! (tested to 1e-5). With int8 weights ([`Model::set_weight_precision`])
//! the products are the batched int8 ones (`Kernels::gemm_t_i8` and
//! `Kernels::gemm_t_i8_frames`: each row quantised as its single step
//! quantises it, the weights read once per block of rows), and batched
//! steps equal the single int8 steps bit for bit. The single-threaded path allocates nothing once the
//! stepper has seen the largest `N` (tested with a counting allocator); the
//! parallel one hands chunks to rayon's pool and waits for them, so it is
//! for servers stepping hundreds of avatars, not for a game's frame thread.

use crate::config::Kind;
use crate::error::{ModelError, check_finite};
use crate::lstm_net::LstmBatchScratch;
use crate::model::{Model, Net, Part, parts};
use crate::packed::NetPacked;
use crate::stream::ForecastState;
use crate::tcn::TcnBatchScratch;
use dram_kernels::{Kernels, ShapeError};

/// The inputs of a batched step, raw, one row per avatar.
#[derive(Debug, Clone, Copy)]
pub struct BatchInputs<'a> {
    /// `[N, a]`: each avatar's audio at frame `t-1`.
    pub avatar_audio: &'a [f32],
    /// `[N, a]`: each interlocutor's audio at `t-1`.
    pub human_audio: &'a [f32],
    /// `[N, p]`: each interlocutor's pose at `t-1`.
    pub human_pose: &'a [f32],
    /// `[N, p]`: the avatars' recorded poses at `t-1` (seeding), or `None`
    /// to feed back each avatar's previous output.
    pub avatar_pose: Option<&'a [f32]>,
    /// `[N]`, with `avatar_pose` only: which rows of it are used (non-zero:
    /// avatar `i` is seeded with row `i`; 0: it runs free, and its row is
    /// not read, so it may hold anything). `None`: every row is used.
    pub observed: Option<&'a [u8]>,
}

impl BatchInputs<'_> {
    /// The recorded pose of row `i` if that avatar is seeded this frame
    /// (`p` values per row).
    fn seed_row(&self, i: usize, p: usize) -> Option<&[f32]> {
        let used = self.observed.is_none_or(|o| o.get(i).is_some_and(|&b| b != 0));
        self.avatar_pose.filter(|_| used).and_then(|y| y.get(i * p..(i + 1) * p))
    }
}

/// Scratch of one worker of batched steps.
#[derive(Debug, Default, Clone)]
pub(crate) struct BatchScratch {
    net_in: [Vec<f32>; 2],
    outs: [Vec<f32>; 2],
    y: Vec<f32>,
    delta: Vec<f32>,
    tcn: TcnBatchScratch,
    lstm: LstmBatchScratch,
}

/// Reusable scratch for [`Model::step_batch`] (and its worker count).
#[derive(Debug, Default)]
pub struct BatchStepper {
    workers: Vec<BatchScratch>,
    threads: usize,
}

impl BatchStepper {
    /// A stepper that runs on the calling thread.
    pub fn new() -> BatchStepper {
        BatchStepper { workers: vec![BatchScratch::default()], threads: 1 }
    }

    /// A stepper that splits the avatars across `threads` rayon workers
    /// (needs the `parallel` feature; without it, the calling thread does all).
    pub fn with_threads(threads: usize) -> BatchStepper {
        let t = threads.max(1);
        BatchStepper { workers: vec![BatchScratch::default(); t], threads: t }
    }

    /// The number of workers the avatars are split across.
    pub fn threads(&self) -> usize {
        self.threads
    }
}

impl Model {
    /// Advances `states.len()` avatars of this model one frame: inputs one
    /// row per avatar (see [`BatchInputs`]), `out_pose [N, p]` receives the
    /// forecasts (raw) and, for DRAM, `out_delta [N, p]` the residual
    /// vectors. On error (a length, a non-finite value, a state of another
    /// model) no state changes. Allocation-free once `stepper` has seen the
    /// largest `N`.
    pub fn step_batch(
        &self,
        k: &Kernels,
        stepper: &mut BatchStepper,
        states: &mut [&mut ForecastState],
        inputs: &BatchInputs<'_>,
        out_pose: &mut [f32],
        out_delta: Option<&mut [f32]>,
    ) -> Result<(), ModelError> {
        let op = "Model::step_batch";
        let n = states.len();
        let (a, p) = (self.config().a, self.config().p);
        for (i, s) in states.iter().enumerate() {
            s.check_model(self).map_err(|e| match e {
                ModelError::Incompatible(m) => ModelError::Incompatible(format!("states[{i}]: {m}")),
                e => e,
            })?;
        }
        ShapeError::check_len(op, "avatar_audio", n * a, inputs.avatar_audio.len())?;
        ShapeError::check_len(op, "human_audio", n * a, inputs.human_audio.len())?;
        ShapeError::check_len(op, "human_pose", n * p, inputs.human_pose.len())?;
        ShapeError::check_len(op, "out_pose", n * p, out_pose.len())?;
        if let Some(o) = inputs.observed {
            ShapeError::check_len(op, "observed", n, o.len())?;
            if inputs.avatar_pose.is_none() {
                return Err(ModelError::Incompatible("`observed` is given without `avatar_pose`".into()));
            }
        }
        if let Some(y) = inputs.avatar_pose {
            ShapeError::check_len(op, "avatar_pose", n * p, y.len())?;
            for i in 0..n {
                if let Some(row) = inputs.seed_row(i, p) {
                    check_finite("avatar_pose", row).map_err(|e| match e {
                        ModelError::NonFinite { arg, index } => ModelError::NonFinite { arg, index: i * p + index },
                        e => e,
                    })?;
                }
            }
        }
        if let Some(d) = &out_delta {
            ShapeError::check_len(op, "out_delta", n * p, d.len())?;
        }
        check_finite("avatar_audio", inputs.avatar_audio)?;
        check_finite("human_audio", inputs.human_audio)?;
        check_finite("human_pose", inputs.human_pose)?;
        if stepper.workers.is_empty() {
            stepper.workers.push(BatchScratch::default());
        }
        let mut dummy = [0.0f32; 0];
        let out_delta: &mut [f32] = match out_delta {
            Some(d) => d,
            None => &mut dummy,
        };
        #[cfg(feature = "parallel")]
        if stepper.threads > 1 && n >= 2 * stepper.threads {
            use rayon::prelude::*;
            let chunk = n.div_ceil(stepper.workers.len());
            let has_delta = !out_delta.is_empty();
            states
                .par_chunks_mut(chunk)
                .zip(out_pose.par_chunks_mut(chunk * p))
                .zip(stepper.workers.par_iter_mut())
                .enumerate()
                .try_for_each(|(ci, ((st, op_), sc))| {
                    let r0 = ci * chunk;
                    let m = st.len();
                    let sub = BatchInputs {
                        avatar_audio: &inputs.avatar_audio[r0 * a..(r0 + m) * a],
                        human_audio: &inputs.human_audio[r0 * a..(r0 + m) * a],
                        human_pose: &inputs.human_pose[r0 * p..(r0 + m) * p],
                        avatar_pose: inputs.avatar_pose.map(|y| &y[r0 * p..(r0 + m) * p]),
                        observed: inputs.observed.map(|o| &o[r0..r0 + m]),
                    };
                    self.step_chunk(k, sc, st, &sub, op_, None)
                })?;
            if has_delta && self.config().kind == Kind::Dram {
                for (i, s) in states.iter().enumerate() {
                    out_delta[i * p..(i + 1) * p].copy_from_slice(s.last_delta());
                }
            }
            return Ok(());
        }
        let sc = &mut stepper.workers[0];
        let d = if out_delta.is_empty() { None } else { Some(out_delta) };
        self.step_chunk(k, sc, states, inputs, out_pose, d)
    }

    fn step_chunk(
        &self,
        k: &Kernels,
        sc: &mut BatchScratch,
        states: &mut [&mut ForecastState],
        inputs: &BatchInputs<'_>,
        out_pose: &mut [f32],
        out_delta: Option<&mut [f32]>,
    ) -> Result<(), ModelError> {
        let n = states.len();
        let (a, p) = (self.config().a, self.config().p);
        let kind = self.config().kind;
        let norm = self.norm();
        // Normalised inputs into each state's own buffers (the observed pose
        // replaces the fed-back one).
        for (i, s) in states.iter_mut().enumerate() {
            s.load_inputs(
                norm,
                &inputs.avatar_audio[i * a..(i + 1) * a],
                &inputs.human_audio[i * a..(i + 1) * a],
                &inputs.human_pose[i * p..(i + 1) * p],
                inputs.seed_row(i, p),
            );
        }
        for slot in 0..self.nets().len() {
            let w = self.net_input_dim(slot);
            sc.net_in[slot].resize(n * w, 0.0);
            sc.outs[slot].resize(n * p, 0.0);
            for (i, s) in states.iter().enumerate() {
                let row = &mut sc.net_in[slot][i * w..(i + 1) * w];
                let mut col = 0;
                for &part in parts(kind, slot) {
                    let src: &[f32] = match part {
                        Part::Zm => &sc.outs[0][i * p..(i + 1) * p],
                        other => s.input_part(other),
                    };
                    row[col..col + src.len()].copy_from_slice(src);
                    col += src.len();
                }
            }
            let (o0, o1) = sc.outs.split_at_mut(1);
            let out = if slot == 0 { &mut o0[0] } else { &mut o1[0] };
            match (&self.nets()[slot], &self.packed().nets[slot]) {
                (Net::Tcn(net), NetPacked::Tcn(w)) => {
                    net.step_batch(k, w, &sc.net_in[slot], states, slot, out, &mut sc.tcn)?
                }
                (Net::Lstm(net), NetPacked::Lstm(w)) => {
                    net.step_batch(k, w, &sc.net_in[slot], states, slot, out, &mut sc.lstm)?
                }
                _ => return Err(ModelError::Incompatible("packed weights of another variant".into())),
            }
            if self.config().residual {
                for (i, st) in states.iter().enumerate() {
                    crate::model::add_into(&mut out[i * p..(i + 1) * p], st.input_part(Part::Y));
                }
            }
        }
        sc.y.resize(n * p, 0.0);
        match kind {
            Kind::Dram => {
                sc.delta.resize(n * p, 0.0);
                dram_attention::attention_forward(k, &sc.outs[0], &sc.outs[1], &mut sc.delta, &mut sc.y)?;
            }
            Kind::DramNoAttention => sc.y.copy_from_slice(&sc.outs[1]),
            _ => sc.y.copy_from_slice(&sc.outs[0]),
        }
        for (i, s) in states.iter_mut().enumerate() {
            let delta = (kind == Kind::Dram).then(|| &sc.delta[i * p..(i + 1) * p]);
            s.finish_step(k, norm, &sc.y[i * p..(i + 1) * p], delta);
            out_pose[i * p..(i + 1) * p].copy_from_slice(s.last_pose());
        }
        if let (Some(d), Kind::Dram) = (out_delta, kind) {
            d.copy_from_slice(&sc.delta[..n * p]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Variant;
    use crate::model::WeightPrecision;
    use crate::model::testutil::scaled_model;
    use dram_testing::{Rng, check_close};

    /// Batched steps equal single steps, every kind and variant, with
    /// avatars joining and leaving, seeding and free running, on one and on
    /// several workers; with int8 weights bit for bit.
    #[test]
    fn batched_steps_equal_single_steps() {
        let k = dram_kernels::kernels();
        for (m0, precision) in crate::model::testutil::all_models(21, 0.25)
            .into_iter()
            .flat_map(|m| [(m.clone(), WeightPrecision::F32), (m, WeightPrecision::Int8)])
        {
            let mut m = m0;
            m.set_weight_precision(precision);
            let (kind, variant) = (m.config().kind, m.config().variant());
            {
                for threads in [1usize, 3] {
                    let mut rng = Rng::new(5);
                    let total = 7;
                    let mut solo: Vec<ForecastState> = (0..total).map(|_| m.new_state()).collect();
                    let mut batch: Vec<ForecastState> = (0..total).map(|_| m.new_state()).collect();
                    let mut stepper = BatchStepper::with_threads(threads);
                    for t in 0..30 {
                        // Avatars 0..4 always; 4..7 join at frame 10; avatar 2 leaves at 20.
                        let active: Vec<usize> =
                            (0..total).filter(|&i| (i < 4 || t >= 10) && !(i == 2 && t >= 20)).collect();
                        let n = active.len();
                        let xa = rng.vec_f32(n * 3, -1.0, 1.0);
                        let xh = rng.vec_f32(n * 3, -1.0, 1.0);
                        let yh = rng.vec_f32(n * 8, -1.0, 1.0);
                        // Frames 0..5 seed every avatar, 5..10 a mixed set
                        // (the unread rows hold NaN), later ones run free.
                        let mut observed = (t < 10).then(|| rng.vec_f32(n * 8, -1.0, 1.0));
                        let mask: Option<Vec<u8>> =
                            (5..10).contains(&t).then(|| (0..n).map(|r| ((r + t) % 3 == 0) as u8).collect());
                        if let (Some(y), Some(mk)) = (&mut observed, &mask) {
                            for (r, &b) in mk.iter().enumerate() {
                                if b == 0 {
                                    y[r * 8..r * 8 + 8].fill(f32::NAN);
                                }
                            }
                        }
                        let mut want = vec![0.0f32; n * 8];
                        let mut want_d = vec![0.0f32; n * 8];
                        for (r, &i) in active.iter().enumerate() {
                            let (a3, h3, p8) = (&xa[r * 3..r * 3 + 3], &xh[r * 3..r * 3 + 3], &yh[r * 8..r * 8 + 8]);
                            let seeded = observed.as_ref().filter(|_| mask.as_ref().is_none_or(|mk| mk[r] != 0));
                            let out = match seeded {
                                Some(y) => m.step_observed(k, &mut solo[i], a3, &y[r * 8..r * 8 + 8], h3, p8).unwrap(),
                                None => m.step(k, &mut solo[i], a3, h3, p8).unwrap(),
                            };
                            want[r * 8..r * 8 + 8].copy_from_slice(out.pose);
                            if let Some(d) = out.delta {
                                want_d[r * 8..r * 8 + 8].copy_from_slice(d);
                            }
                        }
                        let mut refs: Vec<&mut ForecastState> =
                            batch.iter_mut().enumerate().filter(|(i, _)| active.contains(i)).map(|(_, s)| s).collect();
                        let mut got = vec![f32::NAN; n * 8];
                        let mut got_d = vec![f32::NAN; n * 8];
                        let inputs = BatchInputs {
                            avatar_audio: &xa,
                            human_audio: &xh,
                            human_pose: &yh,
                            avatar_pose: observed.as_deref(),
                            observed: mask.as_deref(),
                        };
                        m.step_batch(k, &mut stepper, &mut refs, &inputs, &mut got, Some(&mut got_d)).unwrap();
                        // A residual model integrates its outputs, so the two
                        // summation orders drift apart like a random walk.
                        let tol = if m.config().residual { 1e-4 } else { 1e-5 };
                        if precision == WeightPrecision::Int8 {
                            assert_eq!(got, want, "{kind} {variant} int8 threads {threads} frame {t}");
                            if kind == Kind::Dram {
                                assert_eq!(got_d, want_d, "{kind} {variant} int8 delta frame {t}");
                            }
                            continue;
                        }
                        check_close(&format!("{kind} {variant} threads {threads} frame {t}"), &got, &want, tol, tol)
                            .unwrap();
                        if kind == Kind::Dram {
                            check_close(&format!("{kind} {variant} delta frame {t}"), &got_d, &want_d, 1e-5, 1e-5)
                                .unwrap();
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn batched_step_rejects_bad_input_without_changing_any_state() {
        let k = dram_kernels::kernels();
        let m = scaled_model(Kind::Dram, Variant::Tcn, 2, 0.25);
        let other = scaled_model(Kind::Dram, Variant::Lstm, 2, 0.25);
        let mut a = m.new_state();
        let mut b = m.new_state();
        let mut foreign = other.new_state();
        let mut stepper = BatchStepper::new();
        let (xa, xh, yh) = (vec![0.1f32; 6], vec![0.2f32; 6], vec![0.3f32; 16]);
        let inputs =
            BatchInputs { avatar_audio: &xa, human_audio: &xh, human_pose: &yh, avatar_pose: None, observed: None };
        let mut out = vec![0.0f32; 16];
        m.step_batch(k, &mut stepper, &mut [&mut a, &mut b], &inputs, &mut out, None).unwrap();
        let (a0, b0) = (a.clone(), b.clone());
        let short = BatchInputs { human_pose: &yh[..15], ..inputs };
        let e = m.step_batch(k, &mut stepper, &mut [&mut a, &mut b], &short, &mut out, None).unwrap_err().to_string();
        assert!(e.contains("human_pose"), "{e}");
        let mut nan = xh.clone();
        nan[4] = f32::NAN;
        let bad = BatchInputs { human_audio: &nan, ..inputs };
        assert!(m.step_batch(k, &mut stepper, &mut [&mut a, &mut b], &bad, &mut out, None).is_err());
        // The foreign state is named by its place, with both models' sizes.
        let e = m
            .step_batch(k, &mut stepper, &mut [&mut a, &mut foreign], &inputs, &mut out, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("states[1]:") && e.contains("Lstm(") && e.contains("Tcn("), "{e}");
        // A mask without poses, a mask of the wrong length, NaN in a seeded row.
        let mask = [1u8, 0];
        let e = m
            .step_batch(
                k,
                &mut stepper,
                &mut [&mut a, &mut b],
                &BatchInputs { observed: Some(&mask), ..inputs },
                &mut out,
                None,
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("`observed` is given without `avatar_pose`"), "{e}");
        let mut seed = vec![0.5f32; 16];
        let with = BatchInputs { avatar_pose: Some(&seed), observed: Some(&mask[..1]), ..inputs };
        let e = m.step_batch(k, &mut stepper, &mut [&mut a, &mut b], &with, &mut out, None).unwrap_err().to_string();
        assert!(e.contains("observed"), "{e}");
        seed[3] = f32::NAN;
        let with = BatchInputs { avatar_pose: Some(&seed), observed: Some(&mask), ..inputs };
        let e = m.step_batch(k, &mut stepper, &mut [&mut a, &mut b], &with, &mut out, None).unwrap_err().to_string();
        assert!(e.contains("avatar_pose") && e.contains('3'), "{e}");
        assert_eq!(a.frames(), a0.frames());
        // Both continue exactly as the snapshots do.
        let mut out2 = vec![0.0f32; 16];
        let (mut a1, mut b1) = (a0, b0);
        m.step_batch(k, &mut stepper, &mut [&mut a, &mut b], &inputs, &mut out, None).unwrap();
        m.step_batch(k, &mut stepper, &mut [&mut a1, &mut b1], &inputs, &mut out2, None).unwrap();
        assert_eq!(out, out2);
        m.step_batch(
            k,
            &mut stepper,
            &mut [],
            &BatchInputs { avatar_audio: &[], human_audio: &[], human_pose: &[], avatar_pose: None, observed: None },
            &mut [],
            None,
        )
        .unwrap();
    }
}
