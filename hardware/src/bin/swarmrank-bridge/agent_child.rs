//! The rover's `swarmrank-agent` as a supervised child of the bridge: spawned with the launch
//! spec, its id and the iceoryx2 prefix (and `--state-dir`, so it journals and replays its own
//! measurements across restarts, when the agent's `--capabilities` answer says so); restarted
//! with backoff ([`RestartPolicy`]) whenever it exits while the bridge runs; stopped at the
//! end (the bridge sends `Stop` first; SIGTERM, then SIGKILL after a grace). The agent gets a
//! parent-death signal, so it never outlives a killed bridge.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use swarmrank_hardware::bridge::{BridgeConfig, RestartPolicy};
use swarmrank_protocol::transport::supervise;

/// How to start the agent.
#[derive(Debug, Clone)]
pub struct AgentCommand {
    pub binary: PathBuf,
    pub spec: PathBuf,
    pub id: u32,
    pub prefix: String,
    /// Passed as `--state-dir` (only if the binary supports it).
    pub state_dir: Option<PathBuf>,
    /// Passed as `--peers` (zenoh peers file for the `gbp` link).
    pub peers: Option<PathBuf>,
}

/// `swarmrank-agent` next to the running executable, or `configured` if set.
pub fn locate_agent(configured: &str) -> Result<PathBuf> {
    let path = if configured.trim().is_empty() {
        std::env::current_exe()
            .context("locating the running swarmrank-bridge")?
            .parent()
            .context("swarmrank-bridge has no directory")?
            .join("swarmrank-agent")
    } else {
        PathBuf::from(configured)
    };
    if !path.is_file() {
        bail!(
            "agent binary {} not found (config key `agent.binary`; empty = next to swarmrank-bridge). \
             Build it with `cargo build --release -p swarmrank-protocol --bins` or scripts/build-rover.sh",
            path.display()
        );
    }
    Ok(path)
}

/// The agent's peers file, checked by the agent binary itself (`--check-peers`: the one
/// reader of peers files, which has zenoh; the bridge does not link it).
#[derive(Debug, Clone)]
pub struct Peers {
    /// Canonical path.
    pub path: PathBuf,
    /// How the links are protected: `tls`, `tls-no-name-check` or `insecure`.
    pub security: String,
    /// Whether the rover signs what it originates and checks what others relay: `on` (the
    /// default) or `off` (`[signing] enabled = false`).
    pub signing: String,
    /// What to warn about at start (an insecure setting, signing off).
    pub warnings: Vec<String>,
}

/// The agent binary of `config`, what it supports, and its peers file (canonical, checked)
/// if one is set: the checks `run` makes before starting and `check-config` makes without
/// starting.
pub fn agent_setup(config: &BridgeConfig) -> Result<(PathBuf, AgentOptions, Option<Peers>)> {
    let agent_bin = locate_agent(&config.agent.binary)?;
    let options = agent_options(&agent_bin)?;
    let peers = match config.agent.peers.trim() {
        "" => None,
        p if options.peers => {
            let path = std::fs::canonicalize(p)
                .with_context(|| format!("agent.peers = {p:?}: cannot find the peers file"))?;
            Some(check_peers(&agent_bin, &path, config)?)
        }
        p => bail!(
            "agent.peers = {p:?}, but {} was built without the zenoh transport (its \
             --capabilities answer lacks `zenoh`); build it with scripts/build-rover.sh --zenoh, \
             or leave agent.peers empty and use a shared swarm.prefix",
            agent_bin.display()
        ),
    };
    Ok((agent_bin, options, peers))
}

/// Asks `agent --check-peers` about `path` for this rover (see [`Peers`]); its refusal
/// (naming the file, the field and the reason) becomes the error.
fn check_peers(agent: &Path, path: &Path, config: &BridgeConfig) -> Result<Peers> {
    let out = Command::new(agent)
        .arg("--check-peers")
        .arg(path)
        .args(["--id", &config.patrol.robot.to_string()])
        .args(["--team", &config.swarm.size.to_string()])
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("running {} --check-peers", agent.display()))?;
    if !out.status.success() {
        bail!(
            "agent.peers = {:?}: refused: {}",
            path.display().to_string(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut security = None;
    let mut signing = None;
    let mut warnings = Vec::new();
    for line in text.lines() {
        if let Some(s) = line.strip_prefix("security ") {
            security = Some(s.trim().to_string());
        } else if let Some(s) = line.strip_prefix("signing ") {
            signing = Some(s.trim().to_string());
        } else if let Some(w) = line.strip_prefix("warning ") {
            warnings.push(w.trim().to_string());
        }
    }
    Ok(Peers {
        path: path.to_path_buf(),
        security: security.with_context(|| {
            format!("{} --check-peers said no `security` line", agent.display())
        })?,
        signing: signing.with_context(|| {
            format!(
                "{} --check-peers said no `signing` line (an agent older than this bridge?)",
                agent.display()
            )
        })?,
        warnings,
    })
}

/// What the agent binary supports, from its `--capabilities` answer (one word a line).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AgentOptions {
    /// `--state-dir` (a journal across restarts).
    pub state_dir: bool,
    /// The zenoh transport (`--peers`).
    pub peers: bool,
}

/// Asks the agent binary what it supports; an agent that cannot answer (too old, or not a
/// `swarmrank-agent`) is refused with a clear error, not started and restarted in a loop.
pub fn agent_options(binary: &Path) -> Result<AgentOptions> {
    let out = Command::new(binary)
        .arg("--capabilities")
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .with_context(|| format!("running {} --capabilities", binary.display()))?;
    if !out.status.success() {
        bail!(
            "{} does not answer --capabilities ({}): it is not a swarmrank-agent of this \
             version; rebuild it with scripts/build-rover.sh",
            binary.display(),
            out.status
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let has = |c: &str| text.lines().any(|l| l.trim() == c);
    Ok(AgentOptions {
        state_dir: has("state-dir"),
        peers: has("zenoh"),
    })
}

/// What [`AgentChild::poll`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChildEvent {
    Started {
        pid: u32,
    },
    /// The child exited; it is restarted after `restart_in_ms` (`None`: the bridge is shutting
    /// down and it stays dead).
    Died {
        pid: u32,
        code: Option<i32>,
        restart_in_ms: Option<u64>,
    },
}

/// The supervised child.
pub struct AgentChild {
    cmd: AgentCommand,
    child: Option<(Child, Instant)>,
    policy: RestartPolicy,
    restart_at: Option<Instant>,
    /// Shutting down: a child that exits now is not restarted (a Ctrl-C to the whole process
    /// group stops the agent too), and its exit code is kept for [`AgentChild::stop`].
    shutting_down: bool,
    exit_code: Option<i32>,
}

impl AgentChild {
    pub fn new(cmd: AgentCommand, policy: RestartPolicy) -> Self {
        AgentChild {
            cmd,
            child: None,
            policy,
            restart_at: Some(Instant::now()),
            shutting_down: false,
            exit_code: None,
        }
    }

    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|(c, _)| c.id())
    }

    pub fn restarts(&self) -> u64 {
        self.policy.restarts()
    }

    fn spawn(&mut self) -> Result<u32> {
        let c = &self.cmd;
        let mut command = Command::new(&c.binary);
        command
            .arg("--spec")
            .arg(&c.spec)
            .args(["--id", &c.id.to_string(), "--prefix", &c.prefix])
            .args(["--parent", &std::process::id().to_string()])
            .stdin(Stdio::null());
        if let Some(dir) = &c.state_dir {
            command.arg("--state-dir").arg(dir);
        }
        if let Some(peers) = &c.peers {
            command.arg("--peers").arg(peers);
        }
        let child = command
            .spawn()
            .with_context(|| format!("starting {}", c.binary.display()))?;
        let pid = child.id();
        self.child = Some((child, Instant::now()));
        Ok(pid)
    }

    /// From now on a child that exits stays dead: the bridge is shutting down.
    pub fn hold_restarts(&mut self) {
        self.shutting_down = true;
        self.restart_at = None;
    }

    /// Reaps a dead child and (re)starts one when due.
    pub fn poll(&mut self) -> Result<Option<ChildEvent>> {
        if let Some((child, since)) = &mut self.child
            && let Some(status) = child.try_wait().context("waiting for the agent")?
        {
            let pid = child.id();
            let ran = since.elapsed().as_millis() as u64;
            self.child = None;
            // The stop flag is read here too, not only at the loop's top: a Ctrl-C to the
            // process group reaches the agent and the bridge together, and the agent's death
            // may be reaped before the loop has seen the bridge's own signal.
            if self.shutting_down || supervise::stop_requested() {
                self.hold_restarts();
                self.exit_code = status.code();
                return Ok(Some(ChildEvent::Died {
                    pid,
                    code: status.code(),
                    restart_in_ms: None,
                }));
            }
            let delay = self.policy.on_death(ran);
            self.restart_at = Some(Instant::now() + Duration::from_millis(delay));
            return Ok(Some(ChildEvent::Died {
                pid,
                code: status.code(),
                restart_in_ms: Some(delay),
            }));
        }
        if self.child.is_none() && self.restart_at.is_some_and(|t| Instant::now() >= t) {
            self.restart_at = None;
            let pid = self.spawn()?;
            return Ok(Some(ChildEvent::Started { pid }));
        }
        Ok(None)
    }

    /// Waits up to `grace` for the child to exit by itself (after `Stop`), then SIGTERM and
    /// another `grace`, then SIGKILL; always reaps. Returns the exit code if it had one (also
    /// when it already exited during the shutdown).
    pub fn stop(&mut self, grace: Duration) -> Option<i32> {
        self.hold_restarts();
        let Some((mut child, _)) = self.child.take() else {
            return self.exit_code;
        };
        let wait = |child: &mut Child, d: Duration| {
            let deadline = Instant::now() + d;
            loop {
                match child.try_wait() {
                    Ok(Some(s)) => return Some(s),
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(10))
                    }
                    _ => return None,
                }
            }
        };
        if let Some(s) = wait(&mut child, grace) {
            return s.code();
        }
        supervise::signal(child.id(), libc_sigterm());
        if let Some(s) = wait(&mut child, grace) {
            return s.code();
        }
        let _ = child.kill();
        child.wait().ok().and_then(|s| s.code())
    }
}

impl Drop for AgentChild {
    fn drop(&mut self) {
        if let Some((mut child, _)) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// SIGTERM's number on Linux (the protocol's supervise helpers take raw signal numbers).
fn libc_sigterm() -> i32 {
    15
}
