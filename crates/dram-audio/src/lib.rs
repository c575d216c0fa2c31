//! Audio front end: WAV reading and the 25 eGeMAPS low-level descriptors, offline and streaming.
//!
//! DRAM is fed, per pose frame, the 25 low-level descriptors (LLDs) of the
//! extended Geneva Minimalistic Acoustic Parameter Set (eGeMAPSv02) of each
//! speaker's voice (the `a = 25` of the model contract). This crate computes
//! them from raw audio, written from the definitions in Eyben et al., "The
//! Geneva Minimalistic Acoustic Parameter Set (GeMAPS) for Voice Research
//! and Affective Computing" (IEEE Trans. Affective Computing 7(2), 2016) and
//! the signal-processing literature it cites, never from openSMILE's code
//! or configuration files (its licence reaches derived works): openSMILE is
//! only run as a black box, by a developer, for the cross-check below.
//!
//! It must not depend on any other dram crate; its only dependency is
//! `realfft` (FFT). No serde, no `unsafe`.
//!
//! # Use
//!
//! ```no_run
//! # fn main() -> Result<(), dram_audio::AudioError> {
//! let wav = dram_audio::read_wav("voice.wav", 0)?; // channel 0
//! let f = dram_audio::extract(&wav, 90.0)?; // [T, 25] at 90 fps
//! f.write_csv("voice.csv")?;
//! assert_eq!(f.data.len(), f.frames * dram_audio::NUM_LLD);
//!
//! // Live: push audio as it comes, pop frames at the pose rate.
//! let mut s = dram_audio::StreamingExtractor::new(48_000, &dram_audio::Config::default(), 90.0)?;
//! let mut frame = [0.0f32; dram_audio::NUM_LLD];
//! s.push(&[0.0; 480])?; // 10 ms
//! while s.pop_frame(&mut frame) { /* feed the model */ }
//! # Ok(()) }
//! ```
//!
//! | item | what |
//! |---|---|
//! | [`read_wav`], [`parse_wav`], [`Wav`] | strict RIFF/WAVE reader ([`wav`]): one selected channel, or all averaged ([`Wav::mix_to_mono`]) |
//! | [`read_wav_info`], [`parse_wav_info`], [`WavInfo`] | the same reader's header alone (the samples are not read) |
//! | [`Extractor`], [`Config`], [`extract`], [`extract_native`] | offline extraction to [`Features`] |
//! | [`resample_frames`], [`resample_to_fps`], [`frame_count`] | the native 100 Hz clock onto the pose clock |
//! | [`StreamingExtractor`] | push samples, pop frames; bit-identical to offline |
//! | [`csv::write_csv`], [`Features::write_csv`] | CSV with the LLD names as header |
//! | [`LLD_NAMES`], [`NUM_LLD`], [`NATIVE_FPS`] | column names, 25, 100 Hz |
//! | [`AudioError`] | every error, naming the file and field |
//!
//! # Analysis
//!
//! Input at any rate from 8 to 192 kHz is converted to 16 kHz (a centred
//! Kaiser-windowed sinc interpolator, pass band to 0.45 of the lower rate,
//! no delay; 16 kHz input is used as is). Frames advance by **10 ms**.
//! Frame `k` has two windows with a common centre at `k * 10 ms + 10 ms`:
//!
//! - the **short window**, 20 ms (320 samples) Hamming, starting at
//!   `k * 10 ms`, its plain mean removed, FFT of 512 points (31.25 Hz bins):
//!   the spectral LLDs 1-10 and the formants;
//! - the **long window**, 60 ms (960 samples) Gaussian with sigma 0.4 of its
//!   half length, its window-weighted mean removed, FFT of 2048 points
//!   (7.8 Hz bins): F0, voicing, HNR, jitter, shimmer and harmonic levels.
//!
//! Removing each frame's mean makes the LLDs blind to a DC offset (up to
//! rounding, for frames whose windows lie inside the signal; at the ends the
//! offset meets the zeros outside as a step). Outside the signal the
//! samples are zero. A signal of `N` samples (at 16 kHz) has
//! `K = floor((N - 320) / 160) + 1` frames (none if `N < 320`).
//!
//! **Voicing.** A frame is voiced when the normalised autocorrelation at
//! the period found (below) is at least [`Config::voicing_threshold`] (0.5)
//! and its RMS is above 1e-4 (about -80 dBFS). LLDs 11-25 are **0 in
//! unvoiced frames** (the paper's convention; unlike openSMILE, formants
//! too).
//!
//! **Smoothing.** Every LLD is smoothed by the paper's 3-frame symmetric
//! moving average (2 frames at the ends); LLDs 11-25 only within voiced
//! segments: a frame's value is the mean of the non-zero values among
//! itself and its two neighbours, and a 0 stays 0.
//!
//! # The 25 LLDs as implemented
//!
//! `P[k]` is the short window's power spectrum, `|X[k]|` its magnitude,
//! `f_k = k * 31.25 Hz`; bin 0 (DC) is never used.
//!
//! | # | name | definition (unit) |
//! |---|---|---|
//! | 1 | Loudness | Hermansky's (PLP) auditory spectrum: 26 critical bands evenly spaced on the Bark scale (`6 asinh(f/600)`), his masking curve, his equal-loudness weighting, each band's power raised to 0.33, summed (sone-like, relative to full scale) |
//! | 2 | alphaRatio | `10 log10(sum P, 1-5 kHz / sum P, 50-1000 Hz)` (dB; the Frokjaer-Jensen & Prytz sign: negative for most voiced speech) |
//! | 3 | hammarbergIndex | `10 log10(max P, 0-2 kHz / max P, 2-5 kHz)` (dB) |
//! | 4 | slope0-500 | least-squares slope of `10 log10 P[k]` against `f_k` over 31-500 Hz (dB/Hz) |
//! | 5 | slope500-1500 | the same over 500-1500 Hz (dB/Hz) |
//! | 6 | spectralFlux | `sqrt(sum_k (|X_t[k]| - |X_{t-1}[k]|)^2)`, the Euclidean distance of consecutive magnitude spectra (0 for the first frame) |
//! | 7-10 | mfcc1-4 | HTK-style MFCCs: 26 triangular mel bands (`1127 ln(1 + f/700)`) from 20 Hz to 8 kHz on `|X|`, natural log (floor 1e-8), DCT-II scaled by `sqrt(2/26)`, lifter 22 |
//! | 11 | F0semitoneFrom27.5Hz | `12 log2(F0 / 27.5 Hz)`. F0: sub-harmonic summation (Hermes 1988: peak-enhanced magnitude spectrum on a 48-points-per-octave axis to 4 kHz, arc-tangent auditory weighting, 15 harmonics, compression 0.84) picks the candidate in `[f0_min, f0_max]` (55-1000 Hz); the normalised autocorrelation (Boersma 1993: windowed signal's over the window's) refines it, searched within ±7% of the candidate's period and parabolically interpolated |
//! | 12 | jitterLocal | waveform matching in the long frame: successive period lengths `L_i` maximise the normalised cross-correlation of one-period segments (lags `0.88..1.12 T0`, parabolic refinement); `mean |L_i - L_{i-1}| / mean L_i` (fraction), 0 if fewer than 2 periods |
//! | 13 | shimmerLocaldB | the periods' peak amplitudes `A_i`: `mean |20 log10(A_i / A_{i-1})|` (dB) |
//! | 14 | HNRdBACF | `10 log10(r / (1 - r))`, `r` the normalised autocorrelation at the period, clamped to `[1e-4, 1 - 1e-6]` (dB, so -40..60) |
//! | 15 | logRelF0-H1-H2 | `H1 - H2`: levels (dB) of the first two harmonics of the long window's spectrum (peak within `h F0 ± F0/4`, parabolic in dB) |
//! | 16 | logRelF0-H1-A3 | `H1 - A3`, A3 the strongest of the harmonics nearest F3 and its two neighbours (dB; 0 without F3) |
//! | 17, 20, 23 | F1-3frequency | LPC of order 16 (autocorrelation method, Levinson-Durbin) of the short frame, pre-emphasised from 50 Hz and Hamming-windowed; the predictor's roots `r e^{i theta}` by Laguerre's method give resonances `f = theta fs / 2 pi`; F1-F3 are the three lowest with `f` in 90 Hz..Nyquist-90 Hz and bandwidth below 700 Hz (Hz; 0 if missing) |
//! | 18, 21, 24 | F1-3bandwidth | `-ln(r) fs / pi` of the same roots (Hz) |
//! | 19, 22, 25 | F1-3amplitudeLogRelF0 | level of the harmonic nearest the formant minus H1 (dB) |
//!
//! # Onto the pose clock
//!
//! Native frame `k` has the **timestamp** `k / 100 s`, the start of its
//! short window (the window's centre, and the long window's, is 10 ms
//! later; openSMILE's `start` column follows the same convention). Pose
//! frame `t` at `fps` has the timestamp `t / fps` and reads the native
//! sequence at `p = t * 100 / fps`: with `k = floor(p)`, `w = p - k`, LLDs
//! 1-10 are `x[k] + w (x[k+1] - x[k])`; LLDs 11-25 the same where both
//! frames are non-zero, else the nearer frame (`w <= 0.5`: `x[k]`), so an
//! unvoiced 0 is never blended into a voiced value; past the last frame,
//! the last frame. `T` is the number of pose timestamps up to the last
//! native one ([`frame_count`]). At `fps = 100` this is the identity. See
//! [`resample_frames`]; tested in `clock.rs` and in
//! `tests/it/synthetic.rs` (`a_burst_starts_in_the_frame_whose_window_reaches_it`).
//!
//! # Streaming
//!
//! [`StreamingExtractor`] runs the very pipeline of the offline extractor:
//! its frames are **bit-identical** to [`Extractor::extract_samples`] of
//! the whole signal, for any chunking (tolerance 0; property test
//! `tests/it/streaming.rs`). It allocates only in its constructor (tested with a
//! counting allocator, `tests/no_alloc.rs`). **Latency:** pose frame `t` is
//! available after the push that delivers the input sample at
//! `t / fps + 60 ms + h / rate` ([`StreamingExtractor::latency_seconds`]):
//! 40 ms from the frame's timestamp to the end of its 60 ms window, 10 ms
//! for the smoothing's next frame, 10 ms for the interpolation's next
//! frame, plus the resampler's look-ahead `h` (1.5 ms at 44.1/48 kHz, 3 ms
//! at 8 kHz, 0 at 16 kHz). The bound is tested and is reached within one
//! hop. A model that forecasts pose `t` from features `t - 1` thus needs
//! audio up to about 49 ms after pose `t`'s time (at 90 fps).
//!
//! # Bad input
//!
//! | input | result |
//! |---|---|
//! | empty file, not RIFF/WAVE, missing or truncated `fmt `/`data` | [`AudioError::NotWav`], [`AudioError::Truncated`], [`AudioError::MissingChunk`], wrapped in [`AudioError::File`] with the path |
//! | `data` size larger than the file (or `0xFFFFFFFF`) | the samples present are read; [`Wav::data_truncated`] says so |
//! | A-law, mu-law, ADPCM, 12-bit, ... | [`AudioError::UnsupportedEncoding`] |
//! | inconsistent `block_align`, 0 channels, 0 Hz | [`AudioError::BadField`] |
//! | missing channel | [`AudioError::ChannelOutOfRange`] |
//! | rate outside 8-192 kHz | [`AudioError::SampleRateOutOfRange`] |
//! | `data` chunk without one whole sample frame (0 bytes, or fewer than `block_align`) | [`AudioError::EmptyData`] |
//! | fewer than 20 ms of samples (or none, made in memory) | 0 frames |
//! | [`resample_frames`] / [`Features::resample`] to more frames than memory holds (e.g. 1e-9 to 1000 fps), a frame count that disagrees with the data | [`AudioError::OutputTooLarge`], [`AudioError::BadShape`] |
//! | [`StreamingExtractor::with_max_push`] above ten minutes of input | [`AudioError::BadField`] (`max_push_samples`) |
//! | silence | every LLD 0 |
//! | NaN / ±inf in a float WAV (any channel) | [`AudioError::NonFiniteSample`] naming the sample frame and channel (and the file) |
//! | NaN / ±inf samples pushed or passed as `f32` | read as 0 (silence) |
//! | samples beyond ±1000 | clipped to ±1000 (60 dB over full scale), so nothing overflows |
//! | clipping, DC offset | analysed as they are; a DC offset has no effect (mean removal) |
//!
//! No allocation is ever sized from a header field (the reader keeps the
//! file's bytes, at most the file's size, tested with a counting
//! allocator); no input panics (property tests over arbitrary bytes and
//! samples; fuzz target `fuzz/fuzz_targets/fuzz_wav.rs`).
//!
//! # Accuracy
//!
//! Known answers (`tests/it/synthetic.rs`, medians over voiced frames): sine
//! pitch at 8-48 kHz input within 0.05 semitone; H1-H2 of harmonic series
//! within 0.3 dB; white noise alpha ratio within 0.5 dB of the bandwidth
//! ratio and slopes within 0.004 dB/Hz of 0; pink noise alpha within 1 dB
//! and slopes within 25% of the 1/f values; alternating pulse periods and
//! amplitudes give jitter within 0.002 and shimmer within 0.15 dB; vowels
//! synthesised through known resonators give F1-F3 within 3% (10% at F0
//! 200 Hz, where LPC leans towards the sparse harmonics), bandwidths within
//! 35 Hz (F0 110-120 Hz), H1-H2 within 0.5 dB, H1-A3 and the
//! formant levels within 1.5 dB; HNR of harmonics plus white noise within
//! 1.5 dB of the SNR; loudness follows the 0.33 power law to 1e-3.
//!
//! Against openSMILE 2.6 (eGeMAPSv02 LLDs, the PyPI package) on espeak-ng
//! speech, per-frame Pearson r (`scripts/compare_opensmile.py`; dev set: 6
//! voices x 8 sentences, 16 754 frames; fixture: the committed 7.9 s,
//! checked by `tests/it/opensmile_fixture.rs`):
//!
//! | LLD | dev r | fixture r | | LLD | dev r | fixture r |
//! |---|---|---|---|---|---|---|
//! | Loudness | 0.999 | 0.999 | | HNRdBACF | 0.836 | 0.804 |
//! | alphaRatio | 0.981 | 0.982 | | logRelF0-H1-H2 | 0.322 | 0.539 |
//! | hammarbergIndex | 0.956 | 0.959 | | logRelF0-H1-A3 | 0.855 | 0.700 |
//! | slope0-500 | 0.767 | 0.793 | | F1frequency | 0.162 | 0.157 |
//! | slope500-1500 | 0.937 | 0.930 | | F1bandwidth | 0.181 | 0.150 |
//! | spectralFlux | 0.995 | 0.996 | | F1amplitudeLogRelF0 | 0.335 | 0.387 |
//! | mfcc1 | 0.999 | 0.999 | | F2frequency | 0.120 | 0.082 |
//! | mfcc2 | 0.997 | 0.997 | | F2bandwidth | 0.240 | 0.300 |
//! | mfcc3 | 0.998 | 0.998 | | F2amplitudeLogRelF0 | 0.460 | 0.487 |
//! | mfcc4 | 0.998 | 0.998 | | F3frequency | 0.174 | 0.074 |
//! | F0semitoneFrom27.5Hz (both voiced) | 1.000 | 1.000 | | F3bandwidth | 0.195 | 0.239 |
//! | jitterLocal | 0.588 | 0.541 | | F3amplitudeLogRelF0 | 0.475 | 0.489 |
//! | shimmerLocaldB | 0.659 | 0.593 | | voicing agreement | 95.2% | 94.4% |
//!
//! Where they fall short, and why:
//!
//! - **Slopes.** openSMILE's values are reproduced to r = 0.9999 (on the
//!   same spectrum without DC removal) by a regression whose means divide
//!   by `n - 1` instead of `n`, which adds a term proportional to the band's
//!   mean level; the least-squares slope the paper defines cannot follow
//!   that term (r = 0.875 / 0.937 on that spectrum, 0.767 / 0.937 with our
//!   DC removal, which also takes away the DC leakage openSMILE measures in
//!   bins 0-2). `compare_opensmile.py --explain-slopes` shows it.
//! - **Formants and harmonic levels.** On vowels synthesised with known
//!   resonances openSMILE's formants are far off (/a/ 700/1220/2600 Hz gives
//!   437/1318/2593, /u/ 350/800/2300 gives 843/2125/3240, bandwidths near
//!   1000 Hz) while ours are within 1-8% (706/1212/2608, 348/800/2287);
//!   likewise its H1-H2 and formant levels miss the analytic values by
//!   3-14 dB where ours are within 0.4 dB. Its F1-F3 also move together
//!   (r = 0.8 between them, 0.2-0.4 for real formants), so the 0.7 target
//!   for F1-F3 frequency cannot be met by a correct formant tracker.
//! - openSMILE's 60 ms pitch window starts at the frame start (its F0 and
//!   voicing agree best two frames later); the comparison pairs by window
//!   centre for those LLDs (the script's `PITCH_LAG`).
//!
//! # Speed
//!
//! Criterion medians, `cargo bench -p dram-workspace --bench audio`, on this
//! 2-core machine while shared (load average 3-4), single-threaded:
//!
//! | benchmark | median | rate |
//! |---|---|---|
//! | `audio/offline/16k_60s_to_90fps` | 178 ms | 338x real time: one hour of 16 kHz mono in about 11 s |
//! | `audio/offline/44k1_10s_to_90fps` | 48 ms | 206x real time (resampling included) |
//! | `audio/stream/hop_16k` (one 10 ms push + pops) | 31 us | |
//! | `audio/wav/parse_decode_60s` | 1.3 ms | 1.4 GiB/s |
//!
//! Measured as CPU time on a quieter machine the offline path does about
//! 440x real time (one hour in about 8 s).

#![forbid(unsafe_code)]

mod clock;
pub mod csv;
mod error;
mod extract;
mod filterbank;
mod formants;
mod frame;
mod harmonics;
mod loudness;
mod lpc;
mod mfcc;
mod perturbation;
mod pipeline;
mod pitch;
mod resample;
mod roots;
mod smooth;
mod spectral;
mod stream;
pub mod wav;
mod window;

pub use clock::{NATIVE_FPS, frame_count, resample_frames};
pub use error::AudioError;
pub use extract::{
    Config, Extractor, Features, MAX_SAMPLE_RATE, MIN_SAMPLE_RATE, extract, extract_native, resample_to_fps,
};
pub use stream::StreamingExtractor;
pub use wav::{SampleFormat, Wav, WavInfo, parse_wav, parse_wav_info, read_wav, read_wav_info};

/// Number of LLDs per frame (the `a = 25` of the model contract).
pub const NUM_LLD: usize = 25;

/// The LLD names, in column order (eGeMAPSv02's names without openSMILE's
/// `_sma3`/`_sma3nz` suffixes).
pub const LLD_NAMES: [&str; NUM_LLD] = [
    "Loudness",
    "alphaRatio",
    "hammarbergIndex",
    "slope0-500",
    "slope500-1500",
    "spectralFlux",
    "mfcc1",
    "mfcc2",
    "mfcc3",
    "mfcc4",
    "F0semitoneFrom27.5Hz",
    "jitterLocal",
    "shimmerLocaldB",
    "HNRdBACF",
    "logRelF0-H1-H2",
    "logRelF0-H1-A3",
    "F1frequency",
    "F1bandwidth",
    "F1amplitudeLogRelF0",
    "F2frequency",
    "F2bandwidth",
    "F2amplitudeLogRelF0",
    "F3frequency",
    "F3bandwidth",
    "F3amplitudeLogRelF0",
];
