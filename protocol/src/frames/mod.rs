//! The link protocol of the multi-process runtime: what the world, the agents and the
//! coordinator say to each other, as postcard frames.
//!
//! Agent-to-agent messages stay [`swarmrank_agent::wire::Envelope`] bytes; the frames here
//! carry them verbatim (`&[u8]`), so the world relays exactly the bytes an agent encoded and
//! every receiver decodes (and drop-counts) them with
//! [`swarmrank_agent::machine::Agent::on_bytes`], as on any bus.
//!
//! Every frame starts with a [`FrameHeader`] (link protocol version, run id). A frame with
//! another version or run, or bytes that do not decode, is refused with a [`FrameError`]; the
//! receiving process counts it and carries on.
//!
//! Who sends what, in lockstep (the world is the barrier and the channel):
//! * world → agent `i` ([`ToAgent`] on `down/i`): `Step { step, visit, batch }`: the envelopes
//!   sent during the previous step in global send order, then (if the robot reached its target)
//!   the measurement. Step 0 carries `Visit::Start`.
//! * agent → world ([`FromAgent`] on `up`): `Reply { step, next, out, telemetry }`: the next
//!   target, the envelopes to relay next step, and the agent's estimates after the step.
//! * world → coordinator ([`ToCoordinator`] on `report`): one [`StepRecord`] per step with the
//!   visits, positions and the telemetry of every agent that acted.
//! * coordinator → world ([`ToWorld`] on `control`): acks (flow control), deaths, stop.
//! * faults: at the start of step T the world asks the coordinator to kill, restart, pause or
//!   continue an agent process ([`ToCoordinator::Control`]) and waits for
//!   [`ToWorld::ControlDone`] before it goes on (it is the clock; the coordinator owns the
//!   processes).
//!
//! In realtime mode agents also broadcast their envelopes on `gbp` directly to each other, and
//! the world sends every agent a `Tick` per step.
//!
//! One module per direction: [`agent_world`] (world ↔ agent), [`world_coordinator`] (world ↔
//! coordinator) and [`telemetry`] (an agent's observable state, carried opaque inside both).
//! This module owns the framing every link shares: the header, [`LINK_VERSION`],
//! [`encode_frame`] / [`decode_frame`] and the borrowed [`Bytes`].

pub mod agent_world;
pub mod telemetry;
pub mod world_coordinator;

use serde::{Deserialize, Serialize};

pub use agent_world::{FromAgent, LatencySummary, ProcessStats, ToAgent};
pub use swarmrank_agent::machine::Visit;
pub use telemetry::{Telemetry, TelemetryRef, telemetry_bound};
pub use world_coordinator::{
    AppliedFault, ControlRequest, FINAL_WAIT_PER_AGENT, Position, StepRecord, StopReason,
    ToCoordinator, ToWorld, VisitRecord, WorldSummary,
};

/// A borrowed byte string that serde writes as *bytes* (length + raw copy) rather than as a
/// sequence of `u8` values one by one (serde's default for `&[u8]`). Same encoding on the
/// wire as a `&[u8]` field; decoding borrows from the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bytes<'a>(pub &'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for Bytes<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = &'de [u8];
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("borrowed bytes")
            }
            fn visit_borrowed_bytes<E: serde::de::Error>(
                self,
                v: &'de [u8],
            ) -> Result<Self::Value, E> {
                Ok(v)
            }
        }
        d.deserialize_bytes(V).map(Bytes)
    }
}

impl std::ops::Deref for Bytes<'_> {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.0
    }
}

/// Bumped whenever a frame's encoding changes; receivers refuse other versions.
pub const LINK_VERSION: u16 = 3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameHeader {
    pub version: u16,
    pub run_id: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("frame does not decode: {0}")]
    Malformed(String),
    #[error("link protocol version {found}, expected {LINK_VERSION}")]
    WrongVersion { found: u16 },
    #[error("frame from run {found:#x}, expected {expected:#x}")]
    WrongRun { found: u64, expected: u64 },
    #[error("frame does not encode: {0}")]
    Encode(String),
}

/// Encodes `body` behind a header into `buf` (cleared first, so the allocation is reused).
pub fn encode_frame<T: Serialize>(
    run_id: u64,
    body: &T,
    buf: &mut Vec<u8>,
) -> Result<(), FrameError> {
    buf.clear();
    let header = FrameHeader {
        version: LINK_VERSION,
        run_id,
    };
    let taken = std::mem::take(buf);
    let out = postcard::to_extend(&(header, body), taken)
        .map_err(|e| FrameError::Encode(e.to_string()))?;
    *buf = out;
    Ok(())
}

/// Decodes a frame of `run_id`; trailing bytes are malformed.
pub fn decode_frame<'a, T: Deserialize<'a>>(bytes: &'a [u8], run_id: u64) -> Result<T, FrameError> {
    let (header, rest): (FrameHeader, &[u8]) =
        postcard::take_from_bytes(bytes).map_err(|e| FrameError::Malformed(e.to_string()))?;
    if header.version != LINK_VERSION {
        return Err(FrameError::WrongVersion {
            found: header.version,
        });
    }
    if header.run_id != run_id {
        return Err(FrameError::WrongRun {
            found: header.run_id,
            expected: run_id,
        });
    }
    let (body, rest): (T, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|e| FrameError::Malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(FrameError::Malformed(format!(
            "{} trailing bytes",
            rest.len()
        )));
    }
    Ok(body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_borrowing_the_payloads() {
        let env = [1u8, 2, 3];
        let msg = ToAgent::Step {
            step: 9,
            visit: Some(Visit::Arrive {
                pose_var: 0.0,
                node: 4,
                value: 0.25,
            }),
            batch: vec![Bytes(&env), Bytes(&env[..1])],
        };
        let mut buf = Vec::new();
        encode_frame(7, &msg, &mut buf).unwrap();
        let back: ToAgent<'_> = decode_frame(&buf, 7).unwrap();
        assert_eq!(back, msg);
    }

    #[test]
    fn foreign_and_broken_frames_are_refused() {
        let mut buf = Vec::new();
        encode_frame(7, &ToWorld::Stop, &mut buf).unwrap();
        assert!(matches!(
            decode_frame::<ToWorld>(&buf, 8),
            Err(FrameError::WrongRun { .. })
        ));
        for cut in 0..buf.len() {
            assert!(decode_frame::<ToWorld>(&buf[..cut], 7).is_err());
        }
        let mut padded = buf.clone();
        padded.push(0);
        assert!(decode_frame::<ToWorld>(&padded, 7).is_err());
        assert!(decode_frame::<ToWorld>(&[0xff; 40], 7).is_err());
    }
}
