//! Progress of long commands: a bar when stderr is a terminal, plain lines at a bounded rate when
//! it is not (a CI log, `nohup`, a Slurm job), nothing with `--quiet`.
//!
//! Every long command (`generate`, `train`, `sweep`, `check`, `run-task`, `eval`, `embed`, the
//! LLM commands) reports through a [`Progress`]. In line mode it prints
//! - one line per finished item named with [`Progress::item_done`] (a sweep's runs):
//!   `run 5/12 done: masked-oracle seed 2 demos 3 in 27 s, about 3 min left`;
//! - for counted work ([`Progress::inc`], [`Progress::set_position`]: epochs, trajectories) one
//!   line each time another [`LINE_STEP_PERCENT`] percent is done, at most one per
//!   [`MIN_LINE_INTERVAL`];
//! - a closing line from [`Progress::finish`]: how much was done and how long it took.
//!
//! [`TrainingProgress`] is the learner's observer that reports one training's epochs this way.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use mirl_learn::protocol::{LogEvent, Observer};
use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Counted work prints a line each time this percentage more of it is done.
pub const LINE_STEP_PERCENT: u64 = 5;
/// Counted work prints at most one line per this interval.
pub const MIN_LINE_INTERVAL: Duration = Duration::from_secs(2);

static QUIET: AtomicBool = AtomicBool::new(false);

/// Silences every progress report of this process (`--quiet`).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Display {
    /// An indicatif bar (stderr is a terminal).
    Bar,
    /// Plain lines on stderr at a bounded rate.
    Lines,
    /// Nothing (`--quiet`).
    Silent,
}

impl Display {
    /// The display of this process: silent with `--quiet`, a bar on a terminal, lines otherwise.
    pub fn current() -> Self {
        if QUIET.load(Ordering::Relaxed) {
            Display::Silent
        } else if std::io::stderr().is_terminal() {
            Display::Bar
        } else {
            Display::Lines
        }
    }
}

/// What line mode remembers between lines.
#[derive(Debug)]
struct LineState {
    done: u64,
    total: u64,
    /// Items finished and named by `item_done`.
    items: u64,
    /// The percentage step of the last line printed (counted work).
    last_step: u64,
    last_line: Option<Instant>,
}

/// The progress of one long piece of work: `total` units (`unit`: "runs", "epochs", ...).
#[derive(Debug)]
pub struct Progress {
    what: String,
    unit: &'static str,
    started: Instant,
    display: Display,
    bar: Option<ProgressBar>,
    state: Mutex<LineState>,
}

/// "27 s", "3 min", "1.4 h".
pub fn human_duration(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 90.0 {
        format!("{s:.0} s")
    } else if s < 90.0 * 60.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

impl Progress {
    /// Progress over `total` `unit`s of `what` (e.g. "sweep paper", "runs"), shown as this
    /// process's [`Display::current`].
    pub fn new(what: impl Into<String>, total: u64, unit: &'static str) -> Self {
        Self::with_display(what, total, unit, Display::current())
    }

    /// Progress shown the given way.
    pub fn with_display(
        what: impl Into<String>,
        total: u64,
        unit: &'static str,
        display: Display,
    ) -> Self {
        let what = what.into();
        let bar = (display == Display::Bar).then(|| {
            let bar = ProgressBar::new(total).with_style(
                ProgressStyle::with_template(&format!(
                    "{{msg}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, eta {{eta}}"
                ))
                .expect("valid template")
                .progress_chars("=> "),
            );
            bar.set_message(what.clone());
            bar
        });
        Progress {
            what,
            unit,
            started: Instant::now(),
            display,
            bar,
            state: Mutex::new(LineState {
                done: 0,
                total,
                items: 0,
                last_step: 0,
                last_line: None,
            }),
        }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, LineState> {
        // A panic elsewhere cannot leave the counters inconsistent: recover them.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The estimate of what remains after `done` of `total` in `elapsed`.
    fn remaining(elapsed: Duration, done: u64, total: u64) -> String {
        if done == 0 || done >= total {
            return String::new();
        }
        let left = elapsed.mul_f64((total - done) as f64 / done as f64);
        if left < Duration::from_secs(1) {
            return String::new();
        }
        format!(", about {} left", human_duration(left))
    }

    fn print(line: &str) {
        let mut err = std::io::stderr().lock();
        let _ = writeln!(err, "{line}");
        let _ = err.flush();
    }

    /// Counted work: `n` more units done.
    pub fn inc(&self, n: u64) {
        if let Some(bar) = &self.bar {
            bar.inc(n);
            return;
        }
        // One lock for the read and the write: increments from parallel workers are not lost.
        let mut s = self.state();
        s.done += n;
        self.report(&mut s);
    }

    /// Counted work: `done` of `total` units done.
    pub fn set_position(&self, done: u64, total: u64) {
        if let Some(bar) = &self.bar {
            bar.set_length(total);
            bar.set_position(done);
            return;
        }
        let mut s = self.state();
        s.done = done;
        s.total = total;
        self.report(&mut s);
    }

    /// Line mode: prints the counted work's line when another step is done and the interval
    /// has passed (the end is the closing line's, [`Progress::finish`]).
    fn report(&self, s: &mut LineState) {
        let (done, total) = (s.done, s.total);
        if self.display != Display::Lines || total == 0 || done >= total {
            return;
        }
        let step = done * 100 / total / LINE_STEP_PERCENT;
        let soon = s.last_line.is_some_and(|t| t.elapsed() < MIN_LINE_INTERVAL);
        if step <= s.last_step || soon {
            return;
        }
        s.last_step = step;
        s.last_line = Some(Instant::now());
        let elapsed = self.started.elapsed();
        Self::print(&format!(
            "{}: {done}/{total} {} ({}%) in {}{}",
            self.what,
            self.unit,
            done * 100 / total,
            human_duration(elapsed),
            Self::remaining(elapsed, done, total)
        ));
    }

    /// A short status for the bar (ignored in line mode).
    pub fn set_message(&self, message: impl Into<String>) {
        if let Some(bar) = &self.bar {
            bar.set_message(message.into());
        }
    }

    /// One named item finished (a sweep's run) after `took`: advances the count by one and, in
    /// line mode, prints `<unit singular> i/n done: <item> in <took>, about <eta> left`.
    pub fn item_done(&self, item: &str, took: Duration) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
            return;
        }
        let mut s = self.state();
        s.done += 1;
        s.items += 1;
        if self.display != Display::Lines {
            return;
        }
        s.last_line = Some(Instant::now());
        let noun = self.unit.strip_suffix('s').unwrap_or(self.unit);
        Self::print(&format!(
            "{noun} {}/{} done: {item} in {}{}",
            s.done,
            s.total,
            human_duration(took),
            Self::remaining(self.started.elapsed(), s.done, s.total)
        ));
    }

    /// The work is over: clears the bar; in line mode, says how long it took.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
            return;
        }
        if self.display == Display::Lines {
            let s = self.state();
            Self::print(&format!(
                "{}: {} of {} {} done in {}",
                self.what,
                s.done.min(s.total),
                s.total,
                self.unit,
                human_duration(self.started.elapsed())
            ));
        }
    }
}

/// Shows a training's progress over its epochs and, for `mirl train`, streams its log events
/// to `log.jsonl`.
pub struct TrainingProgress {
    log: Option<std::io::BufWriter<std::fs::File>>,
    progress: Progress,
}

impl TrainingProgress {
    /// Progress of `what` over `epochs` epochs, logging to `log` when given.
    pub fn new(what: String, epochs: usize, log: Option<std::fs::File>) -> Self {
        TrainingProgress {
            log: log.map(std::io::BufWriter::new),
            progress: Progress::new(what, epochs as u64, "epochs"),
        }
    }

    /// Clears the bar (or prints the closing line) and flushes the log.
    pub fn finish(mut self) -> Result<()> {
        self.progress.finish();
        if let Some(log) = &mut self.log {
            log.flush().context("writing log.jsonl")?;
        }
        Ok(())
    }
}

impl Observer for TrainingProgress {
    fn log(&mut self, event: &LogEvent) -> mirl_learn::Result<()> {
        if let Some(log) = &mut self.log {
            let line = serde_json::to_string(event).expect("log events serialise");
            writeln!(log, "{line}").map_err(|e| mirl_learn::LearnError::io("log.jsonl", e))?;
        }
        if let LogEvent::Epoch { phase, loss, .. } = event {
            self.progress.set_message(format!("{phase} loss {loss:.4}"));
        }
        Ok(())
    }

    fn progress(&mut self, done: usize, total: usize) {
        self.progress.set_position(done as u64, total as u64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_in_the_unit_a_person_would_use() {
        assert_eq!(human_duration(Duration::from_secs(27)), "27 s");
        assert_eq!(human_duration(Duration::from_secs(180)), "3 min");
        assert_eq!(human_duration(Duration::from_secs(5040)), "84 min");
        assert_eq!(human_duration(Duration::from_secs(6120)), "1.7 h");
    }

    #[test]
    fn remaining_time_is_extrapolated_from_the_rate_so_far() {
        assert_eq!(
            Progress::remaining(Duration::from_secs(60), 1, 4),
            ", about 3 min left"
        );
        assert_eq!(Progress::remaining(Duration::from_secs(60), 0, 4), "");
        assert_eq!(Progress::remaining(Duration::from_secs(60), 4, 4), "");
    }

    #[test]
    fn counted_work_steps_by_percent_and_silent_mode_counts_without_printing() {
        let p = Progress::with_display("x", 100, "epochs", Display::Silent);
        p.inc(3);
        p.inc(3);
        assert_eq!(p.state().done, 6);
        assert_eq!(p.state().last_step, 0, "silent progress prints nothing");
        let p = Progress::with_display("x", 100, "epochs", Display::Lines);
        p.set_position(4, 100);
        assert_eq!(p.state().last_step, 0, "4% is below the first 5% step");
        p.set_position(12, 100);
        assert_eq!(p.state().last_step, 2, "a line at 12%");
        p.set_position(14, 100);
        assert_eq!(p.state().last_step, 2, "14% is still the 10% step");
        p.set_position(50, 100);
        assert_eq!(p.state().last_step, 2, "no second line within the interval");
        p.set_position(100, 100);
        assert_eq!(p.state().last_step, 2, "the end is the closing line's");
        assert_eq!(p.state().done, 100);
    }
}
