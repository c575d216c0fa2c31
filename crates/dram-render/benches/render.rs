//! Rendering throughput on the workload `dram demo` and `dram render` meet: a
//! two-minute session at 90 fps (10 800 frames) with the ghost and
//! `mean(delta)`: the HTML player (without audio), a 10 s GIF at 800 x 450
//! and 30 fps, and a strip of six key frames.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dram_data::Skeleton;
use dram_data::quat::{Axis, Quat};
use dram_render::{GifOptions, HtmlOptions, KeyFrames, Scene, StripOptions, render_gif, render_html, render_svg_strip};

fn scene(frames: usize, fps: f64) -> Scene {
    let (mut fc, mut hu, mut gh) = (Vec::new(), Vec::new(), Vec::new());
    for t in 0..frames {
        let s = t as f64 / fps;
        for j in 0..12 {
            let q = match j {
                3 => Quat::about(Axis::X, 0.3 * (6.0 * s).sin()),
                5 => Quat::about(Axis::Z, 1.2 + 0.2 * (1.3 * s).sin()),
                6 => Quat::about(Axis::Y, 0.8 + 0.4 * (2.1 * s).sin()),
                9 => Quat::about(Axis::Z, -1.2),
                _ => Quat::IDENTITY,
            };
            fc.extend(q.to_f32());
            gh.extend(if j == 6 { Quat::about(Axis::Y, 0.7) } else { q }.to_f32());
            let qh = match j {
                3 => Quat::about(Axis::Y, 0.3 * (2.0 * s).sin()),
                5 => Quat::about(Axis::Z, 1.2),
                9 => Quat::about(Axis::Z, -0.9 + 0.5 * (4.0 * s).sin()),
                _ => Quat::IDENTITY,
            };
            hu.extend(qh.to_f32());
        }
    }
    let sk = Skeleton::reference();
    let mut scene = Scene::new(fps, sk.clone(), sk, fc, hu);
    scene.avatar_recorded = Some(gh);
    scene.delta = Some((0..frames).map(|t| 0.1 + 0.05 * (t as f32 * 0.01).sin()).collect());
    scene
}

fn benches(c: &mut Criterion) {
    let s = scene(10_800, 90.0);
    let mut g = c.benchmark_group("render_2min_90fps");
    g.sample_size(10);
    g.throughput(Throughput::Elements(10_800));
    g.bench_function("html_player_no_audio", |b| b.iter(|| render_html(&s, &HtmlOptions::default()).unwrap().len()));
    g.bench_function("svg_strip_6_frames", |b| {
        let o = StripOptions { frames: KeyFrames::Even(6), ..StripOptions::default() };
        b.iter(|| render_svg_strip(&s, &o).unwrap().len())
    });
    g.throughput(Throughput::Elements(300));
    g.bench_function("gif_10s_800x450_30fps", |b| {
        let o = GifOptions { duration: Some(10.0), ..GifOptions::default() };
        b.iter(|| render_gif(&s, &o).unwrap().len())
    });
    g.finish();
}

criterion_group!(render, benches);
criterion_main!(render);
