//! What the emulated rover-swarm tests share (`rover_swarm`, on one host; `rover_netns`, one
//! network namespace per rover): the processes and their guard, the bridge and zenoh
//! configuration files, one emulated rover's mock rosbridge and fake XBee, and the checks on
//! the four trial folders at the end.

#![allow(dead_code)]

pub mod checks;
pub mod config;
pub mod emulated;
pub mod procs;
pub mod swarm;

pub const ROVERS: usize = 4;
pub const SIGMA_DB: f64 = 2.0;
pub const KAPPA: f64 = 0.001;
/// Every node measured at least this often before the swarm is stopped.
pub const VISITS_PER_NODE: usize = 3;
/// Lobby nodes the four rovers start next to.
pub const STARTS: [usize; ROVERS] = [0, 4, 8, 12];
/// The swarm key every rover's zenoh link is sealed with.
pub const SWARM_KEY_HEX: &str =
    "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n";
