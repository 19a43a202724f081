//! `swarmrank maps`: what maps are built in, and how big they are.

use anyhow::Result;
use swarmrank_agent::map::embedded;

#[derive(clap::Args, Debug)]
pub struct MapsArgs {}

pub fn run(_args: MapsArgs) -> Result<()> {
    println!(
        "{:<16} {:>6} {:>6} {:>10} {:>14}",
        "map", "nodes", "edges", "Σ edges m", "world m"
    );
    for name in embedded::names() {
        let b = embedded::load(name)?;
        let f = b.graph.frame();
        println!(
            "{:<16} {:>6} {:>6} {:>10.1} {:>14}",
            name,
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
    Ok(())
}
