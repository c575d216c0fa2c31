//! The batched step: `count` sessions of one model advance one frame in one
//! call, inputs and outputs as row-major `[count, dim]` matrices (row `i`
//! belongs to `sessions[i]`), each session observed or free-running.
//!
//! The call runs the model crate's batched step (`Model::step_batch`): one
//! matrix-matrix product per layer for all the sessions, so the weights are
//! read once per frame instead of once per session. It runs on the calling
//! thread (the C ABI has no thread pool); its scratch (the stepper, the list
//! of states, the output rows) is kept per calling thread and grows to the
//! largest `count` seen, after which a call allocates nothing. With f32
//! weights the forecasts equal `count` single steps up to the summation
//! order of the products (about 1e-6 relative); with int8 weights bit for
//! bit; at f16 the batched products read the f32 weights.
//!
//! Everything is checked before any session moves: on an error no session
//! has changed and `pose_out` is untouched. A panic inside the step leaves
//! every session of the call poisoned.

use crate::guard::{self, hooks};
use crate::model::DramModel;
use crate::ptr;
use crate::session::DramSession;
use crate::status::{CapiError, DramStatus};
use dram_model::{BatchInputs, BatchStepper, ForecastState, kernels};
use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The scratch of the batched steps of one calling thread.
#[derive(Default)]
struct Scratch {
    stepper: BatchStepper,
    /// Always empty between calls; only its allocation is kept.
    states: Vec<&'static mut ForecastState>,
    pose: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// An empty vector of references with `v`'s allocation (an in-place
/// `collect` of an empty iterator keeps the buffer: the no-allocation test
/// of the batched call checks that it does).
fn recycle<'b, T>(mut v: Vec<&mut T>) -> Vec<&'b mut T> {
    v.clear();
    v.into_iter().map(|_| unreachable!("the vector is empty")).collect()
}

/// One number per batch call, for the duplicate check (starts at 1: a new
/// session's ticket 0 never matches).
static NEXT_TICKET: AtomicU64 = AtomicU64::new(1);

fn rows(name: &str, count: usize, dim: usize) -> Result<usize, CapiError> {
    count.checked_mul(dim).ok_or_else(|| {
        CapiError::new(DramStatus::BadLength, format!("`count` {count} x {dim} values of `{name}` overflows size_t"))
    })
}

fn check_finite_rows(name: &str, v: &[f32], dim: usize, used: impl Fn(usize) -> bool) -> Result<(), CapiError> {
    for (i, row) in v.chunks_exact(dim).enumerate() {
        if !used(i) {
            continue;
        }
        if let Some(j) = row.iter().position(|x| !x.is_finite()) {
            return Err(CapiError::new(
                DramStatus::NonFinite,
                format!("`{name}` row {i} (sessions[{i}]) has a non-finite value (NaN or infinity) at index {j}"),
            ));
        }
    }
    Ok(())
}

fn at_index(i: usize, e: CapiError) -> CapiError {
    CapiError { status: e.status, message: format!("sessions[{i}]: {}", e.message) }
}

/// Advances `count` sessions of `model` by one frame. Row `i` of each
/// matrix belongs to `sessions[i]`:
/// - `avatar_audio [count, a]`, `human_audio [count, a]`, `human_pose [count, p]`:
///   the latest frame's inputs, raw;
/// - `avatar_pose [count, p]`, optional (NULL with length 0: every session
///   runs free): the avatar's observed poses;
/// - `observed [count]`, optional (NULL with length 0: every row of
///   `avatar_pose` is used): `observed[i] != 0` steps session `i` with row `i`
///   of `avatar_pose` (seeding), 0 runs it free (its row is not read, and
///   may hold anything); requires `avatar_pose`;
/// - `pose_out [count, p]`: the forecasts.
///
/// `count` may be 0 (every pointer may then be NULL). A session may appear
/// only once; all must belong to `model`.
///
/// # Safety
/// `model` is NULL or a live model handle; `sessions` is NULL or valid for
/// reads of `count` pointers, each NULL or a live session handle not in use
/// by another thread; each matrix is NULL or valid for its length in floats
/// (`observed` in bytes); `pose_out` does not overlap any input.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dram_session_step_batch(
    model: *const DramModel,
    sessions: *const *mut DramSession,
    count: usize,
    avatar_audio: *const f32,
    avatar_audio_len: usize,
    avatar_pose: *const f32,
    avatar_pose_len: usize,
    observed: *const u8,
    observed_len: usize,
    human_audio: *const f32,
    human_audio_len: usize,
    human_pose: *const f32,
    human_pose_len: usize,
    pose_out: *mut f32,
    pose_out_len: usize,
) -> DramStatus {
    guard::call("dram_session_step_batch", || {
        // Safety: per this function's contract.
        let m = unsafe { ptr::handle("model", model) }?;
        let (a, p) = (m.model().config().a, m.model().config().p);
        let (na, np) = (rows("avatar_audio", count, a)?, rows("human_pose", count, p)?);
        // Safety: per this function's contract, for every buffer.
        let (list, aa, ap, obs, ha, hp, mut out) = unsafe {
            (
                ptr::input("sessions", sessions, count)?,
                ptr::input_exact(
                    "avatar_audio",
                    avatar_audio,
                    avatar_audio_len,
                    na,
                    &format_args!("count x a = {count} x {a}"),
                )?,
                ptr::optional_input_exact(
                    "avatar_pose",
                    avatar_pose,
                    avatar_pose_len,
                    np,
                    &format_args!("count x p = {count} x {p}"),
                )?,
                ptr::optional_input_exact("observed", observed, observed_len, count, &"count")?,
                ptr::input_exact(
                    "human_audio",
                    human_audio,
                    human_audio_len,
                    na,
                    &format_args!("count x a = {count} x {a}"),
                )?,
                ptr::input_exact(
                    "human_pose",
                    human_pose,
                    human_pose_len,
                    np,
                    &format_args!("count x p = {count} x {p}"),
                )?,
                ptr::out_exact("pose_out", pose_out, pose_out_len, np, &format_args!("count x p = {count} x {p}"))?,
            )
        };
        if obs.is_some() && ap.is_none() {
            return Err(CapiError::invalid("`observed` is given but `avatar_pose` is NULL"));
        }
        let inputs = [("avatar_audio", aa), ("human_audio", ha), ("human_pose", hp)];
        for (name, v) in inputs.into_iter().chain(ap.map(|v| ("avatar_pose", v))) {
            if out.overlaps(v) {
                return Err(CapiError::invalid(format!("`pose_out` overlaps `{name}`: use a separate output buffer")));
            }
        }
        // The other two inputs are not floats, but a reference to them must
        // not alias the output either.
        let others = [("observed", obs.is_some_and(|o| out.overlaps(o))), ("sessions", out.overlaps(list))];
        if let Some((name, _)) = others.iter().find(|(_, hit)| *hit) {
            return Err(CapiError::invalid(format!("`pose_out` overlaps `{name}`: use a separate output buffer")));
        }
        let is_observed = |i: usize| ap.is_some() && obs.is_none_or(|o| o.get(i).is_some_and(|&b| b != 0));
        let ticket = NEXT_TICKET.fetch_add(1, Ordering::Relaxed);
        for (i, &sp) in list.iter().enumerate() {
            // Safety: per this function's contract (each entry is NULL or a
            // live session handle; duplicates are caught just below, before
            // any two references to one session exist at once).
            let s = unsafe { ptr::handle_mut("session", sp) }.map_err(|e| at_index(i, e))?;
            s.check_usable(m).map_err(|e| at_index(i, e))?;
            if s.ticket == ticket {
                let j = list.iter().position(|&q| q == sp).unwrap_or(i);
                return Err(CapiError::invalid(format!("sessions[{i}] is the same session as sessions[{j}]")));
            }
            s.ticket = ticket;
        }
        check_finite_rows("avatar_audio", aa, a, |_| true)?;
        if let Some(ap) = ap {
            check_finite_rows("avatar_pose", ap, p, is_observed)?;
        }
        check_finite_rows("human_audio", ha, a, |_| true)?;
        check_finite_rows("human_pose", hp, p, |_| true)?;
        // The scratch is taken out of the thread-local for the call (so no
        // borrow is held while the model runs); a thread being torn down
        // gets a fresh one.
        let mut sc = SCRATCH.try_with(|c| c.take()).unwrap_or_default();
        let mut states: Vec<&mut ForecastState> = recycle(std::mem::take(&mut sc.states));
        for (i, &sp) in list.iter().enumerate() {
            // Safety: as in the check loop; the sessions are distinct (the
            // duplicate check passed), so these references are disjoint.
            let s = unsafe { ptr::handle_mut("session", sp) }.map_err(|e| at_index(i, e))?;
            states.push(s.begin_batch());
        }
        hooks::maybe_panic("step_batch");
        sc.pose.resize(np, 0.0);
        let inputs = BatchInputs { avatar_audio: aa, human_audio: ha, human_pose: hp, avatar_pose: ap, observed: obs };
        let r = m.model().step_batch(kernels(), &mut sc.stepper, &mut states, &inputs, &mut sc.pose, None);
        sc.states = recycle(states);
        for (i, &sp) in list.iter().enumerate() {
            // Safety: as above; the references of `states` are gone.
            unsafe { ptr::handle_mut::<DramSession>("session", sp) }.map_err(|e| at_index(i, e))?.end_batch();
        }
        let written = r.map_err(CapiError::from_model).and_then(|()| out.write(0, &sc.pose[..np]));
        let _ = SCRATCH.try_with(|c| c.replace(sc));
        written
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{Inputs, ModelHandle, SessionHandle, last_error, tiny_model, values};
    use dram_model::{Kind, Variant, WeightPrecision};
    use std::ptr::{null, null_mut};

    /// Matrices of `n` sessions' inputs.
    struct Batch {
        aa: Vec<f32>,
        ap: Vec<f32>,
        ha: Vec<f32>,
        hp: Vec<f32>,
        obs: Vec<u8>,
    }

    impl Batch {
        fn random(n: usize, seed: u64) -> Batch {
            let rows: Vec<Inputs> = (0..n).map(|i| Inputs::random(3, 8, seed * 100 + i as u64)).collect();
            let cat = |f: fn(&Inputs) -> &Vec<f32>| rows.iter().flat_map(|r| f(r).iter().copied()).collect();
            Batch {
                aa: cat(|r| &r.aa),
                ap: cat(|r| &r.ap),
                ha: cat(|r| &r.ha),
                hp: cat(|r| &r.hp),
                obs: values(n, seed, 0.0, 1.0).iter().map(|&v| (v < 0.4) as u8).collect(),
            }
        }

        fn row(&self, i: usize) -> Inputs {
            Inputs {
                aa: self.aa[3 * i..3 * i + 3].to_vec(),
                ap: self.ap[8 * i..8 * i + 8].to_vec(),
                ha: self.ha[3 * i..3 * i + 3].to_vec(),
                hp: self.hp[8 * i..8 * i + 8].to_vec(),
            }
        }

        /// The batched call; `pose`: with `avatar_pose`; `mask`: with `observed`.
        fn step(
            &self,
            m: &ModelHandle,
            list: &[*mut DramSession],
            pose: bool,
            mask: bool,
            out: &mut [f32],
        ) -> DramStatus {
            let (ap, apn) = if pose { (self.ap.as_ptr(), self.ap.len()) } else { (null(), 0) };
            let (ob, obn) = if mask { (self.obs.as_ptr(), self.obs.len()) } else { (null(), 0) };
            // Safety: live handles; every buffer valid for its length.
            unsafe {
                dram_session_step_batch(
                    m.0,
                    list.as_ptr(),
                    list.len(),
                    self.aa.as_ptr(),
                    self.aa.len(),
                    ap,
                    apn,
                    ob,
                    obn,
                    self.ha.as_ptr(),
                    self.ha.len(),
                    self.hp.as_ptr(),
                    self.hp.len(),
                    out.as_mut_ptr(),
                    out.len(),
                )
            }
        }
    }

    /// A batch step equals single steps of each session (with f32 weights
    /// to 1e-5, the summation order of the batched products; with int8
    /// weights bit for bit), poses and residual vectors, with every session
    /// free, every session observed, and a mixed mask; for both variants
    /// and a DRAM and a single-network kind.
    #[test]
    fn batch_equals_single_steps() {
        let cases = [Variant::Tcn, Variant::Lstm]
            .into_iter()
            .flat_map(|v| [Kind::Dram, Kind::EarlyFusion].map(|k| (v, k)))
            .flat_map(|vk| [WeightPrecision::F32, WeightPrecision::Int8].map(|w| (vk, w)));
        for ((variant, kind), precision) in cases {
            {
                let h = ModelHandle::from_model(&tiny_model(kind, variant, 21)).at_precision(precision);
                let n = 5;
                let batched: Vec<SessionHandle> = (0..n).map(|_| SessionHandle::new(&h)).collect();
                let mut single: Vec<SessionHandle> = (0..n).map(|_| SessionHandle::new(&h)).collect();
                let list: Vec<*mut DramSession> = batched.iter().map(|s| s.0).collect();
                for t in 0..30u64 {
                    let b = Batch::random(n, t);
                    let (pose, mask) = match t % 3 {
                        0 => (false, false),
                        1 => (true, false),
                        _ => (true, true),
                    };
                    let mut out = vec![0.0f32; n * 8];
                    assert_eq!(b.step(&h, &list, pose, mask, &mut out), DramStatus::Ok, "{}", last_error());
                    for (i, s) in single.iter_mut().enumerate() {
                        let mut o = [0.0f32; 8];
                        let obs = pose && (!mask || b.obs[i] != 0);
                        let st =
                            if obs { s.step_observed(&h, &b.row(i), &mut o) } else { s.step(&h, &b.row(i), &mut o) };
                        assert_eq!(st, DramStatus::Ok);
                        let what = format!("{kind} {variant} {precision} frame {t} session {i}");
                        close(&out[8 * i..8 * i + 8], &o, precision, &what);
                        if kind == Kind::Dram {
                            close(&batched[i].delta(&h), &s.delta(&h), precision, &format!("delta of {what}"));
                        }
                    }
                }
                assert!(batched.iter().all(|s| s.frames() == 30));
            }
        }
    }

    /// `got == want` with int8 weights, else within `1e-5 (1 + |want|)`.
    fn close(got: &[f32], want: &[f32], precision: WeightPrecision, what: &str) {
        if precision == WeightPrecision::Int8 {
            assert_eq!(got, want, "{what}");
            return;
        }
        for (j, (&g, &w)) in got.iter().zip(want).enumerate() {
            assert!((g - w).abs() <= 1e-5 * (1.0 + w.abs()), "{what} value {j}: {g} against {w}");
        }
    }

    /// A panic inside the batched step is caught and leaves every session of
    /// the call poisoned (their states may be half-updated); the others in a
    /// later call step on; resets make them usable again.
    #[test]
    fn a_panic_in_a_batch_poisons_its_sessions() {
        let h = ModelHandle::from_model(&tiny_model(Kind::Dram, Variant::Tcn, 6));
        let s: Vec<SessionHandle> = (0..3).map(|_| SessionHandle::new(&h)).collect();
        let list: Vec<*mut DramSession> = s.iter().map(|s| s.0).collect();
        let b = Batch::random(2, 9);
        let mut out = vec![0.0f32; 16];
        crate::guard::hooks::panic_at("step_batch");
        assert_eq!(b.step(&h, &list[..2], false, false, &mut out), DramStatus::Panic);
        assert!(last_error().contains("forced panic at step_batch"), "{}", last_error());
        assert_eq!(b.step(&h, &list[..2], false, false, &mut out), DramStatus::Poisoned);
        assert_eq!(b.step(&h, &list[1..], false, false, &mut out), DramStatus::Poisoned);
        assert!(last_error().contains("sessions[0]"), "{}", last_error());
        assert_eq!(Batch::random(1, 9).step(&h, &list[2..], false, false, &mut out[..8]), DramStatus::Ok);
        let mut s = s;
        for x in &mut s[..2] {
            assert_eq!(x.reset(&h, None), DramStatus::Ok);
        }
        assert_eq!(b.step(&h, &list[..2], false, false, &mut out), DramStatus::Ok);
    }

    #[test]
    fn empty_batches_and_unread_rows() {
        let h = ModelHandle::from_model(&tiny_model(Kind::Dram, Variant::Tcn, 2));
        // Safety: count 0, every pointer NULL.
        let st = unsafe {
            dram_session_step_batch(
                h.0,
                null(),
                0,
                null(),
                0,
                null(),
                0,
                null(),
                0,
                null(),
                0,
                null(),
                0,
                null_mut(),
                0,
            )
        };
        assert_eq!(st, DramStatus::Ok);
        // The avatar pose rows of free-running sessions are not read: NaN there is fine.
        let s = [SessionHandle::new(&h), SessionHandle::new(&h)];
        let list = [s[0].0, s[1].0];
        let mut b = Batch::random(2, 3);
        b.obs = vec![1, 0];
        b.ap[8 + 3] = f32::NAN;
        let mut out = [0.0f32; 16];
        assert_eq!(b.step(&h, &list, true, true, &mut out), DramStatus::Ok);
        b.obs = vec![0, 1];
        assert_eq!(b.step(&h, &list, true, true, &mut out), DramStatus::NonFinite);
        assert!(last_error().contains("`avatar_pose` row 1 (sessions[1]) has a non-finite value"), "{}", last_error());
    }

    /// Every bad batch: its own status and message, and no session moved.
    #[test]
    fn bad_batches_change_nothing() {
        let h = ModelHandle::from_model(&tiny_model(Kind::Dram, Variant::Lstm, 4));
        let other = ModelHandle::from_model(&tiny_model(Kind::Dram, Variant::Lstm, 4));
        let s: Vec<SessionHandle> = (0..3).map(|_| SessionHandle::new(&h)).collect();
        let stranger = SessionHandle::new(&other);
        let list: Vec<*mut DramSession> = s.iter().map(|s| s.0).collect();
        let b = Batch::random(3, 1);
        let mut out = vec![0.0f32; 24];
        let check = |st: DramStatus, want: DramStatus, msg: &str, out: &[f32]| {
            let e = last_error();
            assert_eq!(st, want, "{e}");
            assert!(e.starts_with("dram_session_step_batch: ") && e.contains(msg), "{e:?} should contain {msg:?}");
            assert!(s.iter().all(|s| s.frames() == 0), "no session moved ({msg})");
            assert!(out.iter().all(|&v| v == 0.0), "pose_out untouched ({msg})");
        };
        let dup = vec![list[0], list[1], list[0]];
        check(
            b.step(&h, &dup, false, false, &mut out),
            DramStatus::InvalidArgument,
            "sessions[2] is the same session as sessions[0]",
            &out,
        );
        let mixed = vec![list[0], stranger.0, list[2]];
        check(
            b.step(&h, &mixed, false, false, &mut out),
            DramStatus::WrongModel,
            "sessions[1]: the session belongs to model handle",
            &out,
        );
        let with_null = vec![list[0], list[1], null_mut()];
        check(
            b.step(&h, &with_null, false, false, &mut out),
            DramStatus::NullPointer,
            "sessions[2]: `session` is NULL",
            &out,
        );
        let short = vec![list[0], list[1]];
        check(
            b.step(&h, &short, false, false, &mut out),
            DramStatus::BadLength,
            "`avatar_audio_len` is 9, expected 6 (count x a = 2 x 3)",
            &out,
        );
        check(
            b.step(&h, &list, false, false, &mut out[..23]),
            DramStatus::BadLength,
            "`pose_out_len` is 23, expected 24",
            &out,
        );
        let mut nan = Batch::random(3, 1);
        nan.hp[8 * 2 + 7] = f32::NAN;
        check(
            nan.step(&h, &list, false, false, &mut out),
            DramStatus::NonFinite,
            "`human_pose` row 2 (sessions[2]) has a non-finite value (NaN or infinity) at index 7",
            &out,
        );
        // Safety: live handles, `observed` valid for 3 bytes, `avatar_pose` NULL.
        let st = unsafe {
            dram_session_step_batch(
                h.0,
                list.as_ptr(),
                3,
                b.aa.as_ptr(),
                9,
                null(),
                0,
                b.obs.as_ptr(),
                3,
                b.ha.as_ptr(),
                9,
                b.hp.as_ptr(),
                24,
                out.as_mut_ptr(),
                24,
            )
        };
        check(st, DramStatus::InvalidArgument, "`observed` is given but `avatar_pose` is NULL", &out);
        // Safety: as above; `pose_out` is `human_pose` itself.
        let st = unsafe {
            dram_session_step_batch(
                h.0,
                list.as_ptr(),
                3,
                b.aa.as_ptr(),
                9,
                null(),
                0,
                null(),
                0,
                b.ha.as_ptr(),
                9,
                b.hp.as_ptr(),
                24,
                b.hp.as_ptr().cast_mut(),
                24,
            )
        };
        check(st, DramStatus::InvalidArgument, "`pose_out` overlaps `human_pose`", &out);
        // `observed` (bytes) and `sessions` (handles) inside `pose_out`.
        let mut shared = vec![0.0f32; 24];
        let base = shared.as_mut_ptr();
        for (obs_ptr, sess_ptr, name) in [
            (base.cast::<u8>().cast_const(), list.as_ptr(), "observed"),
            (b.obs.as_ptr(), base.cast::<*mut DramSession>().cast_const(), "sessions"),
        ] {
            // Safety: live handles (or, for `sessions`, pointer-sized bytes
            // the call refuses before reading as handles); every buffer
            // valid for its length; the overlap is refused before any write.
            let st = unsafe {
                dram_session_step_batch(
                    h.0,
                    sess_ptr,
                    3,
                    b.aa.as_ptr(),
                    9,
                    b.ap.as_ptr(),
                    24,
                    obs_ptr,
                    3,
                    b.ha.as_ptr(),
                    9,
                    b.hp.as_ptr(),
                    24,
                    base,
                    24,
                )
            };
            check(st, DramStatus::InvalidArgument, &format!("`pose_out` overlaps `{name}`"), &shared);
        }
        // Safety: `sessions` NULL with a non-zero count.
        let st = unsafe {
            dram_session_step_batch(
                h.0,
                null(),
                3,
                b.aa.as_ptr(),
                9,
                null(),
                0,
                null(),
                0,
                b.ha.as_ptr(),
                9,
                b.hp.as_ptr(),
                24,
                out.as_mut_ptr(),
                24,
            )
        };
        check(st, DramStatus::NullPointer, "`sessions` is NULL", &out);
        // Safety: a count whose matrices overflow (checked before any read).
        let st = unsafe {
            dram_session_step_batch(
                h.0,
                list.as_ptr(),
                usize::MAX / 2,
                b.aa.as_ptr(),
                9,
                null(),
                0,
                null(),
                0,
                b.ha.as_ptr(),
                9,
                b.hp.as_ptr(),
                24,
                out.as_mut_ptr(),
                24,
            )
        };
        check(st, DramStatus::BadLength, "overflows size_t", &out);
        // And after all that, the sessions step normally.
        assert_eq!(b.step(&h, &list, false, false, &mut out), DramStatus::Ok);
        assert!(s.iter().all(|s| s.frames() == 1));
    }
}
