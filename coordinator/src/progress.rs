//! Progress of a long command for the person waiting on it, shared by `run`, `launch`,
//! `replay` and `sweep`: a bar when stderr is a terminal, otherwise one plain line every
//! [`PLAIN_EVERY`] (what a log file or a Slurm job keeps: a bar there is either nothing or
//! one line rewritten thousands of times), and a last line at the end once any was printed.
//! Plain lines carry no ANSI codes. `SWARMRANK_PROGRESS_EVERY=SECONDS` sets their interval
//! (`off`: none). Progress goes to stderr only: no output file depends on it.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// How often a plain progress line is printed when stderr is not a terminal.
pub const PLAIN_EVERY: Duration = Duration::from_secs(5);

/// The environment variable that sets the plain lines' interval in seconds (or `off`).
pub const EVERY_VAR: &str = "SWARMRANK_PROGRESS_EVERY";

/// The plain lines' interval from [`EVERY_VAR`] (`None`: no plain lines); refused with a
/// message naming the variable unless it is a positive number of seconds or `off`.
pub fn plain_every() -> Result<Option<Duration>, String> {
    match std::env::var(EVERY_VAR) {
        Err(std::env::VarError::NotPresent) => Ok(Some(PLAIN_EVERY)),
        Err(std::env::VarError::NotUnicode(v)) => {
            Err(format!("{EVERY_VAR}={v:?}: expected seconds > 0 or `off`"))
        }
        Ok(v) => parse_every(&v).map_err(|e| format!("{EVERY_VAR}={v:?}: {e}")),
    }
}

fn parse_every(v: &str) -> Result<Option<Duration>, String> {
    if v.trim() == "off" {
        return Ok(None);
    }
    match v.trim().parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 && s < 1e9 => Ok(Some(Duration::from_secs_f64(s))),
        _ => Err("expected seconds > 0 or `off`".to_string()),
    }
}

/// How fast a command goes and when it ends, when the units it counts are too coarse for
/// it: a sweep counts runs, but its runs may each take minutes, so its rate and ETA come from
/// the steps run (see `sweep/progress.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pace {
    /// `rate` `unit`s per second.
    pub rate: f64,
    pub unit: &'static str,
    /// Time left (`None`: not known yet).
    pub eta: Option<Duration>,
}

impl Pace {
    /// The pace of `pos` of `total` `unit`s after `elapsed`.
    pub fn of_units(unit: &'static str, pos: u64, total: u64, elapsed: Duration) -> Pace {
        let secs = elapsed.as_secs_f64();
        let rate = if secs > 0.0 { pos as f64 / secs } else { 0.0 };
        let eta = (rate > 0.0 && total >= pos)
            .then(|| Duration::try_from_secs_f64((total - pos) as f64 / rate).ok())
            .flatten();
        Pace { rate, unit, eta }
    }
}

/// A command's progress: `pos` of `total` units (steps, runs, trials).
pub struct Progress {
    what: String,
    unit: &'static str,
    total: u64,
    bar: ProgressBar,
    /// `Some` when progress is printed as plain lines.
    plain: Option<Mutex<Plain>>,
}

struct Plain {
    every: Duration,
    start: Instant,
    next: Instant,
    /// A line was printed: the end gets one too.
    printed: bool,
}

impl Progress {
    /// Progress of `what` (the verb, e.g. "run") over `total` `unit`s; nothing at all when
    /// `enabled` is false.
    pub fn new(what: impl Into<String>, unit: &'static str, total: u64, enabled: bool) -> Progress {
        let what = what.into();
        let terminal = std::io::stderr().is_terminal();
        let bar = if enabled && terminal {
            let b = ProgressBar::new(total);
            let template = format!(
                "{{bar:40}} {{pos}}/{{len}} {unit} {{elapsed_precise}} eta {{eta}}  {{msg}}"
            );
            b.set_style(
                ProgressStyle::with_template(&template)
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        } else {
            ProgressBar::hidden()
        };
        // A bad value was refused before any work (`cli::main`); here it only falls back.
        let every = plain_every().unwrap_or(Some(PLAIN_EVERY));
        let plain = every.filter(|_| enabled && !terminal).map(|every| {
            let now = Instant::now();
            Mutex::new(Plain {
                every,
                start: now,
                next: now + every,
                printed: false,
            })
        });
        Progress {
            what,
            unit,
            total,
            bar,
            plain,
        }
    }

    /// Moves to `pos`; `note` is what else is worth knowing (consensus, problems so far).
    pub fn set(&self, pos: u64, note: &str) {
        self.bar.set_position(pos);
        if !self.bar.is_hidden() {
            self.bar.set_message(note.to_string());
        }
        self.plain_line(pos, note);
    }

    /// One more unit done (a sweep's finished run).
    pub fn inc(&self, note: &str) {
        self.bar.inc(1);
        self.plain_line(self.bar.position(), note);
    }

    /// Clears the bar; after plain lines, prints the last one (where it ended, how fast).
    pub fn finish(&self) {
        self.finish_at(self.bar.position());
    }

    /// [`Progress::finish`] at `pos` (a caller that updates only now and then ends between).
    pub fn finish_at(&self, pos: u64) {
        self.bar.set_position(pos);
        self.bar.finish_and_clear();
        let Some(plain) = &self.plain else { return };
        let Ok(p) = plain.lock() else { return };
        if p.printed {
            let pace = Pace::of_units(self.unit, pos, self.total, p.start.elapsed());
            let line = plain_text(&self.what, self.unit, pos, self.total, pace, "");
            eprintln!("{line} (done)");
        }
    }

    /// Moves to `pos` with a pace of the caller's own (computed only when a line is due,
    /// from the time since the start); `note` as in [`Progress::set`].
    pub fn set_paced(&self, pos: u64, pace: impl FnOnce(Duration) -> Pace, note: &str) {
        self.bar.set_position(pos);
        if !self.bar.is_hidden() {
            self.bar.set_message(note.to_string());
        }
        self.line_with(pos, note, pace);
    }

    /// How often a caller with no natural moment to report should call
    /// [`Progress::set_paced`] (a sweep's runs in flight): the plain lines' interval, a
    /// second for a bar, `None` when nothing is shown.
    pub fn tick_every(&self) -> Option<Duration> {
        match &self.plain {
            Some(p) => p.lock().ok().map(|p| p.every),
            None => (!self.bar.is_hidden()).then_some(Duration::from_secs(1)),
        }
    }

    fn plain_line(&self, pos: u64, note: &str) {
        let (unit, total) = (self.unit, self.total);
        self.line_with(pos, note, |e| Pace::of_units(unit, pos, total, e));
    }

    fn line_with(&self, pos: u64, note: &str, pace: impl FnOnce(Duration) -> Pace) {
        let Some(plain) = &self.plain else { return };
        let Ok(mut p) = plain.lock() else { return };
        let now = Instant::now();
        if now < p.next {
            return;
        }
        p.next = now + p.every;
        p.printed = true;
        let pace = pace(now - p.start);
        let line = plain_text(&self.what, self.unit, pos, self.total, pace, note);
        eprintln!("{line}");
    }
}

/// Each estimator's consensus for a progress note: `gbp ✓81  simple …` (✓ and the step where
/// it was reached, … while it has not been).
pub fn consensus_note(status: &[(swarmrank_agent::machine::EstimatorKind, Option<u64>)]) -> String {
    let parts: Vec<String> = status
        .iter()
        .map(|(k, s)| match s {
            Some(s) => format!("{} ✓{s}", k.as_str()),
            None => format!("{} …", k.as_str()),
        })
        .collect();
    parts.join("  ")
}

/// `run: 1200/30000 steps (4 %), 812 steps/s, eta 35 s, consensus …`.
fn plain_text(what: &str, unit: &str, pos: u64, total: u64, pace: Pace, note: &str) -> String {
    let pct = if total > 0 {
        100.0 * pos as f64 / total as f64
    } else {
        0.0
    };
    let eta = match pace.eta {
        Some(d) => format!("{:.0} s", d.as_secs_f64()),
        None => "unknown".to_string(),
    };
    let rate = if pace.rate >= 10.0 {
        format!("{:.0}", pace.rate)
    } else {
        format!("{:.2}", pace.rate)
    };
    let rate_unit = pace.unit;
    let mut s =
        format!("{what}: {pos}/{total} {unit} ({pct:.0} %), {rate} {rate_unit}/s, eta {eta}");
    if !note.is_empty() {
        s.push_str(", ");
        s.push_str(note);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plain_line_says_where_how_fast_and_how_long() {
        let pace = Pace::of_units("steps", 1200, 30_000, Duration::from_secs(2));
        let line = plain_text("run", "steps", 1200, 30_000, pace, "0 problems");
        assert_eq!(
            line,
            "run: 1200/30000 steps (4 %), 600 steps/s, eta 48 s, 0 problems"
        );
    }

    #[test]
    fn the_interval_is_seconds_or_off() {
        assert_eq!(parse_every("0.5"), Ok(Some(Duration::from_millis(500))));
        assert_eq!(parse_every("off"), Ok(None));
        for bad in ["0", "-1", "soon", "inf", ""] {
            assert!(parse_every(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_slow_start_has_no_eta_and_two_decimals() {
        let pace = Pace::of_units("steps", 0, 100, Duration::from_secs(3));
        let line = plain_text("launch", "steps", 0, 100, pace, "");
        assert_eq!(line, "launch: 0/100 steps (0 %), 0.00 steps/s, eta unknown");
        let pace = Pace::of_units("runs", 1, 10, Duration::from_secs(4));
        let line = plain_text("sweep", "runs", 1, 10, pace, "");
        assert_eq!(line, "sweep: 1/10 runs (10 %), 0.25 runs/s, eta 36 s");
    }
}
