//! The sans-IO core of the link shaper: when a chunk of a TCP stream that reached the relay
//! at a given moment may leave it (delay, jitter, loss), from seeded draws.
//!
//! A relay sees a byte stream, not packets, so what it can emulate honestly is what the
//! receiving application would see on a real lossy link:
//!
//! * **delay** and **jitter**: every chunk leaves `delay ± U(jitter)` after it arrived (never
//!   below zero, as netem's `delay D J`), but never before the chunk ahead of it — a TCP
//!   stream is delivered in order, so a late chunk holds back the ones behind it;
//! * **loss**: TCP never loses bytes, it retransmits them. A lost segment reaches the
//!   application one retransmission timeout later (and the stream behind it waits: head of
//!   line blocking); a segment lost again waits twice as long (exponential back-off). So a
//!   "lost" chunk is delayed by `rto`, `2·rto`, … and nothing is ever dropped or corrupted.
//!   The draw is per chunk the relay reads (up to a read buffer of bytes, which can be several
//!   segments), so `loss` is a per-burst rate, not netem's per-packet one.
//!
//! A connection-level failure (the peer unreachable) is not loss: that is the relay's cut
//! (see [`super::relay`]).

use std::time::Duration;

use rand::RngExt;
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

/// Retransmissions of one chunk at most (each doubling the wait), as a bound for a loss
/// rate close to 1.
pub const MAX_RETRANSMISSIONS: u32 = 6;

/// How one direction of a link is shaped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeParams {
    /// Constant one-way delay.
    pub delay: Duration,
    /// Half-width of the uniform jitter added to `delay`.
    pub jitter: Duration,
    /// Probability that a chunk is "lost" once (and retransmitted after `rto`), in [0, 1).
    pub loss: f64,
    /// The retransmission timeout a lost chunk waits (Linux's floor is 200 ms).
    pub rto: Duration,
}

impl ShapeParams {
    /// A link that forwards at once.
    pub const CLEAR: ShapeParams = ShapeParams {
        delay: Duration::ZERO,
        jitter: Duration::ZERO,
        loss: 0.0,
        rto: Duration::from_millis(200),
    };

    /// Whether this shapes at all.
    pub fn is_clear(&self) -> bool {
        self.delay.is_zero() && self.jitter.is_zero() && self.loss == 0.0
    }

    /// `loss` must be a probability below 1 and `rto` positive when there is loss.
    pub fn validate(&self) -> Result<(), ShapeError> {
        if !(0.0..1.0).contains(&self.loss) {
            return Err(ShapeError::Loss(self.loss));
        }
        if self.loss > 0.0 && self.rto.is_zero() {
            return Err(ShapeError::ZeroRto);
        }
        Ok(())
    }
}

/// Shaping parameters that cannot be honoured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    #[error("loss must be a probability in [0, 1), got {0}")]
    Loss(f64),
    #[error("loss needs a positive retransmission timeout (rto)")]
    ZeroRto,
}

/// When a chunk leaves, and how often it was "lost" on the way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Release {
    /// Since the relay's epoch.
    pub at: Duration,
    pub retransmissions: u32,
}

/// One direction of one link: in-order release times from seeded draws.
#[derive(Debug, Clone)]
pub struct Shaper {
    params: ShapeParams,
    rng: SimRng,
    last: Duration,
}

impl Shaper {
    /// `link` names the direction's own random stream of the run seeded with `seed`.
    pub fn new(params: ShapeParams, seed: u64, link: u32) -> Result<Shaper, ShapeError> {
        params.validate()?;
        Ok(Shaper {
            params,
            rng: rng_for(seed, Stream::LinkShaper { link }),
            last: Duration::ZERO,
        })
    }

    /// The release of a chunk that arrived at `now` (since the relay's epoch; calls come in
    /// arrival order).
    pub fn release(&mut self, now: Duration) -> Release {
        let p = self.params;
        let mut at = now + p.delay;
        if !p.jitter.is_zero() {
            let j = p.jitter.as_secs_f64() * (2.0 * self.rng.random::<f64>() - 1.0);
            at = Duration::from_secs_f64((at.as_secs_f64() + j).max(now.as_secs_f64()));
        }
        let mut retransmissions = 0;
        while p.loss > 0.0
            && retransmissions < MAX_RETRANSMISSIONS
            && self.rng.random::<f64>() < p.loss
        {
            at += p.rto * (1 << retransmissions);
            retransmissions += 1;
        }
        at = at.max(self.last);
        self.last = at;
        Release {
            at,
            retransmissions,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn delay_alone_is_exact() {
        let p = ShapeParams {
            delay: ms(30),
            ..ShapeParams::CLEAR
        };
        let mut s = Shaper::new(p, 1, 0).unwrap();
        let got: Vec<Duration> = [0, 5, 100].iter().map(|&t| s.release(ms(t)).at).collect();
        assert_eq!(got, vec![ms(30), ms(35), ms(130)]);
    }

    #[test]
    fn jitter_stays_in_its_band_keeps_order_and_repeats_with_the_seed() {
        let p = ShapeParams {
            delay: ms(20),
            jitter: ms(10),
            ..ShapeParams::CLEAR
        };
        let run = |seed| {
            let mut s = Shaper::new(p, seed, 3).unwrap();
            (0..200).map(|t| s.release(ms(t)).at).collect::<Vec<_>>()
        };
        let a = run(7);
        assert_eq!(a, run(7));
        assert_ne!(a, run(8));
        for (t, w) in a.windows(2).enumerate() {
            assert!(w[0] <= w[1], "out of order at {t}");
        }
        for (t, at) in a.iter().enumerate() {
            // At least `delay - jitter` after arrival unless held behind an earlier chunk;
            // never more than `delay + jitter` after the latest arrival so far.
            assert!(*at <= ms(t as u64 + 30), "{t}: {at:?}");
            assert!(*at >= ms(t as u64 + 10), "{t}: {at:?}");
        }
    }

    #[test]
    fn a_lost_chunk_waits_for_its_retransmissions_and_holds_back_the_next() {
        let p = ShapeParams {
            loss: 0.5,
            rto: ms(200),
            ..ShapeParams::CLEAR
        };
        let mut s = Shaper::new(p, 11, 0).unwrap();
        let mut last = Duration::ZERO;
        let mut lost = 0;
        for t in 0..1000u64 {
            let r = s.release(ms(t));
            // The wait is exactly the back-off sum, unless an earlier chunk is still later.
            let backoff: u64 = (0..r.retransmissions).map(|k| 200 << k).sum();
            assert_eq!(r.at, (ms(t + backoff)).max(last), "chunk {t}");
            last = r.at;
            lost += u32::from(r.retransmissions > 0);
        }
        // About half of the chunks with a fair coin; seeded, so exactly this many.
        assert_eq!(lost, 484);
    }

    #[test]
    fn impossible_parameters_are_refused() {
        let bad = ShapeParams {
            loss: 1.0,
            ..ShapeParams::CLEAR
        };
        assert_eq!(Shaper::new(bad, 0, 0).unwrap_err(), ShapeError::Loss(1.0));
        let no_rto = ShapeParams {
            loss: 0.1,
            rto: Duration::ZERO,
            ..ShapeParams::CLEAR
        };
        assert_eq!(no_rto.validate(), Err(ShapeError::ZeroRto));
        assert!(ShapeParams::CLEAR.is_clear());
    }
}
