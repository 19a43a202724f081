//! What swarmrank's processes say to each other and how.
//!
//! The agent crate is the pure core; this crate owns everything between processes:
//! * [`frames`]: the link protocol, one module per direction (world ↔ agent, world ↔
//!   coordinator, the telemetry carried inside both), with its version and framing;
//! * [`launch_spec`]: what a spawned process is told at start-up, and [`world_plan`]: what the
//!   world process is told besides (the channel model, the fault plan, the settle rule);
//! * the data those frames and the plan name, which the world also uses: [`channel_stats`],
//!   [`comms`] (the `[comms]` table), [`faults`] (fault specs, the `--fault` flags and their
//!   seeded plan; no runtime state) and [`holders`] (who must hold each ledger entry, the
//!   settle rule);
//! * [`transport`]: the `Transport` trait and its backends (memory and split always, iceoryx2
//!   behind feature `ipc`, zenoh behind feature `zenoh`) and the swarm key;
//! * [`contact`]: how a world contacts one agent process (the hello gate, the re-sent visit
//!   matched by step, the first visit of an incarnation), shared by the world core and the
//!   rover bridge;
//! * `provenance` (feature `zenoh`): each robot's own signature on the data others relay
//!   for it, between rovers;
//! * [`key_hex`]: the hex text of every key file (the swarm key, signing keys);
//! * [`setting_file`]: the error of a file a setting names (certificates, keys), naming both;
//! * [`log_style`]: colour in log lines only for a terminal (and never with `NO_COLOR`);
//! * [`table_chunks`]: how a statistics table travels in frames;
//! * [`agent_process`]: the agent process's loop around the core's `AgentHost`, and
//!   [`swarm_view`]: the swarm as the coordinator sees it through telemetry.
//!
//! The binaries `swarmrank-agent` (feature `ipc`) and `swarmrank-certs` (feature `zenoh`) live
//! here. The dependency graph is one way: agent ← protocol ← sim-world ← coordinator.

pub mod agent_process;
pub mod channel_stats;
pub mod comms;
pub mod contact;
pub mod faults;
pub mod frames;
pub mod holders;
pub mod key_hex;
pub mod launch_spec;
pub mod log_style;
#[cfg(feature = "zenoh")]
pub mod provenance;
pub mod setting_file;
pub mod swarm_view;
pub mod table_chunks;
pub mod transport;
pub mod world_plan;
