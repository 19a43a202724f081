//! How a recording's chunks are compressed (`--mcap-compression`), and what each choice costs.
//!
//! Measured on a 2 000-step recording of `swarmrank run` (cumberland, 8 robots; BENCHMARKS.md,
//! "Watching a run"): LZ4 makes the file about 4× smaller than none for about 1.8× the writer's
//! instructions; zstd (level 1, one thread) another quarter smaller than LZ4 for still more
//! instructions. The `mcap` crate feeds each record to the compressor in several small writes
//! (opcode, length, header fields, data) and offers no buffer in front of it, so with LZ4 the
//! writer's cost follows the number of messages as much as their bytes.

use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChunkCompression {
    /// Fast, and what Foxglove and the `mcap` CLI read everywhere.
    #[default]
    Lz4,
    /// Smallest files, slowest to write.
    Zstd,
    /// Chunks stored as they are: the cheapest recording, about 4× the bytes of LZ4.
    None,
}

impl ChunkCompression {
    pub fn name(self) -> &'static str {
        match self {
            ChunkCompression::Lz4 => "lz4",
            ChunkCompression::Zstd => "zstd",
            ChunkCompression::None => "none",
        }
    }

    /// The `mcap` crate's setting.
    pub(crate) fn mcap(self) -> Option<mcap::Compression> {
        match self {
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::None => None,
        }
    }

    /// The `mcap` crate's compression level: zstd's fastest (its default, 3, costs about 7 %
    /// more writer time for 6 % fewer bytes); LZ4's default.
    pub(crate) fn level(self) -> u32 {
        match self {
            ChunkCompression::Zstd => 1,
            ChunkCompression::Lz4 | ChunkCompression::None => 0,
        }
    }
}

impl fmt::Display for ChunkCompression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not `lz4`, `zstd` or `none`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown MCAP compression {0:?} (lz4, zstd or none)")]
pub struct UnknownCompression(pub String);

impl FromStr for ChunkCompression {
    type Err = UnknownCompression;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "lz4" => Ok(ChunkCompression::Lz4),
            "zstd" => Ok(ChunkCompression::Zstd),
            "none" => Ok(ChunkCompression::None),
            other => Err(UnknownCompression(other.to_string())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back() {
        for c in [
            ChunkCompression::Lz4,
            ChunkCompression::Zstd,
            ChunkCompression::None,
        ] {
            assert_eq!(c.name().parse::<ChunkCompression>(), Ok(c));
        }
        assert!("gzip".parse::<ChunkCompression>().is_err());
    }
}
