#!/usr/bin/env python3
"""How well can a model tell, from its inputs, that a response's cause has
just happened? (A developer-only check for issue 9; numpy and scikit-learn,
never a dependency of the product or of CI.)

The reaction score's lag-averaged response assumes the forecaster knows when
each cause happened. This script measures how visible the causes are in the
streams a dyadic model reads: a logistic regression on the interlocutor's
audio features of the last W frames (and the avatar's audio now and W/2
frames ago), trained on the dataset's train split, predicts per frame
whether a cause of an avatar nod (the `cause_time` of a `nod` event caused by
the interlocutor) lies in the last W frames, and the ROC AUC on the test
split is printed; the same for any phrase-final accent of the interlocutor.

Usage: cause_detectability.py DATASET [SECONDS]
  DATASET  a directory written by `dram import` (sessions/ and split.json)
  SECONDS  the window W in seconds (default 0.3)
"""
import json
import sys

import numpy as np
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score


def session(root, name, w):
    s = f"{root}/sessions/{name}"
    fps = json.load(open(f"{s}/meta.json"))["fps"]
    xh = np.load(f"{s}/human_audio.npy")
    xa = np.load(f"{s}/avatar_audio.npy")
    events = json.load(open(f"{s}/events.json"))["events"]
    t = len(xh)
    nod_cause = np.zeros(t, bool)
    accent = np.zeros(t, bool)
    for e in events:
        if e["person"] == "main-agent" and e["type"] == "nod" and e.get("cause") == "interlocutor":
            c = int(round(e["cause_time"] * fps))
            nod_cause[c:min(t, c + w)] = True
        if e["person"] == "interloctr" and e["type"] == "phrase_final_accent":
            c = int(round(e["time"] * fps))
            accent[c:min(t, c + w)] = True
    cols = [np.roll(xh, k, axis=0) for k in range(w)] + [xa, np.roll(xa, w // 2, axis=0)]
    x = np.concatenate(cols, 1)[w:]
    return x, nod_cause[w:], accent[w:]


def split(root, names, w):
    parts = [session(root, n, w) for n in names]
    return [np.concatenate([p[i] for p in parts]) for i in range(3)]


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 0.3
    sp = json.load(open(f"{root}/split.json"))
    fps = json.load(open(f"{root}/sessions/{sp['train'][0]}/meta.json"))["fps"]
    w = max(1, int(round(seconds * fps)))
    xtr, ntr, atr = split(root, sp["train"], w)
    xte, nte, ate = split(root, sp["test"], w)
    mu, sd = xtr.mean(0), xtr.std(0) + 1e-6
    xtr, xte = (xtr - mu) / sd, (xte - mu) / sd
    for what, ytr, yte in [("a nod's cause", ntr, nte), ("a phrase-final accent", atr, ate)]:
        m = LogisticRegression(max_iter=300).fit(xtr[::2], ytr[::2])
        auc = roc_auc_score(yte, m.predict_proba(xte)[:, 1])
        print(f"{what} in the last {w} frames ({w / fps:.2f} s): {yte.mean():.3f} of test frames, ROC AUC {auc:.3f}")


if __name__ == "__main__":
    main()
