//! The ground-truth events file of a session (`<take>_events.json` in a
//! dataset, `events.json` in a feature session).
//!
//! ```json
//! {"version": 1, "take": "synth_000", "duration": 120.0,
//!  "persons": {"main-agent": "avatar", "interloctr": "interlocutor_1"},
//!  "events": [
//!    {"time": 12.41, "end": 13.2, "person": "main-agent", "type": "nod",
//!     "cause": "interlocutor", "cause_time": 12.05,
//!     "joints": ["neck", "head"], "magnitude": 15.2}
//!  ]}
//! ```
//!
//! Times are seconds from the start of the take. `person` is the role whose
//! behaviour the event is (`main-agent` = the avatar, `interloctr` = the
//! interlocutor); `cause` says whether the event was caused by the person's
//! own speech or behaviour (`own`) or by the other person (`interlocutor`),
//! in which case `cause_time` is the time of the causing event of the other
//! person. `joints` lists the model joints the event moves (empty for vocal
//! events). `magnitude` is the peak rotation in degrees for motion events,
//! the accent strength in `[0, 1]` for accents and the loudness in dB
//! relative to the person's normal level for phrases and backchannels.
//! Readers ignore keys they do not know.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, FileKind};
use crate::skeleton::MODEL_JOINTS;

/// The kinds of planted events.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventType {
    /// A turn: the person holds the floor from `time` to `end`.
    Turn,
    /// An inter-pausal unit of speech from `time` to `end`.
    Phrase,
    /// A pitch accent inside a phrase (not phrase-final).
    PitchAccent,
    /// The accent that ends a phrase.
    PhraseFinalAccent,
    /// An exclamation: a strong, high phrase-final accent.
    Exclamation,
    /// A listener's short vocal response ("mm-hmm") near the other's phrase end.
    Backchannel,
    /// A turn started while the other person was still speaking and cutting them off.
    Interruption,
    /// A beat gesture of the wrists and elbows on a pitch accent.
    Beat,
    /// A small head movement on a pitch accent.
    HeadEmphasis,
    /// A head nod.
    Nod,
    /// A posture shift of the torso (a mirror of the other's when caused by them).
    PostureShift,
}

impl EventType {
    /// Every event type, in declaration order.
    pub const ALL: [EventType; 11] = [
        EventType::Turn,
        EventType::Phrase,
        EventType::PitchAccent,
        EventType::PhraseFinalAccent,
        EventType::Exclamation,
        EventType::Backchannel,
        EventType::Interruption,
        EventType::Beat,
        EventType::HeadEmphasis,
        EventType::Nod,
        EventType::PostureShift,
    ];

    /// The name as events files spell it (`posture_shift`).
    pub fn name(self) -> &'static str {
        match self {
            EventType::Turn => "turn",
            EventType::Phrase => "phrase",
            EventType::PitchAccent => "pitch_accent",
            EventType::PhraseFinalAccent => "phrase_final_accent",
            EventType::Exclamation => "exclamation",
            EventType::Backchannel => "backchannel",
            EventType::Interruption => "interruption",
            EventType::Beat => "beat",
            EventType::HeadEmphasis => "head_emphasis",
            EventType::Nod => "nod",
            EventType::PostureShift => "posture_shift",
        }
    }
}

/// The two roles of a dyadic take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Role {
    /// The avatar (`main-agent` in the GENEA layout).
    #[serde(rename = "main-agent")]
    MainAgent,
    /// The interlocutor (`interloctr` in the GENEA layout).
    #[serde(rename = "interloctr")]
    Interlocutor,
}

impl Role {
    /// The file-name suffix of the role (`main-agent`, `interloctr`).
    pub fn suffix(self) -> &'static str {
        match self {
            Role::MainAgent => "main-agent",
            Role::Interlocutor => "interloctr",
        }
    }

    /// The other role.
    pub fn other(self) -> Role {
        match self {
            Role::MainAgent => Role::Interlocutor,
            Role::Interlocutor => Role::MainAgent,
        }
    }
}

/// What caused an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The person's own speech or behaviour.
    Own,
    /// The other person.
    Interlocutor,
}

/// One planted event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Onset, seconds.
    pub time: f64,
    /// End, seconds, for events with a duration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<f64>,
    /// Whose behaviour this is.
    pub person: Role,
    /// What kind of event.
    #[serde(rename = "type")]
    pub kind: EventType,
    /// Own or caused by the other person.
    pub cause: Cause,
    /// Time of the causing event of the other person.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cause_time: Option<f64>,
    /// Model joints the event moves.
    #[serde(default)]
    pub joints: Vec<String>,
    /// Size of the event (see the module documentation for units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub magnitude: Option<f64>,
}

/// The persons of a take.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Persons {
    /// Identifier of the avatar person.
    #[serde(rename = "main-agent")]
    pub main_agent: String,
    /// Identifier of the interlocutor.
    #[serde(rename = "interloctr")]
    pub interlocutor: String,
}

/// A take's events file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventsFile {
    /// Schema version, 1.
    pub version: u32,
    /// The take's name.
    pub take: String,
    /// Duration of the take, seconds.
    pub duration: f64,
    /// Who is who.
    pub persons: Persons,
    /// Events in the file's order: `dram synth` writes them by time; a
    /// file need not be sorted (readers that need an order sort them).
    pub events: Vec<Event>,
}

impl EventsFile {
    /// Checks version, finite times inside the take (ends not before their
    /// times), and joint names; the events need not be in time order.
    pub fn validate(&self) -> Result<(), DataError> {
        let bad = |m: String| Err(DataError::format(FileKind::Json, None, m));
        if self.version != 1 {
            return bad(format!("events version {} (expected 1)", self.version));
        }
        if !(self.duration.is_finite() && self.duration >= 0.0) {
            return bad(format!("duration {} is not a non-negative number", self.duration));
        }
        let slack = 1.0;
        for (i, e) in self.events.iter().enumerate() {
            let ok = |t: f64| t.is_finite() && t >= -slack && t <= self.duration + slack;
            if !ok(e.time) {
                return bad(format!("events[{i}].time {} is outside the take", e.time));
            }
            if let Some(end) = e.end
                && !(ok(end) && end >= e.time)
            {
                return bad(format!("events[{i}].end {end} is before its time or outside the take"));
            }
            if let Some(c) = e.cause_time
                && !ok(c)
            {
                return bad(format!("events[{i}].cause_time {c} is outside the take"));
            }
            if let Some(m) = e.magnitude
                && !m.is_finite()
            {
                return bad(format!("events[{i}].magnitude is not finite"));
            }
            if let Some(j) = e.joints.iter().find(|j| !MODEL_JOINTS.contains(&j.as_str())) {
                return bad(format!("events[{i}].joints: '{j}' is not a model joint"));
            }
        }
        Ok(())
    }

    /// Events of one person and type.
    pub fn of(&self, person: Role, kind: EventType) -> impl Iterator<Item = &Event> {
        self.events.iter().filter(move |e| e.person == person && e.kind == kind)
    }
}

/// Parses and validates an events file.
pub fn parse(bytes: &[u8]) -> Result<EventsFile, DataError> {
    let f: EventsFile =
        serde_json::from_slice(bytes).map_err(|e| DataError::format(FileKind::Json, Some(e.line()), e.to_string()))?;
    f.validate()?;
    Ok(f)
}

/// Reads and validates an events file.
pub fn read(path: &Path) -> Result<EventsFile, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse(&bytes).map_err(|e| e.at(path))
}

/// Writes an events file atomically (validated first).
pub fn write(path: &Path, f: &EventsFile) -> Result<(), DataError> {
    f.validate().map_err(|e| e.at(path))?;
    let text = serde_json::to_vec_pretty(f).map_err(|e| DataError::invalid_at(path, e.to_string()))?;
    crate::atomic::write_bytes(path, &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `name` is the serde spelling of every type, `ALL` lists each once,
    /// and a name reads back as its type.
    #[test]
    fn event_type_names_are_the_files_spelling() {
        for t in EventType::ALL {
            assert_eq!(serde_json::to_value(t).unwrap(), serde_json::Value::String(t.name().into()));
            let back: EventType = serde_json::from_value(serde_json::Value::String(t.name().into())).unwrap();
            assert_eq!(back, t);
        }
        let mut all = EventType::ALL.to_vec();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), EventType::ALL.len());
    }

    fn sample() -> EventsFile {
        EventsFile {
            version: 1,
            take: "t".into(),
            duration: 10.0,
            persons: Persons { main_agent: "avatar".into(), interlocutor: "i0".into() },
            events: vec![Event {
                time: 1.5,
                end: Some(2.0),
                person: Role::MainAgent,
                kind: EventType::Nod,
                cause: Cause::Interlocutor,
                cause_time: Some(1.1),
                joints: vec!["neck".into(), "head".into()],
                magnitude: Some(14.0),
            }],
        }
    }

    #[test]
    fn json_schema_names() {
        let text = serde_json::to_string(&sample()).unwrap();
        assert!(text.contains("\"person\":\"main-agent\""));
        assert!(text.contains("\"type\":\"nod\""));
        assert!(text.contains("\"cause\":\"interlocutor\""));
        assert!(text.contains("\"main-agent\":\"avatar\""));
        let back = parse(text.as_bytes()).unwrap();
        assert_eq!(back, sample());
        assert_eq!(back.of(Role::MainAgent, EventType::Nod).count(), 1);
        assert_eq!(Role::MainAgent.other().suffix(), "interloctr");
    }

    #[test]
    fn unknown_keys_are_ignored_and_bad_values_rejected() {
        let mut v: serde_json::Value = serde_json::to_value(sample()).unwrap();
        v["extra"] = serde_json::json!(3);
        v["events"][0]["note"] = serde_json::json!("x");
        assert!(parse(v.to_string().as_bytes()).is_ok());
        let mut s = sample();
        s.events[0].time = 50.0;
        assert!(s.validate().unwrap_err().to_string().contains("events[0].time"));
        let mut s = sample();
        s.events[0].joints.push("tail".into());
        assert!(s.validate().unwrap_err().to_string().contains("tail"));
        let mut s = sample();
        s.events[0].end = Some(1.0);
        assert!(s.validate().is_err());
        let e = parse(b"{\"version\": 1,\n \"take\": 3}").unwrap_err();
        assert_eq!(e.line(), Some(2));
    }
}
