//! Pure timing helpers of the rosbridge client: exponential reconnect backoff and the stale-pose
//! monitor. Times are milliseconds on the caller's monotonic clock.

use std::time::Duration;

/// Exponential backoff: `initial`, `initial·factor`, ... capped at `max`; [`Backoff::reset`]
/// after a connection proved healthy. Deterministic (no jitter: one bridge per rover, so there
/// is no herd to spread).
#[derive(Debug, Clone, PartialEq)]
pub struct Backoff {
    initial: Duration,
    max: Duration,
    factor: f64,
    next: Duration,
}

impl Backoff {
    pub fn new(initial: Duration, max: Duration, factor: f64) -> Self {
        let factor = if factor.is_finite() && factor >= 1.0 {
            factor
        } else {
            2.0
        };
        let max = max.max(initial);
        Backoff {
            initial,
            max,
            factor,
            next: initial,
        }
    }

    /// The delay before the next attempt; grows the one after.
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = self.next.mul_f64(self.factor).min(self.max);
        d
    }

    pub fn reset(&mut self) {
        self.next = self.initial;
    }
}

/// A change of pose freshness.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Freshness {
    /// No pose for longer than the limit; `age_ms` since the last one (or since start).
    Stale { age_ms: u64 },
    /// Poses are arriving again.
    Fresh,
}

/// Reports, once per transition, when no pose has arrived for more than `after_ms`.
#[derive(Debug, Clone, PartialEq)]
pub struct StaleMonitor {
    after_ms: u64,
    last_ms: u64,
    stale: bool,
}

impl StaleMonitor {
    /// Starts counting at `now_ms` (a pose is due within `after_ms` of start too).
    pub fn new(after_ms: u64, now_ms: u64) -> Self {
        StaleMonitor {
            after_ms,
            last_ms: now_ms,
            stale: false,
        }
    }

    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// A pose arrived.
    pub fn on_pose(&mut self, now_ms: u64) -> Option<Freshness> {
        self.last_ms = now_ms;
        if self.stale {
            self.stale = false;
            Some(Freshness::Fresh)
        } else {
            None
        }
    }

    /// Checks the clock.
    pub fn check(&mut self, now_ms: u64) -> Option<Freshness> {
        let age_ms = now_ms.saturating_sub(self.last_ms);
        if !self.stale && age_ms > self.after_ms {
            self.stale = true;
            Some(Freshness::Stale { age_ms })
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_cap_and_resets() {
        let ms = Duration::from_millis;
        let mut b = Backoff::new(ms(100), ms(1000), 2.0);
        let seq: Vec<_> = (0..6).map(|_| b.next_delay()).collect();
        assert_eq!(
            seq,
            vec![ms(100), ms(200), ms(400), ms(800), ms(1000), ms(1000)]
        );
        b.reset();
        assert_eq!(b.next_delay(), ms(100));
        // nonsense factor falls back to 2
        let mut b = Backoff::new(ms(10), ms(100), f64::NAN);
        b.next_delay();
        assert_eq!(b.next_delay(), ms(20));
    }

    #[test]
    fn stale_reported_once_per_transition() {
        let mut m = StaleMonitor::new(500, 0);
        assert_eq!(m.check(400), None);
        assert_eq!(m.check(501), Some(Freshness::Stale { age_ms: 501 }));
        assert_eq!(m.check(900), None);
        assert_eq!(m.on_pose(950), Some(Freshness::Fresh));
        assert_eq!(m.on_pose(1000), None);
        assert_eq!(m.check(1400), None);
        assert_eq!(m.check(1600), Some(Freshness::Stale { age_ms: 600 }));
    }
}
