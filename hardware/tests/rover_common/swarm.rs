//! The emulated swarm's processes: every bridge (each starts its agent), the agents seen, and
//! the rovers' mocks; killed, reaped and removed on drop (also on failure). Also what the
//! tests poll while the rovers patrol, and the orderly stop that yields the bridges'
//! summaries.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use swarmrank_protocol::transport::supervise::{is_management_file, remove_shm_files, shm_files};

use super::emulated::EmulatedRover;
use super::procs::{alive, bridge_bin, children_of, signal};

pub struct Swarm {
    /// What every iceoryx2 file of the swarm starts with.
    pub prefix: String,
    /// The test's temp dir (rover `r`'s files in `r<r>/`).
    pub root: PathBuf,
    pub bridges: Vec<Child>,
    pub agents_seen: Vec<u32>,
    pub rovers: Vec<EmulatedRover>,
}

impl Swarm {
    pub fn new(prefix: &str, root: &Path) -> Swarm {
        remove_shm_files(prefix);
        Swarm {
            prefix: prefix.to_string(),
            root: root.to_path_buf(),
            bridges: Vec::new(),
            agents_seen: Vec::new(),
            rovers: Vec::new(),
        }
    }

    /// A plain command for the bridge binary (a test may wrap it, e.g. in a namespace).
    pub fn bridge_command() -> Command {
        Command::new(bridge_bin())
    }

    /// Starts `swarmrank-bridge run --config CFG` from `cmd` (the bridge binary), its log in
    /// `r<r>/bridge.log`, its summary on a pipe.
    pub fn spawn_bridge(&mut self, r: usize, cfg: &Path, mut cmd: Command) {
        let log = std::fs::File::create(self.root.join(format!("r{r}/bridge.log"))).unwrap();
        let child = cmd
            .args(["run", "--config"])
            .arg(cfg)
            .current_dir(&self.root)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .expect("starting swarmrank-bridge");
        self.bridges.push(child);
    }

    pub fn log(&self, r: usize) -> String {
        std::fs::read_to_string(self.root.join(format!("r{r}/bridge.log"))).unwrap_or_default()
    }

    /// Notes new agents and fails if a bridge exited. Only a child that already runs
    /// `swarmrank-agent --spec …` counts: not the bridge's short-lived probes at start
    /// (`--capabilities`, `--check-peers`), nor a child caught between fork and exec.
    pub fn poll(&mut self) {
        for b in &self.bridges {
            for pid in children_of(b.id()) {
                let agent = std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| {
                    let args: Vec<&[u8]> = c.split(|&b| b == 0).collect();
                    args.first()
                        .is_some_and(|a| a.ends_with(b"swarmrank-agent"))
                        && args.contains(&&b"--spec"[..])
                });
                if agent && !self.agents_seen.contains(&pid) {
                    self.agents_seen.push(pid);
                }
            }
        }
        for r in 0..self.bridges.len() {
            if let Ok(Some(status)) = self.bridges[r].try_wait() {
                panic!(
                    "bridge {r} exited early ({status}); its log: {}",
                    self.log(r)
                );
            }
        }
    }

    /// SIGTERM to every bridge at once (each stops its agent); their JSON summaries, after
    /// checking each exited cleanly, no agent survived and no shared memory is left.
    pub fn stop(&mut self) -> Vec<serde_json::Value> {
        for b in &self.bridges {
            signal(b.id(), 15);
        }
        let mut summaries = Vec::new();
        for r in 0..self.bridges.len() {
            let b = &mut self.bridges[r];
            let deadline = Instant::now() + Duration::from_secs(20);
            let status = loop {
                if let Some(s) = b.try_wait().expect("wait") {
                    break s;
                }
                assert!(Instant::now() < deadline, "bridge {r} ignored SIGTERM");
                std::thread::sleep(Duration::from_millis(20));
            };
            let mut out = String::new();
            if let Some(mut so) = b.stdout.take() {
                use std::io::Read;
                let _ = so.read_to_string(&mut out);
            }
            assert!(status.success(), "bridge {r}: {status}\n{}", self.log(r));
            let summary: serde_json::Value = serde_json::from_str(out.trim())
                .unwrap_or_else(|e| panic!("bridge {r}: {e}: {out}"));
            summaries.push(summary);
        }
        for &pid in &self.agents_seen {
            assert!(!alive(pid), "agent {pid} survived its bridge");
        }
        for rover in self.rovers.drain(..) {
            rover.stop();
        }
        let left: Vec<String> = shm_files(&self.prefix)
            .into_iter()
            .filter(|f| !is_management_file(f))
            .collect();
        assert!(left.is_empty(), "shared memory left behind: {left:?}");
        remove_shm_files(&self.prefix);
        summaries
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        for b in &mut self.bridges {
            let _ = b.kill();
            let _ = b.wait();
        }
        for &pid in &self.agents_seen {
            if alive(pid) {
                signal(pid, 9);
            }
        }
        for rover in self.rovers.drain(..) {
            rover.stop();
        }
        remove_shm_files(&self.prefix);
    }
}

/// (robot, node) of every complete line of every rover's `measurements.csv` so far.
pub fn measured_so_far(trials: &Path) -> Vec<(u32, usize)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(trials).into_iter().flatten().flatten() {
        let Ok(text) = std::fs::read_to_string(e.path().join("measurements.csv")) else {
            continue;
        };
        for line in text.split_inclusive('\n').skip(1) {
            let f: Vec<&str> = line.trim_end().split(',').collect();
            if line.ends_with('\n')
                && f.len() >= 3
                && let (Ok(r), Ok(n)) = (f[1].parse(), f[2].parse())
            {
                out.push((r, n));
            }
        }
    }
    out
}

/// Measurements so far per node.
pub fn per_node(trials: &Path, n: usize) -> Vec<usize> {
    let mut counts = vec![0usize; n];
    for (_, node) in measured_so_far(trials) {
        counts[node] += 1;
    }
    counts
}

/// Measurements so far by robot `robot`.
pub fn by_robot(trials: &Path, robot: u32) -> usize {
    measured_so_far(trials)
        .iter()
        .filter(|(r, _)| *r == robot)
        .count()
}
