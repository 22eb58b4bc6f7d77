//! The progress bar of the batch commands (`complete` on directories, `eval`): drawn on stderr
//! when stderr is a terminal, hidden otherwise; messages printed through it stay on their own
//! lines either way.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `len` items, labelled `what` ("frames", "images").
pub fn bar(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    let template =
        format!("{{bar:40}} {{pos}}/{{len}} {what} [{{elapsed_precise}} < {{eta}}] {{msg}}");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}

/// Prints `line` on stderr above the bar (and without it when the bar is hidden).
pub fn message(bar: &ProgressBar, line: &str) {
    bar.suspend(|| eprintln!("{line}"));
}
