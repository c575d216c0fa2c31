//! Agreement with PyTorch's `nn.LSTM`: the committed fixture
//! `tests/fixtures/torch_lstm.json` (written by `scripts/torch_fixture.py`:
//! 2 layers, H = 5, d_in = 3, T = 7, batch 2, `batch_first`, from the zero
//! state and from a given state) holds PyTorch's outputs, final state and the
//! gradients of a fixed linear loss. Both the f64 reference and the optimised
//! f32 path on every tier must reproduce them (f32: forward 1e-5, gradients
//! 1e-4 relative). Torch itself is not needed to run this.

use dram_kernels::Kernels;
use dram_lstm::{InitState, InputGrads, LstmStack, OutputGrads, SeqDims, StackDims, reference};
use dram_testing::check_close;
use serde_json::Value;

fn fixture() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/torch_lstm.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn nums(v: &Value, what: &str) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("fixture field {what} is not an array"))
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("fixture field {what} holds a non-number")))
        .collect()
}

fn size(v: &Value, key: &str) -> usize {
    v[key].as_u64().unwrap_or_else(|| panic!("fixture field {key} is not a count")) as usize
}

/// A case of the fixture, its parameter and gradient buffers flattened in
/// our layout (by PyTorch name, via `StackDims::tensors`).
struct Case {
    name: String,
    given: bool,
    params: Vec<f64>,
    grads: Vec<f64>,
    x: Vec<f64>,
    h0: Vec<f64>,
    c0: Vec<f64>,
    w_out: Vec<f64>,
    w_h: Vec<f64>,
    w_c: Vec<f64>,
    out: Vec<f64>,
    h_n: Vec<f64>,
    c_n: Vec<f64>,
    loss: f64,
    dx: Vec<f64>,
    dh0: Option<Vec<f64>>,
    dc0: Option<Vec<f64>>,
}

fn cases(dims: StackDims) -> Vec<Case> {
    let f = fixture();
    let list = f["cases"].as_array().expect("fixture has cases");
    assert_eq!(list.len(), 2);
    list.iter()
        .map(|c| {
            let mut params = vec![f64::NAN; dims.param_len()];
            let mut grads = vec![f64::NAN; dims.param_len()];
            for t in dims.tensors() {
                let p = &c["params"][&t.name];
                let shape: Vec<usize> = nums(&p["shape"], &t.name).iter().map(|&v| v as usize).collect();
                assert_eq!(shape, t.shape, "{}: shape", t.name);
                let r = t.offset..t.offset + t.len();
                params[r.clone()].copy_from_slice(&nums(&p["data"], &t.name));
                grads[r].copy_from_slice(&nums(&c["grads"][&t.name], &t.name));
            }
            assert!(params.iter().chain(&grads).all(|v| v.is_finite()), "every tensor is named in the fixture");
            let opt = |k: &str| (!c[k].is_null()).then(|| nums(&c[k], k));
            Case {
                name: c["name"].as_str().unwrap_or("?").to_string(),
                given: c["given_init"].as_bool().expect("given_init"),
                params,
                grads,
                x: nums(&c["x"], "x"),
                h0: nums(&c["h0"], "h0"),
                c0: nums(&c["c0"], "c0"),
                w_out: nums(&c["w_out"], "w_out"),
                w_h: nums(&c["w_h"], "w_h"),
                w_c: nums(&c["w_c"], "w_c"),
                out: nums(&c["out"], "out"),
                h_n: nums(&c["h_n"], "h_n"),
                c_n: nums(&c["c_n"], "c_n"),
                loss: c["loss"].as_f64().expect("loss"),
                dx: nums(&c["dx"], "dx"),
                dh0: opt("dh0"),
                dc0: opt("dc0"),
            }
        })
        .collect()
}

fn dims_and_seq() -> (StackDims, SeqDims) {
    let f = fixture();
    let dims = StackDims::new(size(&f, "input"), size(&f, "hidden"), size(&f, "layers")).expect("fixture dims");
    (dims, SeqDims::new(size(&f, "batch"), size(&f, "time")))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn fixture_has_the_documented_shape() {
    let (dims, seq) = dims_and_seq();
    assert_eq!((dims.input(), dims.hidden(), dims.layers()), (3, 5, 2));
    assert_eq!((seq.batch, seq.time), (2, 7));
    let cs = cases(dims);
    assert!(!cs[0].given && cs[1].given);
    assert!(cs[1].h0.iter().any(|&v| v != 0.0));
}

#[test]
fn f64_reference_reproduces_pytorch() {
    let (dims, seq) = dims_and_seq();
    for c in cases(dims) {
        let init = if c.given { InitState::new(&c.h0[..], &c.c0[..]) } else { InitState::zero() };
        let run = reference::stack_forward(dims, &c.params, &c.x, init, seq).unwrap();
        let (mut h_n, mut c_n) = (vec![0.0; c.h_n.len()], vec![0.0; c.c_n.len()]);
        run.final_state(&mut h_n, &mut c_n).unwrap();
        let n = &c.name;
        check_close(&format!("{n} out"), run.output(), &c.out, 1e-12, 1e-10).unwrap();
        check_close(&format!("{n} h_n"), &h_n, &c.h_n, 1e-12, 1e-10).unwrap();
        check_close(&format!("{n} c_n"), &c_n, &c.c_n, 1e-12, 1e-10).unwrap();
        let loss = dot(run.output(), &c.w_out) + dot(&h_n, &c.w_h) + dot(&c_n, &c.w_c);
        check_close(&format!("{n} loss"), &[loss], &[c.loss], 1e-12, 1e-10).unwrap();
        let mut g = vec![0.0; dims.param_len()];
        let (mut dx, mut dh0, mut dc0) = (vec![0.0; c.x.len()], vec![0.0; c.h0.len()], vec![0.0; c.c0.len()]);
        let dout = OutputGrads { dh_out: &c.w_out, dh_last: Some(&c.w_h), dc_last: Some(&c.w_c) };
        let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
        reference::stack_backward(&run, &mut g, di, dout, &c.x, &c.params).unwrap();
        for t in dims.tensors() {
            let r = t.offset..t.offset + t.len();
            check_close(&format!("{n} d{}", t.name), &g[r.clone()], &c.grads[r], 1e-12, 1e-10).unwrap();
        }
        check_close(&format!("{n} dx"), &dx, &c.dx, 1e-12, 1e-10).unwrap();
        if let (Some(w0), Some(wc)) = (&c.dh0, &c.dc0) {
            check_close(&format!("{n} dh0"), &dh0, w0, 1e-12, 1e-10).unwrap();
            check_close(&format!("{n} dc0"), &dc0, wc, 1e-12, 1e-10).unwrap();
        }
    }
}

#[test]
fn optimised_f32_path_reproduces_pytorch_on_every_tier() {
    let (dims, seq) = dims_and_seq();
    let f32s = |v: &[f64]| -> Vec<f32> { v.iter().map(|&x| x as f32).collect() };
    for c in cases(dims) {
        let (p, x, h0, c0) = (f32s(&c.params), f32s(&c.x), f32s(&c.h0), f32s(&c.c0));
        let (w_out, w_h, w_c) = (f32s(&c.w_out), f32s(&c.w_h), f32s(&c.w_c));
        for k in Kernels::all_supported() {
            let n = format!("{} {}", c.name, k.tier());
            let mut stack = LstmStack::new(dims);
            let init = if c.given { InitState::new(&h0[..], &c0[..]) } else { InitState::zero() };
            let out = stack.forward(&k, &x, init, &p, seq).unwrap().to_vec();
            let (mut h_n, mut c_n) = (vec![0.0f32; h0.len()], vec![0.0f32; c0.len()]);
            stack.final_state(&mut h_n, &mut c_n).unwrap();
            check_close(&format!("{n} out"), &out, &c.out, 1e-5, 1e-5).unwrap();
            check_close(&format!("{n} h_n"), &h_n, &c.h_n, 1e-5, 1e-5).unwrap();
            check_close(&format!("{n} c_n"), &c_n, &c.c_n, 1e-5, 1e-5).unwrap();
            let mut g = vec![0.0f32; dims.param_len()];
            let (mut dx, mut dh0, mut dc0) = (vec![0.0f32; x.len()], vec![0.0f32; h0.len()], vec![0.0f32; c0.len()]);
            let dout = OutputGrads { dh_out: &w_out, dh_last: Some(&w_h), dc_last: Some(&w_c) };
            let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
            stack.backward(&k, &mut g, di, dout, &x, &p).unwrap();
            for t in dims.tensors() {
                let r = t.offset..t.offset + t.len();
                check_close(&format!("{n} d{}", t.name), &g[r.clone()], &c.grads[r], 1e-5, 1e-4).unwrap();
            }
            check_close(&format!("{n} dx"), &dx, &c.dx, 1e-5, 1e-4).unwrap();
            if let (Some(w0), Some(wc)) = (&c.dh0, &c.dc0) {
                check_close(&format!("{n} dh0"), &dh0, w0, 1e-5, 1e-4).unwrap();
                check_close(&format!("{n} dc0"), &dc0, wc, 1e-5, 1e-4).unwrap();
            }
        }
    }
}
