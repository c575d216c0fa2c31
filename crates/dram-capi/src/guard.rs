//! The panic guard around every entry point. A panic that unwinds out of an
//! `extern "C"` function aborts the host (Rust 1.81 and later), so each body
//! runs under [`std::panic::catch_unwind`]; a caught panic becomes
//! `DRAM_STATUS_PANIC` with the panic's message as the last error.
//!
//! This works only when the library is built with `panic = "unwind"` (the
//! default profile setting); a `panic = "abort"` build aborts instead.

use crate::last_error;
use crate::status::{CapiError, DramStatus};
use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Runs the body of the C function `name`. Success clears the calling
/// thread's last error; a failure sets it to `"{name}: {message}"`.
///
/// `AssertUnwindSafe` is sound here: models are immutable, and a session a
/// panic interrupts is marked poisoned before its state is touched (see
/// `session::step_one`).
pub(crate) fn call(name: &'static str, body: impl FnOnce() -> Result<(), CapiError>) -> DramStatus {
    guarded(name, body, true)
}

/// As [`call`], but the last error is left as it is (for the functions that
/// read it: reading must not erase what it reads).
pub(crate) fn call_quiet(name: &'static str, body: impl FnOnce() -> Result<(), CapiError>) -> DramStatus {
    guarded(name, body, false)
}

/// For the few infallible calls that return a value: `fallback` on a panic.
pub(crate) fn value<T>(name: &'static str, fallback: T, body: impl FnOnce() -> T) -> T {
    match catch_unwind(AssertUnwindSafe(|| {
        hooks::maybe_panic(name);
        body()
    })) {
        Ok(v) => v,
        Err(payload) => {
            discard(payload);
            fallback
        }
    }
}

fn guarded(name: &'static str, body: impl FnOnce() -> Result<(), CapiError>, report: bool) -> DramStatus {
    let run = || {
        let result = catch_unwind(AssertUnwindSafe(|| {
            hooks::maybe_panic(name);
            body()
        }));
        match result {
            Ok(Ok(())) => {
                if report {
                    last_error::clear();
                }
                DramStatus::Ok
            }
            Ok(Err(e)) => {
                if report {
                    last_error::set(name, &e.message);
                }
                e.status
            }
            Err(payload) => {
                if report {
                    let msg = format!("panic inside dram (a bug; please report it): {}", panic_message(&*payload));
                    last_error::set(name, &msg);
                }
                discard(payload);
                DramStatus::Panic
            }
        }
    };
    // Reporting itself does not panic; the outer guard makes sure of it.
    match catch_unwind(AssertUnwindSafe(run)) {
        Ok(status) => status,
        Err(payload) => {
            discard(payload);
            DramStatus::Panic
        }
    }
}

/// The message of a panic payload (`panic!` gives a `&str` or a `String`).
fn panic_message(payload: &(dyn Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "(a panic payload that is not a string)"
    }
}

/// Drops a panic payload; a payload whose destructor panics is leaked instead.
fn discard(payload: Box<dyn Any + Send>) {
    if let Err(again) = catch_unwind(AssertUnwindSafe(|| drop(payload))) {
        std::mem::forget(again);
    }
}

/// Test-only panic injection: tests make a named point panic to check that
/// the guard catches it. In other builds the points compile to nothing.
#[cfg(test)]
pub(crate) mod hooks {
    use std::cell::Cell;

    thread_local! {
        static PANIC_AT: Cell<Option<&'static str>> = const { Cell::new(None) };
    }

    /// Makes the next pass through point `at` on this thread panic.
    pub(crate) fn panic_at(at: &'static str) {
        PANIC_AT.with(|p| p.set(Some(at)));
    }

    /// Whether a [`panic_at`] is still waiting for its point.
    pub(crate) fn armed() -> bool {
        PANIC_AT.with(|p| p.get()).is_some()
    }

    /// Panics if [`panic_at`] armed this point (once).
    pub(crate) fn maybe_panic(at: &'static str) {
        if PANIC_AT.with(|p| p.get()) == Some(at) {
            PANIC_AT.with(|p| p.set(None));
            panic!("forced panic at {at}");
        }
    }
}

#[cfg(not(test))]
pub(crate) mod hooks {
    /// A panic-injection point of the tests; nothing in this build.
    #[inline(always)]
    pub(crate) fn maybe_panic(_at: &'static str) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn success_failure_and_panic_set_the_status_and_last_error() {
        assert_eq!(call("f", || Err(CapiError::invalid("nope"))), DramStatus::InvalidArgument);
        assert_eq!(last_error::get(), "f: nope");
        assert_eq!(call("g", || Ok(())), DramStatus::Ok);
        assert_eq!(last_error::get(), "");
        assert_eq!(call("h", || panic!("boom {}", 7)), DramStatus::Panic);
        let e = last_error::get();
        assert!(e.starts_with("h: panic inside dram") && e.ends_with("boom 7"), "{e}");
        assert_eq!(call("i", || std::panic::panic_any(42u8)), DramStatus::Panic);
        assert!(last_error::get().contains("not a string"));
    }

    #[test]
    fn quiet_calls_leave_the_last_error_alone() {
        let _ = call("f", || Err(CapiError::invalid("kept")));
        assert_eq!(call_quiet("q", || Ok(())), DramStatus::Ok);
        assert_eq!(call_quiet("q", || Err(CapiError::invalid("other"))), DramStatus::InvalidArgument);
        assert_eq!(call_quiet("q", || panic!("quiet")), DramStatus::Panic);
        assert_eq!(last_error::get(), "f: kept");
    }

    #[test]
    fn values_fall_back_on_panic_and_hooks_fire_once() {
        assert_eq!(value("v", 0usize, || 5), 5);
        hooks::panic_at("v");
        assert_eq!(value("v", 0usize, || 5), 0);
        assert_eq!(value("v", 0usize, || 5), 5, "the hook is disarmed after one panic");
        hooks::panic_at("c");
        assert_eq!(call("c", || Ok(())), DramStatus::Panic);
        assert!(last_error::get().contains("forced panic at c"));
    }
}
