//! Occupancy images: binary PGM (P5) as written by ROS map_server.
//!
//! Header rules follow netpbm: magic `P5`, then width, height and maxval as ASCII decimals
//! separated by whitespace (blank, TAB, CR, LF, VT, FF), where a `#` starts a comment that
//! runs to the next CR or LF; exactly one whitespace byte separates maxval from the raster.
//! Samples are one byte for maxval < 256, else two bytes big-endian; they are scaled to 0..=255
//! so that map_server's thresholds apply unchanged. Bytes after the raster are ignored (netpbm
//! allows several images in one file; we read the first).

use super::error::MapError;

/// A greyscale image, row-major from the TOP row (as stored in the file).
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyImage {
    pub width: u32,
    pub height: u32,
    /// The maxval of the file the image came from (samples are already scaled to 0..=255).
    pub maxval: u16,
    /// `width * height` samples scaled to 0..=255 (white = free).
    pub pixels: Vec<u8>,
}

impl OccupancyImage {
    /// Sample at column `col`, row `row` counted from the top.
    ///
    /// # Panics
    /// If the pixel is outside the image; use [`OccupancyImage::get`] for unchecked input.
    pub fn at(&self, col: u32, row: u32) -> u8 {
        self.pixels[(row as usize) * (self.width as usize) + col as usize]
    }

    /// Sample at (`col`, `row` from the top), or `None` outside the image. Takes signed
    /// coordinates so that the result of a metres → pixel conversion can be passed directly.
    pub fn get(&self, col: i64, row: i64) -> Option<u8> {
        if col < 0 || row < 0 || col >= i64::from(self.width) || row >= i64::from(self.height) {
            return None;
        }
        self.pixels
            .get((row as usize) * (self.width as usize) + col as usize)
            .copied()
    }

    /// The image as a binary PGM file with maxval 255 (used to write generated maps).
    pub fn to_pgm_bytes(&self) -> Vec<u8> {
        let mut out = format!("P5\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend_from_slice(&self.pixels);
        out
    }
}

/// Parses a binary PGM. `file` names the source in errors (which give byte offsets).
pub fn parse_pgm(bytes: &[u8], file: &str) -> Result<OccupancyImage, MapError> {
    if bytes.get(..2) != Some(b"P5".as_slice()) {
        let head = &bytes[..bytes.len().min(2)];
        return Err(MapError::PgmMagic {
            file: file.to_owned(),
            offset: 0,
            found: String::from_utf8_lossy(head).into_owned(),
        });
    }
    let mut r = HeaderReader { bytes, at: 2, file };
    let (width, w_at) = r.number("width")?;
    let (height, h_at) = r.number("height")?;
    let (maxval, m_at) = r.number("maxval")?;
    let width = r.dimension(width, w_at, "width")?;
    let height = r.dimension(height, h_at, "height")?;
    if maxval == 0 || maxval > 65535 {
        return Err(MapError::PgmMaxval {
            file: file.to_owned(),
            offset: m_at,
            maxval,
        });
    }
    let maxval = maxval as u16;
    // Exactly one whitespace byte ends the header.
    match bytes.get(r.at) {
        Some(&b) if is_space(b) => r.at += 1,
        Some(_) => return Err(r.header_error("expected one whitespace byte after maxval")),
        None => return Err(r.header_error("file ends after maxval")),
    }
    let start = r.at;
    let per_sample: u64 = if maxval < 256 { 1 } else { 2 };
    let needed = u64::from(width) * u64::from(height) * per_sample;
    let available = bytes.len() - start;
    if needed > available as u64 {
        return Err(MapError::PgmTruncated {
            file: file.to_owned(),
            offset: start,
            needed,
            available,
        });
    }
    let raster = &bytes[start..start + needed as usize];
    let mut pixels = Vec::with_capacity((u64::from(width) * u64::from(height)) as usize);
    let sample_error = |i: usize, value: u16| MapError::PgmSample {
        file: file.to_owned(),
        offset: start + i,
        value,
        maxval,
    };
    if per_sample == 1 {
        for (i, &b) in raster.iter().enumerate() {
            let v = u16::from(b);
            if v > maxval {
                return Err(sample_error(i, v));
            }
            pixels.push(scale(v, maxval));
        }
    } else {
        for (i, pair) in raster.chunks_exact(2).enumerate() {
            let v = u16::from_be_bytes([pair[0], pair[1]]);
            if v > maxval {
                return Err(sample_error(2 * i, v));
            }
            pixels.push(scale(v, maxval));
        }
    }
    Ok(OccupancyImage {
        width,
        height,
        maxval,
        pixels,
    })
}

/// `v / maxval` mapped to 0..=255 with rounding (identity for maxval 255).
fn scale(v: u16, maxval: u16) -> u8 {
    let (v, m) = (u32::from(v), u32::from(maxval));
    ((v * 255 + m / 2) / m) as u8
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c)
}

struct HeaderReader<'a> {
    bytes: &'a [u8],
    at: usize,
    file: &'a str,
}

impl HeaderReader<'_> {
    fn header_error(&self, reason: &str) -> MapError {
        MapError::PgmHeader {
            file: self.file.to_owned(),
            offset: self.at,
            reason: reason.to_owned(),
        }
    }

    /// Skips at least one whitespace byte (comments count as whitespace), then reads a decimal.
    /// Returns the value (saturated far above any valid field) and its offset.
    fn number(&mut self, what: &str) -> Result<(u64, usize), MapError> {
        let before = self.at;
        loop {
            match self.bytes.get(self.at) {
                Some(&b) if is_space(b) => self.at += 1,
                Some(b'#') => {
                    while let Some(&b) = self.bytes.get(self.at) {
                        if b == b'\n' || b == b'\r' {
                            break;
                        }
                        self.at += 1;
                    }
                }
                _ => break,
            }
        }
        if self.at == before {
            return Err(self.header_error(&format!("expected whitespace before {what}")));
        }
        let start = self.at;
        let mut value: u64 = 0;
        while let Some(&b) = self.bytes.get(self.at) {
            if !b.is_ascii_digit() {
                break;
            }
            value = value.saturating_mul(10).saturating_add(u64::from(b - b'0'));
            self.at += 1;
        }
        if self.at == start {
            return Err(self.header_error(&format!("expected {what} (a decimal number)")));
        }
        Ok((value, start))
    }

    fn dimension(&self, v: u64, at: usize, what: &str) -> Result<u32, MapError> {
        match u32::try_from(v) {
            Ok(d) if d > 0 => Ok(d),
            _ => Err(MapError::PgmHeader {
                file: self.file.to_owned(),
                offset: at,
                reason: format!("{what} {v} is not in 1..=4294967295"),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_comments_and_whitespace() {
        let mut f = b"P5\n# made by hand\r\n3\t2 # trailing\n255\n".to_vec();
        f.extend_from_slice(&[0, 100, 254, 255, 205, 1]);
        let img = parse_pgm(&f, "t.pgm").unwrap();
        assert_eq!((img.width, img.height, img.maxval), (3, 2, 255));
        assert_eq!(img.at(1, 0), 100);
        assert_eq!(img.at(0, 1), 255);
        assert_eq!(img.get(3, 0), None);
        assert_eq!(img.get(-1, 0), None);
        assert_eq!(img.get(2, 1), Some(1));
    }

    #[test]
    fn sixteen_bit_is_scaled() {
        let mut f = b"P5 2 1 65535\n".to_vec();
        f.extend_from_slice(&[0xff, 0xff, 0x80, 0x00]);
        let img = parse_pgm(&f, "t.pgm").unwrap();
        assert_eq!(img.pixels, vec![255, 128]);
        let mut f = b"P5 2 1 1000\n".to_vec();
        f.extend_from_slice(&[0x03, 0xe8, 0x01, 0xf4]);
        assert_eq!(parse_pgm(&f, "t.pgm").unwrap().pixels, vec![255, 128]);
    }

    #[test]
    fn small_maxval_is_scaled() {
        let f = b"P5 3 1 1\n\x00\x01\x00".to_vec();
        assert_eq!(parse_pgm(&f, "t.pgm").unwrap().pixels, vec![0, 255, 0]);
    }

    #[test]
    fn round_trip() {
        let img = OccupancyImage {
            width: 2,
            height: 2,
            maxval: 255,
            pixels: vec![1, 2, 3, 4],
        };
        assert_eq!(parse_pgm(&img.to_pgm_bytes(), "t.pgm").unwrap(), img);
    }

    #[test]
    fn errors_carry_offsets() {
        let e = parse_pgm(b"P6 1 1 255\n\x00", "a.pgm").unwrap_err();
        assert!(matches!(e, MapError::PgmMagic { offset: 0, .. }), "{e}");
        assert!(e.to_string().starts_with("a.pgm: byte 0:"), "{e}");
        let e = parse_pgm(b"P5 1 1 70000\n\x00", "a.pgm").unwrap_err();
        assert!(
            matches!(
                e,
                MapError::PgmMaxval {
                    offset: 7,
                    maxval: 70000,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_pgm(b"P5 1 1 0\n\x00", "a.pgm").unwrap_err();
        assert!(matches!(e, MapError::PgmMaxval { maxval: 0, .. }), "{e}");
        let e = parse_pgm(b"P5 2 2 255\n\x00\x00\x00", "a.pgm").unwrap_err();
        assert!(
            matches!(
                e,
                MapError::PgmTruncated {
                    offset: 11,
                    needed: 4,
                    available: 3,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_pgm(b"P5 1 1 10\n\x0b", "a.pgm").unwrap_err();
        assert!(
            matches!(
                e,
                MapError::PgmSample {
                    offset: 10,
                    value: 11,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_pgm(b"P5 x", "a.pgm").unwrap_err();
        assert!(matches!(e, MapError::PgmHeader { offset: 3, .. }), "{e}");
        let e = parse_pgm(b"P5 0 1 255\n", "a.pgm").unwrap_err();
        assert!(matches!(e, MapError::PgmHeader { offset: 3, .. }), "{e}");
        let e = parse_pgm(b"P5 1 1 255", "a.pgm").unwrap_err();
        assert!(matches!(e, MapError::PgmHeader { offset: 10, .. }), "{e}");
        let e = parse_pgm(b"P51 1 255\n\x00", "a.pgm").unwrap_err();
        assert!(matches!(e, MapError::PgmHeader { offset: 2, .. }), "{e}");
    }
}
