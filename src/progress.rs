//! Progress bars of the long jobs (demo generation, sweeps): drawn on stderr when it is a
//! terminal, as a log line a minute otherwise ([`olx_core::progress`]); and the thread pool
//! such a job runs on.

use indicatif::{ProgressBar, ProgressStyle};

/// The rayon pool of a job with a `threads` setting (`None`: one thread per core). Errors
/// with rayon's message when the pool cannot be built.
pub(crate) fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, String> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        b = b.num_threads(n);
    }
    b.build().map_err(|e| e.to_string())
}

/// A bar of `total` items drawn with the indicatif `template` (`=> ` progress characters).
pub(crate) fn bar(total: u64, template: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total), olx_core::progress::draw_target());
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}
