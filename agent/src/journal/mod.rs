//! The per-agent measurement journal: an append-only, checksummed log of this robot's own
//! measurements, so a restarted agent process gets its own row back instead of losing it.
//!
//! A robot is the only writer of its row of the statistics table; peers hold copies, but
//! possibly not the newest entries (the crash may come right after a measurement whose
//! message never left). The journal is written *before* the measurement is acted on, and
//! replayed with [`crate::machine::Agent::replay_own`] at start-up.
//!
//! * [`codec`]: the byte format and the scanner (pure, fuzzable).
//! * [`policy`]: when appends are made durable ([`FsyncPolicy`]).
//! * [`mod@file`]: the file itself: open with recovery (torn tail truncated, another run's file
//!   set aside), append.

pub mod codec;
pub mod file;
pub mod policy;

pub use codec::{
    Damage, DamageKind, FORMAT_VERSION, HEADER_LEN, HeaderError, JournalHeader, JournalRecord,
    MAGIC, MAX_PAYLOAD, Scan, decode_header, encode_header, encode_record, scan, scan_file,
};
pub use file::{Journal, JournalError, Recovery};
pub use policy::{FsyncPolicy, ParseFsyncPolicyError};
