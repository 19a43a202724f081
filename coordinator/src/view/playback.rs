//! Play, pause and speed: the gate a watched run passes once per step.
//!
//! The page sets it; the run asks it after every step. Pausing holds the run (in-process: the
//! step loop; `launch`: the coordinator stops reading records, so the world waits on its flow
//! control). Speed caps steps per second, measured from the last change so a new speed takes
//! effect at once. A stop request (Ctrl-C) always gets through.

use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use serde::Serialize;

/// What the page sees of the gate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlaybackState {
    pub paused: bool,
    /// Steps per second at most (`None`: as fast as the run goes).
    pub speed_hz: Option<f64>,
}

struct Clock {
    state: PlaybackState,
    /// Steps passed since `since` at the current speed.
    steps: u64,
    since: Instant,
}

pub struct Playback {
    clock: Mutex<Clock>,
    changed: Condvar,
}

/// How long one wait lasts before the stop flag is checked again.
const SLICE: Duration = Duration::from_millis(50);

impl Playback {
    pub fn new(speed_hz: Option<f64>) -> Playback {
        Playback {
            clock: Mutex::new(Clock {
                state: PlaybackState {
                    paused: false,
                    speed_hz: speed_hz.filter(|s| s.is_finite() && *s > 0.0),
                },
                steps: 0,
                since: Instant::now(),
            }),
            changed: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Clock> {
        self.clock.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn state(&self) -> PlaybackState {
        self.lock().state
    }

    pub fn set_paused(&self, paused: bool) {
        let mut c = self.lock();
        c.state.paused = paused;
        c.steps = 0;
        c.since = Instant::now();
        self.changed.notify_all();
    }

    /// A new speed (`None`, zero, negative or NaN: unlimited).
    pub fn set_speed(&self, speed_hz: Option<f64>) {
        let mut c = self.lock();
        c.state.speed_hz = speed_hz.filter(|s| s.is_finite() && *s > 0.0);
        c.steps = 0;
        c.since = Instant::now();
        self.changed.notify_all();
    }

    /// Called after each step: returns once the run may take the next one (or `stop()`).
    pub fn gate(&self, stop: impl Fn() -> bool) {
        let mut c = self.lock();
        loop {
            if stop() {
                return;
            }
            if c.state.paused {
                c = self.wait(c, SLICE);
                continue;
            }
            let Some(hz) = c.state.speed_hz else {
                return;
            };
            let due = c.since + Duration::from_secs_f64((c.steps + 1) as f64 / hz);
            let now = Instant::now();
            if now >= due {
                c.steps += 1;
                return;
            }
            c = self.wait(c, (due - now).min(SLICE));
        }
    }

    fn wait<'a>(&self, c: MutexGuard<'a, Clock>, d: Duration) -> MutexGuard<'a, Clock> {
        match self.changed.wait_timeout(c, d) {
            Ok((c, _)) => c,
            Err(p) => p.into_inner().0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

    #[test]
    fn unlimited_passes_at_once() {
        let p = Playback::new(None);
        let t = Instant::now();
        for _ in 0..1000 {
            p.gate(|| false);
        }
        assert!(t.elapsed() < Duration::from_secs(1));
    }

    #[test]
    fn pause_holds_until_resumed_and_stop_gets_through() {
        let p = Arc::new(Playback::new(None));
        p.set_paused(true);
        let passed = Arc::new(AtomicU64::new(0));
        let (p2, n2) = (Arc::clone(&p), Arc::clone(&passed));
        let h = std::thread::spawn(move || {
            p2.gate(|| false);
            n2.fetch_add(1, Ordering::SeqCst);
        });
        std::thread::sleep(Duration::from_millis(150));
        assert_eq!(
            passed.load(Ordering::SeqCst),
            0,
            "a paused gate let a step through"
        );
        p.set_paused(false);
        h.join().expect("gate thread");
        assert_eq!(passed.load(Ordering::SeqCst), 1);
        p.set_paused(true);
        let stop = AtomicBool::new(true);
        p.gate(|| stop.load(Ordering::SeqCst));
        assert!(p.state().paused);
    }

    #[test]
    fn speed_spaces_the_steps() {
        let p = Playback::new(Some(100.0));
        let t = Instant::now();
        for _ in 0..10 {
            p.gate(|| false);
        }
        // Ten steps at 100 Hz take at least 100 ms (a lower bound; nothing here is timed
        // from above).
        assert!(t.elapsed() >= Duration::from_millis(99));
        p.set_speed(Some(f64::NAN));
        assert_eq!(p.state().speed_hz, None);
    }
}
