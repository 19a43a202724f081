//! Seeded randomness: every component derives its own stream from the run seed.
//!
//! A component never shares an RNG with another one, so adding a random draw in one place
//! cannot shift the draws of another (the sweep compares conditions on identical streams).
//! The algorithm is named explicitly (xoshiro256++) rather than `StdRng`, whose algorithm
//! may change between `rand` releases.

use rand::SeedableRng;
pub use rand::rngs::Xoshiro256PlusPlus as SimRng;

/// Which component a stream belongs to. New components get a new variant, never a reused one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// The signal field (node severities, centre).
    Field,
    /// Sensor noise added to measurements.
    SensorNoise,
    /// One agent's patrol decisions (tie breaks, random walks).
    Patrol { agent: u32 },
    /// Grid-world movement conflict resolution.
    Movement,
    /// The communication channel (loss, latency jitter).
    Channel,
    /// Random fault plans.
    Faults,
    /// Calibration Monte Carlo draws.
    Calibration,
    /// The static part of the simulated RSSI field (transmitter position, shadowing).
    RssiField,
    /// One robot's RSSI receiver: fast fading, temporal wobble and receiver error.
    RssiReceiver { agent: u32 },
    /// One robot's localisation error (the simulated pose error).
    PoseError { agent: u32 },
    /// Which readings of an outlier sensor fault are outliers, and their signs.
    SensorOutliers,
    /// One direction of one emulated network link (the hardware crate's link shaper:
    /// jitter and retransmission draws).
    LinkShaper { link: u32 },
}

impl Stream {
    fn tag(self) -> u64 {
        match self {
            Stream::Field => 1,
            Stream::SensorNoise => 2,
            Stream::Patrol { agent } => 0x1000_0000 + u64::from(agent),
            Stream::Movement => 3,
            Stream::Channel => 4,
            Stream::Faults => 5,
            Stream::Calibration => 6,
            Stream::RssiField => 7,
            Stream::RssiReceiver { agent } => 0x2000_0000 + u64::from(agent),
            Stream::PoseError { agent } => 0x3000_0000 + u64::from(agent),
            Stream::SensorOutliers => 8,
            Stream::LinkShaper { link } => 0x4000_0000 + u64::from(link),
        }
    }
}

/// The RNG for `stream` in a run seeded with `seed`.
pub fn rng_for(seed: u64, stream: Stream) -> SimRng {
    SimRng::seed_from_u64(splitmix64(seed ^ splitmix64(stream.tag())))
}

/// SplitMix64 finaliser: decorrelates nearby seeds before they reach the generator.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let a: u64 = rng_for(7, Stream::Field).random();
        let b: u64 = rng_for(7, Stream::Field).random();
        let c: u64 = rng_for(7, Stream::SensorNoise).random();
        let d: u64 = rng_for(8, Stream::Field).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
