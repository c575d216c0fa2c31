//! Person styles: the avatar's (fixed, the same in every session) and the
//! interlocutors' (drawn from ranges by the seed).

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

/// Everything that makes one synthetic person themselves. Angles in
/// degrees, probabilities in `[0, 1]`, rates per second or per minute as
/// named.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonStyle {
    /// Identifier (`avatar`, `interlocutor_0`, ...).
    pub id: String,
    /// Dominant hand: right when true.
    pub right_handed: bool,
    /// Bone-length scale of the reference skeleton.
    pub height_scale: f64,
    /// Mean pitch, Hz.
    pub f0_hz: f64,
    /// Size of a full-strength pitch accent, semitones.
    pub pitch_range_st: f64,
    /// Pitch declination within a phrase, semitones per second.
    pub declination_st_per_s: f64,
    /// Syllables per second.
    pub syllable_rate: f64,
    /// Formant frequency scale (vocal-tract length; larger is shorter).
    pub formant_scale: f64,
    /// Aspiration noise relative to the voiced source.
    pub breathiness: f64,
    /// Speech level (linear gain).
    pub loudness: f64,
    /// How many phrases a turn has, relative to the conversation mean.
    pub talkativeness: f64,
    /// Gesture size scale.
    pub gesture_amplitude: f64,
    /// Probability of a beat gesture on an own pitch accent.
    pub beat_prob: f64,
    /// Probability of a head emphasis on an own pitch accent.
    pub head_emphasis_prob: f64,
    /// Probability of nodding after the other's phrase-final accent or
    /// exclamation, when listening.
    pub nod_prob: f64,
    /// Head pitch of a nod, degrees (head and neck together).
    pub nod_amplitude_deg: f64,
    /// Probability of mirroring the other's posture shift.
    pub mirror_prob: f64,
    /// Probability of a vocal backchannel after the other's phrase end.
    pub backchannel_prob: f64,
    /// Spontaneous posture shifts per minute.
    pub posture_shifts_per_min: f64,
    /// Size of a posture shift, degrees.
    pub posture_amplitude_deg: f64,
    /// Breaths per minute.
    pub breaths_per_min: f64,
    /// Body sway, degrees.
    pub sway_deg: f64,
    /// Elbow flexion at rest, degrees.
    pub rest_elbow_deg: f64,
}

impl PersonStyle {
    /// The avatar: right-handed, large gestures, low voice, a reactive
    /// listener (nods 85 % of the time, clear 15-degree nods, mirrors 75 %).
    pub fn avatar() -> Self {
        PersonStyle {
            id: "avatar".into(),
            right_handed: true,
            height_scale: 1.0,
            f0_hz: 118.0,
            pitch_range_st: 4.5,
            declination_st_per_s: 0.8,
            syllable_rate: 4.8,
            formant_scale: 1.0,
            breathiness: 0.12,
            loudness: 1.0,
            talkativeness: 1.0,
            gesture_amplitude: 1.3,
            beat_prob: 0.75,
            head_emphasis_prob: 0.5,
            nod_prob: 0.85,
            nod_amplitude_deg: 15.0,
            mirror_prob: 0.75,
            backchannel_prob: 0.35,
            posture_shifts_per_min: 1.6,
            posture_amplitude_deg: 6.0,
            breaths_per_min: 14.0,
            sway_deg: 1.2,
            rest_elbow_deg: 18.0,
        }
    }

    /// An interlocutor drawn from the seed's stream `index`: each has their
    /// own voice, handedness and gesture size, and is a less reactive
    /// listener than the avatar.
    pub fn interlocutor(seed: u64, index: usize) -> Self {
        let mut r = Rng::stream(seed, 0x1000 + index as u64);
        let high_voice = r.chance(0.5);
        let (f0, formant) = if high_voice {
            (r.range(175.0, 235.0), r.range(1.12, 1.2))
        } else {
            (r.range(95.0, 135.0), r.range(0.95, 1.05))
        };
        PersonStyle {
            id: format!("interlocutor_{index}"),
            right_handed: r.chance(0.8),
            height_scale: if high_voice { r.range(0.9, 1.0) } else { r.range(0.97, 1.08) },
            f0_hz: f0,
            pitch_range_st: r.range(2.5, 5.0),
            declination_st_per_s: r.range(0.5, 1.2),
            syllable_rate: r.range(4.0, 5.8),
            formant_scale: formant,
            breathiness: r.range(0.05, 0.3),
            loudness: r.range(0.75, 1.1),
            talkativeness: r.range(0.7, 1.3),
            gesture_amplitude: r.range(0.4, 1.0),
            beat_prob: r.range(0.3, 0.6),
            head_emphasis_prob: r.range(0.2, 0.5),
            nod_prob: r.range(0.15, 0.45),
            nod_amplitude_deg: r.range(5.0, 10.0),
            mirror_prob: r.range(0.1, 0.35),
            backchannel_prob: r.range(0.15, 0.4),
            posture_shifts_per_min: r.range(1.0, 2.5),
            posture_amplitude_deg: r.range(3.0, 6.0),
            breaths_per_min: r.range(12.0, 18.0),
            sway_deg: r.range(0.6, 1.8),
            rest_elbow_deg: r.range(10.0, 25.0),
        }
    }

    /// Checks every parameter is finite and in a sensible range.
    pub fn validate(&self) -> Result<(), String> {
        let checks: [(&str, f64, f64, f64); 21] = [
            ("height_scale", self.height_scale, 0.5, 2.0),
            ("f0_hz", self.f0_hz, 50.0, 500.0),
            ("pitch_range_st", self.pitch_range_st, 0.0, 12.0),
            ("declination_st_per_s", self.declination_st_per_s, 0.0, 5.0),
            ("syllable_rate", self.syllable_rate, 1.0, 10.0),
            ("formant_scale", self.formant_scale, 0.7, 1.5),
            ("breathiness", self.breathiness, 0.0, 1.0),
            ("loudness", self.loudness, 0.05, 2.0),
            ("talkativeness", self.talkativeness, 0.2, 5.0),
            ("gesture_amplitude", self.gesture_amplitude, 0.0, 3.0),
            ("beat_prob", self.beat_prob, 0.0, 1.0),
            ("head_emphasis_prob", self.head_emphasis_prob, 0.0, 1.0),
            ("nod_prob", self.nod_prob, 0.0, 1.0),
            ("nod_amplitude_deg", self.nod_amplitude_deg, 0.0, 40.0),
            ("mirror_prob", self.mirror_prob, 0.0, 1.0),
            ("backchannel_prob", self.backchannel_prob, 0.0, 1.0),
            ("posture_shifts_per_min", self.posture_shifts_per_min, 0.0, 10.0),
            ("posture_amplitude_deg", self.posture_amplitude_deg, 0.0, 20.0),
            ("breaths_per_min", self.breaths_per_min, 4.0, 40.0),
            ("sway_deg", self.sway_deg, 0.0, 10.0),
            ("rest_elbow_deg", self.rest_elbow_deg, 0.0, 90.0),
        ];
        for (name, v, lo, hi) in checks {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(format!("person '{}': {name} = {v} is outside [{lo}, {hi}]", self.id));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interlocutors_differ_and_are_reproducible() {
        let a = PersonStyle::interlocutor(5, 0);
        let b = PersonStyle::interlocutor(5, 1);
        assert_ne!(a, b);
        assert_eq!(a, PersonStyle::interlocutor(5, 0));
        assert_ne!(a, PersonStyle::interlocutor(6, 0));
        for i in 0..20 {
            let p = PersonStyle::interlocutor(1, i);
            p.validate().unwrap();
            assert!(p.nod_prob < PersonStyle::avatar().nod_prob);
        }
        PersonStyle::avatar().validate().unwrap();
        let mut bad = PersonStyle::avatar();
        bad.nod_prob = 1.5;
        assert!(bad.validate().unwrap_err().contains("nod_prob"));
    }
}
