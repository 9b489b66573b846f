//! Progress bars for long runs (hidden when not wanted, e.g. in tests or CI logs).

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar with ETA, or a hidden one.
#[must_use]
pub fn bar(show: bool, len: u64, what: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} ({per_sec}, ETA {eta})") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_owned());
    pb
}
