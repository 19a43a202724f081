//! The movement grid ([`Grid`]) and how it is built: by down-sampling a map_server occupancy
//! image to a coarse cell size, from a predicate, or as an all-free rectangle around a graph that
//! has no image (ASCII drawings: [`super::ascii`]).
//!
//! # Geometry
//! Cell `(col, row)` (row from the bottom) covers `[ox + col·s, ox + (col+1)·s) ×
//! [oy + row·s, oy + (row+1)·s)` metres, where `s` is the cell size and `(ox, oy)` the yaml
//! origin, i.e. the lower-left corner of the image. Image rows are stored from the top, so image
//! row `r_top` is row `H − 1 − r_top` from the bottom. A pixel belongs to the cell that contains
//! its centre, which also works when the cell size is not a multiple of the resolution.
//!
//! # Down-sampling rule ([`CellRule`])
//! Each pixel is classified with the map's own map_server thresholds
//! ([`MapMeta::classify`]). A cell is free iff at least `min_free_fraction` of the pixels it
//! covers are free AND at most `max_occupied_fraction` of them are occupied. Pixel positions of
//! the cell that fall outside the image count as unknown (neither free nor occupied), so a cell
//! hanging over the image border needs its in-image part to be mostly free. See
//! [`CellRule::DEFAULT`] for the chosen numbers and the measurement behind them.

use swarmrank_agent::map::{MapMeta, OccupancyImage, PatrolGraph, PixelClass};

use super::cell::{Cell, Dir};
use super::error::GridError;

/// Upper bound on padded cells: keeps every index in `u32` and memory bounded.
const MAX_CELLS: u64 = 1 << 28;

/// When a coarse cell counts as free (fractions of the pixels the cell covers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellRule {
    /// Minimum fraction of free pixels, `0..=1`.
    pub min_free_fraction: f64,
    /// Maximum fraction of occupied pixels, `0..=1`.
    pub max_occupied_fraction: f64,
}

impl CellRule {
    /// Free iff ≥ 50 % of the pixels are free and none is occupied.
    ///
    /// Chosen by the survey `survey_rules_and_cell_sizes` in `tests/grid/survey.rs` over all nine
    /// shipped maps. Walls in these images are thin (1–3 px) lines, so the free share hardly
    /// matters (at 0.5 m, ≥ 50 % / ≥ 75 % / 100 % free give 6759 / 6759 / 6571 free cells on
    /// cumberland and 2401 / 2335 / 2179 on DIAG_floor1) and mainly drops cells that are mostly
    /// unknown (image border, outside the building). "No occupied pixel" is what matters: it
    /// keeps a robot cell from straddling a wall. Tolerating 10 % occupied adds 18–19 % free
    /// cells on DIAG_labs / DIAG_floor1, and a 1-px wall through a 10 × 10 px cell is exactly
    /// 10 %, so such walls could become passable. The price: narrow doorways close at coarse sizes
    /// (move_base_arena's ~0.5 m door at 0.5 m; the world builder falls back to 0.4 m there).
    pub const DEFAULT: CellRule = CellRule {
        min_free_fraction: 0.5,
        max_occupied_fraction: 0.0,
    };

    fn validate(&self) -> Result<(), GridError> {
        let ok = |f: f64| (0.0..=1.0).contains(&f);
        if ok(self.min_free_fraction) && ok(self.max_occupied_fraction) {
            Ok(())
        } else {
            Err(GridError::InvalidMeta(format!(
                "cell rule fractions must lie in 0..=1, got {self:?}"
            )))
        }
    }

    fn is_free(&self, free: u32, occupied: u32, total: u32) -> bool {
        if total == 0 {
            return false;
        }
        let t = f64::from(total);
        // A tiny tolerance so that "50 %" accepts exactly half despite rounding.
        f64::from(free) >= self.min_free_fraction * t - 1e-9
            && f64::from(occupied) <= self.max_occupied_fraction * t + 1e-9
    }
}

impl Default for CellRule {
    fn default() -> Self {
        CellRule::DEFAULT
    }
}

/// A rectangular grid of free / blocked cells with a metric frame (y up).
///
/// Internally the grid is stored with a one-cell ring of blocked cells around it, so that
/// neighbour lookups in the hot movement loop need no bounds checks; that padding never shows
/// in the public API, which speaks [`Cell`].
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    width: u32,
    height: u32,
    cell_m: f64,
    origin: [f64; 2],
    /// `width + 2`.
    stride: usize,
    /// Padded, row-major from the bottom row.
    free: Vec<bool>,
    /// Padded; bit `Dir::bit()` set iff that move is legal from the cell (target free and, for a
    /// diagonal, both orthogonal cells free). Zero for blocked cells.
    moves: Vec<u8>,
    /// Index offset of each move, by `Dir as usize`.
    offsets: [isize; 8],
    free_count: usize,
}

impl Grid {
    /// Builds a grid from a predicate over cells.
    pub fn from_fn(
        width: u32,
        height: u32,
        cell_m: f64,
        origin: [f64; 2],
        mut is_free: impl FnMut(Cell) -> bool,
    ) -> Result<Self, GridError> {
        check_cell_size(cell_m)?;
        if !(origin[0].is_finite() && origin[1].is_finite()) {
            return Err(GridError::InvalidMeta(format!(
                "origin must be finite, got {origin:?}"
            )));
        }
        let padded = (u64::from(width) + 2) * (u64::from(height) + 2);
        if width == 0 || height == 0 || padded > MAX_CELLS {
            return Err(GridError::BadDimensions {
                width: u64::from(width),
                height: u64::from(height),
            });
        }
        let stride = width as usize + 2;
        let mut free = vec![false; padded as usize];
        let mut free_count = 0;
        for row in 0..height {
            for col in 0..width {
                let c = Cell::new(col, row);
                if is_free(c) {
                    free[(row as usize + 1) * stride + col as usize + 1] = true;
                    free_count += 1;
                }
            }
        }
        let mut offsets = [0isize; 8];
        for d in Dir::ALL {
            let (dc, dr) = d.delta();
            offsets[d as usize] = dr as isize * stride as isize + dc as isize;
        }
        let mut grid = Grid {
            width,
            height,
            cell_m,
            origin,
            stride,
            free,
            moves: Vec::new(),
            offsets,
            free_count,
        };
        grid.moves = grid.compute_moves();
        Ok(grid)
    }

    /// Down-samples a map_server image to cells of `cell_m` metres with `rule`.
    pub fn rasterise(
        image: &OccupancyImage,
        meta: &MapMeta,
        cell_m: f64,
        rule: &CellRule,
    ) -> Result<Self, GridError> {
        check_cell_size(cell_m)?;
        rule.validate()?;
        if !(meta.resolution.is_finite() && meta.resolution > 0.0) {
            return Err(GridError::InvalidMeta(format!(
                "resolution must be positive, got {}",
                meta.resolution
            )));
        }
        if meta.origin[2].abs() > 1e-9 {
            return Err(GridError::InvalidMeta(format!(
                "rotated maps (origin yaw {}) are not supported",
                meta.origin[2]
            )));
        }
        let (w, h) = (image.width as usize, image.height as usize);
        if image.pixels.len() != w * h || w == 0 || h == 0 {
            return Err(GridError::InvalidMeta(format!(
                "image of {} x {} has {} samples",
                image.width,
                image.height,
                image.pixels.len()
            )));
        }
        let ratio = cell_m / meta.resolution;
        if ratio >= w.max(h) as f64 {
            // One cell would hold the whole image (and counting its pixel positions below
            // would take `ratio` steps: 10⁹ m cells took minutes).
            return Err(GridError::CellLargerThanMap {
                cell_m,
                width_m: w as f64 * meta.resolution,
                height_m: h as f64 * meta.resolution,
            });
        }
        let cells_along = |px: usize| ((px as f64) / ratio - 1e-9).ceil().max(1.0);
        let (gw, gh) = (cells_along(w), cells_along(h));
        // NaN or too many: both refused.
        if (gw * gh).is_nan() || gw * gh > MAX_CELLS as f64 {
            return Err(GridError::TooManyCells {
                cell_m,
                width: gw,
                height: gh,
                max: MAX_CELLS,
            });
        }
        let (gw, gh) = (gw as usize, gh as usize);
        let col_of = axis_map(w, gw, ratio);
        let row_of = axis_map(h, gh, ratio);
        let col_total = axis_totals(gw, ratio);
        let row_total = axis_totals(gh, ratio);

        let mut free_px = vec![0u32; gw * gh];
        let mut occ_px = vec![0u32; gw * gh];
        for r_top in 0..h {
            let row = row_of[h - 1 - r_top];
            let line = &image.pixels[r_top * w..(r_top + 1) * w];
            for (col_px, &v) in line.iter().enumerate() {
                let k = row * gw + col_of[col_px];
                match meta.classify(v) {
                    PixelClass::Free => free_px[k] += 1,
                    PixelClass::Occupied => occ_px[k] += 1,
                    PixelClass::Unknown => {}
                }
            }
        }
        Grid::from_fn(
            gw as u32,
            gh as u32,
            cell_m,
            [meta.origin[0], meta.origin[1]],
            |c| {
                let (col, row) = (c.col as usize, c.row as usize);
                let k = row * gw + col;
                rule.is_free(free_px[k], occ_px[k], col_total[col] * row_total[row])
            },
        )
    }

    /// An all-free rectangle covering every node of `graph` plus `margin_m` on each side, for
    /// graphs that come without an occupancy image (lobby-like open spaces, user graphs).
    pub fn open_rectangle(
        graph: &PatrolGraph,
        cell_m: f64,
        margin_m: f64,
    ) -> Result<Self, GridError> {
        check_cell_size(cell_m)?;
        if !(margin_m.is_finite() && margin_m >= 0.0) {
            return Err(GridError::InvalidMeta(format!(
                "margin must be a non-negative number of metres, got {margin_m}"
            )));
        }
        let nodes = graph.nodes();
        if nodes.is_empty() {
            return Err(GridError::NoNodes);
        }
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for n in nodes {
            if !(n.x.is_finite() && n.y.is_finite()) {
                return Err(GridError::NodeOutsideGrid {
                    node: n.id,
                    x: n.x,
                    y: n.y,
                });
            }
            x0 = x0.min(n.x);
            y0 = y0.min(n.y);
            x1 = x1.max(n.x);
            y1 = y1.max(n.y);
        }
        let span = |a: f64, b: f64| ((b - a + 2.0 * margin_m) / cell_m).floor() + 1.0;
        let (w, h) = (span(x0, x1), span(y0, y1));
        // NaN or too many: both refused.
        if (w * h).is_nan() || w * h > MAX_CELLS as f64 {
            return Err(GridError::TooManyCells {
                cell_m,
                width: w,
                height: h,
                max: MAX_CELLS,
            });
        }
        Grid::from_fn(
            w as u32,
            h as u32,
            cell_m,
            [x0 - margin_m, y0 - margin_m],
            |_| true,
        )
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Edge length of a cell in metres.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }
    /// Map-frame position of the grid's lower-left corner, metres.
    pub fn origin_m(&self) -> [f64; 2] {
        self.origin
    }
    /// Number of free cells.
    pub fn free_count(&self) -> usize {
        self.free_count
    }
    /// Whether `cell` is inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.col < self.width && cell.row < self.height
    }
    /// Whether `cell` is inside the grid and free.
    pub fn is_free(&self, cell: Cell) -> bool {
        self.contains(cell) && self.free[self.index(cell)]
    }

    /// The cell containing a map-frame point, if inside the grid. A point on a cell boundary
    /// belongs to the cell above / to the right, with a tolerance of 1e-6 cells so that rounding
    /// in `x_px · resolution` (patrolling_sim vertices sit on pixel corners, often on cell
    /// corners too) cannot flip it to the other side.
    pub fn cell_at_m(&self, x: f64, y: f64) -> Option<Cell> {
        const EPS: f64 = 1e-6;
        let c = ((x - self.origin[0]) / self.cell_m + EPS).floor();
        let r = ((y - self.origin[1]) / self.cell_m + EPS).floor();
        let inside = |v: f64, n: u32| v >= 0.0 && v < f64::from(n);
        (inside(c, self.width) && inside(r, self.height)).then(|| Cell::new(c as u32, r as u32))
    }

    /// Centre of a cell in map-frame metres (y up).
    pub fn centre_m(&self, cell: Cell) -> [f64; 2] {
        [
            self.origin[0] + (f64::from(cell.col) + 0.5) * self.cell_m,
            self.origin[1] + (f64::from(cell.row) + 0.5) * self.cell_m,
        ]
    }

    /// Whether moving `dir` from `cell` is legal: target free and no corner cutting.
    pub fn can_move(&self, cell: Cell, dir: Dir) -> bool {
        self.contains(cell) && self.moves[self.index(cell)] & dir.bit() != 0
    }

    /// The neighbouring cell in direction `dir`, if inside the grid (free or not).
    pub fn neighbour(&self, cell: Cell, dir: Dir) -> Option<Cell> {
        let (dc, dr) = dir.delta();
        let col = cell.col.checked_add_signed(dc)?;
        let row = cell.row.checked_add_signed(dr)?;
        let n = Cell::new(col, row);
        self.contains(n).then_some(n)
    }

    // ---- padded-index interface for the distance fields and the movement loop ----

    /// Padded linear index of an in-grid cell.
    pub(crate) fn index(&self, cell: Cell) -> usize {
        (cell.row as usize + 1) * self.stride + cell.col as usize + 1
    }
    /// Cell of a padded index that lies inside the grid.
    pub(crate) fn cell_of_index(&self, idx: usize) -> Cell {
        Cell::new(
            (idx % self.stride) as u32 - 1,
            (idx / self.stride) as u32 - 1,
        )
    }
    /// Number of padded cells (length of per-cell arrays).
    pub(crate) fn padded_len(&self) -> usize {
        self.free.len()
    }
    /// Legal-move mask of a padded index.
    #[inline]
    pub(crate) fn moves_at(&self, idx: usize) -> u8 {
        self.moves[idx]
    }
    /// Padded index reached by `dir` from `idx` (only meaningful if the move is legal or the
    /// cell is inside the grid: the padding ring keeps it in bounds).
    #[inline]
    pub(crate) fn step_index(&self, idx: usize, dir: usize) -> usize {
        idx.wrapping_add_signed(self.offsets[dir])
    }

    fn compute_moves(&self) -> Vec<u8> {
        let mut moves = vec![0u8; self.free.len()];
        for row in 0..self.height {
            for col in 0..self.width {
                let i = self.index(Cell::new(col, row));
                if !self.free[i] {
                    continue;
                }
                let mut m = 0u8;
                for d in Dir::ALL {
                    let t = self.step_index(i, d as usize);
                    let legal = self.free[t]
                        && d.components().is_none_or(|(a, b)| {
                            self.free[self.step_index(i, a as usize)]
                                && self.free[self.step_index(i, b as usize)]
                        });
                    if legal {
                        m |= d.bit();
                    }
                }
                moves[i] = m;
            }
        }
        moves
    }
}

fn check_cell_size(cell_m: f64) -> Result<(), GridError> {
    if cell_m.is_finite() && cell_m > 0.0 {
        Ok(())
    } else {
        Err(GridError::InvalidCellSize(cell_m))
    }
}

/// Cell index along one axis for each of `n_px` pixels (pixel centre rule), clamped to the
/// last cell so that rounding can never index past the grid.
fn axis_map(n_px: usize, n_cells: usize, ratio: f64) -> Vec<usize> {
    (0..n_px)
        .map(|p| (((p as f64 + 0.5) / ratio).floor() as usize).min(n_cells - 1))
        .collect()
}

/// Pixel positions per cell along one axis, counting positions beyond the image edge too (they
/// are "unknown"), so that a border cell is judged against its full area.
fn axis_totals(n_cells: usize, ratio: f64) -> Vec<u32> {
    let mut totals = vec![0u32; n_cells];
    let mut p = 0usize;
    loop {
        let c = ((p as f64 + 0.5) / ratio).floor() as usize;
        if c >= n_cells {
            break;
        }
        totals[c] += 1;
        p += 1;
    }
    totals
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(resolution: f64) -> MapMeta {
        MapMeta {
            image: "test.pgm".into(),
            resolution,
            origin: [0.0, 0.0, 0.0],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.19,
        }
    }

    /// An image drawn with `.` = 254 (free), `#` = 0 (occupied), `?` = 205 (unknown); top first.
    fn image(rows: &[&str]) -> OccupancyImage {
        let width = rows[0].len() as u32;
        let pixels = rows
            .iter()
            .flat_map(|r| {
                r.bytes().map(|b| match b {
                    b'.' => 254,
                    b'#' => 0,
                    _ => 205,
                })
            })
            .collect();
        OccupancyImage {
            width,
            height: rows.len() as u32,
            maxval: 255,
            pixels,
        }
    }

    #[test]
    fn rows_flip_so_that_row_zero_is_the_bottom() {
        // Top-left pixel occupied, everything else free; 1 px per cell.
        let img = image(&["#..", "...", "..."]);
        let g = Grid::rasterise(&img, &meta(1.0), 1.0, &CellRule::DEFAULT).unwrap();
        assert_eq!((g.width(), g.height()), (3, 3));
        assert!(!g.is_free(Cell::new(0, 2)));
        assert!(g.is_free(Cell::new(0, 0)));
        assert_eq!(g.free_count(), 8);
    }

    #[test]
    fn default_rule_blocks_any_occupied_pixel_and_mostly_unknown_cells() {
        // 2 x 2 pixels per cell. Cells (top row first): [all free, one wall px],
        // [1 of 4 free, 3 of 4 free].
        let img = image(&["...#", "....", "??..", "?.?."]);
        let g = Grid::rasterise(&img, &meta(0.5), 1.0, &CellRule::DEFAULT).unwrap();
        assert_eq!((g.width(), g.height()), (2, 2));
        assert!(g.is_free(Cell::new(0, 1)));
        assert!(!g.is_free(Cell::new(1, 1)));
        assert!(!g.is_free(Cell::new(0, 0)));
        assert!(g.is_free(Cell::new(1, 0)));
    }

    #[test]
    fn border_cells_count_missing_pixels_as_unknown() {
        // 3 px wide at 2 px per cell: the second column of cells has 1 real px column of 2.
        let img = image(&["...", "..."]);
        let strict = CellRule {
            min_free_fraction: 0.75,
            max_occupied_fraction: 0.0,
        };
        let g = Grid::rasterise(&img, &meta(0.5), 1.0, &strict).unwrap();
        assert_eq!((g.width(), g.height()), (2, 1));
        assert!(g.is_free(Cell::new(0, 0)));
        assert!(!g.is_free(Cell::new(1, 0)));
        let lax = Grid::rasterise(&img, &meta(0.5), 1.0, &CellRule::DEFAULT).unwrap();
        assert!(lax.is_free(Cell::new(1, 0)));
    }

    #[test]
    fn a_cell_larger_than_the_map_or_too_small_is_refused_at_once_naming_cell_size() {
        let img = image(&["...", "..."]);
        // 1e9 m at 0.5 m/px once counted 2·10⁹ pixel positions before failing.
        let e = Grid::rasterise(&img, &meta(0.5), 1e9, &CellRule::DEFAULT).unwrap_err();
        assert!(matches!(e, GridError::CellLargerThanMap { .. }), "{e}");
        let e = Grid::rasterise(&img, &meta(0.5), 1e-300, &CellRule::DEFAULT)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`cell_size`"), "{e}");
        assert!(!e.contains("18446744073709551615"), "{e}");
        assert!(e.contains("a 1.000e-300 m cell"), "{e}");
    }

    #[test]
    fn non_integer_ratio_assigns_every_pixel_once() {
        let img = image(&[".......", ".......", "......."]);
        // 7 px at 0.3 m/px = 2.1 m; 1 m cells -> 3 columns, 1 row.
        let g = Grid::rasterise(&img, &meta(0.3), 1.0, &CellRule::DEFAULT).unwrap();
        assert_eq!((g.width(), g.height()), (3, 1));
        let totals = axis_totals(3, 1.0 / 0.3);
        let cols = axis_map(7, 3, 1.0 / 0.3);
        for (c, &total) in totals.iter().enumerate().take(2) {
            let in_image = cols.iter().filter(|&&x| x == c).count() as u32;
            assert_eq!(total, in_image);
        }
        assert!(totals[2] > cols.iter().filter(|&&x| x == 2).count() as u32);
    }

    #[test]
    fn metres_and_cells_round_trip_with_y_up() {
        let g = Grid::from_fn(4, 3, 0.5, [-1.0, 2.0], |_| true).unwrap();
        let c = g.cell_at_m(-0.1, 3.2).unwrap();
        assert_eq!(c, Cell::new(1, 2));
        assert_eq!(g.centre_m(c), [-0.25, 3.25]);
        assert_eq!(g.cell_at_m(1.0, 2.0), None);
        // A boundary point, slightly off by rounding, still goes up-right.
        assert_eq!(
            g.cell_at_m(-1.0 + 3.0 * 0.5 - 1e-12, 2.0),
            Some(Cell::new(3, 0))
        );
        assert_eq!(g.cell_at_m(-1.01, 2.0), None);
        for row in 0..3 {
            for col in 0..4 {
                let c = Cell::new(col, row);
                let [x, y] = g.centre_m(c);
                assert_eq!(g.cell_at_m(x, y), Some(c));
                assert_eq!(g.cell_of_index(g.index(c)), c);
            }
        }
    }

    #[test]
    fn diagonal_moves_need_both_orthogonal_cells() {
        let g = Grid::from_ascii("#.\n..", 1.0, [0.0, 0.0]).unwrap();
        // (0,0) is bottom-left; (0,1) top-left is a wall.
        let bl = Cell::new(0, 0);
        assert!(g.can_move(bl, Dir::E));
        assert!(!g.can_move(bl, Dir::N));
        assert!(!g.can_move(bl, Dir::NE), "corner cut past the wall");
        assert!(!g.can_move(Cell::new(1, 1), Dir::SW));
        assert!(g.can_move(Cell::new(1, 1), Dir::S));
        assert!(!g.can_move(Cell::new(1, 1), Dir::E), "off the grid");
    }

    #[test]
    fn rejects_bad_sizes_and_rotated_maps() {
        let img = image(&[".."]);
        assert_eq!(
            Grid::rasterise(&img, &meta(0.1), 0.0, &CellRule::DEFAULT),
            Err(GridError::InvalidCellSize(0.0))
        );
        let mut m = meta(0.1);
        m.origin[2] = 0.3;
        assert!(matches!(
            Grid::rasterise(&img, &m, 0.5, &CellRule::DEFAULT),
            Err(GridError::InvalidMeta(_))
        ));
        let bad = OccupancyImage {
            width: 3,
            height: 3,
            maxval: 255,
            pixels: vec![0; 4],
        };
        assert!(Grid::rasterise(&bad, &meta(0.1), 0.5, &CellRule::DEFAULT).is_err());
    }
}
