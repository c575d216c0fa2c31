//! Deliberate gradient bugs that only tests can switch on, to show that the
//! gradient properties reject a wrong backward pass.
//!
//! Procedure: a test wraps a gradient check in [`with`]`(Mutation::X, ..)`;
//! the backward code consults [`active`] at the place the bug would be and
//! computes a wrong gradient; the test asserts that the check *fails*. The
//! switch is thread-local (tests run in parallel) and compiled only under
//! `cfg(test)`, so release builds carry no trace of it.

use std::cell::Cell;

/// One deliberate bug.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Mutation {
    /// No bug.
    None,
    /// Reference backward: `dweight` uses the tap index reversed.
    RefWeightTap,
    /// Reference backward: `dbias` only sums the first sequence of the batch.
    RefBiasFirstSequence,
    /// Reference backward: `dx` is shifted one frame late.
    RefInputShift,
    /// Optimised backward: `dweight` misses the oldest tap.
    FastWeightOldestTap,
    /// Optimised backward: `dx` misses the current-frame tap.
    FastInputCurrentTap,
    /// Optimised backward: `dbias` is overwritten instead of accumulated.
    FastBiasOverwrite,
}

thread_local! {
    static ACTIVE: Cell<Mutation> = const { Cell::new(Mutation::None) };
}

/// Whether `m` is switched on in this thread.
pub(crate) fn active(m: Mutation) -> bool {
    ACTIVE.with(|a| a.get() == m)
}

/// Runs `f` with `m` switched on in this thread.
pub(crate) fn with<R>(m: Mutation, f: impl FnOnce() -> R) -> R {
    ACTIVE.with(|a| a.set(m));
    let r = f();
    ACTIVE.with(|a| a.set(Mutation::None));
    r
}
