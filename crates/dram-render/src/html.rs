//! The self-contained HTML player: one file with its CSS, its JavaScript
//! (`player/player.js`) and the session as a JSON payload; no network, no
//! external scripts or fonts (system sans-serif only).
//!
//! Payload (`<script type="application/json" id="dram-data">`): for each
//! figure its topology (bones, head, hands, fixed points), placement and
//! colour, and its per-frame points in the person's frame as base64
//! little-endian `Int16`, frame-major, `x y z` per point, in units of
//! `quantum` cm (0.01 cm = 0.1 mm unless a skeleton reaches beyond 3.2 m);
//! the camera; `mean(delta)` rounded to 1e-5 (`null` for gaps); the events;
//! the audio tracks (mu-law or 16-bit PCM, base64). A two-minute 90 fps
//! scene with the ghost is about 3.9 MB of pose data.
//!
//! Playback uses `requestAnimationFrame` and picks the frame by time
//! (`floor(t * fps)`), so 90 fps data plays in real time on any display;
//! while audio plays, the `currentTime` of the first track that plays is the
//! clock and the other track follows it; without audio, the clock counts the
//! time the page is visible (each step in full, none of the time hidden). A
//! track the browser blocked is retried on the user's next play. `#test` in
//! the URL runs a self-test for headless browsers (see the crate
//! documentation).

use std::path::Path;

use serde_json::{Value, json};

use crate::OutputInfo;
use crate::audio::{self, AudioEncoding};
use crate::base64;
use crate::error::RenderError;
use crate::figure::NOSE_REACH;
use crate::scene::{FigKind, Prepared, Scene, nice_ceiling};
use crate::style;

const PLAYER_JS: &str = include_str!("player/player.js");
const PLAYER_CSS: &str = include_str!("player/player.css");

/// Options of [`render_html`].
#[derive(Debug, Clone, PartialEq)]
pub struct HtmlOptions {
    /// How audio is embedded.
    pub audio_encoding: AudioEncoding,
    /// Audio above this rate (Hz) is resampled down to it (8000..=48000).
    pub max_audio_rate: u32,
    /// Show the ghost (recorded avatar) at start.
    pub ghost: bool,
    /// Show the pose of one second earlier at start.
    pub earlier: bool,
    /// Event types hidden at start (the legend toggles them).
    pub hidden_events: Vec<String>,
    /// Show only the events caused by the other person at start (the
    /// legend toggles it).
    pub reactions_only: bool,
}

impl Default for HtmlOptions {
    fn default() -> Self {
        HtmlOptions {
            audio_encoding: AudioEncoding::MuLaw,
            max_audio_rate: 16_000,
            ghost: true,
            earlier: true,
            hidden_events: vec!["pitch_accent".into(), "phrase_final_accent".into()],
            reactions_only: true,
        }
    }
}

/// Escapes text for HTML and SVG element content and attribute values.
/// Characters XML does not allow at all (C0 controls other than tab, line
/// feed and carriage return; U+FFFE, U+FFFF), which no escape makes valid,
/// become U+FFFD: a take name holding one made the SVG not well-formed.
pub(crate) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            '\t' | '\n' | '\r' => out.push(c),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => out.push('\u{FFFD}'),
            _ => out.push(c),
        }
    }
    out
}

/// The label before a parenthesis (`Avatar (forecast)` -> `Avatar`).
fn short(label: &str) -> String {
    label.split(" (").next().unwrap_or(label).trim().to_string()
}

/// The quantum (cm) for `Int16` positions: 0.01 cm unless a point lies
/// beyond 320 cm of the person's origin.
fn quantum(p: &Prepared<'_>) -> f64 {
    let max = p
        .figures
        .iter()
        .flat_map(|f| f.points.iter().chain(&f.topo.statics))
        .flat_map(|v| v.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    (max / 32_000.0).max(0.01)
}

fn figure_json(p: &Prepared<'_>, kind: FigKind, q: f64) -> Option<Value> {
    let f = p.figure(kind)?;
    let mut bytes = Vec::with_capacity(f.points.len() * 6);
    for v in f.points.iter().flat_map(|v| v.iter()) {
        let i = (v / q).round().clamp(-32767.0, 32767.0) as i16;
        bytes.extend_from_slice(&i.to_le_bytes());
    }
    let head = f.topo.head.map(|h| json!({"base": h.base, "tip": h.tip, "nose": h.nose, "radius": h.radius}));
    Some(json!({
        "id": kind.id(),
        "label": p.label(kind),
        "color": style::hex(kind.color()),
        "x": f.place.x,
        "yaw": f.place.yaw,
        "dynamic": f.topo.dynamic(),
        "statics": f.topo.statics,
        "bones": f.topo.bones.iter().map(|&(a, b)| [a, b]).collect::<Vec<_>>(),
        "head": head,
        "hands": f.topo.hands,
        "data": base64::encode(&bytes),
    }))
}

fn payload(p: &Prepared<'_>, opts: &HtmlOptions) -> Result<Value, RenderError> {
    let scene = p.scene;
    let q = quantum(p);
    let figures: Vec<Value> =
        [FigKind::Ghost, FigKind::Forecast, FigKind::Human].iter().filter_map(|&k| figure_json(p, k, q)).collect();
    let delta = scene.delta.as_ref().map(|d| {
        let values: Vec<Value> = d
            .iter()
            .map(|&v| if v.is_finite() { json!((f64::from(v) * 1e5).round() / 1e5) } else { Value::Null })
            .collect();
        json!({"label": scene.labels.delta, "values": values, "ymax": nice_ceiling(p.delta_max())})
    });
    let mut audio_tracks = Vec::new();
    for (path, channel, label) in [
        (&scene.avatar_audio, scene.avatar_audio_channel, &scene.labels.avatar_audio),
        (&scene.human_audio, scene.human_audio_channel, &scene.labels.human_audio),
    ] {
        if let Some(path) = path {
            let a = audio::encode_file(path, channel, opts.max_audio_rate, opts.audio_encoding)?;
            audio_tracks.push(json!({
                "label": label,
                "rate": a.rate,
                "samples": a.samples,
                "encoding": a.encoding.name(),
                "rms": a.rms,
                "data": base64::encode(&a.bytes),
            }));
        }
    }
    let mut events_style = serde_json::Map::new();
    for k in [
        "nod",
        "head_emphasis",
        "beat",
        "posture_shift",
        "backchannel",
        "interruption",
        "exclamation",
        "pitch_accent",
        "phrase_final_accent",
    ] {
        events_style.insert(k.into(), json!(style::hex(style::event_color(k))));
    }
    let cam = p.camera;
    Ok(json!({
        "version": 1,
        "generator": concat!("dram-render ", env!("CARGO_PKG_VERSION")),
        "title": scene.title,
        "subtitle": scene.subtitle,
        "fps": scene.fps,
        "frames": p.frames,
        "seed_frames": scene.seed_frames,
        "quantum": q,
        "nose_reach": NOSE_REACH,
        "view": {"face_deg": cam.face_deg, "elev_deg": cam.elev_deg, "azim_deg": cam.azim_deg, "dist": cam.dist,
                 "box": p.view_box},
        "figures": figures,
        "delta": delta,
        "events": p.events,
        "audio": audio_tracks,
        "labels": {"avatar": scene.labels.avatar, "human": scene.labels.human, "ghost": scene.labels.ghost,
                   "avatar_short": short(&scene.labels.avatar), "human_short": short(&scene.labels.human)},
        "options": {"ghost": opts.ghost, "earlier": opts.earlier, "hidden_events": opts.hidden_events,
                    "reactions_only": opts.reactions_only},
        "style": {
            "bg": style::hex(style::BACKGROUND), "ink": style::hex(style::INK), "muted": style::hex(style::MUTED),
            "grid": style::hex(style::GRID), "ghost": style::hex(style::GHOST), "delta": style::hex(style::DELTA),
            "seed": style::hex(style::SEED), "ghost_alpha": style::GHOST_ALPHA, "earlier_alpha": style::EARLIER_ALPHA,
            "far_fade": style::FAR_FADE, "far_depth": style::FAR_DEPTH, "events": events_style,
        },
    }))
}

const PLAY_ICON: &str = r#"<svg class="i-play" width="16" height="16" viewBox="0 0 16 16" aria-hidden="true"><path d="M4 2.5v11l9.5-5.5z" fill="currentColor"/></svg><svg class="i-pause" width="16" height="16" viewBox="0 0 16 16" aria-hidden="true"><rect x="3.5" y="2.5" width="3.2" height="11" rx="1" fill="currentColor"/><rect x="9.3" y="2.5" width="3.2" height="11" rx="1" fill="currentColor"/></svg>"#;

/// Builds the player.
pub fn render_html(scene: &Scene, opts: &HtmlOptions) -> Result<String, RenderError> {
    if !(8000..=48_000).contains(&opts.max_audio_rate) {
        return Err(RenderError::options(format!("max audio rate {} Hz is not in 8000..=48000", opts.max_audio_rate)));
    }
    let p = Prepared::new(scene)?;
    let data = payload(&p, opts)?;
    let json = serde_json::to_string(&data)
        .map_err(|e| RenderError::options(format!("cannot serialise the player data: {e}")))?
        .replace('<', "\\u003c");
    let title = escape(&scene.title);
    let subtitle = escape(&scene.subtitle);
    let speeds: String = ["0.25", "0.5", "0.75", "1", "1.25", "1.5", "2"]
        .iter()
        .map(|s| format!("<option value=\"{s}\"{}>{s}\u{d7}</option>", if *s == "1" { " selected" } else { "" }))
        .collect();
    let mut html = String::with_capacity(json.len() + PLAYER_JS.len() + PLAYER_CSS.len() + 4096);
    html.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    html.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    html.push_str(concat!("<meta name=\"generator\" content=\"dram-render ", env!("CARGO_PKG_VERSION"), "\">\n"));
    html.push_str(&format!(
        "<title>{title}</title>\n<style>\n{PLAYER_CSS}</style>\n</head>\n<body>\n<div id=\"app\">\n"
    ));
    html.push_str(&format!("<header><h1>{title}</h1><div id=\"subtitle\">{subtitle}</div></header>\n"));
    html.push_str("<div class=\"card\" id=\"stagecard\">\n<canvas id=\"stage\" aria-label=\"The two people as stick figures\"></canvas>\n<div id=\"controls\">\n");
    html.push_str(&format!(
        "<button id=\"play\" type=\"button\" aria-label=\"Play\" title=\"Play / pause (space)\">{PLAY_ICON}</button>\n"
    ));
    html.push_str("<span id=\"time\">0:00.00</span>\n<input id=\"seek\" type=\"range\" min=\"0\" max=\"0\" step=\"1\" value=\"0\" aria-label=\"Seek\">\n");
    html.push_str(&format!(
        "<label class=\"ctl\">Speed <select id=\"speed\" title=\"Speed (up / down arrows)\">{speeds}</select></label>\n"
    ));
    html.push_str("<label class=\"tog\" id=\"ghost-wrap\" title=\"The recorded avatar as a grey ghost (G)\"><input type=\"checkbox\" id=\"ghost\"> ghost</label>\n");
    html.push_str("<label class=\"tog\" title=\"The pose of one second earlier, faded (E)\"><input type=\"checkbox\" id=\"earlier\"> 1&nbsp;s earlier</label>\n");
    html.push_str("<span id=\"audio\"></span>\n<button id=\"reset\" type=\"button\" title=\"Reset the camera (R, or double-click the figures)\">reset view</button>\n");
    html.push_str("</div>\n</div>\n");
    html.push_str("<div class=\"card\" id=\"plotcard\">\n<canvas id=\"plot\" aria-label=\"mean(delta) over time with events; click to seek\"></canvas>\n<div id=\"tooltip\" hidden></div>\n<div id=\"legend\"></div>\n</div>\n");
    html.push_str("<div id=\"notice\" hidden></div>\n");
    html.push_str("<footer><kbd>space</kbd> play / pause &nbsp; <kbd>&larr;</kbd> <kbd>&rarr;</kbd> one frame (with <kbd>shift</kbd>: one second) &nbsp; <kbd>&uarr;</kbd> <kbd>&darr;</kbd> speed &nbsp; <kbd>Home</kbd> <kbd>End</kbd> &nbsp; <kbd>G</kbd> ghost &nbsp; <kbd>E</kbd> 1&nbsp;s earlier &nbsp; <kbd>R</kbd> reset view &nbsp;&middot;&nbsp; drag the figures to turn the camera, click the plot to seek.<br>");
    html.push_str(concat!(
        "Made by dram-render ",
        env!("CARGO_PKG_VERSION"),
        ". Stick figures by forward kinematics of the poses; the camera is fixed in a three-quarter view.</footer>\n"
    ));
    html.push_str("<pre id=\"status\" hidden></pre>\n</div>\n");
    html.push_str("<script type=\"application/json\" id=\"dram-data\">");
    html.push_str(&json);
    html.push_str("</script>\n<script>\n");
    html.push_str(PLAYER_JS);
    html.push_str("</script>\n</body>\n</html>\n");
    Ok(html)
}

/// Builds the player and writes it atomically to `path`.
pub fn write_html(scene: &Scene, opts: &HtmlOptions, path: &Path) -> Result<OutputInfo, RenderError> {
    let html = render_html(scene, opts)?;
    let n = crate::atomic::write_bytes(path, html.as_bytes())?;
    Ok(OutputInfo { path: path.to_path_buf(), bytes: n })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tests::small_scene;

    fn data_of(html: &str) -> Value {
        let start = html.find("id=\"dram-data\">").unwrap() + "id=\"dram-data\">".len();
        let end = start + html[start..].find("</script>").unwrap();
        serde_json::from_str(&html[start..end]).unwrap()
    }

    fn decode_b64(s: &str) -> Vec<u8> {
        let val = |c: u8| match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            _ => 63,
        };
        let mut out = Vec::new();
        for chunk in s.as_bytes().chunks(4) {
            let n = chunk.iter().filter(|&&c| c != b'=').count();
            let v = chunk.iter().take(n).fold(0u32, |acc, &c| (acc << 6) | u32::from(val(c))) << (6 * (4 - n));
            out.extend_from_slice(&v.to_be_bytes()[1..n]);
        }
        out
    }

    #[test]
    fn self_contained_deterministic_and_decodable() {
        let mut scene = small_scene(60, 30.0);
        scene.title = "A <b>test</b> & \"title\"".into();
        let html = render_html(&scene, &HtmlOptions::default()).unwrap();
        assert_eq!(html, render_html(&scene, &HtmlOptions::default()).unwrap());
        assert!(html.contains("<title>A &lt;b&gt;test&lt;/b&gt; &amp; &quot;title&quot;</title>"));
        for banned in ["http://", "https://", "<script src", "<link", "@import", "url("] {
            assert!(!html.contains(banned), "the player must not reference {banned}");
        }
        let d = data_of(&html);
        assert_eq!(d["frames"], 60);
        assert_eq!(d["title"], "A <b>test</b> & \"title\"", "the payload round-trips '<'");
        let figs = d["figures"].as_array().unwrap();
        assert_eq!(figs.iter().map(|f| f["id"].as_str().unwrap()).collect::<Vec<_>>(), ["ghost", "forecast", "human"]);
        // Decode the forecast's points and compare with the FK points (0.1 mm quantum).
        let p = Prepared::new(&scene).unwrap();
        let fc = p.figure(FigKind::Forecast).unwrap();
        let bytes = decode_b64(figs[1]["data"].as_str().unwrap());
        assert_eq!(bytes.len(), 60 * 15 * 3 * 2);
        let q = d["quantum"].as_f64().unwrap();
        assert_eq!(q, 0.01);
        for (k, v) in fc.points.iter().flat_map(|v| v.iter()).enumerate() {
            let i = i16::from_le_bytes([bytes[2 * k], bytes[2 * k + 1]]);
            assert!((f64::from(i) * q - v).abs() <= 0.005 + 1e-9, "value {k}: {i} vs {v}");
        }
        let delta = d["delta"]["values"].as_array().unwrap();
        assert!(delta[0].is_null() && delta[10].is_number());
        assert_eq!(d["delta"]["ymax"], 0.15);
        assert_eq!(d["labels"]["avatar_short"], "Avatar");
    }

    #[test]
    fn audio_is_embedded_and_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("avatar.wav");
        let x: Vec<f32> = (0..8000).map(|i| (i as f32 * 0.01).sin() * 0.5).collect();
        dram_data::wav::write_mono_i16(&a, 8000, &x).unwrap();
        let mut scene = small_scene(30, 30.0);
        scene.avatar_audio = Some(a.clone());
        let html = render_html(&scene, &HtmlOptions::default()).unwrap();
        assert_eq!(html, render_html(&scene, &HtmlOptions::default()).unwrap(), "deterministic with audio");
        let d = data_of(&html);
        let tracks = d["audio"].as_array().unwrap();
        assert_eq!(tracks.len(), 1);
        assert_eq!((tracks[0]["rate"].as_u64(), tracks[0]["samples"].as_u64()), (Some(8000), Some(8000)));
        assert_eq!(decode_b64(tracks[0]["data"].as_str().unwrap()).len(), 8000);
        let pcm = HtmlOptions { audio_encoding: AudioEncoding::Pcm16, ..HtmlOptions::default() };
        let d = data_of(&render_html(&scene, &pcm).unwrap());
        assert_eq!(d["audio"][0]["encoding"], "pcm16");
        assert_eq!(decode_b64(d["audio"][0]["data"].as_str().unwrap()).len(), 16_000);
        scene.human_audio = Some(dir.path().join("missing.wav"));
        let e = render_html(&scene, &HtmlOptions::default()).unwrap_err().to_string();
        assert!(e.contains("missing.wav"), "{e}");
        let bad = HtmlOptions { max_audio_rate: 100, ..HtmlOptions::default() };
        assert!(render_html(&small_scene(5, 30.0), &bad).unwrap_err().to_string().contains("100 Hz"));
    }

    /// A two-minute 90 fps scene with the ghost stays a few MB without audio.
    #[test]
    fn two_minutes_at_90_fps_is_a_few_megabytes() {
        let scene = small_scene(10_800, 90.0);
        let html = render_html(&scene, &HtmlOptions::default()).unwrap();
        let mb = html.len() as f64 / 1e6;
        assert!(mb > 3.5 && mb < 4.5, "{mb} MB");
    }

    #[test]
    fn write_is_atomic_and_reports_size() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("player.html");
        let info = write_html(&small_scene(10, 30.0), &HtmlOptions::default(), &out).unwrap();
        assert_eq!(info.bytes, std::fs::metadata(&out).unwrap().len());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        assert_eq!(escape("a'b"), "a&#39;b");
        assert_eq!(short("Interlocutor (recorded)"), "Interlocutor");
    }

    /// Characters XML forbids cannot be escaped; they are replaced, and the
    /// ones it allows stay.
    #[test]
    fn escape_replaces_what_xml_forbids() {
        assert_eq!(escape("a\u{1}b\u{1b}c\u{FFFF}"), "a\u{FFFD}b\u{FFFD}c\u{FFFD}");
        assert_eq!(escape("t\tn\nr\r é <&>"), "t\tn\nr\r é &lt;&amp;&gt;");
        let mut sc = small_scene(10, 30.0);
        sc.title = "take\u{1}\u{1b}".into();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("strip.svg");
        crate::write_svg_strip(&sc, &crate::StripOptions::default(), &out).unwrap();
        let text = std::fs::read_to_string(&out).unwrap();
        assert!(!text.chars().any(|c| (c as u32) < 0x20 && !"\t\n\r".contains(c)), "a control character in the SVG");
        assert!(text.contains("take\u{FFFD}\u{FFFD}"));
    }

    /// Names that would end the data script, open a comment or break a
    /// JavaScript string if embedded raw stay inside their context and
    /// round-trip through the payload.
    #[test]
    fn hostile_names_stay_in_their_context() {
        let nasty = "</script><script>alert(1)</script><!-- --> </SCRIPT \u{2028}\u{2029} \"q\" 'a' \\ é 漢 \u{0}\u{1}\u{1b}\r\n";
        let mut scene = small_scene(3, 30.0);
        scene.seed_frames = 1;
        scene.title = nasty.into();
        scene.subtitle = nasty.into();
        scene.labels.avatar = nasty.into();
        scene.labels.human = nasty.into();
        scene.labels.ghost = nasty.into();
        scene.labels.delta = nasty.into();
        let opts = HtmlOptions { hidden_events: vec![nasty.into()], ..HtmlOptions::default() };
        let html = render_html(&scene, &opts).unwrap();
        let lower = html.to_ascii_lowercase();
        assert_eq!(lower.matches("<script").count(), 2, "only the data and the player's script");
        assert_eq!(lower.matches("</script").count(), 2);
        assert!(!html.contains("<!--") && !html.contains("alert(1)</"), "raw markup from a name");
        let raw: Vec<char> = html.chars().filter(|&c| (c as u32) < 0x20 && !"\t\n\r".contains(c)).collect();
        assert!(raw.is_empty(), "raw control characters {raw:?}");
        assert!(html.contains("<h1>&lt;/script&gt;&lt;script&gt;alert(1)"), "the heading is escaped");
        let d = data_of(&html);
        for v in [&d["title"], &d["subtitle"], &d["labels"]["avatar"], &d["labels"]["human"], &d["labels"]["ghost"]] {
            assert_eq!(v, nasty, "a name round-trips through the payload");
        }
        assert_eq!(d["delta"]["label"], nasty);
        assert_eq!(d["options"]["hidden_events"][0], nasty);
        assert_eq!(d["figures"][1]["label"], nasty);
    }

    /// NaN (the delta gaps) reaches the payload as `null`, never as a `NaN`
    /// or `Infinity` token JSON does not have; one frame at either fps
    /// limit is a valid player.
    #[test]
    fn one_frame_and_gaps_serialise_as_valid_json() {
        for fps in [1.0, 1000.0] {
            let mut scene = small_scene(1, fps);
            scene.seed_frames = 1;
            let html = render_html(&scene, &HtmlOptions::default()).unwrap();
            let start = html.find("id=\"dram-data\">").unwrap() + "id=\"dram-data\">".len();
            let text = &html[start..start + html[start..].find("</script>").unwrap()];
            assert!(!text.contains("NaN") && !text.contains("Infinity"), "{fps} fps");
            let d: Value = serde_json::from_str(text).unwrap();
            assert_eq!(
                (d["frames"].as_u64(), d["fps"].as_f64(), d["seed_frames"].as_u64()),
                (Some(1), Some(fps), Some(1))
            );
            assert_eq!(d["delta"]["values"], json!([null]));
            assert!(d["delta"]["ymax"].as_f64().unwrap() > 0.0, "no finite value: the axis still has a height");
            for f in d["figures"].as_array().unwrap() {
                assert_eq!(decode_b64(f["data"].as_str().unwrap()).len(), 15 * 3 * 2, "one frame of {}", f["id"]);
            }
            for k in ["x", "yaw"] {
                assert!(d["figures"][0][k].is_number(), "{k}");
            }
            assert!(d["view"]["box"].as_array().unwrap().iter().all(Value::is_number));
        }
    }
}
