//! Deliberate gradient bugs that only this crate's unit tests can switch on,
//! to prove that the gradient tests bite.
//!
//! Both backward passes (the reference and the optimised one) consult
//! [`on`] at the place where each bug would live. Outside `cfg(test)` [`on`]
//! is a constant `false` and the compiler removes every mutated branch, so
//! no build of the library can carry a mutation. In tests, [`with`] turns
//! one mutation on for the current thread while a closure runs (test threads
//! do not see each other's mutations).
//!
//! The tests at the end of this file run, for every mutation, the same checks
//! as the properties (`crate::testcase`): the finite-difference check of the
//! reference backward must fail, naming the gradient the bug corrupts, and
//! the optimised backward must disagree with the unmutated reference. Each
//! test first asserts that both checks pass with the mutation off.

/// One deliberate bug in a backward pass (one per gradient, plus the core
/// BPTT mistakes that corrupt all of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) enum Mutation {
    /// `dW_ih` misses the first frame of every sequence.
    DwIhSkipsFirstFrame,
    /// `dW_hh` pairs the gate gradients of frame `t` with `h_t` instead of `h_{t-1}`.
    DwHhUsesCurrentH,
    /// `db_ih` misses the last frame of every sequence.
    DbIhSkipsLastFrame,
    /// `db_hh` is overwritten instead of accumulated.
    DbHhOverwrites,
    /// `dx` ignores the cell-candidate gate block `g`.
    DxIgnoresGGate,
    /// `dh0` ignores the output gate block `o`.
    Dh0IgnoresOGate,
    /// `dc0` is not multiplied by the forget gate.
    Dc0MissesForgetGate,
    /// `dh -> dc` uses `1 - c^2` instead of `1 - tanh(c)^2`.
    CellTanhDerivative,
    /// The forget-gate gradient uses `c_t` instead of `c_{t-1}`.
    ForgetUsesCurrentCell,
    /// No gradient flows from `h_{t}` back to `h_{t-1}` (truncated BPTT).
    NoRecurrentDh,
}

impl Mutation {
    /// Every mutation.
    #[cfg(test)]
    pub(crate) const ALL: [Mutation; 10] = [
        Mutation::DwIhSkipsFirstFrame,
        Mutation::DwHhUsesCurrentH,
        Mutation::DbIhSkipsLastFrame,
        Mutation::DbHhOverwrites,
        Mutation::DxIgnoresGGate,
        Mutation::Dh0IgnoresOGate,
        Mutation::Dc0MissesForgetGate,
        Mutation::CellTanhDerivative,
        Mutation::ForgetUsesCurrentCell,
        Mutation::NoRecurrentDh,
    ];
}

#[cfg(test)]
thread_local! {
    static ACTIVE: std::cell::Cell<Option<Mutation>> = const { std::cell::Cell::new(None) };
}

/// Whether mutation `m` is on in this thread (always `false` outside tests).
#[cfg(not(test))]
#[inline(always)]
pub(crate) fn on(_m: Mutation) -> bool {
    false
}

/// Whether mutation `m` is on in this thread.
#[cfg(test)]
pub(crate) fn on(m: Mutation) -> bool {
    ACTIVE.with(|a| a.get() == Some(m))
}

/// Runs `f` with mutation `m` on in this thread, then restores the previous
/// setting (also if `f` panics).
#[cfg(test)]
pub(crate) fn with<R>(m: Mutation, f: impl FnOnce() -> R) -> R {
    set_during(Some(m), f)
}

/// Runs `f` with every mutation off (the reference side of a comparison).
#[cfg(test)]
pub(crate) fn suspended<R>(f: impl FnOnce() -> R) -> R {
    set_during(None, f)
}

#[cfg(test)]
fn set_during<R>(m: Option<Mutation>, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Mutation>);
    impl Drop for Restore {
        fn drop(&mut self) {
            ACTIVE.with(|a| a.set(self.0));
        }
    }
    let _restore = Restore(ACTIVE.with(|a| a.replace(m)));
    f()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testcase::{Case, fd_check, opt_vs_ref};
    use dram_kernels::Kernels;

    /// A case in which every gradient is far from zero: 2 layers, 2
    /// sequences of 4 frames, initial state given.
    fn case() -> Case {
        Case::random(2024, 3, 4, 2, 2, 4, true)
    }

    /// The gradients a mutation may break (the core mutations break all of
    /// them; a wrong `dx` of layer 1 also reaches every gradient of layer 0).
    fn target(m: Mutation) -> &'static [&'static str] {
        const ALL: &[&str] = &["out", "w_ih", "w_hh", "b_ih", "b_hh", "x", "h0", "c0"];
        match m {
            Mutation::DwIhSkipsFirstFrame => &["w_ih"],
            Mutation::DwHhUsesCurrentH => &["w_hh"],
            Mutation::DbIhSkipsLastFrame => &["b_ih"],
            Mutation::DbHhOverwrites => &["b_hh"],
            Mutation::DxIgnoresGGate => &["x", "w_ih_l0", "w_hh_l0", "b_ih_l0", "b_hh_l0", "h0", "c0"],
            Mutation::Dh0IgnoresOGate => &["h0"],
            Mutation::Dc0MissesForgetGate => &["c0"],
            Mutation::CellTanhDerivative | Mutation::ForgetUsesCurrentCell | Mutation::NoRecurrentDh => ALL,
        }
    }

    /// Whether a report line is about one of `names` (`w_ih` matches
    /// `w_ih_l0[3]: ...`, `x` matches `x[5]: ...`).
    fn about(line: &str, names: &[&str]) -> bool {
        names.iter().any(|n| line.strip_prefix(n).is_some_and(|rest| rest.starts_with('[') || rest.starts_with("_l")))
    }

    fn bites(m: Mutation) {
        let c = case();
        fd_check(&c).expect("the unmutated reference passes the finite-difference check");
        let fd = with(m, || fd_check(&c)).expect_err("the mutated reference must fail the finite-difference check");
        for line in fd.lines() {
            assert!(about(line, target(m)), "{m:?} broke a gradient it should not touch: {line}");
        }
        for k in Kernels::all_supported() {
            opt_vs_ref(&c, &k).expect("the unmutated optimised backward matches the reference");
            // `opt_vs_ref` suspends the mutation while it runs the reference,
            // so only the optimised backward is mutated here.
            let e = with(m, || opt_vs_ref(&c, &k))
                .expect_err("the mutated optimised backward must disagree with the reference");
            for line in e.lines() {
                assert!(about(line, target(m)), "{m:?} on {}: {line}", k.tier());
            }
        }
    }

    #[test]
    fn mutation_dw_ih_is_caught() {
        bites(Mutation::DwIhSkipsFirstFrame);
    }

    #[test]
    fn mutation_dw_hh_is_caught() {
        bites(Mutation::DwHhUsesCurrentH);
    }

    #[test]
    fn mutation_db_ih_is_caught() {
        bites(Mutation::DbIhSkipsLastFrame);
    }

    #[test]
    fn mutation_db_hh_is_caught() {
        bites(Mutation::DbHhOverwrites);
    }

    #[test]
    fn mutation_dx_is_caught() {
        bites(Mutation::DxIgnoresGGate);
    }

    #[test]
    fn mutation_dh0_is_caught() {
        bites(Mutation::Dh0IgnoresOGate);
    }

    #[test]
    fn mutation_dc0_is_caught() {
        bites(Mutation::Dc0MissesForgetGate);
    }

    #[test]
    fn mutation_cell_tanh_derivative_is_caught() {
        bites(Mutation::CellTanhDerivative);
    }

    #[test]
    fn mutation_forget_gate_cell_is_caught() {
        bites(Mutation::ForgetUsesCurrentCell);
    }

    #[test]
    fn mutation_truncated_bptt_is_caught() {
        bites(Mutation::NoRecurrentDh);
    }

    #[test]
    fn every_mutation_has_a_test_and_switches_off() {
        assert_eq!(Mutation::ALL.len(), 10);
        for m in Mutation::ALL {
            assert!(!on(m));
            assert!(with(m, || on(m)));
            assert!(!on(m));
            with(m, || assert!(!suspended(|| on(m)) && on(m)));
        }
    }
}
