//! Patrol maps: the patrol graph and the files it comes from (patrolling_sim `.graph`, `.yaml`,
//! `.pgm`), plus the maps shipped inside the binary.

pub mod map_meta;
pub mod patrol_graph;
pub mod pgm;

pub use map_meta::{MapMeta, PixelClass};
pub use patrol_graph::{Edge, EdgeId, MapFrame, Neighbour, Node, NodeId, PatrolGraph};
pub use pgm::OccupancyImage;
