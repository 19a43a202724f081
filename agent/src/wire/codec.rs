//! postcard encoding with a size bound, and the counters of what a receiver dropped.

use super::message::{Envelope, PROTOCOL_VERSION};
use serde::{Deserialize, Serialize};

/// Upper bound of one encoded message. A full 8 × 40 table relay would be 320 entries of
/// about 30 bytes; the sender caps relayed entries so a message stays under this bound, which
/// also sizes the shared-memory slots of the multi-process transport.
pub const MAX_MESSAGE_BYTES: usize = 4096;

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DecodeError {
    #[error("message of {0} bytes exceeds the {MAX_MESSAGE_BYTES}-byte bound")]
    TooLarge(usize),
    #[error("bytes do not decode as a message: {0}")]
    Malformed(String),
    #[error("protocol version {found}, expected {PROTOCOL_VERSION}")]
    WrongVersion { found: u16 },
    #[error("message from run {found:#x}, expected {expected:#x}")]
    WrongRun { found: u64, expected: u64 },
}

#[derive(Debug, thiserror::Error)]
#[error("message does not fit the {MAX_MESSAGE_BYTES}-byte bound")]
pub struct EncodeError;

/// Encodes an envelope; fails (instead of truncating) when it would exceed the bound.
pub fn encode(msg: &Envelope) -> Result<Vec<u8>, EncodeError> {
    let bytes = postcard::to_allocvec(msg).map_err(|_| EncodeError)?;
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(EncodeError);
    }
    Ok(bytes)
}

/// The length [`encode`] would give `msg`, without building the bytes (a counter of bytes
/// sent pays no second encoding on the agent's send path); `None` where `encode` fails.
pub fn encoded_len(msg: &Envelope) -> Option<usize> {
    let n = postcard::serialize_with_flavor(msg, postcard::ser_flavors::Size::default()).ok()?;
    (n <= MAX_MESSAGE_BYTES).then_some(n)
}

/// Decodes and checks the header against the receiver's run. Trailing bytes are malformed.
pub fn decode(bytes: &[u8], run_id: u64) -> Result<Envelope, DecodeError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(DecodeError::TooLarge(bytes.len()));
    }
    let (msg, rest): (Envelope, &[u8]) =
        postcard::take_from_bytes(bytes).map_err(|e| DecodeError::Malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(DecodeError::Malformed(format!(
            "{} trailing bytes",
            rest.len()
        )));
    }
    if msg.header.version != PROTOCOL_VERSION {
        return Err(DecodeError::WrongVersion {
            found: msg.header.version,
        });
    }
    if msg.header.run_id != run_id {
        return Err(DecodeError::WrongRun {
            found: msg.header.run_id,
            expected: run_id,
        });
    }
    Ok(msg)
}

/// What a receiver dropped, by reason; reported in the run summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DropCounters {
    pub malformed: u64,
    pub too_large: u64,
    pub wrong_version: u64,
    pub wrong_run: u64,
}

impl DropCounters {
    pub fn count(&mut self, err: &DecodeError) {
        match err {
            DecodeError::TooLarge(_) => self.too_large += 1,
            DecodeError::Malformed(_) => self.malformed += 1,
            DecodeError::WrongVersion { .. } => self.wrong_version += 1,
            DecodeError::WrongRun { .. } => self.wrong_run += 1,
        }
    }
    pub fn total(&self) -> u64 {
        self.malformed + self.too_large + self.wrong_version + self.wrong_run
    }
}

#[cfg(test)]
mod tests {
    use super::super::message::{Header, Payload, WireEntry};
    use super::*;

    #[test]
    fn encoded_len_is_the_length_of_the_encoding() {
        let env = sample();
        assert_eq!(encoded_len(&env), Some(encode(&env).unwrap().len()));
    }

    fn sample() -> Envelope {
        Envelope {
            header: Header {
                version: PROTOCOL_VERSION,
                run_id: 42,
                sender: 3,
                seq: 7,
                step: 100,
            },
            payload: Payload::Stats {
                entries: vec![WireEntry {
                    pose_var_sum: 0.0,
                    robot: 3,
                    node: 12,
                    count: 2,
                    prec_sum: 20.0,
                    weighted_sum: 11.0,
                    sq_sum: 6.1,
                    stamp: 2,
                }],
            },
        }
    }

    #[test]
    fn round_trip() {
        let bytes = encode(&sample()).unwrap();
        assert_eq!(decode(&bytes, 42).unwrap(), sample());
    }

    #[test]
    fn other_run_and_version_are_refused() {
        let bytes = encode(&sample()).unwrap();
        assert_eq!(
            decode(&bytes, 43),
            Err(DecodeError::WrongRun {
                found: 42,
                expected: 43
            })
        );
        let mut old = sample();
        old.header.version = PROTOCOL_VERSION + 1;
        let bytes = encode(&old).unwrap();
        assert!(matches!(
            decode(&bytes, 42),
            Err(DecodeError::WrongVersion { .. })
        ));
    }

    #[test]
    fn truncated_and_padded_bytes_are_malformed() {
        let bytes = encode(&sample()).unwrap();
        for cut in 0..bytes.len() {
            assert!(
                decode(&bytes[..cut], 42).is_err(),
                "prefix of {cut} bytes decoded"
            );
        }
        let mut padded = bytes.clone();
        padded.push(0);
        assert!(matches!(
            decode(&padded, 42),
            Err(DecodeError::Malformed(_))
        ));
    }

    #[test]
    fn oversized_messages_are_refused_both_ways() {
        let mut big = sample();
        if let Payload::Stats { entries } = &mut big.payload {
            let e = entries[0];
            entries.resize(1000, e);
        }
        assert!(encode(&big).is_err());
        assert!(matches!(
            decode(&vec![0u8; MAX_MESSAGE_BYTES + 1], 42),
            Err(DecodeError::TooLarge(_))
        ));
    }
}
