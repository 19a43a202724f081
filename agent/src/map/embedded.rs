//! The maps compiled into the binary: the nine patrolling_sim maps and swarmrank's `lobby`.
//!
//! Graphs, yamls, `initial_poses.txt` and the patrolling_sim licence are always embedded (a few
//! kB). The PGM images (≈ 5 MB) only with the cargo feature `embedded-images` (on by default),
//! so a rover build can leave them out; without it [`MapBundle::image`] is `None`.
//!
//! Every map is stored as `agent/maps/<name>/<name>.{graph,yaml,pgm}`. The one upstream quirk:
//! `ctcv.yaml` names its image `ctcv_map.pgm`, which never existed; the image is `ctcv.pgm`.
//! The bundle then keeps the yaml's name in `meta.image` and says so in a warning.

use super::bundle::MapBundle;
use super::error::MapError;
use super::graph_file::{GraphFormat, parse_graph};
use super::initial_poses::{InitialPoses, parse_initial_poses};
use super::map_meta::parse_map_meta;
use super::pgm::parse_pgm;

/// Whether this build carries the occupancy images.
pub const IMAGES_EMBEDDED: bool = cfg!(feature = "embedded-images");

struct Embedded {
    name: &'static str,
    graph: &'static str,
    yaml: &'static str,
    image: Option<&'static [u8]>,
}

#[cfg(feature = "embedded-images")]
macro_rules! image {
    ($name:literal) => {
        Some(include_bytes!(concat!("../../maps/", $name, "/", $name, ".pgm")).as_slice())
    };
}
#[cfg(not(feature = "embedded-images"))]
macro_rules! image {
    ($name:literal) => {
        None
    };
}

macro_rules! map {
    ($name:literal) => {
        Embedded {
            name: $name,
            graph: include_str!(concat!("../../maps/", $name, "/", $name, ".graph")),
            yaml: include_str!(concat!("../../maps/", $name, "/", $name, ".yaml")),
            image: image!($name),
        }
    };
}

static MAPS: [Embedded; 10] = [
    map!("cumberland"),
    map!("grid"),
    map!("example"),
    map!("1r5"),
    map!("DIAG_labs"),
    map!("DIAG_floor1"),
    map!("broughton"),
    map!("ctcv"),
    map!("move_base_arena"),
    map!("lobby"),
];

static NAMES: [&str; 10] = [
    "cumberland",
    "grid",
    "example",
    "1r5",
    "DIAG_labs",
    "DIAG_floor1",
    "broughton",
    "ctcv",
    "move_base_arena",
    "lobby",
];

static LICENCE: &str = include_str!("../../maps/LICENSE-patrolling_sim");
static INITIAL_POSES: &str = include_str!("../../maps/initial_poses.txt");

/// Names of the embedded maps (cumberland first: the map of the paper's simulations).
pub fn names() -> &'static [&'static str] {
    &NAMES
}

/// Loads an embedded map by name (exact, else ASCII case-insensitive: `diag_labs` works).
pub fn load(name: &str) -> Result<MapBundle, MapError> {
    let map = MAPS
        .iter()
        .find(|m| m.name == name)
        .or_else(|| MAPS.iter().find(|m| m.name.eq_ignore_ascii_case(name)))
        .ok_or_else(|| unknown(name))?;
    let n = map.name;
    let label = |ext: &str| format!("embedded:{n}/{n}.{ext}");
    let parsed = parse_graph(map.graph, &label("graph"), GraphFormat::Current)?;
    let meta = parse_map_meta(map.yaml, &label("yaml"))?;
    let mut warnings = Vec::new();
    let image = match map.image {
        Some(bytes) => {
            let file = format!("{n}.pgm");
            if meta.image != file {
                warnings.push(format!(
                    "{}: names image {:?}, which does not exist; using {file:?}",
                    label("yaml"),
                    meta.image
                ));
            }
            Some(parse_pgm(bytes, &label("pgm"))?)
        }
        None => None,
    };
    Ok(MapBundle::assemble(n, parsed, meta, image, warnings))
}

/// The error for a name that is not embedded, listing the embedded names.
pub(crate) fn unknown(name: &str) -> MapError {
    MapError::UnknownMap {
        name: name.to_owned(),
        known: NAMES.join(", "),
    }
}

/// patrolling_sim's BSD licence, to ship with the nine upstream maps.
pub fn licence() -> &'static str {
    LICENCE
}

/// The raw text of patrolling_sim's `initial_poses.txt`.
pub fn initial_poses_text() -> &'static str {
    INITIAL_POSES
}

/// The parsed start-position table (cheap: 3.5 kB of text).
pub fn initial_poses() -> Result<InitialPoses, MapError> {
    parse_initial_poses(INITIAL_POSES, "embedded:initial_poses.txt")
}
