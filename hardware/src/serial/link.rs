//! The serial link to the XBee: a blocking reader thread (read timeout, no busy loop) that feeds
//! the [`Decoder`] and the [`RssiTracker`], writes the tracker's `DB` queries, and hands readings
//! to the caller over a channel. All protocol decisions are the tracker's; this file only moves
//! bytes and watches the clock.
//!
//! Failing loudly: if no valid API frame arrives within
//! [`SerialConfig::first_frame_timeout`] the link stops with [`SerialError::NoApiFrames`],
//! whose advice distinguishes "no bytes at all" from "bytes but no frames" (transparent mode,
//! wrong baud, wrong `AP`). If the radio's `AP` answer disagrees with the configured mode the
//! link stops with [`SerialError::ApMismatch`].

use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serialport::SerialPort;
use thiserror::Error;

use super::tracker::{Action, RadioInfo, RssiReading, RssiTracker, TrackerConfig, TrackerStats};
use crate::stoppable::StoppableThread;
use crate::xbee::{
    ApiMode, DecodedFrame, Decoder, DecoderStats, EncodeError, Event, Frame, encode,
};

/// Settings of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialConfig {
    /// Device path; prefer `/dev/serial/by-id/...` on the rover.
    pub port: String,
    pub baud: u32,
    pub mode: ApiMode,
    pub tracker: TrackerConfig,
    /// Read timeout of the reader thread (50-200 ms; a timeout is "no data yet").
    pub read_timeout: Duration,
    /// Give up, loudly, if no API frame has arrived by then.
    pub first_frame_timeout: Duration,
    /// Send the `AP`/`VR`/`SH`/`SL` probes at startup (any answer proves API mode).
    pub probe: bool,
    /// Also forward every decoded frame as [`LinkEvent::Frame`] (for raw recording). Off by
    /// default: nobody may drain them.
    pub forward_frames: bool,
    /// The instant `t_ms` counts from; `None`: when the link starts. Give the link and the
    /// rosbridge client the same epoch so readings and poses share one clock.
    pub epoch: Option<Instant>,
}

impl SerialConfig {
    pub fn new(port: impl Into<String>, baud: u32, mode: ApiMode, tracker: TrackerConfig) -> Self {
        SerialConfig {
            port: port.into(),
            baud,
            mode,
            tracker,
            read_timeout: Duration::from_millis(100),
            first_frame_timeout: Duration::from_secs(5),
            probe: true,
            forward_frames: false,
            epoch: None,
        }
    }
}

/// Errors of the serial link. Each says what to check.
#[derive(Debug, Error)]
pub enum SerialError {
    #[error("cannot open serial port {port}: {source}. {advice}")]
    Open {
        port: String,
        source: serialport::Error,
        advice: &'static str,
    },
    #[error(
        "no valid XBee API frame on {port} ({baud} baud, {mode}) within {waited:?}: {bytes_seen} bytes received, {drops}. {advice}"
    )]
    NoApiFrames {
        port: String,
        baud: u32,
        mode: ApiMode,
        waited: Duration,
        bytes_seen: u64,
        /// Decoder statistics (drops by reason, escape pairs seen).
        drops: String,
        advice: String,
    },
    #[error(
        "the radio on {port} reports AP={radio} but the bridge is configured for {configured}: set the bridge's serial.ap to {radio}, or the radio's AP to {}",
        configured.number()
    )]
    ApMismatch {
        port: String,
        configured: ApiMode,
        radio: u8,
    },
    #[error("serial I/O error on {port}: {source} (was the adapter unplugged?)")]
    Io { port: String, source: io::Error },
    #[error("cannot encode frame: {0}")]
    Encode(#[from] EncodeError),
    #[error("the serial link has stopped")]
    Stopped,
}

/// Advice for a link that saw no API frame, from what the decoder saw. Pure, for tests.
pub fn no_frames_advice(mode: ApiMode, baud: u32, stats: &DecoderStats) -> String {
    if stats.bytes_in == 0 {
        return "No bytes at all: check the port path (prefer /dev/serial/by-id/), that the radio \
                is powered, and that the beacon is transmitting; the startup AT probes got no \
                answer either, so the radio is not in API mode at this baud or not connected."
            .to_owned();
    }
    let mut advice = String::from("Bytes arrived but none formed a valid API frame. ");
    let printable = stats.drops.garbage_bytes * 2 > stats.bytes_in;
    if mode == ApiMode::Ap1 && stats.escape_pairs > 0 && stats.drops.frames() > 0 {
        advice.push_str(
            "Escape sequences (7D 5E/5D/31/33) were seen: the radio is probably in AP=2; set \
             serial.ap = 2. ",
        );
    }
    if printable {
        advice.push_str(
            "Most bytes were outside any frame: the radio is probably in transparent mode \
             (AP=0, the factory default); set AP=2 (or 1) with XCTU and write it (WR). ",
        );
    }
    advice.push_str(&format!(
        "Also check the baud rate: the factory default is 9600 (BD=3), swarmrank expects the \
         configured {baud} (BD=7 for 115200)."
    ));
    advice
}

/// What the reader thread reports.
#[derive(Debug)]
pub enum LinkEvent {
    /// An RSSI reading of the beacon.
    Reading(RssiReading),
    /// A decoded frame (only with [`SerialConfig::forward_frames`]); `t_ms` on the link clock.
    Frame { t_ms: u64, frame: DecodedFrame },
    /// The radio answered the startup probes.
    Radio(RadioInfo),
    /// The link stopped on an error; no more events follow.
    Fatal(SerialError),
}

/// Final counters of a link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkSummary {
    pub decoder: DecoderStats,
    pub tracker: TrackerStats,
    pub radio: RadioInfo,
}

type SharedPort = Arc<Mutex<Box<dyn SerialPort>>>;

/// A running link: a reader thread plus a shared writer.
pub struct XbeeLink {
    thread: StoppableThread<LinkSummary>,
    port_name: String,
    mode: ApiMode,
    events: Receiver<LinkEvent>,
    writer: SharedPort,
    started: Instant,
}

fn open_advice(e: &serialport::Error) -> &'static str {
    match e.kind() {
        serialport::ErrorKind::NoDevice => {
            "Check the path (ls /dev/serial/by-id/) and that the adapter is plugged in."
        }
        serialport::ErrorKind::Io(io::ErrorKind::PermissionDenied) => {
            "Add the user to the dialout group (sudo usermod -aG dialout $USER, then log in again)."
        }
        serialport::ErrorKind::Io(io::ErrorKind::NotFound) => {
            "No such device: check the path (ls /dev/serial/by-id/)."
        }
        _ if e.to_string().contains("busy") || e.to_string().contains("Resource") => {
            "The port is opened exclusively: is another bridge (or a stale instance, or XCTU) using it?"
        }
        _ => {
            "Check the path, permissions (dialout group) and that no other program holds the port."
        }
    }
}

impl XbeeLink {
    /// Opens `config.port` (8N1, no flow control) and starts the reader.
    pub fn open(config: SerialConfig) -> Result<XbeeLink, SerialError> {
        let port = serialport::new(&config.port, config.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(config.read_timeout)
            .open()
            .map_err(|source| SerialError::Open {
                port: config.port.clone(),
                advice: open_advice(&source),
                source,
            })?;
        Self::from_port(port, config)
    }

    /// Starts a link on an already open port (e.g. one end of a pseudo-terminal pair).
    pub fn from_port(
        mut port: Box<dyn SerialPort>,
        config: SerialConfig,
    ) -> Result<XbeeLink, SerialError> {
        let io_err = |source: serialport::Error| SerialError::Open {
            port: config.port.clone(),
            advice: open_advice(&source),
            source,
        };
        port.set_timeout(config.read_timeout).map_err(io_err)?;
        let writer: SharedPort = Arc::new(Mutex::new(port.try_clone().map_err(io_err)?));
        let (tx, rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let started = config.epoch.unwrap_or_else(Instant::now);
        let reader = Reader {
            config: config.clone(),
            port,
            writer: writer.clone(),
            tx,
            stop: stop.clone(),
            started,
            opened: Instant::now(),
        };
        let thread = StoppableThread::spawn("xbee-reader", stop, move || reader.run()).map_err(
            |source| SerialError::Io {
                port: config.port.clone(),
                source,
            },
        )?;
        Ok(XbeeLink {
            thread,
            port_name: config.port,
            mode: config.mode,
            events: rx,
            writer,
            started,
        })
    }

    /// Milliseconds since the link started (the clock of [`RssiReading::t_ms`]).
    pub fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }

    /// The event channel.
    pub fn events(&self) -> &Receiver<LinkEvent> {
        &self.events
    }

    /// The next event, waiting at most `timeout`. `None` on timeout or once the reader is gone.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<LinkEvent> {
        self.events.recv_timeout(timeout).ok()
    }

    /// Writes a frame to the radio.
    pub fn send(&self, frame: &Frame) -> Result<(), SerialError> {
        if self.thread.stopping() {
            return Err(SerialError::Stopped);
        }
        let bytes = encode(frame, self.mode)?;
        write_port(&self.writer, &bytes).map_err(|source| SerialError::Io {
            port: self.port_name.clone(),
            source,
        })
    }

    /// Stops the reader and returns its counters.
    pub fn stop(mut self) -> LinkSummary {
        self.thread.stop().unwrap_or_default()
    }
}

fn write_port(writer: &SharedPort, bytes: &[u8]) -> io::Result<()> {
    let mut w = writer
        .lock()
        .map_err(|_| io::Error::other("serial writer lock poisoned"))?;
    w.write_all(bytes)?;
    w.flush()
}

struct Reader {
    config: SerialConfig,
    port: Box<dyn SerialPort>,
    writer: SharedPort,
    tx: Sender<LinkEvent>,
    stop: Arc<AtomicBool>,
    /// Epoch of `t_ms`.
    started: Instant,
    /// When this link was opened (the first-frame timeout counts from here).
    opened: Instant,
}

impl Reader {
    fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }

    fn run(mut self) -> LinkSummary {
        let mut decoder = Decoder::with_mode(self.config.mode);
        let mut tracker = RssiTracker::new(self.config.tracker);
        let result = self.run_inner(&mut decoder, &mut tracker);
        if let Err(e) = result {
            tracing::error!("{e}");
            let _ = self.tx.send(LinkEvent::Fatal(e));
        }
        LinkSummary {
            decoder: *decoder.stats(),
            tracker: *tracker.stats(),
            radio: *tracker.radio(),
        }
    }

    fn write(&self, frame: &Frame) -> Result<(), SerialError> {
        let bytes = encode(frame, self.config.mode)?;
        write_port(&self.writer, &bytes).map_err(|source| SerialError::Io {
            port: self.config.port.clone(),
            source,
        })
    }

    fn run_inner(
        &mut self,
        decoder: &mut Decoder,
        tracker: &mut RssiTracker,
    ) -> Result<(), SerialError> {
        if self.config.probe {
            for q in tracker.startup_queries() {
                self.write(&q)?;
            }
        }
        let mut buf = [0u8; 512];
        let mut got_frame = false;
        let mut radio_reported = false;
        while !self.stop.load(Ordering::Relaxed) {
            let events = match self.port.read(&mut buf) {
                Ok(0) => {
                    // A closed pty peer reads as end of file: wait like a timeout would.
                    std::thread::sleep(self.config.read_timeout);
                    decoder.flush()
                }
                Ok(n) => decoder.feed(&buf[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut
                            | io::ErrorKind::WouldBlock
                            | io::ErrorKind::Interrupted
                    ) =>
                {
                    // A silent line: a partial frame will not be completed.
                    decoder.flush()
                }
                Err(source) => {
                    return Err(SerialError::Io {
                        port: self.config.port.clone(),
                        source,
                    });
                }
            };
            let now = self.now_ms();
            for ev in events {
                let Event::Frame(df) = ev else { continue };
                got_frame = true;
                for action in tracker.on_frame(&df.frame, now) {
                    match action {
                        Action::Send(f) => self.write(&f)?,
                        Action::Reading(r) => {
                            let _ = self.tx.send(LinkEvent::Reading(r));
                        }
                    }
                }
                if self.config.forward_frames {
                    let _ = self.tx.send(LinkEvent::Frame {
                        t_ms: now,
                        frame: df,
                    });
                }
            }
            tracker.on_tick(now);
            let radio = *tracker.radio();
            if !radio_reported && radio.ap.is_some() {
                radio_reported = true;
                if let Some(ap) = radio.ap
                    && ap != self.config.mode.number()
                {
                    return Err(SerialError::ApMismatch {
                        port: self.config.port.clone(),
                        configured: self.config.mode,
                        radio: ap,
                    });
                }
                let _ = self.tx.send(LinkEvent::Radio(radio));
            }
            let waited = self.opened.elapsed();
            if !got_frame && waited > self.config.first_frame_timeout {
                let s = decoder.stats();
                return Err(SerialError::NoApiFrames {
                    port: self.config.port.clone(),
                    baud: self.config.baud,
                    mode: self.config.mode,
                    waited,
                    bytes_seen: s.bytes_in,
                    drops: format!("drops {:?}, escape pairs {}", s.drops, s.escape_pairs),
                    advice: no_frames_advice(self.config.mode, self.config.baud, s),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::xbee::decode_all;

    #[test]
    fn advice_for_silence_transparent_mode_and_ap_mismatch() {
        let (_, s) = decode_all(b"", ApiMode::Ap2);
        assert!(no_frames_advice(ApiMode::Ap2, 115200, &s).contains("No bytes at all"));

        let (_, s) = decode_all(
            b"hello from the beacon in transparent mode\r\n",
            ApiMode::Ap2,
        );
        let a = no_frames_advice(ApiMode::Ap2, 115200, &s);
        assert!(a.contains("transparent mode"), "{a}");
        assert!(a.contains("9600"));

        let f = Frame::ZigbeeRx {
            src64: 0x0013_A200_40A1_B2C3,
            src16: 0x1234,
            options: 2,
            data: vec![1, 2, 3, 4],
        };
        let bytes = encode(&f, ApiMode::Ap2).unwrap().repeat(3);
        let (_, s) = decode_all(&bytes, ApiMode::Ap1);
        assert_eq!(s.frames, 0);
        let a = no_frames_advice(ApiMode::Ap1, 115200, &s);
        assert!(a.contains("AP=2"), "{a}");
    }
}
