//! swarmrank's own XBee API codec: pure, no I/O (bytes in → frames out, frames in → bytes out).
//!
//! * [`frame`]: the typed frames (0x08, 0x88, 0x17, 0x97, 0x90, 0x80, 0x81, 0x82, 0x83, 0x8A;
//!   anything else as [`Frame::Raw`]) and their frame-data layout;
//! * [`codec`]: framing for API mode 1 and 2, the encoder and the resynchronising incremental
//!   [`Decoder`] with drop counts;
//! * [`describe`]: JSON descriptions for the `decode` tool and logs.

pub mod codec;
pub mod describe;
pub mod frame;

pub use codec::{
    ApiMode, DecodedFrame, Decoder, DecoderConfig, DecoderStats, DropCounts, DropReason, Dropped,
    EncodeError, Event, checksum, decode_all, encode, encode_data, guess_mode,
};
pub use frame::{AtCommand, AtStatus, Frame, FrameError, frame_type};
