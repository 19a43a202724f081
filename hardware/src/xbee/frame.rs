//! XBee API frames as typed values, and the conversion between a frame and its *frame data*
//! (the frame type byte plus the frame-specific bytes, i.e. what sits between the length and the
//! checksum). Framing, escaping and checksums live in [`super::codec`].
//!
//! Byte layouts follow Digi's user guides (docs/hardware.md, XBee). Multi-byte fields are big-endian.
//! Parsing is total: any byte string either becomes a [`Frame`] or a [`FrameError`], never a
//! panic. Unknown frame types become [`Frame::Raw`]; a known type whose body is too short (or,
//! for fixed-size frames, the wrong size) is a [`FrameError::Malformed`].

use thiserror::Error;

/// Frame type bytes (API identifiers) that the codec interprets.
pub mod frame_type {
    pub const AT_COMMAND: u8 = 0x08;
    pub const REMOTE_AT_COMMAND: u8 = 0x17;
    pub const RX_64: u8 = 0x80;
    pub const RX_16: u8 = 0x81;
    pub const IO_SAMPLE_64: u8 = 0x82;
    pub const IO_SAMPLE_16: u8 = 0x83;
    pub const AT_RESPONSE: u8 = 0x88;
    pub const MODEM_STATUS: u8 = 0x8A;
    pub const ZIGBEE_RX: u8 = 0x90;
    pub const REMOTE_AT_RESPONSE: u8 = 0x97;

    /// Every type [`super::Frame::from_data`] interprets (the others pass through as raw).
    pub const KNOWN: [u8; 10] = [
        AT_COMMAND,
        REMOTE_AT_COMMAND,
        RX_64,
        RX_16,
        IO_SAMPLE_64,
        IO_SAMPLE_16,
        AT_RESPONSE,
        MODEM_STATUS,
        ZIGBEE_RX,
        REMOTE_AT_RESPONSE,
    ];
}

/// A two-letter AT command, e.g. `DB`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AtCommand(pub [u8; 2]);

impl AtCommand {
    /// `DB`: received signal strength of the last RF packet, as a -dBm magnitude.
    pub const DB: AtCommand = AtCommand(*b"DB");
    /// `AP`: API mode (0 transparent, 1 API, 2 API with escapes).
    pub const AP: AtCommand = AtCommand(*b"AP");
    /// `BD`: interface baud rate index.
    pub const BD: AtCommand = AtCommand(*b"BD");
    /// `VR`: firmware version.
    pub const VR: AtCommand = AtCommand(*b"VR");
    /// `SH` / `SL`: serial number high / low 32 bits.
    pub const SH: AtCommand = AtCommand(*b"SH");
    pub const SL: AtCommand = AtCommand(*b"SL");

    /// The command as text; bytes that are not printable ASCII are shown as `\xNN`.
    pub fn as_text(&self) -> String {
        self.0
            .iter()
            .map(|&b| {
                if b.is_ascii_graphic() {
                    (b as char).to_string()
                } else {
                    format!("\\x{b:02X}")
                }
            })
            .collect()
    }
}

impl std::fmt::Display for AtCommand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.as_text())
    }
}

/// Status byte of a local (0x88) or remote (0x97) AT command response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AtStatus {
    Ok,
    Error,
    InvalidCommand,
    InvalidParameter,
    /// Remote responses only: the remote command could not be transmitted. Such a response
    /// carries no data; reading the status byte as a value is a classic mistake.
    TxFailure,
    Other(u8),
}

impl AtStatus {
    pub fn from_byte(b: u8) -> AtStatus {
        match b {
            0 => AtStatus::Ok,
            1 => AtStatus::Error,
            2 => AtStatus::InvalidCommand,
            3 => AtStatus::InvalidParameter,
            4 => AtStatus::TxFailure,
            other => AtStatus::Other(other),
        }
    }
    pub fn to_byte(self) -> u8 {
        match self {
            AtStatus::Ok => 0,
            AtStatus::Error => 1,
            AtStatus::InvalidCommand => 2,
            AtStatus::InvalidParameter => 3,
            AtStatus::TxFailure => 4,
            AtStatus::Other(b) => b,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            AtStatus::Ok => "ok",
            AtStatus::Error => "error",
            AtStatus::InvalidCommand => "invalid_command",
            AtStatus::InvalidParameter => "invalid_parameter",
            AtStatus::TxFailure => "tx_failure",
            AtStatus::Other(_) => "other",
        }
    }
}

/// One API frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Frame {
    /// 0x08 Local AT Command Request. With `frame_id` 0 the radio sends no response.
    AtCommand {
        frame_id: u8,
        command: AtCommand,
        parameter: Vec<u8>,
    },
    /// 0x88 Local AT Command Response.
    AtResponse {
        frame_id: u8,
        command: AtCommand,
        status: AtStatus,
        data: Vec<u8>,
    },
    /// 0x17 Remote AT Command Request.
    RemoteAtCommand {
        frame_id: u8,
        dest64: u64,
        /// `0xFFFE` when unknown.
        dest16: u16,
        options: u8,
        command: AtCommand,
        parameter: Vec<u8>,
    },
    /// 0x97 Remote AT Command Response.
    RemoteAtResponse {
        frame_id: u8,
        src64: u64,
        src16: u16,
        command: AtCommand,
        status: AtStatus,
        data: Vec<u8>,
    },
    /// 0x90 Zigbee Receive Packet (no RSSI field: query `DB` after it).
    ZigbeeRx {
        src64: u64,
        src16: u16,
        options: u8,
        data: Vec<u8>,
    },
    /// 0x80 RX Packet with a 64-bit source (802.15.4, `AO=2`).
    Rx64 {
        src64: u64,
        /// RSSI as a -dBm magnitude (`0x28` = -40 dBm).
        rssi: u8,
        options: u8,
        data: Vec<u8>,
    },
    /// 0x81 RX Packet with a 16-bit source (802.15.4, `AO=2`).
    Rx16 {
        src16: u16,
        rssi: u8,
        options: u8,
        data: Vec<u8>,
    },
    /// 0x82 RX I/O sample with a 64-bit source (802.15.4). The sample bytes are kept raw.
    IoSample64 {
        src64: u64,
        rssi: u8,
        options: u8,
        samples: Vec<u8>,
    },
    /// 0x83 RX I/O sample with a 16-bit source (802.15.4).
    IoSample16 {
        src16: u16,
        rssi: u8,
        options: u8,
        samples: Vec<u8>,
    },
    /// 0x8A Modem Status (0 = hardware reset, 1 = watchdog reset, 2 = joined, ...).
    ModemStatus { status: u8 },
    /// Any other frame type, passed through: `data` is everything after the type byte.
    Raw { frame_type: u8, data: Vec<u8> },
}

/// Why frame data could not be turned into a [`Frame`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameError {
    #[error("empty frame data (no frame type byte)")]
    Empty,
    #[error("frame type 0x{frame_type:02X} needs {expected} bytes of frame data, got {got}")]
    Malformed {
        frame_type: u8,
        /// Minimum (or exact, for fixed-size frames) frame data length.
        expected: usize,
        got: usize,
    },
}

fn be_u16(b: &[u8]) -> u16 {
    u16::from_be_bytes([b[0], b[1]])
}

fn be_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_be_bytes(a)
}

fn cmd(b: &[u8]) -> AtCommand {
    AtCommand([b[0], b[1]])
}

impl Frame {
    /// The API identifier of this frame.
    pub fn frame_type(&self) -> u8 {
        use frame_type::*;
        match self {
            Frame::AtCommand { .. } => AT_COMMAND,
            Frame::AtResponse { .. } => AT_RESPONSE,
            Frame::RemoteAtCommand { .. } => REMOTE_AT_COMMAND,
            Frame::RemoteAtResponse { .. } => REMOTE_AT_RESPONSE,
            Frame::ZigbeeRx { .. } => ZIGBEE_RX,
            Frame::Rx64 { .. } => RX_64,
            Frame::Rx16 { .. } => RX_16,
            Frame::IoSample64 { .. } => IO_SAMPLE_64,
            Frame::IoSample16 { .. } => IO_SAMPLE_16,
            Frame::ModemStatus { .. } => MODEM_STATUS,
            Frame::Raw { frame_type, .. } => *frame_type,
        }
    }

    /// A short snake_case name for logs and JSON.
    pub fn name(&self) -> &'static str {
        match self {
            Frame::AtCommand { .. } => "at_command",
            Frame::AtResponse { .. } => "at_response",
            Frame::RemoteAtCommand { .. } => "remote_at_command",
            Frame::RemoteAtResponse { .. } => "remote_at_response",
            Frame::ZigbeeRx { .. } => "zigbee_rx",
            Frame::Rx64 { .. } => "rx64",
            Frame::Rx16 { .. } => "rx16",
            Frame::IoSample64 { .. } => "io_sample64",
            Frame::IoSample16 { .. } => "io_sample16",
            Frame::ModemStatus { .. } => "modem_status",
            Frame::Raw { .. } => "raw",
        }
    }

    /// A local `DB` query with the given frame id (use a non-zero id to get a reply).
    pub fn db_query(frame_id: u8) -> Frame {
        Frame::AtCommand {
            frame_id,
            command: AtCommand::DB,
            parameter: Vec::new(),
        }
    }

    /// Received signal strength carried by this frame, in dBm, if any:
    /// the RSSI byte of 0x80 / 0x81 / 0x82 / 0x83, or the value of an OK `DB` response
    /// (0x88 / 0x97) with exactly one data byte. A `DB` of 0 (the register after a reset, before
    /// any packet) is reported as `None`: it is not a measurement.
    pub fn rssi_dbm(&self) -> Option<i16> {
        match self {
            Frame::Rx64 { rssi, .. }
            | Frame::Rx16 { rssi, .. }
            | Frame::IoSample64 { rssi, .. }
            | Frame::IoSample16 { rssi, .. } => Some(-i16::from(*rssi)),
            Frame::AtResponse {
                command,
                status: AtStatus::Ok,
                data,
                ..
            }
            | Frame::RemoteAtResponse {
                command,
                status: AtStatus::Ok,
                data,
                ..
            } if *command == AtCommand::DB && data.len() == 1 && data[0] != 0 => {
                Some(-i16::from(data[0]))
            }
            _ => None,
        }
    }

    /// Parses frame data (type byte first). Unknown types become [`Frame::Raw`].
    pub fn from_data(data: &[u8]) -> Result<Frame, FrameError> {
        use frame_type::*;
        let (&t, body) = data.split_first().ok_or(FrameError::Empty)?;
        let need = |min: usize| {
            if data.len() < min {
                Err(FrameError::Malformed {
                    frame_type: t,
                    expected: min,
                    got: data.len(),
                })
            } else {
                Ok(())
            }
        };
        let frame = match t {
            AT_COMMAND => {
                need(4)?;
                Frame::AtCommand {
                    frame_id: body[0],
                    command: cmd(&body[1..3]),
                    parameter: body[3..].to_vec(),
                }
            }
            AT_RESPONSE => {
                need(5)?;
                Frame::AtResponse {
                    frame_id: body[0],
                    command: cmd(&body[1..3]),
                    status: AtStatus::from_byte(body[3]),
                    data: body[4..].to_vec(),
                }
            }
            REMOTE_AT_COMMAND => {
                need(15)?;
                Frame::RemoteAtCommand {
                    frame_id: body[0],
                    dest64: be_u64(&body[1..9]),
                    dest16: be_u16(&body[9..11]),
                    options: body[11],
                    command: cmd(&body[12..14]),
                    parameter: body[14..].to_vec(),
                }
            }
            REMOTE_AT_RESPONSE => {
                need(15)?;
                Frame::RemoteAtResponse {
                    frame_id: body[0],
                    src64: be_u64(&body[1..9]),
                    src16: be_u16(&body[9..11]),
                    command: cmd(&body[11..13]),
                    status: AtStatus::from_byte(body[13]),
                    data: body[14..].to_vec(),
                }
            }
            ZIGBEE_RX => {
                need(12)?;
                Frame::ZigbeeRx {
                    src64: be_u64(&body[0..8]),
                    src16: be_u16(&body[8..10]),
                    options: body[10],
                    data: body[11..].to_vec(),
                }
            }
            RX_64 | IO_SAMPLE_64 => {
                need(11)?;
                let (src64, rssi, options, rest) =
                    (be_u64(&body[0..8]), body[8], body[9], body[10..].to_vec());
                if t == RX_64 {
                    Frame::Rx64 {
                        src64,
                        rssi,
                        options,
                        data: rest,
                    }
                } else {
                    Frame::IoSample64 {
                        src64,
                        rssi,
                        options,
                        samples: rest,
                    }
                }
            }
            RX_16 | IO_SAMPLE_16 => {
                need(5)?;
                let (src16, rssi, options, rest) =
                    (be_u16(&body[0..2]), body[2], body[3], body[4..].to_vec());
                if t == RX_16 {
                    Frame::Rx16 {
                        src16,
                        rssi,
                        options,
                        data: rest,
                    }
                } else {
                    Frame::IoSample16 {
                        src16,
                        rssi,
                        options,
                        samples: rest,
                    }
                }
            }
            MODEM_STATUS => {
                if data.len() != 2 {
                    return Err(FrameError::Malformed {
                        frame_type: t,
                        expected: 2,
                        got: data.len(),
                    });
                }
                Frame::ModemStatus { status: body[0] }
            }
            other => Frame::Raw {
                frame_type: other,
                data: body.to_vec(),
            },
        };
        Ok(frame)
    }

    /// The frame data (type byte first): the inverse of [`Frame::from_data`].
    pub fn to_data(&self) -> Vec<u8> {
        let mut v = vec![self.frame_type()];
        match self {
            Frame::AtCommand {
                frame_id,
                command,
                parameter,
            } => {
                v.push(*frame_id);
                v.extend_from_slice(&command.0);
                v.extend_from_slice(parameter);
            }
            Frame::AtResponse {
                frame_id,
                command,
                status,
                data,
            } => {
                v.push(*frame_id);
                v.extend_from_slice(&command.0);
                v.push(status.to_byte());
                v.extend_from_slice(data);
            }
            Frame::RemoteAtCommand {
                frame_id,
                dest64,
                dest16,
                options,
                command,
                parameter,
            } => {
                v.push(*frame_id);
                v.extend_from_slice(&dest64.to_be_bytes());
                v.extend_from_slice(&dest16.to_be_bytes());
                v.push(*options);
                v.extend_from_slice(&command.0);
                v.extend_from_slice(parameter);
            }
            Frame::RemoteAtResponse {
                frame_id,
                src64,
                src16,
                command,
                status,
                data,
            } => {
                v.push(*frame_id);
                v.extend_from_slice(&src64.to_be_bytes());
                v.extend_from_slice(&src16.to_be_bytes());
                v.extend_from_slice(&command.0);
                v.push(status.to_byte());
                v.extend_from_slice(data);
            }
            Frame::ZigbeeRx {
                src64,
                src16,
                options,
                data,
            } => {
                v.extend_from_slice(&src64.to_be_bytes());
                v.extend_from_slice(&src16.to_be_bytes());
                v.push(*options);
                v.extend_from_slice(data);
            }
            Frame::Rx64 {
                src64,
                rssi,
                options,
                data: rest,
            }
            | Frame::IoSample64 {
                src64,
                rssi,
                options,
                samples: rest,
            } => {
                v.extend_from_slice(&src64.to_be_bytes());
                v.push(*rssi);
                v.push(*options);
                v.extend_from_slice(rest);
            }
            Frame::Rx16 {
                src16,
                rssi,
                options,
                data: rest,
            }
            | Frame::IoSample16 {
                src16,
                rssi,
                options,
                samples: rest,
            } => {
                v.extend_from_slice(&src16.to_be_bytes());
                v.push(*rssi);
                v.push(*options);
                v.extend_from_slice(rest);
            }
            Frame::ModemStatus { status } => v.push(*status),
            Frame::Raw { data, .. } => v.extend_from_slice(data),
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn db_response_gives_negative_dbm() {
        let f = Frame::from_data(&[0x88, 0x01, b'D', b'B', 0x00, 0x28]).unwrap();
        assert_eq!(f.rssi_dbm(), Some(-40));
        // DB = 0 after a reset is not a measurement.
        let f = Frame::from_data(&[0x88, 0x01, b'D', b'B', 0x00, 0x00]).unwrap();
        assert_eq!(f.rssi_dbm(), None);
        // An error status carries no value.
        let f = Frame::from_data(&[0x88, 0x01, b'D', b'B', 0x01]).unwrap();
        assert_eq!(f.rssi_dbm(), None);
    }

    #[test]
    fn remote_tx_failure_is_not_rssi_4() {
        let mut d = vec![0x97, 0x05];
        d.extend_from_slice(&0x0013_A200_4000_0001u64.to_be_bytes());
        d.extend_from_slice(&[0xFF, 0xFE, b'D', b'B', 0x04]);
        let f = Frame::from_data(&d).unwrap();
        assert!(matches!(
            f,
            Frame::RemoteAtResponse {
                status: AtStatus::TxFailure,
                ..
            }
        ));
        assert_eq!(f.rssi_dbm(), None);
    }

    #[test]
    fn short_known_frames_are_malformed_and_unknown_pass_through() {
        assert!(matches!(
            Frame::from_data(&[0x90, 1, 2, 3]),
            Err(FrameError::Malformed {
                frame_type: 0x90,
                expected: 12,
                got: 4
            })
        ));
        assert!(matches!(
            Frame::from_data(&[0x8A, 0, 0]),
            Err(FrameError::Malformed { .. })
        ));
        assert_eq!(Frame::from_data(&[]), Err(FrameError::Empty));
        assert_eq!(
            Frame::from_data(&[0x23, 0x11]).unwrap(),
            Frame::Raw {
                frame_type: 0x23,
                data: vec![0x11]
            }
        );
    }
}
