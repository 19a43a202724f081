//! Generators and checks for the measurement CSV (`robot,node,value[,step]`).

use proptest::prelude::*;
use swarmrank_coordinator::measurements::Recorded;

use super::mutate::{mutated_bytes, mutated_text, random_text};

pub const CSV_FILE: &str = "fuzz/visits.csv";

/// A CSV the parser must accept as written (when its node ids are on the map).
#[derive(Debug, Clone)]
pub struct CleanCsv {
    pub rows: Vec<(usize, usize, f64, u64)>,
    pub with_step: bool,
    /// Column order: indices into robot, node, value, step (and an extra column).
    pub order: Vec<usize>,
    pub pad: bool,
    pub crlf: bool,
}

impl CleanCsv {
    pub fn text(&self) -> String {
        let names = ["robot", "node", "value", "step", "note"];
        let cols: Vec<usize> = self
            .order
            .iter()
            .copied()
            .filter(|&c| c != 3 || self.with_step)
            .collect();
        let (nl, pad) = (
            if self.crlf { "\r\n" } else { "\n" },
            if self.pad { " " } else { "" },
        );
        let join = |f: &dyn Fn(usize) -> String| {
            cols.iter()
                .map(|&c| format!("{pad}{}{pad}", f(c)))
                .collect::<Vec<_>>()
                .join(",")
        };
        let mut s = join(&|c| names[c].to_owned());
        s.push_str(nl);
        for &(r, n, v, t) in &self.rows {
            s.push_str(&join(&|c| match c {
                0 => r.to_string(),
                1 => n.to_string(),
                2 => v.to_string(),
                3 => t.to_string(),
                _ => "x".to_owned(),
            }));
            s.push_str(nl);
        }
        s
    }

    /// What `parse_measurements` must return for `node_count` nodes (`None`: an error).
    pub fn expected(&self, node_count: usize) -> Option<Vec<Recorded>> {
        let mut out = Vec::new();
        for &(robot, node, value, t) in &self.rows {
            if node >= node_count || robot > usize::from(u16::MAX) {
                return None;
            }
            out.push(Recorded {
                pose_var: 0.0,
                robot,
                node,
                value,
                step: self.with_step.then_some(t),
            });
        }
        out.sort_by_key(|m| m.step.unwrap_or(0));
        // A file without a measurement row is refused.
        (!out.is_empty()).then_some(out)
    }
}

fn clean_csv() -> impl Strategy<Value = CleanCsv> {
    let orders = prop_oneof![
        Just(vec![0, 1, 2, 3]),
        Just(vec![3, 2, 1, 0]),
        Just(vec![1, 0, 3, 2, 4]),
        Just(vec![4, 0, 1, 2, 3]),
    ];
    (
        prop::collection::vec(
            (
                prop_oneof![8 => 0..10usize, 1 => 65530..65540usize],
                0..45usize,
                -5.0..5.0f64,
                0..1000u64,
            ),
            0..20,
        ),
        any::<bool>(),
        orders,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(rows, with_step, order, pad, crlf)| CleanCsv {
            rows,
            with_step,
            order,
            pad,
            crlf,
        })
}

const CSV_LINES: &[&str] = &[
    "robot,node,value,step",
    "robot,node,value",
    "robot,robot,node,value",
    "robot,node,value,value",
    "0,1,0.5,3",
    "0,1,nan,3",
    "0,1,inf",
    "-1,0,0.5,1",
    "0,-1,0.5,1",
    "99999999999999999999999,0,0.5,1",
    "0,0,1e309,1",
    "0,0,1e200,1",
    "0,0,-1e200,1",
    "0,0,0.5,-1",
    "0,0,0.5,18446744073709551616",
    "0,0",
    "0,0,0.5,1,extra",
    "\"0\",\"1\",\"0.5\",\"2\"",
    "\"unterminated,1,2,3",
    "",
    ",,,",
];

#[derive(Debug, Clone)]
pub enum CsvInput {
    Clean(CleanCsv),
    Mutated(String),
}

impl CsvInput {
    pub fn text(&self) -> String {
        match self {
            CsvInput::Clean(c) => c.text(),
            CsvInput::Mutated(s) => s.clone(),
        }
    }
}

/// Whether the header (the first line) names a column twice: such a file must be refused
/// (issue 15: a second `value` column was read silently).
pub fn header_repeats_a_column(text: &str) -> bool {
    let header = text.lines().next().unwrap_or_default();
    let mut names: Vec<&str> = header.split(',').map(str::trim).collect();
    let all = names.len();
    names.sort_unstable();
    names.dedup();
    names.len() < all
}

pub fn csv_input() -> impl Strategy<Value = (CsvInput, usize)> {
    let text = prop_oneof![
        5 => clean_csv().prop_flat_map(|c| mutated_text(c.text(), CSV_LINES, 6)),
        2 => clean_csv().prop_flat_map(|c| mutated_bytes(c.text().into_bytes(), 6))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => random_text(120),
    ];
    (
        prop_oneof![
            1 => clean_csv().prop_map(CsvInput::Clean),
            3 => text.prop_map(CsvInput::Mutated),
        ],
        prop_oneof![Just(0usize), 1..50usize, Just(usize::MAX)],
    )
}
