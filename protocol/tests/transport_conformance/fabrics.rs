//! The backends under test, each as a [`Fabric`]: in-memory, iceoryx2 (feature `ipc`) and
//! zenoh (feature `zenoh`, peers on 127.0.0.1 with explicit TCP or TLS endpoints; TLS
//! certificates are made at run time in a temporary folder, removed afterwards).

use swarmrank_protocol::transport::Transport;
use swarmrank_protocol::transport::memory::{MemoryError, MemoryHub, MemoryTransport};

use super::checks::{Check, Endpoint, Fabric, Spec};

/// The in-process transport: every endpoint on one hub.
pub struct Memory;

impl Fabric for Memory {
    type Error = MemoryError;
    const LOOPBACK: bool = true;

    fn with_endpoints(&self, specs: &[Spec<'_>], check: &mut Check<'_, MemoryError>) {
        let hub = MemoryHub::new();
        let mut eps: Vec<MemoryTransport> = specs
            .iter()
            .map(|spec| {
                let mut t = hub.endpoint().expect("endpoint");
                for (name, role) in spec.iter() {
                    t.add_link(name, *role).expect("link");
                }
                t
            })
            .collect();
        let mut refs: Vec<Endpoint<'_, MemoryError>> = eps
            .iter_mut()
            .map(|t| t as &mut dyn Transport<Error = MemoryError>)
            .collect();
        check(&mut refs);
    }
}

#[cfg(feature = "ipc")]
pub use self::iox::Iox;

#[cfg(feature = "ipc")]
mod iox {
    use std::sync::atomic::{AtomicU32, Ordering};

    use swarmrank_protocol::transport::Transport;
    use swarmrank_protocol::transport::iox::{
        IoxEndpoint, IoxError, IoxTransport, LinkQos, make_config,
    };
    use swarmrank_protocol::transport::supervise::remove_shm_files;

    use super::super::checks::{AGENT_FRAME, Check, Endpoint, Fabric, Spec};

    /// iceoryx2 in a prefix of its own per use, removed afterwards.
    pub struct Iox;

    static N: AtomicU32 = AtomicU32::new(0);

    impl Fabric for Iox {
        type Error = IoxError;
        const LOOPBACK: bool = true;

        fn with_endpoints(&self, specs: &[Spec<'_>], check: &mut Check<'_, IoxError>) {
            let prefix = format!(
                "srconf_{}_{}_",
                std::process::id(),
                N.fetch_add(1, Ordering::Relaxed)
            );
            let qos = LinkQos {
                max_publishers: 8,
                max_subscribers: 8,
                max_nodes: 10,
                buffer: 128,
                max_frame: AGENT_FRAME,
            };
            {
                let cfg = make_config(&prefix).expect("iceoryx2 config");
                let eps: Vec<IoxEndpoint> = specs
                    .iter()
                    .enumerate()
                    .map(|(i, spec)| {
                        let mut ep = IoxEndpoint::new(&cfg, &format!("conf{i}")).expect("node");
                        for (name, role) in spec.iter() {
                            ep.add_link(name, *role, &qos).expect("link");
                        }
                        ep
                    })
                    .collect();
                let mut ts: Vec<IoxTransport<'_>> = eps
                    .iter()
                    .map(|ep| ep.transport().expect("transport"))
                    .collect();
                let mut refs: Vec<Endpoint<'_, IoxError>> = ts
                    .iter_mut()
                    .map(|t| t as &mut dyn Transport<Error = IoxError>)
                    .collect();
                check(&mut refs);
            }
            remove_shm_files(&prefix);
        }
    }
}

#[cfg(feature = "zenoh")]
pub use self::zenoh::{SwarmCerts, Zenoh, ZenohSwarm};

#[cfg(feature = "zenoh")]
mod zenoh {
    use std::net::TcpListener;
    use std::sync::atomic::{AtomicU32, Ordering};
    use std::time::{Duration, Instant};

    use swarmrank_protocol::transport::Transport;
    use swarmrank_protocol::transport::auth::SwarmKey;
    use swarmrank_protocol::transport::zenoh::certs::{SwarmCa, Validity, tls_pair};
    use swarmrank_protocol::transport::zenoh::{
        ZenohConfig, ZenohEndpoint, ZenohError, ZenohTls, ZenohTransport,
    };

    use super::super::checks::{Check, DEADLINE, Endpoint, Fabric, Spec};

    /// A TCP port that was free a moment ago (the OS picks it; the listener is closed
    /// before zenoh binds it). Parallel tests get different ports from the OS.
    fn free_port() -> u16 {
        let l = TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
        l.local_addr().expect("local addr").port()
    }

    /// Opens `c` listening on a port that was free a moment ago. Between closing the probe
    /// listener and zenoh's bind, the OS may hand the port to another socket (an outgoing
    /// connection of a test running in parallel picks its local port from the same range):
    /// then a fresh port is taken, a few times at most.
    fn open_on_a_free_port(mut c: ZenohConfig, scheme: &str) -> (ZenohEndpoint, u16) {
        let mut attempts = 0;
        loop {
            let port = free_port();
            c.listen = vec![format!("{scheme}/127.0.0.1:{port}")];
            match ZenohEndpoint::open(c.clone()) {
                Ok(ep) => return (ep, port),
                Err(ZenohError::Zenoh { detail, .. })
                    if detail.contains("Address already in use") && attempts < 5 =>
                {
                    attempts += 1;
                }
                Err(e) => panic!("zenoh session: {e}"),
            }
        }
    }

    static N: AtomicU32 = AtomicU32::new(0);

    /// Zenoh peers on loopback: endpoint i is member i, listens on its own port and
    /// connects to every earlier one (a full mesh, as rovers list each other).
    pub struct Zenoh {
        pub key: Option<SwarmKey>,
        pub lease: Duration,
        /// zenoh TLS with a certificate per member and the access control, for a swarm
        /// whose member ids are `0..tls_members` (at least the endpoints built).
        pub tls_members: Option<u16>,
    }

    impl Default for Zenoh {
        fn default() -> Zenoh {
            Zenoh {
                key: None,
                lease: Duration::from_secs(5),
                tls_members: None,
            }
        }
    }

    /// A swarm CA and the folder its members' files go to (removed on drop).
    pub struct SwarmCerts {
        pub dir: tempfile::TempDir,
        pub ca: SwarmCa,
        pub members: Vec<u16>,
    }

    impl SwarmCerts {
        pub fn new(members: u16) -> SwarmCerts {
            SwarmCerts {
                dir: tempfile::tempdir().expect("temp dir"),
                ca: SwarmCa::generate("conformance swarm CA", 1).expect("CA"),
                members: (0..members).collect(),
            }
        }

        /// Member `m`'s files, from this CA, valid as asked.
        pub fn pair(&self, m: u16, validity: Validity) -> ZenohTls {
            let dir = self.dir.path().join(format!("{m}-{validity:?}"));
            tls_pair(&dir, &self.ca, m, &self.members, validity).expect("member certificate")
        }
    }

    /// Started endpoints plus what a test needs to add a participant of its own.
    pub struct ZenohSwarm {
        pub ts: Vec<ZenohTransport>,
        pub ports: Vec<u16>,
        pub prefix: String,
        pub certs: Option<SwarmCerts>,
    }

    impl ZenohSwarm {
        pub fn endpoints(&self) -> Vec<String> {
            let scheme = if self.certs.is_some() { "tls" } else { "tcp" };
            self.ports
                .iter()
                .map(|p| format!("{scheme}/127.0.0.1:{p}"))
                .collect()
        }
    }

    impl Zenoh {
        pub fn config(&self, member: u16, prefix: &str) -> ZenohConfig {
            let mut c = ZenohConfig::new(member, prefix);
            c.swarm_key = self.key.clone();
            c.lease = self.lease;
            c
        }

        /// Builds and starts the endpoints and waits until each sees every other's token
        /// (which implies it knows their subscribers).
        pub fn build(&self, specs: &[Spec<'_>]) -> ZenohSwarm {
            let prefix = format!(
                "swarmrank-conf/{}-{}",
                std::process::id(),
                N.fetch_add(1, Ordering::Relaxed)
            );
            let certs = self
                .tls_members
                .map(|m| SwarmCerts::new(m.max(specs.len() as u16)));
            let scheme = if certs.is_some() { "tls" } else { "tcp" };
            let mut ports = Vec::new();
            let mut ts = Vec::new();
            for (i, spec) in specs.iter().enumerate() {
                let mut c = self.config(i as u16, &prefix);
                c.connect = ports
                    .iter()
                    .map(|p| format!("{scheme}/127.0.0.1:{p}"))
                    .collect();
                c.tls = certs.as_ref().map(|k| k.pair(i as u16, Validity::Days(1)));
                let (mut ep, port) = open_on_a_free_port(c, scheme);
                ports.push(port);
                for (name, role) in spec.iter() {
                    ep.add_link(name, *role).expect("link");
                }
                ts.push(ep.start().expect("start"));
            }
            let n = ts.len();
            let start = Instant::now();
            for t in ts.iter_mut() {
                while t.peers_alive().len() < n - 1 {
                    assert!(
                        start.elapsed() < DEADLINE,
                        "member {} sees only {:?}",
                        t.member(),
                        t.peers_alive()
                    );
                    t.wait(Duration::from_millis(50)).expect("wait");
                }
                t.peer_events();
            }
            ZenohSwarm {
                ts,
                ports,
                prefix,
                certs,
            }
        }
    }

    impl Fabric for Zenoh {
        type Error = ZenohError;
        const LOOPBACK: bool = false;

        fn with_endpoints(&self, specs: &[Spec<'_>], check: &mut Check<'_, ZenohError>) {
            let mut swarm = self.build(specs);
            let mut refs: Vec<Endpoint<'_, ZenohError>> = swarm
                .ts
                .iter_mut()
                .map(|t| t as &mut dyn Transport<Error = ZenohError>)
                .collect();
            let outcome =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&mut refs)));
            drop(refs);
            if let Err(panic) = outcome {
                // What each member saw of the others while the check ran says whether a
                // link went down (a `Left` and a `Joined`) or frames went missing on a live
                // one.
                for t in swarm.ts.iter_mut() {
                    eprintln!(
                        "member {}: peers alive {:?}, events during the check {:?}, counters {:?}",
                        t.member(),
                        t.peers_alive(),
                        t.peer_events(),
                        t.counters()
                    );
                }
                std::panic::resume_unwind(panic);
            }
            for t in &swarm.ts {
                assert_eq!(
                    t.counters().dropped(),
                    0,
                    "member {} dropped frames",
                    t.member()
                );
            }
        }
    }
}
