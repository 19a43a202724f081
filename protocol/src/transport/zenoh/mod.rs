//! The zenoh 1.x transport: agents on separate machines (rovers) in one swarm.
//!
//! * **Sessions.** One zenoh session per process, in peer mode, with the explicit `listen` /
//!   `connect` endpoints of [`ZenohConfig`]; no config file is read and multicast scouting is
//!   off unless asked for.
//! * **Links.** Link `name` is the key expression `<key_prefix>/<name>`; [`ZenohEndpoint::add_link`]
//!   declares its publisher and/or subscriber. Each member publishes on a key of its own,
//!   `<key_prefix>/<name>/<member>`, and receivers subscribe to `<key_prefix>/<name>/*`, so
//!   the access control can hold a member to its own keys (the frames are unchanged: the
//!   seal's context is still `<key_prefix>/<name>`). Publications are reliable and, under
//!   congestion, dropped rather than blocking the agent's loop (zenoh's default): like the
//!   iceoryx2 backend's lossy services, a slow peer never stalls a sender. The send queue
//!   holds [`TX_QUEUE_BATCHES`] batches, not zenoh's 2, so a send thread briefly
//!   off the CPU does not count as congestion.
//! * **No loop-back.** Subscribers accept only remote publications
//!   ([`Locality::Remote`]), so a process never receives its own frames (the in-memory and
//!   iceoryx2 backends do deliver them to a `Both` endpoint; the agent ignores its own
//!   messages either way).
//! * **Wake-ups.** zenoh has no separate notification channel, so the `wake` argument of
//!   [`Transport::send`] travels as a flag in the frame, and [`Transport::wake`] sends an
//!   empty wake-only frame; see [`inbox`] for the format.
//! * **Liveliness.** [`ZenohEndpoint::start`] declares the token `<prefix>/alive/<member>`
//!   *after* every link is declared, so a peer that sees the token also knows this
//!   endpoint's subscribers. The tokens of other members give [`ZenohTransport::peers_alive`]
//!   and [`ZenohTransport::peer_events`]; a member whose process dies or drops off the
//!   network is reported `Left` within its session lease. Tokens are not authenticated.
//! * **Swarm key.** With [`ZenohConfig::swarm_key`] every frame is sealed by this process's
//!   [`Sealer`] with the link's key expression as context, and every link's subscriber keeps
//!   an [`Opener`]; rejected frames are counted ([`ZenohTransport::counters`]) and never
//!   reach `receive`.
//! * **TLS.** With [`ZenohConfig::tls`] the links are zenoh's TLS (`tls/host:port`) with
//!   mutual authentication by a certificate per member from the swarm's CA ([`tls`],
//!   [`certs`]) and access control by the certificates' common names ([`acl`]): payloads
//!   are encrypted on every hop, only holders of a swarm certificate connect, and a member
//!   may publish only on its own keys.
//! * **TLS and the swarm key together.** The swarm key stays, optional and independent:
//!   TLS secures each *link*, so a zenoh router or a peer that forwards (a deployment with
//!   a router on the lab network, or zenoh's linkstate peer routing) sees the frames in
//!   clear and could alter, drop-and-forge or replay them; the seal is end to end, from the
//!   sending agent to each receiving one, and carries the replay marks, which TLS's
//!   per-connection protection does not give across a reconnection. Its cost is 26 bytes a
//!   frame and one HMAC. Without routers, TLS alone is enough, and the key can be left out.
//! * **Clocks.** [`Received::sent_at_ns`] is 0: hosts do not share a monotonic clock, so a
//!   sender's timestamp would not give a latency at the receiver.

pub mod acl;
pub mod certs;
mod config;
pub mod inbox;
pub mod refusals;
pub mod signing;
pub mod tls;
pub mod verify;

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use ::zenoh::Wait;
use ::zenoh::liveliness::LivelinessToken;
use ::zenoh::pubsub::{Publisher, Subscriber};
use ::zenoh::sample::{Locality, Sample, SampleKind};
use ::zenoh::{Session, key_expr::KeyExpr};

pub use config::{Security, SettingsError, TX_QUEUE_BATCHES, ZenohConfig, ZenohSettings};
pub use inbox::{PeerEvent, ZenohCounters};
pub use signing::{SigningFiles, SigningMode, SigningSettings};
pub use tls::{TlsError, TlsSettings, ZenohTls};

use self::inbox::{FLAG_WAKE, FLAG_WAKE_ONLY, Frame, Inbox};
use super::auth::{AuthCounters, Opener, Sealer};
use super::memory::LinkRole;
use super::{LinkId, Received, Transport, Wake};

#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    #[error("zenoh: {what}: {detail}")]
    Zenoh { what: String, detail: String },
    #[error("zenoh config `{key}`: {detail}")]
    Config { key: String, detail: String },
    #[error("zenoh endpoint `{endpoint}`: {detail}")]
    Endpoint { endpoint: String, detail: String },
    #[error("`{key}` is not a valid zenoh key expression: {detail}")]
    KeyExpr { key: String, detail: String },
    #[error("no link {0}")]
    NoLink(usize),
    #[error("link `{0}` is receive-only on this endpoint")]
    ReceiveOnly(String),
    #[error("frame of {len} bytes exceeds the {max}-byte bound")]
    TooLarge { len: usize, max: usize },
}

fn zerr(what: impl FnOnce() -> String) -> impl FnOnce(::zenoh::Error) -> ZenohError {
    move |e| ZenohError::Zenoh {
        what: what(),
        detail: e.to_string(),
    }
}

struct ZLink {
    name: String,
    key: String,
    publisher: Option<Publisher<'static>>,
    _subscriber: Option<Subscriber<()>>,
}

/// A zenoh session whose links are being declared; [`ZenohEndpoint::start`] makes it a
/// [`ZenohTransport`] and announces it to the swarm.
pub struct ZenohEndpoint {
    // Declared before `session`: ports go before the session closes.
    links: Vec<ZLink>,
    _alive_subscriber: Subscriber<()>,
    session: Session,
    cfg: ZenohConfig,
    inbox: Arc<Inbox>,
    sealer: Option<Sealer>,
}

impl std::fmt::Debug for ZenohEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohEndpoint")
            .field("member", &self.cfg.member)
            .field("zid", &self.session.zid().to_string())
            .field(
                "links",
                &self.links.iter().map(|l| &l.name).collect::<Vec<_>>(),
            )
            .finish_non_exhaustive()
    }
}

impl ZenohEndpoint {
    /// Opens the session (returns without waiting for peers that are not up yet) and
    /// subscribes to the swarm's liveliness tokens.
    pub fn open(cfg: ZenohConfig) -> Result<ZenohEndpoint, ZenohError> {
        validate_key(&cfg.alive_pattern())?;
        let session = ::zenoh::open(cfg.to_zenoh()?)
            .wait()
            .map_err(zerr(|| "opening the session".into()))?;
        let inbox = Arc::new(Inbox::new(cfg.queue_frames, cfg.max_frame));
        let own = cfg.member;
        let alive_inbox = Arc::clone(&inbox);
        let alive_subscriber = session
            .liveliness()
            .declare_subscriber(cfg.alive_pattern())
            .history(true)
            .callback(move |s: Sample| {
                alive_inbox.on_liveliness(own, s.key_expr().as_str(), s.kind() == SampleKind::Put)
            })
            .wait()
            .map_err(zerr(|| "subscribing to liveliness".into()))?;
        let sealer = cfg
            .swarm_key
            .as_ref()
            .map(|k| Sealer::starting_now(k, cfg.member));
        Ok(ZenohEndpoint {
            links: Vec::new(),
            _alive_subscriber: alive_subscriber,
            session,
            cfg,
            inbox,
            sealer,
        })
    }

    /// Declares link `name` (key `<prefix>/<name>`): a publisher on this member's
    /// `<prefix>/<name>/<member>` if `role` sends, a subscriber on `<prefix>/<name>/*` if it
    /// receives.
    pub fn add_link(&mut self, name: &str, role: LinkRole) -> Result<LinkId, ZenohError> {
        let key = self.cfg.link_key(name);
        let own = self.cfg.publish_key(name);
        let every = self.cfg.subscribe_key(name);
        validate_key(&own)?;
        validate_key(&every)?;
        let publisher = if role.sends() {
            Some(
                self.session
                    .declare_publisher(own.clone())
                    .wait()
                    .map_err(zerr(|| format!("publisher on `{own}`")))?,
            )
        } else {
            None
        };
        let subscriber = if role.receives() {
            let index = self.links.len();
            let inbox = Arc::clone(&self.inbox);
            let mut opener = self.cfg.swarm_key.as_ref().map(Opener::new);
            let context = key.clone().into_bytes();
            Some(
                self.session
                    .declare_subscriber(every.clone())
                    .allowed_origin(Locality::Remote)
                    .callback_mut(move |s: Sample| {
                        let wire = s.payload().to_bytes();
                        inbox.on_frame(
                            index,
                            s.key_expr().as_str(),
                            &wire,
                            opener.as_mut(),
                            &context,
                        );
                    })
                    .wait()
                    .map_err(zerr(|| format!("subscriber on `{every}`")))?,
            )
        } else {
            None
        };
        self.links.push(ZLink {
            name: name.to_string(),
            key,
            publisher,
            _subscriber: subscriber,
        });
        Ok(LinkId(self.links.len() - 1))
    }

    /// This session's zenoh id (for logs).
    pub fn zid(&self) -> String {
        self.session.zid().to_string()
    }

    /// Declares this member's liveliness token (after the links: see the module docs).
    pub fn start(self) -> Result<ZenohTransport, ZenohError> {
        let key = self.cfg.alive_key(self.cfg.member);
        let token = self
            .session
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(zerr(|| format!("liveliness token `{key}`")))?;
        Ok(ZenohTransport {
            _token: token,
            ep: self,
            taken: VecDeque::new(),
        })
    }
}

impl Drop for ZenohEndpoint {
    fn drop(&mut self) {
        // Closing tells the peers at once (their liveliness subscribers see `Left`) instead
        // of leaving them to wait for the lease.
        self.links.clear();
        if let Err(e) = self.session.close().wait() {
            tracing::debug!("closing the zenoh session: {e}");
        }
    }
}

fn validate_key(key: &str) -> Result<(), ZenohError> {
    KeyExpr::try_from(key.to_string())
        .map(|_| ())
        .map_err(|e| ZenohError::KeyExpr {
            key: key.to_string(),
            detail: e.to_string(),
        })
}

/// Stops a [`ZenohTransport`]'s `wait` from another thread.
#[derive(Debug, Clone)]
pub struct ZenohStop(Arc<Inbox>);

impl ZenohStop {
    /// Makes every later (and the current) `wait` return [`Wake::Stop`].
    pub fn request_stop(&self) {
        self.0.request_stop();
    }
}

/// [`Transport`] over a started [`ZenohEndpoint`].
pub struct ZenohTransport {
    // Declared first: the token is undeclared before the session closes.
    _token: LivelinessToken,
    ep: ZenohEndpoint,
    /// Frames taken out of the inbox by `receive` (kept to reuse its allocation).
    taken: VecDeque<Frame>,
}

impl std::fmt::Debug for ZenohTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohTransport")
            .field("endpoint", &self.ep)
            .finish_non_exhaustive()
    }
}

impl ZenohTransport {
    pub fn member(&self) -> u16 {
        self.ep.cfg.member
    }

    pub fn zid(&self) -> String {
        self.ep.zid()
    }

    /// Member ids whose liveliness token is currently visible (not this one), ascending.
    pub fn peers_alive(&self) -> Vec<u16> {
        self.ep.inbox.alive()
    }

    /// Joins and departures since the last call, in the order they were seen. Each one
    /// also wakes [`Transport::wait`].
    pub fn peer_events(&mut self) -> Vec<PeerEvent> {
        self.ep.inbox.take_events()
    }

    /// Frames received and dropped so far, by reason.
    pub fn counters(&self) -> ZenohCounters {
        self.ep.inbox.counters()
    }

    /// Frames that failed the swarm-key check, by reason.
    pub fn auth_counters(&self) -> AuthCounters {
        self.counters().auth
    }

    /// A handle that stops `wait` from another thread.
    pub fn stopper(&self) -> ZenohStop {
        ZenohStop(Arc::clone(&self.ep.inbox))
    }

    /// The key expression of link `link`: members publish on `<it>/<member>`, a diagnostic
    /// subscriber listens to `<it>/*`.
    pub fn link_key(&self, link: LinkId) -> Result<&str, ZenohError> {
        Ok(&self.link(link)?.key)
    }

    fn link(&self, link: LinkId) -> Result<&ZLink, ZenohError> {
        self.ep.links.get(link.0).ok_or(ZenohError::NoLink(link.0))
    }

    fn put(&mut self, link: LinkId, flags: u8, bytes: &[u8]) -> Result<(), ZenohError> {
        let max = self.ep.cfg.max_frame;
        if bytes.len() > max {
            return Err(ZenohError::TooLarge {
                len: bytes.len(),
                max,
            });
        }
        let l = self
            .ep
            .links
            .get(link.0)
            .ok_or(ZenohError::NoLink(link.0))?;
        let Some(publisher) = &l.publisher else {
            return Err(ZenohError::ReceiveOnly(l.name.clone()));
        };
        let mut frame = Vec::with_capacity(1 + bytes.len());
        frame.push(flags);
        frame.extend_from_slice(bytes);
        if let Some(sealer) = &mut self.ep.sealer {
            frame = sealer.seal(l.key.as_bytes(), &frame);
        }
        publisher.put(frame).wait().map_err(zerr(|| {
            format!("put on `{}/{}`", l.key, self.ep.cfg.member)
        }))
    }
}

impl Transport for ZenohTransport {
    type Error = ZenohError;

    fn send(&mut self, link: LinkId, bytes: &[u8], wake: bool) -> Result<(), ZenohError> {
        self.put(link, if wake { FLAG_WAKE } else { 0 }, bytes)
    }

    /// Sends an empty wake-only frame if this endpoint sends on `link`; a no-op otherwise
    /// (like the iceoryx2 backend, which has a notifier only on sending links).
    fn wake(&mut self, link: LinkId) -> Result<(), ZenohError> {
        if self.link(link)?.publisher.is_none() {
            return Ok(());
        }
        self.put(link, FLAG_WAKE_ONLY, &[])
    }

    fn receive(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, ZenohError> {
        self.ep.inbox.drain_into(&mut self.taken);
        let n = self.taken.len();
        for (link, bytes) in self.taken.drain(..) {
            f(Received {
                link: LinkId(link),
                bytes: &bytes,
                sent_at_ns: 0,
            });
        }
        Ok(n)
    }

    fn wait(&mut self, timeout: Duration) -> Result<Wake, ZenohError> {
        Ok(self.ep.inbox.wait(timeout))
    }
}
