//! A streaming source-filter voice: a band-limited sawtooth glottal source at
//! the person's pitch (declination over the phrase, Gaussian pitch accents,
//! a final fall or question rise, slow jitter), plus aspiration noise,
//! through three formant resonators that glide between vowels; fricative and
//! plosive noise bursts at syllable onsets through a noise resonator; the
//! amplitude follows each syllable's envelope (syllable-rate modulation) and
//! its accent. Parameters are updated every 32 samples and interpolated.

use crate::rng::Rng;
use crate::synth::persons::PersonStyle;
use crate::synth::plan::{NASAL_VOWEL, Onset, Phrase, SessionPlan, Syllable};

/// Formants F1-F3 (Hz) of a, e, i, o, u, schwa and the nasal murmur "m".
const VOWELS: [[f64; 3]; 7] = [
    [730.0, 1090.0, 2440.0],
    [530.0, 1840.0, 2480.0],
    [270.0, 2290.0, 3010.0],
    [570.0, 840.0, 2410.0],
    [300.0, 870.0, 2240.0],
    [500.0, 1500.0, 2500.0],
    [250.0, 1100.0, 2300.0],
];
const BANDWIDTHS: [f64; 3] = [80.0, 110.0, 160.0];
const BLOCK: usize = 32;
/// Overall level: speech peaks near 0.5 full scale.
const MASTER: f64 = 0.9;
/// Corner of the source's extra -6 dB/octave tilt.
const TILT_HZ: f64 = 700.0;
/// Gain of the voiced path after the formant filters.
const VOICED_GAIN: f64 = 0.17;

/// A two-pole resonator with unit gain at DC (Klatt's normalisation, so a
/// cascade gives the natural vowel spectrum).
#[derive(Debug, Clone, Copy, Default)]
struct Resonator {
    a1: f64,
    a2: f64,
    b0: f64,
    y1: f64,
    y2: f64,
}

impl Resonator {
    fn set(&mut self, f: f64, bw: f64, sr: f64) {
        let f = f.min(0.45 * sr);
        let r = (-std::f64::consts::PI * bw / sr).exp();
        let th = std::f64::consts::TAU * f / sr;
        self.a1 = 2.0 * r * th.cos();
        self.a2 = -r * r;
        self.b0 = 1.0 - self.a1 - self.a2;
    }

    #[inline]
    fn tick(&mut self, x: f64) -> f64 {
        let y = self.b0 * x + self.a1 * self.y1 + self.a2 * self.y2;
        self.y2 = self.y1;
        self.y1 = y;
        y
    }

    fn quiet(&self) -> bool {
        self.y1.abs() < 1e-7 && self.y2.abs() < 1e-7
    }
}

/// PolyBLEP correction for a sawtooth at phase `p` with step `dt`.
#[inline]
fn polyblep(p: f64, dt: f64) -> f64 {
    if p < dt {
        let t = p / dt;
        t + t - t * t - 1.0
    } else if p > 1.0 - dt {
        let t = (p - 1.0) / dt;
        t * t + t + t + 1.0
    } else {
        0.0
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Parameters for one block.
#[derive(Debug, Clone, Copy, Default)]
struct Params {
    f0: f64,
    voiced: f64,
    aspiration: f64,
    noise: f64,
    noise_f: f64,
    formants: [f64; 3],
}

/// One person's voice over a session.
pub(crate) struct Voice<'a> {
    style: &'a PersonStyle,
    phrases: Vec<&'a Phrase>,
    sr: f64,
    n: u64,
    cursor: usize,
    phase: f64,
    res: [Resonator; 3],
    fric: Resonator,
    rng: Rng,
    prev: Params,
    jitter: f64,
    /// One-pole low-pass state of the glottal source (spectral tilt).
    tilt: f64,
    tilt_a: f64,
}

impl<'a> Voice<'a> {
    pub(crate) fn new(plan: &'a SessionPlan, who: usize, style: &'a PersonStyle, sr: u32, rng: Rng) -> Self {
        Voice {
            style,
            phrases: plan.phrases.iter().filter(|p| p.person == who).collect(),
            sr: sr as f64,
            n: 0,
            cursor: 0,
            phase: 0.0,
            res: [Resonator::default(); 3],
            fric: Resonator::default(),
            rng,
            prev: Params::default(),
            jitter: 0.0,
            tilt: 0.0,
            tilt_a: 1.0 - (-std::f64::consts::TAU * TILT_HZ / sr as f64).exp(),
        }
    }

    fn syllable_params(&self, p: &Phrase, s: &Syllable, prev: Option<&Syllable>, t: f64) -> Params {
        let st = self.style;
        let u = t - s.start;
        let (onset_len, burst): (f64, Option<(f64, f64)>) = match s.onset {
            Onset::Vowel => (0.0, None),
            Onset::Fricative => (0.05, Some((0.0, 0.05))),
            Onset::Plosive => (0.04, Some((0.025, 0.04))),
            Onset::Nasal => (0.0, None),
        };
        let onset_len = onset_len.min(0.4 * s.dur);
        let level = st.loudness * 10f64.powf(p.gain_db / 20.0) * MASTER;
        // Voiced envelope over the nucleus.
        let v = (u - onset_len) / (s.dur - onset_len).max(1e-3);
        let env = if (0.0..1.0).contains(&v) { (std::f64::consts::PI * v).sin().powf(0.7) } else { 0.0 };
        let voiced = level * env * (0.6 + 0.4 * s.accent);
        // Pitch in semitones relative to the person's mean.
        let mut semis = 1.0 - st.declination_st_per_s * (t - p.start);
        for k in &p.syllables {
            if k.accent > 0.0 {
                let d = (t - k.accent_time()) / 0.09;
                if d.abs() < 4.0 {
                    let boost = if k.is_final && p.exclamation { 1.5 } else { 1.0 };
                    semis += k.accent * st.pitch_range_st * boost * (-d * d).exp();
                }
            }
        }
        let tail = smoothstep((t - (p.end - 0.3)) / 0.3);
        semis += if p.question { 4.0 * tail } else { -2.0 * tail };
        let f0 = st.f0_hz * 2f64.powf((semis + self.jitter) / 12.0);
        // Formants: glide from the previous vowel over the first 35 %.
        let cur = if s.onset == Onset::Nasal && u < 0.05 { NASAL_VOWEL } else { s.vowel };
        let from = prev.map(|q| q.vowel).unwrap_or(cur);
        let b = smoothstep(u / (0.35 * s.dur).max(1e-3));
        let mut formants = [0.0; 3];
        for i in 0..3 {
            formants[i] = (VOWELS[from][i] + (VOWELS[cur][i] - VOWELS[from][i]) * b) * st.formant_scale;
        }
        let (noise, noise_f) = match burst {
            Some((a, z)) if u >= a && u < z => {
                let g = if s.onset == Onset::Fricative { 0.06 } else { 0.12 };
                let f = if s.vowel.is_multiple_of(2) { 4500.0 } else { 2800.0 };
                (level * g * (std::f64::consts::PI * (u - a) / (z - a)).sin(), f)
            }
            _ => (0.0, 3000.0),
        };
        Params { f0, voiced, aspiration: st.breathiness * voiced, noise, noise_f, formants }
    }

    fn params_at(&mut self, t: f64) -> Params {
        while self.cursor < self.phrases.len() && self.phrases[self.cursor].end + 0.05 <= t {
            self.cursor += 1;
        }
        let silent =
            Params { f0: self.prev.f0.max(self.style.f0_hz), formants: self.prev.formants, ..Params::default() };
        let Some(p) = self.phrases.get(self.cursor).copied() else { return silent };
        if t < p.start || t >= p.end {
            return silent;
        }
        let k = p.syllables.iter().position(|s| t >= s.start && t < s.start + s.dur);
        match k {
            Some(k) => {
                let prev = if k > 0 { p.syllables.get(k - 1) } else { None };
                self.syllable_params(p, &p.syllables[k], prev, t)
            }
            None => silent,
        }
    }

    /// Renders the next `out.len()` samples.
    pub(crate) fn render(&mut self, out: &mut [f32]) {
        for chunk in out.chunks_mut(BLOCK) {
            let t = (self.n as f64 + 0.5 * BLOCK as f64) / self.sr;
            self.jitter = (0.97 * self.jitter + 0.06 * self.rng.normal()).clamp(-0.6, 0.6);
            let target = self.params_at(t);
            let quiet = target.voiced == 0.0
                && target.noise == 0.0
                && self.prev.voiced == 0.0
                && self.prev.noise == 0.0
                && self.res.iter().all(Resonator::quiet)
                && self.fric.quiet()
                && self.tilt.abs() < 1e-7;
            if quiet {
                chunk.fill(0.0);
                self.n += chunk.len() as u64;
                self.prev = target;
                continue;
            }
            for (i, r) in self.res.iter_mut().enumerate() {
                r.set(target.formants[i], BANDWIDTHS[i], self.sr);
            }
            self.fric.set(target.noise_f, 1800.0, self.sr);
            let len = chunk.len() as f64;
            let dt = target.f0 / self.sr;
            for (i, o) in chunk.iter_mut().enumerate() {
                let w = (i as f64 + 1.0) / len;
                let voiced = self.prev.voiced + (target.voiced - self.prev.voiced) * w;
                let asp = self.prev.aspiration + (target.aspiration - self.prev.aspiration) * w;
                let noise_amp = self.prev.noise + (target.noise - self.prev.noise) * w;
                self.phase += dt;
                if self.phase >= 1.0 {
                    self.phase -= 1.0;
                }
                let saw = 2.0 * self.phase - 1.0 - polyblep(self.phase, dt);
                let white = 2.0 * self.rng.uniform() - 1.0;
                let open = if self.phase < 0.6 { 1.0 } else { 0.3 };
                self.tilt += self.tilt_a * (-saw * voiced - self.tilt);
                let src = self.tilt + white * asp * open;
                let mut y = src;
                for r in &mut self.res {
                    y = r.tick(y);
                }
                let y = VOICED_GAIN * y + self.fric.tick(white * noise_amp);
                *o = y as f32;
            }
            self.n += chunk.len() as u64;
            self.prev = target;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::plan::{ConversationParams, plan_session};

    /// The strongest autocorrelation lag in the pitch range gives F0.
    fn estimate_f0(x: &[f32], sr: f64) -> f64 {
        let (lo, hi) = ((sr / 400.0) as usize, (sr / 60.0) as usize);
        let mut best = (0usize, f64::NEG_INFINITY);
        for lag in lo..hi {
            let c: f64 = x.iter().zip(&x[lag..]).map(|(a, b)| (*a as f64) * (*b as f64)).sum();
            if c > best.1 {
                best = (lag, c);
            }
        }
        sr / best.0 as f64
    }

    #[test]
    fn speech_is_loud_in_phrases_silent_between_and_has_the_persons_pitch() {
        let a = PersonStyle::avatar();
        let mut b = PersonStyle::interlocutor(4, 0);
        b.f0_hz = 210.0;
        let plan = plan_session(40.0, [&a, &b], &ConversationParams::default(), &mut Rng::new(5));
        let sr = 16000;
        for (who, style) in [(0, &a), (1, &b)] {
            let mut v = Voice::new(&plan, who, style, sr, Rng::new(7));
            let mut out = vec![0.0f32; 40 * sr as usize];
            v.render(&mut out);
            let rms = |a: f64, b: f64| {
                let s = &out[(a * sr as f64) as usize..(b * sr as f64) as usize];
                (s.iter().map(|x| (*x as f64).powi(2)).sum::<f64>() / s.len() as f64).sqrt()
            };
            let mut inside = Vec::new();
            let mut outside = Vec::new();
            let mine: Vec<&Phrase> = plan.phrases.iter().filter(|p| p.person == who && !p.backchannel).collect();
            for p in &mine {
                if p.end - p.start > 1.0 {
                    inside.push(rms(p.start + 0.2, p.end - 0.2));
                }
            }
            for w in mine.windows(2) {
                if w[1].start - w[0].end > 0.4
                    && !plan
                        .phrases
                        .iter()
                        .any(|q| q.person == who && q.backchannel && q.start < w[1].start && q.end > w[0].end)
                {
                    outside.push(rms(w[0].end + 0.1, w[1].start - 0.05));
                }
            }
            let mi = inside.iter().sum::<f64>() / inside.len() as f64;
            let peak = out.iter().fold(0.0f32, |m, x| m.max(x.abs()));
            eprintln!("person {who}: speech rms {mi}, peak {peak}");
            assert!(mi > 0.03 && mi < 0.4, "speech rms {mi}");
            assert!(outside.iter().all(|&o| o < 1e-3), "{outside:?}");
            let peak = out.iter().fold(0.0f32, |m, x| m.max(x.abs()));
            assert!(peak < 1.0, "peak {peak}");
            // Pitch of a long phrase, away from accents: near the person's f0.
            let p = mine.iter().find(|p| p.end - p.start > 1.5).unwrap();
            let s = p.syllables.iter().find(|s| s.accent == 0.0 && s.dur > 0.15 && s.start > p.start + 0.1).unwrap();
            let mid = s.start + 0.5 * s.dur;
            let seg = &out[((mid - 0.04) * sr as f64) as usize..((mid + 0.04) * sr as f64) as usize];
            let f0 = estimate_f0(seg, sr as f64);
            let ratio = (f0 / style.f0_hz).log2() * 12.0;
            assert!(ratio.abs() < 5.0, "person {who}: estimated {f0} Hz vs {} Hz", style.f0_hz);
        }
    }
}
