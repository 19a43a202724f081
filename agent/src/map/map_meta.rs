//! The map server's `.yaml` metadata next to an occupancy image, and the metres ↔ pixel
//! conversion it defines.
//!
//! The reader is a line parser for the flat `key: value` files map_server uses (keys `image`,
//! `resolution`, `origin: [x, y, yaw]`, `negate`, `occupied_thresh`, `free_thresh`; `#` starts a
//! comment; other keys such as `mode` are ignored). It is not a YAML parser and does not need
//! to be: nested or multi-line values are refused with a line number.

use super::error::MapError;
use super::text::{bad_value, clip, strip_comment};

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

/// The keys a map_server yaml must have (map_server refuses files without them too).
pub const REQUIRED_KEYS: [&str; 6] = [
    "image",
    "resolution",
    "origin",
    "negate",
    "occupied_thresh",
    "free_thresh",
];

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

    /// The image pixel containing the point (`x_m`, `y_m`) of the map frame, as
    /// (column, row counted from the TOP), for an image `image_height` pixels tall:
    ///
    /// `col = ⌊(x_m − origin_x)/res⌋`, `row = H − 1 − ⌊(y_m − origin_y)/res⌋`.
    ///
    /// The image's first row is its top, while map-frame y grows upward from the origin at the
    /// lower-left corner; hence the flip. A tolerance of 1e-6 px absorbs rounding so that a
    /// point on a pixel corner (every patrolling_sim vertex) lands in the pixel above-right of
    /// it, as integer pixel arithmetic would. The result may lie outside the image (check with
    /// [`super::OccupancyImage::get`]). The origin's yaw is ignored, as in most ROS nodes.
    pub fn pixel_of(&self, x_m: f64, y_m: f64, image_height: u32) -> (i64, i64) {
        const EPS: f64 = 1e-6;
        let col = ((x_m - self.origin[0]) / self.resolution + EPS).floor();
        let up = ((y_m - self.origin[1]) / self.resolution + EPS).floor();
        // `as` saturates for out-of-range floats, so absurd points cannot wrap around.
        let col = col as i64;
        let row = (i64::from(image_height) - 1).saturating_sub(up as i64);
        (col, row)
    }

    /// The map-frame centre (metres) of pixel (`col`, `row` from the top); the inverse of
    /// [`MapMeta::pixel_of`] up to the position inside the pixel.
    pub fn centre_of_pixel(&self, col: i64, row: i64, image_height: u32) -> (f64, f64) {
        let up = (i64::from(image_height) - 1).saturating_sub(row);
        (
            self.origin[0] + (col as f64 + 0.5) * self.resolution,
            self.origin[1] + (up as f64 + 0.5) * self.resolution,
        )
    }
}

/// Parses map_server yaml text. `file` names the source in errors.
pub fn parse_map_meta(text: &str, file: &str) -> Result<MapMeta, MapError> {
    let mut image = None;
    let mut resolution = None;
    let mut origin = None;
    let mut negate = None;
    let mut occupied = None;
    let mut free = None;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = strip_comment(raw).trim();
        if line.is_empty() || line == "---" {
            continue;
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(MapError::Syntax {
                file: file.to_owned(),
                line: line_no,
                reason: format!("expected `key: value`, found {:?}", clip(line)),
            });
        };
        let key = key.trim();
        let value = value.trim();
        let bad = |reason: &str| bad_value(file, line_no, key, value, reason);
        let slot_taken = match key {
            "image" => {
                let name = unquote(value);
                if name.is_empty() {
                    return Err(bad("empty file name"));
                }
                image.replace(name.to_owned()).is_some()
            }
            "resolution" => {
                let r = number(value).ok_or_else(|| bad("not a number"))?;
                if r <= 0.0 {
                    return Err(bad("must be positive"));
                }
                resolution.replace(r).is_some()
            }
            "origin" => origin
                .replace(parse_origin(value).ok_or_else(|| bad("expected [x, y, yaw]"))?)
                .is_some(),
            "negate" => {
                let b = match value {
                    "0" | "false" | "False" => false,
                    "1" | "true" | "True" => true,
                    _ => return Err(bad("expected 0 or 1")),
                };
                negate.replace(b).is_some()
            }
            "occupied_thresh" => occupied
                .replace(threshold(value).ok_or_else(|| bad("expected a number in 0..=1"))?)
                .is_some(),
            "free_thresh" => free
                .replace(threshold(value).ok_or_else(|| bad("expected a number in 0..=1"))?)
                .is_some(),
            _ => false,
        };
        if slot_taken {
            return Err(MapError::Syntax {
                file: file.to_owned(),
                line: line_no,
                reason: format!("key {key:?} given twice"),
            });
        }
    }
    let missing = |key: &str| MapError::MissingKey {
        file: file.to_owned(),
        key: key.to_owned(),
    };
    Ok(MapMeta {
        image: image.ok_or_else(|| missing("image"))?,
        resolution: resolution.ok_or_else(|| missing("resolution"))?,
        origin: origin.ok_or_else(|| missing("origin"))?,
        negate: negate.ok_or_else(|| missing("negate"))?,
        occupied_thresh: occupied.ok_or_else(|| missing("occupied_thresh"))?,
        free_thresh: free.ok_or_else(|| missing("free_thresh"))?,
    })
}

fn unquote(v: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = v.strip_prefix(q).and_then(|s| s.strip_suffix(q)) {
            return inner;
        }
    }
    v
}

fn number(v: &str) -> Option<f64> {
    unquote(v)
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
}

fn threshold(v: &str) -> Option<f64> {
    number(v).filter(|x| (0.0..=1.0).contains(x))
}

fn parse_origin(v: &str) -> Option<[f64; 3]> {
    let inner = v.strip_prefix('[')?.strip_suffix(']')?;
    let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
    match parts.as_slice() {
        [x, y, yaw] => Some([number(x)?, number(y)?, number(yaw)?]),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUMBERLAND: &str = "image: cumberland.pgm\nresolution: 0.075\n\
        origin: [0.000000, 0.000000, 0.000000]\n\
        negate: 0       #se negate=1 -> preto-free & branco-obstaculos\n\
        occupied_thresh: 0.65\nfree_thresh: 0.19";

    #[test]
    fn parses_upstream_yaml() {
        let m = parse_map_meta(CUMBERLAND, "c.yaml").unwrap();
        assert_eq!(m.image, "cumberland.pgm");
        assert_eq!(m.resolution, 0.075);
        assert_eq!(m.origin, [0.0, 0.0, 0.0]);
        assert!(!m.negate);
        assert_eq!((m.occupied_thresh, m.free_thresh), (0.65, 0.19));
        let crlf = CUMBERLAND.replace('\n', "\r\n") + "\r\nmode: trinary\r\n";
        assert_eq!(parse_map_meta(&crlf, "c.yaml").unwrap(), m);
    }

    #[test]
    fn errors_name_file_line_and_key() {
        let e =
            parse_map_meta(&CUMBERLAND.replace("resolution: 0.075\n", ""), "c.yaml").unwrap_err();
        assert!(
            matches!(&e, MapError::MissingKey { key, .. } if key == "resolution"),
            "{e}"
        );
        assert!(e.to_string().starts_with("c.yaml:"), "{e}");
        let e = parse_map_meta(&CUMBERLAND.replace("0.075", "0.07x"), "c.yaml").unwrap_err();
        assert!(
            matches!(&e, MapError::BadKeyValue { line: 2, key, .. } if key == "resolution"),
            "{e}"
        );
        let e = parse_map_meta(&CUMBERLAND.replace(", 0.000000]", "]"), "c.yaml").unwrap_err();
        assert!(
            matches!(&e, MapError::BadKeyValue { line: 3, key, .. } if key == "origin"),
            "{e}"
        );
        let e =
            parse_map_meta(&CUMBERLAND.replace("negate: 0", "negate: 2"), "c.yaml").unwrap_err();
        assert!(matches!(&e, MapError::BadKeyValue { line: 4, .. }), "{e}");
        let e =
            parse_map_meta(&(CUMBERLAND.to_owned() + "\nfree_thresh: 0.2"), "c.yaml").unwrap_err();
        assert!(matches!(&e, MapError::Syntax { line: 7, .. }), "{e}");
        let e = parse_map_meta("image x.pgm", "c.yaml").unwrap_err();
        assert!(matches!(&e, MapError::Syntax { line: 1, .. }), "{e}");
    }

    #[test]
    fn pixel_conversion_flips_rows() {
        let m = MapMeta {
            image: String::new(),
            resolution: 0.05,
            origin: [-29.675, -7.4, 0.0],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
        };
        // ctcv vertex pixel (434, 100) → metres → back to the same pixel, flipped.
        let (x, y) = (434.0 * 0.05 - 29.675, 100.0 * 0.05 - 7.4);
        assert_eq!(m.pixel_of(x, y, 296), (434, 195));
        assert_eq!(m.pixel_of(m.origin[0], m.origin[1], 296), (0, 295));
        let (cx, cy) = m.centre_of_pixel(434, 195, 296);
        assert_eq!(m.pixel_of(cx, cy, 296), (434, 195));
        assert_eq!(m.pixel_of(f64::INFINITY, f64::NAN, 296).0, i64::MAX);
    }
}
