//! Provenance of relayed data: each robot signs what it originates with its own Ed25519 key,
//! and every receiver checks each claim against its author's public key, so a member holding
//! the swarm's certificates and shared key still cannot speak for another robot.
//!
//! On the agents' `gbp` link between rovers (on by default, see
//! [`crate::transport::zenoh::signing`]; simulation never builds a [`Provenance`], so its
//! bytes are unchanged) a frame is
//!
//! ```text
//! postcard(SignedFrame { envelope, signature, claims: [sig; n] })
//! signature = Ed25519(sender's key, MESSAGE_DOMAIN || envelope)
//! claims[i]  = Ed25519(author_i's key, claim_i)   (see [`claims`]: entries, factors, beliefs,
//!                                                  model records, presence)
//! ```
//!
//! * **Sign once at the origin.** A robot signs its own claims when it first sends them;
//!   Ed25519 is deterministic, and signatures are cached by the claim's bytes, so a claim
//!   re-sent by anti-entropy costs a look-up.
//! * **Verify once per receiver.** A claim whose exact bytes and signature were verified
//!   before is accepted from the cache; a new one is verified and cached. The cache doubles as
//!   the relay's store: a robot passes on the author's signature it verified, and withholds
//!   (does not send) a relayed claim it holds no signature for.
//! * **Refused and counted.** A frame that does not parse, a sender that is not in the
//!   public keys or whose message signature fails is dropped whole; a claim whose author is
//!   unknown, whose signature is missing or does not verify is taken out of the message and
//!   the rest delivered (a relayed heartbeat too: faked presence is dropped). A sender's own
//!   presence claim that fails is counted, and only not cached, so it is never relayed. Each is counted per sender and [`Reason`] (here and in the
//!   process's [`RefusalLog`]: the trial's `refusals.csv`, the bridge's summary).
//!
//! [`RefusalLog`]: crate::transport::zenoh::refusals::RefusalLog

pub mod claims;
mod keys;

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};
use swarmrank_agent::wire::{Envelope, decode, encode};

pub use keys::{
    KeyFileError, PUBLIC_KEYS_FILE, PublicKeys, SIGNATURE_BYTES, Signature, SigningKey,
    member_sign_file, verify, write_member_key, write_public_keys,
};

use self::claims::{Found, OWN_PRESENCE, claims, remove};
use crate::frames::Bytes;
use crate::transport::zenoh::refusals::{Refusal, RefusalLog};

/// Separates message signatures from claim signatures.
const MESSAGE_DOMAIN: &[u8] = b"swarmrank/message/v1";

/// Signatures cached per generation; two generations are kept (see [`SigCache`]).
const CACHE_GENERATION: usize = 1 << 15;

/// What travels on the link.
#[derive(Serialize, Deserialize)]
struct SignedFrame<'a> {
    #[serde(borrow)]
    envelope: Bytes<'a>,
    #[serde(borrow)]
    signature: Bytes<'a>,
    #[serde(borrow)]
    claims: Vec<Bytes<'a>>,
}

/// Why a message or a claim was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reason {
    /// Not a signed frame at all (the whole frame is dropped).
    Malformed,
    /// The sender is not in the public keys (the whole message is dropped).
    UnknownSender,
    /// The sender's signature over the message does not verify: altered on the way, or
    /// sent by another member under this one's id (the whole message is dropped).
    BadMessageSignature,
    /// A claim whose author is not in the public keys.
    UnknownAuthor,
    /// A claim without its author's signature.
    MissingSignature,
    /// A claim whose author's signature does not verify: forged or altered.
    BadSignature,
}

impl Reason {
    pub fn as_str(self) -> &'static str {
        match self {
            Reason::Malformed => "malformed",
            Reason::UnknownSender => "unknown-sender",
            Reason::BadMessageSignature => "bad-message-signature",
            Reason::UnknownAuthor => "unknown-author",
            Reason::MissingSignature => "missing-signature",
            Reason::BadSignature => "bad-signature",
        }
    }
}

/// Signatures by the exact bytes they sign, in two generations: when the current one is
/// full it becomes the previous (the older one is dropped) and a hit in the previous moves
/// back, so memory stays bounded and the claims in use stay cached.
#[derive(Debug, Default)]
struct SigCache {
    current: HashMap<Vec<u8>, Signature>,
    previous: HashMap<Vec<u8>, Signature>,
}

impl SigCache {
    fn get(&mut self, bytes: &[u8]) -> Option<Signature> {
        if let Some(s) = self.current.get(bytes) {
            return Some(*s);
        }
        let (k, s) = self.previous.remove_entry(bytes)?;
        self.insert(k, s);
        Some(s)
    }

    fn insert(&mut self, bytes: Vec<u8>, sig: Signature) {
        if self.current.len() >= CACHE_GENERATION {
            self.previous = std::mem::take(&mut self.current);
        }
        self.current.insert(bytes, sig);
    }
}

/// One robot's signer and checker on the peers' link.
pub struct Provenance {
    me: u16,
    run_id: u64,
    key: SigningKey,
    keys: PublicKeys,
    cache: SigCache,
    counts: BTreeMap<(u16, Reason), u64>,
    withheld: u64,
    verified: u64,
}

impl std::fmt::Debug for Provenance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Provenance")
            .field("me", &self.me)
            .field("key", &self.key)
            .finish_non_exhaustive()
    }
}

/// `member-<id>`, as the refusal files name peers.
fn peer_name(member: u16) -> String {
    crate::transport::zenoh::tls::common_name(member)
}

impl Provenance {
    pub fn new(me: u16, run_id: u64, key: SigningKey, keys: PublicKeys) -> Provenance {
        Provenance {
            me,
            run_id,
            key,
            keys,
            cache: SigCache::default(),
            counts: BTreeMap::new(),
            withheld: 0,
            verified: 0,
        }
    }

    /// Refusals so far, by (sender, reason); a malformed frame's sender is unknown and
    /// counted under `u16::MAX`.
    pub fn counts(&self) -> &BTreeMap<(u16, Reason), u64> {
        &self.counts
    }

    /// Relayed claims not sent for want of their author's signature.
    pub fn withheld(&self) -> u64 {
        self.withheld
    }

    /// Signatures actually verified (not answered from the cache).
    pub fn verified(&self) -> u64 {
        self.verified
    }

    fn refuse(&mut self, sender: Option<u16>, reason: Reason) {
        *self
            .counts
            .entry((sender.unwrap_or(u16::MAX), reason))
            .or_insert(0) += 1;
        let peer = sender.map_or_else(|| "unknown".to_string(), peer_name);
        RefusalLog::global().record(Refusal::Provenance(reason), &peer);
    }

    /// The frame to send for `env` (encoded as `bytes`): own claims signed, relayed ones with
    /// the author's cached signature (withheld without one), the whole message signed.
    pub fn seal(&mut self, env: &Envelope, bytes: &[u8]) -> Vec<u8> {
        let found = claims(env);
        let mut sigs = Vec::with_capacity(found.len());
        let mut missing = Vec::new();
        for claim in found {
            match self.cache.get(&claim.bytes) {
                Some(s) => sigs.push(s),
                None if claim.author == self.me => {
                    let s = self.key.sign(&claim.bytes);
                    self.cache.insert(claim.bytes, s);
                    sigs.push(s);
                }
                None => missing.push(claim.index),
            }
        }
        let reencoded;
        let body = if missing.is_empty() {
            bytes
        } else {
            self.withheld += missing.len() as u64;
            let mut trimmed = env.clone();
            remove(&mut trimmed, &missing);
            // Fewer items than an encodable message always encode.
            reencoded = encode(&trimmed).unwrap_or_default();
            reencoded.as_slice()
        };
        let signature = self.key.sign(&message_bytes(body));
        let frame = SignedFrame {
            envelope: Bytes(body),
            signature: Bytes(&signature),
            claims: sigs.iter().map(|s| Bytes(&s[..])).collect(),
        };
        postcard::to_allocvec(&frame).unwrap_or_default()
    }

    /// The envelope bytes to deliver from `frame`: `None` when the whole frame is refused,
    /// else the envelope without the claims that failed (see the module docs).
    pub fn open<'a>(&mut self, frame: &'a [u8]) -> Option<Cow<'a, [u8]>> {
        let Ok(f) = postcard::from_bytes::<SignedFrame<'a>>(frame) else {
            self.refuse(None, Reason::Malformed);
            return None;
        };
        let Ok(env) = decode(f.envelope.0, self.run_id) else {
            // The agent counts what does not decode as a message, as it does without keys.
            return Some(Cow::Borrowed(f.envelope.0));
        };
        let sender = env.header.sender;
        let Some(public) = self.keys.get(sender).copied() else {
            self.refuse(Some(sender), Reason::UnknownSender);
            return None;
        };
        self.verified += 1;
        if !verify(&public, &message_bytes(f.envelope.0), f.signature.0) {
            self.refuse(Some(sender), Reason::BadMessageSignature);
            return None;
        }
        let mut drop = Vec::new();
        for (i, found) in claims(&env).into_iter().enumerate() {
            let outcome = self.check_claim(&found, f.claims.get(i).map(|b| b.0));
            if let Err(reason) = outcome {
                self.refuse(Some(sender), reason);
                if found.index != OWN_PRESENCE {
                    drop.push(found.index);
                }
            }
        }
        if drop.is_empty() {
            return Some(Cow::Borrowed(f.envelope.0));
        }
        let mut env = env;
        remove(&mut env, &drop);
        encode(&env).ok().map(Cow::Owned)
    }

    fn check_claim(&mut self, found: &Found, sig: Option<&[u8]>) -> Result<(), Reason> {
        let public = *self.keys.get(found.author).ok_or(Reason::UnknownAuthor)?;
        let sig = sig.ok_or(Reason::MissingSignature)?;
        if self.cache.get(&found.bytes).is_some_and(|s| s[..] == *sig) {
            return Ok(());
        }
        self.verified += 1;
        if !verify(&public, &found.bytes, sig) {
            return Err(Reason::BadSignature);
        }
        let mut s = [0u8; SIGNATURE_BYTES];
        s.copy_from_slice(sig);
        self.cache.insert(found.bytes.clone(), s);
        Ok(())
    }
}

impl crate::agent_process::PeerSeal for Provenance {
    fn seal(&mut self, env: &Envelope, bytes: &[u8]) -> Vec<u8> {
        Provenance::seal(self, env, bytes)
    }

    fn open<'a>(&mut self, frame: &'a [u8]) -> Option<Cow<'a, [u8]>> {
        Provenance::open(self, frame)
    }
}

fn message_bytes(envelope: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(MESSAGE_DOMAIN.len() + envelope.len());
    out.extend_from_slice(MESSAGE_DOMAIN);
    out.extend_from_slice(envelope);
    out
}

/// The largest frame [`Provenance::seal`] makes from a message within the agent's bound:
/// the message, its signature, one signature per item at most (a GBP message's 162) and the
/// sender's presence.
pub const MAX_SIGNED_FRAME: usize = swarmrank_agent::wire::MAX_MESSAGE_BYTES
    + 8
    + (SIGNATURE_BYTES + 1) * (2 + swarmrank_agent::wire::GBP_ITEMS_PER_MESSAGE);

#[cfg(test)]
mod tests;
