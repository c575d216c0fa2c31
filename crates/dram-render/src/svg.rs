//! An SVG strip of key frames for papers: numbered panels with both figures
//! side by side (optionally the ghost and the pose of one second earlier, as
//! in the paper's Figures 3 and 7), each with its time and `mean(delta)`,
//! and below them the `mean(delta)` series with the panels' times marked.
//! Vector lines and real text (sans-serif), so it scales in a paper; numbers
//! are printed with fixed decimals, so the file is byte-identical for the
//! same input.

use std::fmt::Write as _;
use std::path::Path;

use crate::OutputInfo;
use crate::error::RenderError;
use crate::figure::NOSE_REACH;
use crate::html::escape;
use crate::scene::{Fig, FigKind, Prepared, Scene, frame_at, nice_ceiling};
use crate::style::{self, Rgb};
use crate::view::{Camera, Fit};

/// Which frames the strip shows.
#[derive(Debug, Clone, PartialEq)]
pub enum KeyFrames {
    /// `n` frames evenly spaced: the middles of `n` equal parts of the scene.
    Even(usize),
    /// Frames at these times (seconds), in the order given.
    Times(Vec<f64>),
}

/// Options of [`render_svg_strip`].
#[derive(Debug, Clone, PartialEq)]
pub struct StripOptions {
    /// The key frames (1 to 64).
    pub frames: KeyFrames,
    /// Panels per row (`None`: all in one row).
    pub columns: Option<usize>,
    /// Width of one panel in SVG units (px), 120..=1200.
    pub panel_width: f64,
    /// Draw the recorded avatar as a ghost (when the scene has it).
    pub ghost: bool,
    /// Draw the pose of one second earlier, faded.
    pub earlier: bool,
    /// Draw the `mean(delta)` series under the panels (when the scene has it).
    pub delta_strip: bool,
}

impl Default for StripOptions {
    fn default() -> Self {
        StripOptions {
            frames: KeyFrames::Even(6),
            columns: None,
            panel_width: 260.0,
            ghost: true,
            earlier: true,
            delta_strip: true,
        }
    }
}

/// A number with two decimals, never `-0.00`.
fn n2(v: f64) -> String {
    let s = format!("{v:.2}");
    if s == "-0.00" { "0.00".into() } else { s }
}

const FONT: &str = "Helvetica, Arial, sans-serif";

/// Appends one figure of frame `t`.
fn figure(out: &mut String, f: &Fig, t: usize, cam: &Camera, fit: &Fit, color: Rgb, alpha: Option<f64>, width: f64) {
    let proj = f.project(t, cam);
    let px: Vec<(f64, f64)> = proj.iter().map(|&q| fit.px(q)).collect();
    let at = |i: usize| px.get(i).copied().unwrap_or((0.0, 0.0));
    let root_depth = f.root(cam).depth;
    let hex = style::hex(color);
    let line = |out: &mut String, a: (f64, f64), b: (f64, f64), stroke: &str| {
        let _ = writeln!(
            out,
            "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{stroke}\"/>",
            n2(a.0),
            n2(a.1),
            n2(b.0),
            n2(b.1)
        );
    };
    let head = f.topo.head.map(|h| {
        let (b, tp, ne) = (at(h.base), at(h.tip), at(h.nose));
        let c = ((b.0 + tp.0) / 2.0, (b.1 + tp.1) / 2.0);
        let ns = (c.0 + (ne.0 - c.0) / NOSE_REACH, c.1 + (ne.1 - c.1) / NOSE_REACH);
        (c, h.radius * fit.scale(), ns, ne)
    });
    match alpha {
        Some(a) => {
            let _ = writeln!(
                out,
                "<g opacity=\"{}\" stroke-width=\"{}\" stroke-linecap=\"round\" fill=\"none\">",
                n2(a),
                n2(width)
            );
            for &(i, j) in &f.topo.bones {
                line(out, at(i), at(j), &hex);
            }
            if let Some((c, r, ns, ne)) = head {
                let _ = writeln!(
                    out,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" stroke=\"{hex}\" stroke-width=\"{}\"/>",
                    n2(c.0),
                    n2(c.1),
                    n2(r),
                    n2(0.6 * width)
                );
                line(out, ns, ne, &hex);
            }
            for &h in &f.topo.hands {
                let p = at(h);
                let _ = writeln!(
                    out,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{hex}\"/>",
                    n2(p.0),
                    n2(p.1),
                    n2(0.75 * width)
                );
            }
            out.push_str("</g>\n");
        }
        None => {
            let _ = writeln!(out, "<g stroke-width=\"{}\" stroke-linecap=\"round\" fill=\"none\">", n2(width));
            let mut order: Vec<(f64, usize)> = f
                .topo
                .bones
                .iter()
                .enumerate()
                .map(|(k, &(a, b))| {
                    (0.5 * (proj.get(a).map_or(0.0, |q| q.depth) + proj.get(b).map_or(0.0, |q| q.depth)), k)
                })
                .collect();
            order.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            let shade = |d: f64| style::hex(style::mix(color, style::BACKGROUND, style::far_fade(d - root_depth)));
            for (d, k) in order {
                if let Some(&(a, b)) = f.topo.bones.get(k) {
                    line(out, at(a), at(b), &shade(d));
                }
            }
            for &h in &f.topo.hands {
                let p = at(h);
                let d = proj.get(h).map_or(0.0, |q| q.depth);
                let _ = writeln!(
                    out,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\" stroke=\"none\"/>",
                    n2(p.0),
                    n2(p.1),
                    n2(0.75 * width),
                    shade(d)
                );
            }
            if let Some((c, r, ns, ne)) = head {
                let fill = style::hex(style::mix(color, style::BACKGROUND, 0.88));
                let _ = writeln!(
                    out,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{fill}\" stroke=\"{hex}\" stroke-width=\"{}\"/>",
                    n2(c.0),
                    n2(c.1),
                    n2(r),
                    n2(0.6 * width)
                );
                let _ = writeln!(
                    out,
                    "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{hex}\" stroke-width=\"{}\"/>",
                    n2(ns.0),
                    n2(ns.1),
                    n2(ne.0),
                    n2(ne.1),
                    n2(0.6 * width)
                );
            }
            out.push_str("</g>\n");
        }
    }
}

/// The key-frame times of `opts` for a scene of `duration` seconds.
fn key_times(opts: &StripOptions, duration: f64) -> Result<Vec<f64>, RenderError> {
    let times = match &opts.frames {
        KeyFrames::Even(n) => (0..*n).map(|i| (i as f64 + 0.5) * duration / *n as f64).collect(),
        KeyFrames::Times(v) => {
            if let Some(t) = v.iter().find(|t| !(t.is_finite() && **t >= 0.0 && **t <= duration)) {
                return Err(RenderError::options(format!(
                    "key-frame time {t} s is not inside the scene (0 to {duration:.3} s)"
                )));
            }
            v.clone()
        }
    };
    if times.is_empty() || times.len() > 64 {
        return Err(RenderError::options(format!("{} key frames requested (1 to 64 allowed)", times.len())));
    }
    Ok(times)
}

/// Builds the strip.
pub fn render_svg_strip(scene: &Scene, opts: &StripOptions) -> Result<String, RenderError> {
    if !(opts.panel_width.is_finite() && (120.0..=1200.0).contains(&opts.panel_width)) {
        return Err(RenderError::options(format!("panel width {} is not in 120..=1200", opts.panel_width)));
    }
    if opts.columns == Some(0) {
        return Err(RenderError::options("columns must be at least 1"));
    }
    let p = Prepared::new(scene)?;
    let times = key_times(opts, p.duration())?;
    let n = times.len();
    let cols = opts.columns.unwrap_or(n).min(n);
    let rows = n.div_ceil(cols);
    let pw = opts.panel_width;
    let bx = p.view_box;
    let fig_h = (pw * (bx[3] - bx[2]) / (bx[1] - bx[0]).max(1e-9)).clamp(0.3 * pw, 1.2 * pw);
    let label_h = 40.0;
    let ph = fig_h + label_h;
    let (margin, gap, header) = (16.0, 10.0, 52.0);
    let width = 2.0 * margin + cols as f64 * pw + (cols - 1) as f64 * gap;
    let has_delta = opts.delta_strip && p.scene.delta.is_some();
    let strip_h = if has_delta { 96.0 } else { 0.0 };
    let height = header + rows as f64 * ph + (rows - 1) as f64 * gap + strip_h + margin;
    let ghost = opts.ghost && p.figure(FigKind::Ghost).is_some();
    let fps = scene.fps;
    let second = fps.round() as usize;
    let cam = p.camera;
    let u = pw / 260.0;

    let mut s = String::new();
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" viewBox=\"0 0 {} {}\" font-family=\"{FONT}\">",
        n2(width),
        n2(height),
        n2(width),
        n2(height)
    );
    let _ = writeln!(s, "<title>{}</title>", escape(&scene.title));
    let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"{}\"/>", style::hex(style::BACKGROUND));
    let _ = writeln!(
        s,
        "<text x=\"{margin}\" y=\"24\" font-size=\"16\" font-weight=\"bold\" fill=\"{}\">{}</text>",
        style::hex(style::INK),
        escape(&scene.title)
    );
    // Legend.
    let mut legend: Vec<(String, Rgb, f64)> = vec![
        (p.label(FigKind::Forecast).to_string(), style::AVATAR, 1.0),
        (p.label(FigKind::Human).to_string(), style::HUMAN, 1.0),
    ];
    if ghost {
        legend.push((p.label(FigKind::Ghost).to_string(), style::GHOST, style::GHOST_ALPHA));
    }
    if opts.earlier {
        legend.push(("1 s earlier".into(), style::MUTED, style::EARLIER_ALPHA + 0.1));
    }
    let mut lx = margin;
    for (text, c, a) in &legend {
        let _ = writeln!(
            s,
            "<line x1=\"{}\" y1=\"40\" x2=\"{}\" y2=\"40\" stroke=\"{}\" stroke-width=\"3\" stroke-linecap=\"round\" opacity=\"{}\"/>",
            n2(lx),
            n2(lx + 16.0),
            style::hex(*c),
            n2(*a)
        );
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"44\" font-size=\"11\" fill=\"{}\">{}</text>",
            n2(lx + 22.0),
            style::hex(style::INK),
            escape(text)
        );
        lx += 22.0 + 6.2 * text.chars().count() as f64 + 18.0;
    }

    for (k, &t) in times.iter().enumerate() {
        let (col, row) = (k % cols, k / cols);
        let x0 = margin + col as f64 * (pw + gap);
        let y0 = header + row as f64 * (ph + gap);
        let frame = frame_at(t, fps, p.frames);
        let _ = writeln!(
            s,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" rx=\"6\" fill=\"none\" stroke=\"{}\"/>",
            n2(x0),
            n2(y0),
            n2(pw),
            n2(ph),
            style::hex(style::GRID)
        );
        let fit = Fit::new(bx, x0 + 4.0, y0 + 4.0, pw - 8.0, fig_h - 8.0);
        if opts.earlier && frame >= second {
            for f in p.figures.iter().filter(|f| f.kind != FigKind::Ghost) {
                figure(&mut s, f, frame - second, &cam, &fit, f.kind.color(), Some(style::EARLIER_ALPHA), 2.0 * u);
            }
        }
        if ghost && let Some(g) = p.figure(FigKind::Ghost) {
            figure(&mut s, g, frame, &cam, &fit, style::GHOST, Some(style::GHOST_ALPHA), 2.6 * u);
        }
        for f in p.figures.iter().filter(|f| f.kind != FigKind::Ghost) {
            figure(&mut s, f, frame, &cam, &fit, f.kind.color(), None, 3.2 * u);
        }
        let ty = y0 + fig_h + 16.0;
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"12\" font-weight=\"bold\" fill=\"{}\">({}) t = {} s</text>",
            n2(x0 + 10.0),
            n2(ty),
            style::hex(style::INK),
            k + 1,
            n2(t)
        );
        if let Some(v) = p.scene.delta.as_ref().and_then(|d| d.get(frame)) {
            let value = if v.is_finite() { format!("{:.3}", v) } else { "\u{2013}".into() };
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" font-size=\"11\" fill=\"{}\">mean(\u{3b4}) = {value}</text>",
                n2(x0 + 10.0),
                n2(ty + 15.0),
                style::hex(style::DELTA)
            );
        }
    }

    if has_delta && let Some(delta) = &p.scene.delta {
        let top = header + rows as f64 * ph + (rows - 1) as f64 * gap + 14.0;
        let (x0, x1, y0, y1) = (margin + 52.0, width - margin, top + 8.0, top + strip_h - 26.0);
        let ymax = nice_ceiling(p.delta_max());
        let dur = p.duration();
        let xof = |t: f64| x0 + (x1 - x0) * (t / dur).clamp(0.0, 1.0);
        let yof = |v: f64| y1 - (y1 - y0) * (v / ymax).clamp(0.0, 1.0);
        let grid = style::hex(style::GRID);
        let muted = style::hex(style::MUTED);
        if scene.seed_frames > 0 {
            let _ = writeln!(
                s,
                "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{}\"/>",
                n2(x0),
                n2(y0),
                n2(xof(scene.seed_frames as f64 / fps) - x0),
                n2(y1 - y0),
                style::hex(style::SEED)
            );
        }
        for v in [0.0, ymax] {
            let _ = writeln!(
                s,
                "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{grid}\"/><text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"end\" fill=\"{muted}\">{}</text>",
                n2(x0),
                n2(x1),
                n2(x0 - 6.0),
                n2(yof(v) + 3.5),
                ymax_label(v),
                y = n2(yof(v))
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"11\" font-weight=\"bold\" fill=\"{}\">mean(\u{3b4})</text>",
            n2(margin),
            n2(y0 + 0.5 * (y1 - y0) + 4.0),
            style::hex(style::DELTA)
        );
        // The series: per column of 1 unit, the mean of its frames.
        let cols_n = ((x1 - x0).floor() as usize).max(1);
        let nf = delta.len();
        let mut path = String::new();
        let mut pen = false;
        for c in 0..cols_n {
            let f0 = c * nf / cols_n;
            let f1 = ((c + 1) * nf / cols_n).max(f0 + 1).min(nf);
            let vals: Vec<f64> = delta[f0..f1].iter().filter(|v| v.is_finite()).map(|&v| f64::from(v)).collect();
            if vals.is_empty() {
                pen = false;
                continue;
            }
            let m = vals.iter().sum::<f64>() / vals.len() as f64;
            let _ = write!(path, "{}{} {} ", if pen { "L" } else { "M" }, n2(x0 + c as f64 + 0.5), n2(yof(m)));
            pen = true;
        }
        let _ = writeln!(
            s,
            "<path d=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.3\" stroke-linejoin=\"round\"/>",
            path.trim_end(),
            style::hex(style::DELTA)
        );
        for (k, &t) in times.iter().enumerate() {
            let x = xof(t);
            let _ = writeln!(
                s,
                "<line x1=\"{x}\" y1=\"{}\" x2=\"{x}\" y2=\"{}\" stroke=\"{}\" stroke-dasharray=\"3 2\"/><text x=\"{x}\" y=\"{}\" font-size=\"10\" text-anchor=\"middle\" fill=\"{}\">({})</text>",
                n2(y0 - 2.0),
                n2(y1),
                style::hex(style::INK),
                n2(y1 + 12.0),
                style::hex(style::INK),
                k + 1,
                x = n2(x)
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"end\" fill=\"{muted}\">{} s</text>",
            n2(x1),
            n2(y1 + 24.0),
            n2(dur)
        );
    }
    s.push_str("</svg>\n");
    Ok(s)
}

fn ymax_label(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() { "0".into() } else { s.to_string() }
}

/// Builds the strip and writes it atomically to `path`.
pub fn write_svg_strip(scene: &Scene, opts: &StripOptions, path: &Path) -> Result<OutputInfo, RenderError> {
    let svg = render_svg_strip(scene, opts)?;
    let n = crate::atomic::write_bytes(path, svg.as_bytes())?;
    Ok(OutputInfo { path: path.to_path_buf(), bytes: n })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tests::small_scene;

    #[test]
    fn panels_labels_and_determinism() {
        let scene = small_scene(90, 30.0);
        let opts = StripOptions { frames: KeyFrames::Times(vec![0.5, 1.5, 2.5]), ..StripOptions::default() };
        let svg = render_svg_strip(&scene, &opts).unwrap();
        assert_eq!(svg, render_svg_strip(&scene, &opts).unwrap());
        assert!(svg.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""));
        assert!(svg.trim_end().ends_with("</svg>"));
        for label in ["(1) t = 0.50 s", "(2) t = 1.50 s", "(3) t = 2.50 s"] {
            assert!(svg.contains(label), "{label}");
        }
        // Three panels with two opaque figures each (and their head circles).
        let heads = svg.matches(&format!("stroke=\"{}\" stroke-width", style::hex(style::AVATAR))).count();
        assert!(heads >= 3, "{heads}");
        assert!(svg.contains(&style::hex(style::HUMAN)));
        // The ghost and the earlier pose are translucent groups; earlier needs 1 s of history.
        assert_eq!(svg.matches(&format!("<g opacity=\"{}\"", n2(style::GHOST_ALPHA))).count(), 3);
        assert_eq!(svg.matches(&format!("<g opacity=\"{}\"", n2(style::EARLIER_ALPHA))).count(), 4);
        assert!(svg.contains("mean(\u{3b4}) = "));
        assert!(!svg.contains("-0.00") && !svg.contains("NaN"));
        let no_extras =
            render_svg_strip(&scene, &StripOptions { ghost: false, earlier: false, delta_strip: false, ..opts })
                .unwrap();
        assert!(!no_extras.contains("<g opacity="));
        assert!(no_extras.len() < svg.len());
    }

    #[test]
    fn even_frames_columns_and_errors() {
        let scene = small_scene(90, 30.0);
        let svg = render_svg_strip(
            &scene,
            &StripOptions { frames: KeyFrames::Even(4), columns: Some(2), ..StripOptions::default() },
        )
        .unwrap();
        assert!(svg.contains("(1) t = 0.38 s") && svg.contains("(4) t = 2.62 s"), "{}", &svg[..400]);
        let bad = |o: StripOptions| render_svg_strip(&scene, &o).unwrap_err().to_string();
        assert!(bad(StripOptions { frames: KeyFrames::Times(vec![4.0]), ..StripOptions::default() }).contains("4 s"));
        assert!(bad(StripOptions { frames: KeyFrames::Even(0), ..StripOptions::default() }).contains("0 key frames"));
        assert!(bad(StripOptions { columns: Some(0), ..StripOptions::default() }).contains("columns"));
        assert!(bad(StripOptions { panel_width: 5.0, ..StripOptions::default() }).contains("panel width"));
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("strip.svg");
        let info = write_svg_strip(&scene, &StripOptions::default(), &out).unwrap();
        assert_eq!(info.bytes, std::fs::metadata(&out).unwrap().len());
        assert_eq!(ymax_label(0.25), "0.25");
        assert_eq!(ymax_label(0.0), "0");
        assert_eq!(n2(-0.001), "0.00");
    }
}
