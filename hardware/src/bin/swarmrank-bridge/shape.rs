//! `swarmrank-bridge shape --listen ADDR --to ADDR`: one link of an emulated network, the
//! link shaper's relay (see `swarmrank_hardware::emulation::link_shaper`) as a process, for
//! `scripts/netns-swarm.sh`: started with `ip netns exec` it listens and connects inside that
//! namespace. Runs until SIGINT/SIGTERM and prints its counters as one JSON line.

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{Context, Result};
use swarmrank_hardware::emulation::link_shaper::{Relay, RelayConfig, ShapeParams};
use swarmrank_protocol::transport::supervise;

/// Options of `shape`.
#[derive(clap::Args, Debug)]
pub struct ShapeArgs {
    /// Where the connecting side connects.
    #[arg(long)]
    pub listen: SocketAddr,
    /// Where each connection is relayed to.
    #[arg(long)]
    pub to: SocketAddr,
    #[arg(long, default_value_t = 0)]
    pub delay_ms: u64,
    /// Half-width of the uniform jitter.
    #[arg(long, default_value_t = 0)]
    pub jitter_ms: u64,
    /// Probability per relayed chunk of one emulated retransmission, in [0, 1).
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Retransmission timeout a "lost" chunk waits (doubling on each further loss).
    #[arg(long, default_value_t = 200)]
    pub rto_ms: u64,
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// This link's random stream in the seed.
    #[arg(long, default_value_t = 0)]
    pub link: u32,
}

pub fn shape(args: &ShapeArgs) -> Result<()> {
    supervise::install_stop_handler().context("installing signal handlers")?;
    let params = ShapeParams {
        delay: Duration::from_millis(args.delay_ms),
        jitter: Duration::from_millis(args.jitter_ms),
        loss: args.loss,
        rto: Duration::from_millis(args.rto_ms),
    };
    let relay = Relay::start(RelayConfig {
        listen: args.listen,
        upstream: args.to,
        forward: params,
        back: params,
        seed: args.seed,
        link: args.link,
        tee_bytes: 0,
    })
    .with_context(|| format!("relaying {} to {}", args.listen, args.to))?;
    eprintln!(
        "swarmrank-bridge shape: {} -> {} ({params:?})",
        relay.addr(),
        args.to
    );
    while !supervise::stop_requested() {
        std::thread::sleep(Duration::from_millis(100));
    }
    let c = relay.counts();
    relay.stop();
    println!(
        "{}",
        serde_json::json!({
            "accepted": c.accepted,
            "upstream_failures": c.upstream_failures,
            "retransmissions": c.retransmissions,
            "bytes_forward": c.bytes_forward,
            "bytes_back": c.bytes_back,
        })
    );
    Ok(())
}
