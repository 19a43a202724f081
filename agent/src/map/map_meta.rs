//! The map server's `.yaml` metadata next to an occupancy image.

/// ROS map_server metadata (only the keys swarmrank uses).
#[derive(Debug, Clone, PartialEq)]
pub struct MapMeta {
    /// Image file name as written in the yaml (may be wrong upstream: see `ctcv`).
    pub image: String,
    /// Metres per pixel.
    pub resolution: f64,
    /// Pose of the image's lower-left pixel in metres: x, y, yaw.
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
}

/// What a pixel means under map_server semantics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelClass {
    Free,
    Occupied,
    Unknown,
}

impl MapMeta {
    /// Classifies a 0..=255 sample: with `negate = 0`, occupancy p = (255 - v) / 255;
    /// p > occupied_thresh is occupied, p < free_thresh is free, anything else unknown.
    pub fn classify(&self, value: u8) -> PixelClass {
        let v = f64::from(value);
        let p = if self.negate {
            v / 255.0
        } else {
            (255.0 - v) / 255.0
        };
        if p > self.occupied_thresh {
            PixelClass::Occupied
        } else if p < self.free_thresh {
            PixelClass::Free
        } else {
            PixelClass::Unknown
        }
    }
}
