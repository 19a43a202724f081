//! Surveys behind the documented defaults (ignored; run with `--ignored --nocapture`).

use swarmrank_sim_world::grid::{CellRule, Grid, GridWorld, MoveConfig};

use super::support::*;

/// Rule × cell-size survey used to choose `CellRule::DEFAULT` and the default cell size.
#[test]
#[ignore = "survey for the docs; prints a table"]
fn survey_rules_and_cell_sizes() {
    let rules = [
        ("free>=50%,occ=0", 0.5, 0.0),
        ("free>=75%,occ=0", 0.75, 0.0),
        ("free=100%", 1.0, 0.0),
        ("free>=50%,occ<=10%", 0.5, 0.1),
        ("free>=25%,occ<=25%", 0.25, 0.25),
    ];
    for name in MAPS {
        let b = load(name);
        let img = b.image.as_ref().expect("embedded image");
        for cell_m in [0.5, 0.4, 0.3, 0.25] {
            for (label, f, o) in rules {
                let rule = CellRule {
                    min_free_fraction: f,
                    max_occupied_fraction: o,
                };
                let grid = Grid::rasterise(img, &b.meta, cell_m, &rule).unwrap();
                let (w, h, free) = (grid.width(), grid.height(), grid.free_count());
                let outcome = match GridWorld::new(grid, &b.graph, 1.0, MoveConfig::default()) {
                    Ok(world) => {
                        let moved = world.snaps().iter().filter(|s| s.moved()).count();
                        let costs = world.edge_cost_steps(&b.graph);
                        let (ratio, edge) = b
                            .graph
                            .edges()
                            .iter()
                            .zip(&costs)
                            .enumerate()
                            .map(|(id, (e, &s))| (s * cell_m / reference_m(&b.graph, e), id))
                            .fold((0.0, 0), |a, x| if x.0 > a.0 { x } else { a });
                        format!(
                            "ok  moved {moved}  worst grid/edge length {ratio:.2} (edge {edge})"
                        )
                    }
                    Err(e) => format!("ERR {e}"),
                };
                println!("{name:16} {cell_m:4} {label:20} {w:4}x{h:<4} free {free:6}  {outcome}");
            }
        }
    }
}

/// Prints a rasterised map with its nodes (`o` free, `X` on a blocked cell).
/// `MAP=DIAG_labs CELL=0.5 cargo test -p swarmrank-sim-world --test grid -- --ignored --nocapture print_map`
#[test]
#[ignore = "prints a rasterised map"]
fn print_map() {
    let name = std::env::var("MAP").unwrap_or_else(|_| "cumberland".into());
    let cell: f64 = std::env::var("CELL")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.5);
    let b = load(&name);
    let img = b.image.as_ref().expect("embedded image");
    let grid = Grid::rasterise(img, &b.meta, cell, &CellRule::DEFAULT).unwrap();
    let mut art: Vec<Vec<char>> = grid
        .to_ascii()
        .lines()
        .map(|l| l.chars().collect())
        .collect();
    let h = grid.height() as usize;
    for n in b.graph.nodes() {
        if let Some(c) = grid.cell_at_m(n.x, n.y) {
            art[h - 1 - c.row as usize][c.col as usize] = if grid.is_free(c) { 'o' } else { 'X' };
        }
    }
    for l in art {
        println!("{}", l.into_iter().collect::<String>());
    }
}
