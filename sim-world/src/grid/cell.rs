//! Grid cells and the eight king moves between them.
//!
//! A [`Cell`] is addressed by column and row with the row counted from the BOTTOM, so that
//! cell coordinates grow in the same direction as the map frame's metres (y up). The image
//! rows (counted from the top) are converted once, in the rasteriser, and nowhere else.

use serde::{Deserialize, Serialize};

/// One cell of the movement grid; `row` counts from the bottom (y up).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    pub col: u32,
    pub row: u32,
}

impl Cell {
    pub const fn new(col: u32, row: u32) -> Self {
        Cell { col, row }
    }

    /// Chebyshev distance: the number of king moves between two cells on an empty grid.
    pub fn chebyshev(self, other: Cell) -> u32 {
        self.col
            .abs_diff(other.col)
            .max(self.row.abs_diff(other.row))
    }

    /// Whether `other` is one king move away (not the same cell).
    pub fn is_king_neighbour(self, other: Cell) -> bool {
        self.chebyshev(other) == 1
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({}, {})", self.col, self.row)
    }
}

/// The eight moves, in the movement layer's preference order: the four straight moves first
/// (a straight step never needs a corner check, so it is the "safer" choice when several moves
/// are equally good), then the diagonals. The order is part of the determinism contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Dir {
    N = 0,
    E = 1,
    S = 2,
    W = 3,
    NE = 4,
    SE = 5,
    SW = 6,
    NW = 7,
}

impl Dir {
    /// All moves in preference order (straight before diagonal, then clockwise from north).
    pub const ALL: [Dir; 8] = [
        Dir::N,
        Dir::E,
        Dir::S,
        Dir::W,
        Dir::NE,
        Dir::SE,
        Dir::SW,
        Dir::NW,
    ];

    /// Column and row change (row up = +1).
    pub const fn delta(self) -> (i32, i32) {
        match self {
            Dir::N => (0, 1),
            Dir::E => (1, 0),
            Dir::S => (0, -1),
            Dir::W => (-1, 0),
            Dir::NE => (1, 1),
            Dir::SE => (1, -1),
            Dir::SW => (-1, -1),
            Dir::NW => (-1, 1),
        }
    }

    pub const fn is_diagonal(self) -> bool {
        (self as u8) >= 4
    }

    /// For a diagonal, the two straight moves whose cells it passes between; a diagonal is
    /// legal only if both of those cells are free (no corner cutting).
    pub const fn components(self) -> Option<(Dir, Dir)> {
        match self {
            Dir::NE => Some((Dir::E, Dir::N)),
            Dir::SE => Some((Dir::E, Dir::S)),
            Dir::SW => Some((Dir::W, Dir::S)),
            Dir::NW => Some((Dir::W, Dir::N)),
            _ => None,
        }
    }

    /// Bit of this move in a per-cell legal-move mask.
    pub const fn bit(self) -> u8 {
        1 << (self as u8)
    }

    /// The move between two king-neighbouring cells, if they are neighbours.
    pub fn between(from: Cell, to: Cell) -> Option<Dir> {
        let dc = i64::from(to.col) - i64::from(from.col);
        let dr = i64::from(to.row) - i64::from(from.row);
        Dir::ALL
            .into_iter()
            .find(|d| (i64::from(d.delta().0), i64::from(d.delta().1)) == (dc, dr))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_moves_come_first_and_bits_are_distinct() {
        let mut mask = 0u8;
        for (i, d) in Dir::ALL.iter().enumerate() {
            assert_eq!(d.is_diagonal(), i >= 4);
            assert_eq!(mask & d.bit(), 0);
            mask |= d.bit();
        }
        assert_eq!(mask, 0xFF);
    }

    #[test]
    fn diagonal_components_sum_to_the_diagonal() {
        for d in Dir::ALL {
            if let Some((a, b)) = d.components() {
                let (da, db) = (a.delta(), b.delta());
                assert_eq!((da.0 + db.0, da.1 + db.1), d.delta());
            } else {
                assert!(!d.is_diagonal());
            }
        }
    }

    #[test]
    fn between_finds_the_move() {
        let c = Cell::new(5, 5);
        assert_eq!(Dir::between(c, Cell::new(6, 6)), Some(Dir::NE));
        assert_eq!(Dir::between(c, Cell::new(5, 4)), Some(Dir::S));
        assert_eq!(Dir::between(c, Cell::new(7, 5)), None);
        assert_eq!(Dir::between(c, c), None);
        assert!(c.is_king_neighbour(Cell::new(4, 6)));
        assert!(!c.is_king_neighbour(c));
    }
}
