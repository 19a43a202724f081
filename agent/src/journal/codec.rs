//! The journal's byte format, sans I/O.
//!
//! ```text
//! header  (16 bytes): "SRJ1" | format version u16 LE | run_id u64 LE | agent u16 LE
//! record  (repeated): len u16 LE | crc32(payload) u32 LE | payload (len bytes)
//! payload           : postcard of JournalRecord { step, node, value, pose_var }
//! ```
//!
//! A crash can leave a torn last record (the write was cut), and a bad disk or a stray
//! writer can damage any byte. [`scan`] therefore reads records until the first one that is
//! not whole and intact and stops there: a record's length prefix is itself unchecked, so
//! nothing after a bad record can be trusted to start at a record boundary.

use serde::{Deserialize, Serialize};

/// First bytes of every journal file.
pub const MAGIC: [u8; 4] = *b"SRJ1";
/// Bumped when the header or record layout changes; a file of another version is not read.
pub const FORMAT_VERSION: u16 = 2;
/// Bytes of the file header.
pub const HEADER_LEN: usize = 16;
/// Bytes before each record's payload: length (u16) and checksum (u32).
pub const RECORD_PREFIX: usize = 6;
/// Largest payload a valid record has: postcard varints of a u64 (10) and a u32 (5) plus two
/// f64s (16). A longer length prefix is damage, not a record.
pub const MAX_PAYLOAD: usize = 31;

/// Which run and robot a journal belongs to: replaying another run's (or robot's)
/// measurements would put foreign data into this robot's only-writer row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JournalHeader {
    pub run_id: u64,
    pub agent: u16,
}

/// One of this robot's own measurements.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JournalRecord {
    /// The simulation step of the visit that took it.
    pub step: u64,
    pub node: u32,
    pub value: f64,
    /// The per-axis pose variance (m²) the reading was attributed with (0: exact pose).
    pub pose_var: f64,
}

/// Why a file's header is not a journal header this code reads.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HeaderError {
    #[error("{have} bytes, a journal header has {HEADER_LEN}")]
    Short { have: usize },
    #[error("magic bytes {found:02x?}, expected {MAGIC:02x?} (\"SRJ1\")")]
    BadMagic { found: [u8; 4] },
    #[error("journal format version {found}, this build reads {FORMAT_VERSION}")]
    Version { found: u16 },
}

/// What was wrong with the first bad record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DamageKind {
    /// The bytes end inside the record (a cut write): `have` of the `need` bytes are there.
    Torn { have: usize, need: usize },
    /// The length prefix is 0 or above [`MAX_PAYLOAD`].
    BadLength { len: u16 },
    /// The payload does not match its checksum.
    BadChecksum { stored: u32, computed: u32 },
    /// The checksum matches but the payload is not a record (or has bytes left over).
    Undecodable { reason: String },
}

/// The first bad record of a journal: where it starts and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the bad record (from the start of the scanned bytes; file offsets for
    /// [`scan_file`]).
    pub offset: usize,
    pub kind: DamageKind,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = self.offset;
        match &self.kind {
            DamageKind::Torn { have, need } => {
                write!(f, "torn record at byte {at} ({have} of {need} bytes)")
            }
            DamageKind::BadLength { len } => {
                write!(
                    f,
                    "bad record length {len} at byte {at} (1..={MAX_PAYLOAD})"
                )
            }
            DamageKind::BadChecksum { stored, computed } => write!(
                f,
                "bad checksum at byte {at} (stored {stored:#010x}, payload {computed:#010x})"
            ),
            DamageKind::Undecodable { reason } => {
                write!(f, "undecodable record at byte {at}: {reason}")
            }
        }
    }
}

/// What a scan found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scan {
    /// The intact records before the first bad one, in file order.
    pub records: Vec<JournalRecord>,
    /// Length of the trusted prefix (header included for [`scan_file`]): truncate to it.
    pub good_len: usize,
    /// The first bad record, if any (everything from `good_len` on is untrusted).
    pub damage: Option<Damage>,
}

pub fn encode_header(h: &JournalHeader) -> [u8; HEADER_LEN] {
    let mut b = [0u8; HEADER_LEN];
    b[0..4].copy_from_slice(&MAGIC);
    b[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    b[6..14].copy_from_slice(&h.run_id.to_le_bytes());
    b[14..16].copy_from_slice(&h.agent.to_le_bytes());
    b
}

/// Reads the header at the start of `bytes` (further bytes are ignored).
pub fn decode_header(bytes: &[u8]) -> Result<JournalHeader, HeaderError> {
    let Some(b) = bytes.get(..HEADER_LEN) else {
        return Err(HeaderError::Short { have: bytes.len() });
    };
    let found = [b[0], b[1], b[2], b[3]];
    if found != MAGIC {
        return Err(HeaderError::BadMagic { found });
    }
    let version = u16::from_le_bytes([b[4], b[5]]);
    if version != FORMAT_VERSION {
        return Err(HeaderError::Version { found: version });
    }
    let mut run = [0u8; 8];
    run.copy_from_slice(&b[6..14]);
    Ok(JournalHeader {
        run_id: u64::from_le_bytes(run),
        agent: u16::from_le_bytes([b[14], b[15]]),
    })
}

/// Appends one framed record to `out` (so the file layer can write it with one call).
pub fn encode_record(rec: &JournalRecord, out: &mut Vec<u8>) {
    // Serialising four plain numbers into a Vec cannot fail; the length is ≤ MAX_PAYLOAD by
    // construction (see its doc).
    let payload = postcard::to_allocvec(rec).unwrap_or_default();
    out.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
}

/// Reads records from the start of `bytes` until the end or the first bad record.
pub fn scan(bytes: &[u8]) -> Scan {
    let mut scan = Scan::default();
    let mut at = 0usize;
    while at < bytes.len() {
        match record_at(bytes, at) {
            Ok((rec, next)) => {
                scan.records.push(rec);
                at = next;
            }
            Err(kind) => {
                scan.damage = Some(Damage { offset: at, kind });
                break;
            }
        }
    }
    scan.good_len = at;
    scan
}

/// Reads a whole journal file: its header, then [`scan`] of the rest with offsets (and
/// `good_len`) counted from the start of the file.
pub fn scan_file(bytes: &[u8]) -> Result<(JournalHeader, Scan), HeaderError> {
    let header = decode_header(bytes)?;
    let mut s = scan(&bytes[HEADER_LEN..]);
    s.good_len += HEADER_LEN;
    if let Some(d) = &mut s.damage {
        d.offset += HEADER_LEN;
    }
    Ok((header, s))
}

fn record_at(bytes: &[u8], at: usize) -> Result<(JournalRecord, usize), DamageKind> {
    let rest = &bytes[at..];
    if rest.len() < RECORD_PREFIX {
        return Err(DamageKind::Torn {
            have: rest.len(),
            need: RECORD_PREFIX,
        });
    }
    let len = u16::from_le_bytes([rest[0], rest[1]]);
    if len == 0 || usize::from(len) > MAX_PAYLOAD {
        return Err(DamageKind::BadLength { len });
    }
    let need = RECORD_PREFIX + usize::from(len);
    if rest.len() < need {
        return Err(DamageKind::Torn {
            have: rest.len(),
            need,
        });
    }
    let stored = u32::from_le_bytes([rest[2], rest[3], rest[4], rest[5]]);
    let payload = &rest[RECORD_PREFIX..need];
    let computed = crc32fast::hash(payload);
    if stored != computed {
        return Err(DamageKind::BadChecksum { stored, computed });
    }
    match postcard::take_from_bytes::<JournalRecord>(payload) {
        Ok((rec, [])) => Ok((rec, at + need)),
        Ok((_, left)) => Err(DamageKind::Undecodable {
            reason: format!("{} bytes after the record", left.len()),
        }),
        Err(e) => Err(DamageKind::Undecodable {
            reason: e.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn largest_record_fits_max_payload() {
        let mut b = Vec::new();
        encode_record(
            &JournalRecord {
                step: u64::MAX,
                node: u32::MAX,
                value: f64::MIN,
                pose_var: f64::MAX,
            },
            &mut b,
        );
        assert_eq!(b.len(), RECORD_PREFIX + MAX_PAYLOAD);
        assert_eq!(scan(&b).records.len(), 1);
    }

    #[test]
    fn header_round_trip_and_refusals() {
        let h = JournalHeader {
            run_id: 0x0123_4567_89ab_cdef,
            agent: 7,
        };
        let b = encode_header(&h);
        assert_eq!(decode_header(&b), Ok(h));
        assert_eq!(decode_header(&b[..5]), Err(HeaderError::Short { have: 5 }));
        let mut bad = b;
        bad[0] = b'X';
        assert!(matches!(
            decode_header(&bad),
            Err(HeaderError::BadMagic { .. })
        ));
        let mut v1 = b;
        v1[4] = 1;
        assert_eq!(decode_header(&v1), Err(HeaderError::Version { found: 1 }));
    }

    #[test]
    fn checksummed_but_undecodable_payload_is_damage() {
        // A payload with a valid checksum that is not a record: a lone varint byte.
        let payload = [0x80u8];
        let mut b = vec![1, 0];
        b.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        b.extend_from_slice(&payload);
        let s = scan(&b);
        assert!(s.records.is_empty());
        assert_eq!(s.good_len, 0);
        assert!(matches!(
            s.damage,
            Some(Damage {
                offset: 0,
                kind: DamageKind::Undecodable { .. }
            })
        ));
    }
}
