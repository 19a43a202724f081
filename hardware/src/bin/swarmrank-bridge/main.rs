//! `swarmrank-bridge`: the rover-side bridge's command line.
//!
//! * `decode [FILE|-] [--ap 1|2|auto]`: decodes a raw serial capture of an XBee (bytes as read
//!   from the port, e.g. `cat /dev/ttyUSB0 > cap.bin` or a logic-analyser export) and prints
//!   one JSON line per frame (offset, type, name, checksum status, fields, RSSI in dBm when
//!   present) or per dropped run of bytes (reason, length), then one summary line with the
//!   drops by reason. The first tool to reach for when a radio "sends nothing".
//! * `check-config FILE`: validates a bridge configuration, loads its patrol map, and has
//!   the agent binary check the peers file and every file it names (TLS certificate, key
//!   and CA, swarm key: present, parseable, chained to the CA, unexpired, this rover's,
//!   private keys owner-only).
//! * `example-config`: prints a complete configuration with every default.
//! * `run --config FILE`: the rover's bridge: XBee + rosbridge + its `swarmrank-agent` child
//!   over iceoryx2, recording a trial folder and its MCAP recording (`--mcap FILE` elsewhere;
//!   see [`run`]).
//! * `emulate --config-out FILE`: an emulated rover (mock rosbridge + fake XBee on a pty) and
//!   a configuration for `run` that drives it (see [`emulate`]).
//! * `shape --listen ADDR --to ADDR`: one link of an emulated network, a TCP relay that
//!   delays, jitters and "loses" (see [`shape`]); `scripts/netns-swarm.sh` runs one per link.

mod agent_child;
mod emulate;
mod run;
mod shape;

use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use swarmrank_hardware::bridge::BridgeConfig;
use swarmrank_hardware::serial::no_frames_advice;
use swarmrank_hardware::xbee::{ApiMode, Decoder, describe, guess_mode};

#[derive(Parser)]
#[command(
    name = "swarmrank-bridge",
    version,
    about = "swarmrank's rover bridge: XBee RSSI and ROS poses"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum ApArg {
    #[value(name = "1")]
    One,
    #[value(name = "2")]
    Two,
    /// Try both and keep the one that decodes more frames.
    Auto,
}

#[derive(Subcommand)]
enum Command {
    /// Decode a raw serial capture into JSON lines.
    Decode {
        /// Capture file, or `-` for standard input.
        #[arg(default_value = "-")]
        file: String,
        /// The radio's API mode (its AP register).
        #[arg(long, value_enum, default_value = "2")]
        ap: ApArg,
        /// Print only the summary line.
        #[arg(long)]
        summary_only: bool,
    },
    /// Validate a bridge configuration file (TOML) and load its patrol map.
    CheckConfig { file: PathBuf },
    /// Print an example configuration with every default.
    ExampleConfig,
    /// Run the bridge: XBee RSSI + rosbridge poses, this rover's agent as a supervised child
    /// over iceoryx2, navigation goals, and a trial folder. Stops on SIGINT/SIGTERM.
    Run {
        /// The bridge configuration (TOML; `example-config` prints one).
        #[arg(long)]
        config: PathBuf,
        /// Where the run's MCAP recording goes (default: `recording.mcap` in the trial
        /// folder).
        #[arg(long)]
        mcap: Option<PathBuf>,
        /// What the recording's log time 0 is: wall-clock (the default: log times are Unix
        /// times, so the recording lines up with a rosbag2 recording of the same rover) or
        /// fixed (the bridge's start at 1970-01-01T00:00:00Z).
        #[arg(long, value_name = "fixed|wall-clock", default_value_t = swarmrank_record::TimeOrigin::WallClock)]
        time_origin: swarmrank_record::TimeOrigin,
    },
    /// Emulate a rover (mock rosbridge + fake XBee on a pty) until SIGINT/SIGTERM, and write
    /// a bridge configuration that drives it.
    Emulate {
        /// Where to write the configuration for `run`.
        #[arg(long)]
        config_out: PathBuf,
        #[arg(long, default_value = "lobby")]
        map: String,
        /// Beacon packets per second.
        #[arg(long, default_value_t = 20.0)]
        rate_hz: f64,
        /// Rover speed, m/s (a Leo Rover tops out at 0.4).
        #[arg(long, default_value_t = 0.4)]
        speed_mps: f64,
        #[arg(long, default_value = "trials")]
        trial_dir: String,
        #[arg(long, default_value = "swarmrank-state")]
        state_dir: String,
    },
    /// Relay one TCP link, shaped (delay, jitter, loss as retransmission waits), until
    /// SIGINT/SIGTERM; sockets live in the namespace it runs in (`ip netns exec`).
    Shape(shape::ShapeArgs),
}

/// Bytes `--ap auto` judges the mode on: a capture's first MiB (tens of thousands of
/// frames), so the rest can be decoded as it arrives, in bounded memory.
const GUESS_BYTES: u64 = 1 << 20;

fn open_input(file: &str) -> Result<Box<dyn Read>> {
    Ok(if file == "-" {
        Box::new(io::stdin().lock())
    } else {
        Box::new(std::fs::File::open(file).with_context(|| format!("reading capture {file}"))?)
    })
}

/// Writes a line; a closed pipe (`| head`) ends the program quietly.
fn emit(out: &mut impl Write, v: &serde_json::Value) -> Result<bool> {
    match writeln!(out, "{v}") {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(e).context("writing output"),
    }
}

fn flushed(out: &mut impl Write) -> Result<bool> {
    match out.flush() {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(e).context("writing output"),
    }
}

/// Decodes as the bytes arrive (an endless stream — a live port, `/dev/urandom` — is
/// decoded, not first read whole into memory); stops reading once the output is closed.
fn decode(file: &str, ap: ApArg, summary_only: bool) -> Result<()> {
    let mut input = open_input(file)?;
    let mut head = Vec::new();
    if matches!(ap, ApArg::Auto) {
        input
            .by_ref()
            .take(GUESS_BYTES)
            .read_to_end(&mut head)
            .with_context(|| format!("reading capture {file}"))?;
    }
    let mode = match ap {
        ApArg::One => ApiMode::Ap1,
        ApArg::Two => ApiMode::Ap2,
        ApArg::Auto => {
            let m = guess_mode(&head).unwrap_or(ApiMode::Ap2);
            eprintln!("decode: --ap auto chose {m}");
            m
        }
    };
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut decoder = Decoder::with_mode(mode);
    let mut open = true;
    let mut buf = vec![0u8; 4096];
    let mut pending = head.as_slice();
    while open {
        let chunk = if pending.is_empty() {
            let n = match input.read(&mut buf) {
                Ok(n) => n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e).with_context(|| format!("reading capture {file}")),
            };
            if n == 0 {
                break;
            }
            &buf[..n]
        } else {
            let (c, rest) = pending.split_at(pending.len().min(4096));
            pending = rest;
            c
        };
        decoder.push(chunk);
        let mut emitted = false;
        while let Some(ev) = decoder.next_event() {
            if open && !summary_only {
                open = emit(&mut out, &describe::event_json(&ev))?;
                emitted = true;
            }
        }
        // What a chunk decoded goes out before the next read may block: a live port's
        // frames show as they come, not once the buffer fills.
        if open && emitted {
            open = flushed(&mut out)?;
        }
    }
    for ev in decoder.flush() {
        if open && !summary_only {
            open = emit(&mut out, &describe::event_json(&ev))?;
        }
    }
    let stats = *decoder.stats();
    if open {
        emit(&mut out, &describe::summary_json(&stats, mode))?;
    }
    flushed(&mut out)?;
    if stats.frames == 0 && stats.bytes_in > 0 {
        eprintln!(
            "decode: no valid frame in {} bytes. {}",
            stats.bytes_in,
            no_frames_advice(mode, 115_200, &stats)
        );
    }
    Ok(())
}

fn check_config(file: &Path) -> Result<()> {
    let config = BridgeConfig::load(file)?;
    let map = config.load_map()?;
    for w in &map.warnings {
        eprintln!("warning: {w}");
    }
    // What `run` would refuse at start: the agent binary, its capabilities, the peers file
    // and every file it names (checked by the agent binary, the one reader of peers files).
    let (agent_bin, _, peers) =
        agent_child::agent_setup(&config).with_context(|| format!("in {}", file.display()))?;
    for w in peers.iter().flat_map(|p| &p.warnings) {
        eprintln!("warning: {w}");
    }
    println!(
        "{}: ok (serial {} at {} baud, {}, rssi {:?}; rosbridge {} pose {} -> goals {}; {}; map {} with {} nodes; agent {}{})",
        file.display(),
        config.serial.port,
        config.serial.baud,
        config.api_mode(),
        config.serial.rssi,
        config.rosbridge.url,
        config.rosbridge.pose_topic,
        config.rosbridge.goal_topic,
        ros_out_summary(&config),
        map.name,
        map.graph.node_count(),
        agent_bin.display(),
        peers
            .map(|p| format!(
                ", peers {} ({}, signing {})",
                p.path.display(),
                p.security,
                p.signing
            ))
            .unwrap_or_default()
    );
    Ok(())
}

/// `ros_out` in one phrase: what `run` will publish, or that it will not.
fn ros_out_summary(config: &BridgeConfig) -> String {
    let r = &config.ros_out;
    if r.enabled {
        format!(
            "ros_out {} on {} and {} at <= {} Hz",
            r.estimator.kind().as_str(),
            r.ranking_topic,
            r.markers_topic,
            r.rate_hz
        )
    } else {
        "ros_out off".into()
    }
}

/// Errors print as one line with their context chain (`error: …`), as the other binaries
/// do, and exit 1; returning them from `main` would print anyhow's debug form (with a
/// backtrace wherever `RUST_BACKTRACE` is set).
fn main() -> std::process::ExitCode {
    match dispatch(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "swarmrank-bridge: error: {}",
                swarmrank_agent::error_text::describe(e.as_ref())
            );
            std::process::ExitCode::FAILURE
        }
    }
}

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Decode {
            file,
            ap,
            summary_only,
        } => decode(&file, ap, summary_only),
        Command::CheckConfig { file } => check_config(&file),
        Command::Run {
            config,
            mcap,
            time_origin,
        } => run::run(&config, mcap, time_origin),
        Command::Emulate {
            config_out,
            map,
            rate_hz,
            speed_mps,
            trial_dir,
            state_dir,
        } => emulate::emulate(&emulate::EmulateArgs {
            config_out,
            map,
            rate_hz,
            speed_mps,
            trial_dir,
            state_dir,
        }),
        Command::Shape(args) => shape::shape(&args),
        Command::ExampleConfig => {
            let text = BridgeConfig::example_toml();
            if text.is_empty() {
                bail!("could not render the example configuration");
            }
            print!(
                "{text}\n{}",
                swarmrank_hardware::bridge::swarm_config::PEERS_EXAMPLE
            );
            Ok(())
        }
    }
}
