//! Integration tests of the patrol-map file layer: every embedded map against the counts of
//! patrolling_sim's map data (docs/layout.md, "Maps"), the pixel convention, error positions, the
//! legacy format, start vertices and loading from disk; the lobby map and "no panic on any
//! input" are in the submodules below.

#[path = "lobby/checks.rs"]
mod lobby_checks;
#[path = "lobby/generate.rs"]
mod lobby_gen;
#[path = "no_panic/map_parsers.rs"]
mod no_panic;

use std::path::{Path, PathBuf};

use swarmrank_agent::map::{
    GraphFormat, MapError, PixelClass, TextPos, embedded, files, initial_poses, parse_graph,
    parse_initial_poses, parse_map_meta, parse_pgm,
};

/// (name, vertices, edges, Σ edge length m, max degree), from the map data's notes, except
/// move_base_arena's Σ: the notes sum cost 83 for edge 3–12, we use the smaller listing, 49
/// (73.15 − 34 px × 0.05 m = 71.45).
const COUNTS: [(&str, usize, usize, f64, usize); 10] = [
    ("cumberland", 40, 44, 250.9, 4),
    ("grid", 25, 40, 228.0, 4),
    ("example", 29, 36, 294.6, 4),
    ("1r5", 12, 11, 42.5, 3),
    ("DIAG_labs", 27, 26, 77.5, 4),
    ("DIAG_floor1", 60, 63, 243.4, 4),
    ("broughton", 163, 186, 832.1, 4),
    ("ctcv", 18, 17, 59.8, 3),
    ("move_base_arena", 14, 22, 71.45, 5),
    ("lobby", 14, 19, 80.5, 4),
];

const CUMBERLAND_GRAPH: &str = include_str!("../maps/cumberland/cumberland.graph");
const CUMBERLAND_YAML: &str = include_str!("../maps/cumberland/cumberland.yaml");
const SMALL_PGM: &[u8] = include_bytes!("../maps/move_base_arena/move_base_arena.pgm");
const LEGACY_DISLABS: &str = include_str!("data/DISlabs.graph");
/// Tiny images, so that random edits often hit the header.
const TINY_PGM: &[u8] = b"P5\n# tiny\n4 3\n255\n\x00\x01\x02\x03\xfe\xfe\xfe\xfe\xcd\xcd\x00\xff";
const TINY_PGM16: &[u8] = b"P5 2 2 1000\n\x00\x00\x03\xe8\x01\xf4\x00\x01";

#[test]
fn embedded_maps_have_the_upstream_counts() {
    let names: Vec<&str> = COUNTS.iter().map(|c| c.0).collect();
    assert_eq!(embedded::names(), names.as_slice());
    for (name, n, e, total, max_deg) in COUNTS {
        let b = embedded::load(name).unwrap_or_else(|e| panic!("{e}"));
        let g = &b.graph;
        assert_eq!(b.name, name);
        assert_eq!(g.name(), name);
        assert_eq!((g.node_count(), g.edge_count()), (n, e), "{name}");
        assert!(
            (g.total_length_m() - total).abs() <= 0.05 + 1e-9,
            "{name}: Σ {}",
            g.total_length_m()
        );
        let deg = (0..n).map(|v| g.degree(v)).max().unwrap();
        assert_eq!(deg, max_deg, "{name}");
        assert!(g.is_connected(), "{name}");
        assert_eq!(g.frame().resolution, b.meta.resolution, "{name}");
    }
    let c = embedded::load("cumberland").unwrap().graph;
    assert!((c.total_length_m() - 250.9).abs() < 0.05);
    // example: 36 edges as patrolling_sim counts them, 34 distinct vertex pairs.
    let ex = embedded::load("example").unwrap().graph;
    let mut pairs: Vec<_> = ex.edges().iter().map(|e| (e.a, e.b)).collect();
    pairs.sort_unstable();
    pairs.dedup();
    assert_eq!(pairs.len(), 34);
    // case-insensitive lookup
    assert_eq!(embedded::load("diag_labs").unwrap().name, "DIAG_labs");
}

#[test]
fn warnings_are_exactly_the_known_quirks() {
    for name in embedded::names() {
        let b = embedded::load(name).unwrap();
        match *name {
            "move_base_arena" => {
                assert_eq!(b.warnings.len(), 1, "{:?}", b.warnings);
                assert!(
                    b.warnings[0].contains("edge 3–12 has cost 83"),
                    "{}",
                    b.warnings[0]
                );
                let e = b.graph.edge_between(3, 12).unwrap();
                assert_eq!(e.cost_px, 49.0);
            }
            "ctcv" if embedded::IMAGES_EMBEDDED => {
                assert_eq!(b.warnings.len(), 1, "{:?}", b.warnings);
                assert!(
                    b.warnings[0].contains("\"ctcv_map.pgm\""),
                    "{}",
                    b.warnings[0]
                );
                assert_eq!(b.meta.image, "ctcv_map.pgm");
            }
            _ => assert!(b.warnings.is_empty(), "{name}: {:?}", b.warnings),
        }
    }
}

#[test]
fn licence_and_poses_are_embedded() {
    assert!(embedded::licence().contains("ISR University of Coimbra"));
    assert!(embedded::initial_poses_text().starts_with("[InitialPoses]"));
}

/// The full metres-based conversion written out, independent of the library's.
fn pixel_full(x_m: f64, y_m: f64, origin: [f64; 3], res: f64, h: u32) -> (i64, i64) {
    let col = ((x_m - origin[0]) / res + 1e-6).floor() as i64;
    let up = ((y_m - origin[1]) / res + 1e-6).floor() as i64;
    (col, i64::from(h) - 1 - up)
}

#[test]
fn pixel_of_is_the_metres_based_formula() {
    for name in embedded::names() {
        let b = embedded::load(name).unwrap();
        let h = b.image_height();
        assert_eq!(h, b.graph.frame().image_height_px);
        for n in b.graph.nodes() {
            let expected = pixel_full(n.x, n.y, b.meta.origin, b.meta.resolution, h);
            assert_eq!(
                b.graph.pixel_of(n.id, &b.meta, h),
                expected,
                "{name} {}",
                n.id
            );
        }
    }
    // ctcv vertex 0 is written as pixel (33, 211 up) with offset = origin: row 296 − 1 − 211.
    let ctcv = embedded::load("ctcv").unwrap();
    assert_eq!(ctcv.pixel_of(0), (33, 84));
    // move_base_arena: offset 0 but origin (−5.375, −5.25): vertex 0 moves by (107.5, 105) px.
    let mba = embedded::load("move_base_arena").unwrap();
    let n0 = mba.graph.node(0);
    let px = ((n0.x / 0.05).round() as i64, (n0.y / 0.05).round() as i64);
    assert_eq!(mba.pixel_of(0), (px.0 + 107, 210 - 1 - (px.1 + 105)));
}

#[cfg(feature = "embedded-images")]
#[test]
fn every_vertex_is_on_a_free_pixel_and_the_flip_matters() {
    let mut maps_failing_without_flip = 0;
    for name in embedded::names() {
        let b = embedded::load(name).unwrap();
        let img = b.image.as_ref().expect("images are embedded");
        let f = b.graph.frame();
        assert_eq!(
            (img.width, img.height),
            (f.image_width_px, f.image_height_px),
            "{name}"
        );
        let mut bad_without_flip = 0;
        for n in b.graph.nodes() {
            let (col, row) = pixel_full(n.x, n.y, b.meta.origin, b.meta.resolution, img.height);
            assert_eq!(b.pixel_of(n.id), (col, row), "{name} vertex {}", n.id);
            let v = img
                .get(col, row)
                .unwrap_or_else(|| panic!("{name} vertex {} off image", n.id));
            assert_eq!(
                b.meta.classify(v),
                PixelClass::Free,
                "{name} vertex {} value {v}",
                n.id
            );
            assert!(f64::from(v) > 255.0 * (1.0 - b.meta.free_thresh));
            assert_eq!(b.pixel_class(n.id), Some(PixelClass::Free));
            // Rows counted from the bottom, as if the image were stored bottom-up.
            let flipless_row = i64::from(img.height) - 1 - row;
            let free =
                img.get(col, flipless_row).map(|v| b.meta.classify(v)) == Some(PixelClass::Free);
            bad_without_flip += usize::from(!free);
        }
        maps_failing_without_flip += usize::from(bad_without_flip > 0);
    }
    // 8 of the 10 maps notice (not grid, which is mirror-symmetric, nor move_base_arena).
    assert!(
        maps_failing_without_flip >= 8,
        "only {maps_failing_without_flip} maps notice a missing flip"
    );
}

#[cfg(feature = "embedded-images")]
#[test]
fn move_base_arena_needs_the_metres_conversion() {
    // Its graph offset (0, 0) differs from the image origin (−5.375, −5.25): using graph pixels
    // directly as image pixels puts vertices elsewhere.
    let b = embedded::load("move_base_arena").unwrap();
    let img = b.image.as_ref().unwrap();
    let (res, h) = (b.meta.resolution, img.height);
    let direct = b.graph.nodes().iter().filter(|n| {
        let (px, py) = ((n.x / res).round() as i64, (n.y / res).round() as i64);
        img.get(px, i64::from(h) - 1 - py)
            .map(|v| b.meta.classify(v))
            != Some(PixelClass::Free)
    });
    assert!(direct.count() > 0);
}

#[cfg(not(feature = "embedded-images"))]
#[test]
fn without_the_feature_there_are_no_images() {
    for name in embedded::names() {
        assert!(embedded::load(name).unwrap().image.is_none());
    }
}

#[test]
fn legacy_format_fixture() {
    let file = "tests/data/DISlabs.graph";
    let p = parse_graph(LEGACY_DISLABS, file, GraphFormat::Detect).unwrap();
    assert_eq!(p.format, GraphFormat::Legacy);
    assert_eq!((p.graph.node_count(), p.graph.edge_count()), (35, 34));
    assert!((p.graph.total_length_m() - 95.1).abs() < 0.05);
    assert_eq!(p.graph.frame().offset_x, 0.0);
    // Vertex 0 is at pixel (166, 442) with resolution 0.05.
    assert_eq!(
        (p.graph.node(0).x, p.graph.node(0).y),
        (166.0 * 0.05, 442.0 * 0.05)
    );
    let explicit = parse_graph(LEGACY_DISLABS, file, GraphFormat::Legacy).unwrap();
    assert_eq!(explicit.graph, p.graph);
    let e = parse_graph(LEGACY_DISLABS, file, GraphFormat::Current).unwrap_err();
    assert!(e.to_string().starts_with(file), "{e}");
    // The current maps all detect as current.
    let c = parse_graph(CUMBERLAND_GRAPH, "c.graph", GraphFormat::Detect).unwrap();
    assert_eq!(c.format, GraphFormat::Current);
    assert!(parse_graph(CUMBERLAND_GRAPH, "c.graph", GraphFormat::Legacy).is_err());
}

#[test]
fn start_vertices_from_initial_poses() {
    let g = embedded::load("cumberland").unwrap().graph;
    assert_eq!(
        initial_poses::start_vertices("cumberland", 8, &g),
        Some(vec![30, 0, 12, 22, 33, 4, 26, 6])
    );
    assert_eq!(initial_poses::start_vertices("cumberland", 7, &g), None);
    // Every entry belongs to an embedded map and holds as many positions as its key says.
    let table = embedded::initial_poses().unwrap();
    let mut keys = 0;
    for key in table.keys() {
        let map = embedded::names()
            .iter()
            .filter(|m| key.starts_with(&format!("{m}_")))
            .max_by_key(|m| m.len())
            .unwrap_or_else(|| panic!("{key}: no such map"));
        let rest = &key[map.len() + 1..];
        let team: usize = rest.split('_').next().unwrap().parse().unwrap();
        assert_eq!(table.get(key).unwrap().len(), team, "{key}");
        let graph = embedded::load(map).unwrap().graph;
        let starts = table.start_vertices_for_key(key, &graph).unwrap();
        assert!(starts.iter().all(|&v| v < graph.node_count()));
        keys += 1;
    }
    assert!(keys >= 40, "{keys}");
}

fn replace_line(text: &str, line: usize, new: &str) -> String {
    text.split('\n')
        .enumerate()
        .map(|(i, l)| if i + 1 == line { new } else { l })
        .collect::<Vec<_>>()
        .join("\n")
}

fn graph_err(text: &str) -> MapError {
    parse_graph(text, "maps/cumberland.graph", GraphFormat::Current).unwrap_err()
}

/// Recognises the expected error variant and position.
type ErrorCheck = fn(&MapError) -> bool;

fn at(line: usize) -> TextPos {
    TextPos { line, token: 1 }
}

#[test]
fn graph_errors_name_file_and_line() {
    // Cumberland, one token per line: 1-6 header, 8 id 0, 9-10 x y, 11 k, 12-14 neighbour.
    let c = CUMBERLAND_GRAPH;
    let cases: Vec<(String, ErrorCheck, &str)> = vec![
        (
            replace_line(c, 13, "Q"),
            |e| matches!(e, MapError::BadDirection { pos, .. } if *pos == at(13)),
            "line 13, token 1",
        ),
        (
            replace_line(c, 14, "1x7"),
            |e| matches!(e, MapError::NotANumber { pos, .. } if *pos == at(14)),
            "line 14, token 1",
        ),
        (
            replace_line(c, 12, "99"),
            |e| matches!(e, MapError::UnknownNeighbour { pos, neighbour: 99, .. } if *pos == at(12)),
            "line 12",
        ),
        (
            replace_line(c, 12, "5"),
            |e| matches!(e, MapError::AsymmetricEdge { pos, from: 0, to: 5, .. } if *pos == at(12)),
            "line 12",
        ),
        (
            replace_line(c, 12, "0"),
            |e| matches!(e, MapError::SelfLoop { pos, node: 0, .. } if *pos == at(12)),
            "line 12",
        ),
        (
            replace_line(c, 16, "2"),
            |e| matches!(e, MapError::UnexpectedId { pos, expected: 1, found: 2, .. } if *pos == at(16)),
            "line 16",
        ),
        (
            replace_line(c, 1, "41"),
            |e| matches!(e, MapError::UnexpectedEnd { line: 470, .. }),
            "line 470",
        ),
        (
            replace_line(c, 470, ""),
            |e| matches!(e, MapError::UnexpectedEnd { line: 469, .. }),
            "line 469",
        ),
        (
            format!("{c}7 8\n"),
            |e| matches!(e, MapError::TrailingData { pos, .. } if *pos == at(472)),
            "line 472, token 1",
        ),
        (
            replace_line(c, 4, "-0.075"),
            |e| matches!(e, MapError::BadValue { pos, .. } if *pos == at(4)),
            "line 4",
        ),
    ];
    for (text, check, where_) in cases {
        let e = graph_err(&text);
        assert!(check(&e), "wrong error: {e}");
        let msg = e.to_string();
        assert!(msg.starts_with("maps/cumberland.graph: "), "{msg}");
        assert!(msg.contains(where_), "{msg} lacks {where_}");
    }
    // Asymmetry is also caught when a reverse listing is missing entirely: vertex 0 lists 2 but
    // vertex 2's block is altered to list 3 in its place (line 28 holds "0").
    let e = graph_err(&replace_line(c, 28, "3"));
    assert!(
        matches!(e, MapError::AsymmetricEdge { pos, from: 0, to: 2, .. } if pos == at(12)),
        "{e}"
    );
}

#[test]
fn pgm_and_yaml_errors_name_file_and_place() {
    let header_len = SMALL_PGM.len() - 215 * 210;
    let e = parse_pgm(&SMALL_PGM[..SMALL_PGM.len() - 1], "arena.pgm").unwrap_err();
    assert!(
        matches!(e, MapError::PgmTruncated { offset, .. } if offset == header_len),
        "{e}"
    );
    assert!(
        e.to_string()
            .starts_with(&format!("arena.pgm: byte {header_len}:")),
        "{e}"
    );
    let mut bad = SMALL_PGM.to_vec();
    bad[1] = b'2';
    assert!(matches!(
        parse_pgm(&bad, "arena.pgm"),
        Err(MapError::PgmMagic { offset: 0, .. })
    ));
    let text = String::from_utf8_lossy(&SMALL_PGM[..header_len]).replace("\n255\n", "\n65536\n");
    let e = parse_pgm(text.as_bytes(), "arena.pgm").unwrap_err();
    assert!(
        matches!(e, MapError::PgmMaxval { maxval: 65536, .. }),
        "{e}"
    );

    let e = parse_map_meta(&CUMBERLAND_YAML.replace("free_thresh", "free"), "c.yaml").unwrap_err();
    assert!(
        matches!(&e, MapError::MissingKey { key, .. } if key == "free_thresh"),
        "{e}"
    );
    assert_eq!(
        e.to_string(),
        "c.yaml: required key \"free_thresh\" missing"
    );
    let e = parse_map_meta(&CUMBERLAND_YAML.replace("0.65", "O.65"), "c.yaml").unwrap_err();
    assert!(matches!(&e, MapError::BadKeyValue { line: 5, .. }), "{e}");
    assert!(e.to_string().starts_with("c.yaml: line 5:"), "{e}");

    let e =
        parse_initial_poses("[InitialPoses]\nx_1: [1, 2]\ny_1: 1, 2\n", "poses.txt").unwrap_err();
    assert!(e.to_string().starts_with("poses.txt: line 3:"), "{e}");
}

/// A fresh scratch directory under the system temp dir (removed by the caller).
fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarmrank-maps-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::write(dir.join(name), bytes).unwrap();
}

#[test]
fn load_from_disk() {
    let root = scratch("disk");
    let dir = root.join("arena");
    std::fs::create_dir_all(&dir).unwrap();
    let graph = include_str!("../maps/move_base_arena/move_base_arena.graph");
    let yaml = include_str!("../maps/move_base_arena/move_base_arena.yaml")
        .replace("move_base_arena.pgm", "elsewhere.pgm");
    write(&dir, "arena.graph", graph.as_bytes());

    // Graph only: metadata from the header, no image.
    let b = files::load_path(dir.join("arena.graph")).unwrap();
    assert_eq!(b.name, "arena");
    assert_eq!(b.graph.edge_count(), 22);
    assert!(b.image.is_none());
    assert!(
        b.warnings
            .iter()
            .any(|w| w.contains("arena.yaml: not found")),
        "{:?}",
        b.warnings
    );

    // Directory form, yaml naming a missing image: falls back to <stem>.pgm (the ctcv repair).
    write(&dir, "arena.yaml", yaml.as_bytes());
    write(&dir, "arena.pgm", SMALL_PGM);
    let b = files::load_path(&dir).unwrap();
    assert_eq!(b.meta.origin, [-5.375, -5.25, 0.0]);
    assert_eq!(
        b.image.as_ref().map(|i| (i.width, i.height)),
        Some((215, 210))
    );
    assert!(
        b.warnings
            .iter()
            .any(|w| w.contains("\"elsewhere.pgm\", which does not exist"))
    );
    assert!(
        b.graph
            .nodes()
            .iter()
            .all(|n| b.pixel_class(n.id) == Some(PixelClass::Free))
    );

    // The image named by the yaml, relative to the yaml's folder.
    std::fs::create_dir_all(dir.join("img")).unwrap();
    write(&dir.join("img"), "a.pgm", SMALL_PGM);
    write(
        &dir,
        "arena.yaml",
        yaml.replace("elsewhere.pgm", "img/a.pgm").as_bytes(),
    );
    let b = files::resolve(dir.join("arena.graph").to_str().unwrap()).unwrap();
    assert!(b.image.is_some());
    assert_eq!(b.warnings.len(), 1, "{:?}", b.warnings); // only the 3–12 cost note

    // A yaml naming an image that is missing (and no <stem>.pgm), or not a regular file: the
    // world would have no walls, so it is refused (issue 15), not loaded as open ground.
    std::fs::remove_file(dir.join("arena.pgm")).unwrap();
    write(
        &dir,
        "arena.yaml",
        yaml.replace("elsewhere.pgm", "gone.pgm").as_bytes(),
    );
    let e = files::load_path(&dir).unwrap_err();
    assert!(matches!(e, MapError::MissingImage { .. }), "{e}");
    assert!(
        e.to_string().contains("gone.pgm, which does not exist"),
        "{e}"
    );
    std::os::unix::fs::symlink("/dev/zero", dir.join("zero.pgm")).unwrap();
    write(
        &dir,
        "arena.yaml",
        yaml.replace("elsewhere.pgm", "zero.pgm").as_bytes(),
    );
    let e = files::load_path(&dir).unwrap_err();
    assert!(e.to_string().contains("is not a regular file"), "{e}");

    // Errors name the path.
    write(
        &dir,
        "arena.graph",
        graph.replacen("0.0", "x", 1).as_bytes(),
    );
    let e = files::load_path(&dir).unwrap_err();
    assert!(e.to_string().contains("arena.graph"), "{e}");
    let e = files::load_path(root.join("nothing")).unwrap_err();
    assert!(matches!(e, MapError::NotAMap { .. }), "{e}");
    let e = files::load_path(&root).unwrap_err();
    assert!(e.to_string().contains(".graph"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn resolve_names_and_paths() {
    assert_eq!(files::resolve("cumberland").unwrap().graph.node_count(), 40);
    let e = files::resolve("MUSEUM").unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, MapError::UnknownMap { .. }));
    assert!(
        msg.contains("MUSEUM") && msg.contains("cumberland, grid") && msg.contains("lobby"),
        "{msg}"
    );
    assert!(matches!(
        files::resolve("./no/such.graph"),
        Err(MapError::Io { .. } | MapError::NotAMap { .. })
    ));
}
