//! The link shaper's I/O edge: a TCP relay for one link. It listens on one address, connects
//! every accepted connection on to an upstream address, and pumps both directions through
//! their own [`Shaper`] (delay, jitter, retransmission waits) and the `Tee`
//! (`capture.rs`).
//!
//! A cut ([`Relay::cut`]) closes every live connection of the link (both sockets shut down,
//! so each side sees its peer go) and stops listening, so a reconnect is refused as by a host
//! whose port is closed; [`Relay::restore`] listens again. What a cut cannot emulate is a
//! silent black hole (packets vanishing without a reset): that needs the kernel
//! (`ip link set … down`), which the netns test's script offers.
//!
//! Every socket is made on the relay's own threads, which the thread calling
//! [`Relay::start`] spawns: a relay started by a thread inside a network namespace listens
//! and connects inside that namespace, also after a restore.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::capture::{Capture, Direction, Tee};
use super::shaper::{ShapeError, ShapeParams, Shaper};

/// How long a pump sleeps at most before looking at whether its connection was closed.
const POLL: Duration = Duration::from_millis(10);
const READ_CHUNK: usize = 16 * 1024;
const CONNECT_TIMEOUT: Duration = Duration::from_secs(2);

/// One link's relay.
#[derive(Debug, Clone, PartialEq)]
pub struct RelayConfig {
    /// Where the connecting side connects (port 0: any free port, see [`Relay::addr`]).
    pub listen: SocketAddr,
    /// Where every accepted connection is relayed to.
    pub upstream: SocketAddr,
    /// Shaping of the bytes from the connecting side to the upstream.
    pub forward: ShapeParams,
    /// Shaping of the bytes coming back.
    pub back: ShapeParams,
    /// Seed of the shapers' draws; `link` names this link's streams in it.
    pub seed: u64,
    pub link: u32,
    /// Bytes kept per direction by the tee (0: none, only counted).
    pub tee_bytes: usize,
}

/// Whether the link carries traffic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    Up,
    /// Connections closed, new ones refused.
    Cut,
    /// The relay is shutting down.
    Stopped,
}

/// What a relay has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RelayCounts {
    pub accepted: u64,
    /// Connections open now.
    pub live: u64,
    /// Accepted connections whose upstream could not be reached (closed at once).
    pub upstream_failures: u64,
    /// Connections a cut closed.
    pub closed_by_cut: u64,
    /// Chunks' emulated retransmissions (see [`super::shaper`]).
    pub retransmissions: u64,
    pub bytes_forward: u64,
    pub bytes_back: u64,
}

/// A relay that cannot start.
#[derive(Debug, thiserror::Error)]
pub enum RelayError {
    #[error("shaping: {0}")]
    Shape(#[from] ShapeError),
    #[error("listening on {addr}: {source}")]
    Bind { addr: SocketAddr, source: io::Error },
    #[error("starting the relay thread: {0}")]
    Spawn(io::Error),
}

/// One open connection: the two sockets (clones, for shutting it down from outside).
struct Conn {
    id: u64,
    down: TcpStream,
    up: TcpStream,
    closed: Arc<AtomicBool>,
}

impl Conn {
    fn close(&self) {
        self.closed.store(true, Ordering::SeqCst);
        let _ = self.down.shutdown(Shutdown::Both);
        let _ = self.up.shutdown(Shutdown::Both);
    }
}

struct Shared {
    config: RelayConfig,
    addr: SocketAddr,
    state: Mutex<LinkState>,
    live: Mutex<Vec<Conn>>,
    epoch: Instant,
    tee: Tee,
    accepted: AtomicU64,
    upstream_failures: AtomicU64,
    closed_by_cut: AtomicU64,
    retransmissions: AtomicU64,
    bytes_forward: AtomicU64,
    bytes_back: AtomicU64,
}

impl Shared {
    fn state(&self) -> LinkState {
        *self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn close_all(&self) -> u64 {
        let live = self.live.lock().unwrap_or_else(|p| p.into_inner());
        live.iter().for_each(Conn::close);
        live.len() as u64
    }
}

/// A running relay; stopped (every connection closed, every thread joined) on drop.
pub struct Relay {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Relay {
    /// Listens on `config.listen` and relays until stopped.
    pub fn start(config: RelayConfig) -> Result<Relay, RelayError> {
        config.forward.validate()?;
        config.back.validate()?;
        let listener = TcpListener::bind(config.listen).map_err(|source| RelayError::Bind {
            addr: config.listen,
            source,
        })?;
        let addr = listener.local_addr().map_err(|source| RelayError::Bind {
            addr: config.listen,
            source,
        })?;
        let shared = Arc::new(Shared {
            tee: Tee::new(config.tee_bytes),
            config,
            addr,
            state: Mutex::new(LinkState::Up),
            live: Mutex::new(Vec::new()),
            epoch: Instant::now(),
            accepted: AtomicU64::new(0),
            upstream_failures: AtomicU64::new(0),
            closed_by_cut: AtomicU64::new(0),
            retransmissions: AtomicU64::new(0),
            bytes_forward: AtomicU64::new(0),
            bytes_back: AtomicU64::new(0),
        });
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name(format!("relay-{}", addr.port()))
            .spawn(move || accept_loop(&s, Some(listener)))
            .map_err(RelayError::Spawn)?;
        Ok(Relay {
            shared,
            thread: Some(thread),
        })
    }

    /// The address it listens on (also while cut: where it will listen again).
    pub fn addr(&self) -> SocketAddr {
        self.shared.addr
    }

    pub fn state(&self) -> LinkState {
        self.shared.state()
    }

    /// Closes every connection and refuses new ones until [`Relay::restore`].
    pub fn cut(&self) {
        *self.shared.state.lock().unwrap_or_else(|p| p.into_inner()) = LinkState::Cut;
        let n = self.shared.close_all();
        self.shared.closed_by_cut.fetch_add(n, Ordering::SeqCst);
    }

    /// Listens again after a cut.
    pub fn restore(&self) {
        let mut st = self.shared.state.lock().unwrap_or_else(|p| p.into_inner());
        if *st == LinkState::Cut {
            *st = LinkState::Up;
        }
    }

    pub fn counts(&self) -> RelayCounts {
        let s = &self.shared;
        let get = |a: &AtomicU64| a.load(Ordering::SeqCst);
        RelayCounts {
            accepted: get(&s.accepted),
            live: s.live.lock().unwrap_or_else(|p| p.into_inner()).len() as u64,
            upstream_failures: get(&s.upstream_failures),
            closed_by_cut: get(&s.closed_by_cut),
            retransmissions: get(&s.retransmissions),
            bytes_forward: get(&s.bytes_forward),
            bytes_back: get(&s.bytes_back),
        }
    }

    /// What the tee kept so far.
    pub fn capture(&self) -> Capture {
        self.shared.tee.snapshot()
    }

    /// Closes everything and joins every thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        *self.shared.state.lock().unwrap_or_else(|p| p.into_inner()) = LinkState::Stopped;
        self.shared.close_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Accepts while up, holds no listener while cut, rebinds on restore; joins its connections'
/// threads before returning.
fn accept_loop(shared: &Arc<Shared>, mut listener: Option<TcpListener>) {
    let mut conns: Vec<JoinHandle<()>> = Vec::new();
    let mut next_id = 0u64;
    loop {
        match shared.state() {
            LinkState::Stopped => break,
            LinkState::Cut => listener = None,
            LinkState::Up if listener.is_none() => {
                listener = TcpListener::bind(shared.addr).ok();
            }
            LinkState::Up => {}
        }
        let Some(l) = &listener else {
            std::thread::sleep(POLL);
            continue;
        };
        if l.set_nonblocking(true).is_err() {
            listener = None;
            continue;
        }
        match l.accept() {
            Ok((down, _)) => {
                shared.accepted.fetch_add(1, Ordering::SeqCst);
                next_id += 1;
                if let Some(h) = open(shared, down, next_id) {
                    conns.push(h);
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::sleep(POLL),
            Err(_) => std::thread::sleep(POLL),
        }
        conns.retain(|h| !h.is_finished());
    }
    drop(listener);
    shared.close_all();
    for h in conns {
        let _ = h.join();
    }
}

/// Connects `down` on to the upstream and starts its pumps (None: the upstream is
/// unreachable or a thread could not start, and `down` is closed).
fn open(shared: &Arc<Shared>, down: TcpStream, id: u64) -> Option<JoinHandle<()>> {
    let up = match TcpStream::connect_timeout(&shared.config.upstream, CONNECT_TIMEOUT) {
        Ok(up) => up,
        Err(_) => {
            shared.upstream_failures.fetch_add(1, Ordering::SeqCst);
            let _ = down.shutdown(Shutdown::Both);
            return None;
        }
    };
    let conn = (|| {
        down.set_nonblocking(false)?;
        down.set_nodelay(true)?;
        up.set_nodelay(true)?;
        Ok::<_, io::Error>(Conn {
            id,
            down: down.try_clone()?,
            up: up.try_clone()?,
            closed: Arc::new(AtomicBool::new(false)),
        })
    })()
    .ok()?;
    let closed = conn.closed.clone();
    {
        let mut live = shared.live.lock().unwrap_or_else(|p| p.into_inner());
        // A cut or stop that came while connecting: refuse this one too.
        if shared.state() != LinkState::Up {
            conn.close();
            return None;
        }
        live.push(conn);
    }
    let s = shared.clone();
    std::thread::Builder::new()
        .name(format!("relay-conn-{id}"))
        .spawn(move || run_conn(&s, down, up, id, &closed))
        .ok()
}

/// Both directions of one connection; removes it from the live list when both ended.
fn run_conn(
    shared: &Arc<Shared>,
    down: TcpStream,
    up: TcpStream,
    id: u64,
    closed: &Arc<AtomicBool>,
) {
    let c = &shared.config;
    let seed = c.seed.wrapping_add(id);
    let dirs = [
        (Direction::Forward, c.forward, c.link.wrapping_mul(2)),
        (
            Direction::Back,
            c.back,
            c.link.wrapping_mul(2).wrapping_add(1),
        ),
    ];
    let mut handles = Vec::new();
    for (dir, params, stream) in dirs {
        let (src, dst) = match dir {
            Direction::Forward => (down.try_clone(), up.try_clone()),
            Direction::Back => (up.try_clone(), down.try_clone()),
        };
        let (Ok(src), Ok(dst), Ok(shaper)) = (src, dst, Shaper::new(params, seed, stream)) else {
            closed.store(true, Ordering::SeqCst);
            break;
        };
        let s = shared.clone();
        let cl = closed.clone();
        handles.push(std::thread::spawn(move || {
            pump(&s, dir, shaper, src, dst, &cl)
        }));
    }
    for h in handles {
        let _ = h.join();
    }
    let _ = down.shutdown(Shutdown::Both);
    let _ = up.shutdown(Shutdown::Both);
    let mut live = shared.live.lock().unwrap_or_else(|p| p.into_inner());
    live.retain(|conn| conn.id != id);
}

/// A chunk in flight, or the end of the stream.
enum Piece {
    Chunk(Duration, Vec<u8>),
    End,
}

/// One direction: a reader stamping chunks with their release, and (this thread) a writer
/// sending them on when due. End of stream is passed on as a half-close; an error closes
/// the whole connection.
fn pump(
    shared: &Arc<Shared>,
    dir: Direction,
    mut shaper: Shaper,
    mut src: TcpStream,
    mut dst: TcpStream,
    closed: &Arc<AtomicBool>,
) {
    let (tx, rx) = mpsc::channel::<Piece>();
    // Shutting the source down wakes the reader when the writer fails.
    let src_ctl = src.try_clone().ok();
    let s = shared.clone();
    let cl = closed.clone();
    let reader = std::thread::spawn(move || {
        let mut buf = vec![0u8; READ_CHUNK];
        loop {
            match src.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    s.tee.record(dir, &buf[..n]);
                    let counter = match dir {
                        Direction::Forward => &s.bytes_forward,
                        Direction::Back => &s.bytes_back,
                    };
                    counter.fetch_add(n as u64, Ordering::SeqCst);
                    let r = shaper.release(s.epoch.elapsed());
                    s.retransmissions
                        .fetch_add(u64::from(r.retransmissions), Ordering::SeqCst);
                    if tx.send(Piece::Chunk(r.at, buf[..n].to_vec())).is_err() {
                        break;
                    }
                }
            }
            if cl.load(Ordering::SeqCst) {
                break;
            }
        }
        let _ = tx.send(Piece::End);
    });
    while let Ok(piece) = rx.recv() {
        match piece {
            Piece::Chunk(at, bytes) => {
                if !wait_until(shared.epoch + at, closed) || dst.write_all(&bytes).is_err() {
                    closed.store(true, Ordering::SeqCst);
                    break;
                }
            }
            Piece::End => {
                let _ = dst.shutdown(Shutdown::Write);
                break;
            }
        }
    }
    if closed.load(Ordering::SeqCst) {
        let _ = dst.shutdown(Shutdown::Both);
        if let Some(s) = &src_ctl {
            let _ = s.shutdown(Shutdown::Both);
        }
    }
    let _ = reader.join();
}

/// Sleeps until `deadline` unless the connection closes first (false then).
fn wait_until(deadline: Instant, closed: &AtomicBool) -> bool {
    loop {
        if closed.load(Ordering::SeqCst) {
            return false;
        }
        let now = Instant::now();
        if now >= deadline {
            return true;
        }
        std::thread::sleep((deadline - now).min(POLL));
    }
}
