//! Where olx's progress bars draw: on stderr when it is a terminal, and otherwise as plain
//! log lines, at most one round a minute, so that a job run under `nohup`, SLURM or CI still
//! says how far it has got.
//!
//! `OLX_PROGRESS_EVERY_S` sets the seconds between log rounds (default 60); `0` or `off`
//! hides the bars when stderr is not a terminal.
//!
//! ```
//! use indicatif::ProgressBar;
//! let bar = ProgressBar::with_draw_target(Some(100), olx_core::progress::draw_target());
//! bar.inc(1);
//! bar.finish_and_clear();
//! ```

use indicatif::{ProgressDrawTarget, TermLike};
use std::fmt;
use std::io::{self, IsTerminal};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The environment variable that sets the seconds between log rounds.
pub const EVERY_S_VAR: &str = "OLX_PROGRESS_EVERY_S";

/// Seconds between log rounds when [`EVERY_S_VAR`] is unset.
pub const DEFAULT_EVERY_S: f64 = 60.0;

/// Redraws a second that indicatif hands a log target (the rest it skips); the target then
/// keeps one round each interval.
const LOG_DRAW_HZ: u8 = 1;

/// Width the log target reports: wide enough that no bar line wraps. indicatif pads each line
/// with spaces to it, which is how the target finds where one line ends.
const LOG_WIDTH: u16 = 1000;

/// A run of at least this many spaces ends a line (indicatif's padding to [`LOG_WIDTH`]).
const LINE_END_SPACES: usize = 64;

/// The draw target for a progress bar or a `MultiProgress`: stderr when it is a terminal;
/// otherwise [`LogLines`] on stderr every [`EVERY_S_VAR`] seconds, or hidden when that is `0`
/// or `off`. An unreadable value is the default (a bar is no reason to stop a job).
pub fn draw_target() -> ProgressDrawTarget {
    if io::stderr().is_terminal() {
        return ProgressDrawTarget::stderr();
    }
    match log_interval(std::env::var(EVERY_S_VAR).ok().as_deref()) {
        Some(every) => LogLines::to_stderr(every).into_target(),
        None => ProgressDrawTarget::hidden(),
    }
}

/// The interval a value of [`EVERY_S_VAR`] asks for: `None` for `0` or `off`, the default
/// for a missing, negative or unreadable value.
pub fn log_interval(value: Option<&str>) -> Option<Duration> {
    let default = Some(Duration::from_secs_f64(DEFAULT_EVERY_S));
    let Some(v) = value.map(str::trim) else {
        return default;
    };
    if v.eq_ignore_ascii_case("off") {
        return None;
    }
    match v.parse::<f64>() {
        Ok(0.0) => None,
        Ok(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        _ => default,
    }
}

/// A terminal stand-in that turns indicatif's redraws into plain lines: each round (the
/// bars drawn once) goes to its sink as one line per bar, trailing padding and cursor moves
/// dropped, the first round at once and later ones no sooner than `every` after the last.
pub struct LogLines {
    every: Duration,
    sink: Box<dyn Fn(&str) + Send + Sync>,
    state: Mutex<LogState>,
}

#[derive(Default)]
struct LogState {
    /// What the current round has written so far.
    round: String,
    /// When a round last went to the sink.
    last: Option<Instant>,
}

impl LogLines {
    /// Lines through `sink`, one call per line, at most one round each `every`.
    pub fn new(every: Duration, sink: impl Fn(&str) + Send + Sync + 'static) -> Self {
        Self {
            every,
            sink: Box::new(sink),
            state: Mutex::new(LogState::default()),
        }
    }

    /// Lines on stderr (through `eprintln!`, so a test harness captures them).
    pub fn to_stderr(every: Duration) -> Self {
        Self::new(every, |line| eprintln!("{line}"))
    }

    /// The indicatif draw target that draws through this (at most one redraw a second
    /// reaches it).
    pub fn into_target(self) -> ProgressDrawTarget {
        ProgressDrawTarget::term_like_with_hz(Box::new(self), LOG_DRAW_HZ)
    }

    fn state(&self) -> std::sync::MutexGuard<'_, LogState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl fmt::Debug for LogLines {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogLines")
            .field("every", &self.every)
            .finish_non_exhaustive()
    }
}

/// The lines of one round: split at indicatif's padding and at newlines, trimmed, blank ones
/// dropped.
fn round_lines(round: &str) -> Vec<&str> {
    let pad = " ".repeat(LINE_END_SPACES);
    round
        .split(['\n', '\r'])
        .flat_map(|l| l.split(pad.as_str()))
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect()
}

impl TermLike for LogLines {
    fn width(&self) -> u16 {
        LOG_WIDTH
    }

    fn height(&self) -> u16 {
        LOG_WIDTH
    }

    fn move_cursor_up(&self, _: usize) -> io::Result<()> {
        Ok(())
    }

    fn move_cursor_down(&self, _: usize) -> io::Result<()> {
        Ok(())
    }

    fn move_cursor_right(&self, _: usize) -> io::Result<()> {
        Ok(())
    }

    fn move_cursor_left(&self, _: usize) -> io::Result<()> {
        Ok(())
    }

    fn write_line(&self, s: &str) -> io::Result<()> {
        let mut st = self.state();
        st.round.push_str(s);
        st.round.push('\n');
        Ok(())
    }

    fn write_str(&self, s: &str) -> io::Result<()> {
        self.state().round.push_str(s);
        Ok(())
    }

    fn clear_line(&self) -> io::Result<()> {
        Ok(())
    }

    /// Ends a round: it goes to the sink if none did within `every`, else it is dropped.
    fn flush(&self) -> io::Result<()> {
        let mut st = self.state();
        let round = std::mem::take(&mut st.round);
        let now = Instant::now();
        if st.last.is_some_and(|t| now.duration_since(t) < self.every) {
            return Ok(());
        }
        let lines = round_lines(&round);
        if lines.is_empty() {
            return Ok(());
        }
        st.last = Some(now);
        for line in lines {
            (self.sink)(line);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
    use std::sync::Arc;

    fn collecting(every: Duration) -> (LogLines, Arc<Mutex<Vec<String>>>) {
        let lines = Arc::new(Mutex::new(Vec::new()));
        let sink = lines.clone();
        let log = LogLines::new(every, move |l| sink.lock().unwrap().push(l.to_owned()));
        (log, lines)
    }

    fn styled(bar: ProgressBar, template: &str) -> ProgressBar {
        bar.set_style(ProgressStyle::with_template(template).unwrap());
        bar
    }

    #[test]
    fn a_bar_becomes_plain_lines_without_padding() {
        let (log, lines) = collecting(Duration::ZERO);
        let bar = styled(
            ProgressBar::with_draw_target(Some(10), log.into_target()),
            "{pos}/{len} steps | {msg}",
        );
        bar.set_message("loss 0.5");
        bar.set_position(3);
        bar.force_draw();
        let got = lines.lock().unwrap().clone();
        assert!(got.contains(&"3/10 steps | loss 0.5".to_owned()), "{got:?}");
        assert!(
            got.iter().all(|l| l == l.trim() && !l.is_empty()),
            "{got:?}"
        );
    }

    #[test]
    fn rounds_closer_than_the_interval_are_dropped() {
        let (log, lines) = collecting(Duration::from_secs(3600));
        let bar = styled(
            ProgressBar::with_draw_target(Some(10), log.into_target()),
            "{pos}/{len}",
        );
        bar.force_draw();
        for i in 1..=10 {
            bar.set_position(i);
            bar.force_draw();
        }
        assert_eq!(*lines.lock().unwrap(), vec!["0/10".to_owned()]);
    }

    #[test]
    fn each_bar_of_a_multi_progress_is_its_own_line() {
        let (log, lines) = collecting(Duration::ZERO);
        let multi = MultiProgress::with_draw_target(log.into_target());
        let a = styled(multi.add(ProgressBar::new(5)), "a {pos}/{len}");
        let b = styled(multi.add(ProgressBar::new(7)), "b {pos}/{len}");
        a.set_position(2);
        b.set_position(4);
        a.force_draw();
        let got = lines.lock().unwrap().clone();
        let last_two = &got[got.len().saturating_sub(2)..];
        assert_eq!(
            last_two,
            ["a 2/5".to_owned(), "b 4/7".to_owned()],
            "{got:?}"
        );
    }

    #[test]
    fn the_interval_reads_seconds_and_off() {
        let default = Some(Duration::from_secs(60));
        assert_eq!(log_interval(None), default);
        assert_eq!(log_interval(Some("5")), Some(Duration::from_secs(5)));
        assert_eq!(
            log_interval(Some(" 0.5 ")),
            Some(Duration::from_millis(500))
        );
        assert_eq!(log_interval(Some("0")), None);
        assert_eq!(log_interval(Some("OFF")), None);
        assert_eq!(log_interval(Some("-3")), default);
        assert_eq!(log_interval(Some("soon")), default);
    }
}
