//! Test support (compiled for tests only): a random stack case, the
//! finite-difference check of the reference backward ([`fd_check`]) and the
//! comparison of the optimised stack with the reference ([`opt_vs_ref`]).
//! The properties and the mutation tests run exactly these functions.

use crate::dims::{SeqDims, StackDims};
use crate::mutation::suspended;
use crate::reference::{stack_backward, stack_forward};
use crate::stack::LstmStack;
use crate::views::{InitState, InputGrads, OutputGrads};
use dram_kernels::{Kernels, Real};
use dram_testing::{Rng, check_close, check_gradient, weighted_sum};

/// A stack, a batch, its inputs, and a random linear functional of the
/// outputs `L = <w_out, out> + <w_h, h_n> + <w_c, c_n>`. Gradient buffers
/// start at random values (`*_start`) to check accumulation (`+=`).
#[derive(Debug, Clone)]
pub(crate) struct Case {
    pub(crate) dims: StackDims,
    pub(crate) seq: SeqDims,
    pub(crate) params: Vec<f64>,
    pub(crate) x: Vec<f64>,
    pub(crate) h0: Vec<f64>,
    pub(crate) c0: Vec<f64>,
    /// Whether the forward is given `(h0, c0)`; if not it runs from zeros
    /// (and `h0`, `c0` are zero).
    pub(crate) given: bool,
    pub(crate) w_out: Vec<f64>,
    pub(crate) w_h: Vec<f64>,
    pub(crate) w_c: Vec<f64>,
    pub(crate) g_start: Vec<f64>,
    pub(crate) dx_start: Vec<f64>,
    pub(crate) dh0_start: Vec<f64>,
    pub(crate) dc0_start: Vec<f64>,
}

impl Case {
    /// A random case from `seed`.
    pub(crate) fn random(seed: u64, din: usize, hs: usize, layers: usize, b: usize, t: usize, given: bool) -> Case {
        let dims = StackDims::new(din, hs, layers).expect("small dims");
        let mut rng = Rng::new(seed);
        let n0 = layers * b * hs;
        let nout = b * t * hs;
        let (h0, c0) =
            if given { (rng.vec(n0, -0.8, 0.8), rng.vec(n0, -1.5, 1.5)) } else { (vec![0.0; n0], vec![0.0; n0]) };
        Case {
            dims,
            seq: SeqDims::new(b, t),
            params: rng.vec(dims.param_len(), -0.6, 0.6),
            x: rng.vec(b * t * din, -1.0, 1.0),
            h0,
            c0,
            given,
            w_out: rng.vec(nout, -1.0, 1.0),
            w_h: rng.vec(n0, -1.0, 1.0),
            w_c: rng.vec(n0, -1.0, 1.0),
            g_start: rng.vec(dims.param_len(), -1.0, 1.0),
            dx_start: rng.vec(b * t * din, -1.0, 1.0),
            dh0_start: rng.vec(n0, -1.0, 1.0),
            dc0_start: rng.vec(n0, -1.0, 1.0),
        }
    }

    fn init<'a, T>(&self, h0: &'a [T], c0: &'a [T]) -> InitState<'a, T> {
        if self.given { InitState::new(h0, c0) } else { InitState::zero() }
    }
}

/// Everything a backward pass produced, gradients starting from the case's
/// start values.
#[derive(Debug)]
struct Outcome<T> {
    out: Vec<T>,
    h_n: Vec<T>,
    c_n: Vec<T>,
    grads: Vec<T>,
    dx: Vec<T>,
    dh0: Vec<T>,
    dc0: Vec<T>,
}

fn cast<T: Real>(v: &[f64]) -> Vec<T> {
    v.iter().map(|&x| T::from_f64(x)).collect()
}

/// The reference forward and backward of `case` in `T` (inputs rounded to `T`).
fn reference_outcome<T: Real>(case: &Case) -> Outcome<T> {
    let (p, x, h0, c0) = (cast::<T>(&case.params), cast::<T>(&case.x), cast::<T>(&case.h0), cast::<T>(&case.c0));
    let run = stack_forward(case.dims, &p, &x, case.init(&h0, &c0), case.seq).expect("reference forward");
    let n0 = case.h0.len();
    let (mut h_n, mut c_n) = (vec![T::ZERO; n0], vec![T::ZERO; n0]);
    run.final_state(&mut h_n, &mut c_n).expect("final state");
    let mut grads = cast::<T>(&case.g_start);
    let mut dx = cast::<T>(&case.dx_start);
    let mut dh0 = cast::<T>(&case.dh0_start);
    let mut dc0 = cast::<T>(&case.dc0_start);
    let (w_out, w_h, w_c) = (cast::<T>(&case.w_out), cast::<T>(&case.w_h), cast::<T>(&case.w_c));
    let dout = OutputGrads { dh_out: &w_out, dh_last: Some(&w_h), dc_last: Some(&w_c) };
    let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
    stack_backward(&run, &mut grads, di, dout, &x, &p).expect("reference backward");
    Outcome { out: run.output().to_vec(), h_n, c_n, grads, dx, dh0, dc0 }
}

/// The loss of `case` at the given point, by the f64 reference forward.
fn loss(case: &Case, params: &[f64], x: &[f64], h0: &[f64], c0: &[f64], given: bool) -> f64 {
    let init = if given { InitState::new(h0, c0) } else { InitState::zero() };
    let run = stack_forward(case.dims, params, x, init, case.seq).expect("reference forward");
    let n0 = h0.len();
    let (mut h_n, mut c_n) = (vec![0.0; n0], vec![0.0; n0]);
    run.final_state(&mut h_n, &mut c_n).expect("final state");
    weighted_sum(run.output(), &case.w_out) + weighted_sum(&h_n, &case.w_h) + weighted_sum(&c_n, &case.w_c)
}

fn increment(after: &[f64], start: &[f64]) -> Vec<f64> {
    after.iter().zip(start).map(|(a, s)| a - s).collect()
}

/// Checks every analytic gradient of the f64 reference backward (each
/// parameter tensor of each layer, `x`, `h0`, `c0`) against central finite
/// differences of the loss, with gradcheck's tolerances. Returns every
/// failing gradient, one line each, starting with its name (`w_ih_l0`,
/// ..., `x`, `h0`, `c0`).
pub(crate) fn fd_check(case: &Case) -> Result<(), String> {
    let o = reference_outcome::<f64>(case);
    let mut fails = Vec::new();
    let g = increment(&o.grads, &case.g_start);
    for (l, tensor) in (0..case.dims.layers())
        .flat_map(|l| ["w_ih", "w_hh", "b_ih", "b_hh"].into_iter().enumerate().map(move |t| (l, t)))
    {
        let d = case.dims.layer(l).expect("layer");
        let base = case.dims.layer_offset(l).expect("layer");
        let (off, len) = match tensor.0 {
            0 => (d.w_ih_offset(), d.w_ih_len()),
            1 => (d.w_hh_offset(), d.w_hh_len()),
            2 => (d.b_ih_offset(), d.b_len()),
            _ => (d.b_hh_offset(), d.b_len()),
        };
        let r = base + off..base + off + len;
        let f = |v: &[f64]| {
            let mut p = case.params.clone();
            p[r.clone()].copy_from_slice(v);
            loss(case, &p, &case.x, &case.h0, &case.c0, case.given)
        };
        if let Err(e) = check_gradient(&format!("{}_l{l}", tensor.1), f, &case.params[r.clone()], &g[r.clone()]) {
            fails.push(e);
        }
    }
    let dx = increment(&o.dx, &case.dx_start);
    let f = |v: &[f64]| loss(case, &case.params, v, &case.h0, &case.c0, case.given);
    if let Err(e) = check_gradient("x", f, &case.x, &dx) {
        fails.push(e);
    }
    // The initial-state gradients are checked at the case's state, which is
    // zero when the forward ran without one (the perturbed runs pass it).
    let dh0 = increment(&o.dh0, &case.dh0_start);
    let f = |v: &[f64]| loss(case, &case.params, &case.x, v, &case.c0, true);
    if let Err(e) = check_gradient("h0", f, &case.h0, &dh0) {
        fails.push(e);
    }
    let dc0 = increment(&o.dc0, &case.dc0_start);
    let f = |v: &[f64]| loss(case, &case.params, &case.x, &case.h0, v, true);
    if let Err(e) = check_gradient("c0", f, &case.c0, &dc0) {
        fails.push(e);
    }
    if fails.is_empty() { Ok(()) } else { Err(fails.join("\n")) }
}

/// Forward tolerance of the f32 path against the f64 reference.
pub(crate) const F32_FWD: (f64, f64) = (1e-5, 1e-4);
/// Gradient tolerance of the f32 path against the f64 reference.
pub(crate) const F32_GRAD: (f64, f64) = (2e-5, 1e-4);

/// The f32 instance of the reference against its f64 instance on the same
/// (f32-rounded) values; every mismatch, one line each, as [`opt_vs_ref`].
pub(crate) fn ref32_vs_ref64(case: &Case) -> Result<(), String> {
    let r32 = rounded(case);
    let want = reference_outcome::<f64>(&r32);
    let got = reference_outcome::<f32>(&r32);
    let mut fails = Vec::new();
    for (name, g, w, tol) in [
        ("out", &got.out, &want.out, F32_FWD),
        ("h_n", &got.h_n, &want.h_n, F32_FWD),
        ("c_n", &got.c_n, &want.c_n, F32_FWD),
        ("grads", &got.grads, &want.grads, F32_GRAD),
        ("x", &got.dx, &want.dx, F32_GRAD),
        ("h0", &got.dh0, &want.dh0, F32_GRAD),
        ("c0", &got.dc0, &want.dc0, F32_GRAD),
    ] {
        if let Err(e) = check_close(name, g, w, tol.0, tol.1) {
            fails.push(e);
        }
    }
    if fails.is_empty() { Ok(()) } else { Err(fails.join("\n")) }
}

/// `case` with every value rounded to f32.
fn rounded(case: &Case) -> Case {
    Case {
        params: round(&case.params),
        x: round(&case.x),
        h0: round(&case.h0),
        c0: round(&case.c0),
        w_out: round(&case.w_out),
        w_h: round(&case.w_h),
        w_c: round(&case.w_c),
        g_start: round(&case.g_start),
        dx_start: round(&case.dx_start),
        dh0_start: round(&case.dh0_start),
        dc0_start: round(&case.dc0_start),
        ..case.clone()
    }
}

/// Runs the optimised f32 stack on `k` (forward, final state, backward)
/// and compares everything with the f64 reference run on the same f32
/// values, `atol + rtol*|ref|`. The reference runs with mutations
/// suspended. Returns every mismatch, one line each, starting with its
/// name (`out`, `h_n`, `c_n`, `w_ih_l0`, ..., `x`, `h0`, `c0`).
pub(crate) fn opt_vs_ref(case: &Case, k: &Kernels) -> Result<(), String> {
    let r32 = rounded(case);
    let want = suspended(|| reference_outcome::<f64>(&r32));
    let got = optimised_outcome(&r32, k);
    let mut fails = Vec::new();
    let mut cmp = |name: String, got: &[f32], want: &[f64], (atol, rtol): (f64, f64)| {
        if let Err(e) = check_close(&name, got, want, atol, rtol) {
            fails.push(format!("{e} ({})", k.tier()));
        }
    };
    cmp("out".into(), &got.out, &want.out, F32_FWD);
    cmp("h_n".into(), &got.h_n, &want.h_n, F32_FWD);
    cmp("c_n".into(), &got.c_n, &want.c_n, F32_FWD);
    for t in case.dims.tensors() {
        let (name, layer) = t.name.rsplit_once("_l").expect("tensor names end in _l{k}");
        let short = match name {
            "weight_ih" => "w_ih",
            "weight_hh" => "w_hh",
            "bias_ih" => "b_ih",
            _ => "b_hh",
        };
        let r = t.offset..t.offset + t.len();
        cmp(format!("{short}_l{layer}"), &got.grads[r.clone()], &want.grads[r], F32_GRAD);
    }
    cmp("x".into(), &got.dx, &want.dx, F32_GRAD);
    cmp("h0".into(), &got.dh0, &want.dh0, F32_GRAD);
    cmp("c0".into(), &got.dc0, &want.dc0, F32_GRAD);
    if fails.is_empty() { Ok(()) } else { Err(fails.join("\n")) }
}

fn round(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| x as f32 as f64).collect()
}

fn optimised_outcome(case: &Case, k: &Kernels) -> Outcome<f32> {
    let (p, x, h0, c0) =
        (cast::<f32>(&case.params), cast::<f32>(&case.x), cast::<f32>(&case.h0), cast::<f32>(&case.c0));
    let mut stack = LstmStack::new(case.dims);
    let out = stack.forward(k, &x, case.init(&h0, &c0), &p, case.seq).expect("optimised forward").to_vec();
    let n0 = case.h0.len();
    let (mut h_n, mut c_n) = (vec![0.0f32; n0], vec![0.0f32; n0]);
    stack.final_state(&mut h_n, &mut c_n).expect("final state");
    let mut grads = cast::<f32>(&case.g_start);
    let mut dx = cast::<f32>(&case.dx_start);
    let mut dh0 = cast::<f32>(&case.dh0_start);
    let mut dc0 = cast::<f32>(&case.dc0_start);
    let (w_out, w_h, w_c) = (cast::<f32>(&case.w_out), cast::<f32>(&case.w_h), cast::<f32>(&case.w_c));
    let dout = OutputGrads { dh_out: &w_out, dh_last: Some(&w_h), dc_last: Some(&w_c) };
    let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
    stack.backward(k, &mut grads, di, dout, &x, &p).expect("optimised backward");
    Outcome { out, h_n, c_n, grads, dx, dh0, dc0 }
}
