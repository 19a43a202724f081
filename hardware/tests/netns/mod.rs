//! A test's own emulated network: a hub namespace holding a Linux bridge, and one namespace
//! per rover joined to it by a veth pair, with the rover's address (`10.77.0.<r+1>/24`) only
//! inside its namespace and its loopback up. Nothing is made in the host's namespace. Every
//! name starts with the test's prefix; [`Topology`] deletes what it made on drop (also on
//! panic), and [`leftovers`] checks that nothing of a prefix is left — also namespaces that
//! `ip netns del` unnamed but a process or socket still holds.

#![allow(dead_code)]

pub mod enter;

use std::net::Ipv4Addr;
use std::os::unix::fs::MetadataExt;
use std::process::Command;

/// Why a machine cannot run the namespace test (the test skips, or fails under CI).
#[derive(Debug)]
pub struct Unavailable(pub String);

/// Runs `ip ARGS`; the error names the command and what it said.
pub fn ip(args: &[&str]) -> Result<String, String> {
    run("ip", args)
}

fn run(program: &str, args: &[&str]) -> Result<String, String> {
    let out = Command::new(program)
        .args(args)
        .output()
        .map_err(|e| format!("{program} {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "{program} {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The namespaces of one test.
pub struct Topology {
    pub prefix: String,
    pub rovers: usize,
    /// Namespaces made so far (deleted in reverse on drop), with their nsfs inodes.
    made: Vec<(String, u64)>,
}

impl Topology {
    pub fn hub(&self) -> String {
        format!("{}-hub", self.prefix)
    }

    pub fn rover(&self, r: usize) -> String {
        format!("{}-r{r}", self.prefix)
    }

    /// Rover `r`'s address, only inside its namespace.
    pub fn addr(r: usize) -> Ipv4Addr {
        Ipv4Addr::new(10, 77, 0, r as u8 + 1)
    }

    /// The nsfs inodes of every namespace made (to look for holders after deletion).
    pub fn inodes(&self) -> Vec<u64> {
        self.made.iter().map(|(_, ino)| *ino).collect()
    }

    /// Makes the hub and `rovers` rover namespaces. Not being root, a missing `ip` or a
    /// kernel refusing namespaces is [`Unavailable`]; a later step failing is a test failure.
    pub fn create(prefix: &str, rovers: usize) -> Result<Topology, Unavailable> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err(Unavailable(
                "not root (network namespaces need CAP_SYS_ADMIN)".into(),
            ));
        }
        let mut t = Topology {
            prefix: prefix.to_string(),
            rovers,
            made: Vec::new(),
        };
        let hub = t.hub();
        t.add_ns(&hub).map_err(Unavailable)?;
        let step = |args: &[&str]| ip(args).unwrap_or_else(|e| panic!("{e}"));
        step(&["-n", &hub, "link", "add", "br0", "type", "bridge"]);
        step(&["-n", &hub, "link", "set", "br0", "up"]);
        for r in 0..rovers {
            let ns = t.rover(r);
            t.add_ns(&ns).unwrap_or_else(|e| panic!("{e}"));
            let hub_end = format!("r{r}");
            let peer = ["peer", "name", "eth0", "netns", ns.as_str()];
            let mut add = vec!["-n", &hub, "link", "add", &hub_end, "type", "veth"];
            add.extend(peer);
            step(&add);
            step(&["-n", &hub, "link", "set", &hub_end, "master", "br0", "up"]);
            let cidr = format!("{}/24", Self::addr(r));
            step(&["-n", &ns, "addr", "add", &cidr, "dev", "eth0"]);
            step(&["-n", &ns, "link", "set", "eth0", "up"]);
            step(&["-n", &ns, "link", "set", "lo", "up"]);
        }
        Ok(t)
    }

    fn add_ns(&mut self, name: &str) -> Result<(), String> {
        ip(&["netns", "add", name])?;
        let ino = std::fs::metadata(enter::ns_path(name))
            .map_err(|e| format!("{}: {e}", enter::ns_path(name).display()))?
            .ino();
        self.made.push((name.to_string(), ino));
        Ok(())
    }

    /// Whether `tc … netem` works in rover 0's namespace (Err: what tc said).
    pub fn netem_probe(&self) -> Result<(), String> {
        let ns = self.rover(0);
        let tc = |args: &[&str]| {
            let mut a = vec!["netns", "exec", ns.as_str(), "tc"];
            a.extend(args);
            ip(&a)
        };
        tc(&[
            "qdisc", "add", "dev", "eth0", "root", "netem", "delay", "1ms",
        ])?;
        tc(&["qdisc", "del", "dev", "eth0", "root"]).map(|_| ())
    }

    /// Shapes every rover's egress with netem (after a successful [`Topology::netem_probe`]).
    pub fn netem_apply(&self, delay_ms: u64, jitter_ms: u64, loss_pct: f64) -> Result<(), String> {
        for r in 0..self.rovers {
            let ns = self.rover(r);
            let (d, j, l) = (
                format!("{delay_ms}ms"),
                format!("{jitter_ms}ms"),
                format!("{loss_pct}%"),
            );
            ip(&[
                "netns", "exec", &ns, "tc", "qdisc", "add", "dev", "eth0", "root", "netem",
                "delay", &d, &j, "loss", &l,
            ])?;
        }
        Ok(())
    }
}

impl Drop for Topology {
    fn drop(&mut self) {
        // Deleting a namespace deletes its interfaces, so the veth pairs and the bridge go too.
        for (name, _) in self.made.drain(..).rev() {
            let _ = ip(&["netns", "del", &name]);
        }
    }
}

/// What is left of prefix `prefix`: named namespaces, interfaces in the host's namespace,
/// and processes (or threads) still inside one of the namespaces with these nsfs `inodes`.
pub fn leftovers(prefix: &str, inodes: &[u64]) -> Vec<String> {
    let mut out = Vec::new();
    if let Ok(list) = ip(&["netns", "list"]) {
        for line in list.lines() {
            if line.starts_with(prefix) {
                out.push(format!("namespace {line}"));
            }
        }
    }
    if let Ok(links) = ip(&["-o", "link", "show"]) {
        for line in links.lines().filter(|l| l.contains(prefix)) {
            out.push(format!("host interface {line}"));
        }
    }
    let marks: Vec<String> = inodes.iter().map(|i| format!("net:[{i}]")).collect();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let pid = e.file_name().to_string_lossy().into_owned();
        if !pid.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let tasks = std::fs::read_dir(e.path().join("task"))
            .into_iter()
            .flatten()
            .flatten();
        for t in tasks {
            if let Ok(link) = std::fs::read_link(t.path().join("ns/net")) {
                let link = link.to_string_lossy().into_owned();
                if marks.contains(&link) {
                    out.push(format!(
                        "task {pid}/{} in {link}",
                        t.file_name().to_string_lossy()
                    ));
                }
            }
        }
    }
    out
}
