//! `dram render`: a self-contained HTML player (and optionally a GIF and an
//! SVG strip) of a forecast next to the interlocutor.

use crate::cmd_forecast::{fit_ratio, forecast_drawn, load_model};
use crate::sessions::{Loaded, load, resolve};
use dram_model::{ForecastMode, Model};
use dram_render::{GifOptions, HtmlOptions, Scene, StripOptions, write_gif, write_html, write_svg_strip};
use std::path::{Path, PathBuf};

/// The WAV a session's `meta.json` names for `who`, and the channel of it
/// that is their voice when one was named at import (`None`: all of them,
/// averaged); one named but not found is said on stderr (the player then
/// has no sound for it).
fn source_wav(s: &Loaded, who: &str) -> Option<(PathBuf, Option<u16>)> {
    let person = s.s.meta.extra.get("source")?.get(who)?;
    let w = person.get("wav")?.as_str()?;
    let channel = person.get("wav_channel").and_then(|c| c.as_u64()).and_then(|c| u16::try_from(c).ok());
    let found = resolve(&s.dir, w).map(|p| (p, channel));
    if found.is_none() {
        eprintln!(
            "dram: warning: {}: the {who}'s recording {w} (from meta.json) is not there; the player has no sound for it",
            s.dir.display()
        );
    }
    found
}

/// The seed of `--seed-seconds` in frames of `s`: a finite time >= 0 (at
/// least one frame), shorter than the session (a seed of all of it leaves
/// nothing to forecast).
fn seed_frames(seconds: f64, s: &Loaded) -> Result<usize, String> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        return Err(format!("--seed-seconds {seconds}: expected a finite number of seconds >= 0"));
    }
    let seed = ((seconds * s.s.meta.fps).round() as usize).max(1);
    if seed >= s.s.frames() {
        return Err(format!(
            "{}: the session has {} frames ({:.1} s); --seed-seconds {seconds} ({seed} frames) leaves none to forecast",
            s.dir.display(),
            s.s.frames(),
            s.s.frames() as f64 / s.s.meta.fps
        ));
    }
    Ok(seed)
}

/// The scene of a forecast of `s` (`pose [T, p]`, `delta [T, p]` or none).
pub(crate) fn scene(
    s: &Loaded,
    pose: Vec<f32>,
    delta: Option<&[f32]>,
    first_forecast: usize,
    audio: bool,
) -> Result<Scene, String> {
    let mut sc = Scene::from_session(&s.s, pose).map_err(|e| e.to_string())?;
    let p = s.s.avatar_pose.cols;
    if let Some(d) = delta {
        sc.delta = Some(
            d.chunks_exact(p)
                .enumerate()
                .map(|(t, row)| if t < first_forecast { f32::NAN } else { row.iter().sum::<f32>() / p as f32 })
                .collect(),
        );
    }
    sc.seed_frames = first_forecast;
    if audio {
        if let Some((p, c)) = source_wav(s, "avatar") {
            (sc.avatar_audio, sc.avatar_audio_channel) = (Some(p), c);
        }
        if let Some((p, c)) = source_wav(s, "human") {
            (sc.human_audio, sc.human_audio_channel) = (Some(p), c);
        }
    }
    Ok(sc)
}

/// Forecasts `s` with `model` (at `ratio` times the model's rate: drawn at
/// the session's, see [`fit_ratio`]) free-running after `seed_frames`
/// session frames and writes the player (and the extras).
pub(crate) fn render(
    model: &Model,
    ratio: usize,
    s: &Loaded,
    seed_frames: usize,
    out: &Path,
    gif: Option<&Path>,
    svg: Option<&Path>,
    audio: bool,
) -> Result<(), String> {
    check_outputs(out, gif, svg)?;
    let f = forecast_drawn(model, ratio, &s.streams(), ForecastMode::Autoregressive { seed_frames }, true)?;
    let mut sc = scene(s, f.pose, f.delta.as_deref(), f.first_forecast, audio)?;
    let fps = s.s.meta.fps;
    sc.subtitle = format!(
        "{} {} model, free-running after {:.1} s of recorded pose{}",
        model.config().variant(),
        model.config().kind.label(),
        seed_frames as f64 / fps,
        if ratio > 1 { format!(", drawn at {fps} fps from the model's {}", model.config().fps) } else { String::new() }
    );
    write_all(&sc, out, gif, svg)
}

/// Checks the output paths before anything runs, and that they are distinct files.
fn check_outputs(out: &Path, gif: Option<&Path>, svg: Option<&Path>) -> Result<(), String> {
    crate::outputs::check_file("--out", out)?;
    gif.map(|g| crate::outputs::check_file("--gif", g)).transpose()?;
    svg.map(|v| crate::outputs::check_file("--svg", v)).transpose()?;
    // Nor two of them one file: the GIF written over the player.
    let extras = [("--gif", gif), ("--svg", svg)];
    let mut all = vec![("--out", out)];
    all.extend(extras.iter().filter_map(|(f, p)| Some((*f, (*p)?))));
    crate::outputs::distinct(&all)
}

/// Writes the player and the extras; if one fails, none of them stays.
fn write_all(sc: &Scene, out: &Path, gif: Option<&Path>, svg: Option<&Path>) -> Result<(), String> {
    let mut o = crate::outputs::Outputs::default();
    o.write(out, |p| write_html(sc, &HtmlOptions::default(), p).map(|_| ()).map_err(|e| e.to_string()))?;
    if let Some(g) = gif {
        o.write(g, |p| {
            write_gif(sc, &GifOptions { duration: Some(20.0), ..GifOptions::default() }, p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        })?;
    }
    if let Some(v) = svg {
        o.write(v, |p| write_svg_strip(sc, &StripOptions::default(), p).map(|_| ()).map_err(|e| e.to_string()))?;
    }
    o.keep();
    Ok(())
}

pub(crate) fn main(a: &crate::RenderArgs) -> Result<(), String> {
    let s = load(&a.session)?;
    check_outputs(&a.out, a.gif.as_deref(), a.svg.as_deref())?;
    // Nor one of its inputs: the player written over the recorded WAV it embeds.
    let mut inputs = crate::sessions::session_inputs("--session", &s);
    inputs.extend(a.model.as_deref().map(|m| crate::outputs::Input::file("model --model", m)));
    inputs.extend(a.forecast.as_deref().map(|f| crate::outputs::Input::dir("forecast --forecast", f)));
    for (flag, out) in [("--out", Some(&a.out)), ("--gif", a.gif.as_ref()), ("--svg", a.svg.as_ref())] {
        out.map(|o| crate::outputs::not_an_input(flag, o, &inputs)).transpose()?;
    }
    let model = match &a.model {
        Some(m) => {
            let model = load_model(m)?;
            let ratio = fit_ratio(&model, &s, m)?;
            Some((model, ratio))
        }
        None => None,
    };
    match (&model, &a.forecast) {
        (Some((m, ratio)), None) => {
            let seed = seed_frames(a.seed_seconds, &s)?;
            render(m, *ratio, &s, seed, &a.out, a.gif.as_deref(), a.svg.as_deref(), !a.no_audio)?;
        }
        (None, Some(dir)) => {
            // A forecast written by `dram forecast`.
            let pose = dram_data::npy::read(&dir.join("avatar_pose.npy")).map_err(|e| e.to_string())?;
            let delta = dir.join("delta.npy");
            let delta =
                if delta.exists() { Some(dram_data::npy::read(&delta).map_err(|e| e.to_string())?.data) } else { None };
            let first = delta
                .as_ref()
                .and_then(|d| d.chunks_exact(pose.cols.max(1)).position(|r| r.iter().any(|v| *v != 0.0)))
                .unwrap_or(0);
            let sc = scene(&s, pose.data, delta.as_deref(), first, !a.no_audio)?;
            write_all(&sc, &a.out, a.gif.as_deref(), a.svg.as_deref())?;
        }
        _ => return Err("give either --model (forecast now) or --forecast DIR (a `dram forecast` output)".into()),
    }
    println!(
        "player: {}{}{}",
        a.out.display(),
        a.gif.as_ref().map_or(String::new(), |g| format!(", gif: {}", g.display())),
        a.svg.as_ref().map_or(String::new(), |g| format!(", strip: {}", g.display()))
    );
    Ok(())
}
