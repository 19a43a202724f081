//! A picture of a map: the occupancy image as background (walls grey), the patrol graph with
//! nodes coloured by true severity and labelled by id, a colour bar, and the robots' paths
//! (one colour per robot, start marked with a square).
//!
//! The plot keeps metres square (equal scale on both axes): the figure is about 1200 px wide
//! and its height follows the map's aspect ratio.
//!
//! Callers with a yaml should place the image with [`ImagePlacement::from_meta`] (resolution
//! and origin of the lower-left pixel): that is the convention the map loader uses to put nodes
//! on pixels. Without one, the `.graph` header's resolution and offset are used. (They differ in
//! `move_base_arena`, whose graph coordinates are centred on the arena and whose yaml origin is
//! (−5.375, −5.25).)

use std::path::Path;

use anyhow::{Context, bail, ensure};
use plotters::coord::ReverseCoordTranslate;
use plotters::prelude::*;
use swarmrank_agent::map::{MapFrame, MapMeta, OccupancyImage, PatrolGraph};

use super::axis::tick_label;
use super::font::{self, FAMILY};
use super::palette;
use super::style;

/// Where an occupancy image sits in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImagePlacement {
    /// Metres per pixel.
    pub resolution: f64,
    /// Map-frame position (metres) of the lower-left corner of the image's bottom row.
    pub origin_x: f64,
    pub origin_y: f64,
}

impl ImagePlacement {
    /// The `.graph` header's frame (for maps without a yaml).
    pub fn from_frame(frame: &MapFrame) -> Self {
        ImagePlacement {
            resolution: frame.resolution,
            origin_x: frame.offset_x,
            origin_y: frame.offset_y,
        }
    }

    /// The map_server yaml's placement (yaw is ignored: shipped maps have none).
    pub fn from_meta(meta: &MapMeta) -> Self {
        ImagePlacement {
            resolution: meta.resolution,
            origin_x: meta.origin[0],
            origin_y: meta.origin[1],
        }
    }

    /// Image pixel (column, row from the top) containing map point `(x, y)`; may lie outside.
    fn pixel_of(&self, x: f64, y: f64, image_height: u32) -> (i64, i64) {
        let col = ((x - self.origin_x) / self.resolution).floor() as i64;
        let row_up = ((y - self.origin_y) / self.resolution).floor() as i64;
        (col, i64::from(image_height) - 1 - row_up)
    }
}

/// Everything a map picture shows, as plain data.
#[derive(Debug, Clone)]
pub struct MapPicture<'a> {
    pub graph: &'a PatrolGraph,
    /// True value per node id (`graph.node_count()` entries); non-finite values draw grey.
    pub severities: &'a [f64],
    /// Background occupancy image, if any.
    pub image: Option<&'a OccupancyImage>,
    /// Where the image sits in the map frame; `None` uses the graph header's frame. Use
    /// [`ImagePlacement::from_meta`] when the map has a yaml (see the module header).
    pub placement: Option<ImagePlacement>,
    /// One polyline of positions (metres, map frame) per robot; the first point is its start.
    pub paths: &'a [Vec<(f64, f64)>],
    pub title: Option<&'a str>,
    /// Colour-bar label.
    pub value_label: &'a str,
    /// Paths longer than this are subsampled to about this many points (0 = never).
    pub max_path_points: usize,
    /// Target figure width in pixels (a very tall map may come out narrower).
    pub width_px: u32,
}

impl<'a> MapPicture<'a> {
    /// A picture of `graph` with `severities`, no background, no paths.
    pub fn new(graph: &'a PatrolGraph, severities: &'a [f64]) -> Self {
        MapPicture {
            graph,
            severities,
            image: None,
            placement: None,
            paths: &[],
            title: None,
            value_label: "true severity",
            max_path_points: 2000,
            width_px: 1200,
        }
    }
}

const MARGIN: u32 = 15;
const Y_LABEL: u32 = 65;
const X_LABEL: u32 = 50;
const BAR_W: u32 = 125;
const MAX_PLOT_H: u32 = 1300;
const MIN_PLOT_H: u32 = 220;

/// Axis-aligned extent in metres.
#[derive(Debug, Clone, Copy)]
struct Extent {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Extent {
    fn empty() -> Self {
        Extent {
            x0: f64::INFINITY,
            x1: f64::NEG_INFINITY,
            y0: f64::INFINITY,
            y1: f64::NEG_INFINITY,
        }
    }
    fn add(&mut self, x: f64, y: f64) {
        if x.is_finite() && y.is_finite() {
            self.x0 = self.x0.min(x);
            self.x1 = self.x1.max(x);
            self.y0 = self.y0.min(y);
            self.y1 = self.y1.max(y);
        }
    }
    fn pad(&mut self, dx: f64, dy: f64) {
        self.x0 -= dx;
        self.x1 += dx;
        self.y0 -= dy;
        self.y1 += dy;
    }
    fn w(&self) -> f64 {
        self.x1 - self.x0
    }
    fn h(&self) -> f64 {
        self.y1 - self.y0
    }
}

/// Every `k`-th point plus the last, so at most about `max` points remain.
fn subsample(path: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if max == 0 || path.len() <= max {
        return path.to_vec();
    }
    let step = path.len().div_ceil(max);
    let mut out: Vec<(f64, f64)> = path.iter().step_by(step).copied().collect();
    if let Some(&last) = path.last()
        && out.last() != Some(&last)
    {
        out.push(last);
    }
    out
}

/// Display grey for an occupancy sample: walls (0) dark grey, unknown (205) light grey, free
/// (254) white. A linear ramp keeps the file's own shading and needs no thresholds.
fn wall_grey(v: u8) -> RGBColor {
    let g = (96 + u32::from(v) * (255 - 96) / 255) as u8;
    RGBColor(g, g, g)
}

/// Draws `pic` to a PNG at `path`.
pub fn draw_map(path: &Path, pic: &MapPicture<'_>) -> anyhow::Result<()> {
    font::ensure_registered()?;
    let graph = pic.graph;
    ensure!(
        pic.severities.len() == graph.node_count(),
        "{} severities for a graph of {} nodes",
        pic.severities.len(),
        graph.node_count()
    );
    let placement = pic
        .placement
        .unwrap_or_else(|| ImagePlacement::from_frame(graph.frame()));
    if pic.image.is_some() {
        ensure!(
            placement.resolution.is_finite() && placement.resolution > 0.0,
            "image resolution must be > 0 (got {})",
            placement.resolution
        );
    }

    // Extent: image, nodes and paths, padded a little so markers at the edge stay visible.
    let mut ext = Extent::empty();
    if let Some(img) = pic.image {
        ext.add(placement.origin_x, placement.origin_y);
        ext.add(
            placement.origin_x + f64::from(img.width) * placement.resolution,
            placement.origin_y + f64::from(img.height) * placement.resolution,
        );
    }
    for n in graph.nodes() {
        ext.add(n.x, n.y);
    }
    for p in pic.paths {
        for &(x, y) in p {
            ext.add(x, y);
        }
    }
    if !(ext.w().is_finite() && ext.h().is_finite()) {
        bail!("nothing to draw: no image, nodes or path points with finite coordinates");
    }
    let pad = 0.02 * ext.w().max(ext.h()) + if pic.image.is_some() { 0.0 } else { 0.5 };
    ext.pad(pad, pad);

    // Layout in pixels, keeping one metre the same length on both axes.
    let width = pic.width_px.max(400);
    let title_h = if pic.title.is_some() { 44 } else { 10 };
    let mut plot_w = width - BAR_W - 2 * MARGIN - Y_LABEL;
    let mut plot_h = (f64::from(plot_w) * ext.h() / ext.w()).round() as u32;
    if plot_h > MAX_PLOT_H {
        plot_h = MAX_PLOT_H;
        plot_w = (f64::from(plot_h) * ext.w() / ext.h()).round().max(100.0) as u32;
    }
    if plot_h < MIN_PLOT_H {
        // A very wide map: widen the y extent rather than squash the colour bar.
        let extra = (f64::from(MIN_PLOT_H) / f64::from(plot_w) * ext.w() - ext.h()) / 2.0;
        ext.pad(0.0, extra.max(0.0));
        plot_h = MIN_PLOT_H;
    }
    let map_w = plot_w + 2 * MARGIN + Y_LABEL;
    let size = (map_w + BAR_W, title_h + plot_h + 2 * MARGIN + X_LABEL);

    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let (title_area, body) = root.split_vertically(title_h);
    let (map_area, bar_area) = body.split_horizontally(map_w);
    if let Some(title) = pic.title {
        let style = TextStyle::from((FAMILY, 24).into_font()).color(&BLACK);
        title_area.draw_text(title, &style, ((MARGIN + Y_LABEL) as i32, 12))?;
    }

    let mut chart = ChartBuilder::on(&map_area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL)
        .y_label_area_size(Y_LABEL)
        .build_cartesian_2d(ext.x0..ext.x1, ext.y0..ext.y1)?;

    // Background: one output pixel at a time, sampling the occupancy image (nearest pixel).
    if let Some(img) = pic.image {
        let (xs, ys) = chart.plotting_area().get_pixel_range();
        let coords = chart.as_coord_spec().clone();
        for py in ys {
            for px in xs.clone() {
                let Some((x, y)) = coords.reverse_translate((px, py)) else {
                    continue;
                };
                let (col, row) = placement.pixel_of(x, y, img.height);
                let inside = col >= 0
                    && row >= 0
                    && col < i64::from(img.width)
                    && row < i64::from(img.height);
                if inside {
                    let v = img.pixels[row as usize * img.width as usize + col as usize];
                    root.draw_pixel((px, py), &wall_grey(v))?;
                }
            }
        }
    }

    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .label_style((FAMILY, style::TICK_SIZE))
        .axis_desc_style((FAMILY, style::AXIS_DESC_SIZE))
        .draw()?;

    // Edges.
    let edge_style = RGBColor(70, 70, 70).stroke_width(2);
    for e in graph.edges() {
        let (a, b) = (graph.node(e.a), graph.node(e.b));
        chart.draw_series(LineSeries::new([(a.x, a.y), (b.x, b.y)], edge_style))?;
    }

    // Paths, under the nodes so the graph stays readable.
    for (r, p) in pic.paths.iter().enumerate() {
        if p.is_empty() {
            continue;
        }
        let colour = palette::category(r);
        let pts = subsample(p, pic.max_path_points);
        let series = chart.draw_series(LineSeries::new(pts, colour.mix(0.8).stroke_width(2)))?;
        if r < 12 {
            series.label(format!("robot {r}")).legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 24, y)], colour.stroke_width(3))
            });
        }
    }

    // Nodes, coloured by severity, with ids.
    let (lo, hi) = palette::severity_scale(pic.severities.iter().copied());
    let radius = (plot_w / 130).clamp(5, 9) as i32;
    for (n, &v) in graph.nodes().iter().zip(pic.severities) {
        let fill = if v.is_finite() {
            palette::severity(v, lo, hi)
        } else {
            palette::MISSING
        };
        chart.draw_series([
            Circle::new((n.x, n.y), radius, fill.filled()),
            Circle::new((n.x, n.y), radius, BLACK.stroke_width(1)),
        ])?;
    }
    let id_style = TextStyle::from((FAMILY, 13).into_font()).color(&BLACK);
    chart.draw_series(graph.nodes().iter().map(|n| {
        EmptyElement::at((n.x, n.y))
            + Text::new(n.id.to_string(), (radius, -radius - 11), id_style.clone())
    }))?;

    // Start positions, on top of everything.
    for (r, p) in pic.paths.iter().enumerate() {
        if let Some(&start) = p.first() {
            let c = palette::category(r);
            chart.draw_series([
                EmptyElement::at(start) + Rectangle::new([(-6, -6), (6, 6)], c.filled()),
                EmptyElement::at(start) + Rectangle::new([(-6, -6), (6, 6)], BLACK.stroke_width(2)),
            ])?;
        }
    }
    if pic.paths.iter().any(|p| !p.is_empty()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FAMILY, style::LEGEND_SIZE))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }

    // Colour bar.
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(MARGIN)
        .margin_bottom(MARGIN + X_LABEL)
        .margin_left(8)
        .margin_right(8)
        .set_label_area_size(LabelAreaPosition::Right, 64)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(pic.value_label)
        .y_label_formatter(&tick_label)
        .label_style((FAMILY, style::TICK_SIZE))
        .axis_desc_style((FAMILY, style::AXIS_DESC_SIZE))
        .draw()?;
    let steps = 200;
    bar.draw_series((0..steps).map(|i| {
        let a = lo + (hi - lo) * f64::from(i) / f64::from(steps);
        let b = lo + (hi - lo) * f64::from(i + 1) / f64::from(steps);
        let c = palette::severity(0.5 * (a + b), lo, hi);
        Rectangle::new([(0.0, a), (1.0, b)], c.filled())
    }))?;
    bar.draw_series([Rectangle::new(
        [(0.0, lo), (1.0, hi)],
        BLACK.stroke_width(1),
    )])?;

    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::test_util::{png_size, temp_png};
    use swarmrank_agent::map::{Edge, Node};

    /// A 200 × 120 px image at 0.1 m/px with an outer wall and one inner wall with a door, and
    /// a 3 × 2 graph of nodes in the free space.
    fn synthetic() -> (OccupancyImage, PatrolGraph) {
        let (w, h) = (200u32, 120u32);
        let mut pixels = vec![254u8; (w * h) as usize];
        for row in 0..h {
            for col in 0..w {
                let border = row < 3 || col < 3 || row >= h - 3 || col >= w - 3;
                let inner = (98..102).contains(&col) && !(50..70).contains(&row);
                if border || inner {
                    pixels[(row * w + col) as usize] = 0;
                }
            }
        }
        let frame = MapFrame {
            image_width_px: w,
            image_height_px: h,
            resolution: 0.1,
            offset_x: 0.0,
            offset_y: 0.0,
        };
        let mut nodes = Vec::new();
        for (i, (x, y)) in [
            (3.0, 3.0),
            (10.0, 6.0),
            (17.0, 3.0),
            (3.0, 9.0),
            (17.0, 9.0),
        ]
        .into_iter()
        .enumerate()
        {
            nodes.push(Node { id: i, x, y });
        }
        let edge = |a, b, len| Edge {
            a,
            b,
            cost_px: len * 10.0,
            length_m: len,
        };
        let edges = vec![
            edge(0, 1, 7.6),
            edge(1, 2, 7.6),
            edge(0, 3, 6.0),
            edge(2, 4, 6.0),
        ];
        let image = OccupancyImage {
            width: w,
            height: h,
            maxval: 255,
            pixels,
        };
        (image, PatrolGraph::new("synthetic", frame, nodes, edges))
    }

    #[test]
    fn renders_with_the_map_aspect_ratio() {
        let (image, graph) = synthetic();
        let severities = [0.9, 0.7, 0.5, 0.3, 0.1];
        let paths = vec![
            vec![
                (3.0, 3.0),
                (6.0, 4.5),
                (10.0, 6.0),
                (14.0, 4.5),
                (17.0, 3.0),
            ],
            vec![(17.0, 9.0), (17.0, 6.0), (17.0, 3.0)],
        ];
        let pic = MapPicture {
            image: Some(&image),
            paths: &paths,
            title: Some("synthetic map"),
            ..MapPicture::new(&graph, &severities)
        };
        let path = temp_png("map");
        draw_map(&path, &pic).unwrap();
        let (w, h) = png_size(&path);
        std::fs::remove_file(&path).unwrap();
        assert_eq!(w, 1200);
        // Plot area is (1200 − 125 − 30 − 65) = 980 px wide; the 20 m × 12 m image plus 2 %
        // padding on each side is 20.8 × 12.8 m, so the plot is 603 px tall, plus 44 + 30 + 50.
        assert_eq!(h, 44 + 603 + 30 + 50);
    }

    #[test]
    fn graph_only_picture_and_bad_input() {
        let (_, graph) = synthetic();
        let severities = [0.9, 0.7, 0.5, 0.3, 0.1];
        let path = temp_png("map-bare");
        draw_map(&path, &MapPicture::new(&graph, &severities)).unwrap();
        assert_eq!(png_size(&path).0, 1200);
        std::fs::remove_file(&path).unwrap();
        assert!(draw_map(&path, &MapPicture::new(&graph, &severities[..3])).is_err());
    }

    #[test]
    fn subsample_keeps_endpoints_and_bounds_length() {
        let p: Vec<(f64, f64)> = (0..1001).map(|i| (f64::from(i), 0.0)).collect();
        let s = subsample(&p, 100);
        assert!(s.len() <= 102);
        assert_eq!(s.first(), p.first());
        assert_eq!(s.last(), p.last());
        assert_eq!(subsample(&p[..5], 100).len(), 5);
    }

    #[test]
    fn placement_maps_metres_to_pixels_with_y_up() {
        let pl = ImagePlacement {
            resolution: 0.5,
            origin_x: -1.0,
            origin_y: 2.0,
        };
        // Bottom-left pixel of a 10-row image is row 9 from the top.
        assert_eq!(pl.pixel_of(-1.0, 2.0, 10), (0, 9));
        assert_eq!(pl.pixel_of(0.2, 6.9, 10), (2, 0));
    }
}
