//! The live view's web server: 127.0.0.1 only, the page and its assets in the binary.
//!
//! `GET /` is the page, `GET /events` a server-sent event stream fed by the [`ViewHub`],
//! `POST /control?pause`, `?play` and `?speed=HZ|max` set the playback, `GET /status` is the
//! playback as JSON. HTTP is parsed only as far as these need: one request per connection.

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};

use super::hub::ViewHub;

const PAGE: &str = include_str!("page.html");
/// Longest request head read.
const MAX_HEAD: usize = 8192;
/// A comment on an idle stream every this often (proxies and browsers keep it open).
const KEEPALIVE: Duration = Duration::from_secs(10);

pub struct ViewServer {
    pub addr: SocketAddr,
    stop: Arc<AtomicBool>,
    accept: Option<JoinHandle<()>>,
    flusher: Option<JoinHandle<()>>,
    hub: Arc<ViewHub>,
}

impl ViewServer {
    /// Serves `hub` on 127.0.0.1:`port` (0: any free port).
    pub fn start(hub: Arc<ViewHub>, port: u16) -> Result<ViewServer> {
        let listener = TcpListener::bind(("127.0.0.1", port))
            .with_context(|| format!("serving the view on 127.0.0.1:{port}"))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let (h, s) = (Arc::clone(&hub), Arc::clone(&stop));
        let accept = std::thread::Builder::new()
            .name("view-accept".into())
            .spawn(move || accept_loop(&listener, &h, &s))?;
        let flusher = hub.run_flusher();
        Ok(ViewServer {
            addr,
            stop,
            accept: Some(accept),
            flusher: Some(flusher),
            hub,
        })
    }

    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }
}

impl Drop for ViewServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        self.hub.close();
        for h in [self.accept.take(), self.flusher.take()]
            .into_iter()
            .flatten()
        {
            let _ = h.join();
        }
    }
}

fn accept_loop(listener: &TcpListener, hub: &Arc<ViewHub>, stop: &AtomicBool) {
    while !stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let hub = Arc::clone(hub);
                let _ = std::thread::Builder::new()
                    .name("view-page".into())
                    .spawn(move || {
                        if let Err(e) = serve(stream, &hub) {
                            tracing::debug!("view connection: {e:#}");
                        }
                    });
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                tracing::warn!("view: accept failed: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

/// The request line's method and target.
fn read_head(stream: &TcpStream) -> Result<(String, String)> {
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let mut parts = line.split_whitespace();
    let method = parts.next().unwrap_or_default().to_string();
    let target = parts.next().unwrap_or_default().to_string();
    let mut read = line.len();
    loop {
        let mut h = String::new();
        let n = reader.read_line(&mut h)?;
        read += n;
        if n == 0 || h == "\r\n" || h == "\n" || read > MAX_HEAD {
            break;
        }
    }
    Ok((method, target))
}

fn serve(mut stream: TcpStream, hub: &ViewHub) -> Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let (method, target) = read_head(&stream)?;
    let (path, query) = target.split_once('?').unwrap_or((&target, ""));
    match (method.as_str(), path) {
        ("GET", "/" | "/index.html") => {
            respond(&mut stream, "200 OK", "text/html; charset=utf-8", PAGE)
        }
        ("GET", "/events") => stream_events(stream, hub),
        ("GET", "/status") => {
            let s = serde_json::to_string(&hub.playback.state())?;
            respond(&mut stream, "200 OK", "application/json", &s)
        }
        ("POST", "/control") => match control(hub, query) {
            Ok(()) => respond(&mut stream, "204 No Content", "text/plain", ""),
            Err(e) => respond(&mut stream, "400 Bad Request", "text/plain", &e),
        },
        _ => respond(&mut stream, "404 Not Found", "text/plain", "not found"),
    }
}

fn respond(stream: &mut TcpStream, status: &str, kind: &str, body: &str) -> Result<()> {
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    stream.flush()?;
    Ok(())
}

/// `pause`, `play`, `speed=HZ` or `speed=max`.
fn control(hub: &ViewHub, query: &str) -> Result<(), String> {
    let (key, value) = query.split_once('=').unwrap_or((query, ""));
    match key {
        "pause" => hub.playback.set_paused(true),
        "play" => hub.playback.set_paused(false),
        "speed" if value == "max" => hub.playback.set_speed(None),
        "speed" => {
            let hz: f64 = value.parse().map_err(|_| {
                format!("speed must be a number of steps per second or max, got {value:?}")
            })?;
            if !(hz.is_finite() && hz > 0.0) {
                return Err(format!("speed must be positive, got {value}"));
            }
            hub.playback.set_speed(Some(hz));
        }
        _ => {
            return Err(format!(
                "unknown control {query:?} (pause, play, speed=HZ|max)"
            ));
        }
    }
    hub.send_status();
    Ok(())
}

fn stream_events(mut stream: TcpStream, hub: &ViewHub) -> Result<()> {
    write!(
        stream,
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: keep-alive\r\n\r\nretry: 500\n\n"
    )?;
    let rx = hub.connect();
    loop {
        match rx.recv_timeout(KEEPALIVE) {
            Ok(ev) => stream.write_all(ev.as_bytes())?,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => stream.write_all(b": idle\n\n")?,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return Ok(()),
        }
    }
}
