//! A fake XBee on one end of a serial port (normally the master side of a pseudo-terminal from
//! [`pty_pair`]): it "receives" a beacon packet at a fixed rate (20 Hz by default), with an
//! RSSI taken from an [`RssiField`] at the emulated rover's position, and reports it as the
//! real radio would:
//!
//! * Zigbee firmware: a `0x90` from the beacon address, and the value in the `DB` register,
//!   which it returns in a `0x88` when asked with a `0x08 DB` query;
//! * 802.15.4 firmware (`AO=2`): a `0x80` carrying the RSSI byte.
//!
//! It also answers `AP`, `VR`, `SH`, `SL` and `BD` queries, acknowledges parameter writes with OK,
//! and answers unknown commands with status 2 (invalid command). With
//! [`FakeXbeeConfig::api`] `None` it imitates a radio left in transparent mode (`AP=0`): it
//! prints the beacon payload as text and never sends a frame.
//!
//! The field is a closure or any [`RssiField`]: hardware does not depend on the simulator, the
//! coordinator glues sim-world's RSSI field to this trait.

use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use crate::stoppable::StoppableThread;
use crate::xbee::{ApiMode, AtCommand, AtStatus, Decoder, Event, Frame, encode};

/// RSSI at a position, in dBm; `None` when the packet is lost (below sensitivity).
pub trait RssiField: Send {
    fn rssi_dbm(&mut self, x: f64, y: f64) -> Option<f64>;
}

impl<F: FnMut(f64, f64) -> Option<f64> + Send> RssiField for F {
    fn rssi_dbm(&mut self, x: f64, y: f64) -> Option<f64> {
        self(x, y)
    }
}

/// A position shared between the thing that moves the rover (a mock rosbridge, a test) and
/// the things that sense it (the fake XBee). Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct SharedPosition(Arc<Mutex<(f64, f64)>>);

impl SharedPosition {
    pub fn new(x: f64, y: f64) -> Self {
        SharedPosition(Arc::new(Mutex::new((x, y))))
    }
    pub fn get(&self) -> (f64, f64) {
        *self.0.lock().unwrap_or_else(|p| p.into_inner())
    }
    pub fn set(&self, x: f64, y: f64) {
        *self.0.lock().unwrap_or_else(|p| p.into_inner()) = (x, y);
    }
}

/// Which firmware to imitate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Firmware {
    /// `0x90` receive frames; RSSI via `DB`.
    Zigbee,
    /// `0x80` receive frames with an RSSI byte (`AO=2`).
    Ieee802154,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FakeXbeeConfig {
    /// `None`: transparent mode (no frames at all).
    pub api: Option<ApiMode>,
    pub firmware: Firmware,
    pub beacon64: u64,
    pub beacon16: u16,
    /// Beacon packets per second.
    pub rate_hz: f64,
    /// The fake radio's own serial number (answers to `SH`/`SL`).
    pub serial: u64,
    /// Send a modem status "hardware reset" (`0x8A 00`) at start, as a radio does on power-up.
    pub announce_reset: bool,
}

impl Default for FakeXbeeConfig {
    fn default() -> Self {
        FakeXbeeConfig {
            api: Some(ApiMode::Ap2),
            firmware: Firmware::Zigbee,
            beacon64: 0x0013_A200_40A1_B2C3,
            beacon16: 0x7D13,
            rate_hz: 20.0,
            serial: 0x0013_A200_4000_0001,
            announce_reset: true,
        }
    }
}

/// Counters of a fake radio.
#[derive(Debug, Default)]
pub struct FakeXbeeStats {
    pub packets_sent: AtomicU64,
    /// Beacon packets "lost" (the field returned `None`).
    pub packets_lost: AtomicU64,
    pub db_answered: AtomicU64,
    pub queries: AtomicU64,
    /// Writes that timed out (nobody reading the other end).
    pub write_timeouts: AtomicU64,
}

/// A running fake radio thread.
pub struct FakeXbee {
    thread: StoppableThread<()>,
    stats: Arc<FakeXbeeStats>,
}

/// A connected pseudo-terminal pair: `(master, slave)`. The slave's `name()` is a `/dev/pts/N`
/// path that code opening a port by path can use. `TTYPort::pair` is not thread-safe: callers
/// (tests) must serialise their calls.
pub fn pty_pair() -> Result<(TTYPort, TTYPort), serialport::Error> {
    TTYPort::pair()
}

impl FakeXbee {
    /// Starts the fake radio on `port`, sensing `field` at `position()` for every packet.
    pub fn spawn(
        port: Box<dyn SerialPort>,
        config: FakeXbeeConfig,
        field: impl RssiField + 'static,
        position: impl FnMut() -> (f64, f64) + Send + 'static,
    ) -> io::Result<FakeXbee> {
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(FakeXbeeStats::default());
        let mut radio = Radio {
            port,
            config,
            field: Box::new(field),
            position: Box::new(position),
            stop: stop.clone(),
            stats: stats.clone(),
            db: 0,
            seq: 0,
        };
        let thread = StoppableThread::spawn("fake-xbee", stop, move || radio.run())?;
        Ok(FakeXbee { thread, stats })
    }

    pub fn stats(&self) -> &FakeXbeeStats {
        &self.stats
    }

    /// Stops the thread (it notices within a few ms).
    pub fn stop(mut self) {
        self.thread.stop();
    }
}

struct Radio {
    port: Box<dyn SerialPort>,
    config: FakeXbeeConfig,
    field: Box<dyn RssiField>,
    position: Box<dyn FnMut() -> (f64, f64) + Send>,
    stop: Arc<AtomicBool>,
    stats: Arc<FakeXbeeStats>,
    /// The `DB` register: -dBm magnitude of the last packet, 0 until one arrives.
    db: u8,
    seq: u32,
}

impl Radio {
    fn send(&mut self, frame: &Frame) {
        let Some(mode) = self.config.api else { return };
        let Ok(bytes) = encode(frame, mode) else {
            return;
        };
        self.write(&bytes);
    }

    fn write(&mut self, bytes: &[u8]) {
        if let Err(e) = self.port.write_all(bytes).and_then(|_| self.port.flush()) {
            if e.kind() == io::ErrorKind::TimedOut {
                self.stats.write_timeouts.fetch_add(1, Ordering::Relaxed);
            } else {
                // The other end is not open (yet): behave like a radio nobody listens to.
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }

    fn run(&mut self) {
        let _ = self.port.set_timeout(Duration::from_millis(5));
        let period = Duration::from_secs_f64(1.0 / self.config.rate_hz.max(0.1));
        let mut decoder = self.config.api.map(Decoder::with_mode);
        if self.config.announce_reset {
            self.send(&Frame::ModemStatus { status: 0 });
        }
        let mut next = Instant::now();
        let mut buf = [0u8; 256];
        while !self.stop.load(Ordering::Relaxed) {
            match self.port.read(&mut buf) {
                Ok(0) => std::thread::sleep(Duration::from_millis(2)),
                Ok(n) => {
                    if let Some(d) = decoder.as_mut() {
                        let events = d.feed(&buf[..n]);
                        for e in events {
                            if let Event::Frame(f) = e {
                                self.on_host_frame(&f.frame);
                            }
                        }
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
                // EIO while the slave side is closed: wait for it to be opened.
                Err(_) => std::thread::sleep(Duration::from_millis(2)),
            }
            let now = Instant::now();
            if now >= next {
                self.beacon_packet();
                next += period;
                if next < now {
                    next = now + period;
                }
            }
        }
    }

    fn beacon_packet(&mut self) {
        let (x, y) = (self.position)();
        let Some(dbm) = self.field.rssi_dbm(x, y) else {
            self.stats.packets_lost.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let mag = (-dbm).round().clamp(1.0, 255.0) as u8;
        self.db = mag;
        self.seq = self.seq.wrapping_add(1);
        let payload = self.seq.to_be_bytes().to_vec();
        self.stats.packets_sent.fetch_add(1, Ordering::Relaxed);
        match self.config.api {
            None => {
                let text = format!("beacon {}\r\n", self.seq);
                self.write(text.as_bytes());
            }
            Some(_) => {
                let frame = match self.config.firmware {
                    Firmware::Zigbee => Frame::ZigbeeRx {
                        src64: self.config.beacon64,
                        src16: self.config.beacon16,
                        options: 0x02,
                        data: payload,
                    },
                    Firmware::Ieee802154 => Frame::Rx64 {
                        src64: self.config.beacon64,
                        rssi: mag,
                        options: 0x02,
                        data: payload,
                    },
                };
                self.send(&frame);
            }
        }
    }

    fn on_host_frame(&mut self, frame: &Frame) {
        let Frame::AtCommand {
            frame_id,
            command,
            parameter,
        } = frame
        else {
            return;
        };
        self.stats.queries.fetch_add(1, Ordering::Relaxed);
        if *frame_id == 0 {
            return;
        }
        let ap = self.config.api.map_or(0, ApiMode::number);
        let (status, data) = if !parameter.is_empty() {
            (AtStatus::Ok, Vec::new())
        } else {
            match *command {
                AtCommand::DB => {
                    self.stats.db_answered.fetch_add(1, Ordering::Relaxed);
                    (AtStatus::Ok, vec![self.db])
                }
                AtCommand::AP => (AtStatus::Ok, vec![ap]),
                AtCommand::BD => (AtStatus::Ok, vec![7]),
                AtCommand::VR => (
                    AtStatus::Ok,
                    match self.config.firmware {
                        Firmware::Zigbee => vec![0x40, 0x6F],
                        Firmware::Ieee802154 => vec![0x20, 0x05],
                    },
                ),
                AtCommand::SH => (
                    AtStatus::Ok,
                    ((self.config.serial >> 32) as u32).to_be_bytes().to_vec(),
                ),
                AtCommand::SL => (
                    AtStatus::Ok,
                    (self.config.serial as u32).to_be_bytes().to_vec(),
                ),
                _ => (AtStatus::InvalidCommand, Vec::new()),
            }
        };
        self.send(&Frame::AtResponse {
            frame_id: *frame_id,
            command: *command,
            status,
            data,
        });
    }
}
