//! # dram-render: pictures of a conversation
//!
//! Renders a dyadic session — the avatar's forecast pose and the
//! interlocutor's recorded pose, with DRAM's dyadic attention `mean(delta)`
//! — as
//!
//! - **a self-contained HTML player** ([`render_html`], [`write_html`]): one
//!   file, no network, no external scripts or fonts. Stick figures facing each
//!   other in a three-quarter view (drag to turn the camera), the recorded
//!   avatar as a grey ghost and the pose of one second earlier as a faded
//!   overlay (as in the paper's Figures 3 and 7; both toggle), a plot of
//!   `mean(delta)` with a moving cursor, who speaks and the ground-truth
//!   events, both voices embedded and synchronised, play / pause, seek
//!   (slider, click on the plot), speed 0.25x to 2x and keyboard shortcuts.
//!   Frames are chosen by time (`floor(t * fps)`), so 90 fps data plays in
//!   real time on any display; while audio plays, the time of a playing
//!   track (the first one that plays) is the clock, otherwise the time the
//!   page is visible; a track the browser blocked is retried when the user
//!   starts playback again.
//! - **an animated GIF** ([`render_gif`], [`write_gif`]) at 30 fps (GIF delays
//!   are hundredths of a second, so the frames are resampled by time), with
//!   our own anti-aliased rasteriser, a palette of under 128 colours, and our
//!   own LZW / GIF89a encoder with frame differencing;
//! - **an SVG strip of key frames** for papers ([`render_svg_strip`],
//!   [`write_svg_strip`]).
//!
//! The input is a [`Scene`]: poses `[T, p]` (`p = 4J`, quaternions
//! `(w, x, y, z)`, local rotations, raw: they are normalised here), the two
//! skeletons ([`dram_data::Skeleton`]; positions by
//! [`dram_data::fk`], cm, Y up, each person facing +Z), the frame rate, and
//! optionally the recorded avatar, `mean(delta)` `[T]`, the two WAV files and
//! the events ([`dram_data::events::EventsFile`]). [`Scene::from_session`]
//! fills one from a feature session and a forecast.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use dram_render::{GifOptions, HtmlOptions, Scene, StripOptions};
//! let session = dram_data::session::read_session("data/sessions/synth_003".as_ref())?;
//! let forecast: Vec<f32> = session.avatar_pose.data.clone(); // a model's forecast [T, p]
//! let mut scene = Scene::from_session(&session, forecast)?;
//! scene.delta = Some(vec![0.1; session.frames()]); // mean(delta) per frame
//! scene.avatar_audio = Some("raw/synth_003_main-agent.wav".into());
//! scene.human_audio = Some("raw/synth_003_interloctr.wav".into());
//! dram_render::write_html(&scene, &HtmlOptions::default(), "player.html".as_ref())?;
//! dram_render::write_gif(&scene, &GifOptions { duration: Some(10.0), ..GifOptions::default() }, "clip.gif".as_ref())?;
//! dram_render::write_svg_strip(&scene, &StripOptions::default(), "strip.svg".as_ref())?;
//! # Ok(()) }
//! ```
//!
//! **Layering.** Depends on `dram-data` (skeleton, FK, events, WAV reading)
//! and on no other dram crate — not the model, not the kernels; its only
//! other dependencies are `serde` and `serde_json`. It must stay free of
//! network access and of browser-side libraries: everything the player needs
//! is inside the file.
//!
//! **Guarantees.** Same inputs, same bytes (fixed number formatting, no
//! hash-map order, no time stamps). Outputs are written atomically (a
//! temporary file in the target's directory, then a rename). Bad inputs are
//! a [`RenderError`] naming the input: a pose array whose length is not
//! `T * p`, a skeleton whose joints differ from the poses', a non-finite
//! quaternion (with frame and joint), a `mean(delta)` of the wrong length, a
//! WAV file that cannot be read. No panic crosses the API.
//!
//! ## The player's self-test hook
//!
//! Opening the player with `#test` (optionally `#test&t=SECONDS`,
//! `&audio=1`) plays and pauses at once, plays half a second on the
//! player's clock; without audio it then ticks by hand 0.4 s apart and
//! with the page marked hidden for a second; with two tracks it plays
//! across the end of the first (the browser test's first track is the
//! shorter), then makes the first one's `play()` fail as an autoplay policy
//! does and presses space to retry it. It exercises the keyboard shortcuts
//! and a click on the plot, seeks to `t` (default: the middle), draws, and
//! writes a JSON status into `<pre id="status">` (errors caught by
//! `window.onerror`, unhandled rejections and `console.error`; frames
//! decoded; audio durations and whether a track was blocked; the clock
//! after those steps, which track drove it and the tracks' times; the
//! notice shown, if any; a few formatted times and the plot time of a plot
//! with no room for its axis; the stage's position)
//! and the title `DRAM-TEST OK` or `DRAM-TEST FAIL`. Headless browsers may not
//! produce animation frames, so in this mode timers drive the same clock.
//! `tests/browser.rs` runs it in headless Chromium (and fails without it
//! unless `DRAM_SKIP_BROWSER=1`).
//!
//! ## Sizes (two minutes at 90 fps, 10 800 frames)
//!
//! Pose data: 18 points x 3 coordinates x 2 bytes per figure and frame,
//! about 3.9 MB in base64 for the forecast, the interlocutor and the ghost;
//! the player without audio is about 4.1 MB. Audio (16 kHz mu-law, base64)
//! adds about 2.6 MB per voice. A GIF costs about 0.13 MB per second at
//! 800 x 450.

mod atomic;
mod audio;
mod base64;
mod error;
mod figure;
mod font;
mod gif;
mod gifenc;
mod html;
mod lzw;
mod raster;
mod scene;
mod style;
mod svg;
mod view;

use std::path::PathBuf;

pub use audio::AudioEncoding;
pub use error::RenderError;
pub use gif::{GifOptions, render_gif, write_gif};
pub use html::{HtmlOptions, render_html, write_html};
pub use scene::{Labels, Scene};
pub use svg::{KeyFrames, StripOptions, render_svg_strip, write_svg_strip};

/// What a `write_*` function wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputInfo {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
}
