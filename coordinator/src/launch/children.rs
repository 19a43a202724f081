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
use swarmrank_agent::transport::supervise;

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

    pub fn get(&self, role: Role) -> Option<&ChildProc> {
        self.procs.iter().find(|p| p.role == role)
    }

    pub fn signal_all(&self, sig: i32) {
        for p in self.procs.iter().filter(|p| p.status.is_none()) {
            supervise::signal(p.pid, sig);
        }
    }

    /// Waits up to `grace` for every child to exit, then SIGTERMs the rest, then SIGKILLs
    /// whatever still runs after another `grace`. Every child is reaped on return.
    pub fn stop_all(&mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        while self.running() > 0 && Instant::now() < deadline {
            self.poll(true);
            std::thread::sleep(Duration::from_millis(5));
        }
        if self.running() > 0 {
            self.signal_all(libc_sig::TERM);
            let deadline = Instant::now() + grace;
            while self.running() > 0 && Instant::now() < deadline {
                self.poll(true);
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        for p in self.procs.iter_mut().filter(|p| p.status.is_none()) {
            let _ = p.child.kill();
            p.status = p.child.wait().ok();
        }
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
}
