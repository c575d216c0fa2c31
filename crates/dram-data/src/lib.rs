//! # dram-data: conversation data for DRAM
//!
//! The data layer of dram: the model's skeleton and forward kinematics, our
//! own BVH reader and writer with joint maps and resampling, numpy feature
//! sessions (the MODEL.md on-disk form), a synthetic dyadic conversation
//! generator (the embedded default data and the ground truth for the paper's
//! question "does the avatar react?"), import of recorded datasets into
//! feature sessions, and the paper's APE and PCK metrics.
//!
//! **Layering.** This crate depends on no other dram crate but `dram-audio`,
//! and on that only for its WAV parser (one parser for the files the
//! features are made from and the ones import, the energy featurizer and
//! the renderer read); never on the kernels or the model. Audio features
//! plug in through [`featurize::AudioFeaturizer`]. Its other dependencies
//! are `hound` (WAV writing), `serde` and `serde_json`. Numeric code is plain Rust; randomness
//! comes from our own seeded PRNG ([`rng`]), so outputs are bit-identical for
//! a seed.
//!
//! ## Joints and groups
//!
//! Pose order (`J = 12`, `p = 48`, quaternions `(w, x, y, z)`, local
//! rotations relative to the parent; root translation not modelled):
//!
//! | # | joint | parent | Table-1 group | reported point (FK) |
//! |---|---|---|---|---|
//! | 0 | `spine` | - (root) | Torso | chest origin (mid back) |
//! | 1 | `chest` | spine | Torso | neck origin (base of the neck) |
//! | 2 | `neck` | chest | Neck | head origin (top of the neck) |
//! | 3 | `head` | neck | Head | head end site (crown/forehead) |
//! | 4 | `r_collar` | chest | RArm | right shoulder point |
//! | 5 | `r_shoulder` | r_collar | RArm | right elbow |
//! | 6 | `r_elbow` | r_shoulder | RArm | right wrist |
//! | 7 | `r_wrist` | r_elbow | RWrist | right hand end (about the knuckles) |
//! | 8..11 | `l_collar`, `l_shoulder`, `l_elbow`, `l_wrist` | as right | LArm, LArm, LArm, LWrist | as right |
//!
//! **FK point convention.** Each joint's reported position is the *distal end
//! of the bone it rotates* (the origin of its model child, or an end site for
//! `head` and the wrists), so the rotation of every one of the 12 joints moves
//! at least one reported point: a head nod moves the head point, a wrist
//! flexion moves the hand point. (The origin of `spine` is the fixed model
//! origin and is not reported.) A consequence: the wrist *position* is the
//! `r_elbow` point and counts in RArm; RWrist measures the hand. Our
//! synthetic head and hand tips are slightly off the bone axis so that twists
//! are visible too. See [`skeleton`], [`fk`].
//!
//! Frames: centimetres, Y up, the person faces +Z, +X is the person's left.
//!
//! ## BVH in and out
//!
//! Any BVH skeleton is mapped onto the 12 joints by a joint map (built-in
//! `dram` for our synthetic skeleton, `genea` for GENEA / Talking With Hands,
//! `cmu`, `mixamo`, or a user JSON file; see [`jointmap`]). Rotations of
//! joints between two mapped joints are composed into the child and those
//! above `spine` (hips, world roots) into `spine`, so every model joint keeps
//! its source joint's global rotation; model bone offsets are the rest-pose
//! sums of the source offsets. Motion is converted to sign-continuous
//! quaternions and resampled to the model rate with slerp ([`resample`]).
//! Forecasts go back to BVH on the model skeleton ([`retarget::model_bvh`],
//! root `hips`, channels `Zrotation Xrotation Yrotation`, the layout the
//! generator writes) or on a recorded file's own skeleton
//! ([`retarget::retarget_bvh`]).
//!
//! ## Dataset layout (input of import, output of the generator)
//!
//! The GENEA 2023 / Talking With Hands layout, flat or in sub-folders:
//! `<take>_main-agent.bvh`, `<take>_main-agent.wav` (the avatar),
//! `<take>_interloctr.bvh`, `<take>_interloctr.wav` (the interlocutor),
//! optionally `<take>_events.json` (ground truth, see [`events`]) and, for the
//! CSV featurizer, `<take>_main-agent.csv` / `<take>_interloctr.csv`
//! (openSMILE LLDs, see [`opensmile`]). Or a manifest JSON naming the files
//! of each take ([`manifest`]). The generator also writes `manifest.json`,
//! `persons.json` (every person's style parameters) and `synth.json` (its
//! configuration).
//!
//! ## Feature-session layout (output of import)
//!
//! `<out>/sessions/<take>/` holds `avatar_audio.npy [T, a]`,
//! `avatar_pose.npy [T, 48]`, `human_audio.npy [T, a]`, `human_pose.npy
//! [T, 48]` (`<f4`, C order, raw values), `meta.json` (`fps`, `joints`,
//! `take`, `skeleton` of the avatar for FK, `human_skeleton`,
//! `audio_features`, `groups`, `source`) and `events.json` when the take had
//! events. `<out>/split.json` is the train/validation/test split ([`split`]),
//! `<out>/skeleton.json` the avatar skeleton of the first session and
//! `<out>/import.json` the import report. See [`session`], [`import`].
//!
//! ## Events schema
//!
//! `{"version": 1, "take", "duration", "persons": {"main-agent", "interloctr"},
//! "events": [{"time", "end"?, "person": "main-agent"|"interloctr", "type",
//! "cause": "own"|"interlocutor", "cause_time"?, "joints": [...],
//! "magnitude"?}]}` with types `turn`, `phrase`, `pitch_accent`,
//! `phrase_final_accent`, `exclamation`, `backchannel`, `interruption`,
//! `beat`, `head_emphasis`, `nod`, `posture_shift`. See [`events`].
//!
//! ## Audio features
//!
//! Import takes any [`featurize::AudioFeaturizer`] (`name`, `dim`,
//! `features(wav, fps, frames) -> [frames, dim]`); pose frame `t` covers the
//! audio `[t / fps, (t + 1) / fps)`. Built in: [`featurize::OpenSmileCsv`]
//! (openSMILE LLD CSV files beside the WAVs, the SMILExtract `;` and the
//! Python `opensmile` `,` forms, or those of `dram features --csv`, rows
//! averaged per pose frame, see [`opensmile`]) and [`featurize::LogEnergy`]
//! (a two-feature baseline).
//!
//! ## Metrics
//!
//! APE (eq. 10) is the mean Euclidean distance between predicted and true
//! reported points, per joint, group and overall, in cm. PCK(sigma) (eq. 11)
//! is the fraction of points within `sigma * max(h, w)` of the truth, `h` the
//! vertical (Y) extent and `w` the larger horizontal (X or Z) extent of the
//! true pose's points in that frame. See [`metrics`].
//!
//! ## Strictness and fuzzing
//!
//! Every reader (BVH, npy, WAV, CSV, JSON) rejects bad input with a
//! [`DataError`] naming the file and the line, field, frame or joint; none
//! panics, and hostile sizes are checked against the bytes present before
//! allocating. Writes are atomic (temporary file or directory, then rename).
//! The cargo-fuzz targets in the workspace's `fuzz/` call [`fuzzing`]; their
//! corpora are replayed by `cargo test`.
//!
//! ## Entry points
//!
//! - [`synth::generate`]`(&SynthConfig, out_dir) -> SynthReport`
//! - [`import::import_dataset`]`(&ImportOptions, &dyn AudioFeaturizer) -> ImportReport`
//! - [`metrics::ape`], [`metrics::pck`], [`metrics::MetricAccumulator`]
//! - [`bvh::read`], [`bvh::write`], [`retarget::model_bvh`], [`retarget::retarget_bvh`]
//! - [`session::read_session`], [`session::write_session`]

mod atomic;
pub mod bvh;
pub mod error;
pub mod events;
pub mod featurize;
pub mod fk;
pub mod fuzzing;
pub mod import;
pub mod jointmap;
pub mod manifest;
pub mod metrics;
pub mod npy;
pub mod offset;
pub mod opensmile;
pub mod quat;
pub mod resample;
pub mod retarget;
pub mod rng;
pub mod session;
pub mod skeleton;
pub mod split;
pub mod synth;
pub mod wav;

pub use error::{DataError, FileKind};
pub use skeleton::{Group, MODEL_JOINTS, Skeleton};
