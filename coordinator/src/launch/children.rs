//! The child processes of a launch: spawning, watching, stopping, reaping.
//!
//! Children run in their own process group (a Ctrl-C at the terminal reaches only the
//! coordinator, which then stops them in order), get a parent-death signal (they exit if the
//! coordinator is SIGKILLed) and are killed by [`Children`]'s `Drop` if anything goes wrong,
//! so no code path of the coordinator leaves a process behind.

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use swarmrank_protocol::transport::supervise;

/// Which process a child is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    World,
    Agent(u16),
}

pub struct ChildProc {
    pub role: Role,
    pub pid: u32,
    child: Child,
    pub status: Option<ExitStatus>,
    /// Whether the coordinator was still expecting it to run when it exited.
    pub exited_unexpectedly: bool,
}

/// How an exit status reads in run.json.
pub fn describe(status: Option<ExitStatus>) -> String {
    match status {
        None => "running".into(),
        Some(s) => match (s.code(), s.signal()) {
            (Some(c), _) => format!("exit {c}"),
            (None, Some(sig)) => format!("signal {sig}"),
            _ => "unknown".into(),
        },
    }
}

/// Where the `swarmrank-agent` and `swarmrank-world` executables are: `--bin-dir`, else
/// `$SWARMRANK_BIN_DIR`, else the directory of the running executable (cargo puts every
/// binary of the workspace into one target directory).
pub fn locate(name: &str, bin_dir: Option<&Path>) -> Result<PathBuf> {
    let dir = match bin_dir {
        Some(d) => d.to_path_buf(),
        None => match std::env::var_os("SWARMRANK_BIN_DIR") {
            Some(d) => PathBuf::from(d),
            None => std::env::current_exe()
                .context("locating the running executable")?
                .parent()
                .context("the running executable has no directory")?
                .to_path_buf(),
        },
    };
    let path = dir.join(name);
    if !path.is_file() {
        bail!(
            "`{}` not found; build it with `cargo build --release --workspace --bins` or pass --bin-dir",
            path.display()
        );
    }
    Ok(path)
}

#[derive(Default)]
pub struct Children {
    pub procs: Vec<ChildProc>,
}

impl Children {
    pub fn spawn(&mut self, role: Role, exe: &Path, args: &[String]) -> Result<u32> {
        let child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        let pid = child.id();
        self.procs.push(ChildProc {
            role,
            pid,
            child,
            status: None,
            exited_unexpectedly: false,
        });
        Ok(pid)
    }

    /// Reaps children that exited; returns the roles that exited now.
    pub fn poll(&mut self, expecting_exit: bool) -> Vec<Role> {
        let mut out = Vec::new();
        for p in &mut self.procs {
            if p.status.is_some() {
                continue;
            }
            if let Ok(Some(s)) = p.child.try_wait() {
                p.status = Some(s);
                p.exited_unexpectedly = !expecting_exit;
                out.push(p.role);
            }
        }
        out
    }

    pub fn running(&self) -> usize {
        self.procs.iter().filter(|p| p.status.is_none()).count()
    }

    /// The latest process of `role` (a restarted agent has earlier ones).
    pub fn get(&self, role: Role) -> Option<&ChildProc> {
        self.procs.iter().rev().find(|p| p.role == role)
    }

    /// Whether the latest process of `role` still runs.
    pub fn running_role(&self, role: Role) -> bool {
        self.get(role).is_some_and(|p| p.status.is_none())
    }

    /// Pids of the earlier processes of `role`, oldest first.
    pub fn earlier_pids(&self, role: Role) -> Vec<u32> {
        let mut pids: Vec<u32> = self
            .procs
            .iter()
            .filter(|p| p.role == role)
            .map(|p| p.pid)
            .collect();
        pids.pop();
        pids
    }

    /// Sends `sig` to the running process of `role`; false if there is none.
    pub fn signal_role(&self, role: Role, sig: i32) -> bool {
        self.get(role)
            .filter(|p| p.status.is_none())
            .is_some_and(|p| supervise::signal(p.pid, sig))
    }

    /// SIGKILLs the running process of `role` and reaps it (a planned kill: not reported by
    /// [`Children::poll`]); false if none ran.
    pub fn kill_now(&mut self, role: Role) -> bool {
        let Some(p) = self
            .procs
            .iter_mut()
            .rev()
            .find(|p| p.role == role && p.status.is_none())
        else {
            return false;
        };
        let _ = p.child.kill();
        p.status = p.child.wait().ok();
        true
    }

    pub fn signal_all(&self, sig: i32) {
        for p in self.procs.iter().filter(|p| p.status.is_none()) {
            supervise::signal(p.pid, sig);
        }
    }

    /// Waits for every child to exit while they keep exiting (at most `grace` without one
    /// leaving), then SIGTERMs the rest and waits the same way, then SIGKILLs whatever still
    /// runs. Every child is reaped on return.
    ///
    /// The wait follows progress rather than a fixed deadline: hundreds of agents leaving at
    /// once on two loaded cores take seconds to drop their iceoryx2 nodes, and a SIGKILL in
    /// the middle of that leaves shared-memory files no dead-node cleanup finds. A process
    /// that hangs still gets only `grace` per phase.
    pub fn stop_all(&mut self, grace: Duration) {
        self.wait_while_leaving(grace);
        if self.running() > 0 {
            // A stopped process does not act on SIGTERM until it is continued.
            self.signal_all(libc_sig::CONT);
            self.signal_all(libc_sig::TERM);
            self.wait_while_leaving(grace);
        }
        for p in self.procs.iter_mut().filter(|p| p.status.is_none()) {
            let _ = p.child.kill();
            p.status = p.child.wait().ok();
        }
    }

    /// Reaps exiting children until none is left or `grace` passes with none exiting.
    fn wait_while_leaving(&mut self, grace: Duration) {
        let mut running = self.running();
        let mut deadline = Instant::now() + grace;
        while running > 0 && Instant::now() < deadline {
            self.poll(true);
            std::thread::sleep(Duration::from_millis(5));
            let now_running = self.running();
            if now_running < running {
                running = now_running;
                deadline = Instant::now() + grace;
            }
        }
    }

    /// Whether every child has exited and been reaped.
    pub fn all_reaped(&self) -> bool {
        self.running() == 0
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for p in self.procs.iter_mut().filter(|p| p.status.is_none()) {
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
    }
}

/// Signal numbers without a libc dependency in this crate.
pub mod libc_sig {
    pub const TERM: i32 = 15;
    pub const KILL: i32 = 9;
    /// Linux numbers (x86-64 and aarch64).
    pub const STOP: i32 = 19;
    pub const CONT: i32 = 18;
}
