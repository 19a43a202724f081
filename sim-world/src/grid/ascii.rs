//! ASCII drawings of a [`Grid`]: `.` free, `#` blocked, top row first (as it reads). Used by
//! tests and hand-made worlds, and to look at a rasterised map.

use super::cell::Cell;
use super::error::GridError;
use super::raster::Grid;

impl Grid {
    /// Parses an ASCII drawing: one line per row, TOP row first (as it reads), `.` free and `#`
    /// blocked; blank lines and surrounding whitespace are ignored. Meant for tests and
    /// hand-made worlds.
    pub fn from_ascii(drawing: &str, cell_m: f64, origin: [f64; 2]) -> Result<Self, GridError> {
        let rows: Vec<(usize, &str)> = drawing
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty())
            .collect();
        let height = rows.len();
        let width = rows.first().map_or(0, |(_, l)| l.chars().count());
        let mut cells = Vec::with_capacity(width * height);
        for &(line, l) in rows.iter().rev() {
            if l.chars().count() != width {
                return Err(GridError::BadAscii {
                    line,
                    reason: format!("expected {width} characters"),
                });
            }
            for ch in l.chars() {
                match ch {
                    '.' => cells.push(true),
                    '#' => cells.push(false),
                    other => {
                        return Err(GridError::BadAscii {
                            line,
                            reason: format!("unexpected character {other:?}"),
                        });
                    }
                }
            }
        }
        let w = u32::try_from(width).unwrap_or(u32::MAX);
        let h = u32::try_from(height).unwrap_or(u32::MAX);
        Grid::from_fn(w, h, cell_m, origin, |c| {
            cells[c.row as usize * width + c.col as usize]
        })
    }

    /// The drawing [`Grid::from_ascii`] reads (top row first); handy to look at a rasterised map.
    pub fn to_ascii(&self) -> String {
        let mut s = String::with_capacity((self.width() as usize + 1) * self.height() as usize);
        for row in (0..self.height()).rev() {
            for col in 0..self.width() {
                s.push(if self.is_free(Cell::new(col, row)) {
                    '.'
                } else {
                    '#'
                });
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_round_trips_and_rejects_ragged_rows() {
        let art = "#..#\n....\n##.#\n";
        let g = Grid::from_ascii(art, 1.0, [0.0, 0.0]).unwrap();
        assert_eq!(g.to_ascii(), art);
        assert!(matches!(
            Grid::from_ascii("..\n...", 1.0, [0.0, 0.0]),
            Err(GridError::BadAscii { line: 2, .. })
        ));
        assert!(Grid::from_ascii("", 1.0, [0.0, 0.0]).is_err());
    }
}
