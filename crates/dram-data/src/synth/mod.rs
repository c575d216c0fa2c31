//! The synthetic dyadic conversation generator: the embedded default data of
//! dram and our ground truth for "does the avatar react?".
//!
//! One avatar person (the same in every session, with a personal style:
//! preferred hand, gesture size, pitch, reactivity, see
//! [`PersonStyle::avatar`]) talks with several interlocutors, each with their
//! own style ([`PersonStyle::interlocutor`], drawn from
//! [`SynthConfig::interlocutor_seed`], by default the master seed); session
//! `i` has interlocutor `i % interlocutors`. Held-out sessions of one seed
//! therefore share the training interlocutors; a test on new people needs
//! another interlocutor seed.
//!
//! - **Turn-taking** ([`ConversationParams`]): turns of a geometric number of
//!   phrases (log-normal durations) separated by short pauses; gaps between
//!   turns are normal around 200 ms, negative gaps are overlaps; the next
//!   speaker sometimes interrupts, cutting the current phrase short;
//!   listeners backchannel ("mm-hmm") 50-300 ms after the speaker's
//!   within-turn phrase ends.
//! - **Audio** per person at 16 kHz: a source-filter voice with the person's
//!   pitch, declination, pitch accents, syllable-rate amplitude modulation,
//!   gliding vowel formants and fricative/plosive noise bursts; each
//!   microphone also picks up the other voice (crosstalk, 4 ms later) and
//!   room noise.
//! - **Motion** per person at 90 fps (BVH on the person's skeleton):
//!   intrapersonal behaviour (beat gestures of the dominant wrist and elbow
//!   on own pitch accents, gesture space and size following loudness, head
//!   emphasis on accents, hands resting in silence, breathing, sway) and
//!   interpersonal behaviour (head nods 270-330 ms after the other's
//!   phrase-final accents or exclamations heard while silent, the nod
//!   going on if the person then takes the turn, and mirrored
//!   posture shifts 0.9-1.1 s after the other's, each with the person's own
//!   probability; the lags are [`ConversationParams::nod_lag_s`] and
//!   [`ConversationParams::mirror_lag_s`], `dram synth --nod-lag
//!   --mirror-lag`). The avatar's nods are 15 degrees of head pitch and its
//!   mirrors a torso shift of several degrees, strong enough to learn. The
//!   spontaneous shifts that get mirrored come at random times by default,
//!   or, for a share [`ConversationParams::turn_shift_fraction`] of them
//!   (`dram synth --turn-shifts`), with the person's own turns.
//! - **Events** per session: every planted event with its time, type, cause
//!   and joints ([`crate::events`]).
//!
//! Output, in the GENEA 2023 layout: `<take>_main-agent.bvh/.wav`,
//! `<take>_interloctr.bvh/.wav`, `<take>_events.json` for each session, plus
//! `manifest.json`, `persons.json` and `synth.json`. The directory is built
//! under a temporary name and renamed when complete. Output is bit-identical
//! for a seed.

mod motion;
mod persons;
mod plan;
mod voice;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::json;

use crate::atomic::StagingDir;
use crate::bvh::BvhWriter;
use crate::error::DataError;
use crate::events::{self, EventsFile};
use crate::manifest::{Take, manifest_json, valid_take_name};
use crate::retarget::{ModelBvhOptions, model_hierarchy};
use crate::rng::Rng;
use crate::skeleton::Skeleton;
use crate::wav::MonoWriter;

pub use persons::PersonStyle;
pub use plan::ConversationParams;

/// Generator configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthConfig {
    /// Master seed.
    pub seed: u64,
    /// Seed of the interlocutors' styles (`None`: the master seed). The same
    /// interlocutor seed with another master seed gives new conversations
    /// with the same people; another interlocutor seed gives new people.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interlocutor_seed: Option<u64>,
    /// Number of sessions.
    pub sessions: usize,
    /// Minutes per session.
    pub minutes: f64,
    /// Number of distinct interlocutors.
    pub interlocutors: usize,
    /// Motion frame rate.
    pub fps: f64,
    /// Audio sample rate.
    pub sample_rate: u32,
    /// The avatar's style.
    pub avatar: PersonStyle,
    /// Conversation parameters.
    pub conversation: ConversationParams,
    /// Take names are `<prefix>_000`, `<prefix>_001`, ...
    pub take_prefix: String,
    /// Decimals of BVH values.
    pub bvh_decimals: usize,
    /// Replace an existing output directory.
    pub overwrite: bool,
}

impl Default for SynthConfig {
    /// A quick demo: 8 sessions of 2 minutes with 4 interlocutors, 90 fps,
    /// 16 kHz, seed 0.
    fn default() -> Self {
        SynthConfig {
            seed: 0,
            interlocutor_seed: None,
            sessions: 8,
            minutes: 2.0,
            interlocutors: 4,
            fps: 90.0,
            sample_rate: 16000,
            avatar: PersonStyle::avatar(),
            conversation: ConversationParams::default(),
            take_prefix: "synth".into(),
            bvh_decimals: 4,
            overwrite: false,
        }
    }
}

/// The most frames a synthetic session may have (4.2 M: 13 h at 90 fps).
pub const MAX_SESSION_FRAMES: usize = 1 << 22;

impl SynthConfig {
    /// Checks every setting.
    pub fn validate(&self) -> Result<(), DataError> {
        let c = |m: String| DataError::config(m);
        if self.sessions == 0 || self.sessions > 100_000 {
            return Err(c(format!("sessions = {} must be in 1..=100000", self.sessions)));
        }
        if !(self.minutes.is_finite() && self.minutes >= 0.05 && self.minutes <= 600.0) {
            return Err(c(format!("minutes = {} must be in [0.05, 600]", self.minutes)));
        }
        // Every interlocutor's style is drawn up front: 10^12 asked for
        // 200 TB and aborted.
        if self.interlocutors == 0 || self.interlocutors > 100_000 {
            return Err(c(format!("interlocutors = {} must be in 1..=100000", self.interlocutors)));
        }
        if !(self.fps.is_finite() && self.fps >= 1.0 && self.fps <= 1000.0) {
            return Err(c(format!("fps = {} must be in [1, 1000]", self.fps)));
        }
        if !(8000..=192_000).contains(&self.sample_rate) {
            return Err(c(format!("sample_rate = {} must be in 8000..=192000", self.sample_rate)));
        }
        // A session's motion is rendered in memory (~700 bytes a frame), and
        // a WAV's data is at most 4 GiB (16-bit samples).
        let seconds = self.minutes * 60.0;
        let frames = seconds * self.fps;
        if frames > MAX_SESSION_FRAMES as f64 {
            return Err(c(format!(
                "minutes = {} at fps = {} is {frames:.0} frames a session, more than {MAX_SESSION_FRAMES}",
                self.minutes, self.fps
            )));
        }
        let wav_bytes = seconds * self.sample_rate as f64 * 2.0;
        if wav_bytes > (u32::MAX - 64) as f64 {
            return Err(c(format!(
                "minutes = {} at sample_rate = {} is a WAV of {wav_bytes:.0} bytes, past the format's 4 GiB",
                self.minutes, self.sample_rate
            )));
        }
        if self.bvh_decimals > 9 {
            return Err(c("bvh_decimals must be at most 9".into()));
        }
        if !valid_take_name(&self.take_prefix) {
            return Err(c(format!("take prefix '{}' is not a safe file name", self.take_prefix)));
        }
        self.avatar.validate().map_err(c)?;
        self.conversation.validate().map_err(c)?;
        Ok(())
    }

    /// The avatar and the interlocutors of this configuration.
    pub fn persons(&self) -> (PersonStyle, Vec<PersonStyle>) {
        let seed = self.interlocutor_seed.unwrap_or(self.seed);
        let others = (0..self.interlocutors).map(|i| PersonStyle::interlocutor(seed, i)).collect();
        (self.avatar.clone(), others)
    }

    /// The name of session `i`.
    pub fn take_name(&self, i: usize) -> String {
        format!("{}_{:03}", self.take_prefix, i)
    }
}

/// What [`generate`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthReport {
    /// The output directory.
    pub output: PathBuf,
    /// Take names in order.
    pub takes: Vec<String>,
    /// Seconds of conversation in total.
    pub seconds: f64,
    /// Number of planted events by type name, over all sessions.
    pub events: BTreeMap<String, usize>,
}

/// One generated session in memory (motion and events; audio is streamed).
struct SessionOut {
    take: String,
    events: EventsFile,
}

const ROOT_HEIGHT_CM: f64 = 95.0;
const SPINE_ABOVE_HIPS_CM: f64 = 8.0;

/// Identity below 0.7, then a tanh knee that never reaches 1.
fn soft_clip(x: f64) -> f64 {
    let a = x.abs();
    if a <= 0.7 { x } else { x.signum() * (0.7 + 0.3 * ((a - 0.7) / 0.3).tanh()) }
}

fn io_err(path: &Path, e: std::io::Error) -> DataError {
    DataError::io(path, e)
}

fn write_bvh(
    path: &Path,
    style: &PersonStyle,
    motion: &motion::Motion,
    fps: f64,
    decimals: usize,
) -> Result<(), DataError> {
    let skel = Skeleton::reference_scaled(style.height_scale);
    let opts = ModelBvhOptions {
        root_name: "hips".into(),
        root_position: [0.0, ROOT_HEIGHT_CM * style.height_scale, 0.0],
        spine_offset: [0.0, SPINE_ABOVE_HIPS_CM * style.height_scale, 0.0],
    };
    let joints = model_hierarchy(&skel, &opts)?;
    let f = File::create(path).map_err(|e| io_err(path, e))?;
    let mut w = BvhWriter::new(BufWriter::with_capacity(1 << 16, f), &joints, motion.frames, 1.0 / fps, decimals)
        .map_err(|e| io_err(path, e))?;
    let c = 3 + 3 * motion::BVH_JOINTS;
    let mut row = vec![0.0f64; c];
    for t in 0..motion.frames {
        for (r, v) in row.iter_mut().zip(&motion.bvh_rows[t * c..(t + 1) * c]) {
            *r = *v as f64;
        }
        w.frame(&row).map_err(|e| io_err(path, e))?;
    }
    w.finish().map_err(|e| io_err(path, e))?;
    Ok(())
}

fn write_audio(
    dir: &Path,
    take: &str,
    plan: &plan::SessionPlan,
    styles: [&PersonStyle; 2],
    cfg: &SynthConfig,
    index: usize,
) -> Result<(), DataError> {
    let sr = cfg.sample_rate;
    let total = (plan.duration * sr as f64).round() as usize;
    let paths = [dir.join(format!("{take}_main-agent.wav")), dir.join(format!("{take}_interloctr.wav"))];
    let mut writers = [MonoWriter::create(&paths[0], sr)?, MonoWriter::create(&paths[1], sr)?];
    let mut voices = [
        voice::Voice::new(plan, 0, styles[0], sr, Rng::stream(cfg.seed, 0xB0_0000 + 2 * index as u64)),
        voice::Voice::new(plan, 1, styles[1], sr, Rng::stream(cfg.seed, 0xB0_0001 + 2 * index as u64)),
    ];
    let mut room = Rng::stream(cfg.seed, 0xC0_0000 + index as u64);
    let level = 10f64.powf(cfg.conversation.room_noise_db / 20.0);
    let cross = cfg.conversation.crosstalk;
    let delay = ((0.004 * sr as f64).round() as usize).max(1);
    const CHUNK: usize = 4096;
    let mut clean = [vec![0.0f32; delay + CHUNK], vec![0.0f32; delay + CHUNK]];
    let mut mic = vec![0.0f32; CHUNK];
    let mut lp = [0.0f64; 2];
    let mut done = 0usize;
    while done < total {
        let n = CHUNK.min(total - done);
        // clean[p][..delay] holds the last `delay` samples of the previous chunk.
        for p in 0..2 {
            voices[p].render(&mut clean[p][delay..delay + n]);
        }
        for p in 0..2 {
            let (own, other) = (&clean[p], &clean[1 - p]);
            for i in 0..n {
                let w = 2.0 * room.uniform() - 1.0;
                lp[p] = 0.97 * lp[p] + 0.03 * w;
                let noise = level * (lp[p] / 0.0712 * 0.9 + 0.3 * w / 0.577);
                mic[i] = soft_clip(own[delay + i] as f64 + cross * other[i] as f64 + noise) as f32;
            }
            writers[p].write(&mic[..n])?;
        }
        for buf in &mut clean {
            buf.copy_within(n..n + delay, 0);
        }
        done += n;
    }
    let [w0, w1] = writers;
    w0.finish()?;
    w1.finish()?;
    Ok(())
}

fn generate_session(
    dir: &Path,
    cfg: &SynthConfig,
    index: usize,
    avatar: &PersonStyle,
    other: &PersonStyle,
) -> Result<SessionOut, DataError> {
    let take = cfg.take_name(index);
    let duration = cfg.minutes * 60.0;
    let styles = [avatar, other];
    let mut rng = Rng::stream(cfg.seed, 0x5E_0000 + index as u64);
    let plan = plan::plan_session(duration, styles, &cfg.conversation, &mut rng);
    let frames = (duration * cfg.fps).round() as usize;
    for (p, suffix) in [(0usize, "main-agent"), (1, "interloctr")] {
        let mut mrng = Rng::stream(cfg.seed, 0xA0_0000 + 2 * index as u64 + p as u64);
        let root = [0.0, ROOT_HEIGHT_CM * styles[p].height_scale, 0.0];
        let m = motion::render_motion(&plan, p, styles[p], cfg.fps, frames, root, &mut mrng);
        write_bvh(&dir.join(format!("{take}_{suffix}.bvh")), styles[p], &m, cfg.fps, cfg.bvh_decimals)?;
    }
    write_audio(dir, &take, &plan, styles, cfg, index)?;
    let ev = plan::events_of(&plan, &take, styles);
    events::write(&dir.join(format!("{take}_events.json")), &ev)?;
    Ok(SessionOut { take, events: ev })
}

/// Generates the dataset into `out_dir` (see the module documentation).
pub fn generate(cfg: &SynthConfig, out_dir: &Path) -> Result<SynthReport, DataError> {
    cfg.validate()?;
    let staging = StagingDir::new(out_dir, cfg.overwrite)?;
    let (avatar, others) = cfg.persons();
    let mut takes = Vec::new();
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut manifest = Vec::new();
    for i in 0..cfg.sessions {
        let other = &others[i % others.len()];
        let s = generate_session(staging.path(), cfg, i, &avatar, other)?;
        for e in &s.events.events {
            let name =
                serde_json::to_value(e.kind).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
            *counts.entry(name).or_default() += 1;
        }
        let base = out_dir;
        manifest.push(Take {
            name: s.take.clone(),
            avatar_bvh: base.join(format!("{}_main-agent.bvh", s.take)),
            avatar_wav: base.join(format!("{}_main-agent.wav", s.take)),
            avatar_wav_channel: None,
            human_bvh: base.join(format!("{}_interloctr.bvh", s.take)),
            human_wav: base.join(format!("{}_interloctr.wav", s.take)),
            human_wav_channel: None,
            events: Some(base.join(format!("{}_events.json", s.take))),
        });
        takes.push(s.take);
    }
    let write_json = |name: &str, v: &serde_json::Value| -> Result<(), DataError> {
        let p = staging.path().join(name);
        let text = serde_json::to_vec_pretty(v).map_err(|e| DataError::invalid(e.to_string()))?;
        std::fs::write(&p, text).map_err(|e| io_err(&p, e))
    };
    let m = manifest_json(&manifest, out_dir)?;
    let mp = staging.path().join("manifest.json");
    std::fs::write(&mp, m).map_err(|e| io_err(&mp, e))?;
    let sessions: Vec<serde_json::Value> = takes
        .iter()
        .enumerate()
        .map(|(i, t)| json!({"take": t, "interlocutor": others[i % others.len()].id}))
        .collect();
    write_json("persons.json", &json!({"avatar": avatar, "interlocutors": others, "sessions": sessions}))?;
    write_json("synth.json", &json!({"generator": "dram-data synth", "version": 1, "config": cfg}))?;
    staging.commit(cfg.overwrite)?;
    Ok(SynthReport {
        output: out_dir.to_path_buf(),
        seconds: cfg.sessions as f64 * cfg.minutes * 60.0,
        takes,
        events: counts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(p: &Path) -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    }

    /// Settings that ask for more than a machine holds are refused by
    /// name before anything is drawn or written.
    #[test]
    fn validate_refuses_sizes_past_memory_and_the_wav_format() {
        let base = SynthConfig::default();
        let err = |cfg: SynthConfig| cfg.validate().unwrap_err().to_string();
        let e = err(SynthConfig { interlocutors: 1_000_000_000_000, ..base.clone() });
        assert!(e.contains("interlocutors = 1000000000000 must be in 1..=100000"), "{e}");
        assert!(err(SynthConfig { interlocutors: 0, ..base.clone() }).contains("interlocutors = 0"));
        let e = err(SynthConfig { minutes: 600.0, fps: 1000.0, ..base.clone() });
        assert!(e.contains("36000000 frames a session, more than 4194304"), "{e}");
        let e = err(SynthConfig { minutes: 600.0, sample_rate: 96_000, ..base.clone() });
        assert!(e.contains("past the format's 4 GiB"), "{e}");
        // The largest of each still validates.
        SynthConfig { interlocutors: 100_000, ..base.clone() }.validate().unwrap();
        SynthConfig { minutes: 600.0, fps: 90.0, sample_rate: 48_000, ..base }.validate().unwrap();
    }

    #[test]
    fn interlocutor_seed_keeps_the_people_and_changes_the_conversations() {
        let base = SynthConfig { seed: 4, sessions: 2, minutes: 0.05, interlocutors: 2, ..SynthConfig::default() };
        let same_people = SynthConfig { seed: 5, interlocutor_seed: Some(4), ..base.clone() };
        let new_people = SynthConfig { seed: 4, interlocutor_seed: Some(6), ..base.clone() };
        assert_eq!(base.persons(), same_people.persons());
        assert_ne!(base.persons().1, new_people.persons().1);
        assert_eq!(base.persons().0, new_people.persons().0, "the avatar never changes");
        assert_eq!(SynthConfig { interlocutor_seed: Some(4), ..base.clone() }.persons(), base.persons());

        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("a"), d.path().join("b"));
        generate(&base, &a).unwrap();
        generate(&same_people, &b).unwrap();
        let (pa, pb) = (read(&a.join("persons.json")), read(&b.join("persons.json")));
        assert_eq!(pa["interlocutors"], pb["interlocutors"]);
        let bvh = |dir: &Path| std::fs::read(dir.join("synth_000_interloctr.bvh")).unwrap();
        assert_ne!(bvh(&a), bvh(&b), "another master seed gives another conversation");
        // The default writes synth.json as before (no interlocutor_seed key).
        assert!(read(&a.join("synth.json"))["config"].get("interlocutor_seed").is_none());
        assert_eq!(read(&b.join("synth.json"))["config"]["interlocutor_seed"], 4);
    }
}
