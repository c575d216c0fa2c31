#!/usr/bin/env python3
"""Regenerates the cross-check fixtures of dram-data's tests (dev only; CI reads
the committed outputs and needs no Python).

- npy/*.npy: arrays written by numpy itself (format versions 1.0, 2.0, 3.0,
  <f8, and files our reader must reject: Fortran order, 1-D, big-endian, int).
- scipy_euler.json: quaternions (w, x, y, z) that scipy computes for BVH
  channel orders, read as *intrinsic* rotations (scipy's upper-case axes),
  which is the BVH convention R = R_a(alpha) R_b(beta) R_c(gamma).

Run from this directory: python3 make_fixtures.py (numpy, scipy).
"""
import json
import os

import numpy as np
from scipy.spatial.transform import Rotation

here = os.path.dirname(os.path.abspath(__file__))
npy = os.path.join(here, "npy")
os.makedirs(npy, exist_ok=True)
a = np.arange(6, dtype="<f4").reshape(2, 3) * 0.5
np.save(os.path.join(npy, "f4_v1.npy"), a)
np.save(os.path.join(npy, "f8_v1.npy"), a.astype("<f8"))
for v in [(2, 0), (3, 0)]:
    with open(os.path.join(npy, f"f4_v{v[0]}.npy"), "wb") as f:
        np.lib.format.write_array(f, a, version=v)
np.save(os.path.join(npy, "fortran.npy"), np.asfortranarray(np.arange(6, dtype="<f4").reshape(2, 3)))
np.save(os.path.join(npy, "one_d.npy"), np.arange(4, dtype="<f4"))
np.save(os.path.join(npy, "big_endian.npy"), a.astype(">f4"))
np.save(os.path.join(npy, "empty.npy"), np.zeros((0, 25), dtype="<f4"))
np.save(os.path.join(npy, "int.npy"), np.arange(6, dtype="<i4").reshape(2, 3))

rng = np.random.default_rng(2019)
cases = []
for order in ["ZXY", "XYZ", "YXZ", "ZYX", "YZX", "XZY", "ZY", "X"]:
    for _ in range(8):
        ang = rng.uniform(-180, 180, size=len(order)).round(4)
        q = Rotation.from_euler(order, ang, degrees=True).as_quat()  # x, y, z, w
        cases.append({"order": order, "degrees": ang.tolist(), "wxyz": [q[3], q[0], q[1], q[2]]})
with open(os.path.join(here, "scipy_euler.json"), "w") as f:
    json.dump(cases, f, indent=1)
