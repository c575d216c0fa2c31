#!/usr/bin/env python3
"""Writes the PyTorch fixture of dram-lstm: tests/fixtures/torch_lstm.json.

A seeded `torch.nn.LSTM(3, 5, num_layers=2, batch_first=True)` (gate order
i, f, g, o) runs a batch of 2 sequences of 7 frames, once from the zero state
and once from a given `(h0, c0)`. The loss is a fixed linear functional of
every output:

    loss = sum(out * w_out) + sum(h_n * w_h) + sum(c_n * w_c)

and the fixture holds the weights, inputs, outputs, the final state, and the
gradients of the loss with respect to every parameter, the input and the
initial state. Every input is an f32 value (so Rust reads it exactly); the
network runs in float64, so the expected values carry no f32 rounding.

Run from anywhere (torch is needed here only, never by the Rust tests):

    pip install torch
    python3 crates/dram-lstm/scripts/torch_fixture.py

The output is deterministic for a given torch version; the file is written
atomically (temporary file in the same directory, then rename).
"""

import json
import os
import pathlib
import tempfile

import torch

D_IN, HIDDEN, LAYERS, BATCH, TIME = 3, 5, 2, 2, 7
SEED = 20191014  # ICMI 2019


def f32(t):
    """The tensor rounded to f32 values, as float64."""
    return t.to(torch.float32).to(torch.float64)


def flat(t):
    return [float(v) for v in t.detach().reshape(-1).tolist()]


def case(name, given, gen):
    lstm = torch.nn.LSTM(D_IN, HIDDEN, num_layers=LAYERS, batch_first=True)
    with torch.no_grad():
        for p in lstm.parameters():
            p.copy_(f32(p))
    lstm = lstm.double()
    x = f32(torch.randn(BATCH, TIME, D_IN, generator=gen)).requires_grad_()
    shape0 = (LAYERS, BATCH, HIDDEN)
    if given:
        h0 = f32(torch.randn(*shape0, generator=gen)).requires_grad_()
        c0 = f32(torch.randn(*shape0, generator=gen)).requires_grad_()
        out, (h_n, c_n) = lstm(x, (h0, c0))
    else:
        h0 = torch.zeros(*shape0, dtype=torch.float64, requires_grad=True)
        c0 = torch.zeros(*shape0, dtype=torch.float64, requires_grad=True)
        out, (h_n, c_n) = lstm(x)
    w_out = f32(torch.randn(BATCH, TIME, HIDDEN, generator=gen))
    w_h = f32(torch.randn(*shape0, generator=gen))
    w_c = f32(torch.randn(*shape0, generator=gen))
    loss = (out * w_out).sum() + (h_n * w_h).sum() + (c_n * w_c).sum()
    loss.backward()
    names = [n for n, _ in lstm.named_parameters()]
    assert names == [
        f"{kind}_{io}_l{k}" for k in range(LAYERS) for kind, io in
        [("weight", "ih"), ("weight", "hh"), ("bias", "ih"), ("bias", "hh")]
    ], names
    return {
        "name": name,
        "given_init": given,
        "params": {n: {"shape": list(p.shape), "data": flat(p)} for n, p in lstm.named_parameters()},
        "x": flat(x),
        "h0": flat(h0),
        "c0": flat(c0),
        "w_out": flat(w_out),
        "w_h": flat(w_h),
        "w_c": flat(w_c),
        "out": flat(out),
        "h_n": flat(h_n),
        "c_n": flat(c_n),
        "loss": loss.item(),
        "grads": {n: flat(p.grad) for n, p in lstm.named_parameters()},
        "dx": flat(x.grad),
        "dh0": flat(h0.grad) if given else None,
        "dc0": flat(c0.grad) if given else None,
    }


def main():
    torch.manual_seed(SEED)
    gen = torch.Generator().manual_seed(SEED)
    fixture = {
        "what": "torch.nn.LSTM fixture of dram-lstm (scripts/torch_fixture.py)",
        "torch": torch.__version__,
        "input": D_IN,
        "hidden": HIDDEN,
        "layers": LAYERS,
        "batch": BATCH,
        "time": TIME,
        "layout": "batch_first [B, T, F]; states [layers, B, H]; row-major",
        "cases": [case("zero_init", False, gen), case("given_init", True, gen)],
    }
    out_dir = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures"
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / "torch_lstm.json"
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=".torch_lstm.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(fixture, f, indent=None, separators=(",", ":"))
        f.write("\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, target)
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
