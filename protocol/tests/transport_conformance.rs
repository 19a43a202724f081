//! Transport conformance: the checks of `transport_conformance/checks.rs`, written once over
//! a `Fabric`, run against every backend the build has: the in-memory transport always,
//! iceoryx2 with feature `ipc` (default), zenoh with feature `zenoh` (peers on 127.0.0.1).
//! Zenoh-only behaviour (swarm-key rejections, liveliness) is in `zenoh_only.rs`, TLS
//! refusals (another CA, an expired certificate, the access control) in `zenoh_tls.rs`, a
//! forged relayed entry and a faked relayed heartbeat refused by their authors' signatures
//! in `zenoh_provenance.rs`.
//!
//! `cargo test -p swarmrank-protocol --release --features zenoh --test transport_conformance`;
//! add `-- --nocapture zenoh_loopback_latency` for the latency printout.

#[path = "transport_conformance/checks.rs"]
mod checks;
#[path = "transport_conformance/fabrics.rs"]
mod fabrics;
#[cfg(feature = "zenoh")]
#[path = "transport_conformance/zenoh_only.rs"]
mod zenoh_only;
#[cfg(feature = "zenoh")]
#[path = "transport_conformance/zenoh_provenance.rs"]
mod zenoh_provenance;
#[cfg(feature = "zenoh")]
#[path = "transport_conformance/zenoh_tls.rs"]
mod zenoh_tls;

/// One `#[test]` per check for a backend.
macro_rules! conformance {
    ($module:ident, $fabric:expr) => {
        mod $module {
            use super::checks::*;

            #[test]
            fn broadcast_in_order() {
                check_broadcast_in_order(&$fabric);
            }

            #[test]
            fn link_isolation() {
                check_link_isolation(&$fabric);
            }

            #[test]
            fn wait_activity_and_timeout() {
                check_wait_activity_and_timeout(&$fabric);
            }

            #[test]
            fn frame_sizes() {
                check_frame_sizes(&$fabric);
            }

            #[test]
            fn receive_drains_everything() {
                check_receive_drains_everything(&$fabric);
            }
        }
    };
}

conformance!(memory, super::fabrics::Memory);

#[cfg(feature = "ipc")]
conformance!(iox, super::fabrics::Iox);

#[cfg(feature = "zenoh")]
conformance!(zenoh, super::fabrics::Zenoh::default());

#[cfg(feature = "zenoh")]
conformance!(
    zenoh_keyed,
    super::fabrics::Zenoh {
        key: Some(swarmrank_protocol::transport::auth::SwarmKey::from_bytes(
            [9; 32]
        )),
        ..super::fabrics::Zenoh::default()
    }
);

#[cfg(feature = "zenoh")]
conformance!(
    zenoh_tls_conformance,
    super::fabrics::Zenoh {
        tls_members: Some(4),
        ..super::fabrics::Zenoh::default()
    }
);

/// Ping-pong between two zenoh peers on loopback; prints one-way latency (half the round
/// trip) percentiles. Not asserted: a figure for BENCHMARKS.md.
#[cfg(feature = "zenoh")]
#[test]
fn zenoh_loopback_latency() {
    use std::time::{Duration, Instant};
    use swarmrank_protocol::transport::auth::SwarmKey;
    use swarmrank_protocol::transport::memory::LinkRole;
    use swarmrank_protocol::transport::{LinkId, Transport, Wake};

    const ROUNDS: usize = 300;
    for (label, key) in [
        ("plain", None),
        ("sealed", Some(SwarmKey::from_bytes([3; 32]))),
    ] {
        for size in [64usize, 4096] {
            let fabric = fabrics::Zenoh {
                key: key.clone(),
                ..fabrics::Zenoh::default()
            };
            let a: checks::Spec = &[("ping", LinkRole::Send), ("pong", LinkRole::Receive)];
            let b: checks::Spec = &[("ping", LinkRole::Receive), ("pong", LinkRole::Send)];
            let mut swarm = fabric.build(&[a, b]);
            let (left, right) = swarm.ts.split_at_mut(1);
            let (pinger, ponger) = (&mut left[0], &mut right[0]);
            let payload = vec![0xabu8; size];
            let mut rtt = Vec::with_capacity(ROUNDS);
            let echo = std::thread::scope(|s| {
                let echo = s.spawn(|| {
                    let mut n = 0;
                    while n < ROUNDS + 10 {
                        if ponger.wait(Duration::from_secs(30)).expect("wait") != Wake::Activity {
                            break;
                        }
                        let mut got = Vec::new();
                        ponger
                            .receive(&mut |r| got.push(r.bytes.to_vec()))
                            .expect("receive");
                        for g in got {
                            ponger.send(LinkId(1), &g, true).expect("pong");
                            n += 1;
                        }
                    }
                    n
                });
                for i in 0..ROUNDS + 10 {
                    let t0 = Instant::now();
                    pinger.send(LinkId(0), &payload, true).expect("ping");
                    let got = checks::collect(&mut *pinger, 1);
                    assert_eq!(got[0].1.len(), size);
                    if i >= 10 {
                        rtt.push(t0.elapsed());
                    }
                }
                echo.join().expect("echo thread")
            });
            assert_eq!(echo, ROUNDS + 10);
            rtt.sort();
            let pct = |p: usize| rtt[(rtt.len() - 1) * p / 100] / 2;
            println!(
                "zenoh loopback one-way ({label}, {size} B): p50 {:?}  p90 {:?}  p99 {:?}",
                pct(50),
                pct(90),
                pct(99)
            );
        }
    }
}
