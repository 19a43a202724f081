//! The RSSI protocol logic, sans-IO: decides when to send a `DB` query, pairs `0x88` answers
//! with their frame id, discards stale answers, takes per-packet RSSI from `0x80`/`0x81`, and
//! averages readings over a time window. Time is passed in as milliseconds on the caller's
//! monotonic clock, so every decision is reproducible in a unit test.
//!
//! # `DB` after `0x90` (Zigbee firmware, docs/hardware.md)
//! After each `0x90` from the beacon the tracker asks for a local `DB` query with a fresh
//! non-zero frame id. The answer counts only if it carries that frame id, status OK and one
//! non-zero byte, and arrives before the next received packet (from anyone: `DB` reports the
//! *last* packet, so any packet in between makes the answer ambiguous) and before
//! [`TrackerConfig::db_timeout_ms`]. Everything else is counted and discarded.
//!
//! # Per-packet RSSI (802.15.4 firmware with `AO=2`)
//! Every `0x80` / `0x81` from the beacon is a reading.

use std::collections::VecDeque;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::xbee::{AtCommand, AtStatus, Frame};

/// Where readings come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RssiSource {
    /// Zigbee firmware: a local `DB` query after each `0x90` from the beacon.
    DbQuery,
    /// 802.15.4 firmware with `AO=2`: the RSSI byte of each `0x80` / `0x81`.
    PerPacket,
}

/// Which transmitter is the beacon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum BeaconFilter {
    /// Any source (a single-transmitter setup).
    #[default]
    Any,
    /// A 64-bit address (`SH`/`SL` of the beacon's radio): stable, preferred.
    Addr64(u64),
    /// A 16-bit address (802.15.4 `MY`, or a Zigbee network address, which can change).
    Addr16(u16),
}

impl BeaconFilter {
    pub fn matches(&self, src64: Option<u64>, src16: Option<u16>) -> bool {
        match *self {
            BeaconFilter::Any => true,
            BeaconFilter::Addr64(a) => src64 == Some(a),
            BeaconFilter::Addr16(a) => src16 == Some(a),
        }
    }
}

/// Parses `any`, 16 hex digits (64-bit) or 1-4 hex digits (16-bit); an optional `0x` prefix
/// and `:`/`-`/space separators are accepted (`00:13:A2:00:40:A1:B2:C3`).
impl FromStr for BeaconFilter {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim();
        if t.eq_ignore_ascii_case("any") || t.is_empty() {
            return Ok(BeaconFilter::Any);
        }
        let t = t
            .strip_prefix("0x")
            .or_else(|| t.strip_prefix("0X"))
            .unwrap_or(t);
        let digits: String = t
            .chars()
            .filter(|c| !matches!(c, ':' | '-' | ' '))
            .collect();
        if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(format!(
                "{s:?} is not an address: use \"any\", 16 hex digits (64-bit, e.g. 0013A20040A1B2C3) or up to 4 (16-bit)"
            ));
        }
        match digits.len() {
            16 => u64::from_str_radix(&digits, 16)
                .map(BeaconFilter::Addr64)
                .map_err(|e| e.to_string()),
            1..=4 => u16::from_str_radix(&digits, 16)
                .map(BeaconFilter::Addr16)
                .map_err(|e| e.to_string()),
            n => Err(format!(
                "{s:?} has {n} hex digits: a 64-bit address has 16, a 16-bit one at most 4"
            )),
        }
    }
}

impl std::fmt::Display for BeaconFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BeaconFilter::Any => f.write_str("any"),
            BeaconFilter::Addr64(a) => write!(f, "{a:016X}"),
            BeaconFilter::Addr16(a) => write!(f, "{a:04X}"),
        }
    }
}

/// Tracker settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackerConfig {
    pub source: RssiSource,
    pub beacon: BeaconFilter,
    /// A `DB` answer later than this after its query is discarded (115200 baud answers within
    /// a few ms).
    pub db_timeout_ms: u64,
    /// Window of [`RssiTracker::mean_dbm`].
    pub average_window_ms: u64,
}

impl TrackerConfig {
    pub fn new(source: RssiSource, beacon: BeaconFilter) -> Self {
        TrackerConfig {
            source,
            beacon,
            db_timeout_ms: 200,
            average_window_ms: 1000,
        }
    }
}

/// One RSSI reading of the beacon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RssiReading {
    /// When the reading was taken (the beacon packet's arrival), caller's clock, ms.
    pub t_ms: u64,
    /// Received signal strength, dBm (an integer: the radio reports whole dB).
    pub dbm: i16,
    /// Index of the beacon packet this reading belongs to (counts beacon packets seen).
    pub packet: u64,
}

/// What the caller should do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Action {
    /// Write this frame to the radio.
    Send(Frame),
    /// A new reading.
    Reading(RssiReading),
}

/// What the radio said about itself in answer to the startup probes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RadioInfo {
    /// `AP` register (1 or 2 in API mode).
    pub ap: Option<u8>,
    /// `VR` firmware version.
    pub firmware: Option<u32>,
    pub serial_high: Option<u32>,
    pub serial_low: Option<u32>,
}

/// Counters, for logs and the bridge's status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrackerStats {
    pub beacon_packets: u64,
    /// Received packets from other sources (ignored).
    pub other_packets: u64,
    pub queries_sent: u64,
    pub readings: u64,
    /// `DB` answers made ambiguous by a later packet, or later than the timeout.
    pub stale_replies: u64,
    /// Queries never answered within the timeout.
    pub timeouts: u64,
    /// Answers whose frame id matches nothing outstanding.
    pub unmatched_replies: u64,
    /// Answers with a non-OK status or a wrong data size.
    pub error_replies: u64,
    /// `DB` = 0 (the register before any packet after a reset).
    pub zero_db: u64,
    /// Frames that do not fit the configured source (e.g. `0x80` with `DbQuery`, or `0x90`
    /// with `PerPacket`): a sign the firmware or `AO` setting differs from the config.
    pub source_mismatch: u64,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    frame_id: u8,
    sent_ms: u64,
    packet: u64,
    packet_ms: u64,
}

/// The sans-IO RSSI tracker.
#[derive(Debug, Clone)]
pub struct RssiTracker {
    config: TrackerConfig,
    next_id: u8,
    pending: Option<Pending>,
    /// Frame ids of queries given up on (their answers, if they come, are stale).
    abandoned: VecDeque<u8>,
    /// Startup probes outstanding: (frame id, command).
    probes: Vec<(u8, AtCommand)>,
    window: VecDeque<(u64, i16)>,
    radio: RadioInfo,
    stats: TrackerStats,
}

const ABANDONED_KEPT: usize = 8;

impl RssiTracker {
    pub fn new(config: TrackerConfig) -> Self {
        RssiTracker {
            config,
            next_id: 1,
            pending: None,
            abandoned: VecDeque::new(),
            probes: Vec::new(),
            window: VecDeque::new(),
            radio: RadioInfo::default(),
            stats: TrackerStats::default(),
        }
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }
    pub fn stats(&self) -> &TrackerStats {
        &self.stats
    }
    pub fn radio(&self) -> &RadioInfo {
        &self.radio
    }

    /// The frame id of the outstanding `DB` query, if any.
    pub fn pending_query(&self) -> Option<u8> {
        self.pending.map(|p| p.frame_id)
    }

    /// Next non-zero frame id (1..=255, wrapping).
    fn take_id(&mut self) -> u8 {
        let id = self.next_id;
        self.next_id = if id == 255 { 1 } else { id + 1 };
        id
    }

    /// Queries to send at startup: `AP`, `VR`, `SH`, `SL`. Any answer proves the radio is in
    /// API mode at the right baud even before the beacon is heard; `AP` tells the mode.
    pub fn startup_queries(&mut self) -> Vec<Frame> {
        [AtCommand::AP, AtCommand::VR, AtCommand::SH, AtCommand::SL]
            .into_iter()
            .map(|command| {
                let frame_id = self.take_id();
                self.probes.push((frame_id, command));
                Frame::AtCommand {
                    frame_id,
                    command,
                    parameter: Vec::new(),
                }
            })
            .collect()
    }

    fn abandon(&mut self, id: u8) {
        self.abandoned.push_back(id);
        if self.abandoned.len() > ABANDONED_KEPT {
            self.abandoned.pop_front();
        }
    }

    /// A received RF packet (any source) makes an outstanding `DB` answer ambiguous.
    fn packet_received(&mut self) {
        if let Some(p) = self.pending.take() {
            self.stats.stale_replies += 1;
            self.abandon(p.frame_id);
        }
    }

    fn reading(&mut self, t_ms: u64, dbm: i16, packet: u64) -> Action {
        self.stats.readings += 1;
        self.window.push_back((t_ms, dbm));
        self.prune(t_ms);
        Action::Reading(RssiReading { t_ms, dbm, packet })
    }

    fn prune(&mut self, now_ms: u64) {
        while let Some(&(t, _)) = self.window.front() {
            if t + self.config.average_window_ms < now_ms {
                self.window.pop_front();
            } else {
                break;
            }
        }
    }

    /// Processes one frame from the radio at time `now_ms`.
    pub fn on_frame(&mut self, frame: &Frame, now_ms: u64) -> Vec<Action> {
        self.on_tick(now_ms);
        let mut out = Vec::new();
        match frame {
            Frame::ZigbeeRx { src64, src16, .. } => {
                self.packet_received();
                if !self.config.beacon.matches(Some(*src64), Some(*src16)) {
                    self.stats.other_packets += 1;
                    return out;
                }
                self.stats.beacon_packets += 1;
                match self.config.source {
                    RssiSource::DbQuery => {
                        let frame_id = self.take_id();
                        self.pending = Some(Pending {
                            frame_id,
                            sent_ms: now_ms,
                            packet: self.stats.beacon_packets,
                            packet_ms: now_ms,
                        });
                        self.stats.queries_sent += 1;
                        out.push(Action::Send(Frame::db_query(frame_id)));
                    }
                    RssiSource::PerPacket => self.stats.source_mismatch += 1,
                }
            }
            Frame::Rx64 { src64, rssi, .. } | Frame::IoSample64 { src64, rssi, .. } => {
                self.packet_received();
                self.per_packet(Some(*src64), None, *rssi, now_ms, &mut out);
            }
            Frame::Rx16 { src16, rssi, .. } | Frame::IoSample16 { src16, rssi, .. } => {
                self.packet_received();
                self.per_packet(None, Some(*src16), *rssi, now_ms, &mut out);
            }
            Frame::AtResponse {
                frame_id,
                command,
                status,
                data,
            } => self.on_at_response(*frame_id, *command, *status, data, &mut out),
            _ => {}
        }
        out
    }

    fn per_packet(
        &mut self,
        src64: Option<u64>,
        src16: Option<u16>,
        rssi: u8,
        now_ms: u64,
        out: &mut Vec<Action>,
    ) {
        if !self.config.beacon.matches(src64, src16) {
            self.stats.other_packets += 1;
            return;
        }
        self.stats.beacon_packets += 1;
        match self.config.source {
            RssiSource::PerPacket => {
                let packet = self.stats.beacon_packets;
                out.push(self.reading(now_ms, -i16::from(rssi), packet));
            }
            RssiSource::DbQuery => self.stats.source_mismatch += 1,
        }
    }

    fn on_at_response(
        &mut self,
        frame_id: u8,
        command: AtCommand,
        status: AtStatus,
        data: &[u8],
        out: &mut Vec<Action>,
    ) {
        if let Some(p) = self.pending
            && p.frame_id == frame_id
            && command == AtCommand::DB
        {
            self.pending = None;
            if status != AtStatus::Ok || data.len() != 1 {
                self.stats.error_replies += 1;
            } else if data[0] == 0 {
                self.stats.zero_db += 1;
            } else {
                out.push(self.reading(p.packet_ms, -i16::from(data[0]), p.packet));
            }
            return;
        }
        if let Some(i) = self.abandoned.iter().position(|&id| id == frame_id) {
            // Already counted (stale or timed out) when it was abandoned.
            self.abandoned.remove(i);
            return;
        }
        if let Some(i) = self
            .probes
            .iter()
            .position(|&(id, c)| id == frame_id && c == command)
        {
            self.probes.remove(i);
            if status == AtStatus::Ok {
                let v = data.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
                let v32 = u32::try_from(v).ok();
                match command {
                    AtCommand::AP => self.radio.ap = u8::try_from(v).ok(),
                    AtCommand::VR => self.radio.firmware = v32,
                    AtCommand::SH => self.radio.serial_high = v32,
                    AtCommand::SL => self.radio.serial_low = v32,
                    _ => {}
                }
            } else {
                self.stats.error_replies += 1;
            }
            return;
        }
        self.stats.unmatched_replies += 1;
    }

    /// Advances time: expires an unanswered query.
    pub fn on_tick(&mut self, now_ms: u64) {
        if let Some(p) = self.pending
            && now_ms.saturating_sub(p.sent_ms) > self.config.db_timeout_ms
        {
            self.pending = None;
            self.stats.timeouts += 1;
            self.abandon(p.frame_id);
        }
        self.prune(now_ms);
    }

    /// Mean of the readings in the last [`TrackerConfig::average_window_ms`], and how many.
    pub fn mean_dbm(&mut self, now_ms: u64) -> Option<(f64, usize)> {
        self.prune(now_ms);
        if self.window.is_empty() {
            return None;
        }
        let n = self.window.len();
        let sum: f64 = self.window.iter().map(|&(_, d)| f64::from(d)).sum();
        Some((sum / n as f64, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BEACON: u64 = 0x0013_A200_40A1_B2C3;

    fn rx(src64: u64) -> Frame {
        Frame::ZigbeeRx {
            src64,
            src16: 0x1234,
            options: 0x02,
            data: vec![0, 0, 0, 1],
        }
    }

    fn db_reply(frame_id: u8, v: u8) -> Frame {
        Frame::AtResponse {
            frame_id,
            command: AtCommand::DB,
            status: AtStatus::Ok,
            data: vec![v],
        }
    }

    fn tracker() -> RssiTracker {
        RssiTracker::new(TrackerConfig::new(
            RssiSource::DbQuery,
            BeaconFilter::Addr64(BEACON),
        ))
    }

    fn sent_id(actions: &[Action]) -> u8 {
        match actions {
            [
                Action::Send(Frame::AtCommand {
                    frame_id,
                    command: AtCommand::DB,
                    ..
                }),
            ] => *frame_id,
            other => panic!("expected one DB query, got {other:?}"),
        }
    }

    #[test]
    fn beacon_packet_triggers_db_query_and_matching_reply_is_a_reading() {
        let mut t = tracker();
        let id = sent_id(&t.on_frame(&rx(BEACON), 100));
        assert_ne!(id, 0);
        let a = t.on_frame(&db_reply(id, 0x3E), 103);
        assert_eq!(
            a,
            vec![Action::Reading(RssiReading {
                t_ms: 100,
                dbm: -62,
                packet: 1
            })]
        );
        assert_eq!(t.pending_query(), None);
    }

    #[test]
    fn other_sources_are_ignored() {
        let mut t = tracker();
        assert!(t.on_frame(&rx(0xDEAD), 0).is_empty());
        assert_eq!(t.stats().other_packets, 1);
        assert_eq!(t.stats().queries_sent, 0);
    }

    #[test]
    fn reply_after_the_next_packet_is_stale() {
        let mut t = tracker();
        let id1 = sent_id(&t.on_frame(&rx(BEACON), 0));
        let id2 = sent_id(&t.on_frame(&rx(BEACON), 50));
        assert_ne!(id1, id2);
        assert!(t.on_frame(&db_reply(id1, 0x28), 52).is_empty());
        assert_eq!(t.stats().stale_replies, 1);
        // the second query is still good
        assert_eq!(t.on_frame(&db_reply(id2, 0x29), 53).len(), 1);
        // a packet from someone else also makes an outstanding answer ambiguous
        let id3 = sent_id(&t.on_frame(&rx(BEACON), 100));
        t.on_frame(&rx(0xDEAD), 101);
        assert!(t.on_frame(&db_reply(id3, 0x30), 102).is_empty());
        assert_eq!(t.stats().stale_replies, 2);
        assert_eq!(t.stats().unmatched_replies, 0);
    }

    #[test]
    fn timeout_and_wrong_ids_and_bad_status() {
        let mut t = tracker();
        let id = sent_id(&t.on_frame(&rx(BEACON), 0));
        t.on_tick(500);
        assert_eq!(t.stats().timeouts, 1);
        assert!(t.on_frame(&db_reply(id, 0x28), 501).is_empty());
        assert!(t.on_frame(&db_reply(99, 0x28), 502).is_empty());
        assert_eq!(t.stats().unmatched_replies, 1);
        let id = sent_id(&t.on_frame(&rx(BEACON), 600));
        let err = Frame::AtResponse {
            frame_id: id,
            command: AtCommand::DB,
            status: AtStatus::Error,
            data: vec![],
        };
        assert!(t.on_frame(&err, 601).is_empty());
        assert_eq!(t.stats().error_replies, 1);
        let id = sent_id(&t.on_frame(&rx(BEACON), 700));
        assert!(t.on_frame(&db_reply(id, 0), 701).is_empty());
        assert_eq!(t.stats().zero_db, 1);
    }

    #[test]
    fn frame_ids_skip_zero_when_wrapping() {
        let mut t = tracker();
        let mut seen = Vec::new();
        for i in 0..300u64 {
            let id = sent_id(&t.on_frame(&rx(BEACON), i * 50));
            seen.push(id);
            t.on_frame(&db_reply(id, 40), i * 50 + 1);
        }
        assert!(!seen.contains(&0));
        assert_eq!(seen[255], 1);
        assert_eq!(t.stats().readings, 300);
    }

    #[test]
    fn per_packet_mode_reads_rssi_bytes() {
        let mut t = RssiTracker::new(TrackerConfig::new(
            RssiSource::PerPacket,
            BeaconFilter::Addr16(0x1234),
        ));
        let f = Frame::Rx16 {
            src16: 0x1234,
            rssi: 0x5E,
            options: 1,
            data: vec![],
        };
        let a = t.on_frame(&f, 10);
        assert!(matches!(
            a[..],
            [Action::Reading(RssiReading { dbm: -94, .. })]
        ));
        let other = Frame::Rx16 {
            src16: 0x9999,
            rssi: 0x20,
            options: 1,
            data: vec![],
        };
        assert!(t.on_frame(&other, 11).is_empty());
        // a 0x90 in per-packet mode is a configuration mismatch, no query is sent
        let mut t2 = RssiTracker::new(TrackerConfig::new(RssiSource::PerPacket, BeaconFilter::Any));
        assert!(t2.on_frame(&rx(BEACON), 0).is_empty());
        assert_eq!(t2.stats().source_mismatch, 1);
    }

    #[test]
    fn averaging_window() {
        let mut t = RssiTracker::new(TrackerConfig::new(RssiSource::PerPacket, BeaconFilter::Any));
        for (i, r) in [40u8, 42, 44, 46].iter().enumerate() {
            let f = Frame::Rx16 {
                src16: 1,
                rssi: *r,
                options: 0,
                data: vec![],
            };
            t.on_frame(&f, i as u64 * 400);
        }
        // window 1000 ms at t = 1200: readings at 400, 800, 1200
        assert_eq!(t.mean_dbm(1200), Some((-44.0, 3)));
        assert_eq!(t.mean_dbm(5000), None);
    }

    #[test]
    fn startup_probes_fill_radio_info() {
        let mut t = tracker();
        let q = t.startup_queries();
        assert_eq!(q.len(), 4);
        let Frame::AtCommand { frame_id, .. } = q[0] else {
            panic!()
        };
        let ans = Frame::AtResponse {
            frame_id,
            command: AtCommand::AP,
            status: AtStatus::Ok,
            data: vec![2],
        };
        t.on_frame(&ans, 0);
        assert_eq!(t.radio().ap, Some(2));
    }

    #[test]
    fn beacon_address_parsing() {
        assert_eq!(
            "0013A20040A1B2C3".parse::<BeaconFilter>(),
            Ok(BeaconFilter::Addr64(BEACON))
        );
        assert_eq!(
            "00:13:a2:00:40:a1:b2:c3".parse::<BeaconFilter>(),
            Ok(BeaconFilter::Addr64(BEACON))
        );
        assert_eq!("0x1234".parse(), Ok(BeaconFilter::Addr16(0x1234)));
        assert_eq!("any".parse(), Ok(BeaconFilter::Any));
        assert!("12345".parse::<BeaconFilter>().is_err());
        assert!("zz".parse::<BeaconFilter>().is_err());
        assert_eq!(BeaconFilter::Addr64(BEACON).to_string(), "0013A20040A1B2C3");
    }
}
