//! Reader for patrolling_sim `.graph` files (the patrol graph drawn on a map image).
//!
//! Format (whitespace-separated tokens, line breaks carry no meaning):
//!
//! ```text
//! N  W  H  resolution  [offset_x  offset_y]      header; offsets only in the current format
//! then N vertex blocks, ids 0..N-1 in order:
//! id  x_px  y_px  k      y measured upward from the bottom image edge
//!   k times:  neighbour_id  direction  cost_px
//! ```
//!
//! Nodes get metres `px · resolution + offset`, edges `length_m = cost · resolution`. An edge is
//! every listing with `id < neighbour_id` (patrolling_sim's own edge count), so parallel corridors
//! (the `example` map) stay separate edges. Every listing must be matched by a listing from the
//! other end; when the two ends disagree on the cost (`move_base_arena` 3–12: 83 vs 49) the
//! smaller cost is used and a warning is returned.

use std::collections::BTreeMap;

use super::error::{MapError, TextPos};
use super::patrol_graph::{Edge, MapFrame, Node, NodeId, PatrolGraph};
use super::text::{Tokens, clip};

/// Which header layout a `.graph` file has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraphFormat {
    /// 6-number header `N W H resolution offset_x offset_y` (patrolling_sim ≥ 2.2.2).
    Current,
    /// 4-number header `N W H resolution` (older files; offsets are 0).
    Legacy,
    /// Try both and accept the one that reads exactly to the end of the file.
    ///
    /// This never accepts a file both ways: a file of `N` vertices with `K` neighbour listings has
    /// `6 + 4N + 3K` tokens in the current format and `4 + 4N + 3K'` in the legacy one, and
    /// `3(K' − K) = 2` has no integer solution. If neither reading works the error is
    /// [`MapError::UnreadableGraph`] with both reasons.
    Detect,
}

/// A parsed graph plus what was odd about the file but not wrong enough to refuse it.
#[derive(Debug, Clone)]
pub struct ParsedGraph {
    pub graph: PatrolGraph,
    /// The format actually read (`Current` or `Legacy`, never `Detect`).
    pub format: GraphFormat,
    /// Human-readable notes, each naming the file and line (e.g. asymmetric costs).
    pub warnings: Vec<String>,
}

/// Parses `.graph` text. `file` names the source in errors and warnings; the graph's name is
/// the file stem (`dir/cumberland.graph` → `cumberland`).
pub fn parse_graph(text: &str, file: &str, format: GraphFormat) -> Result<ParsedGraph, MapError> {
    match format {
        GraphFormat::Current | GraphFormat::Legacy => parse_as(text, file, format),
        GraphFormat::Detect => {
            let current = parse_as(text, file, GraphFormat::Current);
            let legacy = parse_as(text, file, GraphFormat::Legacy);
            match (current, legacy) {
                (Ok(g), Err(_)) | (Err(_), Ok(g)) => Ok(g),
                (Ok(_), Ok(_)) => Err(MapError::AmbiguousFormat {
                    file: file.to_owned(),
                    detail: "the file reads completely in both the current (6-number header) \
                             and the legacy (4-number header) format"
                        .to_owned(),
                }),
                (Err(c), Err(l)) => Err(MapError::UnreadableGraph {
                    file: file.to_owned(),
                    current: Box::new(c),
                    legacy: Box::new(l),
                }),
            }
        }
    }
}

/// The graph name for a source label: the last path component without its extension.
pub fn stem_of(file: &str) -> &str {
    let base = file.rsplit(['/', '\\', ':']).next().unwrap_or(file);
    match base.rfind('.') {
        Some(i) if i > 0 => &base[..i],
        _ => base,
    }
}

/// One neighbour entry as written in a vertex block.
struct Listing {
    from: NodeId,
    to: NodeId,
    cost: f64,
    pos: TextPos,
}

const DIRECTIONS: [&str; 8] = ["N", "NE", "E", "SE", "S", "SW", "W", "NW"];

fn parse_as(text: &str, file: &str, format: GraphFormat) -> Result<ParsedGraph, MapError> {
    let mut t = Tokens::new(text, file);
    let header = |what: &str| {
        let what = what.to_owned();
        move || format!("header: {what}")
    };
    let (n, _) = t.usize(header("vertex count"))?;
    let (w, w_pos) = t.usize(header("image width in pixels"))?;
    let (h, h_pos) = t.usize(header("image height in pixels"))?;
    let width = to_u32(&t, w, w_pos, "image width")?;
    let height = to_u32(&t, h, h_pos, "image height")?;
    let (resolution, res_pos) = t.f64(header("resolution in metres per pixel"))?;
    if resolution <= 0.0 {
        return Err(MapError::BadValue {
            file: file.to_owned(),
            pos: res_pos,
            what: "resolution".to_owned(),
            found: resolution.to_string(),
            reason: "must be positive".to_owned(),
        });
    }
    let (offset_x, offset_y) = match format {
        GraphFormat::Legacy => (0.0, 0.0),
        _ => (
            t.f64(header("offset_x in metres"))?.0,
            t.f64(header("offset_y in metres"))?.0,
        ),
    };
    let frame = MapFrame {
        image_width_px: width,
        image_height_px: height,
        resolution,
        offset_x,
        offset_y,
    };

    // No allocation sized by `n`: a garbage header must not be able to request gigabytes.
    let mut nodes = Vec::new();
    let mut listings: Vec<Listing> = Vec::new();
    for v in 0..n {
        let (id, id_pos) = t.usize(|| format!("id of vertex {v} (of {n})"))?;
        if id != v {
            return Err(MapError::UnexpectedId {
                file: file.to_owned(),
                pos: id_pos,
                expected: v,
                found: id,
            });
        }
        let (x, _) = t.f64(|| format!("x pixel coordinate of vertex {v}"))?;
        let (y, _) = t.f64(|| format!("y pixel coordinate of vertex {v}"))?;
        let (k, _) = t.usize(|| format!("neighbour count of vertex {v}"))?;
        nodes.push(Node {
            id: v,
            x: x * resolution + offset_x,
            y: y * resolution + offset_y,
        });
        for j in 0..k {
            let (to, pos) = t.usize(|| format!("neighbour {} of {k} of vertex {v}: id", j + 1))?;
            if to >= n {
                return Err(MapError::UnknownNeighbour {
                    file: file.to_owned(),
                    pos,
                    node: v,
                    neighbour: to,
                    count: n,
                });
            }
            if to == v {
                return Err(MapError::SelfLoop {
                    file: file.to_owned(),
                    pos,
                    node: v,
                });
            }
            let (dir, dir_pos) =
                t.next(|| format!("neighbour {} of vertex {v}: direction", j + 1))?;
            if !DIRECTIONS.contains(&dir) {
                return Err(MapError::BadDirection {
                    file: file.to_owned(),
                    pos: dir_pos,
                    found: clip(dir),
                });
            }
            let (cost, cost_pos) = t.f64(|| format!("neighbour {} of vertex {v}: cost", j + 1))?;
            if cost < 0.0 {
                return Err(MapError::BadValue {
                    file: file.to_owned(),
                    pos: cost_pos,
                    what: "edge cost".to_owned(),
                    found: cost.to_string(),
                    reason: "must not be negative".to_owned(),
                });
            }
            listings.push(Listing {
                from: v,
                to,
                cost,
                pos,
            });
        }
    }
    t.finish()?;

    let mut warnings = Vec::new();
    let edges = pair_listings(&listings, file, resolution, &mut warnings)?;
    let graph = PatrolGraph::new(stem_of(file), frame, nodes, edges);
    let components = graph.components().iter().max().map_or(0, |&c| c + 1);
    if components > 1 {
        warnings.push(format!(
            "{file}: the graph has {components} connected components"
        ));
    }
    Ok(ParsedGraph {
        graph,
        format,
        warnings,
    })
}

fn to_u32(t: &Tokens<'_>, v: usize, pos: TextPos, what: &str) -> Result<u32, MapError> {
    u32::try_from(v).map_err(|_| MapError::BadValue {
        file: t.file().to_owned(),
        pos,
        what: what.to_owned(),
        found: v.to_string(),
        reason: "too large".to_owned(),
    })
}

/// Matches each listing `a → b` with one `b → a` and turns each pair into an edge, in file
/// order of the lower-id end. The i-th listing of a pair from one end is matched with the i-th
/// from the other end (parallel corridors are listed in the same order from both ends upstream).
fn pair_listings(
    listings: &[Listing],
    file: &str,
    resolution: f64,
    warnings: &mut Vec<String>,
) -> Result<Vec<Edge>, MapError> {
    // (low, high) -> (listings low → high, listings high → low), indices in file order.
    let mut groups: BTreeMap<(NodeId, NodeId), (Vec<usize>, Vec<usize>)> = BTreeMap::new();
    for (i, l) in listings.iter().enumerate() {
        let g = groups
            .entry((l.from.min(l.to), l.from.max(l.to)))
            .or_default();
        if l.from < l.to {
            g.0.push(i)
        } else {
            g.1.push(i)
        }
    }
    // Report the unmatched listing that comes first in the file.
    let unmatched = groups
        .values()
        .filter_map(|(up, down)| match up.len().cmp(&down.len()) {
            std::cmp::Ordering::Greater => Some(up[down.len()]),
            std::cmp::Ordering::Less => Some(down[up.len()]),
            std::cmp::Ordering::Equal => None,
        })
        .min();
    if let Some(i) = unmatched {
        let l = &listings[i];
        return Err(MapError::AsymmetricEdge {
            file: file.to_owned(),
            pos: l.pos,
            from: l.from,
            to: l.to,
        });
    }
    let mut pairs: Vec<(usize, usize)> = groups
        .values()
        .flat_map(|(up, down)| up.iter().copied().zip(down.iter().copied()))
        .collect();
    pairs.sort_unstable();
    Ok(pairs
        .into_iter()
        .map(|(i, j)| {
            let (u, d) = (&listings[i], &listings[j]);
            if u.cost != d.cost {
                warnings.push(format!(
                    "{file}: line {} / line {}: edge {}–{} has cost {} listed at vertex {} but {} at \
                     vertex {}; using {}",
                    u.pos.line,
                    d.pos.line,
                    u.from,
                    u.to,
                    u.cost,
                    u.from,
                    d.cost,
                    d.from,
                    u.cost.min(d.cost)
                ));
            }
            let cost = u.cost.min(d.cost);
            Edge {
                a: u.from,
                b: u.to,
                cost_px: cost,
                length_m: cost * resolution,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRIANGLE: &str = "3 10 10 0.5 1 2\n\
        0 0 0 2  1 E 4  2 N 6\n\
        1 4 0 2  0 W 4  2 NW 5\n\
        2 0 6 2  0 S 6  1 SE 5\n";

    #[test]
    fn triangle_current() {
        let p = parse_graph(TRIANGLE, "dir/tri.graph", GraphFormat::Current).unwrap();
        let g = &p.graph;
        assert_eq!(g.name(), "tri");
        assert_eq!((g.node_count(), g.edge_count()), (3, 3));
        assert_eq!((g.node(1).x, g.node(1).y), (3.0, 2.0));
        assert_eq!((g.node(2).x, g.node(2).y), (1.0, 5.0));
        let pairs: Vec<_> = g.edges().iter().map(|e| (e.a, e.b, e.cost_px)).collect();
        assert_eq!(pairs, vec![(0, 1, 4.0), (0, 2, 6.0), (1, 2, 5.0)]);
        assert_eq!(g.edge(2).length_m, 2.5);
        assert!(p.warnings.is_empty());
        assert_eq!(p.format, GraphFormat::Current);
    }

    #[test]
    fn detect_picks_the_format_that_reads_to_the_end() {
        let p = parse_graph(TRIANGLE, "tri.graph", GraphFormat::Detect).unwrap();
        assert_eq!(p.format, GraphFormat::Current);
        let legacy = TRIANGLE.replacen("0.5 1 2", "0.5", 1);
        let p = parse_graph(&legacy, "tri.graph", GraphFormat::Detect).unwrap();
        assert_eq!(p.format, GraphFormat::Legacy);
        assert_eq!(p.graph.frame().offset_x, 0.0);
        assert_eq!((p.graph.node(1).x, p.graph.node(1).y), (2.0, 0.0));
    }

    #[test]
    fn detect_fails_when_neither_reads() {
        let bad = TRIANGLE.replace("SE 5", "SE 5 7");
        let e = parse_graph(&bad, "tri.graph", GraphFormat::Detect).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, MapError::UnreadableGraph { .. }));
        // No option to "pass the format" exists: the message names both headers instead.
        assert!(!msg.contains("pass the format"), "{msg}");
        assert!(
            msg.contains("6-number header") && msg.contains("4-number header"),
            "{msg}"
        );
        assert!(msg.contains("tri.graph: line 4, token 11"), "{msg}");
    }

    #[test]
    fn differing_costs_use_the_smaller_and_warn() {
        let text = TRIANGLE.replace("0 W 4", "0 W 9");
        let p = parse_graph(&text, "tri.graph", GraphFormat::Current).unwrap();
        assert_eq!(p.graph.edge(0).cost_px, 4.0);
        assert_eq!(p.warnings.len(), 1);
        assert!(
            p.warnings[0].contains("line 2 / line 3"),
            "{}",
            p.warnings[0]
        );
    }

    #[test]
    fn parallel_edges_are_kept() {
        let text = "2 1 1 1 0 0\n0 0 0 2 1 E 3 1 W 4\n1 1 0 2 0 W 3 0 E 4\n";
        let p = parse_graph(text, "par.graph", GraphFormat::Current).unwrap();
        assert_eq!(p.graph.edge_count(), 2);
        assert_eq!(p.graph.degree(0), 2);
        assert_eq!(p.graph.edge_between(0, 1).unwrap().cost_px, 3.0);
        assert!(p.warnings.is_empty());
    }

    #[test]
    fn listing_a_parallel_edge_more_often_from_one_end_is_asymmetric() {
        let text = "2 1 1 1 0 0\n0 0 0 2 1 E 3 1 W 4\n1 1 0 1 0 W 3\n";
        let e = parse_graph(text, "par.graph", GraphFormat::Current).unwrap_err();
        assert!(
            matches!(
                e,
                MapError::AsymmetricEdge {
                    pos: TextPos { line: 2, token: 8 },
                    from: 0,
                    to: 1,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn disconnected_graph_warns() {
        let text = "2 1 1 1 0 0\n0 0 0 0\n1 1 0 0\n";
        let p = parse_graph(text, "two.graph", GraphFormat::Current).unwrap();
        assert_eq!(p.graph.edge_count(), 0);
        assert!(p.warnings[0].contains("2 connected components"));
    }

    #[test]
    fn stems() {
        assert_eq!(stem_of("a/b/cumberland.graph"), "cumberland");
        assert_eq!(stem_of("embedded:ctcv/ctcv.graph"), "ctcv");
        assert_eq!(stem_of(r"C:\maps\x.y.graph"), "x.y");
        assert_eq!(stem_of("plain"), "plain");
        assert_eq!(stem_of(".hidden"), ".hidden");
    }
}
