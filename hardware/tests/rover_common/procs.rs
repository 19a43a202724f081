//! The bridge and agent binaries, and the /proc look-ups the tests use to find the agents a
//! bridge started and to check that none survived.

use std::path::PathBuf;

pub fn bridge_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_swarmrank-bridge"))
}

pub fn agent_bin() -> PathBuf {
    let p = bridge_bin()
        .parent()
        .expect("bridge has a directory")
        .join("swarmrank-agent");
    assert!(
        p.is_file(),
        "{} missing: build it with `cargo build --release -p swarmrank-agent --bins` (the \
         same profile as this test)",
        p.display()
    );
    p
}

/// A process that exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|s| s != "Z" && s != "X")
    })
}

/// Live children of `parent`.
pub fn children_of(parent: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, r)| r.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) && alive(pid) {
            out.push(pid);
        }
    }
    out
}

pub fn signal(pid: u32, sig: i32) {
    swarmrank_agent::transport::supervise::signal(pid, sig);
}
