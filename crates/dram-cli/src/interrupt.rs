//! Ctrl-C and SIGTERM: the first one sets a process-wide flag, which long
//! work checks at its next check point (training after each epoch, the
//! table between models, an import between takes) and then stops with an
//! error, so every output guard's `Drop` runs (partial outputs removed, an
//! earlier demo put back) and a training run's checkpoint is written; the
//! second one quits at once. Either way the exit code is 130.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The exit code of an interrupted run (128 + SIGINT, as a shell reports it).
pub(crate) const EXIT_CODE: u8 = 130;

/// The error of a command stopped by a signal (what follows it, if
/// anything, says what was kept).
pub(crate) const ERROR: &str = "interrupted";

/// Installs the handler of SIGINT and SIGTERM (and SIGHUP); a failure to
/// install it leaves the default (the process killed outright).
pub(crate) fn install() {
    let r = ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, Ordering::SeqCst) {
            std::process::exit(i32::from(EXIT_CODE));
        }
        eprintln!("dram: interrupted; stopping (press Ctrl-C again to quit at once)");
    });
    if let Err(e) = r {
        eprintln!("dram: warning: no handler of Ctrl-C installed ({e}); an interrupt kills the process outright");
    }
}

/// Whether a signal asked the process to stop.
pub(crate) fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// A check point: `Err("interrupted")` once a signal came.
pub(crate) fn check() -> Result<(), String> {
    if interrupted() { Err(ERROR.to_string()) } else { Ok(()) }
}

/// A command's error as the tool reports it once a signal came: one that
/// already says it was interrupted as it is, any other (a library's error
/// from the work the stop cut short) as plain "interrupted".
pub(crate) fn describe(e: String) -> String {
    if e.starts_with(ERROR) { e } else { ERROR.to_string() }
}
