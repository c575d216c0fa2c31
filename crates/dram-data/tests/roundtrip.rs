//! End-to-end: generate synthetic conversations, import them into feature
//! sessions, check the planted behaviour is in the imported data, write
//! forecasts back to BVH and re-import them, and check the strict errors.

use std::path::{Path, PathBuf};

use dram_data::bvh;
use dram_data::events::{EventType, Role};
use dram_data::featurize::{AudioFeaturizer, LogEnergy, OpenSmileCsv};
use dram_data::fk::positions;
use dram_data::import::{ImportOptions, ImportSource, import_dataset};
use dram_data::manifest::{Take, manifest_json};
use dram_data::quat::{norm3, sub3};
use dram_data::retarget::{ModelBvhOptions, model_bvh};
use dram_data::session::read_session;
use dram_data::split::read_split;
use dram_data::synth::{SynthConfig, generate};

fn synth(dir: &Path, sessions: usize, minutes: f64, seed: u64) -> PathBuf {
    let out = dir.join(format!("synth-{seed}-{sessions}"));
    let cfg = SynthConfig { seed, sessions, minutes, ..SynthConfig::default() };
    let r = generate(&cfg, &out).unwrap();
    assert_eq!(r.takes.len(), sessions);
    out
}

fn import(
    src: ImportSource,
    out: &Path,
    f: &dyn AudioFeaturizer,
) -> Result<dram_data::import::ImportReport, dram_data::DataError> {
    let opts = ImportOptions::new(src, out);
    import_dataset(&opts, f)
}

/// Head pitch (degrees, forward positive) of frame `t` from FK points.
fn head_pitch(pts: &[[f64; 3]], t: usize) -> f64 {
    let (h, n) = (pts[t * 12 + 3], pts[t * 12 + 2]);
    (h[2] - n[2]).atan2(h[1] - n[1]).to_degrees()
}

#[test]
fn generated_data_imports_and_keeps_its_ground_truth() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 3, 1.0, 11);
    let out = d.path().join("sessions-out");
    let report = import(ImportSource::Directory(data.clone()), &out, &LogEnergy).unwrap();
    assert_eq!(report.sessions.len(), 3);
    assert!(report.skipped.is_empty());
    let split = read_split(&out.join("split.json")).unwrap();
    assert_eq!(split.train.len() + split.validation.len() + split.test.len(), 3);
    assert!(out.join("skeleton.json").exists() && out.join("import.json").exists());

    let s = read_session(&out.join("sessions/synth_000")).unwrap();
    assert_eq!(s.frames(), 5400);
    assert_eq!(s.avatar_audio.cols, 2);
    assert_eq!(s.meta.fps, 90.0);
    assert_eq!(report.sessions[0].avatar_map, "dram");
    let skel = s.meta.skeleton.clone().unwrap();

    // Model FK equals the full BVH skeleton's own kinematics (an independent
    // code path): every reported point is a BVH joint origin or end site.
    let b = bvh::read(&data.join("synth_000_main-agent.bvh")).unwrap();
    let pts = positions(&skel, &s.avatar_pose.data).unwrap();
    for t in [0usize, 1234, 5399] {
        let (g, o) = b.global_pose(t).unwrap();
        let origin = o[1]; // the spine joint
        // spine's point is chest's origin (BVH joint 2); r_elbow's the wrist (joint 8).
        for (model, bvh_joint) in [(0usize, 2usize), (1, 3), (2, 4), (4, 6), (5, 7), (6, 8), (10, 12)] {
            let e = norm3(sub3(sub3(o[bvh_joint], origin), pts[t * 12 + model]));
            assert!(e < 0.01, "frame {t}, joint {model}: {e} cm");
        }
        let head_end = b.joints[4].end_site.unwrap();
        let tip = sub3(dram_data::quat::add3(o[4], g[4].rotate(head_end)), origin);
        assert!(norm3(sub3(tip, pts[t * 12 + 3])) < 0.01);
    }

    // The avatar's nods are visible: head pitch rises by >= 8 degrees within
    // each nod, after the interlocutor's phrase-final accent.
    let ev = s.events.clone().unwrap();
    let nods: Vec<_> = ev.of(Role::MainAgent, EventType::Nod).collect();
    assert!(nods.len() > 5, "{} nods", nods.len());
    for n in &nods {
        let lag = n.time - n.cause_time.unwrap();
        assert!((0.2..=0.6).contains(&lag));
        let t0 = (n.time * 90.0) as usize;
        let t1 = ((n.end.unwrap() * 90.0) as usize).min(s.frames() - 1);
        let base = head_pitch(&pts, t0);
        let peak = (t0..=t1).map(|t| head_pitch(&pts, t)).fold(f64::NEG_INFINITY, f64::max);
        assert!(peak - base > 8.0, "nod at {} pitched the head by {}", n.time, peak - base);
    }
    // Mirrored posture shifts move the avatar's torso visibly.
    let mirrors: Vec<_> = ev.of(Role::MainAgent, EventType::PostureShift).filter(|e| e.cause_time.is_some()).collect();
    for m in &mirrors {
        let t0 = (m.time * 90.0) as usize;
        let t1 = ((m.end.unwrap() * 90.0) as usize).min(s.frames() - 1);
        let chest_move = norm3(sub3(pts[t1 * 12 + 1], pts[t0 * 12 + 1]));
        assert!(chest_move > 1.5, "mirror at {} moved the neck base by {chest_move} cm", m.time);
    }

    // The avatar's audio features follow its speech: louder in its phrases
    // than in the silences where neither person speaks.
    let phrases: Vec<_> = ev.of(Role::MainAgent, EventType::Phrase).collect();
    let others: Vec<_> =
        ev.events.iter().filter(|e| matches!(e.kind, EventType::Phrase | EventType::Backchannel)).collect();
    let (mut inside, mut silent) = (Vec::new(), Vec::new());
    for t in 0..s.frames() {
        let x = t as f64 / 90.0;
        let db = s.avatar_audio.data[2 * t] as f64;
        if phrases.iter().any(|p| p.time + 0.2 < x && x < p.end.unwrap() - 0.2) {
            inside.push(db);
        } else if !others.iter().any(|p| p.time - 0.3 < x && x < p.end.unwrap() + 0.3) {
            silent.push(db);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&inside) > mean(&silent) + 20.0, "{} dB vs {} dB", mean(&inside), mean(&silent));

    // Forecasts go back to BVH on the person's skeleton and re-import the same.
    let fc = model_bvh(&skel, &s.avatar_pose.data, 90.0, &ModelBvhOptions::default()).unwrap();
    let hc = model_bvh(s.meta.human_skeleton.as_ref().unwrap(), &s.human_pose.data, 90.0, &ModelBvhOptions::default())
        .unwrap();
    let again = d.path().join("again");
    std::fs::create_dir(&again).unwrap();
    bvh::write(&again.join("a.bvh"), &fc, 6).unwrap();
    bvh::write(&again.join("h.bvh"), &hc, 6).unwrap();
    let take = Take {
        name: "again".into(),
        avatar_bvh: again.join("a.bvh"),
        avatar_wav: data.join("synth_000_main-agent.wav"),
        avatar_wav_channel: None,
        human_bvh: again.join("h.bvh"),
        human_wav: data.join("synth_000_interloctr.wav"),
        human_wav_channel: None,
        events: None,
    };
    std::fs::write(again.join("manifest.json"), manifest_json(&[take], &again).unwrap()).unwrap();
    let out2 = d.path().join("out2");
    import(ImportSource::Manifest(again.join("manifest.json")), &out2, &LogEnergy).unwrap();
    let s2 = read_session(&out2.join("sessions/again")).unwrap();
    assert_eq!(s2.frames(), s.frames());
    let pts2 = positions(&skel, &s2.avatar_pose.data).unwrap();
    let worst = pts.iter().zip(&pts2).map(|(a, b)| norm3(sub3(*a, *b))).fold(0.0, f64::max);
    assert!(worst < 1e-3, "{worst} cm");
    assert_eq!(s2.avatar_audio, s.avatar_audio);

    // The generator's manifest imports too.
    let out3 = d.path().join("out3");
    let r3 = import(ImportSource::Manifest(data.join("manifest.json")), &out3, &LogEnergy).unwrap();
    assert_eq!(r3.sessions.len(), 3);
}

#[test]
fn generation_is_bit_identical_for_a_seed() {
    let d = tempfile::tempdir().unwrap();
    let a = synth(&d.path().join("a"), 1, 0.2, 5);
    let b = synth(&d.path().join("b"), 1, 0.2, 5);
    let c = synth(&d.path().join("c"), 1, 0.2, 6);
    for f in ["synth_000_main-agent.bvh", "synth_000_interloctr.wav", "synth_000_events.json", "persons.json"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f}");
    }
    assert_ne!(
        std::fs::read(a.join("synth_000_main-agent.wav")).unwrap(),
        std::fs::read(c.join("synth_000_main-agent.wav")).unwrap()
    );
}

/// Every file under `dir`, by relative path, with its bytes.
fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn parallel_import_writes_the_same_files_and_the_first_error() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 5, 0.1, 12);
    let run = |threads: usize, src: &Path, name: &str| {
        let mut opts = ImportOptions::new(ImportSource::Directory(src.to_path_buf()), d.path().join(name));
        opts.threads = threads;
        import_dataset(&opts, &LogEnergy).map(|r| (r.sessions, r.split))
    };
    let one = run(1, &data, "one").unwrap();
    assert_eq!(one, run(3, &data, "three").unwrap());
    assert_eq!(one, run(8, &data, "eight").unwrap(), "more threads than takes");
    let t1 = tree(&d.path().join("one"));
    assert!(t1.len() > 5 * 4, "{} files", t1.len());
    assert_eq!(t1, tree(&d.path().join("three")));
    // Two bad takes: the error is the first's in take order, with any thread count.
    let bad = d.path().join("bad");
    copy_dir(&data, &bad);
    for t in ["synth_001", "synth_003"] {
        std::fs::write(bad.join(format!("{t}_main-agent.bvh")), b"HIERARCHY\nROOT x\n").unwrap();
    }
    for threads in [1, 2, 5] {
        let e = run(threads, &bad, &format!("bad-{threads}")).unwrap_err().to_string();
        assert!(e.contains("synth_001_main-agent.bvh") && !e.contains("synth_003"), "{threads} threads: {e}");
        assert!(!d.path().join(format!("bad-{threads}")).exists(), "nothing left behind");
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn strict_errors_name_the_files_and_leave_nothing_behind() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 2, 0.2, 3);
    let case = |name: &str, edit: &dyn Fn(&Path)| -> String {
        let dir = d.path().join(name);
        copy_dir(&data, &dir);
        edit(&dir);
        let out = d.path().join(format!("{name}-out"));
        let e = import(ImportSource::Directory(dir), &out, &LogEnergy).unwrap_err().to_string();
        assert!(!out.exists(), "{name}: output left behind");
        e
    };
    // A WAV shorter than its BVH.
    let e = case("short-wav", &|dir| {
        let p = dir.join("synth_001_interloctr.wav");
        let w = dram_data::wav::read_mono(&p).unwrap();
        dram_data::wav::write_mono_i16(&p, w.sample_rate, &w.samples[..w.samples.len() / 2]).unwrap();
    });
    assert!(e.contains("synth_001_interloctr.bvh") && e.contains("synth_001_interloctr.wav"), "{e}");
    // The two people of different lengths.
    let e = case("lengths", &|dir| {
        let p = dir.join("synth_000_main-agent.bvh");
        let mut b = bvh::read(&p).unwrap();
        let c = b.channel_count();
        b.frames -= 90;
        b.motion.truncate(b.frames * c);
        bvh::write(&p, &b, 4).unwrap();
        let w = dir.join("synth_000_main-agent.wav");
        let s = dram_data::wav::read_mono(&w).unwrap();
        let keep = s.samples.len() - 16000;
        dram_data::wav::write_mono_i16(&w, 16000, &s.samples[..keep]).unwrap();
    });
    assert!(e.contains("two people") && e.contains("synth_000_interloctr.bvh"), "{e}");
    // A missing joint.
    let e = case("joint", &|dir| {
        let p = dir.join("synth_000_interloctr.bvh");
        let text = std::fs::read_to_string(&p).unwrap().replace("JOINT l_elbow", "JOINT l_knee");
        std::fs::write(&p, text).unwrap();
    });
    assert!(e.contains("synth_000_interloctr.bvh") && e.contains("l_elbow"), "{e}");
    // NaN in a BVH: the error names the line.
    let e = case("nan", &|dir| {
        let p = dir.join("synth_001_main-agent.bvh");
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let n = lines.len();
        lines[n - 3] = lines[n - 3].replacen("0.", "nan ", 1);
        std::fs::write(&p, lines.join("\n")).unwrap();
    });
    assert!(e.contains("synth_001_main-agent.bvh") && e.contains("line"), "{e}");
    // A missing file of a take.
    let e = case("missing", &|dir| std::fs::remove_file(dir.join("synth_001_main-agent.wav")).unwrap());
    assert!(e.contains("synth_001_main-agent.wav"), "{e}");
    // CSV features that do not exist.
    let out = d.path().join("csv-out");
    let e = import(ImportSource::Directory(data.clone()), &out, &OpenSmileCsv::egemaps_lld()).unwrap_err().to_string();
    assert!(e.contains("synth_000_main-agent.csv"), "{e}");
    assert!(!out.exists());
    // skip_bad_takes imports the good take and reports the bad one.
    let dir = d.path().join("skip");
    copy_dir(&data, &dir);
    std::fs::write(dir.join("synth_001_main-agent.bvh"), b"HIERARCHY\nROOT x\n").unwrap();
    let mut opts = ImportOptions::new(ImportSource::Directory(dir), d.path().join("skip-out"));
    opts.skip_bad_takes = true;
    let r = import_dataset(&opts, &LogEnergy).unwrap();
    assert_eq!(r.sessions.len(), 1);
    assert_eq!(r.skipped.len(), 1);
    assert!(r.skipped[0].1.contains("synth_001_main-agent.bvh"));
    // The output directory may not be overwritten by accident.
    assert!(import_dataset(&opts, &LogEnergy).unwrap_err().to_string().contains("already exists"));
}

/// A WAV whose data chunk claims more bytes than the file holds (a
/// recording cut off) is read to the end of the file and imported; the
/// report names it, and its session's source says so.
#[test]
fn a_cut_off_wav_imports_and_is_reported() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 2, 0.2, 3);
    let dir = d.path().join("cut");
    copy_dir(&data, &dir);
    let wav = dir.join("synth_000_interloctr.wav");
    let mut bytes = std::fs::read(&wav).unwrap();
    let at = bytes.windows(4).position(|w| w == b"data").unwrap() + 4;
    let size = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
    bytes[at..at + 4].copy_from_slice(&(size + 3200).to_le_bytes());
    std::fs::write(&wav, &bytes).unwrap();
    let out = d.path().join("cut-out");
    let r = import(ImportSource::Directory(dir), &out, &LogEnergy).unwrap();
    let names: Vec<(&str, &[PathBuf])> = r.sessions.iter().map(|s| (s.name.as_str(), &s.truncated_wavs[..])).collect();
    assert_eq!(names, [("synth_000", &[wav][..]), ("synth_001", &[][..])]);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sessions/synth_000/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["source"]["human"]["wav_truncated"], true, "{meta}");
    assert!(meta["source"]["avatar"].get("wav_truncated").is_none(), "{meta}");
}

/// A featurizer that stops the import (as at Ctrl-C) from its `after`-th
/// call on.
struct StopsAfter {
    after: usize,
    calls: std::sync::atomic::AtomicUsize,
}

impl AudioFeaturizer for StopsAfter {
    fn name(&self) -> &str {
        LogEnergy.name()
    }

    fn dim(&self) -> usize {
        LogEnergy.dim()
    }

    fn features(
        &self,
        wav: &Path,
        channel: Option<u16>,
        fps: f64,
        frames: usize,
    ) -> Result<Vec<f32>, dram_data::DataError> {
        if self.calls.fetch_add(1, std::sync::atomic::Ordering::SeqCst) >= self.after {
            return Err(dram_data::DataError::Cancelled { message: "interrupted".into() });
        }
        LogEnergy.features(wav, channel, fps, frames)
    }
}

/// A cancelled take is not a bad take: with `skip_bad_takes` the import
/// still stops, with the cancellation, and leaves nothing (it kept the
/// takes read before and listed the rest as skipped).
#[test]
fn a_cancelled_import_stops_even_when_it_skips_bad_takes() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 3, 0.2, 5);
    for threads in [1, 3] {
        let out = d.path().join(format!("cancelled-{threads}"));
        let mut opts = ImportOptions::new(ImportSource::Directory(data.clone()), out.clone());
        (opts.skip_bad_takes, opts.threads) = (true, threads);
        // Two WAVs a take: the second take is cut short.
        let f = StopsAfter { after: 3, calls: Default::default() };
        let e = import_dataset(&opts, &f).unwrap_err();
        assert!(matches!(e, dram_data::DataError::Cancelled { .. }), "{threads} threads: {e}");
        assert_eq!(e.to_string(), "interrupted");
        assert!(!out.exists(), "{threads} threads: the import left {}", out.display());
    }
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
                let indent = &line[..line.len() - line.trim_start().len()];
                out.push_str(&format!("{indent}OFFSET {} {} {}\n", w[0], w[1], w[2]));
            }
            None => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    std::fs::write(path, out).unwrap();
}

/// A BVH in metres or inches read at the default 1 cm per unit (a person
/// 0.7 or 28 cm tall)
/// and a Z-up BVH without a root correction are imported as they are; the
/// report names them with what was measured and what to set.
#[test]
fn a_skeleton_in_metres_or_z_up_imports_and_is_reported() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 2, 0.2, 3);
    let dir = d.path().join("odd");
    copy_dir(&data, &dir);
    let metres = dir.join("synth_000_main-agent.bvh");
    map_offsets(&metres, |v| v.map(|x| x * 0.01));
    let z_up = dir.join("synth_001_interloctr.bvh");
    map_offsets(&z_up, |[x, y, z]| [x, -z, y]);
    let inches = dir.join("synth_001_main-agent.bvh");
    map_offsets(&inches, |v| v.map(|x| x / 2.54));
    let out = d.path().join("odd-out");
    let r = import(ImportSource::Directory(dir), &out, &LogEnergy).unwrap();
    let odd: Vec<Vec<(PathBuf, bool, bool)>> = r
        .sessions
        .iter()
        .map(|s| s.odd_skeletons.iter().map(|o| (o.bvh.clone(), o.wrong_size(), o.not_y_up())).collect())
        .collect();
    assert_eq!(
        odd,
        [vec![(metres.clone(), true, false)], vec![(inches.clone(), true, false), (z_up.clone(), false, true)]]
    );
    let i = &r.sessions[1].odd_skeletons[0];
    assert!(i.upper_body_cm > 25.0 && i.upper_body_cm < 30.0, "{i:?}");
    assert!(i.describe("--cm-per-unit").contains("2.54 for inches"));
    let m = &r.sessions[0].odd_skeletons[0];
    assert!(m.upper_body_cm > 0.3 && m.upper_body_cm < 1.0, "{m:?}");
    let text = m.describe("--cm-per-unit");
    assert!(text.starts_with(&format!("{}: ", metres.display())), "{text}");
    assert!(
        text.contains("at --cm-per-unit 1 (a person's is 35 to 300 cm); set --cm-per-unit (100 for a file in metres"),
        "{text}"
    );
    let z = &r.sessions[1].odd_skeletons[1];
    assert!(z.tilt_deg > 70.0 && (20.0..300.0).contains(&z.upper_body_cm), "{z:?}");
    let text = z.describe("--cm-per-unit");
    assert!(text.contains("likely a Z-up file") && !text.contains("set --cm-per-unit"), "{text}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sessions/synth_000/meta.json")).unwrap()).unwrap();
    assert!(meta["source"]["avatar"]["odd_skeleton"]["upper_body_cm"].as_f64().unwrap() < 1.0, "{meta}");
    assert!(meta["source"]["human"].get("odd_skeleton").is_none(), "{meta}");
    // Read at 100 cm per unit, files in metres are people; the synthetic
    // skeletons in cm then measure 70 m.
    let dir = d.path().join("metres");
    copy_dir(&data, &dir);
    for t in ["synth_000", "synth_001"] {
        for who in ["main-agent", "interloctr"] {
            map_offsets(&dir.join(format!("{t}_{who}.bvh")), |v| v.map(|x| x * 0.01));
        }
    }
    let mut opts = ImportOptions::new(ImportSource::Directory(dir), d.path().join("metres-out"));
    opts.cm_per_unit = 100.0;
    let r = import_dataset(&opts, &LogEnergy).unwrap();
    assert!(r.sessions.iter().all(|s| s.odd_skeletons.is_empty()), "{:?}", r.sessions);
    let mut opts = ImportOptions::new(ImportSource::Directory(data), d.path().join("cm-out"));
    opts.cm_per_unit = 100.0;
    let r = import_dataset(&opts, &LogEnergy).unwrap();
    let sizes: Vec<f64> = r.sessions.iter().flat_map(|s| &s.odd_skeletons).map(|o| o.upper_body_cm).collect();
    assert!(sizes.len() == 4 && sizes.iter().all(|&c| c > 5000.0), "{sizes:?}");
}

/// Rewrites the mono WAV `wav` as 16-bit stereo: its samples on channel 0,
/// silence on channel 1.
fn make_stereo(wav: &Path) {
    let w = dram_data::wav::read_mono(wav).unwrap();
    let data_len = (4 * w.samples.len()) as u32;
    let mut v = b"RIFF".to_vec();
    v.extend_from_slice(&(36 + data_len).to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&16u32.to_le_bytes());
    v.extend_from_slice(&1u16.to_le_bytes());
    v.extend_from_slice(&2u16.to_le_bytes());
    v.extend_from_slice(&w.sample_rate.to_le_bytes());
    v.extend_from_slice(&(4 * w.sample_rate).to_le_bytes());
    v.extend_from_slice(&4u16.to_le_bytes());
    v.extend_from_slice(&16u16.to_le_bytes());
    v.extend_from_slice(b"data");
    v.extend_from_slice(&data_len.to_le_bytes());
    for s in &w.samples {
        v.extend_from_slice(&((s * 32768.0).round().clamp(-32768.0, 32767.0) as i16).to_le_bytes());
        v.extend_from_slice(&0i16.to_le_bytes());
    }
    std::fs::write(wav, v).unwrap();
}

/// A stereo WAV imports; the report names it with its channel count (a
/// featurizer may read one channel where the energy features and the
/// player average them: the caller warns), and its session's source says
/// so. Mono WAVs are not named.
#[test]
fn a_stereo_wav_imports_and_is_reported() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 2, 0.2, 3);
    let dir = d.path().join("stereo");
    copy_dir(&data, &dir);
    let wav = dir.join("synth_001_main-agent.wav");
    make_stereo(&wav);
    assert_eq!(dram_data::wav::read_info(&wav).unwrap().channels, 2);
    let out = d.path().join("stereo-out");
    let r = import(ImportSource::Directory(dir), &out, &LogEnergy).unwrap();
    let names: Vec<(&str, &[(PathBuf, u16)])> =
        r.sessions.iter().map(|s| (s.name.as_str(), &s.multichannel_wavs[..])).collect();
    assert_eq!(names, [("synth_000", &[][..]), ("synth_001", &[(wav, 2)][..])]);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sessions/synth_001/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["source"]["avatar"]["wav_channels"], 2, "{meta}");
    assert!(meta["source"]["human"].get("wav_channels").is_none(), "{meta}");
}

/// Writes the mono 16-bit WAVs `left` and `right` (of one length and rate)
/// as the two channels of the stereo WAV `out`, sample for sample.
fn write_stereo(out: &Path, left: &Path, right: &Path) {
    let (l, r) = (dram_data::wav::read_mono(left).unwrap(), dram_data::wav::read_mono(right).unwrap());
    assert_eq!((l.sample_rate, l.samples.len()), (r.sample_rate, r.samples.len()));
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: l.sample_rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(out, spec).unwrap();
    for (a, b) in l.samples.iter().zip(&r.samples) {
        w.write_sample((a * 32768.0).round() as i16).unwrap();
        w.write_sample((b * 32768.0).round() as i16).unwrap();
    }
    w.finalize().unwrap();
}

/// Both people's voices on the two channels of one WAV (a lapel microphone
/// each): named with their channels in the manifest, or by the import
/// options, the take imports to the same features as from two mono WAVs.
/// The same WAV for both without channels, or with one channel for both, is
/// refused; a channel the file does not have is an error naming it.
#[test]
fn one_stereo_wav_holds_both_voices() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 1, 0.2, 5);
    let mono = import(ImportSource::Directory(data.clone()), &d.path().join("mono"), &LogEnergy).unwrap();
    assert!(mono.sessions[0].multichannel_wavs.is_empty());
    let both = d.path().join("both.wav");
    write_stereo(&both, &data.join("synth_000_main-agent.wav"), &data.join("synth_000_interloctr.wav"));
    let take = |a: Option<u16>, h: Option<u16>| Take {
        name: "synth_000".into(),
        avatar_bvh: data.join("synth_000_main-agent.bvh"),
        avatar_wav: both.clone(),
        avatar_wav_channel: a,
        human_bvh: data.join("synth_000_interloctr.bvh"),
        human_wav: both.clone(),
        human_wav_channel: h,
        events: Some(data.join("synth_000_events.json")),
    };
    let manifest = |name: &str, t: Take| {
        let p = d.path().join(name);
        std::fs::write(&p, manifest_json(&[t], d.path()).unwrap()).unwrap();
        ImportSource::Manifest(p)
    };
    let want = read_session(&d.path().join("mono/sessions/synth_000")).unwrap();
    let check = |out: &Path| {
        let got = read_session(&out.join("sessions/synth_000")).unwrap();
        assert_eq!(got.avatar_audio, want.avatar_audio);
        assert_eq!(got.human_audio, want.human_audio);
        assert_eq!(got.avatar_pose, want.avatar_pose);
        assert_ne!(got.avatar_audio, got.human_audio);
        let src = &got.meta.extra["source"];
        assert_eq!((src["avatar"]["wav_channel"].as_u64(), src["human"]["wav_channel"].as_u64()), (Some(0), Some(1)));
    };
    let out = d.path().join("from-manifest");
    let r = import(manifest("m.json", take(Some(0), Some(1))), &out, &LogEnergy).unwrap();
    assert!(r.sessions[0].multichannel_wavs.is_empty(), "{:?}", r.sessions[0]);
    check(&out);
    // The options give the channels of takes that name none.
    let out = d.path().join("from-options");
    let mut opts = ImportOptions::new(manifest("plain.json", take(None, None)), &out);
    (opts.avatar_channel, opts.human_channel) = (Some(0), Some(1));
    import_dataset(&opts, &LogEnergy).unwrap();
    check(&out);
    // A manifest's own channel wins over the options'.
    let out = d.path().join("manifest-wins");
    let mut opts = ImportOptions::new(manifest("own.json", take(Some(0), Some(1))), &out);
    (opts.avatar_channel, opts.human_channel) = (Some(1), Some(0));
    import_dataset(&opts, &LogEnergy).unwrap();
    check(&out);
    let refused =
        |t: Take, out: &str| import(manifest("bad.json", t), &d.path().join(out), &LogEnergy).unwrap_err().to_string();
    let e = refused(take(None, None), "e1");
    assert!(
        e.contains("both.wav")
            && e.contains("the mean of all channels of this one WAV")
            && e.contains("human_wav_channel"),
        "{e}"
    );
    let e = refused(take(Some(1), Some(1)), "e2");
    assert!(e.contains("channel 1 of this one WAV") && e.contains("same audio features"), "{e}");
    let e = refused(take(Some(0), Some(2)), "e3");
    assert!(e.contains("both.wav") && e.contains("channel 2 asked for, the file has 2"), "{e}");
    for out in ["e1", "e2", "e3"] {
        assert!(!d.path().join(out).exists(), "{out}");
    }
}

#[test]
fn opensmile_csv_features_import() {
    let d = tempfile::tempdir().unwrap();
    let data = synth(d.path(), 1, 0.2, 8);
    // Write SMILExtract-style CSVs (10 ms hop) beside the WAVs.
    for (who, sep) in [("main-agent", ';'), ("interloctr", ',')] {
        let mut text = if sep == ';' {
            String::from("name;frameTime;Loudness_sma3;alphaRatio_sma3\n")
        } else {
            String::from("file,start,end,Loudness_sma3,alphaRatio_sma3\n")
        };
        for i in 0..1200 {
            let t = i as f64 * 0.01;
            if sep == ';' {
                text.push_str(&format!("'unknown';{t:.6};{};{}\n", i as f64, -(i as f64)));
            } else {
                text.push_str(&format!("x.wav,{t},{},{},{}\n", t + 0.02, i as f64, -(i as f64)));
            }
        }
        std::fs::write(data.join(format!("synth_000_{who}.csv")), text).unwrap();
    }
    let f = OpenSmileCsv::with_columns(vec!["Loudness_sma3".into(), "alphaRatio_sma3".into()]).unwrap();
    let out = d.path().join("out");
    import(ImportSource::Directory(data), &out, &f).unwrap();
    let s = read_session(&out.join("sessions/synth_000")).unwrap();
    assert_eq!(s.frames(), 1080);
    // Pose frame 9 covers [0.1, 0.111): the rows at 0.10 and 0.11 s, averaged.
    assert_eq!(s.avatar_audio.row(9).unwrap(), &[10.5, -10.5]);
    assert_eq!(s.human_audio.row(9).unwrap(), &[10.5, -10.5]);
    assert_eq!(s.meta.audio_features.as_ref().unwrap().names.as_ref().unwrap()[1], "alphaRatio_sma3");
}
