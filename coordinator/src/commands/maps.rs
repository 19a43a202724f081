//! `swarmrank maps`: what maps are built in, and how big they are; with names (a generated
//! `grid:WxH`, a path), those maps instead.

use anyhow::{Context, Result};
use swarmrank_agent::map::{MapBundle, embedded, files};

#[derive(clap::Args, Debug)]
pub struct MapsArgs {
    /// Maps to describe instead of the embedded ones: a name, a path, or a generated open
    /// grid `grid:WxH` (W × H nodes 0.5 m apart, 4-neighbour edges; e.g. grid:100x100).
    pub names: Vec<String>,
}

pub fn run(args: MapsArgs) -> Result<()> {
    println!(
        "{:<16} {:>6} {:>6} {:>10} {:>14}",
        "map", "nodes", "edges", "Σ edges m", "world m"
    );
    if args.names.is_empty() {
        for name in embedded::names() {
            row(&embedded::load(name)?);
        }
        println!("(and generated open grids: grid:WxH, e.g. grid:100x100 = 10 000 nodes)");
        return Ok(());
    }
    for name in &args.names {
        row(&files::resolve(name).with_context(|| format!("loading map `{name}`"))?);
    }
    Ok(())
}

fn row(b: &MapBundle) {
    let f = b.graph.frame();
    println!(
        "{:<16} {:>6} {:>6} {:>10.1} {:>14}",
        b.name,
        b.graph.node_count(),
        b.graph.edge_count(),
        b.graph.total_length_m(),
        format!(
            "{:.1} × {:.1}",
            f64::from(f.image_width_px) * f.resolution,
            f64::from(f.image_height_px) * f.resolution
        ),
    );
}
