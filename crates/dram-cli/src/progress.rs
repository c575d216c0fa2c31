//! Progress bars for long work (on stderr; hidden when it is not a terminal
//! or with `--quiet`).

use dram_train::{EpochReport, Progress};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar over training steps with a line per epoch.
pub(crate) struct TrainBar {
    bar: ProgressBar,
    quiet: bool,
    label: String,
}

impl TrainBar {
    pub(crate) fn new(label: &str, quiet: bool) -> TrainBar {
        let bar = ProgressBar::new(1);
        if quiet {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template("{prefix} {bar:30.cyan/blue} {pos}/{len} {msg} [{elapsed_precise}]")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_prefix(label.to_string());
        TrainBar { bar, quiet, label: label.to_string() }
    }

    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Progress for TrainBar {
    fn step(&mut self, epoch: usize, step: usize, steps: usize, loss: f64) {
        if step == 0 {
            self.bar.set_length(steps as u64);
            self.bar.set_position(0);
        }
        self.bar.set_position(step as u64 + 1);
        self.bar.set_message(format!("epoch {epoch} loss {loss:.4}"));
    }

    fn epoch(&mut self, r: &EpochReport) {
        if !self.quiet {
            // println on a hidden bar (not a terminal) prints nothing: use stderr then.
            let line = format!(
                "{} epoch {:>3}: train {:.5}  val {:.5}  best {:.5}  lr {:.2e}  window {}  {:.0} frames/s",
                self.label, r.epoch, r.train_loss, r.val_loss, r.best_val, r.lr, r.window, r.frames_per_sec
            );
            if self.bar.is_hidden() {
                eprintln!("{line}");
            } else {
                self.bar.println(line);
            }
        }
    }

    /// Ctrl-C or SIGTERM: the run stops after this epoch, as `--time-limit`
    /// stops it, with its checkpoint written.
    fn should_stop(&mut self) -> bool {
        crate::interrupt::interrupted()
    }
}
