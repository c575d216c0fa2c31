//! The conversation plan of one session: turns, phrases, syllables, accents,
//! backchannels and interruptions, and the behaviour they trigger (beats,
//! head emphasis, nods, posture shifts and their mirrors). Everything the
//! audio and motion renderers draw, and every planted event, comes from here.
//!
//! Person 0 is the main agent (the avatar), person 1 the interlocutor.

use serde::{Deserialize, Serialize};

use crate::events::{Cause, Event, EventType, EventsFile, Persons, Role};
use crate::rng::Rng;
use crate::synth::persons::PersonStyle;

/// Parameters of the conversation shared by all persons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConversationParams {
    /// Mean duration of a phrase (inter-pausal unit), seconds.
    pub phrase_mean_s: f64,
    /// Log-space standard deviation of phrase durations.
    pub phrase_log_sd: f64,
    /// Mean number of phrases per turn (scaled by each person's talkativeness).
    pub phrases_per_turn_mean: f64,
    /// Mean pause between the phrases of a turn, seconds.
    pub pause_mean_s: f64,
    /// Mean gap between turns, seconds (negative gaps are overlaps).
    pub gap_mean_s: f64,
    /// Standard deviation of the gap between turns, seconds.
    pub gap_sd_s: f64,
    /// Probability that the next speaker interrupts (when the last phrase is long enough).
    pub interruption_prob: f64,
    /// Probability that a phrase-final accent is an exclamation.
    pub exclamation_prob: f64,
    /// Probability that a phrase ends with a phrase-final accent.
    pub final_accent_prob: f64,
    /// Probability that a syllable carries a pitch accent.
    pub accent_prob: f64,
    /// Range of the nod onset after the other's phrase-final accent,
    /// seconds (uniform; default 0.27-0.33: a listener's own, steady timing).
    pub nod_lag_s: [f64; 2],
    /// Range of the mirror onset after the other's posture shift, seconds
    /// (uniform; default 0.9-1.1).
    pub mirror_lag_s: [f64; 2],
    /// Fraction (in `[0, 1]`) of each person's spontaneous posture shifts
    /// that start with one of their own turns, 0-0.3 s after its first
    /// phrase begins, as speakers shift posture at turn and discourse-segment
    /// boundaries (Cassell et al. 2001); the rest come at random times, as
    /// all of them do at the default 0 (older `synth.json` files without the
    /// field read as 0). A turn carries a shift with probability
    /// `fraction x shifts per minute / own turns per minute` (at most 1), so
    /// the rate stays about the person's `posture_shifts_per_min` (the 3.5 s
    /// spacing every spontaneous shift keeps thins both kinds). Left out of
    /// `synth.json` at 0, so default output stays byte-identical.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_shift_fraction: f64,
    /// Level of the other person's voice in each microphone (linear).
    pub crosstalk: f64,
    /// Room noise level, dB full scale.
    pub room_noise_db: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for ConversationParams {
    fn default() -> Self {
        ConversationParams {
            phrase_mean_s: 1.6,
            phrase_log_sd: 0.45,
            phrases_per_turn_mean: 2.5,
            pause_mean_s: 0.45,
            gap_mean_s: 0.2,
            gap_sd_s: 0.35,
            interruption_prob: 0.12,
            exclamation_prob: 0.15,
            final_accent_prob: 0.85,
            accent_prob: 0.25,
            nod_lag_s: [0.27, 0.33],
            mirror_lag_s: [0.9, 1.1],
            turn_shift_fraction: 0.0,
            crosstalk: 0.06,
            room_noise_db: -58.0,
        }
    }
}

impl ConversationParams {
    /// Checks the parameters are finite and sensible.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("phrase_mean_s", self.phrase_mean_s),
            ("phrases_per_turn_mean", self.phrases_per_turn_mean),
            ("pause_mean_s", self.pause_mean_s),
        ];
        for (n, v) in pos {
            if !(v.is_finite() && v > 0.0 && v < 60.0) {
                return Err(format!("{n} = {v} must be in (0, 60)"));
            }
        }
        if self.phrases_per_turn_mean < 1.0 {
            return Err("phrases_per_turn_mean must be at least 1".into());
        }
        let nonneg = [
            ("phrase_log_sd", self.phrase_log_sd, 2.0),
            ("gap_sd_s", self.gap_sd_s, 5.0),
            ("crosstalk", self.crosstalk, 1.0),
        ];
        for (n, v, hi) in nonneg {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(format!("{n} = {v} must be in [0, {hi}]"));
            }
        }
        let probs = [
            ("interruption_prob", self.interruption_prob),
            ("exclamation_prob", self.exclamation_prob),
            ("final_accent_prob", self.final_accent_prob),
            ("accent_prob", self.accent_prob),
            ("turn_shift_fraction", self.turn_shift_fraction),
        ];
        for (n, v) in probs {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(format!("{n} = {v} must be a probability"));
            }
        }
        if !(self.gap_mean_s.is_finite() && self.gap_mean_s.abs() < 10.0) {
            return Err(format!("gap_mean_s = {} must be in (-10, 10)", self.gap_mean_s));
        }
        for (n, r) in [("nod_lag_s", self.nod_lag_s), ("mirror_lag_s", self.mirror_lag_s)] {
            if !(r[0].is_finite() && r[1].is_finite() && 0.0 <= r[0] && r[0] <= r[1] && r[1] < 10.0) {
                return Err(format!("{n} = {r:?} must be an increasing range in [0, 10)"));
            }
        }
        if !(self.room_noise_db.is_finite() && self.room_noise_db <= 0.0) {
            return Err(format!("room_noise_db = {} must be <= 0", self.room_noise_db));
        }
        Ok(())
    }
}

/// The consonant that opens a syllable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Onset {
    /// The syllable starts on its vowel.
    Vowel,
    /// A fricative (noise) of 40-60 ms.
    Fricative,
    /// A closure of 25 ms then a short burst.
    Plosive,
    /// A nasal murmur of 50 ms.
    Nasal,
}

/// One syllable.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Syllable {
    pub(crate) start: f64,
    pub(crate) dur: f64,
    /// Index into the vowel table of the voice (`NASAL_VOWEL` for "mm").
    pub(crate) vowel: usize,
    pub(crate) onset: Onset,
    /// Accent strength in `[0, 1]`, 0 for none.
    pub(crate) accent: f64,
    pub(crate) is_final: bool,
}

impl Syllable {
    /// The time of the syllable's accent peak (the middle of its nucleus).
    pub(crate) fn accent_time(&self) -> f64 {
        self.start + 0.45 * self.dur
    }
}

/// The vowel index used for nasal backchannels.
pub(crate) const NASAL_VOWEL: usize = 6;

/// One inter-pausal unit of speech, or a backchannel.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Phrase {
    pub(crate) person: usize,
    pub(crate) start: f64,
    pub(crate) end: f64,
    /// The end before an interruption cut the phrase short.
    pub(crate) planned_end: f64,
    pub(crate) backchannel: bool,
    /// Loudness relative to the person's level, dB.
    pub(crate) gain_db: f64,
    pub(crate) syllables: Vec<Syllable>,
    /// Time of the phrase-final accent, if any.
    pub(crate) final_accent: Option<f64>,
    pub(crate) exclamation: bool,
    pub(crate) question: bool,
    pub(crate) turn_final: bool,
}

/// A head nod.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Nod {
    pub(crate) person: usize,
    pub(crate) onset: f64,
    pub(crate) period: f64,
    pub(crate) cycles: usize,
    pub(crate) amp_deg: f64,
    pub(crate) cause_time: f64,
}

impl Nod {
    pub(crate) fn end(&self) -> f64 {
        self.onset + self.period * self.cycles as f64
    }
}

/// A posture shift of the torso toward `target` (degrees: forward lean about
/// X, twist about Y, side lean about Z).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Shift {
    pub(crate) person: usize,
    pub(crate) onset: f64,
    pub(crate) dur: f64,
    pub(crate) target: [f64; 3],
    /// Size of the change, degrees.
    pub(crate) magnitude: f64,
    /// The onset of the other person's shift this one mirrors.
    pub(crate) mirror_of: Option<f64>,
}

/// A beat gesture with its stroke apex at `apex`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Beat {
    pub(crate) person: usize,
    pub(crate) apex: f64,
    pub(crate) amp_deg: f64,
    pub(crate) both_hands: bool,
    pub(crate) accent_time: f64,
}

/// A head emphasis on an accent.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Emphasis {
    pub(crate) person: usize,
    pub(crate) time: f64,
    pub(crate) amp_deg: f64,
}

/// A change of speaker (for statistics).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Transition {
    /// The gap from the planned end of the last phrase to the next turn's start.
    pub(crate) gap: f64,
    pub(crate) interrupted: bool,
    /// Whether the last phrase was long enough to be interrupted.
    pub(crate) eligible: bool,
}

/// A chance for a listener to nod (for statistics).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NodTrigger {
    pub(crate) listener: usize,
    pub(crate) eligible: bool,
    pub(crate) nodded: bool,
}

/// A chance for a person to mirror the other's shift (for statistics).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MirrorTrigger {
    pub(crate) responder: usize,
    pub(crate) mirrored: bool,
}

/// Everything planned for one session.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SessionPlan {
    pub(crate) duration: f64,
    /// Speech phrases and backchannels of both persons, sorted by start.
    pub(crate) phrases: Vec<Phrase>,
    pub(crate) turns: Vec<(usize, f64, f64)>,
    pub(crate) interruptions: Vec<(usize, f64)>,
    pub(crate) backchannel_causes: Vec<f64>,
    pub(crate) nods: Vec<Nod>,
    pub(crate) shifts: Vec<Shift>,
    pub(crate) beats: Vec<Beat>,
    pub(crate) emphases: Vec<Emphasis>,
    pub(crate) transitions: Vec<Transition>,
    pub(crate) nod_triggers: Vec<NodTrigger>,
    pub(crate) mirror_triggers: Vec<MirrorTrigger>,
}

fn make_syllables(
    rng: &mut Rng,
    style: &PersonStyle,
    params: &ConversationParams,
    start: f64,
    end: f64,
) -> Vec<Syllable> {
    let rate = style.syllable_rate * rng.range(0.9, 1.1);
    let mut out = Vec::new();
    let mut t = start + 0.02;
    while t < end - 0.06 {
        let mut d = rng.range(0.7, 1.3) / rate;
        if t + d > end {
            d = end - t;
        }
        if d < 0.06 {
            break;
        }
        let u = rng.uniform();
        let onset = if u < 0.3 {
            Onset::Vowel
        } else if u < 0.55 {
            Onset::Fricative
        } else if u < 0.85 {
            Onset::Plosive
        } else {
            Onset::Nasal
        };
        let vowel = rng.below(6);
        let accent = if rng.chance(params.accent_prob) { rng.range(0.4, 0.85) } else { 0.0 };
        out.push(Syllable { start: t, dur: d, vowel, onset, accent, is_final: false });
        t += d;
    }
    if out.is_empty() {
        out.push(Syllable {
            start,
            dur: (end - start).max(0.05),
            vowel: rng.below(6),
            onset: Onset::Vowel,
            accent: 0.0,
            is_final: false,
        });
    }
    out
}

fn speech_phrase(
    rng: &mut Rng,
    person: usize,
    style: &PersonStyle,
    params: &ConversationParams,
    start: f64,
    end: f64,
) -> Phrase {
    let mut syllables = make_syllables(rng, style, params, start, end);
    let mut final_accent = None;
    let mut exclamation = false;
    if rng.chance(params.final_accent_prob) {
        let n = syllables.len();
        let k = if n >= 2 && syllables[n - 1].dur < 0.12 { n - 2 } else { n - 1 };
        exclamation = rng.chance(params.exclamation_prob);
        let s = &mut syllables[k];
        s.accent = if exclamation { 1.0 } else { rng.range(0.7, 1.0) };
        s.is_final = true;
        final_accent = Some(s.accent_time());
    } else if syllables.iter().all(|s| s.accent == 0.0) {
        let k = rng.below(syllables.len());
        syllables[k].accent = rng.range(0.4, 0.85);
    }
    let question = !exclamation && rng.chance(0.12);
    let gain_db = (2.5 * rng.normal()).clamp(-6.0, 6.0) + if exclamation { 5.0 } else { 0.0 };
    Phrase {
        person,
        start,
        end,
        planned_end: end,
        backchannel: false,
        gain_db,
        syllables,
        final_accent,
        exclamation,
        question,
        turn_final: false,
    }
}

/// How gesture size follows a phrase's loudness: 1 at the person's normal
/// level, +7 % per dB, within `[0.5, 1.8]`.
pub(crate) fn loudness_factor(gain_db: f64) -> f64 {
    (1.0 + 0.07 * gain_db).clamp(0.5, 1.8)
}

fn speaking_at(phrases: &[Phrase], person: usize, t: f64) -> bool {
    phrases.iter().any(|p| p.person == person && !p.backchannel && p.start <= t && t < p.end)
}

fn overlaps(phrases: &[Phrase], person: usize, a: f64, b: f64) -> bool {
    phrases.iter().any(|p| p.person == person && p.start < b && a < p.end)
}

/// Plans one session of `duration` seconds.
pub(crate) fn plan_session(
    duration: f64,
    persons: [&PersonStyle; 2],
    params: &ConversationParams,
    rng: &mut Rng,
) -> SessionPlan {
    let mut phrases: Vec<Phrase> = Vec::new();
    let mut turns = Vec::new();
    let mut interruptions = Vec::new();
    let mut transitions = Vec::new();

    // Turn-taking.
    let mut t = rng.range(0.3, 1.2);
    let mut speaker = rng.below(2);
    while t < duration - 0.6 {
        let style = persons[speaker];
        let mean_extra = (params.phrases_per_turn_mean * style.talkativeness - 1.0).max(0.0);
        let mut n = 1;
        while n < 12 && rng.chance(mean_extra / (1.0 + mean_extra)) {
            n += 1;
        }
        let turn_start = t;
        let mut last: Option<usize> = None;
        for k in 0..n {
            let mut dur = rng.lognormal_mean(params.phrase_mean_s, params.phrase_log_sd).clamp(0.4, 6.0);
            if t + dur > duration - 0.2 {
                dur = duration - 0.2 - t;
                if dur < 0.4 {
                    break;
                }
            }
            phrases.push(speech_phrase(rng, speaker, style, params, t, t + dur));
            last = Some(phrases.len() - 1);
            t += dur;
            if k + 1 < n {
                t += rng.lognormal_mean(params.pause_mean_s, 0.4).clamp(0.15, 1.5);
            }
        }
        let Some(li) = last else { break };
        phrases[li].turn_final = true;
        let last_start = phrases[li].start;
        let last_end = phrases[li].end;
        let last_dur = last_end - last_start;
        let eligible = last_dur > 0.8 && duration - last_end > 1.0;
        if eligible && rng.chance(params.interruption_prob) {
            let cut_start = last_end - rng.range(0.4, 1.0f64.min(last_dur - 0.3));
            let new_end = (cut_start + rng.range(0.25, 0.5)).min(last_end - 0.05);
            let p = &mut phrases[li];
            p.planned_end = p.end;
            p.end = new_end;
            p.syllables.retain(|s| s.start < new_end - 0.05);
            if let Some(s) = p.syllables.last_mut() {
                s.dur = s.dur.min(new_end - s.start);
            }
            if p.final_accent.is_some_and(|a| a >= new_end) || !p.syllables.iter().any(|s| s.is_final) {
                p.final_accent = None;
                p.exclamation = false;
                for s in &mut p.syllables {
                    s.is_final = false;
                }
            }
            turns.push((speaker, turn_start, new_end));
            interruptions.push((1 - speaker, cut_start));
            transitions.push(Transition { gap: cut_start - last_end, interrupted: true, eligible });
            t = cut_start;
        } else {
            let gap = (params.gap_mean_s + params.gap_sd_s * rng.normal()).clamp(-(0.6f64.min(0.5 * last_dur)), 2.0);
            turns.push((speaker, turn_start, last_end));
            transitions.push(Transition { gap, interrupted: false, eligible });
            t = last_end + gap;
        }
        speaker = 1 - speaker;
    }

    // Backchannels in the speaker's within-turn pauses.
    let mut backchannels = Vec::new();
    let mut backchannel_causes = Vec::new();
    for p in phrases.iter().filter(|p| !p.turn_final) {
        let listener = 1 - p.person;
        if !rng.chance(persons[listener].backchannel_prob) {
            continue;
        }
        let start = p.end + rng.range(0.05, 0.3);
        let dur = rng.range(0.3, 0.55);
        if start + dur > duration - 0.1 || overlaps(&phrases, listener, start - 0.3, start + dur + 0.2) {
            continue;
        }
        let half = dur / 2.0;
        let syl = |s: f64, d: f64, accent: f64| Syllable {
            start: s,
            dur: d,
            vowel: NASAL_VOWEL,
            onset: Onset::Nasal,
            accent,
            is_final: false,
        };
        backchannels.push(Phrase {
            person: listener,
            start,
            end: start + dur,
            planned_end: start + dur,
            backchannel: true,
            gain_db: -7.0 + rng.range(-2.0, 2.0),
            syllables: vec![syl(start, half * 0.9, 0.0), syl(start + half, half, 0.3)],
            final_accent: None,
            exclamation: false,
            question: false,
            turn_final: false,
        });
        backchannel_causes.push(p.end);
    }
    let mut order: Vec<usize> = (0..backchannels.len()).collect();
    order.sort_by(|&a, &b| backchannels[a].start.total_cmp(&backchannels[b].start));
    let backchannel_causes: Vec<f64> = order.iter().map(|&i| backchannel_causes[i]).collect();
    phrases.extend(backchannels);
    phrases.sort_by(|a, b| a.start.total_cmp(&b.start).then(a.person.cmp(&b.person)));

    // Nods after the other's phrase-final accents.
    let mut nods: Vec<Nod> = Vec::new();
    let mut nod_triggers = Vec::new();
    let mut last_nod_end = [f64::NEG_INFINITY; 2];
    let finals: Vec<(usize, f64, bool)> = phrases
        .iter()
        .filter(|p| !p.backchannel)
        .filter_map(|p| p.final_accent.map(|a| (p.person, a, p.exclamation)))
        .collect();
    for (speaker, ta, excl) in finals {
        let l = 1 - speaker;
        let lag = rng.range(params.nod_lag_s[0], params.nod_lag_s[1]);
        let onset = ta + lag;
        let cycles = if rng.chance(0.45) { 2 } else { 1 };
        let period = rng.range(0.36, 0.5);
        let amp = persons[l].nod_amplitude_deg * rng.range(0.85, 1.15) * if excl { 1.2 } else { 1.0 };
        let eligible = !speaking_at(&phrases, l, ta)
            && last_nod_end[l] < onset - 0.05
            && onset + period * (cycles as f64) < duration;
        let nodded = eligible && rng.chance(persons[l].nod_prob);
        nod_triggers.push(NodTrigger { listener: l, eligible, nodded });
        if nodded {
            let n = Nod { person: l, onset, period, cycles, amp_deg: amp, cause_time: ta };
            last_nod_end[l] = n.end();
            nods.push(n);
        }
    }

    // Beats and head emphasis on own accents.
    let mut beats = Vec::new();
    let mut emphases = Vec::new();
    let mut last_beat = [f64::NEG_INFINITY; 2];
    let mut last_emph = [f64::NEG_INFINITY; 2];
    for p in phrases.iter().filter(|p| !p.backchannel) {
        let st = persons[p.person];
        let loud = loudness_factor(p.gain_db);
        for s in p.syllables.iter().filter(|s| s.accent > 0.0) {
            let ta = s.accent_time();
            if ta - last_beat[p.person] >= 0.3 && rng.chance(st.beat_prob) {
                beats.push(Beat {
                    person: p.person,
                    apex: ta - 0.04,
                    amp_deg: 11.0 * st.gesture_amplitude * s.accent * loud,
                    both_hands: s.accent > 0.8 && rng.chance(0.35),
                    accent_time: ta,
                });
                last_beat[p.person] = ta;
            }
            if ta - last_emph[p.person] >= 0.3 && rng.chance(st.head_emphasis_prob) {
                emphases.push(Emphasis {
                    person: p.person,
                    time: ta,
                    amp_deg: 4.0 * s.accent * (0.7 + 0.3 * st.gesture_amplitude),
                });
                last_emph[p.person] = ta;
            }
        }
    }

    // Posture shifts: spontaneous candidates, at least 3.5 s from any other
    // spontaneous shift; mirrors of the other's spontaneous shifts.
    let mut cands: Vec<(f64, usize)> = Vec::new();
    for (who, style) in persons.iter().enumerate() {
        if style.posture_shifts_per_min <= 0.0 {
            continue;
        }
        let f = params.turn_shift_fraction;
        if f > 0.0 {
            // The turn-locked share; no draws at all at the default 0, so
            // every earlier seed plans the same session.
            let own: Vec<f64> = turns.iter().filter(|t| t.0 == who).map(|t| t.1).collect();
            let per_min = own.len() as f64 / (duration / 60.0);
            let q = if per_min > 0.0 { (f * style.posture_shifts_per_min / per_min).min(1.0) } else { 0.0 };
            for start in own {
                let on = start + rng.range(0.0, 0.3);
                if rng.chance(q) && on < duration - 3.0 {
                    cands.push((on, who));
                }
            }
        }
        if f < 1.0 {
            let mean = 60.0 / (style.posture_shifts_per_min * (1.0 - f));
            let mut s = rng.exponential(mean);
            while s < duration - 3.0 {
                cands.push((s, who));
                s += rng.exponential(mean).max(6.0);
            }
        }
    }
    cands.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut spontaneous = Vec::new();
    let mut last_any = f64::NEG_INFINITY;
    for (s, who) in cands {
        if s >= 1.0 && s - last_any >= 3.5 {
            spontaneous.push((s, who));
            last_any = s;
        }
    }
    // (onset, person, duration, Some(index of mirrored spontaneous shift))
    let mut pending: Vec<(f64, usize, f64, Option<usize>)> = Vec::new();
    let mut mirror_triggers = Vec::new();
    for (i, &(s, who)) in spontaneous.iter().enumerate() {
        pending.push((s, who, rng.range(0.7, 1.2), None));
        let r = 1 - who;
        let lag = rng.range(params.mirror_lag_s[0], params.mirror_lag_s[1]);
        let dur = rng.range(0.8, 1.2);
        let mirrored = s + lag + dur < duration && rng.chance(persons[r].mirror_prob);
        mirror_triggers.push(MirrorTrigger { responder: r, mirrored });
        if mirrored {
            pending.push((s + lag, r, dur, Some(i)));
        }
    }
    // By onset; at one onset a spontaneous shift before any mirror (a
    // mirror with no lag read its original's change before it was drawn,
    // and mirrored nothing), then by person.
    pending.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.3.is_some().cmp(&b.3.is_some())).then(a.1.cmp(&b.1)));
    let mut posture = [[0.0f64; 3]; 2];
    let mut delta_of = vec![[0.0f64; 3]; spontaneous.len()];
    let mut shifts = Vec::new();
    // A person shifts once at a time: a shift starting before that
    // person's previous one ends is dropped (long mirror lags made a
    // mirror start inside the responder's own shift, whose motion then
    // jumped), and with a spontaneous shift its mirror.
    let mut busy_until = [f64::NEG_INFINITY; 2];
    let mut dropped = vec![false; spontaneous.len()];
    for (onset, who, dur, mirror) in pending {
        let original =
            if mirror.is_none() { spontaneous.iter().position(|&(s, w)| s == onset && w == who) } else { None };
        if onset < busy_until[who] || mirror.is_some_and(|i| dropped[i]) {
            match (mirror, original) {
                (Some(i), _) => mirror_triggers[i].mirrored = false,
                (None, Some(i)) => dropped[i] = true,
                (None, None) => {}
            }
            continue;
        }
        busy_until[who] = onset + dur;
        let amp = persons[who].posture_amplitude_deg;
        let cur = posture[who];
        let target = match mirror {
            None => {
                let side = if cur[2] > 0.0 {
                    -1.0
                } else if cur[2] < 0.0 {
                    1.0
                } else {
                    rng.sign()
                };
                [amp * rng.range(-0.5, 0.6), amp * rng.range(-0.8, 0.8), side * amp * rng.range(0.6, 1.0)]
            }
            Some(i) => {
                let other = 1 - who;
                let k = amp / persons[other].posture_amplitude_deg.max(1e-6);
                let d = delta_of[i];
                let lim = 2.0 * amp;
                [
                    (cur[0] + k * d[0]).clamp(-lim, lim),
                    (cur[1] - k * d[1]).clamp(-lim, lim),
                    (cur[2] - k * d[2]).clamp(-lim, lim),
                ]
            }
        };
        let delta = [target[0] - cur[0], target[1] - cur[1], target[2] - cur[2]];
        if let Some(i) = original {
            delta_of[i] = delta;
        }
        posture[who] = target;
        shifts.push(Shift {
            person: who,
            onset,
            dur,
            target,
            magnitude: (delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]).sqrt(),
            mirror_of: mirror.map(|i| spontaneous[i].0),
        });
    }

    SessionPlan {
        duration,
        phrases,
        turns,
        interruptions,
        backchannel_causes,
        nods,
        shifts,
        beats,
        emphases,
        transitions,
        nod_triggers,
        mirror_triggers,
    }
}

fn role(p: usize) -> Role {
    if p == 0 { Role::MainAgent } else { Role::Interlocutor }
}

fn joints(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// The events file of a plan.
pub(crate) fn events_of(plan: &SessionPlan, take: &str, persons: [&PersonStyle; 2]) -> EventsFile {
    let mut ev: Vec<Event> = Vec::new();
    let mk = |time: f64, end: Option<f64>, p: usize, kind: EventType, cause: Cause| Event {
        time,
        end,
        person: role(p),
        kind,
        cause,
        cause_time: None,
        joints: Vec::new(),
        magnitude: None,
    };
    for &(p, s, e) in &plan.turns {
        ev.push(mk(s, Some(e), p, EventType::Turn, Cause::Own));
    }
    let mut bc = plan.backchannel_causes.iter();
    for ph in &plan.phrases {
        if ph.backchannel {
            let mut e = mk(ph.start, Some(ph.end), ph.person, EventType::Backchannel, Cause::Interlocutor);
            e.cause_time = bc.next().copied();
            e.magnitude = Some(ph.gain_db);
            ev.push(e);
            continue;
        }
        let mut e = mk(ph.start, Some(ph.end), ph.person, EventType::Phrase, Cause::Own);
        e.magnitude = Some(ph.gain_db);
        ev.push(e);
        for s in ph.syllables.iter().filter(|s| s.accent > 0.0) {
            let kind = if s.is_final && ph.exclamation {
                EventType::Exclamation
            } else if s.is_final {
                EventType::PhraseFinalAccent
            } else {
                EventType::PitchAccent
            };
            let mut e = mk(s.accent_time(), None, ph.person, kind, Cause::Own);
            e.magnitude = Some(s.accent);
            ev.push(e);
        }
    }
    for &(p, t) in &plan.interruptions {
        ev.push(mk(t, None, p, EventType::Interruption, Cause::Own));
    }
    for b in &plan.beats {
        let right = persons[b.person].right_handed;
        let arm_r = ["r_shoulder", "r_elbow", "r_wrist"];
        let arm_l = ["l_shoulder", "l_elbow", "l_wrist"];
        let mut j: Vec<&str> = if right { arm_r.to_vec() } else { arm_l.to_vec() };
        if b.both_hands {
            j.extend(if right { arm_l } else { arm_r });
        }
        let mut e = mk(b.apex - 0.15, Some(b.apex + 0.15), b.person, EventType::Beat, Cause::Own);
        e.cause_time = Some(b.accent_time);
        e.joints = joints(&j);
        e.magnitude = Some(b.amp_deg);
        ev.push(e);
    }
    for h in &plan.emphases {
        let mut e = mk(h.time - 0.1, Some(h.time + 0.2), h.person, EventType::HeadEmphasis, Cause::Own);
        e.cause_time = Some(h.time);
        e.joints = joints(&["neck", "head"]);
        e.magnitude = Some(h.amp_deg);
        ev.push(e);
    }
    for n in &plan.nods {
        let mut e = mk(n.onset, Some(n.end()), n.person, EventType::Nod, Cause::Interlocutor);
        e.cause_time = Some(n.cause_time);
        e.joints = joints(&["neck", "head"]);
        e.magnitude = Some(n.amp_deg);
        ev.push(e);
    }
    for s in &plan.shifts {
        let cause = if s.mirror_of.is_some() { Cause::Interlocutor } else { Cause::Own };
        let mut e = mk(s.onset, Some(s.onset + s.dur), s.person, EventType::PostureShift, cause);
        e.cause_time = s.mirror_of;
        e.joints = joints(&["spine", "chest", "neck", "head"]);
        e.magnitude = Some(s.magnitude);
        ev.push(e);
    }
    ev.sort_by(|a, b| {
        a.time.total_cmp(&b.time).then(a.kind.cmp(&b.kind)).then((a.person as u8).cmp(&(b.person as u8)))
    });
    EventsFile {
        version: 1,
        take: take.to_string(),
        duration: plan.duration,
        persons: Persons { main_agent: persons[0].id.clone(), interlocutor: persons[1].id.clone() },
        events: ev,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn long_plan(seed: u64, minutes: f64) -> (SessionPlan, PersonStyle, PersonStyle, ConversationParams) {
        let a = PersonStyle::avatar();
        let b = PersonStyle::interlocutor(seed, 0);
        let params = ConversationParams::default();
        let mut rng = Rng::new(seed);
        let plan = plan_session(minutes * 60.0, [&a, &b], &params, &mut rng);
        (plan, a, b, params)
    }

    fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len() as f64
    }

    #[test]
    fn turn_and_phrase_statistics_match_parameters() {
        let (plan, _, _, params) = long_plan(1, 120.0);
        let full: Vec<f64> = plan
            .phrases
            .iter()
            .filter(|p| !p.backchannel && p.end == p.planned_end && p.end - p.start > 0.41 && p.end - p.start < 5.99)
            .map(|p| p.end - p.start)
            .collect();
        assert!(full.len() > 2000, "{}", full.len());
        let m = mean(&full);
        assert!((m - params.phrase_mean_s).abs() < 0.05, "mean phrase {m}");
        let gaps: Vec<f64> = plan.transitions.iter().filter(|t| !t.interrupted).map(|t| t.gap).collect();
        let g = mean(&gaps);
        assert!((g - params.gap_mean_s).abs() < 0.04, "mean gap {g}");
        assert!(gaps.iter().any(|&g| g < 0.0), "some overlaps");
        let eligible: Vec<&Transition> = plan.transitions.iter().filter(|t| t.eligible).collect();
        let frac = eligible.iter().filter(|t| t.interrupted).count() as f64 / eligible.len() as f64;
        let sd = (params.interruption_prob * (1.0 - params.interruption_prob) / eligible.len() as f64).sqrt();
        assert!((frac - params.interruption_prob).abs() < 4.0 * sd, "interruptions {frac}");
        // Interrupted turns overlap the interrupter's first phrase.
        for &(p, t) in &plan.interruptions {
            assert!(plan.phrases.iter().any(|ph| ph.person == 1 - p && ph.start < t + 1e-9 && t < ph.end + 0.6));
        }
        // Turns alternate and last about phrases_per_turn * (phrase + pause).
        let turn_len: Vec<f64> = plan.turns.iter().map(|t| t.2 - t.1).collect();
        assert!(mean(&turn_len) > 2.5 && mean(&turn_len) < 7.0, "{}", mean(&turn_len));
        for w in plan.turns.windows(2) {
            assert_ne!(w[0].0, w[1].0);
        }
    }

    #[test]
    fn nod_lags_and_probabilities_match_persons() {
        let (plan, a, b, params) = long_plan(2, 120.0);
        for n in &plan.nods {
            let lag = n.onset - n.cause_time;
            assert!(lag >= params.nod_lag_s[0] && lag <= params.nod_lag_s[1], "lag {lag}");
        }
        let lags: Vec<f64> = plan.nods.iter().map(|n| n.onset - n.cause_time).collect();
        let [lo, hi] = params.nod_lag_s;
        assert!((mean(&lags) - 0.5 * (lo + hi)).abs() < 0.05 * (hi - lo), "mean lag {}", mean(&lags));
        for (who, style) in [(0, &a), (1, &b)] {
            let el: Vec<&NodTrigger> = plan.nod_triggers.iter().filter(|t| t.listener == who && t.eligible).collect();
            let frac = el.iter().filter(|t| t.nodded).count() as f64 / el.len() as f64;
            let sd = (style.nod_prob * (1.0 - style.nod_prob) / el.len() as f64).sqrt();
            assert!(el.len() > 300, "{}", el.len());
            assert!((frac - style.nod_prob).abs() < 4.0 * sd, "person {who}: {frac} vs {}", style.nod_prob);
        }
        // Nods of one person never overlap.
        for w in plan.nods.iter().filter(|n| n.person == 0).collect::<Vec<_>>().windows(2) {
            assert!(w[1].onset > w[0].end());
        }
    }

    /// A person's posture shifts never overlap, whatever the mirror lag (at
    /// 4 s a mirror started inside the responder's own shift, 12 times in
    /// 100 min); with no lag every mirror still mirrors its original (it
    /// was drawn first and read a change of 0).
    #[test]
    fn shifts_of_one_person_never_overlap_and_lagless_mirrors_move() {
        let a = PersonStyle::avatar();
        let b = PersonStyle::interlocutor(6, 0);
        for lag in [[4.0, 4.0], [3.0, 3.0], [0.0, 0.0], ConversationParams::default().mirror_lag_s] {
            let params = ConversationParams { mirror_lag_s: lag, ..ConversationParams::default() };
            let plan = plan_session(100.0 * 60.0, [&a, &b], &params, &mut Rng::new(6));
            for who in 0..2 {
                let mine: Vec<&Shift> = plan.shifts.iter().filter(|s| s.person == who).collect();
                for w in mine.windows(2) {
                    assert!(w[1].onset >= w[0].onset + w[0].dur, "lag {lag:?}: person {who} at {}", w[1].onset);
                }
            }
            let mirrors: Vec<&Shift> = plan.shifts.iter().filter(|s| s.mirror_of.is_some()).collect();
            assert!(mirrors.len() > 20, "lag {lag:?}: {} mirrors", mirrors.len());
            assert!(mirrors.iter().all(|s| s.magnitude > 0.0), "lag {lag:?}: a mirror that does not move");
            // Every mirror's original is still there.
            for m in &mirrors {
                assert!(plan.shifts.iter().any(|o| o.person != m.person && Some(o.onset) == m.mirror_of));
            }
            let kept = plan.mirror_triggers.iter().filter(|t| t.mirrored).count();
            assert_eq!(kept, mirrors.len(), "lag {lag:?}: the triggers count the mirrors kept");
        }
    }

    #[test]
    fn mirror_probabilities_and_lags() {
        let (plan, a, b, params) = long_plan(3, 300.0);
        for (who, style) in [(0, &a), (1, &b)] {
            let tr: Vec<&MirrorTrigger> = plan.mirror_triggers.iter().filter(|t| t.responder == who).collect();
            let frac = tr.iter().filter(|t| t.mirrored).count() as f64 / tr.len() as f64;
            let sd = (style.mirror_prob * (1.0 - style.mirror_prob) / tr.len() as f64).sqrt();
            assert!(tr.len() > 200, "{}", tr.len());
            assert!((frac - style.mirror_prob).abs() < 4.0 * sd, "person {who}: {frac} vs {}", style.mirror_prob);
        }
        let mut clear = 0;
        let mut total = 0;
        for s in plan.shifts.iter().filter(|s| s.mirror_of.is_some()) {
            let lag = s.onset - s.mirror_of.unwrap_or(0.0);
            assert!(lag >= params.mirror_lag_s[0] && lag <= params.mirror_lag_s[1]);
            if s.person == 0 {
                total += 1;
                if s.magnitude >= 3.5 {
                    clear += 1;
                }
                // The mirror leans to the opposite side (mirror image).
                let orig = plan.shifts.iter().find(|o| o.person == 1 && Some(o.onset) == s.mirror_of).unwrap();
                let prev_other = plan
                    .shifts
                    .iter()
                    .rfind(|o| o.person == 1 && o.onset < orig.onset)
                    .map(|o| o.target)
                    .unwrap_or([0.0; 3]);
                let d_other = orig.target[2] - prev_other[2];
                let prev_self = plan
                    .shifts
                    .iter()
                    .rfind(|o| o.person == 0 && o.onset < s.onset)
                    .map(|o| o.target)
                    .unwrap_or([0.0; 3]);
                let d_self = s.target[2] - prev_self[2];
                assert!(d_self * d_other <= 1e-9, "side lean must be mirrored: {d_self} vs {d_other}");
            }
        }
        assert!(clear as f64 > 0.9 * total as f64, "{clear} of {total} avatar mirrors are clear");
        // Transitions of one person never overlap.
        for who in 0..2 {
            let mine: Vec<&Shift> = plan.shifts.iter().filter(|s| s.person == who).collect();
            for w in mine.windows(2) {
                assert!(w[1].onset >= w[0].onset + w[0].dur, "{:?} {:?}", w[0], w[1]);
            }
        }
    }

    #[test]
    fn backchannels_follow_phrase_ends_and_events_are_consistent() {
        let (plan, a, b, _) = long_plan(4, 30.0);
        let ev = events_of(&plan, "t", [&a, &b]);
        ev.validate().unwrap();
        let bcs: Vec<&Event> = ev.events.iter().filter(|e| e.kind == EventType::Backchannel).collect();
        assert!(bcs.len() > 50);
        for e in &bcs {
            let lag = e.time - e.cause_time.unwrap();
            assert!((0.05..=0.3).contains(&lag), "{lag}");
        }
        for w in ev.events.windows(2) {
            assert!(w[0].time <= w[1].time);
        }
        let nods = ev.of(Role::MainAgent, EventType::Nod).count();
        assert_eq!(nods, plan.nods.iter().filter(|n| n.person == 0).count());
        assert!(ev.of(Role::MainAgent, EventType::Beat).count() > 100);
        assert!(ev.events.iter().any(|e| e.kind == EventType::Exclamation));
        // Every nod is caused by a phrase-final accent or exclamation of the other.
        for n in ev.events.iter().filter(|e| e.kind == EventType::Nod) {
            let c = n.cause_time.unwrap();
            assert!(ev.events.iter().any(|e| e.person == n.person.other()
                && matches!(e.kind, EventType::PhraseFinalAccent | EventType::Exclamation)
                && (e.time - c).abs() < 1e-12));
        }
    }

    /// Spontaneous (not mirrored) shifts of person `who`, and how many of
    /// them start 0-0.3 s into one of the person's own turns.
    fn spontaneous_at_turns(plan: &SessionPlan, who: usize) -> (usize, usize) {
        let sp: Vec<&Shift> = plan.shifts.iter().filter(|s| s.person == who && s.mirror_of.is_none()).collect();
        let at = sp
            .iter()
            .filter(|s| plan.turns.iter().any(|t| t.0 == who && s.onset >= t.1 && s.onset <= t.1 + 0.3))
            .count();
        (sp.len(), at)
    }

    #[test]
    fn turn_locked_shifts_start_with_own_turns_at_the_same_rate() {
        let a = PersonStyle::avatar();
        let b = PersonStyle::interlocutor(6, 0);
        let plan_at = |f: f64| {
            let params = ConversationParams { turn_shift_fraction: f, ..ConversationParams::default() };
            plan_session(300.0 * 60.0, [&a, &b], &params, &mut Rng::new(6))
        };
        let (free, locked, half) = (plan_at(0.0), plan_at(1.0), plan_at(0.5));
        for (who, style) in [(0, &a), (1, &b)] {
            let (n0, at0) = spontaneous_at_turns(&free, who);
            let (n1, at1) = spontaneous_at_turns(&locked, who);
            let (nh, ath) = spontaneous_at_turns(&half, who);
            // At random times a few fall on a turn's first 0.3 s by chance;
            // locked, every one does; half locked, about half.
            assert!((at0 as f64) < 0.1 * n0 as f64, "person {who}: {at0} of {n0} at turns by chance");
            assert_eq!(at1, n1, "person {who}: every turn-locked shift starts with a turn");
            let fh = ath as f64 / nh as f64;
            assert!((0.4..0.65).contains(&fh), "person {who}: {ath} of {nh} at turns at fraction 0.5");
            // The rate stays the person's (the 3.5 s spacing thins both alike).
            let per_min = style.posture_shifts_per_min * 300.0;
            for n in [n0, n1, nh] {
                assert!((n as f64 - per_min).abs() < 0.25 * per_min, "person {who}: {n} shifts against {per_min}");
            }
            assert!((n1 as f64 - n0 as f64).abs() < 0.2 * n0 as f64, "person {who}: {n1} locked against {n0}");
        }
        // Mirrors follow the locked shifts as they follow the others.
        assert!(locked.shifts.iter().any(|s| s.person == 0 && s.mirror_of.is_some()));
    }

    #[test]
    fn turn_shift_fraction_reads_as_zero_from_older_configs_and_is_a_probability() {
        // Left out at 0, so a default config reads as an older one.
        let v = serde_json::to_value(ConversationParams::default()).unwrap();
        assert!(v.get("turn_shift_fraction").is_none(), "left out at 0: {v}");
        let set = ConversationParams { turn_shift_fraction: 0.25, ..ConversationParams::default() };
        let w = serde_json::to_value(&set).unwrap();
        assert_eq!(serde_json::from_value::<ConversationParams>(w).unwrap(), set);
        let back: ConversationParams = serde_json::from_value(v).unwrap();
        assert_eq!(back, ConversationParams::default());
        for f in [-0.1, 1.5, f64::NAN] {
            let p = ConversationParams { turn_shift_fraction: f, ..ConversationParams::default() };
            assert!(p.validate().unwrap_err().contains("turn_shift_fraction"), "{f}");
        }
        let p = ConversationParams { turn_shift_fraction: 1.0, ..ConversationParams::default() };
        p.validate().unwrap();
    }

    #[test]
    fn params_validation() {
        ConversationParams::default().validate().unwrap();
        let p = ConversationParams { nod_lag_s: [0.6, 0.2], ..ConversationParams::default() };
        assert!(p.validate().unwrap_err().contains("nod_lag_s"));
        let p = ConversationParams { accent_prob: 2.0, ..ConversationParams::default() };
        assert!(p.validate().is_err());
    }
}
