//! patrolling_sim's table of robot start positions (`params/initial_poses.txt`) and the rule
//! that turns a position into a start vertex.
//!
//! The file is INI-style: a section `[InitialPoses]` whose entries are
//! `<map>_<team size>[_<variant>]: [x0, y0, x1, y1, …]` in metres (map frame). A robot starts
//! at the vertex nearest to its position in L1 distance, as in patrolling_sim (ties go to the
//! lower vertex id). Upstream check: `cumberland_8` → vertices 30, 0, 12, 22, 33, 4, 26, 6.

use std::collections::BTreeMap;

use super::error::MapError;
use super::patrol_graph::{NodeId, PatrolGraph};
use super::text::{bad_value, clip, strip_comment};

/// The parsed table: key → list of (x, y) positions in metres, one per robot.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InitialPoses {
    entries: BTreeMap<String, Vec<[f64; 2]>>,
}

const SECTION: &str = "InitialPoses";

impl InitialPoses {
    /// Positions listed under `key` exactly (e.g. `grid_4_a`).
    pub fn get(&self, key: &str) -> Option<&[[f64; 2]]> {
        self.entries.get(key).map(Vec::as_slice)
    }

    /// All keys, sorted.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.entries.keys().map(String::as_str)
    }

    /// Positions for `<map_name>_<team_size>`; `None` if there is no such entry or it does not
    /// hold exactly `team_size` positions.
    pub fn positions(&self, map_name: &str, team_size: usize) -> Option<&[[f64; 2]]> {
        self.get(&format!("{map_name}_{team_size}"))
            .filter(|p| p.len() == team_size)
    }

    /// Start vertex of each robot of a team of `team_size` on `map_name`, or `None` if the table
    /// has no entry for that map and team size.
    pub fn start_vertices(
        &self,
        map_name: &str,
        team_size: usize,
        graph: &PatrolGraph,
    ) -> Option<Vec<NodeId>> {
        let positions = self.positions(map_name, team_size)?;
        positions
            .iter()
            .map(|&[x, y]| nearest_vertex_l1(graph, x, y))
            .collect()
    }

    /// Like [`InitialPoses::start_vertices`] for any key (including variants like `grid_4_a`).
    pub fn start_vertices_for_key(&self, key: &str, graph: &PatrolGraph) -> Option<Vec<NodeId>> {
        self.get(key)?
            .iter()
            .map(|&[x, y]| nearest_vertex_l1(graph, x, y))
            .collect()
    }
}

/// Start vertices from the table embedded in the binary (see [`super::embedded`]); `None` if
/// the table has no `<map_name>_<team_size>` entry.
pub fn start_vertices(
    map_name: &str,
    team_size: usize,
    graph: &PatrolGraph,
) -> Option<Vec<NodeId>> {
    super::embedded::initial_poses()
        .ok()?
        .start_vertices(map_name, team_size, graph)
}

/// The vertex nearest to (`x`, `y`) metres in L1 distance; ties go to the lower id. `None` only
/// for an empty graph.
pub fn nearest_vertex_l1(graph: &PatrolGraph, x: f64, y: f64) -> Option<NodeId> {
    graph
        .nodes()
        .iter()
        .map(|n| (n.id, (n.x - x).abs() + (n.y - y).abs()))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        .map(|(id, _)| id)
}

/// Parses the table. `file` names the source in errors. Sections other than `[InitialPoses]`
/// are skipped; `#` and `;` start comments.
pub fn parse_initial_poses(text: &str, file: &str) -> Result<InitialPoses, MapError> {
    let mut entries = BTreeMap::new();
    let mut section: Option<String> = None;
    let mut seen_section = false;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = strip_comment(raw);
        let line = line.split(';').next().unwrap_or(line).trim();
        if line.is_empty() {
            continue;
        }
        let syntax = |reason: String| MapError::Syntax {
            file: file.to_owned(),
            line: line_no,
            reason,
        };
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']'))
            && !line.contains(':')
        {
            let name = name.trim().to_owned();
            seen_section |= name == SECTION;
            section = Some(name);
            continue;
        }
        let Some((key, value)) = line.split_once(':').or_else(|| line.split_once('=')) else {
            return Err(syntax(format!(
                "expected `key: [x0, y0, …]`, found {:?}",
                clip(line)
            )));
        };
        match section.as_deref() {
            Some(SECTION) => {}
            Some(_) => continue,
            None => return Err(syntax(format!("entry before the [{SECTION}] section"))),
        }
        let key = key.trim();
        if key.is_empty() {
            return Err(syntax("empty key".to_owned()));
        }
        let value = value.trim();
        let bad = |reason: &str| bad_value(file, line_no, key, value, reason);
        let inner = value
            .strip_prefix('[')
            .and_then(|v| v.strip_suffix(']'))
            .ok_or_else(|| bad("expected a bracketed list [x0, y0, …]"))?;
        let numbers = inner
            .split(',')
            .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| bad("a list element is not a number"))?;
        if numbers.len() % 2 != 0 {
            return Err(bad("odd number of coordinates (expected x, y pairs)"));
        }
        let positions: Vec<[f64; 2]> = numbers.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        if entries.insert(key.to_owned(), positions).is_some() {
            return Err(syntax(format!("key {key:?} given twice")));
        }
    }
    if !seen_section {
        return Err(MapError::MissingKey {
            file: file.to_owned(),
            key: format!("[{SECTION}]"),
        });
    }
    Ok(InitialPoses { entries })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::patrol_graph::test_graphs::chain;

    #[test]
    fn parses_and_picks_nearest_l1() {
        let t = "# start table\n[InitialPoses]\nchain_2: [0.2, 0.0, 2.6, 0.1 ]\n\n[Other]\nx: y\n";
        let p = parse_initial_poses(t, "p.txt").unwrap();
        assert_eq!(p.get("chain_2"), Some([[0.2, 0.0], [2.6, 0.1]].as_slice()));
        let g = chain(4);
        assert_eq!(p.start_vertices("chain", 2, &g), Some(vec![0, 3]));
        assert_eq!(p.start_vertices("chain", 3, &g), None);
        // Halfway between 1 and 2: the lower id wins.
        assert_eq!(nearest_vertex_l1(&g, 1.5, 0.0), Some(1));
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_initial_poses("[InitialPoses]\na_1: [1.0, 2.0]\nb_1: [1.0, x]\n", "p.txt")
            .unwrap_err();
        assert!(
            matches!(&e, MapError::BadKeyValue { line: 3, key, .. } if key == "b_1"),
            "{e}"
        );
        let e = parse_initial_poses("[InitialPoses]\na_1: [1.0, 2.0, 3.0]\n", "p.txt").unwrap_err();
        assert!(matches!(&e, MapError::BadKeyValue { line: 2, .. }), "{e}");
        let e = parse_initial_poses("a_1: [1.0, 2.0]\n", "p.txt").unwrap_err();
        assert!(matches!(&e, MapError::Syntax { line: 1, .. }), "{e}");
        let e = parse_initial_poses("[Other]\n", "p.txt").unwrap_err();
        assert!(matches!(&e, MapError::MissingKey { .. }), "{e}");
        let e =
            parse_initial_poses("[InitialPoses]\na_1: [1, 2]\na_1: [1, 2]\n", "p.txt").unwrap_err();
        assert!(matches!(&e, MapError::Syntax { line: 3, .. }), "{e}");
    }
}
