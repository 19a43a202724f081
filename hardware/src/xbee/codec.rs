//! Framing: the encoder (frame → bytes on the wire) and the incremental, resynchronising
//! [`Decoder`] (bytes → [`Event`]s), for API mode 1 (no escaping) and 2 (escaped).
//!
//! Wire format (docs/hardware.md, XBee): `7E`, length (2 bytes, big-endian, counting the unescaped
//! frame data), frame data, checksum `0xFF - (sum of frame data & 0xFF)`. In AP=2 every byte after
//! the delimiter (length, data and checksum) has `7E 7D 11 13` escaped as `7D (b ^ 0x20)`.
//!
//! # Resynchronisation
//! * Bytes before a start delimiter are dropped as [`DropReason::Garbage`].
//! * **AP=1:** a `7E` may legally appear inside a frame, so a `7E` is only a *candidate* start.
//!   A candidate whose length is 0 or above [`DecoderConfig::max_frame_len`]
//!   ([`DropReason::BadLength`]) or whose checksum fails ([`DropReason::BadChecksum`]) costs only
//!   its own delimiter: the decoder drops the bytes up to the *next* `7E` after it and tries
//!   again there, so a real frame hidden behind a false start is still found. A wrong length
//!   shows up as a checksum failure (the checksum is read at the wrong place).
//! * **AP=2:** a raw `7E` is always a start. A frame interrupted by one is
//!   [`DropReason::Truncated`] (its length was wrong, or bytes were lost); `7D 7E` is a
//!   [`DropReason::BadEscape`].
//! * A frame with a good checksum but a body too short for its known type is
//!   [`DropReason::Malformed`]. Unknown types are not errors: they come out as [`Frame::Raw`].
//! * A partial frame at the end of the input stays buffered until more bytes arrive, or until
//!   [`Decoder::flush`] (end of file, or a silent line) declares it [`DropReason::Truncated`].
//!
//! Every byte pushed ends up in exactly one event (a frame or a drop), so the `len` fields of
//! the events add up to the bytes consumed. Nothing here panics on any input.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::frame::{Frame, FrameError};

/// Start delimiter.
pub const START: u8 = 0x7E;
/// Escape byte (AP=2).
pub const ESCAPE: u8 = 0x7D;
pub const XON: u8 = 0x11;
pub const XOFF: u8 = 0x13;

/// Whether `b` must be escaped in AP=2.
pub fn needs_escape(b: u8) -> bool {
    matches!(b, START | ESCAPE | XON | XOFF)
}

/// The radio's `AP` setting: API without (1) or with (2) escaped characters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum ApiMode {
    Ap1,
    Ap2,
}

impl ApiMode {
    pub fn number(self) -> u8 {
        match self {
            ApiMode::Ap1 => 1,
            ApiMode::Ap2 => 2,
        }
    }
}

impl TryFrom<u8> for ApiMode {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            1 => Ok(ApiMode::Ap1),
            2 => Ok(ApiMode::Ap2),
            0 => Err("AP=0 is transparent mode (no frames); set the radio to AP=1 or AP=2".into()),
            other => Err(format!("API mode must be 1 or 2, got {other}")),
        }
    }
}

impl From<ApiMode> for u8 {
    fn from(m: ApiMode) -> u8 {
        m.number()
    }
}

impl std::fmt::Display for ApiMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "AP={}", self.number())
    }
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EncodeError {
    #[error("frame data is empty (a frame needs at least its type byte)")]
    Empty,
    #[error("frame data is {0} bytes; the length field holds at most 65535")]
    TooLong(usize),
}

/// `0xFF - (sum & 0xFF)` over the frame data.
pub fn checksum(data: &[u8]) -> u8 {
    0xFF - data.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

fn put(out: &mut Vec<u8>, b: u8, mode: ApiMode) {
    if mode == ApiMode::Ap2 && needs_escape(b) {
        out.push(ESCAPE);
        out.push(b ^ 0x20);
    } else {
        out.push(b);
    }
}

/// Wraps raw frame data (type byte first) into a wire frame.
pub fn encode_data(data: &[u8], mode: ApiMode) -> Result<Vec<u8>, EncodeError> {
    if data.is_empty() {
        return Err(EncodeError::Empty);
    }
    let len = u16::try_from(data.len()).map_err(|_| EncodeError::TooLong(data.len()))?;
    let mut out = Vec::with_capacity(data.len() + 8);
    out.push(START);
    for b in len.to_be_bytes() {
        put(&mut out, b, mode);
    }
    for &b in data {
        put(&mut out, b, mode);
    }
    put(&mut out, checksum(data), mode);
    Ok(out)
}

/// Encodes a frame for the wire.
pub fn encode(frame: &Frame, mode: ApiMode) -> Result<Vec<u8>, EncodeError> {
    encode_data(&frame.to_data(), mode)
}

/// Why bytes were dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    /// Bytes outside any frame (before a start delimiter, or after a failed candidate).
    Garbage,
    /// The checksum did not add up.
    BadChecksum,
    /// Length 0 or above the configured maximum.
    BadLength,
    /// The frame was cut short (AP=2: a new delimiter arrived; or flushed while incomplete).
    Truncated,
    /// AP=2: an escape byte followed by a start delimiter.
    BadEscape,
    /// Checksum fine, but too short (or the wrong size) for its frame type.
    Malformed,
}

impl DropReason {
    pub fn name(self) -> &'static str {
        match self {
            DropReason::Garbage => "garbage",
            DropReason::BadChecksum => "bad_checksum",
            DropReason::BadLength => "bad_length",
            DropReason::Truncated => "truncated",
            DropReason::BadEscape => "bad_escape",
            DropReason::Malformed => "malformed",
        }
    }
}

/// A decoded frame and where it was in the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodedFrame {
    pub frame: Frame,
    /// Offset of its start delimiter from the first byte ever pushed.
    pub offset: u64,
    /// Bytes it occupied on the wire (escapes included).
    pub wire_len: usize,
}

/// Bytes the decoder threw away.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dropped {
    pub reason: DropReason,
    pub offset: u64,
    /// Bytes consumed by this drop.
    pub len: usize,
    /// The frame type byte, when one was read (checksum or malformed drops).
    pub frame_type: Option<u8>,
    /// The length field, when one was read.
    pub claimed_len: Option<u16>,
}

/// One output of the decoder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event {
    Frame(DecodedFrame),
    Dropped(Dropped),
}

/// Counts of what the decoder dropped, by reason. Garbage is counted in bytes, the rest in
/// frames (candidates).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DropCounts {
    pub garbage_bytes: u64,
    pub bad_checksum: u64,
    pub bad_length: u64,
    pub truncated: u64,
    pub bad_escape: u64,
    pub malformed: u64,
}

impl DropCounts {
    /// Dropped frames (all reasons except garbage).
    pub fn frames(&self) -> u64 {
        self.bad_checksum + self.bad_length + self.truncated + self.bad_escape + self.malformed
    }
    fn count(&mut self, d: &Dropped) {
        match d.reason {
            DropReason::Garbage => self.garbage_bytes += d.len as u64,
            DropReason::BadChecksum => self.bad_checksum += 1,
            DropReason::BadLength => self.bad_length += 1,
            DropReason::Truncated => self.truncated += 1,
            DropReason::BadEscape => self.bad_escape += 1,
            DropReason::Malformed => self.malformed += 1,
        }
    }
}

/// Running totals of a decoder.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DecoderStats {
    /// Bytes pushed.
    pub bytes_in: u64,
    /// Frames decoded.
    pub frames: u64,
    pub drops: DropCounts,
    /// `7D` followed by `5E 5D 31 33` anywhere in the input: in an AP=1 stream these pairs are
    /// rare, in AP=2 traffic they are everywhere (every 64-bit address has one). A high count
    /// with many AP=1 drops means the radio is in AP=2.
    pub escape_pairs: u64,
}

/// Decoder settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecoderConfig {
    pub mode: ApiMode,
    /// Largest length field accepted. The largest frame the radios in question produce is a
    /// receive packet with a 255-byte payload (under 300 bytes); the default leaves room for
    /// other firmware while bounding how long a false AP=1 start can hold frames back.
    pub max_frame_len: u16,
}

impl DecoderConfig {
    pub fn new(mode: ApiMode) -> Self {
        DecoderConfig {
            mode,
            max_frame_len: 1024,
        }
    }
}

/// The incremental decoder: [`Decoder::push`] bytes, then drain [`Decoder::next_event`].
#[derive(Debug, Clone)]
pub struct Decoder {
    config: DecoderConfig,
    buf: Vec<u8>,
    /// Index in `buf` of the first unconsumed byte.
    start: usize,
    /// Stream offset of `buf[start]`.
    offset: u64,
    /// Set by [`Decoder::flush`]: an incomplete frame is dropped instead of waited for.
    flushing: bool,
    last_byte_was_escape: bool,
    stats: DecoderStats,
}

enum Step {
    /// Not enough bytes yet.
    Wait,
    /// Consume `len` bytes as this event.
    Emit(usize, EventKind),
}

enum EventKind {
    Frame(Frame),
    Drop {
        reason: DropReason,
        frame_type: Option<u8>,
        claimed_len: Option<u16>,
    },
}

impl Decoder {
    pub fn new(config: DecoderConfig) -> Self {
        Decoder {
            config,
            buf: Vec::new(),
            start: 0,
            offset: 0,
            flushing: false,
            last_byte_was_escape: false,
            stats: DecoderStats::default(),
        }
    }

    /// A decoder for `mode` with default settings.
    pub fn with_mode(mode: ApiMode) -> Self {
        Decoder::new(DecoderConfig::new(mode))
    }

    pub fn config(&self) -> &DecoderConfig {
        &self.config
    }

    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Bytes buffered but not yet consumed (a partial frame).
    pub fn pending(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Appends bytes to the input.
    pub fn push(&mut self, bytes: &[u8]) {
        self.stats.bytes_in += bytes.len() as u64;
        for &b in bytes {
            if self.last_byte_was_escape && matches!(b, 0x5E | 0x5D | 0x31 | 0x33) {
                self.stats.escape_pairs += 1;
            }
            self.last_byte_was_escape = b == ESCAPE;
        }
        if self.start > 0 && self.start * 2 >= self.buf.len() {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
        self.flushing = false;
    }

    /// The next frame or drop, or `None` when the buffered bytes are not enough to decide.
    pub fn next_event(&mut self) -> Option<Event> {
        let step = {
            let b = &self.buf[self.start..];
            if b.is_empty() {
                return None;
            }
            match self.config.mode {
                ApiMode::Ap1 => self.step_ap1(b),
                ApiMode::Ap2 => self.step_ap2(b),
            }
        };
        match step {
            Step::Wait => None,
            Step::Emit(len, kind) => {
                let offset = self.offset;
                self.start += len;
                self.offset += len as u64;
                let ev = match kind {
                    EventKind::Frame(frame) => {
                        self.stats.frames += 1;
                        Event::Frame(DecodedFrame {
                            frame,
                            offset,
                            wire_len: len,
                        })
                    }
                    EventKind::Drop {
                        reason,
                        frame_type,
                        claimed_len,
                    } => {
                        let d = Dropped {
                            reason,
                            offset,
                            len,
                            frame_type,
                            claimed_len,
                        };
                        self.stats.drops.count(&d);
                        Event::Dropped(d)
                    }
                };
                Some(ev)
            }
        }
    }

    /// Pushes `bytes` and returns every event they complete.
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<Event> {
        self.push(bytes);
        self.drain()
    }

    /// All events available now.
    pub fn drain(&mut self) -> Vec<Event> {
        std::iter::from_fn(|| self.next_event()).collect()
    }

    /// Declares the input finished (end of a capture, or a silent line): an incomplete frame is
    /// dropped as truncated (in AP=1 only its delimiter, so complete frames buffered behind a
    /// false start still come out). Returns every remaining event; afterwards nothing is
    /// buffered. Pushing again resumes normal operation.
    pub fn flush(&mut self) -> Vec<Event> {
        self.flushing = true;
        let events = self.drain();
        self.flushing = false;
        events
    }

    /// Index (within `b`) of the first start delimiter at or after `from`, else `b.len()`.
    fn next_start(b: &[u8], from: usize) -> usize {
        b.iter()
            .skip(from)
            .position(|&x| x == START)
            .map_or(b.len(), |p| p + from)
    }

    fn garbage_or_wait(&self, b: &[u8]) -> Option<Step> {
        if b[0] == START {
            return None;
        }
        let n = Self::next_start(b, 0);
        Some(Step::Emit(
            n,
            EventKind::Drop {
                reason: DropReason::Garbage,
                frame_type: None,
                claimed_len: None,
            },
        ))
    }

    fn drop_to_next_start(b: &[u8], reason: DropReason, ft: Option<u8>, cl: Option<u16>) -> Step {
        Step::Emit(
            Self::next_start(b, 1),
            EventKind::Drop {
                reason,
                frame_type: ft,
                claimed_len: cl,
            },
        )
    }

    fn finish_frame(data: &[u8], wire_len: usize, claimed: u16) -> Step {
        match Frame::from_data(data) {
            Ok(f) => Step::Emit(wire_len, EventKind::Frame(f)),
            Err(FrameError::Malformed { frame_type, .. }) => Step::Emit(
                wire_len,
                EventKind::Drop {
                    reason: DropReason::Malformed,
                    frame_type: Some(frame_type),
                    claimed_len: Some(claimed),
                },
            ),
            // Length 0 is refused before parsing; kept total anyway.
            Err(FrameError::Empty) => Step::Emit(
                wire_len,
                EventKind::Drop {
                    reason: DropReason::BadLength,
                    frame_type: None,
                    claimed_len: Some(claimed),
                },
            ),
        }
    }

    fn step_ap1(&self, b: &[u8]) -> Step {
        if let Some(s) = self.garbage_or_wait(b) {
            return s;
        }
        if b.len() < 3 {
            return self.incomplete(b);
        }
        let claimed = u16::from_be_bytes([b[1], b[2]]);
        let len = usize::from(claimed);
        if claimed == 0 || claimed > self.config.max_frame_len {
            return Self::drop_to_next_start(b, DropReason::BadLength, None, Some(claimed));
        }
        if b.len() < len + 4 {
            return self.incomplete(b);
        }
        let data = &b[3..3 + len];
        if checksum(data) != b[3 + len] {
            return Self::drop_to_next_start(
                b,
                DropReason::BadChecksum,
                Some(data[0]),
                Some(claimed),
            );
        }
        Self::finish_frame(data, len + 4, claimed)
    }

    fn step_ap2(&self, b: &[u8]) -> Step {
        if let Some(s) = self.garbage_or_wait(b) {
            return s;
        }
        // Unescape after the delimiter until the frame is complete.
        let mut un: Vec<u8> = Vec::with_capacity(16);
        let mut need: Option<usize> = None; // unescaped bytes needed: 2 + len + 1
        let mut i = 1;
        loop {
            if let Some(n) = need
                && un.len() == n
            {
                let claimed = u16::from_be_bytes([un[0], un[1]]);
                let data = &un[2..n - 1];
                if checksum(data) != un[n - 1] {
                    return Step::Emit(
                        i,
                        EventKind::Drop {
                            reason: DropReason::BadChecksum,
                            frame_type: Some(data[0]),
                            claimed_len: Some(claimed),
                        },
                    );
                }
                return Self::finish_frame(data, i, claimed);
            }
            let Some(&x) = b.get(i) else {
                return self.incomplete(b);
            };
            let claimed = (un.len() >= 2).then(|| u16::from_be_bytes([un[0], un[1]]));
            if x == START {
                return Step::Emit(
                    i,
                    EventKind::Drop {
                        reason: DropReason::Truncated,
                        frame_type: un.get(2).copied(),
                        claimed_len: claimed,
                    },
                );
            }
            let v = if x == ESCAPE {
                let Some(&y) = b.get(i + 1) else {
                    return self.incomplete(b);
                };
                if y == START {
                    return Step::Emit(
                        i + 1,
                        EventKind::Drop {
                            reason: DropReason::BadEscape,
                            frame_type: un.get(2).copied(),
                            claimed_len: claimed,
                        },
                    );
                }
                i += 2;
                y ^ 0x20
            } else {
                i += 1;
                x
            };
            un.push(v);
            if un.len() == 2 {
                let claimed = u16::from_be_bytes([un[0], un[1]]);
                if claimed == 0 || claimed > self.config.max_frame_len {
                    return Step::Emit(
                        Self::next_start(b, i),
                        EventKind::Drop {
                            reason: DropReason::BadLength,
                            frame_type: None,
                            claimed_len: Some(claimed),
                        },
                    );
                }
                need = Some(2 + usize::from(claimed) + 1);
            }
        }
    }

    /// An incomplete frame at the end of the buffer: wait, unless flushing.
    fn incomplete(&self, b: &[u8]) -> Step {
        if !self.flushing {
            return Step::Wait;
        }
        let claimed = (b.len() >= 3 && self.config.mode == ApiMode::Ap1)
            .then(|| u16::from_be_bytes([b[1], b[2]]));
        let n = match self.config.mode {
            // Only the delimiter is suspect; complete frames may follow it.
            ApiMode::Ap1 => Self::next_start(b, 1),
            ApiMode::Ap2 => b.len(),
        };
        Step::Emit(
            n,
            EventKind::Drop {
                reason: DropReason::Truncated,
                frame_type: None,
                claimed_len: claimed,
            },
        )
    }
}

/// Decodes a complete capture (pushes everything, then flushes).
pub fn decode_all(bytes: &[u8], mode: ApiMode) -> (Vec<Event>, DecoderStats) {
    let mut d = Decoder::with_mode(mode);
    let mut events = d.feed(bytes);
    events.extend(d.flush());
    (events, *d.stats())
}

/// Guesses the API mode of a capture: the mode that decodes strictly more frames, or `None`
/// when both decode equally many (for example when no frame contains a byte that needs
/// escaping, in which case either mode reads it correctly).
pub fn guess_mode(bytes: &[u8]) -> Option<ApiMode> {
    let (_, s1) = decode_all(bytes, ApiMode::Ap1);
    let (_, s2) = decode_all(bytes, ApiMode::Ap2);
    match s1.frames.cmp(&s2.frames) {
        std::cmp::Ordering::Greater => Some(ApiMode::Ap1),
        std::cmp::Ordering::Less => Some(ApiMode::Ap2),
        std::cmp::Ordering::Equal => None,
    }
}
