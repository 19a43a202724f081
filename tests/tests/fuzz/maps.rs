//! Generators and checks for the map parsers: `.graph` text, map `.yaml`, `.pgm` bytes and
//! `initial_poses.txt`.

use proptest::prelude::*;
use proptest::sample::select;
use swarmrank_agent::map::graph_file::stem_of;
use swarmrank_agent::map::{
    GraphFormat, MapError, MapMeta, OccupancyImage, ParsedGraph, PatrolGraph, embedded,
};

use super::mutate::{
    ByteEdit, apply_byte_edits, byte_edit, mutated_bytes, mutated_text, mutated_tokens, random_text,
};

pub const GRAPH_FILE: &str = "fuzz/map.graph";
pub const YAML_FILE: &str = "fuzz/map.yaml";
pub const PGM_FILE: &str = "fuzz/map.pgm";
pub const POSES_FILE: &str = "fuzz/initial_poses.txt";

pub const LOBBY_GRAPH: &str = include_str!("../../../agent/maps/lobby/lobby.graph");
pub const GRID_GRAPH: &str = include_str!("../../../agent/maps/grid/grid.graph");
pub const EXAMPLE_GRAPH: &str = include_str!("../../../agent/maps/example/example.graph");
pub const ARENA_GRAPH: &str =
    include_str!("../../../agent/maps/move_base_arena/move_base_arena.graph");
pub const LEGACY_GRAPH: &str = include_str!("../../../agent/tests/data/DISlabs.graph");
pub const LOBBY_YAML: &str = include_str!("../../../agent/maps/lobby/lobby.yaml");
pub const CUMBERLAND_YAML: &str = include_str!("../../../agent/maps/cumberland/cumberland.yaml");
pub const LOBBY_PGM: &[u8] = include_bytes!("../../../agent/maps/lobby/lobby.pgm");

const DIRECTIONS: [&str; 8] = ["N", "NE", "E", "SE", "S", "SW", "W", "NW"];

/// A well-formed graph file of 1..8 vertices (either header format), with symmetric listings
/// and sometimes differing costs at the two ends.
fn generated_graph() -> impl Strategy<Value = String> {
    (
        1..8usize,
        prop::collection::vec(
            (
                0..8usize,
                0..8usize,
                0.0..200.0f64,
                0.0..200.0f64,
                any::<bool>(),
            ),
            0..14,
        ),
        prop::collection::vec((0.0..500.0f64, 0.0..500.0f64), 8),
        any::<bool>(),
        (1..2000u32, 1..2000u32, 0.001..1.0f64, -50.0..50.0f64),
        prop::collection::vec(select(&DIRECTIONS[..]), 28),
    )
        .prop_map(|(n, edges, xy, legacy, (w, h, res, off), dirs)| {
            let mut adj: Vec<Vec<String>> = vec![Vec::new(); n];
            let mut d = dirs.iter().cycle();
            for (a, b, c1, c2, same) in edges {
                let (a, b) = (a % n, b % n);
                if a == b {
                    continue;
                }
                let c2 = if same { c1 } else { c2 };
                adj[a].push(format!("{b} {} {c1}", d.next().unwrap()));
                adj[b].push(format!("{a} {} {c2}", d.next().unwrap()));
            }
            let mut s = if legacy {
                format!("{n} {w} {h} {res}\n")
            } else {
                format!("{n} {w} {h} {res} {off} {}\n", -off)
            };
            for (v, l) in adj.iter().enumerate() {
                let (x, y) = xy[v];
                s.push_str(&format!("\n{v}\n{x}\n{y}\n{}\n", l.len()));
                for e in l {
                    s.push_str(&e.replace(' ', "\n"));
                    s.push('\n');
                }
            }
            s
        })
}

const GRAPH_LINES: &[&str] = &[
    "0",
    "1 E 10",
    "0 W 10",
    "99 N 5",
    "-3",
    "1e308",
    "4294967296 4294967296",
    "18446744073709551615",
    "0 0 0 0",
];

pub fn graph_input() -> impl Strategy<Value = String> {
    let real = prop_oneof![
        Just(LOBBY_GRAPH.to_owned()),
        Just(GRID_GRAPH.to_owned()),
        Just(EXAMPLE_GRAPH.to_owned()),
        Just(ARENA_GRAPH.to_owned()),
        Just(LEGACY_GRAPH.to_owned()),
        generated_graph(),
    ];
    prop_oneof![
        1 => real.clone(),
        5 => real.clone().prop_flat_map(|g| mutated_tokens(g, 6)),
        2 => real.clone().prop_flat_map(|g| mutated_text(g, GRAPH_LINES, 6)),
        2 => real.prop_flat_map(|g| mutated_bytes(g.into_bytes(), 8))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => random_text(200),
    ]
}

/// What a parsed graph must satisfy whatever the file was.
pub fn check_graph(p: &ParsedGraph, file: &str) -> Result<(), String> {
    let g: &PatrolGraph = &p.graph;
    let n = g.node_count();
    if p.format == GraphFormat::Detect {
        return Err("format reported as Detect".into());
    }
    if g.name() != stem_of(file) {
        return Err(format!("graph named {:?}", g.name()));
    }
    if !(g.frame().resolution.is_finite() && g.frame().resolution > 0.0) {
        return Err(format!("resolution {}", g.frame().resolution));
    }
    for (i, node) in g.nodes().iter().enumerate() {
        if node.id != i {
            return Err(format!("node {i} has id {}", node.id));
        }
    }
    for (i, e) in g.edges().iter().enumerate() {
        if !(e.a < e.b && e.b < n && e.cost_px >= 0.0 && e.cost_px.is_finite()) {
            return Err(format!("bad edge {i}: {e:?}"));
        }
    }
    let mut degree_sum = 0;
    for v in 0..n {
        degree_sum += g.degree(v);
        for nb in g.neighbours(v) {
            if nb.node >= n || g.edge(nb.edge).other(v) != nb.node {
                return Err(format!("bad adjacency at {v}: {nb:?}"));
            }
        }
    }
    if degree_sum != 2 * g.edge_count() {
        return Err(format!(
            "degree sum {degree_sum} for {} edges",
            g.edge_count()
        ));
    }
    if g.components().len() != n {
        return Err("components() has the wrong length".into());
    }
    if let Some(w) = p.warnings.iter().find(|w| !w.contains(file)) {
        return Err(format!("warning without the file name: {w}"));
    }
    Ok(())
}

/// Every map error is a typed variant whose message names the source.
pub fn check_map_error(e: &MapError, file: &str) -> Result<(), String> {
    let msg = e.to_string();
    if msg.trim().is_empty() || !msg.contains(file) {
        return Err(format!("error {e:?} shows as {msg:?}"));
    }
    Ok(())
}

const YAML_LINES: &[&str] = &[
    "image: lobby.pgm",
    "image: \"\"",
    "image: 'x.pgm'",
    "resolution: 0",
    "resolution: -0.05",
    "resolution: 1e-320",
    "origin: [1.0, 2.0]",
    "origin: [nan, 0, 0]",
    "origin: [1, 2, 3, 4]",
    "origin: []",
    "negate: 1",
    "negate: true",
    "occupied_thresh: 1.5",
    "free_thresh: -0.1",
    "mode: trinary",
    "---",
    "# comment",
    "key",
    ":",
    "\u{feff}image: a.pgm",
];

pub fn yaml_input() -> impl Strategy<Value = String> {
    let real = prop_oneof![
        Just(LOBBY_YAML.to_owned()),
        Just(CUMBERLAND_YAML.to_owned())
    ];
    prop_oneof![
        1 => real.clone(),
        6 => real.clone().prop_flat_map(|y| mutated_text(y, YAML_LINES, 6)),
        2 => real.prop_flat_map(|y| mutated_bytes(y.into_bytes(), 6))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => random_text(120),
    ]
}

pub fn check_meta(m: &MapMeta) -> Result<(), String> {
    let ok = !m.image.is_empty()
        && m.resolution.is_finite()
        && m.resolution > 0.0
        && m.origin.iter().all(|v| v.is_finite())
        && (0.0..=1.0).contains(&m.occupied_thresh)
        && (0.0..=1.0).contains(&m.free_thresh);
    if !ok {
        return Err(format!("accepted an inconsistent meta {m:?}"));
    }
    for v in 0..=255u8 {
        let _ = m.classify(v);
    }
    let _ = m.pixel_of(f64::MAX, -f64::MAX, u32::MAX);
    let _ = m.pixel_of(f64::NAN, 0.0, 0);
    let _ = m.centre_of_pixel(i64::MAX, i64::MIN, u32::MAX);
    Ok(())
}

/// A small binary PGM: 8- or 16-bit, comments and odd whitespace in the header, samples in
/// range or not.
fn generated_pgm() -> impl Strategy<Value = Vec<u8>> {
    let sep = prop_oneof![
        Just(" ".to_owned()),
        Just("\n".to_owned()),
        Just("\t\r\n".to_owned()),
        Just("\n# a comment\n".to_owned()),
        Just(" #c\r".to_owned()),
    ];
    (
        1..7u32,
        1..7u32,
        prop_oneof![
            Just(255u32),
            Just(1),
            Just(254),
            Just(256),
            Just(1000),
            Just(65535),
            1..65536u32,
        ],
        prop::collection::vec(sep, 3),
        prop::collection::vec(any::<u16>(), 36),
        any::<bool>(),
    )
        .prop_map(|(w, h, maxval, seps, samples, in_range)| {
            let mut f = format!("P5{}{w}{}{h}{}{maxval}\n", seps[0], seps[1], seps[2]).into_bytes();
            for &s in &samples[..(w * h) as usize] {
                let s = if in_range {
                    u32::from(s) % (maxval + 1)
                } else {
                    u32::from(s)
                };
                if maxval < 256 {
                    f.push(s as u8);
                } else {
                    f.extend_from_slice(&(s as u16).to_be_bytes());
                }
            }
            f
        })
}

/// A real image with its header region damaged (the raster is kept).
fn damaged_lobby_header() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(byte_edit(), 1..5).prop_map(|edits: Vec<ByteEdit>| {
        let mut head = apply_byte_edits(&LOBBY_PGM[..24], &edits);
        head.extend_from_slice(&LOBBY_PGM[24..]);
        head
    })
}

pub fn pgm_input() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        2 => generated_pgm(),
        6 => generated_pgm().prop_flat_map(|p| mutated_bytes(p, 6)),
        1 => damaged_lobby_header(),
        1 => prop::collection::vec(any::<u8>(), 0..64),
        1 => "P5[ \n0-9#a-z]{0,30}".prop_map(String::into_bytes),
    ]
}

pub fn check_image(img: &OccupancyImage, file: &str) -> Result<(), String> {
    let (w, h) = (img.width, img.height);
    if w == 0 || h == 0 || img.maxval == 0 {
        return Err(format!("accepted a {w}×{h} image of maxval {}", img.maxval));
    }
    if img.pixels.len() as u64 != u64::from(w) * u64::from(h) {
        return Err(format!("{} pixels for {w}×{h}", img.pixels.len()));
    }
    if img.get(i64::from(w) - 1, i64::from(h) - 1).is_none()
        || img.get(i64::from(w), 0).is_some()
        || img.get(-1, -1).is_some()
    {
        return Err("get() disagrees with the size".into());
    }
    let again = swarmrank_agent::map::parse_pgm(&img.to_pgm_bytes(), file)
        .map_err(|e| format!("re-encoded image does not parse: {e}"))?;
    if (again.width, again.height) != (w, h) || again.pixels != img.pixels {
        return Err("re-encoded image differs".into());
    }
    Ok(())
}

const POSES_LINES: &[&str] = &[
    "[InitialPoses]",
    "[Other]",
    "[]",
    "[InitialPoses",
    "lobby_4: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]",
    "lobby_1 = [1, 2]",
    "x_1: []",
    "x_2: [1e400, 2]",
    ": [1, 2]",
    "odd: [1, 2, 3]",
    "; comment",
    "a: [1, 2] ; note",
];

pub fn poses_input() -> impl Strategy<Value = String> {
    let real = Just(embedded::initial_poses_text().to_owned());
    prop_oneof![
        1 => real.clone(),
        6 => real.clone().prop_flat_map(|t| mutated_text(t, POSES_LINES, 6)),
        2 => real.prop_flat_map(|t| mutated_bytes(t.into_bytes(), 6))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => random_text(160),
    ]
}
