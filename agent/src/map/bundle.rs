//! A complete patrol map: graph, map_server metadata, occupancy image, and what looked odd.
//!
//! Both sources of maps (the ones compiled into the binary, [`super::embedded`], and a user's
//! files, [`super::files`]) end in [`MapBundle::assemble`], so they get the same cross-checks:
//! graph header vs yaml resolution, header image size vs the image, and whether every vertex
//! sits on a free pixel. Mismatches become warnings, not errors, because upstream maps are used
//! as they are (the graph, not the image, drives patrolling).

use super::graph_file::ParsedGraph;
use super::map_meta::{MapMeta, PixelClass};
use super::patrol_graph::{NodeId, PatrolGraph};
use super::pgm::OccupancyImage;

/// Everything loaded for one map.
#[derive(Debug, Clone)]
pub struct MapBundle {
    /// The map name (embedded name, or the `.graph` file stem).
    pub name: String,
    pub graph: PatrolGraph,
    pub meta: MapMeta,
    /// `None` when the image is not available (not embedded in this build, or not on disk).
    pub image: Option<OccupancyImage>,
    /// Notes from parsing and cross-checking, each naming its source.
    pub warnings: Vec<String>,
}

impl MapBundle {
    /// Puts parsed parts together and appends cross-check warnings to `warnings` (which should
    /// already hold any notes of the caller, e.g. about a substituted image file).
    pub fn assemble(
        name: impl Into<String>,
        parsed: ParsedGraph,
        meta: MapMeta,
        image: Option<OccupancyImage>,
        mut warnings: Vec<String>,
    ) -> MapBundle {
        let name = name.into();
        warnings.extend(parsed.warnings);
        let graph = parsed.graph;
        let frame = graph.frame();
        if (frame.resolution - meta.resolution).abs() > 1e-9 * meta.resolution {
            warnings.push(format!(
                "{name}: graph header resolution {} differs from the yaml's {}; the graph's is used for node positions",
                frame.resolution, meta.resolution
            ));
        }
        if meta.origin[2] != 0.0 {
            warnings.push(format!("{name}: origin yaw {} is ignored", meta.origin[2]));
        }
        if let Some(img) = &image {
            if (img.width, img.height) != (frame.image_width_px, frame.image_height_px) {
                warnings.push(format!(
                    "{name}: graph header says the image is {} × {} px, the image is {} × {}",
                    frame.image_width_px, frame.image_height_px, img.width, img.height
                ));
            }
            for n in graph.nodes() {
                let (col, row) = graph.pixel_of(n.id, &meta, img.height);
                let what = match img.get(col, row).map(|v| meta.classify(v)) {
                    Some(PixelClass::Free) => continue,
                    Some(PixelClass::Occupied) => "an occupied",
                    Some(PixelClass::Unknown) => "an unknown",
                    None => "no (outside the image)",
                };
                warnings.push(format!(
                    "{name}: vertex {} ({:.3}, {:.3}) m is on {what} pixel (col {col}, row {row})",
                    n.id, n.x, n.y
                ));
            }
        }
        MapBundle {
            name,
            graph,
            meta,
            image,
            warnings,
        }
    }

    /// Height in pixels of the map image: the image's, or the graph header's without an image.
    pub fn image_height(&self) -> u32 {
        self.image
            .as_ref()
            .map_or(self.graph.frame().image_height_px, |img| img.height)
    }

    /// Pixel (column, row from the top) of a node; see [`PatrolGraph::pixel_of`].
    pub fn pixel_of(&self, node: NodeId) -> (i64, i64) {
        self.graph.pixel_of(node, &self.meta, self.image_height())
    }

    /// What the image shows under a node; `None` without an image or outside it.
    pub fn pixel_class(&self, node: NodeId) -> Option<PixelClass> {
        let img = self.image.as_ref()?;
        let (col, row) = self.pixel_of(node);
        img.get(col, row).map(|v| self.meta.classify(v))
    }
}

/// Metadata to use when a map comes without a yaml: the graph header's resolution and offset
/// as origin, map_server's default thresholds, and `<name>.pgm` as image.
pub fn meta_from_header(graph: &PatrolGraph) -> MapMeta {
    let f = graph.frame();
    MapMeta {
        image: format!("{}.pgm", graph.name()),
        resolution: f.resolution,
        origin: [f.offset_x, f.offset_y, 0.0],
        negate: false,
        occupied_thresh: 0.65,
        free_thresh: 0.196,
    }
}
