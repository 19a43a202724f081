//! Errors of the map file layer.
//!
//! Every variant names the source it came from (`file`: the path or label the caller passed in,
//! e.g. `maps/cumberland.graph` or `embedded:cumberland/cumberland.graph`) and where in it the
//! problem is: a 1-based line and token for text files, a byte offset for PGM images. The
//! messages are meant to be shown to a user as they are.

use std::fmt;

/// A place in a text file: 1-based line, and 1-based index of the token within that line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextPos {
    pub line: usize,
    pub token: usize,
}

impl fmt::Display for TextPos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}, token {}", self.line, self.token)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The map's yaml names an image that cannot be read as a file: without it the world
    /// would have no walls.
    #[error(
        "{yaml}: names image {image}, which {problem}; without it the world would have no \
         walls. Fix the image path, or move the .yaml away to run on the graph alone (an open \
         rectangle around the nodes)"
    )]
    MissingImage {
        yaml: String,
        image: String,
        problem: &'static str,
    },
    // ---- .graph text ----
    /// The file ends before everything the header (or a neighbour count) announced was read.
    #[error("{file}: line {line}: file ends early: expected {expected}")]
    UnexpectedEnd {
        file: String,
        /// The line of the last token in the file (where reading stopped).
        line: usize,
        expected: String,
    },
    /// Tokens remain after the last announced vertex block.
    #[error("{file}: {pos}: unexpected trailing data {found:?} after the last vertex block")]
    TrailingData {
        file: String,
        pos: TextPos,
        found: String,
    },
    /// A token that should be a number is not (or is out of range for its field).
    #[error("{file}: {pos}: expected {expected}, found {found:?}")]
    NotANumber {
        file: String,
        pos: TextPos,
        expected: String,
        found: String,
    },
    /// A number that parses but makes no sense for its field (negative cost, zero resolution).
    #[error("{file}: {pos}: bad {what} {found:?}: {reason}")]
    BadValue {
        file: String,
        pos: TextPos,
        what: String,
        found: String,
        reason: String,
    },
    /// A compass direction token other than N NE E SE S SW W NW.
    #[error("{file}: {pos}: bad direction {found:?} (expected one of N NE E SE S SW W NW)")]
    BadDirection {
        file: String,
        pos: TextPos,
        found: String,
    },
    /// Vertex blocks must carry the ids 0..N-1 in order.
    #[error("{file}: {pos}: expected vertex id {expected}, found {found}")]
    UnexpectedId {
        file: String,
        pos: TextPos,
        expected: usize,
        found: usize,
    },
    #[error(
        "{file}: {pos}: vertex {node} lists neighbour {neighbour}, but the graph has only {count} vertices"
    )]
    UnknownNeighbour {
        file: String,
        pos: TextPos,
        node: usize,
        neighbour: usize,
        count: usize,
    },
    #[error("{file}: {pos}: vertex {node} lists itself as a neighbour")]
    SelfLoop {
        file: String,
        pos: TextPos,
        node: usize,
    },
    /// An edge listed from one end only (or listed more often from one end than the other).
    #[error(
        "{file}: {pos}: vertex {from} lists neighbour {to}, but vertex {to} does not list {from} back"
    )]
    AsymmetricEdge {
        file: String,
        pos: TextPos,
        from: usize,
        to: usize,
    },
    /// `GraphFormat::Detect` read the file both ways (cannot happen, see
    /// [`super::graph_file::GraphFormat::Detect`]).
    #[error("{file}: cannot tell the .graph format: {detail}")]
    AmbiguousFormat { file: String, detail: String },
    /// `GraphFormat::Detect` read the file neither way: the first error of each reading.
    #[error(
        "{file}: not a .graph file in either header format; read with the current \
         6-number header `N W H resolution offset_x offset_y`: {current}; with the legacy \
         4-number header `N W H resolution`: {legacy}"
    )]
    UnreadableGraph {
        file: String,
        current: Box<MapError>,
        legacy: Box<MapError>,
    },

    // ---- .pgm bytes ----
    #[error("{file}: byte {offset}: not a binary PGM (magic {found:?}, expected \"P5\")")]
    PgmMagic {
        file: String,
        offset: usize,
        found: String,
    },
    #[error("{file}: byte {offset}: bad PGM header: {reason}")]
    PgmHeader {
        file: String,
        offset: usize,
        reason: String,
    },
    #[error("{file}: byte {offset}: PGM maxval {maxval} is outside 1..=65535")]
    PgmMaxval {
        file: String,
        offset: usize,
        maxval: u64,
    },
    #[error(
        "{file}: byte {offset}: PGM truncated: raster needs {needed} bytes, {available} present"
    )]
    PgmTruncated {
        file: String,
        offset: usize,
        needed: u64,
        available: usize,
    },
    #[error("{file}: byte {offset}: PGM sample {value} exceeds maxval {maxval}")]
    PgmSample {
        file: String,
        offset: usize,
        value: u16,
        maxval: u16,
    },

    // ---- line-oriented text (.yaml, initial_poses.txt) ----
    #[error("{file}: required key {key:?} missing")]
    MissingKey { file: String, key: String },
    #[error("{file}: line {line}: bad value for {key:?}: {reason} (found {found:?})")]
    BadKeyValue {
        file: String,
        line: usize,
        key: String,
        found: String,
        reason: String,
    },
    #[error("{file}: line {line}: {reason}")]
    Syntax {
        file: String,
        line: usize,
        reason: String,
    },

    // ---- looking maps up ----
    #[error("unknown map {name:?}; embedded maps: {known}")]
    UnknownMap { name: String, known: String },
    /// A generated map's name (`grid:WxH`) whose size is not one.
    #[error("map `{name}`: {reason}")]
    BadGeneratedMap { name: String, reason: String },
    #[error("{path}: not a patrol map: {reason}")]
    NotAMap { path: String, reason: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}
