//! A minimal GIF89a writer: one global palette, a looping animation
//! (NETSCAPE2.0 extension), and frame differencing: after the first frame,
//! each frame stores only the rectangle that changed, with unchanged pixels
//! inside it transparent (disposal "do not dispose"), so a stick-figure
//! animation costs roughly its moving pixels. A frame identical to the one
//! before lengthens that frame's delay instead of being stored.

use crate::lzw;
use crate::style::Rgb;

/// A frame waiting for its final delay.
struct Pending {
    /// Image descriptor and data (everything after the graphic control extension).
    body: Vec<u8>,
    transparent: bool,
    delay: u32,
}

/// Builds an animated GIF in memory.
pub(crate) struct GifWriter {
    out: Vec<u8>,
    w: usize,
    h: usize,
    min_code: u8,
    transparent: u8,
    prev: Option<Vec<u8>>,
    pending: Option<Pending>,
    frames: usize,
}

impl GifWriter {
    /// A writer for `w x h` frames (each at most 65535) with `palette` (at
    /// most 255 colours: one more index is reserved for transparency).
    pub(crate) fn new(w: usize, h: usize, palette: &[Rgb], loop_forever: bool) -> GifWriter {
        let colours = palette.len().min(255) + 1;
        let mut bits = 2u8;
        while (1usize << bits) < colours {
            bits += 1;
        }
        let transparent = palette.len().min(255) as u8;
        let mut out = Vec::new();
        out.extend_from_slice(b"GIF89a");
        out.extend_from_slice(&(w as u16).to_le_bytes());
        out.extend_from_slice(&(h as u16).to_le_bytes());
        // Global colour table present, 8-bit colour resolution, not sorted, size 2^bits.
        out.push(0x80 | 0x70 | (bits - 1));
        out.push(0); // background colour index
        out.push(0); // pixel aspect ratio: unspecified
        for i in 0..(1usize << bits) {
            out.extend_from_slice(&palette.get(i).copied().filter(|_| i < 255).unwrap_or([0, 0, 0]));
        }
        if loop_forever {
            out.extend_from_slice(&[0x21, 0xFF, 0x0B]);
            out.extend_from_slice(b"NETSCAPE2.0");
            out.extend_from_slice(&[0x03, 0x01, 0x00, 0x00, 0x00]);
        }
        GifWriter { out, w, h, min_code: bits, transparent, prev: None, pending: None, frames: 0 }
    }

    /// Frames stored so far (identical frames merged).
    #[cfg(test)]
    pub(crate) fn frames(&self) -> usize {
        self.frames + usize::from(self.pending.is_some())
    }

    fn flush_pending(&mut self) {
        if let Some(p) = self.pending.take() {
            let delay = p.delay.min(u32::from(u16::MAX)) as u16;
            // Graphic control extension: disposal 1 (leave in place), transparency flag.
            self.out.extend_from_slice(&[0x21, 0xF9, 0x04, (1 << 2) | u8::from(p.transparent)]);
            self.out.extend_from_slice(&delay.to_le_bytes());
            self.out.push(if p.transparent { self.transparent } else { 0 });
            self.out.push(0);
            self.out.extend_from_slice(&p.body);
            self.frames += 1;
        }
    }

    /// Adds a frame of `w * h` palette indices shown for `delay` hundredths of a second.
    pub(crate) fn add(&mut self, indices: &[u8], delay: u32) {
        if indices.len() != self.w * self.h {
            debug_assert!(false, "frame of {} pixels for a {}x{} GIF", indices.len(), self.w, self.h);
            return;
        }
        let (x0, y0, x1, y1, transparent) = match &self.prev {
            None => (0, 0, self.w, self.h, false),
            Some(prev) => match changed_rect(prev, indices, self.w, self.h) {
                None => {
                    if let Some(p) = self.pending.as_mut() {
                        p.delay += delay;
                    }
                    return;
                }
                Some((x0, y0, x1, y1)) => (x0, y0, x1, y1, true),
            },
        };
        let mut sub = Vec::with_capacity((x1 - x0) * (y1 - y0));
        for y in y0..y1 {
            let row = &indices[y * self.w + x0..y * self.w + x1];
            match &self.prev {
                Some(prev) if transparent => {
                    let old = &prev[y * self.w + x0..y * self.w + x1];
                    sub.extend(row.iter().zip(old).map(|(&n, &o)| if n == o { self.transparent } else { n }));
                }
                _ => sub.extend_from_slice(row),
            }
        }
        let mut body = Vec::with_capacity(sub.len() / 2 + 32);
        body.push(0x2C);
        for v in [x0, y0, x1 - x0, y1 - y0] {
            body.extend_from_slice(&(v as u16).to_le_bytes());
        }
        body.push(0); // no local colour table, not interlaced
        body.push(self.min_code);
        let data = lzw::compress(&sub, self.min_code);
        for chunk in data.chunks(255) {
            body.push(chunk.len() as u8);
            body.extend_from_slice(chunk);
        }
        body.push(0);
        self.flush_pending();
        self.pending = Some(Pending { body, transparent, delay });
        self.prev = Some(indices.to_vec());
    }

    /// The finished file.
    pub(crate) fn finish(mut self) -> Vec<u8> {
        self.flush_pending();
        self.out.push(0x3B);
        self.out
    }
}

/// The bounding rectangle `(x0, y0, x1, y1)` (exclusive ends) of the pixels
/// that differ, or `None`.
fn changed_rect(a: &[u8], b: &[u8], w: usize, h: usize) -> Option<(usize, usize, usize, usize)> {
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for y in 0..h {
        let (ra, rb) = (&a[y * w..(y + 1) * w], &b[y * w..(y + 1) * w]);
        if ra == rb {
            continue;
        }
        let first = ra.iter().zip(rb).position(|(p, q)| p != q).unwrap_or(0);
        let last = w - ra.iter().zip(rb).rev().position(|(p, q)| p != q).unwrap_or(0);
        x0 = x0.min(first);
        x1 = x1.max(last);
        y0 = y0.min(y);
        y1 = y + 1;
    }
    (y1 > y0).then_some((x0, y0, x1, y1))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// SplitMix64, for test data.
    fn rng(seed: &mut u64) -> u64 {
        *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn palette(n: usize) -> Vec<Rgb> {
        (0..n).map(|i| [i as u8, (i * 7) as u8, (255 - i) as u8]).collect()
    }

    /// Decodes with the `gif` crate (an independent decoder) into full RGBA
    /// frames: `(width, height, frames, delays)`.
    pub(crate) fn decode(bytes: &[u8]) -> (usize, usize, Vec<Vec<u8>>, Vec<u16>) {
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::RGBA);
        let mut d = opts.read_info(bytes).unwrap();
        let (w, h) = (d.width() as usize, d.height() as usize);
        let mut canvas = vec![0u8; w * h * 4];
        let (mut frames, mut delays) = (Vec::new(), Vec::new());
        while let Some(f) = d.read_next_frame().unwrap() {
            for y in 0..f.height as usize {
                for x in 0..f.width as usize {
                    let s = (y * f.width as usize + x) * 4;
                    if f.buffer[s + 3] == 0 {
                        continue;
                    }
                    let t = ((y + f.top as usize) * w + x + f.left as usize) * 4;
                    canvas[t..t + 4].copy_from_slice(&f.buffer[s..s + 4]);
                }
            }
            frames.push(canvas.clone());
            delays.push(f.delay);
        }
        (w, h, frames, delays)
    }

    fn expect_rgba(indices: &[u8], pal: &[Rgb]) -> Vec<u8> {
        indices.iter().flat_map(|&i| [pal[i as usize][0], pal[i as usize][1], pal[i as usize][2], 255]).collect()
    }

    /// Random, run-heavy and incompressible images at several palette sizes
    /// and sizes (past 4096 codes, so the clear-code path runs) decode
    /// exactly, frame differencing included.
    #[test]
    fn round_trips_through_an_independent_decoder() {
        let mut seed = 7;
        for &(n_colours, w, h) in &[(3usize, 7usize, 5usize), (16, 64, 48), (100, 200, 90), (255, 120, 120)] {
            let pal = palette(n_colours);
            let mut g = GifWriter::new(w, h, &pal, true);
            let mut frames = Vec::new();
            let mut cur: Vec<u8> = (0..w * h).map(|_| (rng(&mut seed) % n_colours as u64) as u8).collect();
            for k in 0..4 {
                if k == 1 {
                    // Long runs.
                    for (i, p) in cur.iter_mut().enumerate() {
                        *p = ((i / 37) % n_colours) as u8;
                    }
                } else if k > 1 {
                    // A changed patch.
                    for y in h / 4..h / 2 {
                        for x in w / 3..w / 2 {
                            cur[y * w + x] = ((u64::from(cur[y * w + x]) + 1 + rng(&mut seed) % (n_colours as u64 - 1))
                                % n_colours as u64) as u8;
                        }
                    }
                }
                g.add(&cur, 3 + k as u32);
                frames.push(cur.clone());
            }
            let bytes = g.finish();
            let (_, _, decoded, delays) = decode(&bytes);
            assert_eq!(decoded.len(), 4, "{n_colours} colours");
            for (d, f) in decoded.iter().zip(&frames) {
                assert!(d == &expect_rgba(f, &pal), "{n_colours} colours {w}x{h}");
            }
            assert_eq!(delays, vec![3, 4, 5, 6]);
        }
    }

    #[test]
    fn identical_frames_merge_into_a_longer_delay() {
        let pal = palette(4);
        let mut g = GifWriter::new(4, 4, &pal, false);
        let a = vec![1u8; 16];
        let mut b = a.clone();
        b[5] = 2;
        g.add(&a, 3);
        g.add(&a, 4);
        g.add(&b, 3);
        g.add(&b, 3);
        assert_eq!(g.frames(), 2);
        let bytes = g.finish();
        assert!(bytes.starts_with(b"GIF89a") && bytes.ends_with(&[0x3B]));
        assert!(!bytes.windows(11).any(|w| w == b"NETSCAPE2.0"));
        let (_, _, frames, delays) = decode(&bytes);
        assert_eq!(delays, vec![7, 6]);
        assert_eq!(frames[1], expect_rgba(&b, &pal));
        assert_eq!(changed_rect(&a, &b, 4, 4), Some((1, 1, 2, 2)));
        assert_eq!(changed_rect(&a, &a, 4, 4), None);
    }
}
