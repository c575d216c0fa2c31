//! `dram synth --turn-shifts`: the share of posture shifts that start with
//! the person's own turns reaches the plan, the events and `synth.json`;
//! `dram import` of synthetic takes with a cut-off WAV, a BVH in metres,
//! a Z-up BVH or a stereo WAV; and of `dram features --csv` files beside
//! the WAVs.

mod common;

use common::{TINY_TRAINING, dram, ok};
use serde_json::Value;
use std::path::Path;

fn synth(out: &Path, extra: &[&str]) -> (Value, Value) {
    ok(dram().args(["synth", "--out"]).arg(out).args(["--sessions", "1", "--minutes", "4", "--seed", "2"]).args(extra));
    let read =
        |name: &str| -> Value { serde_json::from_str(&std::fs::read_to_string(out.join(name)).unwrap()).unwrap() };
    (read("synth.json"), read("synth_000_events.json"))
}

/// The avatar's own (not mirrored) shifts, and how many of them start 0-0.3 s
/// into one of its turns.
fn own_shifts_at_turns(ev: &Value) -> (usize, usize) {
    let of = |ty: &str, cause: &str| -> Vec<f64> {
        ev["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["person"] == "main-agent" && e["type"] == ty && e["cause"] == cause)
            .map(|e| e["time"].as_f64().unwrap())
            .collect()
    };
    let (turns, shifts) = (of("turn", "own"), of("posture_shift", "own"));
    let at = shifts.iter().filter(|&&s| turns.iter().any(|&t| s >= t && s <= t + 0.3 + 1e-9)).count();
    (shifts.len(), at)
}

#[test]
fn turn_shifts_tie_the_avatars_own_shifts_to_its_turns() {
    let dir = tempfile::tempdir().unwrap();
    let (cfg, ev) = synth(&dir.path().join("locked"), &["--turn-shifts", "1"]);
    assert_eq!(cfg["config"]["conversation"]["turn_shift_fraction"], 1.0);
    let (n, at) = own_shifts_at_turns(&ev);
    assert!(n >= 3, "{n} own shifts in 4 minutes");
    assert_eq!(at, n, "every own shift starts with a turn");
    // By default they come at random times, and synth.json is as before.
    let (cfg, ev) = synth(&dir.path().join("free"), &[]);
    assert!(cfg["config"]["conversation"].get("turn_shift_fraction").is_none());
    let (n, at) = own_shifts_at_turns(&ev);
    assert!(n >= 3 && at < n, "{at} of {n} own shifts at turns by default");
}

/// Runs `dram import` (log-energy features) of `raw` into `out`, which must
/// succeed; returns its stderr and the warning lines.
fn import_warnings(raw: &Path, out: &Path) -> (String, Vec<String>) {
    let o = dram().arg("import").arg(raw).arg("--out").arg(out).args(["--features", "log-energy"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    let warned = err.lines().filter(|l| l.contains("warning")).map(str::to_string).collect();
    (err, warned)
}

/// `dram import` of a take whose WAV's data chunk claims more bytes than the
/// file holds (a recording cut off) imports it, read to the end of the
/// file, and warns naming the file.
#[test]
fn import_warns_of_a_cut_off_wav() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(dram().args(["synth", "--out"]).arg(&raw).args(["--sessions", "2", "--minutes", "0.2", "--seed", "3"]));
    let wav = raw.join("synth_001_main-agent.wav");
    let mut bytes = std::fs::read(&wav).unwrap();
    let at = bytes.windows(4).position(|w| w == b"data").unwrap() + 4;
    let size = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
    bytes[at..at + 4].copy_from_slice(&(size + 3200).to_le_bytes());
    std::fs::write(&wav, &bytes).unwrap();
    let (err, warned) = import_warnings(&raw, &dir.path().join("data"));
    assert_eq!(warned.len(), 1, "{err}");
    assert!(
        warned[0].contains("synth_001_main-agent.wav") && warned[0].contains("more bytes than the file holds"),
        "{err}"
    );
}

/// Rewrites every `OFFSET` line (joints and End Sites) of a BVH file.
fn map_offsets(path: &Path, f: impl Fn([f64; 3]) -> [f64; 3]) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        match line.trim_start().strip_prefix("OFFSET") {
            Some(rest) => {
                let v: Vec<f64> = rest.split_whitespace().map(|x| x.parse().unwrap()).collect();
                let w = f([v[0], v[1], v[2]]);
                out.push_str(&format!("OFFSET {} {} {}\n", w[0], w[1], w[2]));
            }
            None => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    std::fs::write(path, out).unwrap();
}

/// `dram import` of a BVH in metres at the default `--cm-per-unit 1` (a
/// person 0.7 cm tall) and of a Z-up BVH without a root correction imports
/// them and warns, naming each file, what was measured and what to set.
#[test]
fn import_warns_of_a_skeleton_in_metres_or_z_up() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(dram().args(["synth", "--out"]).arg(&raw).args(["--sessions", "2", "--minutes", "0.2", "--seed", "3"]));
    let metres = raw.join("synth_001_main-agent.bvh");
    map_offsets(&metres, |v| v.map(|x| x * 0.01));
    let z_up = raw.join("synth_000_interloctr.bvh");
    map_offsets(&z_up, |[x, y, z]| [x, -z, y]);
    let (err, warned) = import_warnings(&raw, &dir.path().join("data"));
    assert_eq!(warned.len(), 2, "{err}");
    assert!(
        warned[0].contains("synth_000_interloctr.bvh")
            && warned[0].contains("likely a Z-up file")
            && warned[0].contains("export it Y-up, or with the root rotated by -90 degrees about X"),
        "{err}"
    );
    assert!(
        warned[1].contains("synth_001_main-agent.bvh")
            && warned[1].contains("measures 0.702 cm from the spine to the top of the head at --cm-per-unit 1")
            && warned[1].contains("set --cm-per-unit (100 for a file in metres"),
        "{err}"
    );
}

/// Rewrites the 16-bit mono WAV `wav` as 16-bit stereo: its samples on
/// channel 0, and on channel 1 the same (`copy`) or silence.
fn make_stereo(wav: &Path, copy: bool) {
    let w = dram_data::wav::read_mono(wav).unwrap();
    let frames = w.samples.iter().map(|s| {
        let s = (s * 32768.0).round().clamp(-32768.0, 32767.0) as i16;
        (s, if copy { s } else { 0 })
    });
    std::fs::write(wav, stereo16(w.sample_rate, w.samples.len(), frames)).unwrap();
}

/// A 16-bit stereo WAV of `len` sample frames (left, right).
fn stereo16(rate: u32, len: usize, frames: impl Iterator<Item = (i16, i16)>) -> Vec<u8> {
    let data_len = (4 * len) as u32;
    let mut v = b"RIFF".to_vec();
    v.extend_from_slice(&(36 + data_len).to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&16u32.to_le_bytes());
    v.extend_from_slice(&1u16.to_le_bytes());
    v.extend_from_slice(&2u16.to_le_bytes());
    v.extend_from_slice(&rate.to_le_bytes());
    v.extend_from_slice(&(4 * rate).to_le_bytes());
    v.extend_from_slice(&4u16.to_le_bytes());
    v.extend_from_slice(&16u16.to_le_bytes());
    v.extend_from_slice(b"data");
    v.extend_from_slice(&data_len.to_le_bytes());
    for (l, r) in frames {
        v.extend_from_slice(&l.to_le_bytes());
        v.extend_from_slice(&r.to_le_bytes());
    }
    v
}

/// `dram import` of a take with a stereo WAV: its eGeMAPS features are
/// those of the mean of the two channels, as the energy features and the
/// player read it. With the voice on both channels they equal the mono
/// file's to the bit; with silence on channel 1 they differ (channel 0
/// alone, as import read it before, would equal the mono file's). `dram
/// features` reads the same mix unless `--channel` picks one.
#[test]
fn import_reads_a_stereo_wav_as_the_mean_of_its_channels() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(dram().args(["synth", "--out"]).arg(&raw).args(["--sessions", "2", "--minutes", "0.2", "--seed", "3"]));
    let wav = "synth_000_interloctr.wav";
    let import = |src: &Path, name: &str| {
        let out = dir.path().join(name);
        let o = dram().arg("import").arg(src).arg("--out").arg(&out).args(["--features", "egemaps"]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{err}");
        assert!(!err.contains("warning"), "{err}");
        dram_data::npy::read(&out.join("sessions/synth_000/human_audio.npy")).unwrap().data
    };
    // Copies of the takes with the synthetic (16-bit mono) WAV made stereo.
    let variant = |name: &str, copy: bool| {
        let d = dir.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        for e in std::fs::read_dir(&raw).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
        }
        make_stereo(&d.join(wav), copy);
        d
    };
    let (both, silent) = (variant("both", true), variant("silent", false));
    let mono = import(&raw, "mono-out");
    // (Compared whole, not printed: a session's features are long.)
    assert!(import(&both, "both-out") == mono, "the same voice on both channels");
    assert!(import(&silent, "silent-out") != mono, "channel 1 silent: the mean is half the voice");
    let features = |src: &Path, args: &[&str], out: &str| {
        let o = dir.path().join(out);
        ok(dram().arg("features").arg("--wav").arg(src.join(wav)).arg("--out").arg(&o).args(args));
        dram_data::npy::read(&o).unwrap().data
    };
    let (mix, ch0) = (features(&silent, &[], "mix.npy"), features(&silent, &["--channel", "0"], "ch0.npy"));
    assert!(mix != ch0, "dram features reads the mix unless --channel picks one");
    assert!(ch0 == features(&raw, &[], "mono.npy"), "channel 0 alone is the mono voice");
}

/// Writes the mono 16-bit WAVs `left` and `right` (of one length) as the two
/// channels of `out`, sample for sample.
fn write_stereo(out: &Path, left: &Path, right: &Path) {
    let (l, r) = (dram_data::wav::read_mono(left).unwrap(), dram_data::wav::read_mono(right).unwrap());
    assert_eq!(l.samples.len(), r.samples.len());
    let i16s = |x: &f32| (x * 32768.0).round() as i16;
    let frames = l.samples.iter().zip(&r.samples).map(|(a, b)| (i16s(a), i16s(b)));
    std::fs::write(out, stereo16(l.sample_rate, l.samples.len(), frames)).unwrap();
}

/// The `rms` of each audio track of a player page, in order (avatar, then
/// interlocutor).
fn track_rms(page: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(page).unwrap();
    text.match_indices("\"rms\":")
        .map(|(i, m)| {
            let rest = &text[i + m.len()..];
            rest[..rest.find([',', '}']).unwrap()].parse().unwrap()
        })
        .collect()
}

/// Both people's voices on the two channels of one WAV (a lapel microphone
/// each). Named by `--avatar-channel 0 --human-channel 1` (or by the
/// manifest), the take imports to the eGeMAPS features of the two mono
/// recordings, bit for bit, and the player plays each person's channel (the
/// same track levels as from the mono recordings); without channels the
/// import is refused.
#[test]
fn import_reads_each_persons_channel_of_one_stereo_wav() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(dram().args(["synth", "--out"]).arg(&raw).args(["--sessions", "2", "--minutes", "0.2", "--seed", "3"]));
    let both = dir.path().join("synth_000_both.wav");
    write_stereo(&both, &raw.join("synth_000_main-agent.wav"), &raw.join("synth_000_interloctr.wav"));
    let manifest = |name: &str, channels: bool| {
        let mut take = serde_json::json!({
            "name": "synth_000",
            "avatar_bvh": raw.join("synth_000_main-agent.bvh"), "avatar_wav": &both,
            "human_bvh": raw.join("synth_000_interloctr.bvh"), "human_wav": &both,
            "events": raw.join("synth_000_events.json"),
        });
        if channels {
            take["avatar_wav_channel"] = 0.into();
            take["human_wav_channel"] = 1.into();
        }
        let p = dir.path().join(name);
        std::fs::write(&p, serde_json::json!({"takes": [take]}).to_string()).unwrap();
        p
    };
    let import = |src: &Path, name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        ok(dram().arg("import").arg(src).arg("--out").arg(&out).args(["--features", "egemaps"]).args(extra));
        out
    };
    let mono = import(&raw, "mono-out", &[]);
    let audio = |d: &Path, who: &str| {
        dram_data::npy::read(&d.join(format!("sessions/synth_000/{who}_audio.npy"))).unwrap().data
    };
    for shared in [
        import(&manifest("plain.json", false), "flags-out", &["--avatar-channel", "0", "--human-channel", "1"]),
        import(&manifest("channels.json", true), "manifest-out", &[]),
    ] {
        // (Compared whole, not printed: a session's features are long.)
        assert!(audio(&shared, "avatar") == audio(&mono, "avatar"), "the avatar's channel");
        assert!(audio(&shared, "human") == audio(&mono, "human"), "the interlocutor's channel");
    }
    let o = dram()
        .arg("import")
        .arg(manifest("plain.json", false))
        .arg("--out")
        .arg(dir.path().join("refused"))
        .args(["--features", "egemaps"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("same audio features") && err.contains("--human-channel"), "{err}");
    // The player plays each person's own channel.
    let model = dir.path().join("m.st");
    ok(dram()
        .args(["train", "--sessions"])
        .arg(&mono)
        .args(["--kind", "avatar_monadic"])
        .args(TINY_TRAINING)
        .arg("--out")
        .arg(&model));
    let render = |data: &Path, name: &str| {
        let page = dir.path().join(name);
        ok(dram()
            .args(["render", "--model"])
            .arg(&model)
            .arg("--session")
            .arg(data.join("sessions/synth_000"))
            .arg("--out")
            .arg(&page));
        track_rms(&page)
    };
    let want = render(&mono, "mono.html");
    assert_eq!(want.len(), 2, "{want:?}");
    assert_ne!(want[0], want[1]);
    assert_eq!(render(&dir.path().join("flags-out"), "shared.html"), want);
}

/// `dram features --csv` of every WAV of a synthetic set, written beside the
/// WAVs, is read by `dram import --features opensmile-csv`: its audio
/// features equal those `--features egemaps` computes, to the bit.
#[test]
fn import_reads_dram_features_csv_files() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(dram().args(["synth", "--out"]).arg(&raw).args(["--sessions", "2", "--minutes", "0.2", "--seed", "3"]));
    let mut wavs: Vec<_> = std::fs::read_dir(&raw)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "wav"))
        .collect();
    wavs.sort();
    assert_eq!(wavs.len(), 4, "{wavs:?}");
    for (i, w) in wavs.iter().enumerate() {
        let npy = dir.path().join(format!("{i}.npy"));
        ok(dram()
            .arg("features")
            .arg("--wav")
            .arg(w)
            .arg("--out")
            .arg(npy)
            .arg("--csv")
            .arg(w.with_extension("csv"))
            .args(["--fps", "30"]));
    }
    let import = |features: &str| {
        let out = dir.path().join(features);
        ok(dram().arg("import").arg(&raw).arg("--out").arg(&out).args(["--features", features, "--fps", "30"]));
        let mut audio = Vec::new();
        for s in ["synth_000", "synth_001"] {
            for a in ["avatar_audio.npy", "human_audio.npy"] {
                let m = dram_data::npy::read(&out.join("sessions").join(s).join(a)).unwrap();
                assert_eq!(m.cols, 25, "{s}/{a}");
                audio.push(m.data.iter().map(|v| v.to_bits()).collect::<Vec<u32>>());
            }
        }
        audio
    };
    let csv = import("opensmile-csv");
    // (Compared whole, not printed: a session's features are long.)
    assert!(csv == import("egemaps"), "the CSV's features are the extractor's");
}
