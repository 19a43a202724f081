//! Checks of the `lobby` map: the committed files equal the generator's output, and the
//! geometry meets its design (size, node spacing, corridor clearance). Part of `tests/maps.rs`.

use std::path::Path;

use swarmrank_agent::map::{PixelClass, embedded};

use super::lobby_gen;

#[test]
fn lobby_files_match_generator() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/lobby");
    let generated: [(&str, Vec<u8>, &[u8]); 3] = [
        (
            "lobby.graph",
            lobby_gen::graph_text().into_bytes(),
            include_bytes!("../../maps/lobby/lobby.graph"),
        ),
        (
            "lobby.yaml",
            lobby_gen::yaml_text().into_bytes(),
            include_bytes!("../../maps/lobby/lobby.yaml"),
        ),
        (
            "lobby.pgm",
            lobby_gen::pgm_bytes(),
            include_bytes!("../../maps/lobby/lobby.pgm"),
        ),
    ];
    let write = std::env::var_os("SWARMRANK_WRITE_LOBBY").is_some();
    for (file, fresh, committed) in generated {
        if write {
            std::fs::write(dir.join(file), &fresh).unwrap();
        } else {
            assert!(
                fresh == committed,
                "{file} differs from the generator; see tests/lobby/generate.rs"
            );
        }
    }
}

#[test]
fn lobby_geometry() {
    let b = embedded::load("lobby").unwrap();
    let g = &b.graph;
    let f = g.frame();
    assert_eq!(
        (f.image_width_px, f.image_height_px, f.resolution),
        (400, 280, 0.05)
    );
    assert!((f64::from(f.image_width_px) * f.resolution - 20.0).abs() < 1e-9);
    assert!((f64::from(f.image_height_px) * f.resolution - 14.0).abs() < 1e-9);
    assert_eq!(g.node_count(), 14);
    assert!(g.is_connected());
    for e in g.edges() {
        let d = g.distance_m(e.a, e.b);
        assert!(d <= 5.0, "edge {}–{} is {d} m", e.a, e.b);
        assert_eq!(
            e.cost_px,
            (d / f.resolution).round(),
            "cost = rounded straight-line px"
        );
    }
    // The generator's own obstacle table has furniture of each kind and it is in the image.
    let kinds: Vec<&str> = lobby_gen::OBSTACLES.iter().map(|r| r.what).collect();
    for k in ["pillar", "reception desk", "sofa"] {
        assert!(kinds.contains(&k), "{k}");
    }
    let Some(img) = b.image.as_ref() else { return };
    for r in &lobby_gen::OBSTACLES {
        let row = i64::from(img.height) - 1 - i64::from(r.u0);
        assert_eq!(
            img.get(i64::from(r.c0), row),
            Some(lobby_gen::OCCUPIED),
            "{}",
            r.what
        );
    }
    assert_eq!(img.get(0, 0), Some(lobby_gen::OCCUPIED));
    assert_eq!(img.get(399, 279), Some(lobby_gen::OCCUPIED));
    // Straight corridors keep 0.5 m clearance from every obstacle and wall: sample each edge
    // every pixel (5 cm) and check the disc of radius 0.5 m around the sample is free.
    let clearance_px = (0.5 / f.resolution) as i64;
    for e in g.edges() {
        let (p, q) = (g.node(e.a), g.node(e.b));
        let steps = (g.distance_m(e.a, e.b) / f.resolution).ceil() as usize;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (p.x + t * (q.x - p.x), p.y + t * (q.y - p.y));
            let (col, row) = b.meta.pixel_of(x, y, img.height);
            for dc in -clearance_px..=clearance_px {
                for dr in -clearance_px..=clearance_px {
                    if dc * dc + dr * dr > clearance_px * clearance_px {
                        continue;
                    }
                    let v = img.get(col + dc, row + dr).unwrap();
                    assert_eq!(
                        b.meta.classify(v),
                        PixelClass::Free,
                        "edge {}–{} near ({x:.2}, {y:.2})",
                        e.a,
                        e.b
                    );
                }
            }
        }
    }
}
