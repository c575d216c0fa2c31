#!/usr/bin/env python3
"""PyTorch fixtures of dram-model: MODEL.md's modules built in PyTorch, the
implementation we did not write, against which the Rust crate is checked.

For each of the 14 models (7 kinds x TCN/LSTM) at small sizes (a = 3, two
joints so p = 8; TCN C 4, K 2, L 2; LSTM H 4, 2 layers) it writes, under
crates/dram-model/tests/fixtures/:

  {kind}_{variant}.safetensors           the model: state_dict (f32) saved by
                                         safetensors.torch.save_file with
                                         metadata {"dram.config": json}
  {kind}_{variant}.expected.safetensors  a raw session (the four streams,
                                         [T, dim]), the teacher-forced
                                         prediction of frames 1..T-1 in
                                         normalised space ("out"), delta for
                                         DRAM, the loss of MODEL.md (metadata
                                         "loss") and the gradient of every
                                         parameter ("grad.{name}")

Weights and inputs are f32 values; the network runs in float64, so the
expected values carry no f32 rounding of their own.

    /path/to/python-with-torch crates/dram-model/scripts/torch_fixtures.py
    /path/to/python-with-torch crates/dram-model/scripts/torch_fixtures.py --check DIR

`--check DIR` loads every model file in DIR (written by the Rust crate, e.g.
by `dram train`, or by the test `rust_files_load_into_pytorch_modules` with
DRAM_FIXTURE_OUT=DIR) into the PyTorch module with load_state_dict(strict=True)
and prints its loss on the fixture session. torch is never needed by CI.
"""

import argparse
import json
import os
import pathlib
import sys
import tempfile

import torch
import torch.nn as nn
import torch.nn.functional as F
from safetensors.torch import load_file, save_file
from safetensors import safe_open

A, J, T_FRAMES = 3, 2, 12
P = 4 * J
TCN = dict(C=4, K=2, L=2)
LSTM = dict(H=4, layers=2)
SEED = 20191014
KINDS = ["avatar_audio", "avatar_monadic", "human_audio", "human_monadic", "early_fusion", "dram_no_attention", "dram"]
OUT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures"


class Block(nn.Module):
    def __init__(self, d_in, c, k, dilation):
        super().__init__()
        self.pad = (k - 1) * dilation
        self.conv1 = nn.Conv1d(d_in, c, k, dilation=dilation)
        self.conv2 = nn.Conv1d(c, c, k, dilation=dilation)
        self.downsample = nn.Conv1d(d_in, c, 1) if d_in != c else None

    def forward(self, x):  # x: [B, d_in, T]
        h1 = F.relu(self.conv1(F.pad(x, (self.pad, 0))))
        h2 = F.relu(self.conv2(F.pad(h1, (self.pad, 0))))
        res = x if self.downsample is None else self.downsample(x)
        return F.relu(h2 + res)


class TcnNet(nn.Module):
    def __init__(self, d_in, p, C, K, L):
        super().__init__()
        blocks, din = [], d_in
        for b in range(L):
            blocks.append(Block(din, C, K, 2 ** b))
            din = C
        self.blocks = nn.ModuleList(blocks)
        self.head = nn.Linear(C, p)

    def forward(self, u):  # u: [B, T, d_in]
        h = u.transpose(1, 2)
        for b in self.blocks:
            h = b(h)
        return self.head(h.transpose(1, 2))


class LstmNet(nn.Module):
    def __init__(self, d_in, p, H, layers):
        super().__init__()
        self.lstm = nn.LSTM(d_in, H, num_layers=layers, batch_first=True)
        self.head = nn.Linear(H, p)

    def forward(self, u):
        h, _ = self.lstm(u)
        return self.head(h)


class Stats(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.register_buffer("mean", torch.zeros(d))
        self.register_buffer("std", torch.ones(d))


class Norm(nn.Module):
    def __init__(self):
        super().__init__()
        self.avatar_audio = Stats(A)
        self.avatar_pose = Stats(P)
        self.human_audio = Stats(A)
        self.human_pose = Stats(P)


class Dram(nn.Module):
    """One of MODEL.md's seven kinds; inputs are the four normalised streams [B, T, dim] of frames t-1."""

    def __init__(self, kind, variant):
        super().__init__()
        self.kind = kind
        mk = (lambda d: TcnNet(d, P, **TCN)) if variant == "tcn" else (lambda d: LstmNet(d, P, **LSTM))
        if kind in ("dram", "dram_no_attention"):
            self.monadic = mk(A + P)
            self.dyadic = mk(A + 2 * P)
        else:
            d = {"avatar_audio": A, "human_audio": A, "avatar_monadic": A + P, "human_monadic": A + P, "early_fusion": 2 * (A + P)}[kind]
            self.net = mk(d)
        self.norm = Norm()

    def forward(self, x, y, xh, yh):
        k = self.kind
        if k == "avatar_audio":
            return self.net(x), None
        if k == "avatar_monadic":
            return self.net(torch.cat([x, y], -1)), None
        if k == "human_audio":
            return self.net(xh), None
        if k == "human_monadic":
            return self.net(torch.cat([xh, yh], -1)), None
        if k == "early_fusion":
            return self.net(torch.cat([xh, yh, x, y], -1)), None
        zm = self.monadic(torch.cat([x, y], -1))
        zd = self.dyadic(torch.cat([xh, yh, zm], -1))
        if k == "dram_no_attention":
            return zd, None
        delta = torch.tanh(torch.abs(zd - zm))
        return (1 - delta) * zm + delta * zd, delta

    def normalised_session(self, s):
        n = self.norm
        f = lambda v, st: (v - st.mean) / st.std
        return f(s["avatar_audio"], n.avatar_audio), f(s["avatar_pose"], n.avatar_pose), f(s["human_audio"], n.human_audio), f(s["human_pose"], n.human_pose)

    def session_loss(self, s):
        """MODEL.md's teacher-forced loss over a whole session (batch 1, frames 1..T-1)."""
        x, y, xh, yh = self.normalised_session(s)
        out, delta = self(x[None, :-1], y[None, :-1], xh[None, :-1], yh[None, :-1])
        loss = ((out - y[None, 1:]) ** 2).mean()
        return loss, out[0], None if delta is None else delta[0]


def config(kind, variant):
    c = {"kind": kind, "variant": variant, "a": A, "p": P}
    c.update({"C": TCN["C"], "K": TCN["K"], "L": TCN["L"]} if variant == "tcn" else {"H": LSTM["H"], "layers": LSTM["layers"]})
    c.update({"fps": 30, "joints": [f"joint{j}" for j in range(J)]})
    return c


def f32(t):
    return t.to(torch.float32).to(torch.float64)


def session(gen):
    s = {}
    for name, d in [("avatar_audio", A), ("avatar_pose", P), ("human_audio", A), ("human_pose", P)]:
        s[name] = f32(torch.randn(T_FRAMES, d, generator=gen, dtype=torch.float64))
    return s


def atomic_save(tensors, path, metadata):
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name)
    os.close(fd)
    save_file(tensors, tmp, metadata=metadata)
    os.replace(tmp, path)
    os.chmod(path, 0o644)


def generate():
    OUT.mkdir(parents=True, exist_ok=True)
    for variant in ["tcn", "lstm"]:
        for i, kind in enumerate(KINDS):
            gen = torch.Generator().manual_seed(SEED + 100 * i + (0 if variant == "tcn" else 7))
            m = Dram(kind, variant).double()
            with torch.no_grad():
                for name, t in m.named_parameters():
                    t.copy_(f32(0.4 * torch.randn(t.shape, generator=gen, dtype=torch.float64)))
                for st in [m.norm.avatar_audio, m.norm.avatar_pose, m.norm.human_audio, m.norm.human_pose]:
                    st.mean.copy_(f32(0.3 * torch.randn(st.mean.shape, generator=gen, dtype=torch.float64)))
                    st.std.copy_(f32(0.5 + torch.rand(st.std.shape, generator=gen, dtype=torch.float64)))
            s = session(gen)
            loss, out, delta = m.session_loss(s)
            m.zero_grad()
            loss.backward()
            stem = f"{kind}_{variant}"
            sd = {k: v.to(torch.float32).contiguous() for k, v in m.state_dict().items()}
            atomic_save(sd, OUT / f"{stem}.safetensors", {"dram.config": json.dumps(config(kind, variant))})
            exp = {k: v.to(torch.float32).contiguous() for k, v in s.items()}
            exp["out"] = out.detach().to(torch.float32).contiguous()
            if delta is not None:
                exp["delta"] = delta.detach().to(torch.float32).contiguous()
            for name, t in m.named_parameters():
                exp[f"grad.{name}"] = t.grad.to(torch.float32).contiguous()
            atomic_save(exp, OUT / f"{stem}.expected.safetensors", {"loss": repr(loss.item()), "torch": torch.__version__})
            print(f"{stem}: loss {loss.item():.6f}, {sum(p.numel() for p in m.parameters())} parameters")


def check(dirname):
    ok = True
    for path in sorted(pathlib.Path(dirname).glob("*.safetensors")):
        if path.name.endswith(".expected.safetensors"):
            continue
        with safe_open(str(path), "pt") as f:
            cfg = json.loads(f.metadata()["dram.config"])
        m = Dram(cfg["kind"], cfg["variant"]).double()
        sd = {k: v.double() for k, v in load_file(str(path)).items()}
        try:
            m.load_state_dict(sd, strict=True)
        except RuntimeError as e:
            print(f"{path.name}: load_state_dict(strict=True) FAILED: {e}")
            ok = False
            continue
        exp = OUT / f"{cfg['kind']}_{cfg['variant']}.expected.safetensors"
        s = {k: v.double() for k, v in load_file(str(exp)).items() if not k.startswith("grad.") and k not in ("out", "delta")}
        loss, _, _ = m.session_loss(s)
        print(f"{path.name}: strict load ok, loss on the fixture session {loss.item():.6f}")
    return ok


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", metavar="DIR", help="load Rust-written model files from DIR with strict=True")
    a = ap.parse_args()
    if a.check:
        sys.exit(0 if check(a.check) else 1)
    torch.manual_seed(SEED)
    generate()
