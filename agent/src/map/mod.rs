//! Patrol maps: the patrol graph and the files it comes from (patrolling_sim `.graph`, `.yaml`,
//! `.pgm`, `initial_poses.txt`), plus the maps shipped inside the binary.
//!
//! Entry points: [`embedded::load`] for a shipped map, [`files::resolve`] for "a name or a path"
//! (command lines), [`PatrolGraph::pixel_of`] / [`MapMeta::pixel_of`] to place nodes on the
//! image, [`initial_poses::start_vertices`] for patrolling_sim's start vertices. The parsers
//! take text/bytes plus a source label and never panic; only [`files`] touches the disk.

pub mod bundle;
pub mod embedded;
pub mod error;
pub mod files;
pub mod fixtures;
pub mod generated;
pub mod graph_file;
pub mod initial_poses;
pub mod map_meta;
pub mod patrol_graph;
pub mod pgm;
mod text;

pub use bundle::MapBundle;
pub use error::{MapError, TextPos};
pub use graph_file::{GraphFormat, ParsedGraph, parse_graph};
pub use initial_poses::{InitialPoses, parse_initial_poses};
pub use map_meta::{MapMeta, PixelClass, parse_map_meta};
pub use patrol_graph::{Edge, EdgeId, MapFrame, Neighbour, Node, NodeId, PatrolGraph};
pub use pgm::{OccupancyImage, parse_pgm};
