//! Every refusal between rovers, counted per peer and reason: TLS handshakes that failed,
//! messages the access control denied, frames that failed the swarm key.
//!
//! zenoh 1.10 reports none of the first two through its API (no callback, and its drop
//! statistics need its `stats` feature), only in its logs; so [`RefusalLayer`], a
//! `tracing` layer, reads the few zenoh events that carry them and turns each into one
//! count. Swarm-key rejects are recorded by the transport itself ([`super::inbox`]). All
//! land in one process-wide [`RefusalLog`] (zenoh's logging is process-wide too).
//!
//! What each count knows about the peer, honestly:
//!
//! * **TLS, dialling** ([`Refusal::TlsOutgoing`]): zenoh's "Unable to connect to configured
//!   peer `<endpoint>`! `<error>`" (debug): the endpoint dialled and rustls' reason — the
//!   server's certificate refused here, or this rover's refused there (a TLS alert). Plain
//!   connection errors (a peer that is not up) are not refusals and are not counted.
//! * **TLS, listening** ([`Refusal::TlsIncoming`]): zenoh's accept-loop warning carries
//!   rustls' reason but not the connecting address (zenoh drops it), so the peer is
//!   [`UNKNOWN_PEER`]; the dialling side counts the same handshake with the address.
//! * **Access control** ([`Refusal::AccessDenied`]): zenoh's trace events "`<zid>` … is
//!   unauthorized to `<message>` on `<key>`": the peer's zenoh id, the message and the key.
//!   zenoh also evaluates rules ahead of time when it caches a key's permissions; those
//!   evaluations follow a "caching permissions" event on the same thread and are not
//!   denials of a message, so they are skipped.
//! * **Swarm key** ([`Refusal::SwarmKey`]): the member id the frame's key expression
//!   claims (`member-<m>`): who it pretends to be, which is all a frame that fails its
//!   check can say.
//! * **Provenance** ([`Refusal::Provenance`]): the member that sent a message whose own
//!   signature, or a relayed claim's author signature, failed ([`crate::provenance`]).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::{Mutex, OnceLock};

use serde::Serialize;
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, Layer};

use crate::transport::auth::AuthError;

/// The peer of a TLS refusal seen by a listener (zenoh does not report the address).
pub const UNKNOWN_PEER: &str = "unknown (listener side)";

/// Why a TLS handshake failed, from rustls' error or the peer's alert.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum TlsReason {
    /// Not signed by the swarm CA (`UnknownIssuer`, alert `UnknownCA`).
    UnknownIssuer,
    Expired,
    NotValidYet,
    /// The peer presented no certificate (`CertificateRequired`, `NoCertificatesPresented`).
    NoCertificate,
    /// The server's certificate does not name the host dialled (`NotValidForName`).
    NameMismatch,
    BadSignature,
    /// Any other certificate or handshake error (zenoh's log line has the text).
    Other,
}

/// A zenoh message kind the access control denied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum AclMessage {
    Put,
    LivelinessToken,
    Declaration,
    Query,
    Other,
}

/// Which way a denied message was going.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Flow {
    Ingress,
    Egress,
}

/// Why a swarm-key check failed (as [`AuthError`], without its numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum KeyReason {
    ForeignOrTampered,
    Replayed,
    Malformed,
}

impl From<&AuthError> for KeyReason {
    fn from(e: &AuthError) -> KeyReason {
        match e {
            AuthError::TooShort(_) => KeyReason::Malformed,
            AuthError::BadTag => KeyReason::ForeignOrTampered,
            AuthError::Replayed { .. } => KeyReason::Replayed,
        }
    }
}

/// One kind of refusal (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Refusal {
    TlsIncoming(TlsReason),
    TlsOutgoing(TlsReason),
    AccessDenied(AclMessage, Flow),
    SwarmKey(KeyReason),
    /// A relayed claim or a message whose signature by its own author failed
    /// ([`crate::provenance`]); the peer is the member that sent it.
    Provenance(crate::provenance::Reason),
}

impl Refusal {
    /// `(kind, reason)` as the files and summaries spell them.
    pub fn names(self) -> (&'static str, String) {
        match self {
            Refusal::TlsIncoming(r) => ("tls-incoming", r.as_str().into()),
            Refusal::TlsOutgoing(r) => ("tls-outgoing", r.as_str().into()),
            Refusal::AccessDenied(m, f) => {
                ("access-denied", format!("{}-{}", m.as_str(), f.as_str()))
            }
            Refusal::SwarmKey(r) => ("swarm-key", r.as_str().into()),
            Refusal::Provenance(r) => ("provenance", r.as_str().into()),
        }
    }
}

impl TlsReason {
    pub fn as_str(self) -> &'static str {
        match self {
            TlsReason::UnknownIssuer => "unknown-issuer",
            TlsReason::Expired => "expired",
            TlsReason::NotValidYet => "not-valid-yet",
            TlsReason::NoCertificate => "no-certificate",
            TlsReason::NameMismatch => "name-mismatch",
            TlsReason::BadSignature => "bad-signature",
            TlsReason::Other => "other",
        }
    }
}

impl AclMessage {
    pub fn as_str(self) -> &'static str {
        match self {
            AclMessage::Put => "put",
            AclMessage::LivelinessToken => "liveliness-token",
            AclMessage::Declaration => "declaration",
            AclMessage::Query => "query",
            AclMessage::Other => "other",
        }
    }
}

impl Flow {
    pub fn as_str(self) -> &'static str {
        match self {
            Flow::Ingress => "ingress",
            Flow::Egress => "egress",
        }
    }
}

impl KeyReason {
    pub fn as_str(self) -> &'static str {
        match self {
            KeyReason::ForeignOrTampered => "foreign-or-tampered",
            KeyReason::Replayed => "replayed",
            KeyReason::Malformed => "malformed",
        }
    }
}

/// One row of [`RefusalLog::snapshot`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RefusalCount {
    pub kind: &'static str,
    pub peer: String,
    pub reason: String,
    pub count: u64,
}

/// Counts per (refusal, peer); see the module docs.
#[derive(Debug, Default)]
pub struct RefusalLog {
    counts: Mutex<BTreeMap<(Refusal, String), u64>>,
}

impl RefusalLog {
    /// The process's log.
    pub fn global() -> &'static RefusalLog {
        static LOG: OnceLock<RefusalLog> = OnceLock::new();
        LOG.get_or_init(RefusalLog::default)
    }

    /// Counts one; the first, the 10th, the 100th… of a (refusal, peer) are also logged at
    /// warn level, so an operator sees them without a flood.
    pub fn record(&self, refusal: Refusal, peer: &str) {
        let n = {
            let mut counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
            let n = counts.entry((refusal, peer.to_string())).or_insert(0);
            *n += 1;
            *n
        };
        if n == 1 || is_power_of_ten(n) {
            let (kind, reason) = refusal.names();
            tracing::warn!(target: "swarmrank::refusals", "refused: {kind} {reason} from {peer} ({n} so far)");
        }
    }

    /// The count of `refusal` from `peer` so far.
    pub fn count(&self, refusal: Refusal, peer: &str) -> u64 {
        let counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        counts
            .get(&(refusal, peer.to_string()))
            .copied()
            .unwrap_or(0)
    }

    /// Every count of `refusal`, any peer.
    pub fn total(&self, refusal: Refusal) -> u64 {
        let counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        counts
            .iter()
            .filter(|((r, _), _)| *r == refusal)
            .map(|(_, n)| n)
            .sum()
    }

    /// Every count, in a fixed order (refusal, then peer).
    pub fn snapshot(&self) -> Vec<RefusalCount> {
        let counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        counts
            .iter()
            .map(|((r, peer), &count)| {
                let (kind, reason) = r.names();
                RefusalCount {
                    kind,
                    peer: peer.clone(),
                    reason,
                    count,
                }
            })
            .collect()
    }
}

fn is_power_of_ten(mut n: u64) -> bool {
    while n >= 10 && n.is_multiple_of(10) {
        n /= 10;
    }
    n == 1
}

/// `refusals.csv`: `kind,peer,reason,count`, one row per count (peers quoted when needed).
pub fn to_csv(rows: &[RefusalCount]) -> String {
    let mut out = String::from("kind,peer,reason,count\n");
    for r in rows {
        let peer = if r.peer.contains([',', '"', '\n']) {
            format!("\"{}\"", r.peer.replace('"', "\"\""))
        } else {
            r.peer.clone()
        };
        let _ = writeln!(out, "{},{peer},{},{}", r.kind, r.reason, r.count);
    }
    out
}

/// rustls' reason in an error text, or `None` when the text is no TLS refusal.
pub fn tls_reason(text: &str) -> Option<TlsReason> {
    let has = |s: &str| text.contains(s);
    // rustls' texts (Display of its errors, Debug of its alerts); the own-side error comes
    // first, the peer's alert after.
    let reason = if has("UnknownIssuer") || has("UnknownCA") {
        TlsReason::UnknownIssuer
    } else if has("not valid for name") || has("NotValidForName") {
        TlsReason::NameMismatch
    } else if has("not valid yet") || has("NotValidYet") {
        TlsReason::NotValidYet
    } else if has("certificate expired") || has("Expired") {
        TlsReason::Expired
    } else if has("CertificateRequired") || has("peer sent no certificates") {
        TlsReason::NoCertificate
    } else if has("BadSignature") || has("DecryptError") || has("cannot decrypt") {
        TlsReason::BadSignature
    } else if has("invalid peer certificate") || has("fatal alert") || has("TLS handshake") {
        TlsReason::Other
    } else {
        return None;
    };
    Some(reason)
}

const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";
const TLS_TARGET: &str = "zenoh_link_tls";
const ORCHESTRATOR_TARGET: &str = "zenoh::net::runtime::orchestrator";

/// The `tracing` layer that feeds [`RefusalLog::global`] from zenoh's events. Add it with
/// its own filter ([`RefusalLayer::wants`]) so zenoh's trace events reach nothing else.
#[derive(Debug, Default)]
pub struct RefusalLayer;

impl RefusalLayer {
    /// Whether an event of `target` at `level` may carry a refusal.
    pub fn wants(target: &str, level: &Level) -> bool {
        target.starts_with(ACL_TARGET)
            || (target.starts_with(TLS_TARGET) && *level <= Level::DEBUG)
            || (target.starts_with(ORCHESTRATOR_TARGET) && *level <= Level::DEBUG)
    }
}

thread_local! {
    /// The key whose permissions zenoh is caching on this thread (see the module docs).
    static CACHING: RefCell<Option<String>> = const { RefCell::new(None) };
}

#[derive(Default)]
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0.push_str(value);
        }
    }
}

impl<S: Subscriber> Layer<S> for RefusalLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let target = event.metadata().target();
        let mut m = Message::default();
        event.record(&mut m);
        if let Some((refusal, peer)) = classify(target, &m.0) {
            RefusalLog::global().record(refusal, &peer);
        }
    }
}

/// The refusal an event of `target` with `message` reports, if any (see the module docs).
fn classify(target: &str, message: &str) -> Option<(Refusal, String)> {
    if target.starts_with(ACL_TARGET) {
        return acl_denial(message);
    }
    if target.starts_with(TLS_TARGET) && message.contains("Hint: increase the system open file") {
        let reason = tls_reason(message).unwrap_or(TlsReason::Other);
        return Some((Refusal::TlsIncoming(reason), UNKNOWN_PEER.to_string()));
    }
    if target.starts_with(ORCHESTRATOR_TARGET) {
        let rest = message
            .strip_prefix("Unable to connect to configured peer ")
            .or_else(|| message.strip_prefix("Unable to connect to "))?;
        let (endpoint, error) = rest.split_once("! ")?;
        let reason = tls_reason(error)?;
        return Some((Refusal::TlsOutgoing(reason), endpoint.to_string()));
    }
    None
}

fn acl_denial(message: &str) -> Option<(Refusal, String)> {
    if let Some(rest) = message.strip_prefix("ACL (") {
        // "ACL (ingress): caching permissions for `key` ..."
        let key = rest.split('`').nth(1).map(str::to_string);
        CACHING.with(|c| *c.borrow_mut() = key);
        return None;
    }
    let cached = message.starts_with("Using cached result: ");
    let body = message
        .strip_prefix("Using cached result: ")
        .unwrap_or(message);
    let (who, denied) = match body.split_once(" is unauthorized to ") {
        Some(split) => (split.0, true),
        None => match body.split_once(" is authorized to ") {
            Some(split) => (split.0, false),
            None => {
                CACHING.with(|c| *c.borrow_mut() = None);
                return None;
            }
        },
    };
    let (what, key) = if denied {
        body.split_once(" is unauthorized to ")?
            .1
            .rsplit_once(" on ")?
    } else {
        body.split_once(" is authorized to ")?
            .1
            .rsplit_once(" on ")?
    };
    if !cached {
        let in_cache = CACHING.with(|c| c.borrow().as_deref() == Some(key.trim_matches('"')));
        if in_cache {
            return None;
        }
    } else {
        CACHING.with(|c| *c.borrow_mut() = None);
    }
    if !denied {
        return None;
    }
    let zid = who.split(" on ").next().unwrap_or(who).trim();
    let flow = if what.contains("(egress)") {
        Flow::Egress
    } else {
        Flow::Ingress
    };
    let kind = what.split(" (").next().unwrap_or(what);
    let message = match kind {
        "Put" => AclMessage::Put,
        "Liveliness Token" => AclMessage::LivelinessToken,
        "Query" | "Liveliness Query" | "Reply" => AclMessage::Query,
        k if k.starts_with("Declare") || k.starts_with("Undeclare") => AclMessage::Declaration,
        _ => AclMessage::Other,
    };
    Some((Refusal::AccessDenied(message, flow), format!("zid {zid}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tls_reasons_from_rustls_texts() {
        let cases = [
            (
                "invalid peer certificate: UnknownIssuer",
                Some(TlsReason::UnknownIssuer),
            ),
            (
                "received fatal alert: UnknownCA",
                Some(TlsReason::UnknownIssuer),
            ),
            (
                "invalid peer certificate: certificate expired: verification time 5 (UNIX), \
                 but certificate is not valid after 4 (1 seconds ago)",
                Some(TlsReason::Expired),
            ),
            (
                "received fatal alert: CertificateExpired",
                Some(TlsReason::Expired),
            ),
            (
                "received fatal alert: CertificateRequired",
                Some(TlsReason::NoCertificate),
            ),
            ("peer sent no certificates", Some(TlsReason::NoCertificate)),
            (
                "invalid peer certificate: certificate not valid for name \"10.0.0.9\"; \
                 certificate is only valid for member-1 or 127.0.0.1",
                Some(TlsReason::NameMismatch),
            ),
            ("Connection refused (os error 111)", None),
        ];
        for (text, want) in cases {
            assert_eq!(tls_reason(text), want, "{text}");
        }
    }

    #[test]
    fn zenoh_events_become_counts_and_cache_evaluations_do_not() {
        let dial = classify(
            "zenoh::net::runtime::orchestrator",
            "Unable to connect to configured peer tls/10.0.0.2:7447! Can not create a new TLS \
             link bound to 10.0.0.2: invalid peer certificate: UnknownIssuer. Retry in 1s.",
        );
        assert_eq!(
            dial,
            Some((
                Refusal::TlsOutgoing(TlsReason::UnknownIssuer),
                "tls/10.0.0.2:7447".into()
            ))
        );
        assert_eq!(
            classify(
                "zenoh::net::runtime::orchestrator",
                "Unable to connect to configured peer tcp/10.0.0.2:7447! Connection refused"
            ),
            None
        );
        let listen = classify(
            "zenoh_link_tls::unicast",
            "invalid peer certificate: Expired. Hint: increase the system open file limit.",
        );
        assert_eq!(
            listen,
            Some((
                Refusal::TlsIncoming(TlsReason::Expired),
                UNKNOWN_PEER.into()
            ))
        );
        let acl = "zenoh::net::routing::interceptor::access_control";
        let deny = "abc on member-1 is unauthorized to Put (ingress) on s/bus/2";
        assert_eq!(
            classify(acl, deny),
            Some((
                Refusal::AccessDenied(AclMessage::Put, Flow::Ingress),
                "zid abc".into()
            ))
        );
        // Evaluations while caching a key's permissions are skipped, until another event.
        assert_eq!(
            classify(acl, "ACL (ingress): caching permissions for `s/bus/2` ..."),
            None
        );
        assert_eq!(classify(acl, deny), None);
        assert_eq!(
            classify(
                acl,
                "Using cached result: abc is unauthorized to Liveliness Token (ingress) on s/alive/2"
            ),
            Some((
                Refusal::AccessDenied(AclMessage::LivelinessToken, Flow::Ingress),
                "zid abc".into()
            ))
        );
        assert!(classify(acl, deny).is_some());
    }

    #[test]
    fn counts_rows_and_csv() {
        let log = RefusalLog::default();
        let r = Refusal::SwarmKey(KeyReason::Replayed);
        log.record(r, "member-2");
        log.record(r, "member-2");
        log.record(Refusal::TlsOutgoing(TlsReason::Expired), "tls/1.2.3.4:1");
        assert_eq!((log.count(r, "member-2"), log.total(r)), (2, 2));
        assert_eq!(
            to_csv(&log.snapshot()),
            "kind,peer,reason,count\ntls-outgoing,tls/1.2.3.4:1,expired,1\n\
             swarm-key,member-2,replayed,2\n"
        );
        assert!(is_power_of_ten(100) && !is_power_of_ten(20) && is_power_of_ten(1));
    }
}
