//! Round trips over the zenoh transport between two processes, e.g. two rovers:
//!
//! ```text
//! cargo run --release --features zenoh --example zenoh_ping -- pong --listen tcp/0.0.0.0:7447
//! cargo run --release --features zenoh --example zenoh_ping -- ping --connect tcp/<pong host>:7447
//! ```
//!
//! Options: `--size BYTES` (default 64), `--rounds N` (default 1000), `--key-file PATH` (seal
//! every frame with that swarm key; both sides need it), `--prefix KEY` (default
//! `swarmrank/ping`). `ping` prints the one-way latency (half the round trip) percentiles;
//! the hosts' clocks are never compared. Also a size probe: the stripped binary shows what
//! the zenoh transport adds to an executable.

#[cfg(feature = "zenoh")]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    zenoh_ping::main()
}

#[cfg(not(feature = "zenoh"))]
fn main() {
    eprintln!("zenoh_ping needs `--features zenoh`");
    std::process::exit(2);
}

#[cfg(feature = "zenoh")]
mod zenoh_ping {
    use std::time::{Duration, Instant};

    use swarmrank_protocol::transport::auth::SwarmKey;
    use swarmrank_protocol::transport::memory::LinkRole;
    use swarmrank_protocol::transport::zenoh::{ZenohConfig, ZenohEndpoint};
    use swarmrank_protocol::transport::{Transport, Wake};

    struct Args {
        ping: bool,
        listen: Vec<String>,
        connect: Vec<String>,
        size: usize,
        rounds: usize,
        key: Option<SwarmKey>,
        prefix: String,
    }

    fn parse() -> Result<Args, String> {
        let mut it = std::env::args().skip(1);
        let ping = match it.next().as_deref() {
            Some("ping") => true,
            Some("pong") => false,
            _ => return Err("usage: zenoh_ping ping|pong [--listen EP] [--connect EP] [--size B] [--rounds N] [--key-file F] [--prefix P]".into()),
        };
        let mut a = Args {
            ping,
            listen: Vec::new(),
            connect: Vec::new(),
            size: 64,
            rounds: 1000,
            key: None,
            prefix: "swarmrank/ping".into(),
        };
        while let Some(flag) = it.next() {
            let value = it.next().ok_or(format!("{flag} needs a value"))?;
            match flag.as_str() {
                "--listen" => a.listen.push(value),
                "--connect" => a.connect.push(value),
                "--size" => a.size = value.parse().map_err(|e| format!("--size: {e}"))?,
                "--rounds" => a.rounds = value.parse().map_err(|e| format!("--rounds: {e}"))?,
                "--key-file" => {
                    a.key = Some(
                        SwarmKey::from_file(std::path::Path::new(&value))
                            .map_err(|e| e.to_string())?,
                    )
                }
                "--prefix" => a.prefix = value,
                other => return Err(format!("unknown option {other}")),
            }
        }
        Ok(a)
    }

    pub fn main() -> Result<(), Box<dyn std::error::Error>> {
        let a = parse()?;
        let mut cfg = ZenohConfig::new(if a.ping { 1 } else { 2 }, a.prefix.clone());
        cfg.listen = a.listen;
        cfg.connect = a.connect;
        cfg.swarm_key = a.key;
        cfg.max_frame = cfg.max_frame.max(a.size);
        let mut ep = ZenohEndpoint::open(cfg)?;
        // Links are numbered per endpoint; only the sending one is used by id.
        let (tx, _rx) = if a.ping {
            (
                ep.add_link("ping", LinkRole::Send)?,
                ep.add_link("pong", LinkRole::Receive)?,
            )
        } else {
            let rx = ep.add_link("ping", LinkRole::Receive)?;
            (ep.add_link("pong", LinkRole::Send)?, rx)
        };
        let mut t = ep.start()?;
        let other = if a.ping { 2 } else { 1 };
        eprintln!(
            "member {} ({}), waiting for member {other}",
            t.member(),
            t.zid()
        );
        while !t.peers_alive().contains(&other) {
            t.wait(Duration::from_millis(200))?;
        }
        if !a.ping {
            // Echo until stopped, pinger after pinger.
            let mut events = Vec::new();
            loop {
                if t.wait(Duration::from_millis(500))? == Wake::Stop {
                    return Ok(());
                }
                let mut got = Vec::new();
                t.receive(&mut |r| got.push(r.bytes.to_vec()))?;
                for g in got {
                    t.send(tx, &g, true)?;
                }
                events.extend(t.peer_events());
                for e in events.drain(..) {
                    eprintln!("{e:?}");
                }
            }
        }
        let payload = vec![0x5a; a.size];
        let warmup = 20;
        let mut rtt = Vec::with_capacity(a.rounds);
        for i in 0..a.rounds + warmup {
            let t0 = Instant::now();
            t.send(tx, &payload, true)?;
            let mut n = 0;
            while n == 0 {
                if t.wait(Duration::from_secs(5))? != Wake::Activity {
                    return Err("no answer within 5 s".into());
                }
                n = t.receive(&mut |_| {})?;
            }
            if i >= warmup {
                rtt.push(t0.elapsed());
            }
        }
        rtt.sort();
        let pct = |p: usize| rtt[(rtt.len() - 1) * p / 100] / 2;
        println!(
            "one-way ({} B, {} rounds): p50 {:?}  p90 {:?}  p99 {:?}  max {:?}",
            a.size,
            a.rounds,
            pct(50),
            pct(90),
            pct(99),
            pct(100)
        );
        Ok(())
    }
}
