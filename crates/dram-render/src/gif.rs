//! The animated GIF: the two figures (and the ghost, and optionally the pose
//! of one second earlier) under a title and the time, above a strip with
//! `mean(delta)`, who is speaking (from the events' phrases) and a moving
//! cursor.
//!
//! GIF delays are whole hundredths of a second, so no GIF plays at 90 fps:
//! frames are resampled by time at `fps` (30 by default). Frame `k` shows
//! time `start + k / fps` and lasts `round(100 (k + 1) / fps) - round(100 k
//! / fps)` hundredths (3, 4, 3, ... at 30 fps), so the GIF keeps real time
//! on average. Drawing uses our own anti-aliased rasteriser ([`crate::raster`])
//! and a fixed palette of under 128 colours (ramps from the background to
//! each ink); encoding uses our own LZW and GIF89a writer.

use std::path::Path;

use crate::OutputInfo;
use crate::error::RenderError;
use crate::figure::NOSE_REACH;
use crate::gifenc::GifWriter;
use crate::raster::{Canvas, Mask};
use crate::scene::{Fig, FigKind, Prepared, Scene, frame_at, nice_ceiling};
use crate::style::{self, Rgb};
use crate::view::{Camera, Fit};

/// Options of [`render_gif`].
#[derive(Debug, Clone, PartialEq)]
pub struct GifOptions {
    /// Width in pixels (160..=1920); the height is 9/16 of it.
    pub width: u32,
    /// Frames per second of the GIF (1..=50; 30 by default).
    pub fps: f64,
    /// Start time in seconds.
    pub start: f64,
    /// Length in seconds (`None`: to the end of the scene).
    pub duration: Option<f64>,
    /// Draw the recorded avatar as a ghost (when the scene has it).
    pub ghost: bool,
    /// Draw the pose of one second earlier, faded.
    pub earlier: bool,
    /// Draw the `mean(delta)` strip (when the scene has the series).
    pub plot: bool,
    /// Loop forever.
    pub loop_forever: bool,
}

impl Default for GifOptions {
    fn default() -> Self {
        GifOptions {
            width: 800,
            fps: 30.0,
            start: 0.0,
            duration: None,
            ghost: true,
            earlier: false,
            plot: true,
            loop_forever: true,
        }
    }
}

/// Levels of each ink's ramp from the background.
const RAMP: [f64; 5] = [0.2, 0.4, 0.6, 0.8, 1.0];
/// Far-side shading steps (fractions of the background mixed in).
const SHADES: [f64; 4] = [0.0, 0.15, 0.3, style::FAR_FADE];

fn head_fill(c: Rgb) -> Rgb {
    style::mix(c, style::BACKGROUND, 0.88)
}

fn speech_tint(c: Rgb) -> Rgb {
    style::mix(c, style::BACKGROUND, 0.55)
}

fn delta_fill() -> Rgb {
    style::mix(style::DELTA, style::BACKGROUND, 0.82)
}

/// The palette: the background, then a ramp for every ink.
fn palette() -> Vec<Rgb> {
    let mut inks = vec![style::INK, style::MUTED, style::GRID, style::SEED, style::GHOST, style::DELTA, delta_fill()];
    for c in [style::AVATAR, style::HUMAN] {
        inks.extend(SHADES.iter().map(|&s| style::mix(c, style::BACKGROUND, s)));
        inks.push(head_fill(c));
        inks.push(speech_tint(c));
    }
    let mut pal = vec![style::BACKGROUND];
    for ink in inks {
        for &l in &RAMP {
            let c = style::mix(style::BACKGROUND, ink, l);
            if !pal.contains(&c) {
                pal.push(c);
            }
        }
    }
    pal
}

/// Nearest-palette-colour lookup on 6 bits per channel, filled lazily.
struct Quantizer {
    pal: Vec<Rgb>,
    lut: Vec<u8>,
}

impl Quantizer {
    fn new(pal: Vec<Rgb>) -> Quantizer {
        Quantizer { pal, lut: vec![u8::MAX; 1 << 18] }
    }

    fn index(&mut self, c: Rgb) -> u8 {
        let key = (usize::from(c[0] >> 2) << 12) | (usize::from(c[1] >> 2) << 6) | usize::from(c[2] >> 2);
        let cached = self.lut[key];
        if cached != u8::MAX {
            return cached;
        }
        let q = |v: u8| i32::from(v & 0xFC) + 2;
        let (r, g, b) = (q(c[0]), q(c[1]), q(c[2]));
        let mut best = (i32::MAX, 0usize);
        for (i, p) in self.pal.iter().enumerate() {
            let d = (r - i32::from(p[0])).pow(2) + (g - i32::from(p[1])).pow(2) + (b - i32::from(p[2])).pow(2);
            if d < best.0 {
                best = (d, i);
            }
        }
        let i = best.1 as u8;
        self.lut[key] = i;
        i
    }
}

/// Pixel layout of a frame.
struct Layout {
    w: usize,
    h: usize,
    u: f64,
    text: usize,
    small: usize,
    fit: Fit,
    label_y: f64,
    plot: Option<PlotArea>,
}

struct PlotArea {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    ymax: f64,
    rows: [f64; 2],
    row_h: f64,
}

impl Layout {
    fn new(p: &Prepared<'_>, opts: &GifOptions, ghost: bool) -> Layout {
        let w = opts.width as usize;
        let h = ((opts.width as f64 * 9.0 / 16.0).round() as usize).max(90) & !1;
        let u = w as f64 / 800.0;
        let text = if w >= 560 { 2 } else { 1 };
        let small = if w >= 1200 { 2 } else { 1 };
        let header = 34.0 * u;
        let has_plot = opts.plot && p.scene.delta.is_some();
        let plot_h = if has_plot { 92.0 * u } else { 0.0 };
        let label_h = (if ghost { 34.0 } else { 24.0 }) * u;
        let fig_bottom = h as f64 - plot_h - label_h;
        let fit = Fit::new(p.view_box, 10.0 * u, header, w as f64 - 20.0 * u, (fig_bottom - header).max(10.0));
        let plot = has_plot.then(|| {
            let (x0, x1) = (64.0 * u, w as f64 - 18.0 * u);
            let y1 = h as f64 - 16.0 * u;
            let row_h = 6.0 * u;
            let top = h as f64 - plot_h + 6.0 * u;
            let rows = [top, top + row_h + 3.0 * u];
            let y0 = rows[1] + row_h + 8.0 * u;
            PlotArea { x0, x1, y0, y1, ymax: nice_ceiling(p.delta_max()), rows, row_h }
        });
        Layout { w, h, u, text, small, fit, label_y: fig_bottom + 4.0 * u, plot }
    }
}

impl PlotArea {
    fn x(&self, t: f64, duration: f64) -> f64 {
        self.x0 + (self.x1 - self.x0) * (t / duration.max(1e-9)).clamp(0.0, 1.0)
    }

    fn y(&self, v: f64) -> f64 {
        self.y1 - (self.y1 - self.y0) * (v / self.ymax).clamp(0.0, 1.0)
    }
}

/// Draws what does not move: the title, the plot's series, speech rows and axis.
fn draw_static(c: &mut Canvas, p: &Prepared<'_>, l: &Layout) {
    let u = l.u;
    // The title, shortened to leave room for the time at the right.
    let room = ((l.w as f64 - 150.0 * u) / (crate::font::ADVANCE * l.text) as f64).max(4.0) as usize;
    let mut title: String = p.scene.title.chars().take(room).collect();
    if p.scene.title.chars().count() > room {
        title = title.chars().take(room.saturating_sub(3)).collect::<String>() + "...";
    }
    c.text((14.0 * u) as i64, (10.0 * u) as i64, &title, l.text, style::INK);
    let Some(a) = &l.plot else { return };
    let dur = p.duration();
    let fps = p.scene.fps;
    // Seed frames, shaded.
    if p.scene.seed_frames > 0 {
        let xs = a.x(p.scene.seed_frames as f64 / fps, dur);
        c.rect(a.x0 as i64, a.y0 as i64, xs as i64, a.y1 as i64, style::SEED, 1.0);
    }
    // Who speaks: phrases (or turns when there are no phrases) of each person.
    let kind = if p.events.iter().any(|e| e.kind == dram_data::events::EventType::Phrase) {
        dram_data::events::EventType::Phrase
    } else {
        dram_data::events::EventType::Turn
    };
    for e in p.events.iter().filter(|e| e.kind == kind) {
        let (row, col) = match e.person {
            dram_data::events::Role::Interlocutor => (a.rows[0], speech_tint(style::HUMAN)),
            dram_data::events::Role::MainAgent => (a.rows[1], speech_tint(style::AVATAR)),
        };
        let (x0, x1) = (a.x(e.time, dur), a.x(e.end.unwrap_or(e.time + 0.1), dur));
        c.rect(
            x0.round() as i64,
            row as i64,
            (x1.round() as i64).max(x0.round() as i64 + 1),
            (row + a.row_h) as i64,
            col,
            1.0,
        );
    }
    c.line((a.x0, a.y1 + 0.5), (a.x1, a.y1 + 0.5), 1.0 * u, style::GRID, 1.0);
    c.line((a.x0, a.y0), (a.x1, a.y0), 1.0 * u, style::GRID, 1.0);
    let small = l.small;
    let top_label = format!("{}", a.ymax);
    c.text(
        (a.x0 - 8.0 * u) as i64 - crate::font::text_width(&top_label, small) as i64,
        a.y0 as i64 - 3,
        &top_label,
        small,
        style::MUTED,
    );
    c.text(
        (a.x0 - 8.0 * u) as i64 - crate::font::text_width("0", small) as i64,
        a.y1 as i64 - 7,
        "0",
        small,
        style::MUTED,
    );
    c.text((6.0 * u) as i64, ((a.y0 + a.y1) / 2.0) as i64 - 4, "mean(\u{3b4})", small, style::DELTA);
    c.text((6.0 * u) as i64, a.rows[0] as i64 - 2, "speech", small, style::MUTED);
    // The series: per pixel column, the mean as a filled area and a line.
    let Some(delta) = &p.scene.delta else { return };
    let cols = (a.x1 - a.x0).max(1.0) as usize;
    let n = delta.len();
    let mut prev: Option<(f64, f64)> = None;
    for col in 0..cols {
        let f0 = col * n / cols;
        let f1 = ((col + 1) * n / cols).max(f0 + 1).min(n);
        let vals: Vec<f64> = delta[f0..f1].iter().filter(|v| v.is_finite()).map(|&v| f64::from(v)).collect();
        if vals.is_empty() {
            prev = None;
            continue;
        }
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        let x = a.x0 + col as f64 + 0.5;
        let y = a.y(mean);
        c.rect(x as i64, y.round() as i64, x as i64 + 1, a.y1 as i64, delta_fill(), 1.0);
        if let Some(pr) = prev {
            c.line(pr, (x, y), 1.6 * u, style::DELTA, 1.0);
        }
        prev = Some((x, y));
    }
}

/// How one figure is drawn.
#[derive(Clone, Copy)]
struct FigStyle {
    color: Rgb,
    /// `None`: opaque with depth shading; `Some(alpha)`: translucent, flat.
    alpha: Option<f64>,
    width: f64,
}

fn draw_figure(c: &mut Canvas, m: &mut Mask, fig: &Fig, t: usize, cam: &Camera, fit: &Fit, st: FigStyle) {
    let proj = fig.project(t, cam);
    let px: Vec<(f64, f64)> = proj.iter().map(|&q| fit.px(q)).collect();
    let root_depth = fig.root(cam).depth;
    let scale = fit.scale();
    let head = fig.topo.head;
    let at = |i: usize| px.get(i).copied().unwrap_or((f64::NAN, f64::NAN));
    let head_geom = head.map(|h| {
        let (b, tp) = (at(h.base), at(h.tip));
        let centre = ((b.0 + tp.0) / 2.0, (b.1 + tp.1) / 2.0);
        let nose_end = at(h.nose);
        let nose_start =
            (centre.0 + (nose_end.0 - centre.0) / NOSE_REACH, centre.1 + (nose_end.1 - centre.1) / NOSE_REACH);
        (centre, h.radius * scale, nose_start, nose_end)
    });
    let hand_r = 0.75 * st.width;
    match st.alpha {
        Some(alpha) => {
            for &(a, b) in &fig.topo.bones {
                m.line(at(a), at(b), st.width);
            }
            if let Some((centre, r, ns, ne)) = head_geom {
                m.ring(centre, r, 0.6 * st.width);
                m.line(ns, ne, 0.6 * st.width);
            }
            for &hd in &fig.topo.hands {
                m.disc(at(hd), hand_r);
            }
            m.composite(c, st.color, alpha);
        }
        None => {
            let mut order: Vec<(f64, usize)> = fig
                .topo
                .bones
                .iter()
                .enumerate()
                .map(|(k, &(a, b))| {
                    let d = 0.5 * (proj.get(a).map_or(0.0, |q| q.depth) + proj.get(b).map_or(0.0, |q| q.depth));
                    (d, k)
                })
                .collect();
            order.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            let shade = |depth: f64| {
                let f = style::far_fade(depth - root_depth);
                let step = SHADES.iter().copied().min_by(|a, b| (a - f).abs().total_cmp(&(b - f).abs())).unwrap_or(0.0);
                style::mix(st.color, style::BACKGROUND, step)
            };
            for (d, k) in order {
                if let Some(&(a, b)) = fig.topo.bones.get(k) {
                    c.line(at(a), at(b), st.width, shade(d), 1.0);
                }
            }
            for &hd in &fig.topo.hands {
                let d = proj.get(hd).map_or(0.0, |q| q.depth);
                c.disc(at(hd), hand_r, shade(d), 1.0);
            }
            if let Some((centre, r, ns, ne)) = head_geom {
                c.disc(centre, r, head_fill(st.color), 1.0);
                c.ring(centre, r, 0.6 * st.width, st.color, 1.0);
                c.line(ns, ne, 0.6 * st.width, st.color, 1.0);
            }
        }
    }
}

fn format_time(t: f64) -> String {
    format!("{t:.2} s")
}

/// Renders the GIF in memory.
pub fn render_gif(scene: &Scene, opts: &GifOptions) -> Result<Vec<u8>, RenderError> {
    if !(160..=1920).contains(&opts.width) {
        return Err(RenderError::options(format!("GIF width {} is not in 160..=1920", opts.width)));
    }
    if !(opts.fps.is_finite() && (1.0..=50.0).contains(&opts.fps)) {
        return Err(RenderError::options(format!(
            "GIF fps {} is not in [1, 50] (GIF delays are hundredths of a second)",
            opts.fps
        )));
    }
    let p = Prepared::new(scene)?;
    let total = p.duration();
    if !(opts.start.is_finite() && opts.start >= 0.0 && opts.start < total) {
        return Err(RenderError::options(format!(
            "GIF start {} s is not inside the scene (0 to {total:.3} s)",
            opts.start
        )));
    }
    let length = match opts.duration {
        Some(d) if d.is_finite() && d > 0.0 => d.min(total - opts.start),
        Some(d) => return Err(RenderError::options(format!("GIF duration {d} s is not positive"))),
        None => total - opts.start,
    };
    let ghost = opts.ghost && p.figure(FigKind::Ghost).is_some();
    let l = Layout::new(&p, opts, ghost);
    let mut q = Quantizer::new(palette());
    let mut base = Canvas::new(l.w, l.h, style::BACKGROUND);
    draw_static(&mut base, &p, &l);
    let pal = q.pal.clone();
    let mut gif = GifWriter::new(l.w, l.h, &pal, opts.loop_forever);
    let mut canvas = base.clone();
    let mut mask = Mask::new(l.w, l.h);
    let mut indices = vec![0u8; l.w * l.h];
    let n = ((length * opts.fps).ceil() as usize).max(1);
    let u = l.u;
    let cam = p.camera;
    let fps = scene.fps;
    let second = fps.round() as usize;
    for k in 0..n {
        let t = opts.start + k as f64 / opts.fps;
        let frame = frame_at(t, fps, p.frames);
        canvas.px.copy_from_slice(&base.px);
        // Labels under the figures.
        for kind in [FigKind::Forecast, FigKind::Human] {
            if let Some(f) = p.figure(kind) {
                let (x, _) = l.fit.px(f.root(&cam));
                let label = p.label(kind);
                let w = crate::font::text_width(label, l.text) as f64;
                canvas.text((x - w / 2.0) as i64, l.label_y as i64, label, l.text, kind.color());
                if kind == FigKind::Forecast && ghost {
                    let g = p.label(FigKind::Ghost);
                    let gw = crate::font::text_width(g, l.small) as f64;
                    canvas.text((x - gw / 2.0) as i64, (l.label_y + 17.0 * u) as i64, g, l.small, style::GHOST);
                }
            }
        }
        let time = format_time(t);
        let tw = crate::font::text_width(&time, l.text) as i64;
        canvas.text(l.w as i64 - (14.0 * u) as i64 - tw, (10.0 * u) as i64, &time, l.text, style::INK);
        if opts.earlier && frame >= second {
            for f in p.figures.iter().filter(|f| f.kind != FigKind::Ghost) {
                let st = FigStyle { color: f.kind.color(), alpha: Some(style::EARLIER_ALPHA), width: 3.0 * u };
                draw_figure(&mut canvas, &mut mask, f, frame - second, &cam, &l.fit, st);
            }
        }
        if ghost && let Some(g) = p.figure(FigKind::Ghost) {
            let st = FigStyle { color: style::GHOST, alpha: Some(style::GHOST_ALPHA), width: 4.0 * u };
            draw_figure(&mut canvas, &mut mask, g, frame, &cam, &l.fit, st);
        }
        for f in p.figures.iter().filter(|f| f.kind != FigKind::Ghost) {
            let st = FigStyle { color: f.kind.color(), alpha: None, width: 5.0 * u };
            draw_figure(&mut canvas, &mut mask, f, frame, &cam, &l.fit, st);
        }
        if let Some(a) = &l.plot {
            let x = a.x(t, total);
            canvas.line((x, a.rows[0] - 2.0 * u), (x, a.y1), 1.5 * u, style::INK, 1.0);
            if let Some(v) = p.scene.delta.as_ref().and_then(|d| d.get(frame)).filter(|v| v.is_finite()) {
                canvas.disc((x, a.y(f64::from(*v))), 3.0 * u, style::DELTA, 1.0);
            }
        }
        for (dst, px) in indices.iter_mut().zip(&canvas.px) {
            *dst = q.index(*px);
        }
        let delay = ((100 * (k + 1)) as f64 / opts.fps).round() - ((100 * k) as f64 / opts.fps).round();
        gif.add(&indices, delay.max(1.0) as u32);
    }
    Ok(gif.finish())
}

/// Renders the GIF and writes it atomically to `path`.
pub fn write_gif(scene: &Scene, opts: &GifOptions, path: &Path) -> Result<OutputInfo, RenderError> {
    let bytes = render_gif(scene, opts)?;
    let n = crate::atomic::write_bytes(path, &bytes)?;
    Ok(OutputInfo { path: path.to_path_buf(), bytes: n })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gifenc::tests::decode;
    use crate::scene::tests::small_scene;

    /// Pixels within `tol` of `c` in columns `x0..x1`.
    fn count(frame: &[u8], w: usize, x0: usize, x1: usize, c: Rgb, tol: i32) -> usize {
        frame
            .chunks_exact(4)
            .enumerate()
            .filter(|(i, p)| {
                let x = i % w;
                x >= x0 && x < x1 && (0..3).all(|k| (i32::from(p[k]) - i32::from(c[k])).abs() <= tol)
            })
            .count()
    }

    #[test]
    fn palette_is_small_and_distinct() {
        let p = palette();
        assert!(p.len() < 128, "{}", p.len());
        assert_eq!(p[0], style::BACKGROUND);
        assert!(p.contains(&style::AVATAR) && p.contains(&style::HUMAN));
        let mut q = Quantizer::new(p.clone());
        assert_eq!(q.index(style::AVATAR), p.iter().position(|c| *c == style::AVATAR).unwrap() as u8);
        assert_eq!(q.index([254, 255, 253]), 0);
    }

    #[test]
    fn real_time_delays_both_figures_and_determinism() {
        let scene = small_scene(90, 30.0); // 3 s
        let opts = GifOptions { width: 400, ..GifOptions::default() };
        let bytes = render_gif(&scene, &opts).unwrap();
        assert_eq!(bytes, render_gif(&scene, &opts).unwrap(), "same input, same bytes");
        let (w, h, frames, delays) = decode(&bytes);
        assert_eq!((w, h), (400, 224));
        // 90 frames at 30 fps; merged identical frames keep the total.
        let total: u32 = delays.iter().map(|&d| u32::from(d)).sum();
        assert_eq!(total, 300, "{delays:?}");
        assert!(delays[..3] == [3, 4, 3] || frames.len() < 90, "{delays:?}");
        let first = &frames[0];
        let avatar_left = count(first, w, 0, w / 2, style::AVATAR, 6);
        let avatar_right = count(first, w, w / 2, w, style::AVATAR, 6);
        let human_right = count(first, w, w / 2, w, style::HUMAN, 6);
        let human_left = count(first, w, 0, w / 2, style::HUMAN, 6);
        assert!(avatar_left > 150 && human_right > 150, "{avatar_left} {human_right}");
        assert!(avatar_right < avatar_left / 4 && human_left < human_right / 4, "{avatar_right} {human_left}");
        // The avatar nods: later frames differ from the first.
        assert_ne!(frames[0], frames[frames.len() / 2]);
    }

    #[test]
    fn sections_and_option_errors() {
        let scene = small_scene(90, 30.0);
        let opts = GifOptions { width: 200, start: 1.0, duration: Some(0.5), earlier: true, ..GifOptions::default() };
        let (_, _, _, delays) = decode(&render_gif(&scene, &opts).unwrap());
        assert_eq!(delays.iter().map(|&d| u32::from(d)).sum::<u32>(), 50);
        let bad = |o: GifOptions| render_gif(&scene, &o).unwrap_err().to_string();
        assert!(bad(GifOptions { width: 10, ..GifOptions::default() }).contains("width 10"));
        assert!(bad(GifOptions { fps: 90.0, ..GifOptions::default() }).contains("hundredths"));
        assert!(bad(GifOptions { start: 5.0, ..GifOptions::default() }).contains("start 5"));
        assert!(bad(GifOptions { duration: Some(0.0), ..GifOptions::default() }).contains("duration"));
        let mut broken = scene.clone();
        broken.human.truncate(10);
        assert!(render_gif(&broken, &GifOptions::default()).unwrap_err().to_string().starts_with("human poses"));
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a.gif");
        let info =
            write_gif(&scene, &GifOptions { width: 200, duration: Some(0.2), ..GifOptions::default() }, &out).unwrap();
        assert_eq!(info.bytes, std::fs::metadata(&out).unwrap().len());
    }
}
