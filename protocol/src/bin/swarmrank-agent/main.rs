//! `swarmrank-agent`: one robot as its own process.
//!
//! A thin shell around the sans-IO [`Agent`]: it reads the coordinator's launch spec, opens its
//! iceoryx2 links (`down/<id>` from the world, `up` to the world, `gbp` to its peers in realtime
//! mode) in the run's prefix, and hands every frame to [`AgentShell`]. Started by
//! `swarmrank launch`; exits when the world says stop, on SIGINT/SIGTERM, or when its parent
//! (the coordinator) dies (parent-death signal plus a periodic parent check).
//!
//! ```text
//! swarmrank-agent --spec <run dir>/launch.spec --id 3 --prefix <iceoryx2 prefix> [--parent <pid>]
//!                 [--state-dir DIR] [--fsync always|every:N|never] [--zenoh-config FILE]
//! ```
//!
//! With `--zenoh-config` (feature `zenoh`, realtime mode: a rover) the `gbp` link to the other
//! robots goes over zenoh instead of iceoryx2, while `down`/`up` stay on iceoryx2 to the
//! bridge on the same computer ([`swarmrank_protocol::transport::split`]).
//!
//! With `--state-dir` the robot's own measurements are journaled to `DIR/agent-<id>.journal`
//! before it acts on them, and a restarted process replays that journal first, so a crash
//! loses none of them (see [`swarmrank_agent::journal`]).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use swarmrank_agent::journal::{FsyncPolicy, Journal, Recovery};
use swarmrank_agent::machine::Agent;
use swarmrank_agent::map::files;
use swarmrank_agent::patrol::{CggWalk, PatrolContext};
use swarmrank_protocol::agent_process::{AgentShell, ShellExit, ShellLinks, ShellOptions};
use swarmrank_protocol::launch_spec::LaunchSpec;
use swarmrank_protocol::transport::iox::{
    IoxEndpoint, SwarmQos, make_swarm_config, names, quiet_logs,
};
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::supervise;

struct Args {
    spec: PathBuf,
    id: usize,
    prefix: String,
    parent: Option<u32>,
    state_dir: Option<PathBuf>,
    fsync: FsyncPolicy,
    zenoh_config: Option<PathBuf>,
}

const USAGE: &str = "\
swarmrank-agent --spec FILE --id N --prefix PREFIX [--parent PID]
                [--state-dir DIR] [--fsync always|every:N|never]
swarmrank-agent --capabilities   (what this build supports, one word a line: state-dir,
                                  fsync, zenoh, check-peers)
swarmrank-agent --check-peers FILE --id N --team M
                                 (checks a peers file and the files it names, opens nothing)

  --state-dir DIR  journal this robot's measurements to DIR/agent-<id>.journal and replay
                   it at start-up (default: no journal)
  --fsync POLICY   when journal appends are synced to disk: always (default: a measurement
                   the world saw answered survives a power cut), every:N (every N-th
                   record), never (left to the OS; survives a process crash only)
  --zenoh-config FILE, --peers FILE
                   realtime mode: talk to the other robots over zenoh (a TOML file with the
                   keys key_prefix, listen, connect, multicast_scouting, lease_ms,
                   swarm_key_file, a [tls] table: ca, cert, key, members, verify_name,
                   and [signing]: enabled, key, public_keys (what a robot originates is
                   signed by its key: on by default, with member-<id>.sign and
                   signers.toml next to tls.cert); member defaults to --id, tls.members to
                   0..team; without [tls] it needs `insecure = true`). Needs the `zenoh`
                   feature.";

/// What this build supports, one word a line (`--capabilities`): a supervisor (the rover
/// bridge) asks instead of reading `--help`, which lists options the build may lack.
fn capabilities() -> Vec<&'static str> {
    let mut c = vec!["state-dir", "fsync"];
    if cfg!(feature = "zenoh") {
        c.extend(["zenoh", "check-peers"]);
    }
    c
}

/// `--check-peers FILE --id N --team M`: every check opening the peers file makes (the
/// file, `[tls]` or `insecure = true`, the swarm key's and TLS files, permissions, the
/// certificate's chain, expiry, identity and key, the signing key and the public keys),
/// without opening anything. Prints `security <tls|tls-no-name-check|insecure>`,
/// `signing <on|off>` (and `warning <text>` lines) on success; the bridge's `check-config`
/// and `run` ask this instead of linking zenoh themselves.
#[cfg(feature = "zenoh")]
fn check_peers(path: &std::path::Path, id: u16, team: u16) -> Result<()> {
    use swarmrank_protocol::transport::zenoh::{Security, ZenohSettings};
    let settings = ZenohSettings::read_peers_file(path, id, team)?;
    settings.to_config()?;
    let security = settings.security();
    let word = match security {
        Security::Tls => "tls",
        Security::TlsNoNameCheck => "tls-no-name-check",
        Security::Insecure => "insecure",
    };
    println!("security {word}");
    let signing = settings.signing_mode();
    println!("signing {}", signing.as_str());
    for w in security.warning().into_iter().chain(signing.warning()) {
        println!("warning {w}");
    }
    Ok(())
}

#[cfg(not(feature = "zenoh"))]
fn check_peers(path: &std::path::Path, _id: u16, _team: u16) -> Result<()> {
    bail!(
        "--check-peers {}: this swarmrank-agent was built without the `zenoh` feature",
        path.display()
    )
}

/// Runs `--check-peers` if it is among the arguments (it needs `--id` and `--team`, not
/// `--spec`).
fn check_peers_mode() -> Option<Result<()>> {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let at = argv.iter().position(|a| a == "--check-peers")?;
    let value = |flag: &str| {
        argv.iter()
            .position(|a| a == flag)
            .and_then(|i| argv.get(i + 1))
            .with_context(|| format!("--check-peers needs {flag}"))
    };
    Some((|| {
        let file = argv.get(at + 1).context("--check-peers needs a file")?;
        let id = value("--id")?.parse().context("--id")?;
        let team = value("--team")?.parse().context("--team")?;
        check_peers(std::path::Path::new(file), id, team)
            .with_context(|| format!("peers file {file}"))
    })())
}

fn parse_args() -> Result<Args> {
    let mut spec = None;
    let mut id = None;
    let mut prefix = None;
    let mut parent = None;
    let mut state_dir = None;
    let mut fsync = FsyncPolicy::Always;
    let mut zenoh_config = None;
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--spec" => spec = Some(PathBuf::from(value()?)),
            "--id" => id = Some(value()?.parse().context("--id")?),
            "--prefix" => prefix = Some(value()?),
            "--parent" => parent = Some(value()?.parse().context("--parent")?),
            "--state-dir" => state_dir = Some(PathBuf::from(value()?)),
            "--fsync" => fsync = value()?.parse().context("--fsync")?,
            "--zenoh-config" | "--peers" => zenoh_config = Some(PathBuf::from(value()?)),
            "--help" | "-h" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            "--capabilities" => {
                for c in capabilities() {
                    println!("{c}");
                }
                std::process::exit(0);
            }
            other => bail!("unknown argument `{other}`"),
        }
    }
    Ok(Args {
        spec: spec.context("--spec is required")?,
        id: id.context("--id is required")?,
        prefix: prefix.context("--prefix is required")?,
        parent,
        state_dir,
        fsync,
        zenoh_config,
    })
}

/// Replays the robot's journal in `dir` into the shell and journals from now on.
fn with_journal(
    shell: AgentShell,
    dir: &std::path::Path,
    run_id: u64,
    fsync: FsyncPolicy,
) -> Result<AgentShell> {
    let id = shell.agent().id();
    let (journal, rec) = open_journal(dir, run_id, id, fsync)?;
    let shell = shell.with_journal(journal, &rec.records);
    let replayed = shell.agent().counters().measurements_replayed;
    if !rec.records.is_empty() {
        tracing::info!(
            agent = id,
            replayed,
            refused = rec.records.len() as u64 - replayed,
            "own measurements replayed from the journal"
        );
    }
    Ok(shell)
}

/// Without the `zenoh` feature there is no peer endpoint to open.
#[cfg(not(feature = "zenoh"))]
enum NoPeers {}

#[cfg(not(feature = "zenoh"))]
fn peer_endpoint(path: &std::path::Path, _id: usize, _team: usize) -> Result<NoPeers> {
    bail!(
        "--zenoh-config {}: this swarmrank-agent was built without the `zenoh` feature",
        path.display()
    )
}

/// The zenoh endpoint to the other robots, from a TOML file of [`ZenohSettings`] keys
/// (`member` defaults to this robot's id, `tls.members` to every robot of the team).
#[cfg(feature = "zenoh")]
fn peer_endpoint(
    path: &std::path::Path,
    id: usize,
    team: usize,
) -> Result<swarmrank_protocol::transport::zenoh::ZenohEndpoint> {
    use swarmrank_protocol::transport::zenoh::{ZenohEndpoint, ZenohSettings};
    let settings = ZenohSettings::read_peers_file(path, id as u16, team as u16)
        .with_context(|| format!("in zenoh config {}", path.display()))?;
    let cfg = settings.to_config().with_context(|| {
        format!(
            "the swarm key, TLS or signing files named in {}",
            path.display()
        )
    })?;
    let signing = settings.signing_mode().warning();
    for w in settings.security().warning().into_iter().chain(signing) {
        tracing::warn!("{}: {w}", path.display());
    }
    ZenohEndpoint::open(cfg).with_context(|| format!("opening zenoh from {}", path.display()))
}

/// The signatures on the `gbp` link (see [`swarmrank_protocol::provenance`]), on unless
/// the peers file says `[signing] enabled = false`; `None` then.
#[cfg(feature = "zenoh")]
fn peer_seal(
    path: &std::path::Path,
    id: usize,
    team: usize,
    run_id: u64,
) -> Result<Option<Box<dyn swarmrank_protocol::agent_process::PeerSeal>>> {
    use swarmrank_protocol::provenance::Provenance;
    use swarmrank_protocol::transport::zenoh::ZenohSettings;
    let settings = ZenohSettings::read_peers_file(path, id as u16, team as u16)
        .with_context(|| format!("in zenoh config {}", path.display()))?;
    let Some((key, keys)) = settings
        .signing()
        .with_context(|| format!("the signing keys named in {}", path.display()))?
    else {
        // `peer_endpoint` warned about it.
        return Ok(None);
    };
    tracing::info!(
        "{}: relayed data signed and checked ({} members' keys)",
        path.display(),
        keys.members().count()
    );
    Ok(Some(Box::new(Provenance::new(
        settings.member,
        run_id,
        key,
        keys,
    ))))
}

#[cfg(not(feature = "zenoh"))]
fn peer_seal(
    _path: &std::path::Path,
    _id: usize,
    _team: usize,
    _run_id: u64,
) -> Result<Option<Box<dyn swarmrank_protocol::agent_process::PeerSeal>>> {
    Ok(None)
}

/// Logs at info level to stderr; with zenoh also the [`RefusalLayer`] that counts the TLS
/// and access-control refusals zenoh reports only in its logs (its events reach nothing
/// else).
///
/// [`RefusalLayer`]: swarmrank_protocol::transport::zenoh::refusals::RefusalLayer
fn init_logs() {
    use tracing_subscriber::filter::LevelFilter;
    use tracing_subscriber::prelude::*;
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(swarmrank_protocol::log_style::colour_on_stderr())
        .with_target(false)
        .with_filter(LevelFilter::INFO);
    let registry = tracing_subscriber::registry().with(fmt);
    #[cfg(feature = "zenoh")]
    let registry = {
        use swarmrank_protocol::transport::zenoh::refusals::RefusalLayer;
        registry.with(
            RefusalLayer.with_filter(tracing_subscriber::filter::filter_fn(|m| {
                RefusalLayer::wants(m.target(), m.level())
            })),
        )
    };
    let _ = registry.try_init();
}

/// Without the `zenoh` feature there are no refusals to count.
#[cfg(not(feature = "zenoh"))]
fn watch_refusals(_path: PathBuf) {}

#[cfg(not(feature = "zenoh"))]
fn write_refusals(_path: &std::path::Path) {}

/// Replaces `path` with the current counts (whole: a reader never sees half a file).
#[cfg(feature = "zenoh")]
fn write_refusals(
    path: &std::path::Path,
) -> Vec<swarmrank_protocol::transport::zenoh::refusals::RefusalCount> {
    use swarmrank_protocol::transport::zenoh::refusals::{RefusalLog, to_csv};
    let rows = RefusalLog::global().snapshot();
    let tmp = path.with_extension("csv.tmp");
    let ok = std::fs::write(&tmp, to_csv(&rows)).and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = ok {
        tracing::warn!("writing {}: {e}", path.display());
    }
    rows
}

/// Keeps `path` (`refusals.csv` rows: kind, peer, reason, count) up to date with the
/// process's refusal counts, checked every second and replaced whole (a reader never sees
/// half a file); the bridge reads it for its summary.
#[cfg(feature = "zenoh")]
fn watch_refusals(path: PathBuf) {
    use swarmrank_protocol::transport::zenoh::refusals::RefusalLog;
    let spawned = std::thread::Builder::new()
        .name("refusals".into())
        .spawn(move || {
            let mut written = write_refusals(&path);
            loop {
                std::thread::sleep(Duration::from_secs(1));
                if RefusalLog::global().snapshot() != written {
                    written = write_refusals(&path);
                }
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("no refusal file: {e}");
    }
}

/// Opens (or starts) this robot's journal in `dir`, logging what recovery found.
fn open_journal(
    dir: &std::path::Path,
    run_id: u64,
    id: u16,
    fsync: FsyncPolicy,
) -> Result<(Journal, Recovery)> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating the state directory {}", dir.display()))?;
    let path = dir.join(format!("agent-{id}.journal"));
    let (journal, rec) = Journal::open(&path, run_id, id, fsync)
        .with_context(|| format!("opening the journal {}", path.display()))?;
    if let Some(stale) = &rec.stale {
        tracing::warn!(
            agent = id,
            "journal {} set aside as {} ({}); starting a new one",
            path.display(),
            stale.display(),
            rec.stale_reason.as_deref().unwrap_or("unreadable"),
        );
    }
    if let Some(d) = &rec.damage {
        tracing::warn!(
            agent = id,
            truncated_bytes = rec.truncated_bytes,
            "journal {}: {d}; cut back to the last whole record",
            path.display()
        );
    }
    tracing::info!(
        agent = id,
        records = rec.records.len(),
        created = rec.created,
        fsync = %fsync,
        "journal {}",
        path.display()
    );
    Ok((journal, rec))
}

/// `e` with the reason when this process ran out of file descriptors (iceoryx2 says only
/// "internal failure").
fn with_fd_note(e: anyhow::Error) -> anyhow::Error {
    match supervise::out_of_files_note() {
        Some(note) => e.context(note),
        None => e,
    }
}

fn run() -> Result<ShellExit> {
    let args = parse_args()?;
    supervise::install_stop_handler().context("installing signal handlers")?;
    let parent = args
        .parent
        .unwrap_or_else(std::os::unix::process::parent_id);
    if !supervise::die_with_parent(parent) {
        return Ok(ShellExit::ParentGone);
    }
    quiet_logs();
    init_logs();
    let spec = LaunchSpec::read(&args.spec)?;
    let params = spec
        .agent_params
        .get(args.id)
        .with_context(|| format!("agent {} is not in a team of {}", args.id, spec.agents))?
        .clone();
    let bundle =
        files::resolve(&spec.map).with_context(|| format!("loading map `{}`", spec.map))?;
    let graph = &bundle.graph;
    let ctx = PatrolContext::new(graph, &spec.edge_cost_steps, spec.agents)
        .context("building the patrol context")?;
    if let Some(cycle) = &spec.cgg_cycle {
        let cycle: Vec<usize> = cycle.iter().map(|&v| v as usize).collect();
        let walk = CggWalk::from_cycle(graph, &spec.edge_cost_steps, &cycle)
            .context("the launch spec's CGG walk")?;
        ctx.give_cgg_walk(walk);
    }
    let agent = Agent::new(&ctx, params).context("creating the agent")?;

    let cfg = make_swarm_config(&args.prefix, spec.agents)?;
    let qos = SwarmQos::for_swarm(spec.agents, graph.node_count(), spec.report_window as usize);
    let mut ep = IoxEndpoint::new(&cfg, &format!("agent-{}", args.id))
        .map_err(|e| with_fd_note(e.into()))?;
    let down = ep
        .add_link(&names::down(args.id), LinkRole::Receive, &qos.down)
        .map_err(|e| with_fd_note(e.into()))?;
    let up = ep
        .add_link(names::UP, LinkRole::Send, &qos.up)
        .map_err(|e| with_fd_note(e.into()))?;
    let mut refusals_file = None;
    let zenoh = match &args.zenoh_config {
        Some(_) if !spec.realtime() => {
            bail!("--zenoh-config needs a realtime launch spec (the peers run free on rovers)")
        }
        Some(path) => {
            let ep = peer_endpoint(path, args.id, spec.agents)?;
            refusals_file = args
                .state_dir
                .as_ref()
                .map(|dir| dir.join(format!("agent-{}.refusals.csv", args.id)));
            if let Some(file) = &refusals_file {
                watch_refusals(file.clone());
            }
            Some(ep)
        }
        None => None,
    };
    let gbp = if spec.realtime() && zenoh.is_none() {
        Some(ep.add_link(names::GBP, LinkRole::Both, &qos.gbp)?)
    } else {
        None
    };
    let shell = AgentShell::new(
        agent,
        ShellLinks { down, up, gbp },
        ShellOptions {
            run_id: spec.run_id,
            poll: Duration::from_millis(200),
        },
    );
    let mut shell = match &args.state_dir {
        Some(dir) => with_journal(shell, dir, spec.run_id, args.fsync)?,
        None => shell,
    };
    if let Some(path) = &args.zenoh_config
        && let Some(seal) = peer_seal(path, args.id, spec.agents, spec.run_id)?
    {
        shell = shell.with_peer_seal(seal);
    }
    let mut alive = || supervise::parent_alive(parent);
    let exit = match zenoh {
        None => {
            let mut transport = ep.transport()?;
            shell.run(&mut transport, &mut alive, &mut supervise::resource_usage)?
        }
        #[cfg(feature = "zenoh")]
        Some(mut peers) => {
            let peer_gbp = peers.add_link(names::GBP, LinkRole::Both)?;
            let mut split =
                swarmrank_protocol::transport::split::Split::new(ep.transport()?, peers.start()?);
            // The shell's links, renumbered: down and up on iceoryx2, gbp on zenoh.
            let down = split.primary_link(down);
            let up = split.primary_link(up);
            let gbp = split.secondary_link(peer_gbp);
            shell.relink(ShellLinks {
                down,
                up,
                gbp: Some(gbp),
            });
            shell.run(&mut split, &mut alive, &mut supervise::resource_usage)?
        }
        #[cfg(not(feature = "zenoh"))]
        Some(never) => match never {},
    };
    if let Some(file) = &refusals_file {
        write_refusals(file);
    }
    Ok(exit)
}

fn main() -> ExitCode {
    if let Some(checked) = check_peers_mode() {
        return match checked {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("{}", swarmrank_agent::error_text::describe(e.as_ref()));
                ExitCode::FAILURE
            }
        };
    }
    match run() {
        Ok(ShellExit::Stopped | ShellExit::Signal) => ExitCode::SUCCESS,
        Ok(ShellExit::ParentGone) => {
            eprintln!("swarmrank-agent: parent gone, exiting");
            ExitCode::from(3)
        }
        Err(e) => {
            eprintln!(
                "swarmrank-agent: error: {}",
                swarmrank_agent::error_text::describe(e.as_ref())
            );
            ExitCode::FAILURE
        }
    }
}
