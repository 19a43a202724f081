//! A sweep's progress while its runs are in flight: runs done of the total, the steps the
//! runs in flight have taken, steps per second and an ETA, through the shared
//! [`crate::progress::Progress`] (a bar on a terminal, a plain line every
//! `SWARMRANK_PROGRESS_EVERY` otherwise).
//!
//! A sweep whose single runs take minutes would otherwise print only when a run ends. Each
//! worker reports its run's step (an atomic store per step; every [`POLL_STEPS`] steps it
//! offers a line), and a ticker thread offers one every interval, so a line comes even when
//! one step takes longer than the interval. Nothing here touches a result file.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use crate::progress::{Pace, Progress};

/// A worker offers a line every this many steps of its run.
pub const POLL_STEPS: u64 = 1024;

/// What the workers and the ticker share.
pub struct SweepProgress {
    bar: Progress,
    /// Planned steps of every pending run (the ETA's whole).
    planned_total: u64,
    /// Planned steps of the finished runs (a run stopped at consensus counts whole).
    planned_done: AtomicU64,
    /// Steps the finished runs took.
    steps_done: AtomicU64,
    runs_done: AtomicU64,
    /// Per worker thread: the step its run is at (0: none in flight or not started).
    in_flight: Vec<AtomicU64>,
    running: AtomicUsize,
    /// Prefix of every note (`3 done before (resumed)`).
    note: String,
    stop: Mutex<bool>,
    wake: Condvar,
}

impl SweepProgress {
    /// Progress over runs of `planned` steps each, on `workers` threads.
    pub fn new(planned: &[u64], workers: usize, note: String) -> SweepProgress {
        SweepProgress {
            bar: Progress::new("sweep", "runs", planned.len() as u64, true),
            planned_total: planned.iter().sum(),
            planned_done: AtomicU64::new(0),
            steps_done: AtomicU64::new(0),
            runs_done: AtomicU64::new(0),
            in_flight: (0..workers.max(1)).map(|_| AtomicU64::new(0)).collect(),
            running: AtomicUsize::new(0),
            note,
            stop: Mutex::new(false),
            wake: Condvar::new(),
        }
    }

    fn slot(&self) -> &AtomicU64 {
        let i = rayon::current_thread_index().unwrap_or(0);
        &self.in_flight[i % self.in_flight.len()]
    }

    /// A worker starts a run.
    pub fn started(&self) {
        self.slot().store(0, Ordering::Relaxed);
        self.running.fetch_add(1, Ordering::Relaxed);
    }

    /// A worker's run reached `step`; every [`POLL_STEPS`] a line is offered.
    pub fn at_step(&self, step: u64) {
        self.slot().store(step, Ordering::Relaxed);
        if step.is_multiple_of(POLL_STEPS) {
            self.offer();
        }
    }

    /// A worker's run of `planned` steps ended after `steps_run`.
    pub fn finished(&self, planned: u64, steps_run: u64) {
        self.slot().store(0, Ordering::Relaxed);
        self.planned_done.fetch_add(planned, Ordering::Relaxed);
        self.steps_done.fetch_add(steps_run, Ordering::Relaxed);
        self.runs_done.fetch_add(1, Ordering::Relaxed);
        self.running.fetch_sub(1, Ordering::Relaxed);
        self.offer();
    }

    /// A line (or the bar's state) now, if one is due.
    fn offer(&self) {
        let flying: u64 = self
            .in_flight
            .iter()
            .map(|s| s.load(Ordering::Relaxed))
            .sum();
        let running = self.running.load(Ordering::Relaxed);
        let done = self.runs_done.load(Ordering::Relaxed);
        let planned_done = self.planned_done.load(Ordering::Relaxed) + flying;
        let steps = self.steps_done.load(Ordering::Relaxed) + flying;
        let mut note = format!("{running} in flight at {flying} steps");
        if !self.note.is_empty() {
            note = format!("{}, {note}", self.note);
        }
        let total = self.planned_total;
        let pace = |elapsed: Duration| sweep_pace(steps, planned_done, total, elapsed);
        self.bar.set_paced(done, pace, &note);
    }

    /// Offers a line every interval until [`SweepProgress::end`]; run it on its own thread.
    pub fn tick(&self) {
        let Some(every) = self.bar.tick_every() else {
            return;
        };
        // Tiny test intervals must not spin: the workers' polls cover those.
        let every = every.max(Duration::from_millis(100));
        let mut stop = self.stop.lock().unwrap_or_else(|p| p.into_inner());
        while !*stop {
            stop = match self.wake.wait_timeout(stop, every) {
                Ok((s, _)) => s,
                Err(p) => p.into_inner().0,
            };
            if !*stop {
                self.offer();
            }
        }
    }

    /// A guard that calls [`SweepProgress::end`] when dropped.
    pub fn end_on_drop(&self) -> EndOnDrop<'_> {
        EndOnDrop(self)
    }

    /// Stops the ticker and prints the last line.
    pub fn end(&self) {
        *self.stop.lock().unwrap_or_else(|p| p.into_inner()) = true;
        self.wake.notify_all();
        self.bar.finish_at(self.runs_done.load(Ordering::Relaxed));
    }
}

/// Ends the progress (the ticker stops) when dropped.
pub struct EndOnDrop<'a>(&'a SweepProgress);

impl Drop for EndOnDrop<'_> {
    fn drop(&mut self) {
        self.0.end();
    }
}

/// Steps per second from `steps` run, and the ETA from the share of the planned steps done:
/// a run that stopped at consensus early shortens it.
fn sweep_pace(steps: u64, planned_done: u64, planned_total: u64, elapsed: Duration) -> Pace {
    let secs = elapsed.as_secs_f64();
    let rate = if secs > 0.0 { steps as f64 / secs } else { 0.0 };
    let eta = (planned_done > 0 && planned_total >= planned_done)
        .then(|| {
            let left = (planned_total - planned_done) as f64 / planned_done as f64;
            Duration::try_from_secs_f64(secs * left).ok()
        })
        .flatten();
    Pace {
        rate,
        unit: "steps",
        eta,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eta_follows_the_share_of_planned_steps_done() {
        let p = sweep_pace(3000, 5000, 20_000, Duration::from_secs(10));
        assert_eq!(p.rate, 300.0);
        assert_eq!(p.eta, Some(Duration::from_secs(30)));
        assert_eq!(sweep_pace(0, 0, 100, Duration::from_secs(1)).eta, None);
    }
}
