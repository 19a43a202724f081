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
        "{} missing: build it with `cargo build --release -p swarmrank-protocol --bins` (the \
         same profile as this test)",
        p.display()
    );
    p
}

/// A process that runs (not a zombie), and the running children of a process.
pub use swarmrank_protocol::transport::supervise::{
    process_running as alive, running_children as children_of,
};

pub fn signal(pid: u32, sig: i32) {
    swarmrank_protocol::transport::supervise::signal(pid, sig);
}
