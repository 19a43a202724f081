//! Human- and machine-readable descriptions of frames and drops as JSON values (used by
//! `swarmrank-bridge decode` and by logs). Byte strings are upper-case hex without separators;
//! payloads of two or more bytes that are all printable ASCII are also given as text.

use serde_json::{Map, Value, json};

use super::codec::{DecodedFrame, DecoderStats, Dropped, Event};
use super::frame::Frame;

/// Upper-case hex, no separators.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

fn payload(obj: &mut Map<String, Value>, key: &str, bytes: &[u8]) {
    obj.insert(key.into(), Value::String(hex(bytes)));
    if bytes.len() >= 2 && bytes.iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
        obj.insert(
            format!("{key}_text"),
            Value::String(String::from_utf8_lossy(bytes).into_owned()),
        );
    }
}

/// The frame's fields as a JSON object.
pub fn frame_fields(frame: &Frame) -> Value {
    let mut o = Map::new();
    let a64 = |v: u64| Value::String(format!("{v:016X}"));
    let a16 = |v: u16| Value::String(format!("{v:04X}"));
    match frame {
        Frame::AtCommand {
            frame_id,
            command,
            parameter,
        } => {
            o.insert("frame_id".into(), json!(frame_id));
            o.insert("command".into(), json!(command.as_text()));
            payload(&mut o, "parameter", parameter);
        }
        Frame::AtResponse {
            frame_id,
            command,
            status,
            data,
        } => {
            o.insert("frame_id".into(), json!(frame_id));
            o.insert("command".into(), json!(command.as_text()));
            o.insert("status".into(), json!(status.name()));
            o.insert("status_code".into(), json!(status.to_byte()));
            payload(&mut o, "data", data);
        }
        Frame::RemoteAtCommand {
            frame_id,
            dest64,
            dest16,
            options,
            command,
            parameter,
        } => {
            o.insert("frame_id".into(), json!(frame_id));
            o.insert("dest64".into(), a64(*dest64));
            o.insert("dest16".into(), a16(*dest16));
            o.insert("options".into(), json!(options));
            o.insert("command".into(), json!(command.as_text()));
            payload(&mut o, "parameter", parameter);
        }
        Frame::RemoteAtResponse {
            frame_id,
            src64,
            src16,
            command,
            status,
            data,
        } => {
            o.insert("frame_id".into(), json!(frame_id));
            o.insert("src64".into(), a64(*src64));
            o.insert("src16".into(), a16(*src16));
            o.insert("command".into(), json!(command.as_text()));
            o.insert("status".into(), json!(status.name()));
            o.insert("status_code".into(), json!(status.to_byte()));
            payload(&mut o, "data", data);
        }
        Frame::ZigbeeRx {
            src64,
            src16,
            options,
            data,
        } => {
            o.insert("src64".into(), a64(*src64));
            o.insert("src16".into(), a16(*src16));
            o.insert("options".into(), json!(options));
            o.insert("broadcast".into(), json!(options & 0x02 != 0));
            payload(&mut o, "data", data);
        }
        Frame::Rx64 {
            src64,
            rssi,
            options,
            data,
        } => {
            o.insert("src64".into(), a64(*src64));
            o.insert("rssi_raw".into(), json!(rssi));
            o.insert("options".into(), json!(options));
            payload(&mut o, "data", data);
        }
        Frame::Rx16 {
            src16,
            rssi,
            options,
            data,
        } => {
            o.insert("src16".into(), a16(*src16));
            o.insert("rssi_raw".into(), json!(rssi));
            o.insert("options".into(), json!(options));
            payload(&mut o, "data", data);
        }
        Frame::IoSample64 {
            src64,
            rssi,
            options,
            samples,
        } => {
            o.insert("src64".into(), a64(*src64));
            o.insert("rssi_raw".into(), json!(rssi));
            o.insert("options".into(), json!(options));
            o.insert("samples".into(), json!(hex(samples)));
        }
        Frame::IoSample16 {
            src16,
            rssi,
            options,
            samples,
        } => {
            o.insert("src16".into(), a16(*src16));
            o.insert("rssi_raw".into(), json!(rssi));
            o.insert("options".into(), json!(options));
            o.insert("samples".into(), json!(hex(samples)));
        }
        Frame::ModemStatus { status } => {
            o.insert("status".into(), json!(status));
            o.insert("meaning".into(), json!(modem_status_name(*status)));
        }
        Frame::Raw { data, .. } => {
            payload(&mut o, "data", data);
        }
    }
    Value::Object(o)
}

/// Digi's names for the common modem status codes.
pub fn modem_status_name(s: u8) -> &'static str {
    match s {
        0x00 => "hardware_reset",
        0x01 => "watchdog_reset",
        0x02 => "joined_network",
        0x03 => "disassociated",
        0x06 => "coordinator_started",
        0x07 => "security_key_updated",
        0x0D => "voltage_supply_exceeded",
        0x11 => "configuration_changed",
        _ => "other",
    }
}

/// One JSON object for a decoded frame: offset, wire length, type, name, checksum status,
/// fields and (when present) the RSSI in dBm.
pub fn decoded_json(d: &DecodedFrame) -> Value {
    let mut o = Map::new();
    o.insert("offset".into(), json!(d.offset));
    o.insert("wire_len".into(), json!(d.wire_len));
    o.insert(
        "type".into(),
        json!(format!("0x{:02X}", d.frame.frame_type())),
    );
    o.insert("name".into(), json!(d.frame.name()));
    o.insert("checksum".into(), json!("ok"));
    o.insert("fields".into(), frame_fields(&d.frame));
    if let Some(r) = d.frame.rssi_dbm() {
        o.insert("rssi_dbm".into(), json!(r));
    }
    Value::Object(o)
}

/// One JSON object for a drop. `checksum` is `"bad"` for a checksum failure, `"ok"` for a
/// malformed frame (its checksum passed) and `"unchecked"` otherwise.
pub fn dropped_json(d: &Dropped) -> Value {
    use super::codec::DropReason::*;
    let checksum = match d.reason {
        BadChecksum => "bad",
        Malformed => "ok",
        _ => "unchecked",
    };
    let mut o = Map::new();
    o.insert("offset".into(), json!(d.offset));
    o.insert("dropped".into(), json!(d.reason.name()));
    o.insert("len".into(), json!(d.len));
    o.insert("checksum".into(), json!(checksum));
    if let Some(t) = d.frame_type {
        o.insert("type".into(), json!(format!("0x{t:02X}")));
    }
    if let Some(l) = d.claimed_len {
        o.insert("claimed_len".into(), json!(l));
    }
    Value::Object(o)
}

pub fn event_json(e: &Event) -> Value {
    match e {
        Event::Frame(f) => decoded_json(f),
        Event::Dropped(d) => dropped_json(d),
    }
}

/// The summary line: totals and drops by reason.
pub fn summary_json(stats: &DecoderStats, mode: super::codec::ApiMode) -> Value {
    json!({
        "summary": {
            "ap": mode.number(),
            "bytes": stats.bytes_in,
            "frames": stats.frames,
            "dropped_frames": stats.drops.frames(),
            "drops": stats.drops,
            "escape_pairs": stats.escape_pairs,
        }
    })
}
