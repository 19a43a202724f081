//! Generated maps: `grid:WxH`, an open floor of `W × H` patrol nodes with 4-neighbour edges,
//! for scaling runs and benchmarks beyond the shipped maps (`grid:100x100` is 10 000 nodes).
//!
//! The map is written as `.graph` and `.yaml` text and read by the same parsers as every
//! other map ([`super::graph_file`], [`super::map_meta`]), so it gets the same checks and
//! is the same bytes on every machine. Nodes are numbered row by row from the lower-left
//! corner; node `(c, r)` stands at `(0.5 + 0.5·c, 0.5 + 0.5·r)` m. The spacing is the world's
//! default cell size (0.5 m): one cell per edge keeps the world's per-node distance fields
//! (nodes × cells × 2 bytes) at about 240 MB for 10 000 nodes instead of gigabytes. A
//! resolution of 1/16 m per pixel makes every coordinate exact in binary, so no node sits a
//! rounding error away from a cell boundary. There is no occupancy image: the world is the
//! open rectangle around the nodes.

use std::fmt::Write;

use super::bundle::MapBundle;
use super::error::MapError;
use super::graph_file::{GraphFormat, parse_graph};
use super::map_meta::parse_map_meta;

/// Prefix of a generated grid's name.
pub const GRID_PREFIX: &str = "grid:";
/// Metres per pixel of the generated graph (exact in binary).
const RESOLUTION_M: f64 = 0.0625;
/// Pixels between neighbouring nodes (8 × 1/16 m = 0.5 m) and from the frame's edge.
const SPACING_PX: u32 = 8;
/// The wire protocol addresses at most this many nodes.
pub const MAX_GRID_NODES: u64 = u16::MAX as u64;

/// `Some` when `name` asks for a generated map (`grid:…`, any case): the map, or why the size
/// is not one; `None` for every other name.
pub fn resolve(name: &str) -> Option<Result<MapBundle, MapError>> {
    let prefix = name.get(..GRID_PREFIX.len())?;
    if !prefix.eq_ignore_ascii_case(GRID_PREFIX) {
        return None;
    }
    Some(parse_size(name, &name[GRID_PREFIX.len()..]).and_then(|(w, h)| grid(w, h)))
}

/// `W x H` (an `x` or `X` between two positive integers) with at least two and at most
/// [`MAX_GRID_NODES`] nodes.
fn parse_size(name: &str, size: &str) -> Result<(u32, u32), MapError> {
    let bad = |reason: String| MapError::BadGeneratedMap {
        name: name.to_owned(),
        reason,
    };
    let (w, h) = size
        .split_once(['x', 'X'])
        .ok_or_else(|| bad(format!("size `{size}` is not WxH (e.g. grid:100x100)")))?;
    let side = |s: &str, what: &str| -> Result<u32, MapError> {
        match s.trim().parse::<u32>() {
            Ok(v) if v >= 1 => Ok(v),
            _ => Err(bad(format!(
                "{what} `{s}` is not a positive whole number of nodes"
            ))),
        }
    };
    let (w, h) = (side(w, "width")?, side(h, "height")?);
    let nodes = u64::from(w) * u64::from(h);
    if nodes < 2 {
        return Err(bad(format!(
            "{w}x{h} is {nodes} node; a patrol map needs at least two"
        )));
    }
    if nodes > MAX_GRID_NODES {
        return Err(bad(format!(
            "{w}x{h} is {nodes} nodes; the wire protocol addresses at most {MAX_GRID_NODES}"
        )));
    }
    Ok((w, h))
}

/// The `w × h` grid as a map bundle named `grid:WxH`.
pub fn grid(w: u32, h: u32) -> Result<MapBundle, MapError> {
    let name = format!("{GRID_PREFIX}{w}x{h}");
    let text = graph_text(w, h);
    let parsed = parse_graph(&text, &format!("{name}.graph"), GraphFormat::Current)?;
    let yaml = format!(
        "image: none.pgm\nresolution: {RESOLUTION_M}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n\
         occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    );
    let meta = parse_map_meta(&yaml, &format!("{name}.yaml"))?;
    Ok(MapBundle::assemble(name, parsed, meta, None, Vec::new()))
}

/// The `.graph` text of the grid (current format, offsets 0; y counts up from the bottom).
fn graph_text(w: u32, h: u32) -> String {
    let px = |i: u32| SPACING_PX * (i + 1);
    let (width_px, height_px) = (px(w), px(h));
    let mut out = String::with_capacity((w * h) as usize * 48);
    let _ = writeln!(
        out,
        "{}\n{width_px}\n{height_px}\n{RESOLUTION_M}\n0\n0\n",
        w * h
    );
    let id = |c: u32, r: u32| r * w + c;
    for r in 0..h {
        for c in 0..w {
            let mut nbs: Vec<(u32, char)> = Vec::with_capacity(4);
            if r + 1 < h {
                nbs.push((id(c, r + 1), 'N'));
            }
            if r > 0 {
                nbs.push((id(c, r - 1), 'S'));
            }
            if c + 1 < w {
                nbs.push((id(c + 1, r), 'E'));
            }
            if c > 0 {
                nbs.push((id(c - 1, r), 'W'));
            }
            let _ = writeln!(out, "{}\n{}\n{}\n{}", id(c, r), px(c), px(r), nbs.len());
            for (nb, dir) in nbs {
                let _ = writeln!(out, "{nb}\n{dir}\n{SPACING_PX}");
            }
            out.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_has_w_times_h_nodes_and_four_neighbour_edges() {
        let b = resolve("grid:4x3").unwrap().unwrap();
        assert_eq!(b.name, "grid:4x3");
        let g = &b.graph;
        assert_eq!(g.node_count(), 12);
        // (W − 1)·H horizontal plus W·(H − 1) vertical edges.
        assert_eq!(g.edge_count(), 3 * 3 + 4 * 2);
        for e in g.edges() {
            assert!((e.length_m - 0.5).abs() < 1e-12, "{e:?}");
        }
        // Node (c, r) = r·W + c at 0.5 + 0.5·(c, r) m, exactly.
        let n = &g.nodes()[4 * 2 + 3];
        assert_eq!((n.x, n.y), (0.5 + 0.5 * 3.0, 0.5 + 0.5 * 2.0));
        let degrees: Vec<usize> = (0..12).map(|i| g.neighbours(i).len()).collect();
        assert_eq!(degrees, vec![2, 3, 3, 2, 3, 4, 4, 3, 2, 3, 3, 2]);
        assert!(b.image.is_none());
        assert!(b.warnings.is_empty(), "{:?}", b.warnings);
    }

    #[test]
    fn generation_is_deterministic_and_case_insensitive() {
        let a = resolve("grid:7x5").unwrap().unwrap();
        let b = resolve("GRID:7X5").unwrap().unwrap();
        assert_eq!(graph_text(7, 5), graph_text(7, 5));
        assert_eq!(a.graph.nodes().len(), b.graph.nodes().len());
        for (x, y) in a.graph.nodes().iter().zip(b.graph.nodes()) {
            assert_eq!((x.x, x.y), (y.x, y.y));
        }
    }

    #[test]
    fn ten_thousand_nodes() {
        let b = resolve("grid:100x100").unwrap().unwrap();
        assert_eq!(b.graph.node_count(), 10_000);
        assert_eq!(b.graph.edge_count(), 2 * 99 * 100);
    }

    #[test]
    fn bad_sizes_are_refused_naming_the_value() {
        for (name, needle) in [
            ("grid:", "``"),
            ("grid:10", "`10`"),
            ("grid:0x5", "`0`"),
            ("grid:ax5", "`a`"),
            ("grid:5x-1", "`-1`"),
            ("grid:1x1", "1x1"),
            ("grid:300x300", "90000"),
        ] {
            let e = resolve(name).unwrap().unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(needle), "{name}: {e}");
        }
        assert!(resolve("cumberland").is_none());
        assert!(resolve("grid").is_none());
    }
}
