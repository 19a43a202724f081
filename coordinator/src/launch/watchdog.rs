//! The launch's watchdog on the world process: a world that stops answering ends the launch
//! (exit 5, `launch.stop = "world-failed"`, `launch.world.failed` saying why) instead of
//! hanging it for ever.
//!
//! Two bounds, both measured only while the coordinator is listening (time it spent elsewhere —
//! stopped itself by job control, or held by a paused live view — does not count):
//! * the world process is stopped (`kill -STOP`, state `T`) for [`STOPPED_LIMIT`] on end;
//! * it sent nothing for [`SILENCE_FLOOR`] plus one step's longest legitimate wait (the pace
//!   or tick period, plus the lockstep step timeout) since the coordinator last heard from it
//!   or acknowledged what it sent. The floor covers the world's own longest waits: a restarted
//!   agent's control answer and hello (10 s + 30 s).

use std::time::{Duration, Instant};

use swarmrank_protocol::launch_spec::ClockMode;
use swarmrank_protocol::transport::supervise;

/// How long the world may be seen stopped before it counts as hung.
pub const STOPPED_LIMIT: Duration = Duration::from_secs(2);
/// The silence every clock mode allows, before a step's own wait is added.
pub const SILENCE_FLOOR: Duration = Duration::from_secs(60);
/// A gap between two checks longer than this is time the coordinator was not listening.
const AWAY: Duration = Duration::from_secs(1);

#[derive(Debug)]
pub struct Watchdog {
    limit: Duration,
    heard: Instant,
    last_check: Instant,
    stopped_since: Option<Instant>,
}

/// The silence allowed under `clock` (module docs).
pub fn silence_limit(clock: &ClockMode) -> Duration {
    let period = |hz: f64| {
        (hz > 0.0)
            .then(|| Duration::try_from_secs_f64(1.0 / hz).ok())
            .flatten()
            .unwrap_or_default()
    };
    let step = match *clock {
        ClockMode::Lockstep {
            step_timeout_ms,
            pace_hz,
        } => Duration::from_millis(step_timeout_ms) + pace_hz.map_or(Duration::ZERO, period),
        ClockMode::Realtime { hz } | ClockMode::RealtimeRelayed { hz } => period(hz),
    };
    SILENCE_FLOOR.saturating_add(step)
}

impl Watchdog {
    pub fn new(clock: &ClockMode) -> Watchdog {
        let now = Instant::now();
        Watchdog {
            limit: silence_limit(clock),
            heard: now,
            last_check: now,
            stopped_since: None,
        }
    }

    /// The world sent something, or the coordinator acknowledged what it sent.
    pub fn heard(&mut self) {
        self.heard = Instant::now();
    }

    /// Why the world process `pid` counts as hung, if it does; `listening`: whether silence
    /// counts now (stepping, no stop asked for: a stop has its own grace).
    pub fn check(&mut self, pid: u32, listening: bool) -> Option<String> {
        let now = Instant::now();
        let gap = now.saturating_duration_since(self.last_check);
        self.last_check = now;
        if gap > AWAY {
            self.heard += gap;
            self.stopped_since = None;
        }
        if supervise::process_state(pid) == Some('T') {
            let since = *self.stopped_since.get_or_insert(now);
            if now.saturating_duration_since(since) >= STOPPED_LIMIT {
                return Some(format!(
                    "was stopped from outside (state T, e.g. kill -STOP) for {:.1} s and \
                     answered nothing: taken as hung",
                    STOPPED_LIMIT.as_secs_f64()
                ));
            }
        } else {
            self.stopped_since = None;
        }
        let silent = now.saturating_duration_since(self.heard);
        (listening && silent >= self.limit).then(|| {
            format!(
                "sent nothing for {:.1} s (the bound for this clock): taken as hung",
                silent.as_secs_f64()
            )
        })
    }

    /// Whether `pid` is stopped now (for a stop request it could not answer).
    pub fn stopped(pid: u32) -> bool {
        supervise::process_state(pid) == Some('T')
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_silence_bound_adds_one_steps_wait_to_the_floor() {
        let lock = ClockMode::Lockstep {
            step_timeout_ms: 2_000,
            pace_hz: Some(0.5),
        };
        assert_eq!(silence_limit(&lock), SILENCE_FLOOR + Duration::from_secs(4));
        let rt = ClockMode::Realtime { hz: 10.0 };
        assert_eq!(
            silence_limit(&rt),
            SILENCE_FLOOR + Duration::from_millis(100)
        );
        let zero = ClockMode::Realtime { hz: 0.0 };
        assert_eq!(silence_limit(&zero), SILENCE_FLOOR);
    }

    #[test]
    fn a_stopped_process_is_named_after_the_limit_and_a_running_one_never() {
        let mut child = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .expect("sleep");
        let pid = child.id();
        let clock = ClockMode::Lockstep {
            step_timeout_ms: 1_000,
            pace_hz: None,
        };
        let mut w = Watchdog::new(&clock);
        assert_eq!(w.check(pid, true), None, "running and just heard");
        supervise::signal(pid, libc::SIGSTOP);
        let t0 = Instant::now();
        let why = loop {
            if let Some(why) = w.check(pid, true) {
                break why;
            }
            assert!(t0.elapsed() < STOPPED_LIMIT * 3, "not detected in time");
            std::thread::sleep(Duration::from_millis(100));
        };
        assert!(
            t0.elapsed() >= STOPPED_LIMIT && why.contains("state T"),
            "{why}"
        );
        supervise::signal(pid, libc::SIGCONT);
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(w.check(pid, true), None, "continued: running again");
        let _ = child.kill();
        let _ = child.wait();
    }
}
