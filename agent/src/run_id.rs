//! The run identity every message header carries: a stable 64-bit hash of what defines a run
//! (the simulation's serialised config; a rover swarm's name and seed), so runs of different
//! conditions never accept each other's messages.

/// FNV-1a (64 bit) of `bytes`: stable across Rust versions and platforms, unlike the
/// standard hasher, so a run's id is the same wherever and whenever it is computed.
pub fn fnv1a64(bytes: impl IntoIterator<Item = u8>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        // The published FNV-1a 64 test vectors.
        assert_eq!(fnv1a64([]), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(*b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(*b"foobar"), 0x8594_4171_f739_67e8);
    }
}
