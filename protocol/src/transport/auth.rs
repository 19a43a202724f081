//! Swarm-key frame authentication: pure, sans-IO sealing and opening of transport frames.
//!
//! Across hosts (zenoh over the rovers' Wi-Fi) anything on the network can publish on a
//! swarm's key expressions, so every frame can carry proof that it comes from a member that
//! holds the swarm's 32-byte secret ([`SwarmKey`]). A sealed frame is
//!
//! ```text
//! [sender: u16 LE][counter: u64 LE][payload ...][tag: 16 bytes]
//! tag = HMAC-SHA256(key, DOMAIN || len(context) u64 LE || context || sender || counter || payload)[..16]
//! ```
//!
//! * The `context` (the link's key expression) is authenticated but not sent, so a frame
//!   captured on one link does not verify on another.
//! * The tag is checked in constant time ([`hmac::Mac::verify_truncated_left`]) before
//!   anything else is believed; a 128-bit truncated HMAC-SHA256 tag is the usual strength for
//!   message authentication.
//! * Replay: per sender, counters must be strictly increasing. The [`Opener`] keeps one
//!   high-water mark per sender id (at most 65 536 marks) and advances it only for frames
//!   whose tag verified, so a forger cannot push a mark up.
//! * Restarts: [`Sealer::starting_now`] starts the counter at the wall-clock time in ns since
//!   the Unix epoch, so a restarted sender continues above every counter it used before (it
//!   would have had to send more than one frame per nanosecond to run ahead of the clock).
//!   If the sender's clock stepped *back* across the restart (a Raspberry Pi without a
//!   real-time clock that boots before NTP), its frames are rejected as replays, and counted,
//!   until its clock passes the old mark or the receivers restart; [`Sealer::new`] takes an
//!   explicit first counter for a sender that persists [`Sealer::next_counter`] instead.
//! * Not provided: confidentiality (payloads travel in clear) and authenticated liveliness.
//!
//! Member ids must be unique within a swarm: two senders sharing an id and a key reject
//! each other's frames as replays.

use std::collections::HashMap;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use hmac::{Hmac, KeyInit, Mac};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::key_hex::{self, HexError};

/// Length of a swarm key in bytes.
pub const KEY_BYTES: usize = 32;
/// Sender id and counter in front of the payload.
pub const HEADER_BYTES: usize = 2 + 8;
/// Truncated HMAC-SHA256 tag after the payload.
pub const TAG_BYTES: usize = 16;
/// What sealing adds to a payload.
pub const OVERHEAD: usize = HEADER_BYTES + TAG_BYTES;

/// Separates these tags from any other use of the same key.
const DOMAIN: &[u8] = b"swarmrank/seal/v1";

type HmacSha256 = Hmac<Sha256>;

/// A swarm's shared secret. `Debug` shows only a fingerprint, never the key.
#[derive(Clone, PartialEq, Eq)]
pub struct SwarmKey([u8; KEY_BYTES]);

/// Why a swarm key could not be read.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum KeyError {
    #[error("swarm key must be {} hex digits, found {found} characters", 2 * KEY_BYTES)]
    WrongLength { found: usize },
    #[error("swarm key is not hex: bad character at position {position}")]
    NotHex { position: usize },
    #[error("reading swarm key file {path}: {detail}")]
    Io { path: String, detail: String },
    #[error("swarm key file {0}")]
    Readable(String),
}

impl SwarmKey {
    pub fn from_bytes(bytes: [u8; KEY_BYTES]) -> SwarmKey {
        SwarmKey(bytes)
    }

    /// Parses 64 hex digits (either case); surrounding whitespace is ignored.
    pub fn from_hex(text: &str) -> Result<SwarmKey, KeyError> {
        key_hex::decode::<KEY_BYTES>(text)
            .map(SwarmKey)
            .map_err(|e| match e {
                HexError::WrongLength { found, .. } => KeyError::WrongLength { found },
                HexError::NotHex { position } => KeyError::NotHex { position },
            })
    }

    /// Reads a key file holding the 64 hex digits (e.g. made with `umask 077; openssl rand
    /// -hex 32 > FILE`); a file the group or others may read is refused
    /// ([`crate::transport::secret_file::check_private`]).
    pub fn from_file(path: &Path) -> Result<SwarmKey, KeyError> {
        use crate::transport::secret_file::{SecretFileError, check_private};
        match check_private(path) {
            Err(e @ SecretFileError::Readable { .. }) => {
                return Err(KeyError::Readable(e.to_string()));
            }
            Err(SecretFileError::Io { .. }) | Ok(()) => {}
        }
        let text = std::fs::read_to_string(path).map_err(|e| KeyError::Io {
            path: path.display().to_string(),
            detail: e.to_string(),
        })?;
        SwarmKey::from_hex(&text)
    }

    /// First 4 bytes of SHA-256(key) in hex: tells in a log which key a member uses
    /// without revealing it.
    pub fn fingerprint(&self) -> String {
        key_hex::encode(&Sha256::digest(self.0)[..4])
    }

    fn mac(&self) -> HmacSha256 {
        // HMAC takes keys of any length; a 32-byte key never fails.
        match <HmacSha256 as KeyInit>::new_from_slice(&self.0) {
            Ok(m) => m,
            Err(_) => unreachable!("HMAC accepts keys of every length"),
        }
    }
}

impl std::fmt::Debug for SwarmKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SwarmKey(fingerprint {})", self.fingerprint())
    }
}

/// Why a frame was rejected.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq, Eq)]
pub enum AuthError {
    #[error("frame of {0} bytes is shorter than the {OVERHEAD}-byte seal")]
    TooShort(usize),
    #[error("tag does not verify: foreign key or tampered frame")]
    BadTag,
    #[error("counter {counter} of sender {sender} is not above its high-water mark {mark}")]
    Replayed {
        sender: u16,
        counter: u64,
        mark: u64,
    },
}

/// Rejected frames by reason (reported by the transport).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct AuthCounters {
    /// The tag did not verify: sealed with another key, not sealed at all, or altered.
    pub foreign_or_tampered: u64,
    /// A verified frame whose counter was not above the sender's high-water mark.
    pub replayed: u64,
    /// Too short to hold a seal.
    pub malformed: u64,
}

impl AuthCounters {
    pub fn count(&mut self, err: &AuthError) {
        match err {
            AuthError::TooShort(_) => self.malformed += 1,
            AuthError::BadTag => self.foreign_or_tampered += 1,
            AuthError::Replayed { .. } => self.replayed += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.foreign_or_tampered + self.replayed + self.malformed
    }
}

/// Feeds the authenticated bytes (everything but the tag) into `mac`.
fn absorb(mac: &mut HmacSha256, context: &[u8], header_and_payload: &[u8]) {
    mac.update(DOMAIN);
    mac.update(&(context.len() as u64).to_le_bytes());
    mac.update(context);
    mac.update(header_and_payload);
}

/// Wall-clock nanoseconds since the Unix epoch (0 if the clock is before it).
fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

/// Seals the frames of one sender. One per process: its counter is shared by every link.
#[derive(Clone)]
pub struct Sealer {
    mac: HmacSha256,
    sender: u16,
    next: u64,
}

impl std::fmt::Debug for Sealer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sealer")
            .field("sender", &self.sender)
            .field("next", &self.next)
            .finish_non_exhaustive()
    }
}

impl Sealer {
    /// A sealer whose first frame carries `first_counter` (e.g. a persisted
    /// [`Sealer::next_counter`] of the previous run).
    pub fn new(key: &SwarmKey, sender: u16, first_counter: u64) -> Sealer {
        Sealer {
            mac: key.mac(),
            sender,
            next: first_counter,
        }
    }

    /// A sealer whose counter starts at the wall clock (ns since the Unix epoch), so that a
    /// restarted sender is not taken for a replay of its previous run.
    pub fn starting_now(key: &SwarmKey, sender: u16) -> Sealer {
        Sealer::new(key, sender, wall_clock_ns())
    }

    pub fn sender(&self) -> u16 {
        self.sender
    }

    /// The counter the next sealed frame will carry.
    pub fn next_counter(&self) -> u64 {
        self.next
    }

    /// Seals `payload` for the link named by `context`.
    pub fn seal(&mut self, context: &[u8], payload: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(OVERHEAD + payload.len());
        out.extend_from_slice(&self.sender.to_le_bytes());
        out.extend_from_slice(&self.next.to_le_bytes());
        out.extend_from_slice(payload);
        // At u64::MAX (year 2554 on the wall clock) the counter stops, and receivers reject
        // the repeats as replays rather than accept a wrapped counter.
        self.next = self.next.saturating_add(1);
        let mut mac = self.mac.clone();
        absorb(&mut mac, context, &out);
        let tag = mac.finalize().into_bytes();
        out.extend_from_slice(&tag[..TAG_BYTES]);
        out
    }
}

/// A frame that verified.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Opened<'a> {
    pub sender: u16,
    pub counter: u64,
    pub payload: &'a [u8],
}

/// Verifies frames of every sender on one link and keeps their replay marks.
#[derive(Clone)]
pub struct Opener {
    mac: HmacSha256,
    /// Per sender: the highest counter accepted so far.
    marks: HashMap<u16, u64>,
}

impl std::fmt::Debug for Opener {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Opener")
            .field("senders", &self.marks.len())
            .finish_non_exhaustive()
    }
}

impl Opener {
    pub fn new(key: &SwarmKey) -> Opener {
        Opener {
            mac: key.mac(),
            marks: HashMap::new(),
        }
    }

    /// Checks `frame` against `context` (the link it arrived on); on success returns the
    /// payload and raises the sender's mark.
    pub fn open<'a>(&mut self, context: &[u8], frame: &'a [u8]) -> Result<Opened<'a>, AuthError> {
        if frame.len() < OVERHEAD {
            return Err(AuthError::TooShort(frame.len()));
        }
        let (body, tag) = frame.split_at(frame.len() - TAG_BYTES);
        let mut mac = self.mac.clone();
        absorb(&mut mac, context, body);
        mac.verify_truncated_left(tag)
            .map_err(|_| AuthError::BadTag)?;
        let (header, payload) = body.split_at(HEADER_BYTES);
        let sender = u16::from_le_bytes([header[0], header[1]]);
        let mut counter = [0u8; 8];
        counter.copy_from_slice(&header[2..]);
        let counter = u64::from_le_bytes(counter);
        match self.marks.get(&sender) {
            Some(&mark) if counter <= mark => Err(AuthError::Replayed {
                sender,
                counter,
                mark,
            }),
            _ => {
                self.marks.insert(sender, counter);
                Ok(Opened {
                    sender,
                    counter,
                    payload,
                })
            }
        }
    }

    /// The highest counter accepted from `sender`, if any.
    pub fn mark(&self, sender: u16) -> Option<u64> {
        self.marks.get(&sender).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(b: u8) -> SwarmKey {
        SwarmKey::from_bytes([b; KEY_BYTES])
    }

    #[test]
    fn sealed_frames_open_in_order_and_carry_the_payload() {
        let mut s = Sealer::new(&key(1), 7, 100);
        let mut o = Opener::new(&key(1));
        for (i, payload) in [&b"one"[..], b"", &[0u8; 4096]].iter().enumerate() {
            let frame = s.seal(b"swarmrank/x/gbp", payload);
            assert_eq!(frame.len(), payload.len() + OVERHEAD);
            let opened = o.open(b"swarmrank/x/gbp", &frame).unwrap();
            assert_eq!(opened.payload, *payload);
            assert_eq!(opened.sender, 7);
            assert_eq!(opened.counter, 100 + i as u64);
        }
        assert_eq!(o.mark(7), Some(102));
    }

    #[test]
    fn foreign_key_tampering_and_other_links_fail_the_tag() {
        let mut s = Sealer::new(&key(1), 1, 0);
        let frame = s.seal(b"link", b"payload");
        assert_eq!(
            Opener::new(&key(2)).open(b"link", &frame),
            Err(AuthError::BadTag)
        );
        assert_eq!(
            Opener::new(&key(1)).open(b"other-link", &frame),
            Err(AuthError::BadTag)
        );
        // Any single flipped bit, in header, payload or tag, is caught.
        for i in 0..frame.len() {
            let mut bad = frame.clone();
            bad[i] ^= 0x10;
            assert_eq!(
                Opener::new(&key(1)).open(b"link", &bad),
                Err(AuthError::BadTag),
                "flip at byte {i} passed"
            );
        }
        // An unsealed frame long enough to parse is foreign too.
        assert_eq!(
            Opener::new(&key(1)).open(b"link", &[0u8; 64]),
            Err(AuthError::BadTag)
        );
    }

    #[test]
    fn short_frames_are_malformed() {
        let mut o = Opener::new(&key(1));
        for n in 0..OVERHEAD {
            assert_eq!(o.open(b"l", &vec![0; n]), Err(AuthError::TooShort(n)));
        }
    }

    #[test]
    fn replayed_and_old_counters_are_rejected_per_sender() {
        let k = key(3);
        let mut a = Sealer::new(&k, 1, 10);
        let mut b = Sealer::new(&k, 2, 0);
        let mut o = Opener::new(&k);
        let a10 = a.seal(b"l", b"a10");
        let a11 = a.seal(b"l", b"a11");
        let b0 = b.seal(b"l", b"b0");
        assert!(o.open(b"l", &a11).is_ok());
        // Older than the mark (reordered or replayed), and the same frame again.
        assert_eq!(
            o.open(b"l", &a10),
            Err(AuthError::Replayed {
                sender: 1,
                counter: 10,
                mark: 11
            })
        );
        assert!(matches!(
            o.open(b"l", &a11),
            Err(AuthError::Replayed { .. })
        ));
        // Another sender's low counter is its own business.
        assert!(o.open(b"l", &b0).is_ok());
        let mut c = AuthCounters::default();
        for e in [
            AuthError::BadTag,
            AuthError::TooShort(0),
            AuthError::Replayed {
                sender: 0,
                counter: 0,
                mark: 0,
            },
            AuthError::BadTag,
        ] {
            c.count(&e);
        }
        assert_eq!(
            c,
            AuthCounters {
                foreign_or_tampered: 2,
                replayed: 1,
                malformed: 1
            }
        );
        assert_eq!(c.total(), 4);
    }

    #[test]
    fn forged_frames_do_not_move_the_mark() {
        let k = key(4);
        let mut real = Sealer::new(&k, 5, 1);
        let mut forger = Sealer::new(&key(9), 5, u64::MAX - 1);
        let mut o = Opener::new(&k);
        assert_eq!(
            o.open(b"l", &forger.seal(b"l", b"x")),
            Err(AuthError::BadTag)
        );
        assert_eq!(o.mark(5), None);
        assert!(o.open(b"l", &real.seal(b"l", b"y")).is_ok());
    }

    #[test]
    fn a_restarted_sender_continues_above_its_old_counters() {
        let k = key(5);
        let mut o = Opener::new(&k);
        let mut first = Sealer::starting_now(&k, 3);
        for _ in 0..10 {
            assert!(o.open(b"l", &first.seal(b"l", b"before")).is_ok());
        }
        // Let the wall clock pass the 10 counters used (a real restart takes far longer).
        std::thread::sleep(std::time::Duration::from_millis(2));
        // The restarted process builds a new sealer from the wall clock: accepted, since the
        // first run could not send faster than one frame per nanosecond.
        let mut restarted = Sealer::starting_now(&k, 3);
        assert!(restarted.next_counter() > 0);
        assert!(o.open(b"l", &restarted.seal(b"l", b"after")).is_ok());
        // A restart with the clock stepped back: rejected (and counted) until it catches up.
        let mut stepped_back = Sealer::new(&k, 3, first.next_counter() - 10);
        assert!(matches!(
            o.open(b"l", &stepped_back.seal(b"l", b"late")),
            Err(AuthError::Replayed { .. })
        ));
        // A persisted counter resumes exactly where the previous run stopped.
        let mut resumed = Sealer::new(&k, 3, restarted.next_counter());
        assert!(o.open(b"l", &resumed.seal(b"l", b"resumed")).is_ok());
    }

    #[test]
    fn keys_parse_from_hex_and_files_and_never_print() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF";
        let k = SwarmKey::from_hex(&format!("  {hex}\n")).unwrap();
        assert_eq!(k.0[1], 0x11);
        assert_eq!(k.0[31], 0xff);
        let shown = format!("{k:?}");
        assert!(!shown.to_lowercase().contains("00112233"), "{shown}");
        assert!(shown.contains(&k.fingerprint()));
        assert_eq!(
            SwarmKey::from_hex("abc"),
            Err(KeyError::WrongLength { found: 3 })
        );
        let mut bad = hex.to_string();
        bad.replace_range(5..6, "g");
        assert_eq!(
            SwarmKey::from_hex(&bad),
            Err(KeyError::NotHex { position: 5 })
        );
        assert!(matches!(
            SwarmKey::from_hex(&"é".repeat(32)),
            Err(KeyError::WrongLength { .. })
        ));
        let path = std::env::temp_dir().join(format!("swarmrank-key-{}", std::process::id()));
        std::fs::write(&path, format!("{hex}\n")).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert!(matches!(
            SwarmKey::from_file(&path),
            Err(KeyError::Readable(why)) if why.contains("chmod 600")
        ));
        crate::transport::secret_file::write_private(&path, format!("{hex}\n").as_bytes()).unwrap();
        assert_eq!(SwarmKey::from_file(&path).unwrap(), k);
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(
            SwarmKey::from_file(&path),
            Err(KeyError::Io { .. })
        ));
        assert_ne!(key(1).fingerprint(), key(2).fingerprint());
    }
}
