//! Helpers of the multi-process tests: launch a swarm as real processes, find its children,
//! and clean up every process and shared-memory file a test started, even when it fails.
//!
//! Binaries: `swarmrank-launcher` (this crate's copy of the `swarmrank` CLI) is located with
//! `CARGO_BIN_EXE_…`, which cargo guarantees to have built. It finds `swarmrank-agent` and
//! `swarmrank-world` next to itself in the target directory; cargo builds those for the
//! integration tests of `swarmrank-protocol` and `swarmrank-sim-world`, so `cargo test
//! --workspace` always has them (`cargo build --release --workspace --bins` otherwise).
#![allow(dead_code)]

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use swarmrank_protocol::transport::supervise::{remove_shm_files, shm_files};

/// The in-process reference: `swarmrank run` with `args` into a fresh directory (what a
/// lockstep launch must reproduce byte for byte).
pub fn reference(args: &[&str]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    let status = Command::new(launcher())
        .arg("run")
        .arg("--out")
        .arg(dir.path())
        .arg("--no-picture")
        .args(args)
        .stdout(Stdio::null())
        .status()
        .expect("running swarmrank run");
    assert!(status.success(), "swarmrank run {args:?} failed");
    dir
}

pub fn launcher() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_swarmrank-launcher"))
}

/// The directory with every binary of the workspace (the launcher's).
pub fn bin_dir() -> PathBuf {
    let dir = launcher()
        .parent()
        .expect("launcher has a directory")
        .to_path_buf();
    for name in ["swarmrank-agent", "swarmrank-world"] {
        assert!(
            dir.join(name).is_file(),
            "{} missing: run `cargo build --release --workspace --bins` (cargo test builds it \
             for the agent and sim-world integration tests)",
            dir.join(name).display()
        );
    }
    dir
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A prefix of this test process (`swarmrank_<pid>_t<n>_`), unique per call.
pub fn prefix() -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("swarmrank_{}_t{n}_", std::process::id())
}

/// A process that exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// `(pid, cmdline)` of every process whose parent is `parent`.
pub fn children_of(parent: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in rd.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let Some((_, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let ppid: Option<u32> = rest.split_whitespace().nth(1).and_then(|p| p.parse().ok());
        if ppid == Some(parent) && alive(pid) {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            out.push((pid, cmd));
        }
    }
    out.sort();
    out
}

pub fn kill(pid: u32, sig: i32) {
    swarmrank_protocol::transport::supervise::signal(pid, sig);
}

pub const SIGHUP: i32 = 1;
pub const SIGINT: i32 = 2;
pub const SIGQUIT: i32 = 3;
pub const SIGKILL: i32 = 9;
pub const SIGTERM: i32 = 15;

/// One `swarmrank launch` as a child process of the test, with its output directory.
pub struct Swarm {
    pub child: Child,
    pub prefix: String,
    pub out: OutDir,
    /// Every child of the coordinator ever seen (killed on drop if still alive).
    seen: RefCell<Vec<u32>>,
    status: Option<ExitStatus>,
}

/// A launch's `--out`: its own temporary folder (removed on drop), or one a test shares
/// between launches.
pub struct OutDir {
    _owned: Option<tempfile::TempDir>,
    path: PathBuf,
}

impl OutDir {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Swarm {
    /// Starts `launch` with `args` in its own prefix and output directory.
    pub fn launch(prefix: &str, args: &[&str]) -> Swarm {
        let dir = tempfile::tempdir().expect("temp dir");
        let out = OutDir {
            path: dir.path().to_path_buf(),
            _owned: Some(dir),
        };
        Swarm::launch_at(prefix, out, args)
    }

    /// Starts `launch` with `args` writing into `out` (the caller removes it).
    pub fn launch_into(prefix: &str, out: &Path, args: &[&str]) -> Swarm {
        let out = OutDir {
            path: out.to_path_buf(),
            _owned: None,
        };
        Swarm::launch_at(prefix, out, args)
    }

    /// Starts `launch` with `args` under an open-file limit of `limit` (`ulimit -n`), its
    /// stderr captured (read it with [`Swarm::stderr`]).
    pub fn launch_with_fd_limit(prefix: &str, limit: u32, args: &[&str]) -> Swarm {
        let dir = tempfile::tempdir().expect("temp dir");
        let out = OutDir {
            path: dir.path().join("out"),
            _owned: Some(dir),
        };
        let mut cmd = Command::new("sh");
        cmd.arg("-c")
            .arg("ulimit -n \"$0\" && exec \"$@\"")
            .arg(limit.to_string())
            .arg(launcher())
            .stderr(Stdio::piped());
        Swarm::spawn(cmd, prefix, out, args)
    }

    fn launch_at(prefix: &str, out: OutDir, args: &[&str]) -> Swarm {
        Swarm::spawn(Command::new(launcher()), prefix, out, args)
    }

    /// `cmd` (the launcher, or a wrapper that execs it) with the launch arguments.
    fn spawn(mut cmd: Command, prefix: &str, out: OutDir, args: &[&str]) -> Swarm {
        let child = cmd
            .arg("launch")
            .arg("--out")
            .arg(out.path())
            .args(["--iox-prefix", prefix, "--no-picture"])
            .arg("--bin-dir")
            .arg(bin_dir())
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .expect("starting swarmrank-launcher");
        Swarm {
            child,
            prefix: prefix.to_string(),
            out,
            seen: RefCell::new(Vec::new()),
            status: None,
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The coordinator's current children (remembered for cleanup).
    pub fn children(&self) -> Vec<(u32, String)> {
        let c = children_of(self.pid());
        let mut seen = self.seen.borrow_mut();
        for (pid, _) in &c {
            if !seen.contains(pid) {
                seen.push(*pid);
            }
        }
        c
    }

    /// Waits until `n` children run (world + agents); panics after `limit`.
    pub fn wait_for_children(&self, n: usize, limit: Duration) -> Vec<(u32, String)> {
        let deadline = Instant::now() + limit;
        loop {
            let c = self.children();
            if c.len() >= n {
                return c;
            }
            assert!(
                Instant::now() < deadline,
                "only {} of {n} children after {limit:?}",
                c.len()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The folder the coordinator writes into until the run is complete (its `--out`
    /// appears whole at the end: `.NAME.partial-PID` beside it).
    pub fn staging(&self) -> PathBuf {
        let out = self.out.path();
        let name = out.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        out.with_file_name(format!(".{name}.partial-{}", self.child.id()))
    }

    /// Waits until the run is stepping: the coordinator's buffered `trace.csv` has been
    /// flushed at least once (8 KiB of rows, a few dozen steps); panics after `limit`.
    pub fn wait_for_progress(&self, limit: Duration) {
        let deadline = Instant::now() + limit;
        let trace = self.staging().join("trace.csv");
        loop {
            let len = std::fs::metadata(&trace).map_or(0, |m| m.len());
            if len >= 8192 {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "the run made no progress within {limit:?}"
            );
            self.children();
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The pid of agent `id` among the children.
    pub fn agent_pid(&self, id: usize) -> Option<u32> {
        let tag = format!("--id {id}");
        self.children()
            .into_iter()
            .find(|(_, cmd)| cmd.contains("swarmrank-agent") && cmd.trim_end().ends_with(&tag))
            .map(|(p, _)| p)
    }

    /// Waits for the coordinator to exit; kills it and panics after `limit` (a hang).
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                self.status = Some(s);
                return s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("swarmrank launch did not finish within {limit:?}");
            }
            self.children();
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Everything the coordinator printed on stdout (after it exited).
    pub fn stdout(&mut self) -> String {
        use std::io::Read;
        let mut s = String::new();
        if let Some(o) = self.child.stdout.as_mut() {
            let _ = o.read_to_string(&mut s);
        }
        s
    }

    /// What the coordinator printed on stderr, if it was captured (after it exited).
    pub fn stderr(&mut self) -> String {
        use std::io::Read;
        let mut s = String::new();
        if let Some(e) = self.child.stderr.as_mut() {
            let _ = e.read_to_string(&mut s);
        }
        s
    }

    pub fn file(&self, name: &str) -> Vec<u8> {
        let p = self.out.path().join(name);
        std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
    }

    pub fn run_json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.file("run.json")).expect("run.json parses")
    }

    /// Every process this swarm started that is still alive.
    pub fn survivors(&self) -> Vec<u32> {
        self.children();
        self.seen
            .borrow()
            .iter()
            .copied()
            .filter(|p| alive(*p))
            .collect()
    }

    /// Waits (bounded) until no process of the swarm is alive; returns the survivors.
    pub fn await_no_survivors(&self, limit: Duration) -> Vec<u32> {
        let deadline = Instant::now() + limit;
        loop {
            let s: Vec<u32> = self
                .seen
                .borrow()
                .iter()
                .copied()
                .filter(|p| alive(*p))
                .collect();
            if s.is_empty() || Instant::now() > deadline {
                return s;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        if self.status.is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        for pid in self.seen.borrow().iter() {
            if alive(*pid) {
                kill(*pid, SIGKILL);
            }
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.seen.borrow().iter().any(|p| alive(*p)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        remove_shm_files(&self.prefix);
        let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("{}run", self.prefix)));
    }
}

/// Shared-memory files of `prefix` left after a launch ended: none, not even iceoryx2's
/// per-prefix management file (the coordinator removes the prefix once every process of the
/// run is reaped, and with it whatever a process killed mid-exit left).
pub fn leftover_shm(prefix: &str) -> Vec<String> {
    shm_files(prefix)
}

/// The output files that must match `swarmrank run` byte for byte.
/// `swarm`'s output files are the bytes of the in-process `reference` ([`SAME_BYTES`]), and
/// its run.json is the reference's beyond `runtime` and `launch`.
pub fn assert_same_files(swarm: &Swarm, reference: &tempfile::TempDir, what: &str) {
    for f in SAME_BYTES {
        let a = std::fs::read(reference.path().join(f)).expect("reference file");
        assert!(a == swarm.file(f), "{what}: {f} differs from `run`");
    }
    let a = comparable_run_json(&reference.path().join("run.json"));
    let b = comparable_run_json(&swarm.out.path().join("run.json"));
    assert_eq!(
        a, b,
        "{what}: run.json differs beyond `runtime` and `launch`"
    );
}

pub const SAME_BYTES: [&str; 5] = [
    "runs.csv",
    "series.csv",
    "calibration.csv",
    "trace.csv",
    "visits.csv",
];

/// run.json minus the fields that say how the run was executed (the ledger check stays: a
/// lockstep launch stops at the step `run` stops at, consensus included).
pub fn comparable_run_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let mut v: serde_json::Value = serde_json::from_slice(&text).expect("run.json parses");
    let obj = v.as_object_mut().expect("run.json is an object");
    obj.remove("runtime");
    obj.remove("launch");
    v
}
