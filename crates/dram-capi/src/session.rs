//! The session handle: one avatar's streaming state. Create, clone, reset
//! (to the mean pose or a given one), step (free-running, or with the
//! avatar's observed pose for seeding), frame count, the last step's DRAM
//! residual vector, free.
//!
//! A session belongs to the model handle it was created from: every call
//! that takes both checks that, so a session of another model (even one
//! loaded from the same file, or one whose model was freed) is
//! `DRAM_STATUS_WRONG_MODEL`. A failed call leaves the session as it was.
//! A session is used by one thread at a time; different sessions of one
//! model may step on different threads at once.

use crate::guard::{self, hooks};
use crate::model::DramModel;
use crate::ptr::{self, Handle};
use crate::status::{CapiError, DramStatus};
use dram_model::{ForecastState, Kind, kernels};

/// An opaque streaming session of one avatar (C: `DramSession`).
#[repr(C)]
#[derive(Debug, Clone)]
pub struct DramSession {
    magic: u64,
    model_id: u64,
    /// The batch call that last listed this session (duplicate detection).
    pub(crate) ticket: u64,
    /// Set while a step runs: still set after a step only if a panic cut it short.
    poisoned: bool,
    state: ForecastState,
    /// The last step's residual vector `[p]` (DRAM only; empty for other kinds).
    delta: Vec<f32>,
}

// Safety: `#[repr(C)]`, `magic: u64` first, set to `MAGIC` on creation.
unsafe impl Handle for DramSession {
    const MAGIC: u64 = u64::from_le_bytes(*b"dramSESS");
    const TYPE: &'static str = "DramSession";
}

pub(crate) const AUDIO: &str = "a, the model's audio dimension";
pub(crate) const POSE: &str = "p, the model's pose dimension";

impl DramSession {
    fn new(m: &DramModel) -> DramSession {
        let model = m.model();
        let p = model.config().p;
        DramSession {
            magic: Self::MAGIC,
            model_id: m.id(),
            ticket: 0,
            poisoned: false,
            state: model.new_state(),
            delta: if model.config().kind == Kind::Dram { vec![0.0; p] } else { Vec::new() },
        }
    }

    /// Checks that the session belongs to `m`.
    fn check_model(&self, m: &DramModel) -> Result<(), CapiError> {
        if self.model_id != m.id() {
            return Err(CapiError::new(
                DramStatus::WrongModel,
                format!(
                    "the session belongs to model handle #{}, not to this one (#{}): \
                     step a session with the model it was created from",
                    self.model_id,
                    m.id()
                ),
            ));
        }
        Ok(())
    }

    /// Checks that the session belongs to `m` and is not poisoned.
    pub(crate) fn check_usable(&self, m: &DramModel) -> Result<(), CapiError> {
        self.check_model(m)?;
        if self.poisoned {
            return Err(CapiError::new(
                DramStatus::Poisoned,
                "a panic interrupted an earlier step of this session: reset it before stepping again",
            ));
        }
        Ok(())
    }
}

impl DramSession {
    /// The state a batched step advances, the session marked as mid-step
    /// until [`DramSession::end_batch`] (so that a panic in between leaves
    /// it poisoned, as one in [`step_one`] does).
    pub(crate) fn begin_batch(&mut self) -> &mut ForecastState {
        self.poisoned = true;
        &mut self.state
    }

    /// After the batched step (successful or not: the forecaster leaves the
    /// states as they were on an error): usable again, and the residual
    /// vector of that step kept for `dram_session_delta`.
    pub(crate) fn end_batch(&mut self) {
        self.poisoned = false;
        if !self.delta.is_empty() {
            self.delta.copy_from_slice(self.state.last_delta());
        }
    }
}

/// One step of a usable session of `m` (inputs of the model's lengths):
/// observed when `avatar_pose` is given, free-running otherwise. Returns
/// the forecast pose `[p]`.
pub(crate) fn step_one<'s>(
    m: &DramModel,
    s: &'s mut DramSession,
    avatar_audio: &[f32],
    avatar_pose: Option<&[f32]>,
    human_audio: &[f32],
    human_pose: &[f32],
) -> Result<&'s [f32], CapiError> {
    let k = kernels();
    s.poisoned = true;
    hooks::maybe_panic("step_one");
    let r = match avatar_pose {
        Some(y) => m.model().step_observed(k, &mut s.state, avatar_audio, y, human_audio, human_pose),
        None => m.model().step(k, &mut s.state, avatar_audio, human_audio, human_pose),
    };
    // The forecaster leaves the state as it was on an error: usable either way.
    s.poisoned = false;
    let out = r.map_err(CapiError::from_model)?;
    if let Some(d) = out.delta {
        s.delta.copy_from_slice(d);
    }
    Ok(out.pose)
}

/// Creates a session of `model`, at the start of a sequence with the
/// previous pose the mean avatar pose of the training data.
///
/// # Safety
/// `model` is NULL or a live model handle; `out` is NULL or valid for a
/// write of one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_new(model: *const DramModel, out: *mut *mut DramSession) -> DramStatus {
    guard::call("dram_session_new", || {
        // Safety: per this function's contract.
        let mut out = unsafe { ptr::out("out", out) }?;
        out.set(std::ptr::null_mut());
        // Safety: per this function's contract.
        let m = unsafe { ptr::handle("model", model) }?;
        out.set(ptr::into_handle(DramSession::new(m)));
        Ok(())
    })
}

/// Creates an independent copy of a session (same model, same state):
/// a snapshot to step speculatively or to restore later.
///
/// # Safety
/// `session` is NULL or a live session handle not being stepped by another
/// thread; `out` is NULL or valid for a write of one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_clone(session: *const DramSession, out: *mut *mut DramSession) -> DramStatus {
    guard::call("dram_session_clone", || {
        // Safety: per this function's contract.
        let mut out = unsafe { ptr::out("out", out) }?;
        out.set(std::ptr::null_mut());
        // Safety: per this function's contract.
        let s = unsafe { ptr::handle("session", session) }?;
        if s.poisoned {
            return Err(CapiError::new(
                DramStatus::Poisoned,
                "a panic interrupted a step of this session: reset it first",
            ));
        }
        let mut copy = s.clone();
        copy.ticket = 0;
        out.set(ptr::into_handle(copy));
        Ok(())
    })
}

/// Frees a session; NULL is a no-op. Works whether or not its model is still alive.
///
/// # Safety
/// `session` is NULL or a live session handle, not in use by another thread
/// and not used again after this call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_free(session: *mut DramSession) -> DramStatus {
    guard::call("dram_session_free", || {
        // Safety: per this function's contract.
        unsafe { ptr::free_handle("session", session) }
    })
}

/// Back to the start of a sequence: frame count 0, every buffer of past
/// frames cleared, and the previous avatar pose set to `pose` (`[p]`, raw)
/// or, when `pose` is NULL with `pose_len` 0, to the mean avatar pose of
/// the training data. Also clears `DRAM_STATUS_POISONED`.
///
/// # Safety
/// `model` and `session` are NULL or live handles (the session not in use by
/// another thread); `pose` is NULL or valid for reads of `pose_len` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_reset(
    model: *const DramModel,
    session: *mut DramSession,
    pose: *const f32,
    pose_len: usize,
) -> DramStatus {
    guard::call("dram_session_reset", || {
        // Safety: per this function's contract.
        let (m, s) = unsafe { (ptr::handle("model", model)?, ptr::handle_mut("session", session)?) };
        s.check_model(m)?;
        let p = m.model().config().p;
        // Safety: per this function's contract.
        let pose = unsafe { ptr::optional_input_exact("pose", pose, pose_len, p, &POSE) }?;
        match pose {
            Some(pose) => s.state.reset_with_pose(m.model(), pose).map_err(CapiError::from_model)?,
            None => s.state.reset(),
        }
        s.delta.fill(0.0);
        s.poisoned = false;
        Ok(())
    })
}

/// The common body of the two single-session steps.
///
/// # Safety
/// The contract of [`dram_session_step_observed`] (with `avatar_pose`
/// absent for a free-running step).
unsafe fn step_c(
    model: *const DramModel,
    session: *mut DramSession,
    avatar_audio: (*const f32, usize),
    avatar_pose: Option<(*const f32, usize)>,
    human_audio: (*const f32, usize),
    human_pose: (*const f32, usize),
    pose_out: (*mut f32, usize),
) -> Result<(), CapiError> {
    // Safety: per the callers' contracts, for every pointer below.
    unsafe {
        let m = ptr::handle("model", model)?;
        let s = ptr::handle_mut("session", session)?;
        s.check_usable(m)?;
        let (a, p) = (m.model().config().a, m.model().config().p);
        let aa = ptr::input_exact("avatar_audio", avatar_audio.0, avatar_audio.1, a, &AUDIO)?;
        let ap = match avatar_pose {
            Some((y, n)) => Some(ptr::input_exact("avatar_pose", y, n, p, &POSE)?),
            None => None,
        };
        let ha = ptr::input_exact("human_audio", human_audio.0, human_audio.1, a, &AUDIO)?;
        let hp = ptr::input_exact("human_pose", human_pose.0, human_pose.1, p, &POSE)?;
        let mut out = ptr::out_exact("pose_out", pose_out.0, pose_out.1, p, &POSE)?;
        let inputs = [("avatar_audio", aa), ("human_audio", ha), ("human_pose", hp)];
        for (name, v) in inputs.into_iter().chain(ap.map(|v| ("avatar_pose", v))) {
            if out.overlaps(v) {
                return Err(CapiError::invalid(format!("`pose_out` overlaps `{name}`: use a separate output buffer")));
            }
        }
        let pose = step_one(m, s, aa, ap, ha, hp)?;
        out.write(0, pose)
    }
}

/// One free-running step: the avatar's audio `[a]`, the interlocutor's
/// audio `[a]` and pose `[p]` of the latest frame in (raw, as recorded),
/// the forecast of the avatar's pose of the next frame out (`pose_out [p]`);
/// the avatar's previous pose is the session's previous forecast.
///
/// # Safety
/// `model` and `session` are NULL or live handles (the session not in use
/// by another thread); each input is NULL or valid for reads of its length
/// in floats; `pose_out` is NULL or valid for writes of `pose_out_len` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_step(
    model: *const DramModel,
    session: *mut DramSession,
    avatar_audio: *const f32,
    avatar_audio_len: usize,
    human_audio: *const f32,
    human_audio_len: usize,
    human_pose: *const f32,
    human_pose_len: usize,
    pose_out: *mut f32,
    pose_out_len: usize,
) -> DramStatus {
    guard::call("dram_session_step", || {
        // Safety: this function's contract is `step_c`'s.
        unsafe {
            step_c(
                model,
                session,
                (avatar_audio, avatar_audio_len),
                None,
                (human_audio, human_audio_len),
                (human_pose, human_pose_len),
                (pose_out, pose_out_len),
            )
        }
    })
}

/// One step with the avatar's observed pose of the latest frame
/// (`avatar_pose [p]`, raw) instead of the previous forecast: how a session
/// is seeded with recorded frames before it runs free. Otherwise as
/// `dram_session_step`.
///
/// # Safety
/// As [`dram_session_step`], and `avatar_pose` is NULL or valid for reads of
/// `avatar_pose_len` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_step_observed(
    model: *const DramModel,
    session: *mut DramSession,
    avatar_audio: *const f32,
    avatar_audio_len: usize,
    avatar_pose: *const f32,
    avatar_pose_len: usize,
    human_audio: *const f32,
    human_audio_len: usize,
    human_pose: *const f32,
    human_pose_len: usize,
    pose_out: *mut f32,
    pose_out_len: usize,
) -> DramStatus {
    guard::call("dram_session_step_observed", || {
        // Safety: this function's contract is `step_c`'s.
        unsafe {
            step_c(
                model,
                session,
                (avatar_audio, avatar_audio_len),
                Some((avatar_pose, avatar_pose_len)),
                (human_audio, human_audio_len),
                (human_pose, human_pose_len),
                (pose_out, pose_out_len),
            )
        }
    })
}

/// The number of steps since the session was created or last reset.
///
/// # Safety
/// `session` is NULL or a live session handle not being stepped by another
/// thread; `frames` is NULL or valid for a write of one `uint64_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_frames(session: *const DramSession, frames: *mut u64) -> DramStatus {
    guard::call("dram_session_frames", || {
        // Safety: per this function's contract.
        let (s, mut frames) = unsafe { (ptr::handle("session", session)?, ptr::out("frames", frames)?) };
        frames.set(s.state.frames());
        Ok(())
    })
}

/// DRAM's dyadic residual vector `delta = tanh|zd - zm|` of the last step
/// (`delta_out [p]`, one value in [0, 1) per pose value: 0 follows the
/// monadic forecast, near 1 the dyadic one); zeros before the first step.
/// Only for kind `"dram"`: `DRAM_STATUS_INVALID_ARGUMENT` for other kinds.
///
/// # Safety
/// `model` and `session` are NULL or live handles (the session not being
/// stepped by another thread); `delta_out` is NULL or valid for writes of
/// `delta_out_len` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_delta(
    model: *const DramModel,
    session: *const DramSession,
    delta_out: *mut f32,
    delta_out_len: usize,
) -> DramStatus {
    guard::call("dram_session_delta", || {
        // Safety: per this function's contract.
        let (m, s) = unsafe { (ptr::handle("model", model)?, ptr::handle("session", session)?) };
        s.check_model(m)?;
        let kind = m.model().config().kind;
        if kind != Kind::Dram {
            return Err(CapiError::invalid(format!("a `{kind}` model has no residual vector (only `dram` has)")));
        }
        // Safety: per this function's contract.
        let mut out = unsafe { ptr::out_exact("delta_out", delta_out, delta_out_len, s.delta.len(), &POSE) }?;
        out.write(0, &s.delta)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{Inputs, ModelHandle, SessionHandle, last_error, tiny_model};
    use dram_model::{Variant, kernels};
    use std::ptr::{null, null_mut};

    /// Every kind and variant: the C steps give the Rust forecaster's
    /// outputs bit for bit (seeded, then free-running, then reset to a pose).
    #[test]
    fn steps_equal_the_rust_forecaster_every_kind_and_variant() {
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in Kind::ALL {
                let m = tiny_model(kind, variant, 5);
                let h = ModelHandle::from_model(&m);
                let mut s = SessionHandle::new(&h);
                let mut rs = m.new_state();
                let k = kernels();
                for t in 0..40 {
                    let x = Inputs::random(3, 8, t);
                    let mut out = [0.0f32; 8];
                    let want = if t < 5 {
                        assert_eq!(s.step_observed(&h, &x, &mut out), DramStatus::Ok);
                        m.step_observed(k, &mut rs, &x.aa, &x.ap, &x.ha, &x.hp).unwrap()
                    } else {
                        if t == 25 {
                            assert_eq!(s.reset(&h, Some(&x.ap)), DramStatus::Ok);
                            rs.reset_with_pose(&m, &x.ap).unwrap();
                        }
                        assert_eq!(s.step(&h, &x, &mut out), DramStatus::Ok);
                        m.step(k, &mut rs, &x.aa, &x.ha, &x.hp).unwrap()
                    };
                    assert_eq!(out, want.pose, "{kind} {variant} frame {t}");
                    if kind == Kind::Dram {
                        let mut d = [0.0f32; 8];
                        // Safety: live handles, `d` valid for 8 floats.
                        assert_eq!(unsafe { dram_session_delta(h.0, s.0, d.as_mut_ptr(), 8) }, DramStatus::Ok);
                        assert_eq!(&d[..], want.delta.unwrap());
                    }
                }
                assert_eq!(s.frames(), 15);
            }
        }
    }

    #[test]
    fn reset_clone_and_frames() {
        let m = tiny_model(Kind::Dram, Variant::Tcn, 8);
        let h = ModelHandle::from_model(&m);
        let mut a = SessionHandle::new(&h);
        let x = Inputs::random(3, 8, 1);
        let mut first = [0.0f32; 8];
        assert_eq!(a.step(&h, &x, &mut first), DramStatus::Ok);
        let mut b = a.try_clone().unwrap();
        let (mut oa, mut ob) = ([0.0f32; 8], [0.0f32; 8]);
        assert_eq!(a.step(&h, &x, &mut oa), DramStatus::Ok);
        assert_eq!(b.step(&h, &x, &mut ob), DramStatus::Ok);
        assert_eq!(oa, ob, "a clone continues exactly like its original");
        assert_ne!(oa, first, "the second step depends on the first");
        assert_eq!((a.frames(), b.frames()), (2, 2));
        assert_eq!(a.reset(&h, None), DramStatus::Ok);
        assert_eq!(a.frames(), 0);
        let mut again = [0.0f32; 8];
        assert_eq!(a.step(&h, &x, &mut again), DramStatus::Ok);
        assert_eq!(again, first, "a reset session starts over");
        let mut d = [1.0f32; 8];
        assert_eq!(a.reset(&h, None), DramStatus::Ok);
        // Safety: live handles, `d` valid for 8 floats.
        assert_eq!(unsafe { dram_session_delta(h.0, a.0, d.as_mut_ptr(), 8) }, DramStatus::Ok);
        assert_eq!(d, [0.0; 8], "reset clears the residual vector");
    }

    /// Each bad input has its own status and a message naming the argument,
    /// and the session then steps exactly like one that never saw it.
    #[test]
    fn bad_inputs_have_their_own_status_and_leave_the_session_usable() {
        let m = tiny_model(Kind::Dram, Variant::Lstm, 9);
        let h = ModelHandle::from_model(&m);
        let twin_of_m = ModelHandle::from_model(&m);
        let other = ModelHandle::from_model(&tiny_model(Kind::AvatarAudio, Variant::Tcn, 9));
        let mut s = SessionHandle::new(&h);
        let mut clean = SessionHandle::new(&h);
        let x = Inputs::random(3, 8, 4);
        let mut out = [0.0f32; 8];
        let mut nan = x.clone();
        nan.hp[5] = f32::NAN;
        let mut inf = x.clone();
        inf.aa[2] = f32::INFINITY;
        let mut seeded_nan = x.clone();
        seeded_nan.ap[0] = f32::NAN;
        let (aa, ha, hp, o) = (x.aa.as_ptr(), x.ha.as_ptr(), x.hp.as_ptr(), out.as_mut_ptr());
        type Case<'a> = (DramStatus, &'static str, &'static str, Box<dyn Fn(&mut SessionHandle) -> DramStatus + 'a>);
        let mut cases: Vec<Case<'_>> = Vec::new();
        let step = "dram_session_step";
        let observed = "dram_session_step_observed";
        let reset = "dram_session_reset";
        macro_rules! raw {
            ($call:expr) => {
                Box::new(move |s: &mut SessionHandle| {
                    // Safety: every handle is NULL, live, or (InvalidHandle cases)
                    // another live handle whose tag is read; every buffer is
                    // valid for the length passed.
                    unsafe { ($call)(s.0) }
                })
            };
        }
        use DramStatus::*;
        cases.push((
            NullPointer,
            step,
            "`model` is NULL",
            raw!(|s| dram_session_step(null(), s, aa, 3, ha, 3, hp, 8, o, 8)),
        ));
        cases.push((
            NullPointer,
            step,
            "`session` is NULL",
            raw!(|_| dram_session_step(h.0, null_mut(), aa, 3, ha, 3, hp, 8, o, 8)),
        ));
        cases.push((
            NullPointer,
            step,
            "`human_audio` is NULL",
            raw!(|s| dram_session_step(h.0, s, aa, 3, null(), 3, hp, 8, o, 8)),
        ));
        cases.push((
            NullPointer,
            step,
            "`pose_out` is NULL",
            raw!(|s| dram_session_step(h.0, s, aa, 3, ha, 3, hp, 8, null_mut(), 8)),
        ));
        cases.push((
            NullPointer,
            observed,
            "`avatar_pose` is NULL",
            raw!(|s| dram_session_step_observed(h.0, s, aa, 3, null(), 0, ha, 3, hp, 8, o, 8)),
        ));
        cases.push((
            BadLength,
            step,
            "`human_pose_len` is 7, expected 8 (p, the model's pose dimension)",
            raw!(|s| dram_session_step(h.0, s, aa, 3, ha, 3, hp, 7, o, 8)),
        ));
        cases.push((
            BadLength,
            step,
            "`avatar_audio_len` is 2, expected 3 (a, the model's audio dimension)",
            raw!(|s| dram_session_step(h.0, s, aa, 2, ha, 3, hp, 8, o, 8)),
        ));
        cases.push((
            BadLength,
            step,
            "`pose_out_len` is 9, expected 8",
            raw!(|s| dram_session_step(h.0, s, aa, 3, ha, 3, hp, 8, o, 9)),
        ));
        cases.push((
            NonFinite,
            step,
            "`human_pose` has a non-finite value (NaN or infinity) at index 5",
            Box::new(|s| s.step(&h, &nan, &mut [0.0; 8])),
        ));
        cases.push((
            NonFinite,
            step,
            "`avatar_audio` has a non-finite value (NaN or infinity) at index 2",
            Box::new(|s| s.step(&h, &inf, &mut [0.0; 8])),
        ));
        cases.push((
            NonFinite,
            observed,
            "`avatar_pose` has a non-finite value",
            Box::new(|s| s.step_observed(&h, &seeded_nan, &mut [0.0; 8])),
        ));
        cases.push((
            WrongModel,
            step,
            "the session belongs to model handle",
            Box::new(|s| s.step(&twin_of_m, &x, &mut [0.0; 8])),
        ));
        cases.push((
            WrongModel,
            observed,
            "step a session with the model it was created from",
            Box::new(|s| s.step_observed(&other, &x, &mut [0.0; 8])),
        ));
        cases.push((
            InvalidHandle,
            step,
            "`session` is not a live DramSession handle",
            raw!(|_| dram_session_step(h.0, h.0.cast_mut().cast(), aa, 3, ha, 3, hp, 8, o, 8)),
        ));
        cases.push((
            InvalidHandle,
            step,
            "`model` is not a live DramModel handle",
            raw!(|s: *mut DramSession| dram_session_step(s.cast(), s, aa, 3, ha, 3, hp, 8, o, 8)),
        ));
        cases.push((
            InvalidArgument,
            step,
            "`pose_out` overlaps `human_pose`",
            raw!(|s| dram_session_step(h.0, s, aa, 3, ha, 3, hp, 8, hp.cast_mut(), 8)),
        ));
        cases.push((WrongModel, reset, "belongs to model handle", Box::new(|s| s.reset(&twin_of_m, None))));
        cases.push((BadLength, reset, "`pose_len` is 4, expected 8", raw!(|s| dram_session_reset(h.0, s, hp, 4))));
        cases.push((NullPointer, reset, "`pose` is NULL", raw!(|s| dram_session_reset(h.0, s, null(), 8))));
        cases.push((NonFinite, reset, "`pose` has a non-finite value", Box::new(|s| s.reset(&h, Some(&nan.hp)))));
        let k = kernels();
        let mut rs = m.new_state();
        for (t, (status, name, msg, call)) in cases.iter().enumerate() {
            // A good step first, so a failed call has a state to spoil.
            let y = Inputs::random(3, 8, 100 + t as u64);
            let (mut o1, mut o2) = ([0.0f32; 8], [0.0f32; 8]);
            assert_eq!(s.step(&h, &y, &mut o1), DramStatus::Ok);
            assert_eq!(clean.step(&h, &y, &mut o2), DramStatus::Ok);
            assert_eq!(call(&mut s), *status, "case {t}: {msg}");
            let e = last_error();
            assert!(
                e.starts_with(&format!("{name}: ")) && e.contains(msg),
                "case {t}: {e:?} should name {name} and contain {msg:?}"
            );
            assert_eq!((o1, s.frames()), (o2, clean.frames()), "case {t}");
            let want = m.step(k, &mut rs, &y.aa, &y.ha, &y.hp).unwrap().pose.to_vec();
            assert_eq!(&o1[..], want, "case {t}: the failed call changed nothing");
        }
        assert_eq!(out, [0.0; 8], "no failed call wrote its output");
    }

    #[test]
    fn a_session_of_a_freed_model_is_rejected_and_can_still_be_freed() {
        let m = tiny_model(Kind::HumanMonadic, Variant::Tcn, 2);
        let mut h = ModelHandle::from_model(&m);
        let mut s = SessionHandle::new(&h);
        drop(std::mem::replace(&mut h, ModelHandle::from_model(&m)));
        assert_eq!(s.step(&h, &Inputs::random(3, 8, 1), &mut [0.0; 8]), DramStatus::WrongModel);
        // Safety: a live session handle, freed once (the wrapper is forgotten).
        assert_eq!(unsafe { dram_session_free(s.0) }, DramStatus::Ok);
        std::mem::forget(s);
        // Safety: NULL is a no-op.
        assert_eq!(unsafe { dram_session_free(null_mut()) }, DramStatus::Ok);
    }

    #[test]
    fn delta_only_for_dram() {
        let h = ModelHandle::from_model(&tiny_model(Kind::DramNoAttention, Variant::Tcn, 2));
        let s = SessionHandle::new(&h);
        let mut d = [0.0f32; 8];
        // Safety: live handles; `d` valid for 8 floats.
        let st = unsafe { dram_session_delta(h.0, s.0, d.as_mut_ptr(), 8) };
        assert_eq!(st, DramStatus::InvalidArgument);
        assert!(last_error().contains("a `dram_no_attention` model has no residual vector"), "{}", last_error());
        let h = ModelHandle::from_model(&tiny_model(Kind::Dram, Variant::Tcn, 2));
        let s = SessionHandle::new(&h);
        // Safety: as above.
        assert_eq!(unsafe { dram_session_delta(h.0, s.0, d.as_mut_ptr(), 7) }, DramStatus::BadLength);
    }

    /// A panic in the middle of a step is caught, poisons the session (its
    /// state may be half-updated), and a reset makes it usable again.
    #[test]
    fn a_panic_in_a_step_is_caught_and_poisons_the_session_until_reset() {
        let m = tiny_model(Kind::Dram, Variant::Tcn, 3);
        let h = ModelHandle::from_model(&m);
        let mut s = SessionHandle::new(&h);
        let x = Inputs::random(3, 8, 2);
        let mut out = [0.0f32; 8];
        hooks::panic_at("step_one");
        assert_eq!(s.step(&h, &x, &mut out), DramStatus::Panic);
        assert!(last_error().contains("forced panic at step_one"), "{}", last_error());
        assert_eq!(s.step(&h, &x, &mut out), DramStatus::Poisoned);
        assert!(s.try_clone().is_err(), "a poisoned session cannot be cloned");
        assert_eq!(s.reset(&h, None), DramStatus::Ok);
        assert_eq!(s.step(&h, &x, &mut out), DramStatus::Ok);
        let want = m.step(kernels(), &mut m.new_state(), &x.aa, &x.ha, &x.hp).unwrap().pose.to_vec();
        assert_eq!(&out[..], want);
    }

    /// What dram.h promises of threads: a model handle is shared (`Sync`),
    /// a session moves between threads (`Send`); sessions of one model step
    /// on several threads at once like on one, and each thread has its own
    /// last error.
    #[test]
    fn a_shared_model_steps_sessions_on_many_threads() {
        fn shared<T: Send + Sync>() {}
        fn moved<T: Send>() {}
        shared::<DramModel>();
        moved::<DramSession>();
        let m = tiny_model(Kind::Dram, Variant::Lstm, 12);
        let h = ModelHandle::from_model(&m);
        let want: Vec<Vec<f32>> = (0..4u64)
            .map(|i| {
                let mut rs = m.new_state();
                let mut out = Vec::new();
                for t in 0..20 {
                    let x = Inputs::random(3, 8, 10 * i + t);
                    out = m.step(kernels(), &mut rs, &x.aa, &x.ha, &x.hp).unwrap().pose.to_vec();
                }
                out
            })
            .collect();
        // The raw handle crosses threads as an address (the wrapper stays here).
        let addr = h.0 as usize;
        std::thread::scope(|scope| {
            for (i, want) in want.iter().enumerate() {
                scope.spawn(move || {
                    let model = addr as *const DramModel;
                    let mut s = null_mut();
                    // Safety: a live model handle (freed after the scope); valid out-pointers and buffers.
                    unsafe {
                        assert_eq!(dram_session_new(model, &mut s), DramStatus::Ok);
                        let mut out = [0.0f32; 8];
                        for t in 0..20 {
                            let x = Inputs::random(3, 8, 10 * i as u64 + t);
                            let st = dram_session_step(
                                model,
                                s,
                                x.aa.as_ptr(),
                                3,
                                x.ha.as_ptr(),
                                3,
                                x.hp.as_ptr(),
                                8,
                                out.as_mut_ptr(),
                                8,
                            );
                            assert_eq!(st, DramStatus::Ok);
                        }
                        assert_eq!(&out[..], &want[..], "thread {i}");
                        // A failure on this thread is this thread's last error only.
                        let st = dram_session_step(model, s, null(), 3, null(), 3, null(), 8, out.as_mut_ptr(), 8);
                        assert_eq!(st, DramStatus::NullPointer);
                        assert!(last_error().starts_with("dram_session_step: `avatar_audio` is NULL"));
                        assert_eq!(dram_session_free(s), DramStatus::Ok);
                    }
                });
            }
        });
        assert_eq!(last_error(), "", "the threads' errors are not this thread's");
    }
}
