//! Streaming sample-rate conversion to the analysis rate (16 kHz).
//!
//! A windowed-sinc interpolator (Kaiser window, beta 8, 24 zero crossings of
//! the lower of the two rates on each side; pass band to 0.45 times the
//! lower rate). Output sample `j` is the band-limited input evaluated at the
//! instant `j / out_rate` exactly: the filter is centred (non-causal), so no
//! delay is introduced, at the cost of a look-ahead of `half` input samples
//! in streaming use. For rational ratios `out/in = L/M` (in lowest terms)
//! with `L <= 1024` (every common rate) the kernel is tabulated at exactly
//! the `L` phases used; otherwise at 1024 phases with linear interpolation
//! between them (error below 1e-5 relative).
//!
//! Input samples before the first one and after [`Resampler::finish`] are
//! zero; inputs pass through [`crate::pipeline::sanitize`] first. The output count for `n >= 1` input samples is
//! `floor((n - 1) * out / in) + 1` (every output instant within the input's
//! span). The same input in any chunking gives bit-identical output.

/// Zero crossings of the lower rate on each side of the kernel centre.
const ZERO_CROSSINGS: f64 = 24.0;
/// Kaiser window shape.
const BETA: f64 = 8.0;
/// Pass-band edge as a fraction of the lower rate.
const CUTOFF: f64 = 0.45;
/// Input samples processed per internal block.
const BLOCK: usize = 4096;
/// Most phases tabulated.
const MAX_PHASES: u64 = 1024;

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        let t = a % b;
        a = b;
        b = t;
    }
    a
}

/// Modified Bessel function of the first kind, order 0 (power series).
fn bessel_i0(x: f64) -> f64 {
    let mut sum = 1.0;
    let mut term = 1.0;
    let q = x * x / 4.0;
    for k in 1..200 {
        term *= q / (k as f64 * k as f64);
        sum += term;
        if term < sum * 1e-17 {
            break;
        }
    }
    sum
}

/// Converts a stream at `in_rate` to `out_rate` (see the module doc).
#[derive(Debug, Clone)]
pub(crate) struct Resampler {
    in_rate: u64,
    out_rate: u64,
    /// Kernel half-width in input samples; taps run over `m in -(half-1)..=half`.
    half: usize,
    taps: usize,
    phases: u64,
    /// `phases == L`, so every phase is a table row (no interpolation).
    exact: bool,
    /// `(phases + 1) * taps` kernel values, row `p` at fraction `p / phases`.
    table: Vec<f32>,
    /// Input samples from absolute index `hist_start` on.
    hist: Vec<f32>,
    hist_start: i64,
    /// Real input samples received.
    n_in: u64,
    /// Next output index.
    next_out: u64,
    /// Total outputs to produce, once `finish` has fixed it.
    last_out: Option<u64>,
    out: Vec<f32>,
}

impl Resampler {
    /// A converter from `in_rate` to `out_rate` (both positive).
    pub(crate) fn new(in_rate: u32, out_rate: u32) -> Resampler {
        let (i, o) = (in_rate.max(1) as u64, out_rate.max(1) as u64);
        let g = gcd(i, o);
        let l = o / g;
        let low = i.min(o) as f64;
        let ratio = i as f64 / low; // input samples per lower-rate sample
        let half = (ZERO_CROSSINGS * ratio).ceil() as usize;
        let taps = 2 * half;
        let (phases, exact) = if l <= MAX_PHASES { (l, true) } else { (MAX_PHASES, false) };
        // Cut-off in cycles per input sample.
        let fc = CUTOFF * low / i as f64;
        let i0b = bessel_i0(BETA);
        let mut table = vec![0.0f32; (phases as usize + 1) * taps];
        for p in 0..=phases as usize {
            let frac = p as f64 / phases as f64;
            for k in 0..taps {
                let m = k as f64 - (half as f64 - 1.0);
                let t = frac - m;
                let x = 2.0 * fc * t;
                let sinc =
                    if x.abs() < 1e-12 { 1.0 } else { (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x) };
                let r = t / half as f64;
                let w = if r.abs() >= 1.0 { 0.0 } else { bessel_i0(BETA * (1.0 - r * r).sqrt()) / i0b };
                table[p * taps + k] = (2.0 * fc * sinc * w) as f32;
            }
        }
        let cap = BLOCK + taps + 2;
        let mut hist = Vec::with_capacity(cap);
        // Zeros before the first sample: absolute indices -half..0.
        hist.resize(half, 0.0);
        let out_cap = (BLOCK as u64 * o / i + 4) as usize;
        Resampler {
            in_rate: i,
            out_rate: o,
            half,
            taps,
            phases,
            exact,
            table,
            hist,
            hist_start: -(half as i64),
            n_in: 0,
            next_out: 0,
            last_out: None,
            out: Vec::with_capacity(out_cap),
        }
    }

    /// Output samples that `n` input samples give in total.
    pub(crate) fn output_len(&self, n: u64) -> u64 {
        if n == 0 { 0 } else { (n - 1) * self.out_rate / self.in_rate + 1 }
    }

    /// Look-ahead in input samples: output `j` is produced once input sample
    /// `floor(j * in / out) + half` has arrived.
    pub(crate) fn lookahead(&self) -> usize {
        self.half
    }

    /// Back to the state of [`Resampler::new`].
    pub(crate) fn reset(&mut self) {
        self.hist.clear();
        self.hist.resize(self.half, 0.0);
        self.hist_start = -(self.half as i64);
        self.n_in = 0;
        self.next_out = 0;
        self.last_out = None;
        self.out.clear();
    }

    /// Feeds `input`; calls `sink` with each block of new output samples.
    pub(crate) fn push(&mut self, input: &[f32], sink: &mut dyn FnMut(&[f32])) {
        for piece in input.chunks(BLOCK) {
            self.compact();
            for &x in piece {
                self.hist.push(crate::pipeline::sanitize(x));
            }
            self.n_in += piece.len() as u64;
            self.produce(sink);
        }
    }

    /// Ends the stream: the remaining outputs (computed with zeros after the
    /// last input) are passed to `sink`.
    pub(crate) fn finish(&mut self, sink: &mut dyn FnMut(&[f32])) {
        if self.last_out.is_some() {
            return;
        }
        let total = self.output_len(self.n_in);
        self.last_out = Some(total);
        let mut pad = self.half + 1;
        while pad > 0 {
            self.compact();
            let n = pad.min(BLOCK);
            self.hist.resize(self.hist.len() + n, 0.0);
            pad -= n;
            self.produce(sink);
        }
    }

    /// Drops input no output still needs.
    fn compact(&mut self) {
        let i0 = (self.next_out * self.in_rate / self.out_rate) as i64;
        let need_from = i0 - (self.half as i64 - 1);
        let drop = (need_from - self.hist_start).max(0) as usize;
        let drop = drop.min(self.hist.len());
        if drop > 0 {
            self.hist.copy_within(drop.., 0);
            self.hist.truncate(self.hist.len() - drop);
            self.hist_start += drop as i64;
        }
    }

    fn produce(&mut self, sink: &mut dyn FnMut(&[f32])) {
        self.out.clear();
        let avail_end = self.hist_start + self.hist.len() as i64; // exclusive
        let cap = self.out.capacity();
        loop {
            if self.last_out.is_some_and(|last| self.next_out >= last) {
                break;
            }
            let num = self.next_out * self.in_rate;
            let i0 = (num / self.out_rate) as i64;
            if i0 + self.half as i64 >= avail_end {
                break;
            }
            if self.out.len() == cap {
                sink(&self.out);
                self.out.clear();
            }
            let rem = num % self.out_rate;
            let start = (i0 - (self.half as i64 - 1) - self.hist_start) as usize;
            let x = &self.hist[start..start + self.taps];
            let y = if self.exact {
                let p = (rem * self.phases / self.out_rate) as usize;
                dot(x, &self.table[p * self.taps..(p + 1) * self.taps])
            } else {
                let pos = rem as f64 * self.phases as f64 / self.out_rate as f64;
                let p = (pos.floor() as usize).min(self.phases as usize - 1);
                let w = (pos - p as f64) as f32;
                let a = dot(x, &self.table[p * self.taps..(p + 1) * self.taps]);
                let b = dot(x, &self.table[(p + 1) * self.taps..(p + 2) * self.taps]);
                a + w * (b - a)
            };
            self.out.push(y);
            self.next_out += 1;
        }
        if !self.out.is_empty() {
            sink(&self.out);
            self.out.clear();
        }
    }
}

/// Dot product in four lanes (fixed summation order, so deterministic).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut s = [0.0f32; 4];
    let n = a.len().min(b.len());
    let chunks = n / 4;
    for c in 0..chunks {
        for l in 0..4 {
            s[l] += a[4 * c + l] * b[4 * c + l];
        }
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for i in 4 * chunks..n {
        t += a[i] * b[i];
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(r: &mut Resampler, x: &[f32], chunk: usize) -> Vec<f32> {
        let mut out = Vec::new();
        for c in x.chunks(chunk.max(1)) {
            r.push(c, &mut |b| out.extend_from_slice(b));
        }
        r.finish(&mut |b| out.extend_from_slice(b));
        out
    }

    fn sine(rate: u32, f: f64, n: usize) -> Vec<f32> {
        (0..n).map(|i| (0.5 * (2.0 * std::f64::consts::PI * f * i as f64 / rate as f64).sin()) as f32).collect()
    }

    #[test]
    fn sines_in_the_pass_band_come_out_at_the_right_instants() {
        for &(rate, f) in &[(44100u32, 1000.0), (8000, 3000.0), (48000, 5500.0), (22050, 440.0), (44101, 2500.0)] {
            let n = rate as usize / 4;
            let x = sine(rate, f, n);
            let mut r = Resampler::new(rate, 16000);
            let y = run(&mut r, &x, 1000);
            assert_eq!(y.len() as u64, r.output_len(n as u64), "rate {rate}");
            let want = sine(16000, f, y.len());
            // Away from the edges the error is tiny.
            let edge = 200;
            let err = y[edge..y.len() - edge]
                .iter()
                .zip(&want[edge..want.len() - edge])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(err < 2e-3, "rate {rate} f {f}: max error {err}");
        }
    }

    #[test]
    fn out_of_band_tones_are_removed() {
        // 10 kHz at 44.1 kHz would alias to 6 kHz at 16 kHz.
        let x = sine(44100, 10000.0, 22050);
        let y = run(&mut Resampler::new(44100, 16000), &x, 4096);
        let rms = (y[200..y.len() - 200].iter().map(|v| v * v).sum::<f32>() / (y.len() - 400) as f32).sqrt();
        assert!(rms < 1e-3, "rms {rms}");
    }

    #[test]
    fn chunking_does_not_change_a_bit() {
        let x: Vec<f32> = (0..5000).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
        let a = run(&mut Resampler::new(44100, 16000), &x, 5000);
        for chunk in [1, 3, 160, 4097] {
            let b = run(&mut Resampler::new(44100, 16000), &x, chunk);
            assert_eq!(a, b, "chunk {chunk}");
        }
        let mut r = Resampler::new(44100, 16000);
        let c1 = run(&mut r, &x, 77);
        r.reset();
        assert_eq!(run(&mut r, &x, 77), c1);
    }

    #[test]
    fn empty_input_gives_no_output_and_nan_is_silence() {
        let mut r = Resampler::new(8000, 16000);
        assert!(run(&mut r, &[], 1).is_empty());
        let y = run(&mut Resampler::new(8000, 16000), &[f32::NAN; 100], 10);
        assert_eq!(y.len(), 199);
        assert!(y.iter().all(|v| *v == 0.0));
    }
}
