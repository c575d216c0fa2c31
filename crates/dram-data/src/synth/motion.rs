//! Motion of one synthetic person: joint rotations per frame from the plan.
//!
//! Each joint's local rotation is `exp(offset) * base`: `base` is the
//! person's resting posture (arms hanging from the T-pose rest, elbows a
//! little bent), `offset` a rotation vector in the parent's frame, the sum of
//! behaviour layers (degrees): posture shifts (torso), breathing (chest,
//! collars), sway (hips, spine, head), the gesture space while speaking
//! (arms raised, size following loudness; hands rest in silence), beat
//! strokes on accents (elbow, shoulder, wrist), head emphasis, and nods
//! (head and neck pitch).
//!
//! Signs in the BVH frame (Y up, facing +Z, +X left): +X about the head or
//! spine leans forward (a nod down); forward arm flexion is -X at the
//! shoulders; elbow flexion is +Y on the right and -Y on the left; wrist
//! flexion is +Z on the right, -Z on the left; raising a collar is -Z on the
//! right, +Z on the left.

use crate::quat::{Axis, Quat, make_continuous, to_euler};
use crate::retarget::MODEL_ROTATION_ORDER;
use crate::rng::Rng;
use crate::synth::persons::PersonStyle;
use crate::synth::plan::{SessionPlan, loudness_factor};

/// BVH joints: the hips root, then the 12 model joints.
pub(crate) const BVH_JOINTS: usize = 13;
const HIPS: usize = 0;
const SPINE: usize = 1;
const CHEST: usize = 2;
const NECK: usize = 3;
const HEAD: usize = 4;

/// Joint indices of one arm and the signs of its motions.
#[derive(Clone, Copy)]
struct Arm {
    collar: usize,
    shoulder: usize,
    elbow: usize,
    wrist: usize,
    /// Sign of elbow flexion about Y and of wrist flexion about Z.
    flex: f64,
    /// Sign of raising the arm sideways (abduction) about Z.
    abduct: f64,
}

const RIGHT: Arm = Arm { collar: 5, shoulder: 6, elbow: 7, wrist: 8, flex: 1.0, abduct: -1.0 };
const LEFT: Arm = Arm { collar: 9, shoulder: 10, elbow: 11, wrist: 12, flex: -1.0, abduct: 1.0 };

/// A smooth random signal: a sum of three sines with random frequencies in
/// `[f_lo, f_hi]` Hz and random phases, peak about 1.
struct Wobble {
    f: [f64; 3],
    ph: [f64; 3],
    a: [f64; 3],
}

impl Wobble {
    fn new(rng: &mut Rng, f_lo: f64, f_hi: f64) -> Self {
        let mut w = Wobble { f: [0.0; 3], ph: [0.0; 3], a: [0.5, 0.3, 0.2] };
        for k in 0..3 {
            w.f[k] = rng.range(f_lo, f_hi);
            w.ph[k] = rng.range(0.0, std::f64::consts::TAU);
        }
        w
    }

    fn at(&self, t: f64) -> f64 {
        (0..3).map(|k| self.a[k] * (std::f64::consts::TAU * self.f[k] * t + self.ph[k]).sin()).sum()
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

fn gauss(x: f64, w: f64) -> f64 {
    (-(x / w) * (x / w)).exp()
}

/// The rendered motion of one person.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Motion {
    pub(crate) frames: usize,
    /// BVH channel values per frame: root position (3), then ZXY Euler angles
    /// in degrees for the hips and the 12 joints (`3 + 39 = 42` values).
    pub(crate) bvh_rows: Vec<f32>,
    /// Model poses `[frames, 48]`: the hips rotation composed into `spine`.
    pub(crate) model: Vec<f32>,
}

/// Resting posture of a person: the `base` rotation of each BVH joint.
fn base_pose(style: &PersonStyle) -> [Quat; BVH_JOINTS] {
    let d = |v: f64| v.to_radians();
    let mut q = [Quat::IDENTITY; BVH_JOINTS];
    q[SPINE] = Quat::about(Axis::X, d(2.0));
    q[NECK] = Quat::about(Axis::X, d(-4.0));
    q[HEAD] = Quat::about(Axis::X, d(4.0));
    for arm in [RIGHT, LEFT] {
        // Arm down from the T-pose (rotation towards -Y), a little forward.
        q[arm.shoulder] = Quat::about(Axis::X, d(-6.0)) * Quat::about(Axis::Z, d(-arm.abduct * 78.0));
        q[arm.elbow] = Quat::about(Axis::Y, d(arm.flex * style.rest_elbow_deg));
        q[arm.wrist] = Quat::about(Axis::Z, d(arm.flex * 6.0));
    }
    q
}

/// Renders person `who` of `plan` at `fps` over `frames` frames.
pub(crate) fn render_motion(
    plan: &SessionPlan,
    who: usize,
    style: &PersonStyle,
    fps: f64,
    frames: usize,
    root_position: [f64; 3],
    rng: &mut Rng,
) -> Motion {
    let n = BVH_JOINTS;
    let mut off = vec![[0.0f64; 3]; frames * n];
    let time = |t: usize| t as f64 / fps;
    let frame_range = |a: f64, b: f64| -> std::ops::Range<usize> {
        let lo = (a * fps).floor().max(0.0) as usize;
        let hi = ((b * fps).ceil().max(0.0) as usize + 1).min(frames);
        lo.min(hi)..hi
    };
    let (dom, non) = if style.right_handed { (RIGHT, LEFT) } else { (LEFT, RIGHT) };

    // Continuous layers: posture, breathing, sway, listening tilt.
    let breath_f = style.breaths_per_min / 60.0;
    let breath_ph = rng.range(0.0, std::f64::consts::TAU);
    let sway: Vec<Wobble> = (0..6).map(|_| Wobble::new(rng, 0.05, 0.25)).collect();
    let talk: Vec<Wobble> = (0..2).map(|_| Wobble::new(rng, 0.4, 0.9)).collect();
    let tilt = rng.range(1.0, 3.0) * rng.sign();
    let shifts: Vec<_> = plan.shifts.iter().filter(|s| s.person == who).collect();
    let mut si = 0usize;
    let mut from = [0.0f64; 3];
    let mut to = [0.0f64; 3];
    let (mut s_on, mut s_dur) = (f64::NEG_INFINITY, 1.0);

    // Gesture-space envelope from own speech phrases (not backchannels).
    let mut env = vec![0.0f64; frames];
    for p in plan.phrases.iter().filter(|p| p.person == who && !p.backchannel) {
        // Size follows loudness and saturates softly (arms stay in gesture space).
        let raw = style.gesture_amplitude * loudness_factor(p.gain_db);
        let g = 1.4 * (raw / 1.4).tanh();
        for t in frame_range(p.start - 0.3, p.end + 0.7) {
            let x = time(t);
            let up = smoothstep((x - (p.start - 0.3)) / 0.4);
            let down = 1.0 - smoothstep((x - p.end) / 0.7);
            let v = g * up.min(down);
            if v > env[t] {
                env[t] = v;
            }
        }
    }

    for t in 0..frames {
        let x = time(t);
        while si < shifts.len() && shifts[si].onset <= x {
            // The previous transition has finished (the plan keeps them apart).
            from = to;
            to = shifts[si].target;
            s_on = shifts[si].onset;
            s_dur = shifts[si].dur;
            si += 1;
        }
        let k = smoothstep((x - s_on) / s_dur);
        let p = [from[0] + (to[0] - from[0]) * k, from[1] + (to[1] - from[1]) * k, from[2] + (to[2] - from[2]) * k];
        let row = &mut off[t * n..(t + 1) * n];
        for a in 0..3 {
            row[SPINE][a] += 0.6 * p[a];
            row[CHEST][a] += 0.4 * p[a];
        }
        row[NECK][2] -= 0.25 * p[2];
        row[HEAD][2] -= 0.2 * p[2];

        let b = (std::f64::consts::TAU * breath_f * x + breath_ph).sin();
        row[CHEST][0] -= 0.6 * b;
        row[SPINE][0] -= 0.2 * b;
        row[RIGHT.collar][2] += RIGHT.abduct * 0.4 * b;
        row[LEFT.collar][2] += LEFT.abduct * 0.4 * b;

        let s = style.sway_deg;
        row[SPINE][2] += s * sway[0].at(x);
        row[SPINE][1] += 0.8 * s * sway[1].at(x);
        row[HIPS][0] += 0.3 * s * sway[2].at(x);
        row[HIPS][2] += 0.4 * s * sway[5].at(x);
        row[HEAD][1] += 1.5 * s * sway[3].at(x);
        row[HEAD][2] += 0.6 * s * sway[4].at(x);

        let e = env[t];
        let listening = 1.0 - e.min(1.0);
        row[HEAD][2] += tilt * listening;
        row[HEAD][1] += 3.0 * e * talk[0].at(x);
        row[HEAD][0] += 1.0 * e * talk[1].at(x);
        for (arm, w) in [(dom, 1.0), (non, 0.35)] {
            let v = e * w;
            row[arm.shoulder][0] -= 20.0 * v;
            row[arm.shoulder][2] += arm.abduct * 8.0 * v;
            row[arm.elbow][1] += arm.flex * 45.0 * v;
            row[arm.wrist][2] -= arm.flex * 8.0 * v;
        }
    }

    // Beats: a raise, then the stroke (elbow extends) at the apex, a wrist flick.
    for bt in plan.beats.iter().filter(|b| b.person == who) {
        let arms: &[(Arm, f64)] = if bt.both_hands { &[(dom, 1.0), (non, 0.6)] } else { &[(dom, 1.0)] };
        for t in frame_range(bt.apex - 0.45, bt.apex + 0.3) {
            let u = time(t) - bt.apex;
            let stroke = 0.5 * gauss(u + 0.13, 0.07) - gauss(u, 0.05);
            let row = &mut off[t * n..(t + 1) * n];
            for &(arm, w) in arms {
                let a = bt.amp_deg * w;
                row[arm.elbow][1] += arm.flex * a * stroke;
                row[arm.shoulder][0] -= 0.3 * a * stroke;
                row[arm.wrist][2] += arm.flex * 0.7 * a * gauss(u - 0.02, 0.05);
            }
        }
    }
    for h in plan.emphases.iter().filter(|h| h.person == who) {
        for t in frame_range(h.time - 0.3, h.time + 0.35) {
            let u = time(t) - h.time;
            let row = &mut off[t * n..(t + 1) * n];
            row[HEAD][0] += h.amp_deg * gauss(u - 0.03, 0.07);
            row[NECK][0] += 0.35 * h.amp_deg * gauss(u - 0.03, 0.08);
        }
    }
    for nd in plan.nods.iter().filter(|d| d.person == who) {
        for t in frame_range(nd.onset, nd.end()) {
            let u = time(t) - nd.onset;
            if u < 0.0 || u > nd.end() - nd.onset {
                continue;
            }
            let c = (u / nd.period).floor();
            let w = if c < 1.0 { 1.0 } else { 0.65 };
            let v = w * 0.5 * (1.0 - (std::f64::consts::TAU * u / nd.period).cos());
            let row = &mut off[t * n..(t + 1) * n];
            row[HEAD][0] += 0.72 * nd.amp_deg * v;
            row[NECK][0] += 0.28 * nd.amp_deg * v;
        }
    }

    // Rotations, BVH rows and model poses.
    let base = base_pose(style);
    let mut bvh_rows = Vec::with_capacity(frames * (3 + 3 * n));
    let mut model = Vec::with_capacity(frames * 48);
    let mut q = [Quat::IDENTITY; BVH_JOINTS];
    for t in 0..frames {
        bvh_rows.extend(root_position.iter().map(|&v| v as f32));
        for j in 0..n {
            let o = off[t * n + j];
            let r = [o[0].to_radians(), o[1].to_radians(), o[2].to_radians()];
            q[j] = Quat::from_rotvec(r) * base[j];
            let e = to_euler(q[j], MODEL_ROTATION_ORDER).unwrap_or([0.0; 3]);
            bvh_rows.extend(e.iter().map(|v| v.to_degrees() as f32));
        }
        let spine = (q[HIPS] * q[SPINE]).normalized().unwrap_or(Quat::IDENTITY);
        model.extend_from_slice(&spine.to_f32());
        for qj in q.iter().skip(2) {
            model.extend_from_slice(&qj.to_f32());
        }
    }
    make_continuous(&mut model, 12);
    Motion { frames, bvh_rows, model }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fk::positions;
    use crate::skeleton::Skeleton;
    use crate::synth::plan::{ConversationParams, plan_session};

    fn setup(seconds: f64) -> (SessionPlan, PersonStyle, PersonStyle) {
        let a = PersonStyle::avatar();
        let b = PersonStyle::interlocutor(9, 0);
        let plan = plan_session(seconds, [&a, &b], &ConversationParams::default(), &mut Rng::new(9));
        (plan, a, b)
    }

    fn head_pitch(model: &[f32], t: usize) -> f64 {
        // Angle between the head tip direction and its rest direction, signed by forward motion.
        let s = Skeleton::reference();
        let p = positions(&s, &model[t * 48..(t + 1) * 48]).unwrap();
        let v = [p[3][0] - p[2][0], p[3][1] - p[2][1], p[3][2] - p[2][2]];
        v[2].atan2(v[1]).to_degrees()
    }

    #[test]
    fn resting_posture_has_hands_down_and_in_front_of_the_shoulders() {
        let (plan, a, _) = setup(10.0);
        let mut quiet = plan.clone();
        quiet.phrases.clear();
        quiet.beats.clear();
        quiet.nods.clear();
        let m = render_motion(&quiet, 0, &a, 90.0, 10, [0.0, 95.0, 0.0], &mut Rng::new(1));
        let s = Skeleton::reference();
        let p = positions(&s, &m.model[..48]).unwrap();
        for (hand, shoulder) in [(7, 4), (11, 8)] {
            assert!(p[hand][1] < p[shoulder][1] - 40.0, "hand {:?} shoulder {:?}", p[hand], p[shoulder]);
        }
        assert!(p[7][0] < 0.0 && p[11][0] > 0.0, "right hand on the right");
    }

    #[test]
    fn nods_pitch_the_head_by_their_amplitude() {
        let (plan, a, _) = setup(60.0);
        let fps = 90.0;
        let frames = (60.0 * fps) as usize;
        let m = render_motion(&plan, 0, &a, fps, frames, [0.0, 95.0, 0.0], &mut Rng::new(2));
        let mut checked = 0;
        for nd in plan.nods.iter().filter(|n| n.person == 0) {
            let t0 = (nd.onset * fps) as usize;
            let tp = ((nd.onset + 0.5 * nd.period) * fps) as usize;
            if tp >= frames {
                continue;
            }
            let dp = head_pitch(&m.model, tp) - head_pitch(&m.model, t0);
            assert!(dp > 0.6 * nd.amp_deg, "nod of {} deg pitched the head by {dp}", nd.amp_deg);
            assert!(dp > 8.0);
            checked += 1;
        }
        assert!(checked > 5);
    }

    #[test]
    fn gestures_raise_the_dominant_hand_while_speaking() {
        let (plan, a, _) = setup(60.0);
        let fps = 90.0;
        let frames = (60.0 * fps) as usize;
        let m = render_motion(&plan, 0, &a, fps, frames, [0.0, 95.0, 0.0], &mut Rng::new(3));
        let s = Skeleton::reference();
        let pts = positions(&s, &m.model).unwrap();
        let (mut speak, mut quiet) = (Vec::new(), Vec::new());
        for t in 0..frames {
            let x = t as f64 / fps;
            let talking =
                plan.phrases.iter().any(|p| p.person == 0 && !p.backchannel && p.start + 0.3 < x && x < p.end);
            let silent = !plan.phrases.iter().any(|p| p.person == 0 && p.start - 0.5 < x && x < p.end + 1.0);
            let hand_y = pts[t * 12 + 7][1];
            if talking {
                speak.push(hand_y);
            } else if silent {
                quiet.push(hand_y);
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!(mean(&speak) > mean(&quiet) + 8.0, "{} vs {}", mean(&speak), mean(&quiet));
        // Quaternions are continuous and BVH rows have 42 values.
        assert_eq!(m.bvh_rows.len(), frames * 42);
        for t in 1..frames {
            for j in 0..12 {
                let d: f32 = (0..4).map(|k| m.model[t * 48 + 4 * j + k] * m.model[(t - 1) * 48 + 4 * j + k]).sum();
                assert!(d > 0.0);
            }
        }
    }
}
