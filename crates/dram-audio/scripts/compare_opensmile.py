#!/usr/bin/env python3
"""Cross-check dram-audio's 25 LLDs against openSMILE's eGeMAPSv02 LLDs.

A developer-only check: openSMILE (PyPI package ``opensmile``, research /
non-commercial licence) is never a dependency of the product or of CI. We
only run its published feature set as a black box and compare numbers; no
openSMILE code or configuration is read or copied.

What it does
------------
1. Speaks test sentences with ``espeak-ng`` (several voices) and converts
   them with ``sox`` to 16 kHz, 16-bit mono WAV.
2. Runs openSMILE (``FeatureSet.eGeMAPSv02``, ``FeatureLevel.LowLevelDescriptors``)
   and dram-audio (``cargo run --release -p dram-audio --example egemaps``,
   native 100 Hz frames) on each file.
3. Pairs frames by what they describe and computes, per LLD, the Pearson
   correlation over the frames defined below. Both tools put frame ``k`` at
   ``k * 10 ms`` (openSMILE's ``start``, our timestamp ``k / 100``), and both
   centre their 20 ms spectral window 10 ms after it, so the spectral LLDs
   pair row ``k`` with row ``k``. Our 60 ms pitch window shares that centre;
   openSMILE's starts at the frame start (its centre is 30 ms after it), so
   for the LLDs computed from it (F0, HNR, H1-H2, H1-A3, and the voicing
   decision) openSMILE's row ``j`` is paired with our row ``j + 2``
   (``PITCH_LAG``; the lag at which F0 correlation and voicing agreement peak,
   printed by ``--lags``). All other LLDs pair row ``k`` with row ``k``.
4. Prints the table (also as Markdown with ``--markdown``), and checks both
   tools against the known answers of synthetic vowels (impulse train through
   formant resonators: formant frequencies, bandwidths and harmonic levels
   are known analytically).

Frames used for each correlation
--------------------------------
- Loudness .. mfcc4 (the 10 spectral LLDs): every paired frame.
- F0semitoneFrom27.5Hz: frames both call voiced (F0 > 0); "voicing
  agreement" is the fraction of paired frames on which both agree (pitch
  pairing).
- jitter, shimmer, HNR, H1-H2, H1-A3: frames where both values are non-zero.
- F1..F3 frequency, bandwidth, amplitude: frames both call voiced where
  both values are non-zero (openSMILE also reports formants on unvoiced
  frames and -201 for their amplitudes there; dram-audio reports 0 when
  unvoiced, the convention of the paper).

Fixture
-------
``--write-fixture DIR`` also writes ``DIR/speech16k.wav`` (two voices, about
8 s, 16 kHz mono 16-bit) and ``DIR/speech16k_opensmile.csv`` (openSMILE's
LLDs of that file: column ``start`` in seconds, then the 25 LLDs in
openSMILE's names and order, which is dram-audio's order). The Rust test
``tests/opensmile_fixture.rs`` recomputes the correlations from these two
files without openSMILE.

Usage
-----
    pip install opensmile        # developer machine only
    apt-get install espeak-ng sox
    python3 crates/dram-audio/scripts/compare_opensmile.py [--markdown]
        [--write-fixture crates/dram-audio/tests/fixtures] [--workdir /tmp/x]
        [--lags] [--explain-slopes] [--bin target/release/examples/egemaps]
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

LLD = [
    "Loudness", "alphaRatio", "hammarbergIndex", "slope0-500", "slope500-1500",
    "spectralFlux", "mfcc1", "mfcc2", "mfcc3", "mfcc4",
    "F0semitoneFrom27.5Hz", "jitterLocal", "shimmerLocaldB", "HNRdBACF",
    "logRelF0-H1-H2", "logRelF0-H1-A3",
    "F1frequency", "F1bandwidth", "F1amplitudeLogRelF0",
    "F2frequency", "F2bandwidth", "F2amplitudeLogRelF0",
    "F3frequency", "F3bandwidth", "F3amplitudeLogRelF0",
]

SENTENCES = [
    "The quick brown fox jumps over the lazy dog.",
    "Where were you going so early this morning, and why did nobody tell me?",
    "Seven silver spoons were lying on the wooden table by the window.",
    "I really think we should talk about this before it is too late.",
    "Please call Stella and ask her to bring these things with her from the store.",
    "Oh no, that is absolutely wonderful news, I can hardly believe it!",
    "A large rainbow appeared over the hills after the heavy summer rain.",
    "Could you tell me how to get to the nearest railway station?",
]

VOICES = ["en-us", "en+f3", "en-gb+m3", "en+f2", "en-us+m5", "en+f4"]

FIXTURE_PARTS = [
    ("en-us", "Where were you going so early this morning, and why did nobody tell me?"),
    ("en+f3", "Oh no, that is absolutely wonderful news, I can hardly believe it!"),
]


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def speak(voice, text, out_wav, tmpdir, pitch=None):
    raw = os.path.join(tmpdir, "raw.wav")
    cmd = ["espeak-ng", "-v", voice, "-w", raw]
    if pitch is not None:
        cmd += ["-p", str(pitch)]
    run(cmd + [text])
    run(["sox", raw, "-r", "16000", "-b", "16", "-c", "1", out_wav])


def concat(parts, out_wav):
    run(["sox"] + parts + [out_wav])


def opensmile_lld(wav):
    import opensmile

    smile = opensmile.Smile(
        feature_set=opensmile.FeatureSet.eGeMAPSv02,
        feature_level=opensmile.FeatureLevel.LowLevelDescriptors,
    )
    df = smile.process_file(wav)
    start = np.array([t.total_seconds() for t in df.index.get_level_values("start")])
    return start, df.to_numpy(dtype=np.float64), list(df.columns)


def ours_lld(wav, bin_path, tmpdir):
    out = os.path.join(tmpdir, "ours.csv")
    if bin_path:
        run([bin_path, wav, out, "100"])
    else:
        run(["cargo", "run", "--quiet", "--release", "-p", "dram-audio", "--example", "egemaps", "--", wav, out, "100"])
    data = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
    return data[:, 0], data[:, 1:]


PITCH_LAG = 2
# LLDs that openSMILE computes from its 60 ms pitch window.
PITCH_WINDOW_LLDS = [10, 13, 14, 15]


def pair(t_ref, ref, t_ours, ours, lag=0):
    """Rows of both: openSMILE's row at 10 ms index j with ours at j + lag."""
    k = np.round(t_ref * 100.0).astype(int)
    ko = np.round(t_ours * 100.0).astype(int)
    index = {v: i for i, v in enumerate(ko)}
    keep = [(i, index[v + lag]) for i, v in enumerate(k) if v + lag in index]
    a = np.array([i for i, _ in keep], dtype=int)
    b = np.array([j for _, j in keep], dtype=int)
    return ref[a], ours[b]


def pair_both(t_ref, ref, t_ours, ours):
    """The paired matrices: spectral pairing, and pitch-window pairing."""
    return pair(t_ref, ref, t_ours, ours, 0), pair(t_ref, ref, t_ours, ours, PITCH_LAG)


def pearson(x, y):
    if len(x) < 3 or np.std(x) == 0 or np.std(y) == 0:
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])


def metrics(plain, pitch):
    """Per-LLD Pearson r and frame counts, plus voicing agreement.

    ``plain`` and ``pitch`` are the (ref, ours) pairs of ``pair_both``.
    """
    res = {}
    for d, name in enumerate(LLD):
        ref, ours = pitch if d in PITCH_WINDOW_LLDS else plain
        both_v = (ref[:, 10] > 0) & (ours[:, 10] > 0)
        if d < 10:
            m = np.ones(len(ref), dtype=bool)
        elif d == 10:
            m = both_v
        elif d < 16:
            m = (ref[:, d] != 0) & (ours[:, d] != 0)
        else:
            m = both_v & (ref[:, d] != 0) & (ours[:, d] != 0) & (ref[:, d] > -200)
        res[name] = (pearson(ref[m, d], ours[m, d]), int(m.sum()))
    ref, ours = pitch
    res["voicing agreement"] = (float(np.mean((ref[:, 10] > 0) == (ours[:, 10] > 0))), len(ref))
    return res


def lag_profile(pairs_by_lag):
    """Per LLD, r at each lag (diagnostic for the pairing)."""
    out = {}
    for lag, (ref, ours) in pairs_by_lag.items():
        both_v = (ref[:, 10] > 0) & (ours[:, 10] > 0)
        for d, name in enumerate(LLD):
            if d < 10:
                m = np.ones(len(ref), dtype=bool)
            else:
                m = both_v & (ref[:, d] != 0) & (ours[:, d] != 0) & (ref[:, d] > -200)
            out.setdefault(name, {})[lag] = pearson(ref[m, d], ours[m, d])
        out.setdefault("voicing agreement", {})[lag] = float(np.mean((ref[:, 10] > 0) == (ours[:, 10] > 0)))
    return out


def table(res, markdown):
    lines = []
    if markdown:
        lines.append("| LLD | Pearson r | frames |")
        lines.append("|---|---|---|")
        for k, (r, n) in res.items():
            lines.append(f"| {k} | {r:.3f} | {n} |")
    else:
        for k, (r, n) in res.items():
            lines.append(f"{k:24s} {r:7.3f}  ({n} frames)")
    return "\n".join(lines)


SYNTH_VOWELS = [
    # name, F0 (Hz), (formant Hz, bandwidth Hz) x 4
    ("a", 120.0, [(700, 80), (1220, 90), (2600, 120), (3500, 200)]),
    ("i", 200.0, [(300, 60), (2300, 100), (3000, 150), (3700, 200)]),
    ("u", 110.0, [(350, 70), (800, 80), (2300, 120), (3300, 200)]),
]
FS = 16000


def vowel_response(f, forms):
    """|H(f)| of the synthesiser below (glottal 2 poles, resonators, lip radiation)."""
    z = np.exp(1j * 2 * np.pi * np.asarray(f, dtype=float) / FS)
    h = (1 - 1 / z) / (1 - 0.98 / z) ** 2
    for ff, b in forms:
        r = np.exp(-np.pi * b / FS)
        c = 2 * r * np.cos(2 * np.pi * ff / FS)
        h = h * (1 - c + r * r) / (1 - c / z + r * r / z ** 2)
    return np.abs(h)


def synth_vowel(f0, forms, seconds=1.0):
    from scipy.signal import lfilter

    n = int(seconds * FS)
    x = np.zeros(n)
    t = 0.0
    while t < n:
        x[int(t)] = 1.0
        t += FS / f0
    x = lfilter([1], [1, -0.98], lfilter([1], [1, -0.98], x))
    for f, b in forms:
        r = np.exp(-np.pi * b / FS)
        c = 2 * r * np.cos(2 * np.pi * f / FS)
        x = lfilter([1 - c + r * r], [1, -c, r * r], x)
    x = lfilter([1, -1], [1], x)
    return x / np.abs(x).max() * 0.5


def synthetic_check(tmp, bin_path):
    """Both tools against analytically known formants and harmonic levels."""
    import scipy.io.wavfile as wf

    print("\nsynthetic vowels (median over voiced frames): truth | openSMILE | dram-audio")
    for name, f0, forms in SYNTH_VOWELS:
        wav = os.path.join(tmp, f"vowel_{name}.wav")
        wf.write(wav, FS, (synth_vowel(f0, forms) * 32767).astype(np.int16))
        _, ref, _ = opensmile_lld(wav)
        _, ours = ours_lld(wav, bin_path, tmp)
        db = lambda f: 20 * np.log10(vowel_response(f, forms))
        h3 = round(forms[2][0] / f0)
        truth = {
            "F1 F2 F3 (Hz)": [f for f, _ in forms[:3]],
            "bandwidths (Hz)": [b for _, b in forms[:3]],
            "H1-H2, H1-A3 (dB)": [db(f0) - db(2 * f0), db(f0) - max(db(h * f0) for h in (h3 - 1, h3, h3 + 1))],
            "F1-F3 amplitude rel. H1 (dB)": [db(max(1, round(f / f0)) * f0) - db(f0) for f, _ in forms[:3]],
        }
        cols = {"F1 F2 F3 (Hz)": [16, 19, 22], "bandwidths (Hz)": [17, 20, 23],
                "H1-H2, H1-A3 (dB)": [14, 15], "F1-F3 amplitude rel. H1 (dB)": [18, 21, 24]}
        vr, vo = ref[:, 10] > 0, ours[:, 10] > 0
        print(f"/{name}/ F0 {f0:.0f} Hz")
        for k, c in cols.items():
            fmt = lambda v: " ".join(f"{x:7.1f}" for x in v)
            print(f"  {k:30s} {fmt(truth[k])} | {fmt(np.median(ref[vr][:, c], 0))} | {fmt(np.median(ours[vo][:, c], 0))}")


def explain_slopes(wavs):
    """Why slope0-500 / slope500-1500 cannot reach r >= 0.95.

    On the same spectrum (20 ms Hamming frames at 10 ms, 512-point FFT, no
    DC removal), compares openSMILE's slopes with (a) the least-squares
    slope of 10 log10 P against frequency, the paper's definition, and (b)
    the same formula with both means taken over n - 1 instead of n points.
    (b) reproduces openSMILE to r ~ 0.9999: its slopes carry a term
    proportional to the band's mean level, which (a) by definition does not.
    """
    import scipy.io.wavfile as wf

    def fits(db, f):
        n = len(f)
        ls = ((f - f.mean())[None, :] * (db - db.mean(1, keepdims=True))).sum(1) / ((f - f.mean()) ** 2).sum()
        fm, ym = f.sum() / (n - 1), db.sum(1) / (n - 1)
        nm1 = ((f[None, :] * db).sum(1) - (n - 1) * fm * ym) / ((f ** 2).sum() - (n - 1) * fm ** 2)
        return ls, nm1

    def sma3(v):
        return np.array([v[max(0, i - 1):i + 2].mean() for i in range(len(v))])

    acc = {k: ([], []) for k in ("A ls", "A n-1", "B ls", "B n-1")}
    for wav in wavs:
        _, ref, _ = opensmile_lld(wav)
        _, x = wf.read(wav)
        x = x.astype(np.float64) / 32768.0
        m = min(len(ref), (len(x) - 320) // 160 + 1)
        frames = np.stack([x[k * 160:k * 160 + 320] for k in range(m)])
        p = np.abs(np.fft.rfft(frames * np.hamming(320), 512, axis=1)) ** 2
        db = 10 * np.log10(np.maximum(p, 1e-12))
        for band, (lo, hi, col) in {"A": (0, 16, 3), "B": (16, 48, 4)}.items():
            f = np.arange(lo, hi + 1) * 31.25
            ls, nm1 = fits(db[:, lo:hi + 1], f)
            for name, v in (("ls", ls), ("n-1", nm1)):
                acc[f"{band} {name}"][0].append(ref[:m, col])
                acc[f"{band} {name}"][1].append(sma3(v))
    print("\nspectral slopes, openSMILE vs formulas on the same spectrum (no DC removal):")
    for k, (a, b) in acc.items():
        print(f"  slope{'0-500' if k[0] == 'A' else '500-1500'} {k[2:]:4s}: r = {pearson(np.concatenate(a), np.concatenate(b)):.4f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", help="keep generated WAVs here (default: a temp dir)")
    ap.add_argument("--bin", help="path of the built egemaps example (default: cargo run)")
    ap.add_argument("--write-fixture", metavar="DIR")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--quick", action="store_true", help="only the first 3 sentences")
    ap.add_argument("--lags", action="store_true", help="print r at pairing lags -3..3")
    ap.add_argument("--explain-slopes", action="store_true", help="show what openSMILE's slopes are")
    args = ap.parse_args()

    tmp = tempfile.mkdtemp(prefix="dram-opensmile-")
    work = args.workdir or tmp
    os.makedirs(work, exist_ok=True)

    lags = range(-3, 4)
    by_lag = {lag: ([], []) for lag in lags}
    sentences = SENTENCES[:3] if args.quick else SENTENCES
    for vi, voice in enumerate(VOICES):
        for si, text in enumerate(sentences):
            wav = os.path.join(work, f"v{vi}_s{si}.wav")
            if not os.path.exists(wav):
                speak(voice, text, wav, tmp)
            t_ref, ref, _ = opensmile_lld(wav)
            t_o, ours = ours_lld(wav, args.bin, tmp)
            for lag in lags:
                r, o = pair(t_ref, ref, t_o, ours, lag)
                by_lag[lag][0].append(r)
                by_lag[lag][1].append(o)
    cat = {lag: (np.concatenate(a), np.concatenate(b)) for lag, (a, b) in by_lag.items()}
    print(f"development set: {len(VOICES)} voices x {len(sentences)} sentences, {len(cat[0][0])} frames")
    print(table(metrics(cat[0], cat[PITCH_LAG]), args.markdown))
    if args.lags:
        print("\nr by lag (our row = openSMILE row + lag):")
        for name, row in lag_profile(cat).items():
            print(f"{name:24s} " + " ".join(f"{lag:+d}:{v:6.3f}" for lag, v in row.items()))
    synthetic_check(tmp, args.bin)
    if args.explain_slopes:
        explain_slopes([os.path.join(work, f"v{vi}_s{si}.wav") for vi in range(len(VOICES)) for si in range(len(sentences))])

    if args.write_fixture:
        d = args.write_fixture
        os.makedirs(d, exist_ok=True)
        parts = []
        for i, (voice, text) in enumerate(FIXTURE_PARTS):
            p = os.path.join(tmp, f"fix{i}.wav")
            speak(voice, text, p, tmp)
            parts.append(p)
        wav = os.path.join(d, "speech16k.wav")
        concat(parts, wav)
        t_ref, ref, cols = opensmile_lld(wav)
        header = "start," + ",".join(cols)
        np.savetxt(
            os.path.join(d, "speech16k_opensmile.csv"),
            np.column_stack([t_ref, ref]),
            delimiter=",",
            header=header,
            comments="",
            fmt="%.9g",
        )
        t_o, ours = ours_lld(wav, args.bin, tmp)
        plain, pitch = pair_both(t_ref, ref, t_o, ours)
        print(f"\nfixture {wav}: {os.path.getsize(wav)} bytes, {len(plain[0])} frames")
        print(table(metrics(plain, pitch), args.markdown))
    return 0


if __name__ == "__main__":
    sys.exit(main())
