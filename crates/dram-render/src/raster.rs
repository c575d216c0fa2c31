//! A small RGB rasteriser for the GIF: thick anti-aliased lines, discs and
//! rings by coverage (distance to the shape, a one-pixel ramp at the edge),
//! rectangles and bitmap text.
//!
//! Shapes report their coverage through a callback, so the same geometry
//! either blends straight into a [`Canvas`] or is accumulated (maximum) in a
//! [`Mask`] and composited once: a translucent figure drawn through a mask
//! does not darken where its bones overlap.

use crate::font;
use crate::style::Rgb;

/// Calls `f(x, y, coverage)` for the pixels a segment of `width` covers.
fn segment(w: usize, h: usize, a: (f64, f64), b: (f64, f64), width: f64, mut f: impl FnMut(usize, usize, f64)) {
    let hw = 0.5 * width.max(0.0);
    let reach = hw + 1.0;
    let finite = [a.0, a.1, b.0, b.1].iter().all(|v| v.is_finite());
    if !finite || w == 0 || h == 0 {
        return;
    }
    let x0 = (a.0.min(b.0) - reach).floor().max(0.0);
    let x1 = (a.0.max(b.0) + reach).ceil().min(w as f64 - 1.0);
    let y0 = (a.1.min(b.1) - reach).floor().max(0.0);
    let y1 = (a.1.max(b.1) + reach).ceil().min(h as f64 - 1.0);
    if x0 > x1 || y0 > y1 {
        return;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    for y in y0 as usize..=y1 as usize {
        for x in x0 as usize..=x1 as usize {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let t = if len2 > 0.0 { (((px - a.0) * dx + (py - a.1) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let (ex, ey) = (px - (a.0 + t * dx), py - (a.1 + t * dy));
            let d = (ex * ex + ey * ey).sqrt();
            let c = (hw + 0.5 - d).clamp(0.0, 1.0);
            if c > 0.0 {
                f(x, y, c);
            }
        }
    }
}

/// Calls `f(x, y, coverage)` for a disc (`ring = None`) or a ring of the given width.
fn round(w: usize, h: usize, c: (f64, f64), r: f64, ring: Option<f64>, mut f: impl FnMut(usize, usize, f64)) {
    if !(c.0.is_finite() && c.1.is_finite() && r.is_finite()) || w == 0 || h == 0 {
        return;
    }
    let reach = r + ring.unwrap_or(0.0) + 1.0;
    let x0 = (c.0 - reach).floor().max(0.0);
    let x1 = (c.0 + reach).ceil().min(w as f64 - 1.0);
    let y0 = (c.1 - reach).floor().max(0.0);
    let y1 = (c.1 + reach).ceil().min(h as f64 - 1.0);
    if x0 > x1 || y0 > y1 {
        return;
    }
    for y in y0 as usize..=y1 as usize {
        for x in x0 as usize..=x1 as usize {
            let (dx, dy) = (x as f64 + 0.5 - c.0, y as f64 + 0.5 - c.1);
            let d = (dx * dx + dy * dy).sqrt();
            let cov = match ring {
                None => r + 0.5 - d,
                Some(width) => 0.5 * width + 0.5 - (d - r).abs(),
            }
            .clamp(0.0, 1.0);
            if cov > 0.0 {
                f(x, y, cov);
            }
        }
    }
}

/// An RGB image.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Canvas {
    pub(crate) w: usize,
    pub(crate) h: usize,
    pub(crate) px: Vec<Rgb>,
}

fn blend(dst: &mut Rgb, c: Rgb, a: f64) {
    for k in 0..3 {
        let v = f64::from(dst[k]) + (f64::from(c[k]) - f64::from(dst[k])) * a;
        dst[k] = v.round().clamp(0.0, 255.0) as u8;
    }
}

impl Canvas {
    pub(crate) fn new(w: usize, h: usize, bg: Rgb) -> Canvas {
        Canvas { w, h, px: vec![bg; w * h] }
    }

    fn put(&mut self, x: usize, y: usize, c: Rgb, a: f64) {
        if let Some(p) = self.px.get_mut(y * self.w + x) {
            blend(p, c, a);
        }
    }

    /// A thick anti-aliased segment with round caps.
    pub(crate) fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb, alpha: f64) {
        let (w, h) = (self.w, self.h);
        segment(w, h, a, b, width, |x, y, cov| self.put(x, y, c, cov * alpha));
    }

    /// A filled disc.
    pub(crate) fn disc(&mut self, centre: (f64, f64), r: f64, c: Rgb, alpha: f64) {
        let (w, h) = (self.w, self.h);
        round(w, h, centre, r, None, |x, y, cov| self.put(x, y, c, cov * alpha));
    }

    /// A circle outline.
    pub(crate) fn ring(&mut self, centre: (f64, f64), r: f64, width: f64, c: Rgb, alpha: f64) {
        let (w, h) = (self.w, self.h);
        round(w, h, centre, r, Some(width), |x, y, cov| self.put(x, y, c, cov * alpha));
    }

    /// A filled rectangle over the pixels `x0..x1`, `y0..y1` (clipped).
    pub(crate) fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb, alpha: f64) {
        let cx = |v: i64| v.clamp(0, self.w as i64) as usize;
        let cy = |v: i64| v.clamp(0, self.h as i64) as usize;
        let (x0, x1, y0, y1) = (cx(x0), cx(x1), cy(y0), cy(y1));
        for y in y0..y1 {
            for x in x0..x1 {
                self.put(x, y, c, alpha);
            }
        }
    }

    /// Text with its top-left corner at `(x, y)`, pixels scaled by `scale`;
    /// returns the width drawn.
    pub(crate) fn text(&mut self, x: i64, y: i64, s: &str, scale: usize, c: Rgb) -> usize {
        let scale = scale.max(1);
        for (i, ch) in s.chars().enumerate() {
            let ox = x + (i * font::ADVANCE * scale) as i64;
            font::for_each_pixel(ch, |gx, gy| {
                let px = ox + (gx * scale) as i64;
                let py = y + (gy * scale) as i64;
                self.rect(px, py, px + scale as i64, py + scale as i64, c, 1.0);
            });
        }
        font::text_width(s, scale)
    }
}

/// A coverage mask (the maximum of the shapes drawn into it).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Mask {
    w: usize,
    h: usize,
    cov: Vec<f32>,
}

impl Mask {
    pub(crate) fn new(w: usize, h: usize) -> Mask {
        Mask { w, h, cov: vec![0.0; w * h] }
    }

    fn put(&mut self, x: usize, y: usize, c: f64) {
        if let Some(v) = self.cov.get_mut(y * self.w + x) {
            *v = v.max(c as f32);
        }
    }

    pub(crate) fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64) {
        let (w, h) = (self.w, self.h);
        segment(w, h, a, b, width, |x, y, c| self.put(x, y, c));
    }

    pub(crate) fn disc(&mut self, centre: (f64, f64), r: f64) {
        let (w, h) = (self.w, self.h);
        round(w, h, centre, r, None, |x, y, c| self.put(x, y, c));
    }

    pub(crate) fn ring(&mut self, centre: (f64, f64), r: f64, width: f64) {
        let (w, h) = (self.w, self.h);
        round(w, h, centre, r, Some(width), |x, y, c| self.put(x, y, c));
    }

    /// Blends `c` at `alpha * coverage` into `canvas` and clears the mask.
    pub(crate) fn composite(&mut self, canvas: &mut Canvas, c: Rgb, alpha: f64) {
        for (p, v) in canvas.px.iter_mut().zip(self.cov.iter_mut()) {
            if *v > 0.0 {
                blend(p, c, f64::from(*v) * alpha);
                *v = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WHITE: Rgb = [255, 255, 255];
    const BLACK: Rgb = [0, 0, 0];

    fn ink(c: &Canvas) -> f64 {
        c.px.iter().map(|p| 1.0 - f64::from(p[0]) / 255.0).sum()
    }

    #[test]
    fn line_area_is_length_times_width() {
        let mut c = Canvas::new(100, 60, WHITE);
        c.line((10.0, 30.0), (90.0, 30.0), 4.0, BLACK, 1.0);
        // 80 x 4 body plus two round caps (pi r^2 = 12.6), within the edge ramps.
        let area = ink(&c);
        assert!((area - (320.0 + 12.57)).abs() < 6.0, "{area}");
        let mut d = Canvas::new(100, 100, WHITE);
        d.line((10.0, 10.0), (66.57, 66.57), 4.0, BLACK, 1.0);
        let diag = ink(&d);
        assert!((diag - area).abs() < 8.0, "rotation keeps the area: {diag} vs {area}");
        // Anti-aliased: some pixels are partly covered.
        assert!(d.px.iter().any(|p| p[0] > 30 && p[0] < 225));
        // Far outside the segment nothing is drawn.
        assert_eq!(d.px[99 * 100 + 5], WHITE);
    }

    #[test]
    fn disc_ring_rect_text_and_clipping() {
        let mut c = Canvas::new(50, 50, WHITE);
        c.disc((25.0, 25.0), 10.0, BLACK, 1.0);
        assert!((ink(&c) - std::f64::consts::PI * 100.0).abs() < 4.0);
        let mut r = Canvas::new(50, 50, WHITE);
        r.ring((25.0, 25.0), 10.0, 2.0, BLACK, 1.0);
        assert!((ink(&r) - 2.0 * std::f64::consts::PI * 10.0 * 2.0).abs() < 5.0);
        assert_eq!(r.px[25 * 50 + 25], WHITE, "a ring is hollow");
        let mut q = Canvas::new(10, 10, WHITE);
        q.rect(-5, -5, 3, 2, BLACK, 1.0);
        assert_eq!(ink(&q), 6.0);
        // Shapes off the canvas or with NaN coordinates draw nothing and do not panic.
        q.line((-100.0, -100.0), (-50.0, -60.0), 3.0, BLACK, 1.0);
        q.line((f64::NAN, 1.0), (3.0, 3.0), 3.0, BLACK, 1.0);
        q.disc((1e9, 1e9), 5.0, BLACK, 1.0);
        assert_eq!(ink(&q), 6.0);
        let mut t = Canvas::new(40, 12, WHITE);
        let w = t.text(1, 1, "Hi", 1, BLACK);
        assert_eq!(w, 11);
        assert!(ink(&t) > 10.0);
    }

    #[test]
    fn mask_does_not_darken_overlaps() {
        let mut c = Canvas::new(40, 40, WHITE);
        let mut m = Mask::new(40, 40);
        m.line((5.0, 20.0), (35.0, 20.0), 4.0);
        m.line((20.0, 5.0), (20.0, 35.0), 4.0);
        m.composite(&mut c, BLACK, 0.5);
        assert_eq!(c.px[20 * 40 + 20], c.px[20 * 40 + 8], "the crossing is no darker than a bone");
        assert_eq!(c.px[20 * 40 + 8], [128, 128, 128]);
        let mut direct = Canvas::new(40, 40, WHITE);
        direct.line((5.0, 20.0), (35.0, 20.0), 4.0, BLACK, 0.5);
        direct.line((20.0, 5.0), (20.0, 35.0), 4.0, BLACK, 0.5);
        assert!(direct.px[20 * 40 + 20][0] < 100, "drawn directly the crossing darkens");
    }
}
