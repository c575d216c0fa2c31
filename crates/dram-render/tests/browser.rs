//! The player in a real browser: headless Chromium loads a generated player
//! with its `#test` hook (which plays half a second on the player's own
//! clock, seeks, draws and writes its status into the DOM), then takes a
//! screenshot in which both figures must be drawn, each in its half.
//!
//! Chromium is found as `$DRAM_CHROMIUM`, or `chromium`, `chromium-browser`,
//! `google-chrome` on the PATH. Without it the test fails, unless
//! `DRAM_SKIP_BROWSER=1` is set (then it says so and passes): install it with
//! `apt-get install -y chromium`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dram_data::Skeleton;
use dram_data::events::{Cause, Event, EventType, EventsFile, Persons, Role};
use dram_data::quat::{Axis, Quat};
use dram_render::{AudioEncoding, HtmlOptions, Scene, write_html};

const FPS: f64 = 90.0;
const FRAMES: usize = 360;
const SEEK: f64 = 2.5;
const AVATAR: [u8; 3] = [232, 89, 12];
const HUMAN: [u8; 3] = [25, 113, 194];

fn find_chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DRAM_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

fn pose(rots: &[(usize, Quat)]) -> Vec<f32> {
    let mut v = Vec::with_capacity(48);
    for j in 0..12 {
        let q = rots.iter().find(|(k, _)| *k == j).map(|(_, q)| *q).unwrap_or(Quat::IDENTITY);
        v.extend(q.to_f32());
    }
    v
}

/// A 4-second scene: the avatar nods and gestures, the interlocutor turns
/// its head and moves its left arm; the ghost holds its right arm higher.
fn scene(dir: &Path) -> Scene {
    let (mut forecast, mut human, mut ghost) = (Vec::new(), Vec::new(), Vec::new());
    for t in 0..FRAMES {
        let s = t as f64 / FPS;
        let nod = Quat::about(Axis::X, 0.25 * (5.0 * s).sin());
        let r_arm = Quat::about(Axis::Z, 1.1);
        let r_fore = Quat::about(Axis::Y, 0.9 + 0.4 * (3.0 * s).sin());
        let l_arm = Quat::about(Axis::Z, -1.25);
        forecast.extend(pose(&[(3, nod), (5, r_arm), (6, r_fore), (9, l_arm)]));
        ghost.extend(pose(&[(3, nod), (5, Quat::about(Axis::Z, 0.6)), (6, r_fore), (9, l_arm)]));
        let turn = Quat::about(Axis::Y, 0.3 * (2.0 * s).sin());
        let hl = Quat::about(Axis::Z, -1.0 + 0.3 * (4.0 * s).sin());
        human.extend(pose(&[(3, turn), (5, Quat::about(Axis::Z, 1.25)), (9, hl), (10, Quat::about(Axis::Y, -0.7))]));
    }
    let s = Skeleton::reference();
    let mut scene = Scene::new(FPS, s.clone(), s, forecast, human);
    scene.title = "Browser test".into();
    scene.subtitle = "headless Chromium".into();
    scene.avatar_recorded = Some(ghost);
    scene.delta =
        Some((0..FRAMES).map(|t| if t < 20 { f32::NAN } else { 0.1 + 0.08 * (t as f32 * 0.03).sin() }).collect());
    scene.seed_frames = 20;
    let ev = |time: f64, end: Option<f64>, person, kind, cause, cause_time| Event {
        time,
        end,
        person,
        kind,
        cause,
        cause_time,
        joints: vec![],
        magnitude: None,
    };
    scene.events = Some(EventsFile {
        version: 1,
        take: "browser".into(),
        duration: 4.0,
        persons: Persons { main_agent: "a".into(), interlocutor: "b".into() },
        events: vec![
            ev(0.2, Some(1.0), Role::Interlocutor, EventType::Phrase, Cause::Own, None),
            ev(1.2, Some(1.6), Role::MainAgent, EventType::Nod, Cause::Interlocutor, Some(1.0)),
            ev(1.5, Some(3.0), Role::MainAgent, EventType::Phrase, Cause::Own, None),
        ],
    });
    // The avatar's voice is the shorter (1.5 s of the 4 s): it ends while the
    // interlocutor's plays on.
    for (name, amp, f, n) in [("avatar.wav", 0.3f32, 220.0f32, 24_000), ("human.wav", 0.15, 330.0, 64_000)] {
        let x: Vec<f32> = (0..n).map(|i| amp * (i as f32 * f * std::f32::consts::TAU / 16_000.0).sin()).collect();
        dram_data::wav::write_mono_i16(&dir.join(name), 16_000, &x).unwrap();
    }
    scene.avatar_audio = Some(dir.join("avatar.wav"));
    scene.human_audio = Some(dir.join("human.wav"));
    scene
}

/// Runs Chromium headless with `args`, at most 25 s; returns (stdout, stderr).
fn chromium(exe: &Path, profile: &Path, args: &[String]) -> (String, String) {
    let mut cmd = Command::new(exe);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--force-device-scale-factor=1",
        "--hide-scrollbars",
        "--enable-logging=stderr",
        "--v=0",
    ]);
    cmd.arg(format!("--user-data-dir={}", profile.display()));
    // Output goes to files: a full pipe would block Chromium.
    let (out_path, err_path) = (profile.with_extension("stdout"), profile.with_extension("stderr"));
    let (out_file, err_file) = (std::fs::File::create(&out_path).unwrap(), std::fs::File::create(&err_path).unwrap());
    cmd.args(args).stdin(Stdio::null()).stdout(out_file).stderr(err_file);
    let mut child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if start.elapsed() > Duration::from_secs(25) => {
                let _ = child.kill();
                panic!("Chromium did not finish within 25 s");
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => panic!("waiting for Chromium: {e}"),
        }
    }
    let read = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap_or_default()).into_owned();
    (read(&out_path), read(&err_path))
}

fn status_of(dom: &str) -> serde_json::Value {
    let start = dom.find("<pre id=\"status\"").expect("no status element in the DOM");
    let body = &dom[start..];
    let open = body.find('>').unwrap() + 1;
    let close = body.find("</pre>").unwrap();
    let text =
        body[open..close].replace("&quot;", "\"").replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&");
    assert!(!text.is_empty(), "the player wrote no status (did its script run?)");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("status is not JSON ({e}): {text}"))
}

fn near(p: &[u8], c: [u8; 3], tol: i32) -> bool {
    (0..3).all(|k| (i32::from(p[k]) - i32::from(c[k])).abs() <= tol)
}

/// The browser tests run one at a time: two Chromiums at once on a small
/// machine starve the players' clocks.
static ONE_BROWSER: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn player_plays_draws_both_figures_and_reports_no_errors() {
    let _one = ONE_BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let Some(exe) = find_chromium() else {
        if std::env::var("DRAM_SKIP_BROWSER").as_deref() == Ok("1") {
            eprintln!("SKIPPED: Chromium not found and DRAM_SKIP_BROWSER=1: the player was not tested in a browser");
            return;
        }
        panic!(
            "Chromium not found (looked for $DRAM_CHROMIUM, chromium, chromium-browser, google-chrome): \
             install it (apt-get install -y chromium) or set DRAM_SKIP_BROWSER=1 to skip this test"
        );
    };
    let dir = tempfile::tempdir().unwrap();
    let scene = scene(dir.path());
    let html = dir.path().join("player.html");
    write_html(&scene, &HtmlOptions::default(), &html).unwrap();
    let url = format!("file://{}#test&t={SEEK}", html.display());

    // 1. The DOM after the self-test.
    let (dom, stderr) = chromium(
        &exe,
        &dir.path().join("profile-dom"),
        &["--virtual-time-budget=8000".into(), "--window-size=1280,900".into(), "--dump-dom".into(), url.clone()],
    );
    let st = status_of(&dom);
    assert_eq!(st["errors"], serde_json::json!([]), "the page reported errors: {st}");
    assert_eq!(st["ok"], true, "{st}");
    assert!(!stderr.contains("Uncaught"), "console errors: {stderr}");
    assert!(dom.contains("<title>DRAM-TEST OK</title>"), "title not set by the test hook");
    assert_eq!(st["notice"], serde_json::Value::Null, "{st}");
    // Times that round up to the next second or minute.
    assert_eq!(
        st["time_texts"],
        serde_json::json!(["0:10.00", "1:00.00", "2:00.00", "0:00.10", "1:01.50"]),
        "the time display: {st}"
    );
    assert_eq!(st["narrow_plot_time"], serde_json::json!(0), "a plot as narrow as its margins: {st}");
    let expected_frame = (SEEK * FPS).floor() as u64;
    assert_eq!(st["frame"].as_u64(), Some(expected_frame), "{st}");
    assert_eq!(st["expected_frame"].as_u64(), Some(expected_frame));
    assert_eq!(st["frames"].as_u64(), Some(FRAMES as u64));
    let figs = st["figures"].as_array().unwrap();
    assert_eq!(figs.len(), 3);
    for f in figs {
        assert_eq!(f["frames"].as_f64(), Some(FRAMES as f64), "decoded frames of {}", f["id"]);
        assert_eq!(f["points"].as_u64(), Some(18));
    }
    // Played for about half a second of page time, and the clock followed it (time-based frames).
    let wall = st["played"]["wall"].as_f64().unwrap();
    let clock = st["played"]["clock"].as_f64().unwrap();
    assert!(wall >= 0.45 && (clock - wall).abs() < 0.08, "clock {clock} s after {wall} s of playing");
    // A 16 ms timer: at least 30 ticks on an idle machine, 6 seen on a loaded one.
    assert!(st["played"]["ticks"].as_u64().unwrap() >= 3 && st["played"]["draws"].as_u64().unwrap() >= 3, "{st}");
    // Ticks 0.4 s apart (a slow machine) keep real time: every step counts in full.
    let slow = &st["slow_ticks"];
    let (wall, clock) = (slow["wall"].as_f64().unwrap(), slow["clock"].as_f64().unwrap());
    assert!(wall >= 1.15 && (clock - wall).abs() < 0.02, "clock {clock} s after {wall} s of ticks 0.4 s apart: {slow}");
    // A tab hidden for a second: the clock counts the time it was visible and
    // does not jump by the time away.
    let hid = &st["hidden_tab"];
    let (visible, away, clock) =
        (hid["visible"].as_f64().unwrap(), hid["away"].as_f64().unwrap(), hid["clock"].as_f64().unwrap());
    assert!(
        away >= 0.9 && (clock - visible).abs() < 0.02,
        "clock {clock} s after {visible} s visible, {away} s away: {hid}"
    );
    // Keyboard shortcuts and a click on the plot.
    let it = &st["interaction"];
    let f0 = it["f0"].as_u64().unwrap();
    assert_eq!(f0, 90, "seek(1 s) shows frame 90: {it}");
    assert_eq!(it["f1"].as_u64(), Some(91), "right arrow: one frame: {it}");
    assert_eq!(it["f2"].as_u64(), Some(181), "shift + right arrow: one second: {it}");
    assert_eq!((it["rate_up"].as_f64(), it["rate_down"].as_f64()), (Some(1.25), Some(0.75)), "{it}");
    assert_eq!(it["play_toggle"], serde_json::json!([true, false]), "space plays and pauses: {it}");
    assert_eq!(it["earlier_toggle"], serde_json::json!([true, false]), "E toggles the overlay: {it}");
    let duration = FRAMES as f64 / FPS;
    let tol = duration / it["plot_px"].as_f64().unwrap() * 1.5;
    assert!((it["plot_click_t"].as_f64().unwrap() - 0.75 * duration).abs() < tol, "plot click seeks: {it}");
    // Both audio tracks decoded by the browser: the right duration, and the
    // player's mu-law decoding agrees with ours.
    assert_eq!(st["audio_ready"], true, "{st}");
    let audio = st["audio"].as_array().unwrap();
    assert_eq!(audio.len(), 2);
    for (a, seconds) in audio.iter().zip([1.5, 4.0]) {
        assert!((a["duration"].as_f64().unwrap() - seconds).abs() < 1e-3, "{a}");
        let (rms, expected) = (a["rms"].as_f64().unwrap(), a["expected_rms"].as_f64().unwrap());
        assert!((rms - expected).abs() < 1e-9 && expected > 0.05, "{a}");
    }

    // 2. Audio drives the clock: with autoplay allowed, the player's clock is
    // the first track's time and the second track follows it (under virtual
    // time the audio, which plays in real time, lags the page's clock, so
    // this also shows that the page waits for the audio); when the first
    // track has ended or is blocked, the second drives the clock, and a
    // blocked track is retried when the user starts playback again. This
    // player embeds 16-bit PCM instead of mu-law.
    let pcm_html = dir.path().join("player-pcm.html");
    let pcm = HtmlOptions { audio_encoding: AudioEncoding::Pcm16, ..HtmlOptions::default() };
    write_html(&scene, &pcm, &pcm_html).unwrap();
    let (dom, _) = chromium(
        &exe,
        &dir.path().join("profile-audio"),
        &[
            "--virtual-time-budget=8000".into(),
            "--autoplay-policy=no-user-gesture-required".into(),
            "--dump-dom".into(),
            format!("file://{}#test&audio=1&t={SEEK}", pcm_html.display()),
        ],
    );
    let sa = status_of(&dom);
    assert_eq!(sa["ok"], true, "{sa}");
    for (a, seconds) in sa["audio"].as_array().unwrap().iter().zip([1.5, 4.0]) {
        assert!((a["duration"].as_f64().unwrap() - seconds).abs() < 1e-3, "{a}");
        assert!((a["rms"].as_f64().unwrap() - a["expected_rms"].as_f64().unwrap()).abs() < 1e-9, "{a}");
    }
    assert_eq!(sa["quick_toggle_blocked"], serde_json::json!([false, false]), "play then pause at once: {sa}");
    let played = &sa["played"];
    assert_eq!(played["audio_blocked"], serde_json::json!([false, false]), "{played}");
    assert!(played["audio_ticks"].as_u64().unwrap() > 0, "the audio never drove the clock: {played}");
    let times: Vec<f64> = played["audio_times"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let clock = played["clock"].as_f64().unwrap();
    assert!(times[0] > 0.3 && (clock - times[0]).abs() < 0.1, "clock {clock} s, audio {times:?}");
    assert!((times[0] - times[1]).abs() < 0.15, "the two tracks drift apart: {times:?}");
    // The first (shorter) track ended while the second plays: the second is the clock.
    let audio_state = |k: &str| {
        let s = &sa[k];
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("{k}: not a number: {s}"));
        let times: Vec<f64> = s["times"].as_array().unwrap().iter().map(f).collect();
        (s, f(&s["clock"]), times)
    };
    let (s, clock, times) = audio_state("first_ended");
    let first = s["first_duration"].as_f64().unwrap();
    assert_eq!((s["master"].as_i64(), &s["paused"]), (Some(1), &serde_json::json!([true, false])), "{s}");
    assert!(times[1] > first + 0.3 && (clock - times[1]).abs() < 0.05, "first track ended: {s}");
    // The browser blocked the first track: the second is the clock ...
    let (s, clock, times) = audio_state("first_blocked");
    assert_eq!((s["master"].as_i64(), &s["blocked"]), (Some(1), &serde_json::json!([true, false])), "{s}");
    assert!(times[1] > 0.6 && (clock - times[1]).abs() < 0.05, "first track blocked: {s}");
    assert!(s["notice"].as_str().is_some_and(|n| n.contains("blocked")), "no notice of the block: {s}");
    // ... until the user starts playback again: that key press retries it, it
    // plays, drives the clock again and the notice goes.
    let blocked_at = clock;
    let (s, clock, times) = audio_state("retried");
    assert_eq!(
        (s["master"].as_i64(), &s["blocked"], &s["paused"]),
        (Some(0), &serde_json::json!([false, false]), &serde_json::json!([false, false])),
        "the blocked track was not retried on the next play: {s}"
    );
    assert!(times[0] > blocked_at + 0.3 && (clock - times[0]).abs() < 0.05, "retried: {s}");
    assert_eq!(s["notice"], serde_json::Value::Null, "the notice stays after the retry: {s}");
    assert_eq!(sa["notice"], serde_json::Value::Null, "{sa}");

    // 3. A screenshot of the first run's state.
    let shot = dir.path().join("shot.png");
    let (_, stderr) = chromium(
        &exe,
        &dir.path().join("profile-shot"),
        &[
            "--virtual-time-budget=8000".into(),
            "--window-size=1280,900".into(),
            format!("--screenshot={}", shot.display()),
            url,
        ],
    );
    assert!(!stderr.contains("Uncaught"), "console errors: {stderr}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).expect("no screenshot")));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let (w, h) = (info.width as usize, info.height as usize);
    let ch = info.color_type.samples();
    assert_eq!((w, h), (1280, 900));
    // Both runs use the same window, so the stage is where the DOM run saw it.
    let stage = &st["stage"];
    let px = |k: &str| stage[k].as_f64().unwrap().round() as usize;
    let (left, top, sw, sh) = (px("x"), px("y"), px("width"), px("height"));
    assert!(sw > 600 && sh > 250 && left + sw <= w && top + sh <= h, "{stage}");
    let right = left + sw;
    // The figures' band: below the time display, above the labels.
    let (y0, y1) = (top + 50, top + sh - 60);
    let count = |x0: usize, x1: usize, c: [u8; 3]| {
        let mut n = 0;
        for y in y0..y1.min(h) {
            for x in x0..x1 {
                if near(&buf[(y * w + x) * ch..], c, 10) {
                    n += 1;
                }
            }
        }
        n
    };
    let centre = left + (right - left) / 2;
    let (al, ar) = (count(left, centre, AVATAR), count(centre, right, AVATAR));
    let (hl, hr) = (count(left, centre, HUMAN), count(centre, right, HUMAN));
    assert!(al > 400, "the avatar (orange) is not drawn in the left half: {al} pixels");
    assert!(hr > 400, "the interlocutor (blue) is not drawn in the right half: {hr} pixels");
    assert!(ar < al / 10 && hl < hr / 10, "figures on the wrong side: {al} {ar} {hl} {hr}");
    // The ghost (grey, translucent over white) is drawn beside the forecast.
    let ghost =
        [(134.0 * 0.55 + 255.0 * 0.45) as u8, (142.0 * 0.55 + 255.0 * 0.45) as u8, (150.0 * 0.55 + 255.0 * 0.45) as u8];
    assert!(count(left, centre, ghost) > 60, "no ghost pixels");
    if let Ok(keep) = std::env::var("DRAM_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
    }
}

/// Very short sessions at the fps extremes, with names that would break out
/// of their HTML or JavaScript context if embedded carelessly: the player
/// loads, plays, seeks and reports no errors.
#[test]
fn tiny_sessions_and_hostile_names_play_without_errors() {
    let _one = ONE_BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let Some(exe) = find_chromium() else {
        if std::env::var("DRAM_SKIP_BROWSER").as_deref() == Ok("1") {
            eprintln!("SKIPPED: Chromium not found and DRAM_SKIP_BROWSER=1: the player was not tested in a browser");
            return;
        }
        panic!("Chromium not found: install it (apt-get install -y chromium) or set DRAM_SKIP_BROWSER=1");
    };
    let dir = tempfile::tempdir().unwrap();
    let nasty = "x</script><script>document.title='PWNED'</script><!-- \u{2028}\u{2029} \"q\" 'a' \\ é 漢 \u{1}";
    for (k, (frames, fps)) in [(1usize, 1000.0f64), (3, 1.0), (2, 29.97)].into_iter().enumerate() {
        let mut forecast = Vec::new();
        for t in 0..frames {
            forecast.extend(pose(&[(3, Quat::about(Axis::X, 0.1 * t as f64))]));
        }
        let human = forecast.clone();
        let s = Skeleton::reference();
        let mut scene = Scene::new(fps, s.clone(), s, forecast.clone(), human);
        scene.title = nasty.into();
        scene.subtitle = nasty.into();
        scene.labels.avatar = nasty.into();
        scene.labels.human = nasty.into();
        scene.labels.delta = nasty.into();
        scene.avatar_recorded = Some(forecast);
        scene.delta = Some((0..frames).map(|t| if t == 0 { f32::NAN } else { 0.0 }).collect());
        scene.seed_frames = 1;
        let duration = frames as f64 / fps;
        scene.events = Some(EventsFile {
            version: 1,
            take: nasty.into(),
            duration,
            persons: Persons { main_agent: nasty.into(), interlocutor: nasty.into() },
            events: vec![Event {
                time: 0.0,
                end: Some(duration),
                person: Role::MainAgent,
                kind: EventType::Nod,
                cause: Cause::Interlocutor,
                cause_time: Some(0.0),
                joints: vec![],
                magnitude: None,
            }],
        });
        let html = dir.path().join(format!("tiny{k}.html"));
        write_html(&scene, &HtmlOptions::default(), &html).unwrap();
        let (dom, stderr) = chromium(
            &exe,
            &dir.path().join(format!("profile-tiny{k}")),
            &[
                "--virtual-time-budget=8000".into(),
                "--window-size=1000,800".into(),
                "--dump-dom".into(),
                format!("file://{}#test", html.display()),
            ],
        );
        let st = status_of(&dom);
        let what = format!("{frames} frames at {fps} fps");
        assert_eq!(st["errors"], serde_json::json!([]), "{what}: {st}");
        assert_eq!(st["ok"], true, "{what}: {st}");
        assert!(!stderr.contains("Uncaught"), "{what}: console errors: {stderr}");
        assert!(dom.contains("<title>DRAM-TEST OK</title>"), "{what}: the page title");
        assert_eq!(st["frames"].as_u64(), Some(frames as u64), "{what}");
        let expected = ((duration / 2.0) * fps).floor() as u64;
        assert_eq!((st["frame"].as_u64(), st["expected_frame"].as_u64()), (Some(expected), Some(expected)), "{what}");
        // Playing ran to the end and stopped there.
        assert!(st["played"]["clock"].as_f64().unwrap() <= duration + 1e-9, "{what}: {st}");
    }
}
