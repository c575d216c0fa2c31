//! Renders a synthetic conversation with every output of dram-render, and
//! prints the file sizes:
//!
//! ```text
//! cargo run -p dram-render --release --example demo -- OUT_DIR [MINUTES]
//! ```
//!
//! The generator's session (`dram_data::synth`) is imported (BVH to
//! quaternions, WAV to features) and rendered. This crate has no model, so
//! the "forecast" is a stand-in: the recorded avatar delayed by 0.1 s and
//! smoothed, and `mean(delta)` is a stand-in that rises after the
//! interlocutor-caused events of the ground truth. The lead's `dram demo`
//! renders real forecasts.

use std::error::Error;
use std::path::PathBuf;

use dram_data::events::{Cause, Role};
use dram_data::featurize::LogEnergy;
use dram_data::import::{ImportOptions, ImportSource, import_dataset};
use dram_data::session::read_session;
use dram_data::synth::{SynthConfig, generate};
use dram_render::{GifOptions, HtmlOptions, KeyFrames, Scene, StripOptions, write_gif, write_html, write_svg_strip};

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(args.get(1).map(String::as_str).unwrap_or("render-demo"));
    let minutes: f64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(2.0);
    std::fs::create_dir_all(&out)?;
    let data = out.join("data");
    let cfg = SynthConfig { sessions: 1, minutes, interlocutors: 1, overwrite: true, ..SynthConfig::default() };
    let synth = generate(&cfg, &data)?;
    let take = synth.takes[0].clone();
    let mut opts = ImportOptions::new(ImportSource::Directory(data.clone()), out.join("imported"));
    opts.overwrite = true;
    import_dataset(&opts, &LogEnergy)?;
    let session = read_session(&out.join("imported").join("sessions").join(&take))?;
    let (t_count, p) = (session.avatar_pose.rows, session.avatar_pose.cols);
    let fps = session.meta.fps;

    // Stand-in forecast: recorded avatar, 9 frames late, averaged over 5 frames.
    let rec = &session.avatar_pose.data;
    let mut forecast = vec![0.0f32; rec.len()];
    for t in 0..t_count {
        for k in 0..p {
            let mut acc = 0.0;
            for d in 0..5 {
                let s = t.saturating_sub(9 + d);
                acc += rec[s * p + k];
            }
            forecast[t * p + k] = acc / 5.0;
        }
    }
    let seed = (2.0 * fps) as usize;
    // Stand-in mean(delta): a base level with bumps after interlocutor-caused events.
    let mut delta = vec![0.06f32; t_count];
    if let Some(ev) = &session.events {
        for e in ev.events.iter().filter(|e| e.person == Role::MainAgent && e.cause == Cause::Interlocutor) {
            let c = e.time * fps;
            for (t, d) in delta.iter_mut().enumerate() {
                let x = (t as f64 - c) / (0.35 * fps);
                *d += (0.22 * (-x * x).exp()) as f32;
            }
        }
    }
    for (t, d) in delta.iter_mut().enumerate() {
        *d += 0.015 * ((t as f32) * 0.05).sin();
        if t < seed {
            *d = f32::NAN;
        }
    }

    let mut scene = Scene::from_session(&session, forecast)?;
    scene.subtitle = format!(
        "synthetic conversation \u{b7} stand-in forecast (recorded avatar, delayed) \u{b7} {:.0} s at {fps} fps",
        t_count as f64 / fps
    );
    scene.delta = Some(delta);
    scene.seed_frames = seed;
    scene.avatar_audio = Some(data.join(format!("{take}_main-agent.wav")));
    scene.human_audio = Some(data.join(format!("{take}_interloctr.wav")));

    let html = write_html(&scene, &HtmlOptions::default(), &out.join("player.html"))?;
    let mut no_audio = scene.clone();
    no_audio.avatar_audio = None;
    no_audio.human_audio = None;
    let html_silent = write_html(&no_audio, &HtmlOptions::default(), &out.join("player-silent.html"))?;
    let gif10 =
        write_gif(&scene, &GifOptions { duration: Some(10.0), ..GifOptions::default() }, &out.join("clip-10s.gif"))?;
    let strip = write_svg_strip(
        &scene,
        &StripOptions { frames: KeyFrames::Even(6), ..StripOptions::default() },
        &out.join("strip.svg"),
    )?;
    println!("{} frames at {fps} fps ({:.1} s)", t_count, t_count as f64 / fps);
    for info in [&html, &html_silent, &gif10, &strip] {
        println!("{:>10} bytes  {}", info.bytes, info.path.display());
    }
    if args.iter().any(|a| a == "--full-gif") {
        let gif = write_gif(&scene, &GifOptions::default(), &out.join("full.gif"))?;
        println!("{:>10} bytes  {}", gif.bytes, gif.path.display());
    }
    Ok(())
}
