//! The discrete grid world robots move on: an occupancy image down-sampled to robot-sized cells,
//! patrol nodes snapped onto free cells, per-node BFS distance fields, and the multi-agent step
//! (one robot per cell, 8-neighbour moves without corner cutting).
//!
//! Entry point: [`GridWorld::build`] from a patrol graph and its (optional) occupancy image, then
//! [`GridWorld::place_agents`], [`GridWorld::set_target`] and [`GridWorld::step`].

pub mod ascii;
pub mod cell;
pub mod distance_field;
pub mod error;
pub mod movement;
pub mod placement;
pub mod raster;
pub mod snap;
pub mod world;

pub use cell::{Cell, Dir};
pub use distance_field::{DistanceFields, UNREACHABLE};
pub use error::GridError;
pub use movement::{AgentId, MoveConfig, Movement};
pub use placement::place_agents;
pub use raster::{CellRule, Grid};
pub use snap::{NodeSnap, check_reachable, snap_nodes};
pub use world::{GridConfig, GridWorld};
