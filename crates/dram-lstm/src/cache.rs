//! What a forward pass keeps for BPTT ([`LstmCache`]), and the validation
//! shared by the optimised and the reference passes.
//!
//! The cache holds exactly:
//!
//! | buffer | shape | why backward needs it |
//! |---|---|---|
//! | `gates` | `[B, T, 4H]` | the activated gates `i, f, g, o` (their derivatives are functions of these values) |
//! | `c` | `[B, T, H]` | the cell states: `tanh(c_t)` for `dh -> dc` and `do`; `c_{t-1}` for `df` |
//! | `h0` | `[B, H]` | the recurrent input at `t = 0` (for `dW_hh`); zeros unless given |
//! | `c0` | `[B, H]` | `c_{-1}` for `df` at `t = 0`; zeros unless given |
//!
//! It does not copy the inputs `x` nor the outputs `h`: backward takes them
//! back from the caller (they are the caller's buffers, and in a stack the
//! output of one layer is the input of the next), so nothing is stored twice.
//! `tanh(c_t)` is recomputed in backward (one vector tanh over all frames).
//!
//! Besides that state, the cache carries one scratch buffer of the optimised
//! forward, `W_hh^T` `[H, 4H]` (so the per-step gemm reads its large operand
//! row-major); backward does not read it.
//!
//! Buffers only grow: after the first pass at the largest shape, forward
//! passes allocate nothing.

use crate::dims::{LstmDims, SeqDims, Sizes};
use crate::views::{InitState, InputGrads, LstmGrads, LstmParams, OutputGrads};
use dram_kernels::{Real, ShapeError};

/// The state a forward pass keeps for its backward pass (see the module
/// doc for exactly what). Reuse one cache across calls.
#[derive(Debug, Clone, Default)]
pub struct LstmCache<T = f32> {
    pub(crate) dims: LstmDims,
    pub(crate) seq: SeqDims,
    pub(crate) filled: bool,
    pub(crate) h0_given: bool,
    pub(crate) gates: Vec<T>,
    pub(crate) c: Vec<T>,
    pub(crate) h0: Vec<T>,
    pub(crate) c0: Vec<T>,
    /// Scratch of the optimised forward (`W_hh^T`, `[H, 4H]`); not state.
    pub(crate) w_hh_t: Vec<T>,
}

/// Resizes `v` to `n` elements; contents are unspecified (they are about to
/// be overwritten). Allocates only when growing past the capacity.
pub(crate) fn resize<T: Real>(v: &mut Vec<T>, n: usize) {
    if v.len() != n {
        v.resize(n, T::ZERO);
    }
}

impl<T: Real> LstmCache<T> {
    /// An empty cache (holds no forward pass yet).
    pub fn new() -> Self {
        LstmCache {
            dims: LstmDims::default(),
            seq: SeqDims::default(),
            filled: false,
            h0_given: false,
            gates: Vec::new(),
            c: Vec::new(),
            h0: Vec::new(),
            c0: Vec::new(),
            w_hh_t: Vec::new(),
        }
    }

    /// `true` once a forward pass has filled the cache.
    pub fn is_filled(&self) -> bool {
        self.filled
    }

    /// The layer dims of the last forward pass.
    pub fn dims(&self) -> LstmDims {
        self.dims
    }

    /// The batch shape of the last forward pass.
    pub fn seq(&self) -> SeqDims {
        self.seq
    }

    /// The activated gates `[B, T, 4H]`, blocks `i | f | g | o` per frame.
    pub fn gates(&self) -> &[T] {
        &self.gates
    }

    /// The cell states `[B, T, H]`.
    pub fn c(&self) -> &[T] {
        &self.c
    }

    /// The initial hidden state used `[B, H]` (zeros if none was given).
    pub fn h0(&self) -> &[T] {
        &self.h0
    }

    /// The initial cell state used `[B, H]` (zeros if none was given).
    pub fn c0(&self) -> &[T] {
        &self.c0
    }

    /// Copies the final state `(h_T, c_T)` `[B, H]` of the last pass; `h_out`
    /// is that pass's output `[B, T, H]`. For `T = 0` the final state is the
    /// initial state.
    pub fn final_state(&self, h_out: &[T], h_n: &mut [T], c_n: &mut [T]) -> Result<(), ShapeError> {
        let op = "LstmCache::final_state";
        let s = Sizes::new(op, self.dims, self.seq)?;
        ShapeError::check_len(op, "h_out", s.out, h_out.len())?;
        ShapeError::check_len(op, "h_n", s.state, h_n.len())?;
        ShapeError::check_len(op, "c_n", s.state, c_n.len())?;
        if s.t == 0 {
            h_n.copy_from_slice(&self.h0);
            c_n.copy_from_slice(&self.c0);
            return Ok(());
        }
        for b in 0..s.b {
            let last = (b * s.t + s.t - 1) * s.h;
            h_n[b * s.h..(b + 1) * s.h].copy_from_slice(&h_out[last..last + s.h]);
            c_n[b * s.h..(b + 1) * s.h].copy_from_slice(&self.c[last..last + s.h]);
        }
        Ok(())
    }

    /// Sizes the buffers for a pass and stores the initial state.
    pub(crate) fn prepare(&mut self, dims: LstmDims, seq: SeqDims, s: &Sizes, init: InitState<'_, T>) {
        self.dims = dims;
        self.seq = seq;
        self.filled = true;
        resize(&mut self.gates, s.gates);
        resize(&mut self.c, s.out);
        resize(&mut self.h0, s.state);
        resize(&mut self.c0, s.state);
        resize(&mut self.w_hh_t, s.g * s.h);
        self.h0_given = init.h0.is_some();
        match init.h0 {
            Some(h0) => self.h0.copy_from_slice(h0),
            None => self.h0.fill(T::ZERO),
        }
        match init.c0 {
            Some(c0) => self.c0.copy_from_slice(c0),
            None => self.c0.fill(T::ZERO),
        }
    }
}

/// Validates the arguments of a layer forward pass.
pub(crate) fn check_forward<T>(
    op: &'static str,
    h_out: usize,
    x: usize,
    init: &InitState<'_, T>,
    params: &LstmParams<'_, T>,
    seq: SeqDims,
) -> Result<Sizes, ShapeError> {
    params.check(op)?;
    let s = Sizes::new(op, params.dims, seq)?;
    ShapeError::check_len(op, "x", s.x, x)?;
    ShapeError::check_len(op, "h_out", s.out, h_out)?;
    if let Some(h0) = init.h0 {
        ShapeError::check_len(op, "h0", s.state, h0.len())?;
    }
    if let Some(c0) = init.c0 {
        ShapeError::check_len(op, "c0", s.state, c0.len())?;
    }
    Ok(s)
}

/// Validates the arguments of a layer backward pass against its cache.
pub(crate) fn check_backward<T: Real>(
    op: &'static str,
    grads: &LstmGrads<'_, T>,
    dinput: &InputGrads<'_, T>,
    dout: &OutputGrads<'_, T>,
    x: &[T],
    h_out: &[T],
    cache: &LstmCache<T>,
    params: &LstmParams<'_, T>,
) -> Result<Sizes, ShapeError> {
    params.check(op)?;
    grads.check(op)?;
    if !cache.filled {
        return Err(ShapeError::Mismatch {
            op,
            what: "cache holds no forward pass (run forward first); cache vs params hidden",
            left: cache.dims.hidden(),
            right: params.dims.hidden(),
        });
    }
    let dims = params.dims;
    for (what, other) in
        [("cache.dims.input != params.dims.input", cache.dims), ("grads.dims.input != params.dims.input", grads.dims)]
    {
        if other.input() != dims.input() {
            return Err(ShapeError::Mismatch { op, what, left: other.input(), right: dims.input() });
        }
    }
    for (what, other) in [
        ("cache.dims.hidden != params.dims.hidden", cache.dims),
        ("grads.dims.hidden != params.dims.hidden", grads.dims),
    ] {
        if other.hidden() != dims.hidden() {
            return Err(ShapeError::Mismatch { op, what, left: other.hidden(), right: dims.hidden() });
        }
    }
    let s = Sizes::new(op, dims, cache.seq)?;
    ShapeError::check_len(op, "x", s.x, x.len())?;
    ShapeError::check_len(op, "h_out", s.out, h_out.len())?;
    ShapeError::check_len(op, "dh_out", s.out, dout.dh_out.len())?;
    if let Some(v) = dout.dh_last {
        ShapeError::check_len(op, "dh_last", s.state, v.len())?;
    }
    if let Some(v) = dout.dc_last {
        ShapeError::check_len(op, "dc_last", s.state, v.len())?;
    }
    if let Some(v) = dinput.dx.as_deref() {
        ShapeError::check_len(op, "dx", s.x, v.len())?;
    }
    if let Some(v) = dinput.dh0.as_deref() {
        ShapeError::check_len(op, "dh0", s.state, v.len())?;
    }
    if let Some(v) = dinput.dc0.as_deref() {
        ShapeError::check_len(op, "dc0", s.state, v.len())?;
    }
    Ok(s)
}
