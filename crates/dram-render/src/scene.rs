//! The input of every renderer ([`Scene`]) and its checked, forward-kinematics
//! form shared by the renderers (`Prepared`).

use std::path::PathBuf;

use dram_data::Skeleton;
use dram_data::events::{Event, EventsFile};
use dram_data::session::FeatureSession;

use crate::error::RenderError;
use crate::figure::Topology;
use crate::style::{self, Rgb};
use crate::view::{Camera, Placement, Projected, ViewBox, fit_box};

/// The texts of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Labels {
    /// The avatar's forecast figure.
    pub avatar: String,
    /// The interlocutor's figure.
    pub human: String,
    /// The recorded avatar (ghost).
    pub ghost: String,
    /// The dyadic-attention series.
    pub delta: String,
    /// The avatar's audio track.
    pub avatar_audio: String,
    /// The interlocutor's audio track.
    pub human_audio: String,
}

impl Default for Labels {
    fn default() -> Self {
        Labels {
            avatar: "Avatar (forecast)".into(),
            human: "Interlocutor (recorded)".into(),
            ghost: "Avatar (recorded)".into(),
            delta: "Dyadic attention mean(\u{3b4})".into(),
            avatar_audio: "Avatar voice".into(),
            human_audio: "Interlocutor voice".into(),
        }
    }
}

/// One conversation to render: the avatar's forecast and the interlocutor's
/// recorded motion, `T` frames at `fps`, with optional extras.
///
/// Poses are `[T, p]` row-major, `p = 4J`, quaternions `(w, x, y, z)` per
/// joint, local rotations, raw (they are normalised here; a zero quaternion
/// reads as the identity). `T` is the number of frames of
/// `avatar_forecast`; every other per-frame input must have `T` frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Title of the player, GIF and strip.
    pub title: String,
    /// A second line (model, take, ...); may be empty.
    pub subtitle: String,
    /// Frames per second of the poses.
    pub fps: f64,
    /// The avatar's skeleton (forecast and ghost).
    pub avatar_skeleton: Skeleton,
    /// The interlocutor's skeleton.
    pub human_skeleton: Skeleton,
    /// The joint names of the pose columns (e.g. `meta.json`'s `joints`);
    /// when given, both skeletons must list exactly these joints.
    pub pose_joints: Option<Vec<String>>,
    /// The avatar's forecast `[T, p]`.
    pub avatar_forecast: Vec<f32>,
    /// The interlocutor's recorded poses `[T, p_h]`.
    pub human: Vec<f32>,
    /// The avatar's recorded poses `[T, p]`, drawn as a faint ghost.
    pub avatar_recorded: Option<Vec<f32>>,
    /// `mean(delta)` per frame `[T]` (DRAM's dyadic attention); NaN marks
    /// frames without a value (e.g. the seed).
    pub delta: Option<Vec<f32>>,
    /// Leading frames that are recorded seed rather than forecast (shaded in
    /// the plot).
    pub seed_frames: usize,
    /// The avatar's voice (WAV).
    pub avatar_audio: Option<PathBuf>,
    /// The channel of `avatar_audio` that is the avatar's voice (0-based;
    /// `None`: all channels, averaged).
    pub avatar_audio_channel: Option<u16>,
    /// The interlocutor's voice (WAV).
    pub human_audio: Option<PathBuf>,
    /// The channel of `human_audio` that is the interlocutor's voice.
    pub human_audio_channel: Option<u16>,
    /// Ground-truth events (the synthetic generator's), drawn on the plot.
    pub events: Option<EventsFile>,
    /// Figure and track labels.
    pub labels: Labels,
}

impl Scene {
    /// A scene with the two required pose arrays and nothing optional.
    pub fn new(
        fps: f64,
        avatar_skeleton: Skeleton,
        human_skeleton: Skeleton,
        avatar_forecast: Vec<f32>,
        human: Vec<f32>,
    ) -> Scene {
        Scene {
            title: "DRAM forecast".into(),
            subtitle: String::new(),
            fps,
            avatar_skeleton,
            human_skeleton,
            pose_joints: None,
            avatar_forecast,
            human,
            avatar_recorded: None,
            delta: None,
            seed_frames: 0,
            avatar_audio: None,
            avatar_audio_channel: None,
            human_audio: None,
            human_audio_channel: None,
            events: None,
            labels: Labels::default(),
        }
    }

    /// A scene of a feature session and a forecast of its avatar: the
    /// skeletons, fps, joint names, take name and events come from the
    /// session, its recorded avatar poses become the ghost. Audio, `delta`
    /// and `seed_frames` are left for the caller.
    pub fn from_session(session: &FeatureSession, avatar_forecast: Vec<f32>) -> Result<Scene, RenderError> {
        let meta = &session.meta;
        let skel = |s: &Option<Skeleton>, key: &str| {
            s.clone().ok_or_else(|| {
                RenderError::input(format!("session meta.json '{key}'"), "missing: it is needed for forward kinematics")
            })
        };
        let avatar = skel(&meta.skeleton, "skeleton")?;
        let human = match &meta.human_skeleton {
            Some(h) => h.clone(),
            None => avatar.clone(),
        };
        let mut scene = Scene::new(meta.fps, avatar, human, avatar_forecast, session.human_pose.data.clone());
        scene.pose_joints = Some(meta.joints.clone());
        scene.avatar_recorded = Some(session.avatar_pose.data.clone());
        scene.events = session.events.clone();
        if let Some(take) = &meta.take {
            scene.title = format!("DRAM forecast \u{2014} {take}");
        }
        Ok(scene)
    }

    /// Number of frames `T` (of the avatar forecast), checked against its skeleton.
    pub fn frames(&self) -> Result<usize, RenderError> {
        let p = self.avatar_skeleton.pose_dim();
        let n = self.avatar_forecast.len();
        if p == 0 {
            return Err(RenderError::input("avatar skeleton", "has no joints"));
        }
        if n == 0 || !n.is_multiple_of(p) {
            return Err(RenderError::input(
                "avatar forecast poses",
                format!(
                    "length {n} is not T * p with T >= 1 and p = {p} ({} joints of the avatar skeleton x 4)",
                    self.avatar_skeleton.num_joints()
                ),
            ));
        }
        Ok(n / p)
    }

    /// Duration `T / fps` in seconds.
    pub fn duration(&self) -> Result<f64, RenderError> {
        Ok(self.frames()? as f64 / self.fps)
    }
}

/// The frame shown at time `t` (seconds): `floor(t * fps)`, clamped.
pub(crate) fn frame_at(t: f64, fps: f64, frames: usize) -> usize {
    let f = (t * fps + 1e-6).floor();
    if f.is_nan() || f <= 0.0 { 0 } else { (f as usize).min(frames.saturating_sub(1)) }
}

/// Which figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FigKind {
    /// The avatar's forecast (left).
    Forecast,
    /// The interlocutor (right).
    Human,
    /// The recorded avatar (left, faint).
    Ghost,
}

impl FigKind {
    pub(crate) fn id(self) -> &'static str {
        match self {
            FigKind::Forecast => "forecast",
            FigKind::Human => "human",
            FigKind::Ghost => "ghost",
        }
    }

    pub(crate) fn color(self) -> Rgb {
        match self {
            FigKind::Forecast => style::AVATAR,
            FigKind::Human => style::HUMAN,
            FigKind::Ghost => style::GHOST,
        }
    }
}

/// A figure with its points of every frame.
#[derive(Debug, Clone)]
pub(crate) struct Fig {
    pub(crate) kind: FigKind,
    pub(crate) topo: Topology,
    /// `[T, topo.dynamic()]` points, person frame, cm.
    pub(crate) points: Vec<[f64; 3]>,
    pub(crate) place: Placement,
}

impl Fig {
    /// Point `i` of frame `t` in the person's frame.
    pub(crate) fn local(&self, t: usize, i: usize) -> [f64; 3] {
        let d = self.topo.dynamic();
        if i < d {
            self.points.get(t * d + i).copied().unwrap_or([0.0; 3])
        } else {
            self.topo.statics.get(i - d).copied().unwrap_or([0.0; 3])
        }
    }

    /// All points of frame `t`, projected.
    pub(crate) fn project(&self, t: usize, cam: &Camera) -> Vec<Projected> {
        (0..self.topo.len()).map(|i| cam.project(self.place.world(self.local(t, i)))).collect()
    }

    /// The projected root origin (first fixed point).
    pub(crate) fn root(&self, cam: &Camera) -> Projected {
        cam.project(self.place.world(self.topo.statics.first().copied().unwrap_or([0.0; 3])))
    }
}

/// A checked scene with the figures' points.
#[derive(Debug, Clone)]
pub(crate) struct Prepared<'a> {
    pub(crate) scene: &'a Scene,
    pub(crate) frames: usize,
    /// In drawing order: ghost (if any), forecast, human.
    pub(crate) figures: Vec<Fig>,
    pub(crate) camera: Camera,
    pub(crate) view_box: ViewBox,
    /// Events that start inside the session, in time order.
    pub(crate) events: Vec<&'a Event>,
}

fn check_finite(name: &str, skel: &Skeleton, poses: &[f32]) -> Result<(), RenderError> {
    if let Some(i) = poses.iter().position(|v| !v.is_finite()) {
        let p = skel.pose_dim().max(1);
        let j = (i % p) / 4;
        let joint = skel.joints.get(j).map(String::as_str).unwrap_or("?");
        return Err(RenderError::input(
            name,
            format!("frame {}, joint '{joint}' (#{j}): quaternion value {} is not finite", i / p, poses[i]),
        ));
    }
    Ok(())
}

fn check_frames(name: &str, skel: &Skeleton, poses: &[f32], frames: usize) -> Result<(), RenderError> {
    let p = skel.pose_dim();
    if poses.len() != frames * p {
        return Err(RenderError::input(
            name,
            format!(
                "length {} is not T * p = {} (T = {frames} frames of the avatar forecast, p = {p} for {} joints)",
                poses.len(),
                frames * p,
                skel.num_joints()
            ),
        ));
    }
    check_finite(name, skel, poses)
}

impl<'a> Prepared<'a> {
    /// Checks every input and computes the figures' points.
    pub(crate) fn new(scene: &'a Scene) -> Result<Prepared<'a>, RenderError> {
        if !(scene.fps.is_finite() && scene.fps >= 1.0 && scene.fps <= 1000.0) {
            return Err(RenderError::input("fps", format!("{} is not in [1, 1000]", scene.fps)));
        }
        let topo = |skel: &Skeleton, name: &str| {
            Topology::new(skel).map_err(|e| match e {
                RenderError::Input { message, .. } => RenderError::input(name, message),
                other => other,
            })
        };
        let avatar_topo = topo(&scene.avatar_skeleton, "avatar skeleton")?;
        let human_topo = topo(&scene.human_skeleton, "human skeleton")?;
        if let Some(names) = &scene.pose_joints {
            for (skel, name) in [(&scene.avatar_skeleton, "avatar skeleton"), (&scene.human_skeleton, "human skeleton")]
            {
                if &skel.joints != names {
                    return Err(RenderError::input(
                        name,
                        format!("joints {:?} differ from the poses' joints {:?}", skel.joints, names),
                    ));
                }
            }
        }
        let frames = scene.frames()?;
        check_finite("avatar forecast poses", &scene.avatar_skeleton, &scene.avatar_forecast)?;
        check_frames("human poses", &scene.human_skeleton, &scene.human, frames)?;
        if let Some(g) = &scene.avatar_recorded {
            check_frames("avatar recorded poses", &scene.avatar_skeleton, g, frames)?;
        }
        if let Some(d) = &scene.delta {
            if d.len() != frames {
                return Err(RenderError::input(
                    "delta series",
                    format!("length {} is not T = {frames} (one mean(delta) per frame)", d.len()),
                ));
            }
            if let Some(i) = d.iter().position(|v| v.is_infinite()) {
                return Err(RenderError::input("delta series", format!("frame {i} is infinite (NaN marks a gap)")));
            }
        }
        if scene.seed_frames > frames {
            return Err(RenderError::input("seed frames", format!("{} is more than T = {frames}", scene.seed_frames)));
        }
        let duration = frames as f64 / scene.fps;
        let mut events: Vec<&Event> = Vec::new();
        if let Some(ev) = &scene.events {
            ev.validate().map_err(|e| RenderError::input("events", e.to_string()))?;
            events = ev.events.iter().filter(|e| e.time >= 0.0 && e.time <= duration).collect();
            events.sort_by(|a, b| a.time.total_cmp(&b.time));
        }

        let camera = Camera::default();
        let half_gap = 0.85 * 0.5 * (avatar_topo.rest_height + human_topo.rest_height).max(1.0);
        let left = Placement::new(-1.0, half_gap, &camera);
        let right = Placement::new(1.0, half_gap, &camera);
        let mut figures = Vec::new();
        let named = |name: &str, e: RenderError| match e {
            RenderError::Input { message, .. } => RenderError::input(name, message),
            other => other,
        };
        if let Some(g) = &scene.avatar_recorded {
            let points =
                avatar_topo.points(&scene.avatar_skeleton, g).map_err(|e| named("avatar recorded poses", e))?;
            figures.push(Fig { kind: FigKind::Ghost, topo: avatar_topo.clone(), points, place: left });
        }
        let points = avatar_topo
            .points(&scene.avatar_skeleton, &scene.avatar_forecast)
            .map_err(|e| named("avatar forecast poses", e))?;
        figures.push(Fig { kind: FigKind::Forecast, topo: avatar_topo, points, place: left });
        let points = human_topo.points(&scene.human_skeleton, &scene.human).map_err(|e| named("human poses", e))?;
        figures.push(Fig { kind: FigKind::Human, topo: human_topo, points, place: right });

        let extents: Vec<ViewBox> = (0..frames)
            .map(|t| {
                let mut b = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
                for f in &figures {
                    for p in f.project(t, &camera) {
                        b = [b[0].min(p.x), b[1].max(p.x), b[2].min(p.y), b[3].max(p.y)];
                    }
                }
                b
            })
            .collect();
        let view_box = fit_box(&extents);
        Ok(Prepared { scene, frames, figures, camera, view_box, events })
    }

    /// Duration in seconds.
    pub(crate) fn duration(&self) -> f64 {
        self.frames as f64 / self.scene.fps
    }

    /// The figure of a kind.
    pub(crate) fn figure(&self, kind: FigKind) -> Option<&Fig> {
        self.figures.iter().find(|f| f.kind == kind)
    }

    /// The label of a figure.
    pub(crate) fn label(&self, kind: FigKind) -> &str {
        match kind {
            FigKind::Forecast => &self.scene.labels.avatar,
            FigKind::Human => &self.scene.labels.human,
            FigKind::Ghost => &self.scene.labels.ghost,
        }
    }

    /// The largest `mean(delta)` value (for the plot's scale), at least 1e-3.
    pub(crate) fn delta_max(&self) -> f64 {
        let m = self.scene.delta.iter().flatten().filter(|v| v.is_finite()).fold(0.0f64, |m, &v| m.max(f64::from(v)));
        m.max(1e-3)
    }
}

/// A tidy upper bound of the plot axis for a maximum `m`: 1, 1.2, 1.5, 2,
/// 2.5, 3, 4, 5, 6 or 8 times a power of ten, at least `m`.
pub(crate) fn nice_ceiling(m: f64) -> f64 {
    if !(m.is_finite() && m > 0.0) {
        return 1.0;
    }
    let e = m.log10().floor() as i32;
    // k * 10^e, computed so that e.g. 1.5e-1 prints as 0.15.
    let scaled = |k: f64| if e >= 0 { k * 10f64.powi(e) } else { k / 10f64.powi(-e) };
    for k in [1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0] {
        if scaled(k) >= m * (1.0 - 1e-9) {
            return scaled(k);
        }
    }
    scaled(10.0)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use dram_data::quat::{Axis, Quat};

    /// A small moving scene: the avatar nods, the interlocutor waves.
    pub(crate) fn small_scene(frames: usize, fps: f64) -> Scene {
        let s = Skeleton::reference();
        let mut fc = Vec::new();
        let mut hu = Vec::new();
        let mut gh = Vec::new();
        for t in 0..frames {
            let ph = t as f64 / fps;
            for j in 0..12 {
                let q = match j {
                    3 => Quat::about(Axis::X, 0.3 * (6.0 * ph).sin()),
                    5 => Quat::about(Axis::Z, 1.2),
                    9 => Quat::about(Axis::Z, -1.2),
                    _ => Quat::IDENTITY,
                };
                fc.extend(q.to_f32().map(|v| v * 2.0));
                let qh = match j {
                    5 => Quat::about(Axis::Z, 1.2),
                    9 => Quat::about(Axis::Z, -0.4 + 0.5 * (4.0 * ph).sin()),
                    _ => Quat::IDENTITY,
                };
                hu.extend(qh.to_f32());
                gh.extend(if j == 5 { Quat::about(Axis::Z, 1.1) } else { q }.to_f32());
            }
        }
        let mut scene = Scene::new(fps, s.clone(), s, fc, hu);
        scene.avatar_recorded = Some(gh);
        scene.delta =
            Some((0..frames).map(|t| if t < 5 { f32::NAN } else { 0.1 + 0.05 * (t as f32 * 0.1).sin() }).collect());
        scene.seed_frames = 5;
        scene
    }

    #[test]
    fn prepares_three_figures_in_order() {
        let scene = small_scene(30, 30.0);
        let p = Prepared::new(&scene).unwrap();
        assert_eq!(p.frames, 30);
        let kinds: Vec<_> = p.figures.iter().map(|f| f.kind).collect();
        assert_eq!(kinds, vec![FigKind::Ghost, FigKind::Forecast, FigKind::Human]);
        let f = p.figure(FigKind::Forecast).unwrap();
        assert_eq!(f.points.len(), 30 * 15);
        // The forecast's raw quaternions are twice unit length: normalised.
        let rest_like = p.figure(FigKind::Ghost).unwrap();
        assert!((f.local(0, 0)[1] - rest_like.local(0, 0)[1]).abs() < 1e-5);
        assert!(p.figure(FigKind::Forecast).unwrap().root(&p.camera).x < 0.0);
        assert!(p.figure(FigKind::Human).unwrap().root(&p.camera).x > 0.0);
        let b = p.view_box;
        assert!(b[0] < -60.0 && b[1] > 60.0 && b[3] > 60.0, "{b:?}");
        assert!((p.delta_max() - 0.15).abs() < 0.01);
    }

    #[test]
    fn errors_name_the_input() {
        let base = small_scene(10, 30.0);
        let err = |s: &Scene| Prepared::new(s).unwrap_err().to_string();
        let mut s = base.clone();
        s.human.pop();
        let e = err(&s);
        assert!(e.starts_with("human poses: length 479 is not T * p = 480"), "{e}");
        let mut s = base.clone();
        s.avatar_forecast.truncate(47);
        assert!(err(&s).starts_with("avatar forecast poses: length 47"), "{}", err(&s));
        let mut s = base.clone();
        s.avatar_recorded.as_mut().unwrap().push(1.0);
        assert!(err(&s).starts_with("avatar recorded poses:"));
        let mut s = base.clone();
        s.human[48 * 3 + 13] = f32::NAN;
        let e = err(&s);
        assert!(e.contains("human poses") && e.contains("frame 3, joint 'head'"), "{e}");
        let mut s = base.clone();
        s.delta.as_mut().unwrap().pop();
        assert!(err(&s).starts_with("delta series: length 9 is not T = 10"));
        let mut s = base.clone();
        s.delta.as_mut().unwrap()[2] = f32::INFINITY;
        assert!(err(&s).contains("frame 2 is infinite"));
        let mut s = base.clone();
        s.pose_joints = Some(vec!["a".into()]);
        assert!(err(&s).starts_with("avatar skeleton: joints"), "{}", err(&s));
        let mut s = base.clone();
        s.human_skeleton.joints.pop();
        assert!(err(&s).starts_with("human skeleton:"), "{}", err(&s));
        let mut s = base.clone();
        s.fps = 0.0;
        assert!(err(&s).starts_with("fps:"));
        let mut s = base.clone();
        s.seed_frames = 11;
        assert!(err(&s).starts_with("seed frames:"));
        // A human skeleton of another size needs poses of its own width.
        let mut s = base.clone();
        s.human_skeleton = Skeleton {
            joints: vec!["a".into()],
            parents: vec![None],
            offsets: vec![[0.0; 3]],
            tips: vec![[0.0, 10.0, 0.0]],
        };
        assert!(err(&s).contains("p = 4 for 1 joints"), "{}", err(&s));
        s.human = [1.0, 0.0, 0.0, 0.0].repeat(10);
        assert!(Prepared::new(&s).is_ok());
    }

    #[test]
    fn from_session_takes_skeletons_events_and_ghost() {
        use dram_data::npy::Array2;
        use dram_data::session::SessionMeta;
        let base = small_scene(8, 30.0);
        let arr = |data: &Vec<f32>| Array2::new(8, 48, data.clone()).unwrap();
        let audio = Array2::new(8, 2, vec![0.0; 16]).unwrap();
        let mut meta = SessionMeta::new(30.0, dram_data::MODEL_JOINTS.iter().map(|s| s.to_string()).collect());
        meta.take = Some("take_7".into());
        let mut session = FeatureSession {
            avatar_audio: audio.clone(),
            avatar_pose: arr(base.avatar_recorded.as_ref().unwrap()),
            human_audio: audio,
            human_pose: arr(&base.human),
            meta,
            events: None,
        };
        let e = Scene::from_session(&session, base.avatar_forecast.clone()).unwrap_err().to_string();
        assert!(e.contains("meta.json 'skeleton'"), "{e}");
        session.meta.skeleton = Some(Skeleton::reference());
        let s = Scene::from_session(&session, base.avatar_forecast.clone()).unwrap();
        assert!(s.title.ends_with("take_7"));
        assert_eq!(s.avatar_recorded.as_ref(), base.avatar_recorded.as_ref());
        assert_eq!(s.human_skeleton, Skeleton::reference(), "falls back to the avatar's skeleton");
        assert_eq!(s.pose_joints.as_ref().map(Vec::len), Some(12));
        assert_eq!(s.frames().unwrap(), 8);
        assert!((s.duration().unwrap() - 8.0 / 30.0).abs() < 1e-12);
        assert!(Prepared::new(&s).is_ok());
    }

    #[test]
    fn frame_at_and_nice_ceiling() {
        assert_eq!(frame_at(0.0, 90.0, 100), 0);
        assert_eq!(frame_at(1.0 / 90.0, 90.0, 100), 1);
        assert_eq!(frame_at(0.5, 90.0, 100), 45);
        assert_eq!(frame_at(100.0, 90.0, 100), 99);
        assert_eq!(frame_at(-1.0, 90.0, 100), 0);
        assert_eq!(frame_at(f64::NAN, 90.0, 100), 0);
        assert_eq!(nice_ceiling(0.13), 0.15);
        assert_eq!(nice_ceiling(0.52), 0.6);
        assert_eq!(nice_ceiling(0.2), 0.2);
        assert_eq!(nice_ceiling(0.7), 0.8);
        assert_eq!(nice_ceiling(0.9), 1.0);
        assert_eq!(nice_ceiling(0.0), 1.0);
        assert_eq!(nice_ceiling(0.022), 0.025);
        assert_eq!(nice_ceiling(0.15), 0.15);
        assert_eq!(nice_ceiling(37.0), 40.0);
    }
}
