//! When to restart a dead agent (pure): exponential backoff from `initial` doubling up to
//! `max`, back to `initial` once an agent has run for [`RestartPolicy::HEALTHY_AFTER_MS`] —
//! a crash loop does not hammer the rover, a rare crash is repaired at once. The agent
//! replays its journal on restart (when it has one), so restarting is always safe.

/// The backoff state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestartPolicy {
    initial_ms: u64,
    max_ms: u64,
    next_ms: u64,
    restarts: u64,
}

impl RestartPolicy {
    /// An agent that ran this long before dying counts as healthy: the delay resets.
    pub const HEALTHY_AFTER_MS: u64 = 60_000;

    pub fn new(initial_s: f64, max_s: f64) -> Self {
        let initial_ms = (initial_s * 1000.0).round().max(1.0) as u64;
        let max_ms = ((max_s * 1000.0).round() as u64).max(initial_ms);
        RestartPolicy {
            initial_ms,
            max_ms,
            next_ms: initial_ms,
            restarts: 0,
        }
    }

    /// The agent died after running `ran_ms`: how long to wait before starting it again.
    pub fn on_death(&mut self, ran_ms: u64) -> u64 {
        if ran_ms >= Self::HEALTHY_AFTER_MS {
            self.next_ms = self.initial_ms;
        }
        let delay = self.next_ms;
        self.next_ms = (self.next_ms.saturating_mul(2)).min(self.max_ms);
        self.restarts += 1;
        delay
    }

    /// Restarts so far.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_to_the_cap_and_resets_after_a_healthy_run() {
        let mut p = RestartPolicy::new(0.5, 3.0);
        let d: Vec<u64> = (0..5).map(|_| p.on_death(10)).collect();
        assert_eq!(d, vec![500, 1000, 2000, 3000, 3000]);
        assert_eq!(p.on_death(RestartPolicy::HEALTHY_AFTER_MS), 500);
        assert_eq!(p.restarts(), 6);
    }
}
