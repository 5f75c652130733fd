//! The progress bar of a long job — `idr train`'s steps (with its losses, α, steps/s and ETA
//! in the message), `idr fit`'s iterations — on standard error, hidden off a terminal or when
//! asked.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `steps` (started at `position`): elapsed time, position, rate, ETA and the
/// caller's message; hidden unless `visible`.
pub fn progress_bar(visible: bool, steps: usize, position: usize) -> ProgressBar {
    let bar = if visible {
        let bar = ProgressBar::new(steps as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} {per_sec} ETA {eta} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar
    } else {
        ProgressBar::hidden()
    };
    bar.set_position(position as u64);
    bar
}
