//! "Never panic on any input": random and mutated bytes fed to every parser. Part of
//! `tests/maps.rs`.

use proptest::prelude::*;
use swarmrank_agent::map::{
    GraphFormat, embedded, parse_graph, parse_initial_poses, parse_map_meta, parse_pgm,
};

use super::{CUMBERLAND_GRAPH, CUMBERLAND_YAML, LEGACY_DISLABS, TINY_PGM, TINY_PGM16};

/// A real file with a few bytes replaced, inserted or removed.
fn mutated(base: &'static [u8]) -> impl Strategy<Value = Vec<u8>> {
    let len = base.len();
    (
        proptest::collection::vec((0..len, any::<u8>(), 0..3u8), 1..8),
        0..=len,
    )
        .prop_map(move |(edits, cut)| {
            let mut v = base[..cut.max(len / 2)].to_vec();
            for (i, b, kind) in edits {
                let i = i.min(v.len().saturating_sub(1));
                match kind {
                    0 if !v.is_empty() => v[i] = b,
                    1 => v.insert(i, b),
                    _ if !v.is_empty() => {
                        v.remove(i);
                    }
                    _ => {}
                }
            }
            v
        })
}

/// Token-level damage to a graph: duplicate, drop or replace whole tokens.
fn token_mutated(base: &'static str) -> impl Strategy<Value = String> {
    let n = base.split_whitespace().count();
    let pick = prop_oneof![
        Just("0".to_owned()),
        Just("-1".to_owned()),
        Just("N".to_owned()),
        Just("1e308".to_owned()),
        Just("18446744073709551616".to_owned()),
        Just("nan".to_owned()),
        "[0-9]{1,3}",
    ];
    proptest::collection::vec((0..n, 0..3u8, pick), 1..6).prop_map(move |edits| {
        let mut toks: Vec<String> = base.split_whitespace().map(str::to_owned).collect();
        for (i, kind, t) in edits {
            let i = i.min(toks.len().saturating_sub(1));
            match kind {
                0 if !toks.is_empty() => toks[i] = t,
                1 => toks.insert(i, t),
                _ if !toks.is_empty() => {
                    toks.remove(i);
                }
                _ => {}
            }
        }
        toks.join("\n")
    })
}

fn feed_everything(bytes: &[u8]) {
    let text = String::from_utf8_lossy(bytes);
    for f in [
        GraphFormat::Current,
        GraphFormat::Legacy,
        GraphFormat::Detect,
    ] {
        if let Ok(p) = parse_graph(&text, "fuzz.graph", f) {
            // A parsed graph is internally consistent.
            let g = &p.graph;
            assert!(g.edges().iter().all(|e| e.a < e.b && e.b < g.node_count()));
        }
    }
    let _ = parse_map_meta(&text, "fuzz.yaml");
    let _ = parse_initial_poses(&text, "fuzz.txt");
    let _ = parse_pgm(bytes, "fuzz.pgm");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        feed_everything(&bytes);
        let mut pgm = b"P5 ".to_vec();
        pgm.extend_from_slice(&bytes);
        feed_everything(&pgm);
    }

    #[test]
    fn mutated_files_never_panic(
        graph in mutated(CUMBERLAND_GRAPH.as_bytes()),
        legacy in mutated(LEGACY_DISLABS.as_bytes()),
        yaml in mutated(CUMBERLAND_YAML.as_bytes()),
        poses in mutated(embedded::initial_poses_text().as_bytes()),
        pgm in mutated(TINY_PGM),
        pgm16 in mutated(TINY_PGM16),
    ) {
        for b in [&graph, &legacy, &yaml, &poses, &pgm, &pgm16] {
            feed_everything(b);
        }
    }

    #[test]
    fn token_damage_never_panics(graph in token_mutated(CUMBERLAND_GRAPH)) {
        feed_everything(graph.as_bytes());
    }
}
