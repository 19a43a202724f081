//! The serial link against the fake XBee over a pseudo-terminal pair. `TTYPort::pair` is not
//! thread-safe, so every test holds `PTY` while it creates its pair.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use serialport::SerialPort;
use swarmrank_hardware::emulation::{FakeXbee, FakeXbeeConfig, Firmware, SharedPosition, pty_pair};
use swarmrank_hardware::serial::{
    BeaconFilter, LinkEvent, RssiReading, RssiSource, SerialConfig, SerialError, TrackerConfig,
    XbeeLink,
};
use swarmrank_hardware::xbee::ApiMode;

static PTY: Mutex<()> = Mutex::new(());

const BEACON: u64 = 0x0013_A200_40A1_B2C3;

/// A simple deterministic field: -40 dBm at the origin, falling 3 dB/m in x and 1 dB/m in y.
fn field(x: f64, y: f64) -> Option<f64> {
    let v = -40.0 - 3.0 * x - y;
    (v >= -100.0).then_some(v)
}

struct Rig {
    fake: FakeXbee,
    link: XbeeLink,
    pos: SharedPosition,
}

fn rig(fake_cfg: FakeXbeeConfig, link_mode: ApiMode, source: RssiSource, by_path: bool) -> Rig {
    let _g = PTY.lock().unwrap_or_else(|p| p.into_inner());
    let (master, slave) = pty_pair().expect("pty pair");
    let pos = SharedPosition::new(2.0, 1.0);
    let p = pos.clone();
    let fake = FakeXbee::spawn(Box::new(master), fake_cfg, field, move || p.get()).unwrap();
    let mut cfg = SerialConfig::new(
        slave.name().unwrap_or_default(),
        115_200,
        link_mode,
        TrackerConfig::new(source, BeaconFilter::Addr64(BEACON)),
    );
    cfg.first_frame_timeout = Duration::from_millis(600);
    cfg.read_timeout = Duration::from_millis(50);
    let link = if by_path {
        let l = XbeeLink::open(cfg).expect("open pty slave by path");
        drop(slave);
        l
    } else {
        XbeeLink::from_port(Box::new(slave), cfg).unwrap()
    };
    Rig { fake, link, pos }
}

/// Collects readings until `n` arrived (or a generous deadline, to avoid a hang).
fn readings(link: &XbeeLink, n: usize) -> Vec<RssiReading> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut out = Vec::new();
    while out.len() < n && Instant::now() < deadline {
        match link.recv_timeout(Duration::from_millis(200)) {
            Some(LinkEvent::Reading(r)) => out.push(r),
            Some(LinkEvent::Fatal(e)) => panic!("link failed: {e}"),
            _ => {}
        }
    }
    out
}

#[test]
fn db_queries_after_zigbee_packets_give_the_field_value() {
    for (mode, by_path) in [(ApiMode::Ap2, true), (ApiMode::Ap1, false)] {
        let cfg = FakeXbeeConfig {
            api: Some(mode),
            ..FakeXbeeConfig::default()
        };
        let r = rig(cfg, mode, RssiSource::DbQuery, by_path);
        let first = readings(&r.link, 5);
        assert_eq!(first.len(), 5, "{mode}");
        assert!(first.iter().all(|x| x.dbm == -47), "{mode}: {first:?}");
        // Move the rover; once the new position is sensed, the readings follow the field.
        r.pos.set(5.0, 0.0);
        let later = readings(&r.link, 30);
        assert_eq!(later.len(), 30);
        assert!(later.iter().all(|x| x.dbm == -47 || x.dbm == -55));
        assert_eq!(later.last().unwrap().dbm, -55);
        let summary = r.link.stop();
        assert_eq!(summary.radio.ap, Some(mode.number()));
        assert!(summary.tracker.queries_sent >= 35);
        assert!(
            r.fake
                .stats()
                .db_answered
                .load(std::sync::atomic::Ordering::Relaxed)
                >= 35
        );
        r.fake.stop();
    }
}

#[test]
fn per_packet_rssi_from_802154_frames() {
    let cfg = FakeXbeeConfig {
        api: Some(ApiMode::Ap1),
        firmware: Firmware::Ieee802154,
        ..FakeXbeeConfig::default()
    };
    let r = rig(cfg, ApiMode::Ap1, RssiSource::PerPacket, false);
    r.pos.set(1.0, 3.0);
    let got = readings(&r.link, 20);
    assert_eq!(got.len(), 20);
    assert_eq!(got.last().unwrap().dbm, -46);
    let s = r.link.stop();
    assert_eq!(s.tracker.queries_sent, 0);
}

fn fatal(link: &XbeeLink) -> SerialError {
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Some(LinkEvent::Fatal(e)) = link.recv_timeout(Duration::from_millis(200)) {
            return e;
        }
    }
    panic!("the link did not fail");
}

#[test]
fn transparent_mode_radio_fails_loudly() {
    let cfg = FakeXbeeConfig {
        api: None,
        ..FakeXbeeConfig::default()
    };
    let r = rig(cfg, ApiMode::Ap2, RssiSource::DbQuery, false);
    let e = fatal(&r.link);
    let msg = e.to_string();
    assert!(
        matches!(e, SerialError::NoApiFrames { bytes_seen, .. } if bytes_seen > 0),
        "{msg}"
    );
    assert!(msg.contains("transparent mode"), "{msg}");
}

#[test]
fn silent_port_fails_loudly() {
    let _g = PTY.lock().unwrap_or_else(|p| p.into_inner());
    let (_master, slave) = pty_pair().unwrap();
    let mut cfg = SerialConfig::new(
        "pty",
        115_200,
        ApiMode::Ap2,
        TrackerConfig::new(RssiSource::DbQuery, BeaconFilter::Any),
    );
    cfg.first_frame_timeout = Duration::from_millis(300);
    let link = XbeeLink::from_port(Box::new(slave), cfg).unwrap();
    let e = fatal(&link);
    assert!(e.to_string().contains("No bytes at all"), "{e}");
}

#[test]
fn ap_mode_mismatch_is_reported() {
    // Radio in AP=2, bridge configured for AP=1: the AP probe answer gives it away.
    let cfg = FakeXbeeConfig::default();
    let r = rig(cfg, ApiMode::Ap1, RssiSource::DbQuery, false);
    let e = fatal(&r.link);
    assert!(matches!(e, SerialError::ApMismatch { radio: 2, .. }), "{e}");
    assert!(e.to_string().contains("serial.ap to 2"));
}

#[test]
fn opening_a_missing_port_gives_advice() {
    let cfg = SerialConfig::new(
        "/dev/serial/by-id/does-not-exist",
        115_200,
        ApiMode::Ap2,
        TrackerConfig::new(RssiSource::DbQuery, BeaconFilter::Any),
    );
    let e = XbeeLink::open(cfg).err().expect("must fail");
    assert!(matches!(e, SerialError::Open { .. }));
    assert!(e.to_string().contains("/dev/serial/by-id"), "{e}");
}
