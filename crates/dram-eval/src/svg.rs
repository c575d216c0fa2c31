//! A small dependency-free SVG line-plot writer (axes, "nice" ticks, grid,
//! legend), for `pck.svg` and drift curves.
//!
//! Ticks are multiples of a step `1, 2 or 5 x 10^k` chosen so that about
//! `target` ticks cover the range; an automatic range is widened to the
//! enclosing ticks. Non-finite points are left out. Text is XML-escaped.

use std::fmt::Write as _;

/// One line of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The legend label.
    pub label: String,
    /// `(x, y)` points, drawn in order.
    pub points: Vec<(f64, f64)>,
}

/// A line plot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinePlot {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// Width in px. Default 640.
    pub width: f64,
    /// Height in px. Default 420.
    pub height: f64,
    /// A fixed x range (else from the data).
    pub x_range: Option<(f64, f64)>,
    /// A fixed y range (else from the data).
    pub y_range: Option<(f64, f64)>,
    /// The lines.
    pub series: Vec<Series>,
}

/// Line colours, in series order (cycled).
pub const PALETTE: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"];

const MARGIN_LEFT: f64 = 72.0;
const MARGIN_RIGHT: f64 = 24.0;
const MARGIN_TOP: f64 = 44.0;
const MARGIN_BOTTOM: f64 = 56.0;

/// The tick step for `range / target`: the smallest `1, 2, 5 x 10^k` at least that.
fn nice_step(range: f64, target: usize) -> f64 {
    let raw = range / target.max(1) as f64;
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * mag >= raw * (1.0 - 1e-9) {
            return m * mag;
        }
    }
    10.0 * mag
}

/// The ticks in `[lo, hi]` (multiples of the nice step), about `target` of them.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    // A range wider than f64 holds (`hi - lo` overflows) has no nice step.
    if !(lo.is_finite() && hi.is_finite() && (hi - lo).is_finite()) || hi <= lo {
        return Vec::new();
    }
    let step = nice_step(hi - lo, target);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    if last.checked_sub(first).is_none_or(|n| n > 10 * target.max(1) as i64) {
        return Vec::new();
    }
    (first..=last).map(|k| k as f64 * step).map(|v| if v.abs() < step * 1e-9 { 0.0 } else { v }).collect()
}

/// A range covering `values` widened to the enclosing nice ticks (`(0, 1)` without data).
fn auto_range(values: impl Iterator<Item = f64>, target: usize) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * hi.abs().max(1.0) {
        let pad = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        lo -= pad;
        hi += pad;
    }
    let step = nice_step(hi - lo, target);
    ((lo / step + 1e-9).floor() * step, (hi / step - 1e-9).ceil() * step)
}

/// Decimals that show a step of `step` exactly.
fn decimals(step: f64) -> usize {
    (0..10)
        .find(|&d| {
            let v = step * 10f64.powi(d as i32);
            (v - v.round()).abs() < 1e-6 * v.abs().max(1.0)
        })
        .unwrap_or(10)
}

/// XML-escapes text for element content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

impl LinePlot {
    /// An empty plot with labels and the default size.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> LinePlot {
        LinePlot {
            title: title.to_string(),
            x_label: x_label.to_string(),
            y_label: y_label.to_string(),
            width: 640.0,
            height: 420.0,
            x_range: None,
            y_range: None,
            series: Vec::new(),
        }
    }

    /// The data ranges used (fixed or automatic).
    pub fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let pts = || self.series.iter().flat_map(|s| s.points.iter());
        let x = self.x_range.unwrap_or_else(|| auto_range(pts().map(|p| p.0), 6));
        let y = self.y_range.unwrap_or_else(|| auto_range(pts().map(|p| p.1), 5));
        (x, y)
    }

    /// The pixel position of data point `(x, y)`.
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        let ((x0, x1), (y0, y1)) = self.ranges();
        let pw = self.width - MARGIN_LEFT - MARGIN_RIGHT;
        let ph = self.height - MARGIN_TOP - MARGIN_BOTTOM;
        let fx = if x1 > x0 { (x - x0) / (x1 - x0) } else { 0.5 };
        let fy = if y1 > y0 { (y - y0) / (y1 - y0) } else { 0.5 };
        (MARGIN_LEFT + fx * pw, MARGIN_TOP + (1.0 - fy) * ph)
    }

    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let ((x0, x1), (y0, y1)) = self.ranges();
        let (w, h) = (self.width, self.height);
        let (left, right, top, bottom) = (MARGIN_LEFT, w - MARGIN_RIGHT, MARGIN_TOP, h - MARGIN_BOTTOM);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="Helvetica, Arial, sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect x="0" y="0" width="{w}" height="{h}" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="24" text-anchor="middle" font-size="15">{}</text>"#,
            w / 2.0,
            escape(&self.title)
        );
        // Grid and ticks.
        let xt = nice_ticks(x0, x1, 6);
        let yt = nice_ticks(y0, y1, 5);
        let xd = decimals(if xt.len() > 1 { xt[1] - xt[0] } else { 1.0 });
        let yd = decimals(if yt.len() > 1 { yt[1] - yt[0] } else { 1.0 });
        for &v in &xt {
            let (px, _) = self.to_px(v, y0);
            let _ =
                writeln!(s, r##"<line x1="{px:.1}" y1="{top:.1}" x2="{px:.1}" y2="{bottom:.1}" stroke="#e6e6e6"/>"##);
            let _ = writeln!(
                s,
                r##"<line x1="{px:.1}" y1="{bottom:.1}" x2="{px:.1}" y2="{:.1}" stroke="#000"/>"##,
                bottom + 5.0
            );
            let _ = writeln!(s, r#"<text x="{px:.1}" y="{:.1}" text-anchor="middle">{v:.xd$}</text>"#, bottom + 18.0);
        }
        for &v in &yt {
            let (_, py) = self.to_px(x0, v);
            let _ =
                writeln!(s, r##"<line x1="{left:.1}" y1="{py:.1}" x2="{right:.1}" y2="{py:.1}" stroke="#e6e6e6"/>"##);
            let _ = writeln!(
                s,
                r##"<line x1="{:.1}" y1="{py:.1}" x2="{left:.1}" y2="{py:.1}" stroke="#000"/>"##,
                left - 5.0
            );
            let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{v:.yd$}</text>"#, left - 8.0, py + 4.0);
        }
        // Axes.
        let _ =
            writeln!(s, r##"<line x1="{left:.1}" y1="{bottom:.1}" x2="{right:.1}" y2="{bottom:.1}" stroke="#000"/>"##);
        let _ = writeln!(s, r##"<line x1="{left:.1}" y1="{top:.1}" x2="{left:.1}" y2="{bottom:.1}" stroke="#000"/>"##);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            (left + right) / 2.0,
            h - 14.0,
            escape(&self.x_label)
        );
        let (cx, cy) = (18.0, (top + bottom) / 2.0);
        let _ = writeln!(
            s,
            r#"<text x="{cx:.1}" y="{cy:.1}" text-anchor="middle" transform="rotate(-90 {cx:.1} {cy:.1})">{}</text>"#,
            escape(&self.y_label)
        );
        // Lines and markers.
        for (i, ser) in self.series.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let pts: Vec<(f64, f64)> = ser
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|&(x, y)| self.to_px(x, y))
                .collect();
            let list: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.2},{y:.2}")).collect();
            let _ = writeln!(
                s,
                r#"<polyline fill="none" stroke="{colour}" stroke-width="2" points="{}"><title>{}</title></polyline>"#,
                list.join(" "),
                escape(&ser.label)
            );
            for (x, y) in &pts {
                let _ = writeln!(s, r#"<circle cx="{x:.2}" cy="{y:.2}" r="3" fill="{colour}"/>"#);
            }
        }
        // Legend (bottom right of the plot area).
        if !self.series.is_empty() {
            let longest = self.series.iter().map(|s| s.label.chars().count()).max().unwrap_or(0) as f64;
            let lw = 40.0 + 7.0 * longest;
            let lh = 8.0 + 18.0 * self.series.len() as f64;
            let (lx, ly) = (right - lw - 10.0, bottom - lh - 10.0);
            let _ = writeln!(
                s,
                r##"<rect x="{lx:.1}" y="{ly:.1}" width="{lw:.1}" height="{lh:.1}" fill="white" fill-opacity="0.9" stroke="#999"/>"##
            );
            for (i, ser) in self.series.iter().enumerate() {
                let colour = PALETTE[i % PALETTE.len()];
                let yy = ly + 16.0 + 18.0 * i as f64;
                let _ = writeln!(
                    s,
                    r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="2"/>"#,
                    lx + 8.0,
                    yy - 4.0,
                    lx + 30.0,
                    yy - 4.0
                );
                let _ = writeln!(s, r#"<text x="{:.1}" y="{yy:.1}">{}</text>"#, lx + 36.0, escape(&ser.label));
            }
        }
        s.push_str("</svg>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every element opened is closed in order (a small well-formedness check).
    fn balanced(svg: &str) -> bool {
        let mut stack: Vec<String> = Vec::new();
        let mut rest = svg;
        while let Some(i) = rest.find('<') {
            let Some(j) = rest[i..].find('>') else { return false };
            let tag = &rest[i + 1..i + j];
            rest = &rest[i + j + 1..];
            if let Some(name) = tag.strip_prefix('/') {
                if stack.pop().as_deref() != Some(name.trim()) {
                    return false;
                }
            } else if !tag.ends_with('/') {
                stack.push(tag.split_whitespace().next().unwrap_or("").to_string());
            }
        }
        stack.is_empty()
    }

    #[test]
    fn ticks_are_nice() {
        assert_eq!(nice_ticks(0.0, 0.5, 5), vec![0.0, 0.1, 0.2, 0.30000000000000004, 0.4, 0.5]);
        assert_eq!(nice_ticks(0.0, 1.0, 5), vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
        assert_eq!(nice_ticks(3.0, 97.0, 5), vec![20.0, 40.0, 60.0, 80.0]);
        assert_eq!(nice_ticks(-1.0, 1.0, 4), vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
        assert!(nice_ticks(1.0, 1.0, 5).is_empty());
        assert_eq!(auto_range([3.0, 97.0].into_iter(), 5), (0.0, 100.0));
        assert_eq!(auto_range(std::iter::empty(), 5), (0.0, 1.0));
        assert_eq!(auto_range([2.0].into_iter(), 5), (1.8, 2.2));
        assert_eq!((decimals(0.1), decimals(0.05), decimals(0.25), decimals(2.0)), (1, 2, 2, 0));
    }

    #[test]
    fn plot_maps_points_and_draws_every_series() {
        let mut p = LinePlot::new("PCK <all> & more", "sigma", "PCK");
        p.y_range = Some((0.0, 1.0));
        p.series.push(Series { label: "DRAM".into(), points: vec![(0.0, 0.0), (0.25, 0.5), (0.5, 1.0)] });
        p.series
            .push(Series { label: "Early \"fusion\"".into(), points: vec![(0.0, 0.1), (f64::NAN, 0.3), (0.5, 0.9)] });
        let svg = p.to_svg();
        assert!(balanced(&svg), "{svg}");
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert_eq!(svg.matches("<circle").count(), 5);
        assert!(svg.contains("PCK &lt;all&gt; &amp; more"));
        assert!(svg.contains("Early &quot;fusion&quot;"));
        // (0, 0) is the plot area's bottom-left corner, (0.5, 1) its top-right.
        assert_eq!(p.to_px(0.0, 0.0), (MARGIN_LEFT, 420.0 - MARGIN_BOTTOM));
        assert_eq!(p.to_px(0.5, 1.0), (640.0 - MARGIN_RIGHT, MARGIN_TOP));
        assert!(svg.contains(&format!("points=\"{:.2},{:.2} ", MARGIN_LEFT, 420.0 - MARGIN_BOTTOM)));
        for label in ["0.0", "0.1", "0.5", "0.2", "1.0"] {
            assert!(svg.contains(&format!(">{label}</text>")), "tick {label}");
        }
        assert!(balanced(&LinePlot::new("empty", "x", "y").to_svg()));
        assert!(!balanced("<svg><g></svg>"));
    }

    #[test]
    fn a_range_wider_than_f64_gives_no_ticks_and_the_plot_still_renders() {
        // hi - lo overflows to infinity: the step fell back to 1 and the
        // ticks ran from i64::MIN to i64::MAX (a capacity-overflow panic).
        assert!(nice_ticks(-1e308, 1e308, 5).is_empty());
        let mut p = LinePlot::new("wide", "x", "y");
        p.series.push(Series { label: "s".into(), points: vec![(-1e308, 0.0), (1e308, 1.0)] });
        assert!(balanced(&p.to_svg()));
    }
}
