//! Occupancy images: binary PGM (P5) as written by ROS map_server.

/// A greyscale image, row-major from the TOP row (as stored in the file).
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyImage {
    pub width: u32,
    pub height: u32,
    pub maxval: u16,
    /// `width * height` samples scaled to 0..=255 (white = free).
    pub pixels: Vec<u8>,
}

impl OccupancyImage {
    /// Sample at column `col`, row `row` counted from the top.
    pub fn at(&self, col: u32, row: u32) -> u8 {
        self.pixels[(row as usize) * (self.width as usize) + col as usize]
    }
}
