//! Progress of long offline runs: a bar on stderr, drawn only when stderr
//! is a terminal (indicatif hides it otherwise), never on stdout.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar counting `unit`, hidden when `quiet` or when stderr is not a
/// terminal.
pub fn bar(quiet: bool, unit: &str) -> ProgressBar {
    let target = if quiet {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    };
    let bar = ProgressBar::with_draw_target(None, target);
    // The template is a constant; a bad one is a programming error that
    // the bench and experiment tests would show.
    let style = ProgressStyle::with_template(&format!(
        "{{msg}} [{{bar:30}}] {{pos}}/{{len}} {unit}, {{elapsed}} (eta {{eta}})"
    ))
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}
