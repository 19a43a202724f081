//! The live server's front door (feature `live`): the port a Foxglove client connects to,
//! in front of the `foxglove` crate's server on a private loopback port.
//!
//! Why it exists: the crate's server negotiates only the SDK's names for Foxglove's
//! WebSocket protocol (`foxglove.sdk.v1`, `foxglove.sdk.v1.1`) and answers any other offer
//! with HTTP 400. The protocol's first name, `foxglove.websocket.v1`, is the same protocol
//! (the SDK's v1 is its rename), and it is the one the official npm client
//! (`@foxglove/ws-protocol`) and the clients built on it offer. So the front reads each
//! opening handshake; a client that offers `foxglove.websocket.v1` and none of the SDK's
//! names is passed on as offering `foxglove.sdk.v1`, and the server's answer is passed back
//! naming `foxglove.websocket.v1` (a WebSocket client refuses an answer naming a
//! subprotocol it did not offer). `Sec-WebSocket-Accept` depends on the key only, so the
//! handshake stays valid. Every other handshake passes unchanged, the 400 included; after
//! the handshake the bytes are copied both ways as they are.

use std::io::{self, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The protocol's first name, offered by `@foxglove/ws-protocol`'s clients.
pub const LEGACY_SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The name the `foxglove` crate's server negotiates for the same protocol.
pub const SDK_SUBPROTOCOL: &str = "foxglove.sdk.v1";
const SDK_SUBPROTOCOL_1_1: &str = "foxglove.sdk.v1.1";
const PROTOCOL_HEADER: &str = "sec-websocket-protocol";

/// An HTTP head (request or response) larger than this is not a Foxglove handshake.
const MAX_HEAD: usize = 16 * 1024;
/// A client that has not sent its whole handshake by then is dropped.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// The listening front; dropping it stops accepting (open connections end with the server).
pub struct Front {
    port: u16,
    stop: Arc<AtomicBool>,
    accept: Option<JoinHandle<()>>,
}

impl Front {
    /// Listens on 127.0.0.1:`port` (0: any free port) and passes every connection to the
    /// server on 127.0.0.1:`server_port`.
    pub fn start(port: u16, server_port: u16) -> io::Result<Front> {
        let listener = TcpListener::bind(("127.0.0.1", port))?;
        let port = listener.local_addr()?.port();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let accept = std::thread::Builder::new()
            .name("foxglove-front".into())
            .spawn(move || accept_loop(&listener, server_port, &flag))?;
        Ok(Front {
            port,
            stop,
            accept: Some(accept),
        })
    }

    pub fn port(&self) -> u16 {
        self.port
    }
}

impl Drop for Front {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wakes the blocking accept, which then sees the flag.
        let _ = TcpStream::connect(("127.0.0.1", self.port));
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }
}

fn accept_loop(listener: &TcpListener, server_port: u16, stop: &AtomicBool) {
    for conn in listener.incoming() {
        if stop.load(Ordering::SeqCst) {
            return;
        }
        let Ok(client) = conn else { continue };
        // Out of threads, this client is dropped (its stream closed); the next may fit. A
        // connection that fails ends alone; the others and the server go on.
        let _ = std::thread::Builder::new()
            .name("foxglove-conn".into())
            .spawn(move || serve(client, server_port));
    }
}

/// One connection: the handshake, rewritten where needed, then bytes both ways.
fn serve(mut client: TcpStream, server_port: u16) -> io::Result<()> {
    client.set_read_timeout(Some(HANDSHAKE_TIMEOUT))?;
    let (head, rest) = read_head(&mut client)?;
    let (head, renamed) = rewrite_request(&head);
    let mut server = TcpStream::connect(("127.0.0.1", server_port))?;
    server.set_read_timeout(Some(HANDSHAKE_TIMEOUT))?;
    server.write_all(head.as_bytes())?;
    server.write_all(&rest)?;
    let (answer, rest) = read_head(&mut server)?;
    let answer = if renamed {
        rewrite_response(&answer)
    } else {
        answer
    };
    client.write_all(answer.as_bytes())?;
    client.write_all(&rest)?;
    client.set_read_timeout(None)?;
    server.set_read_timeout(None)?;
    let (mut from_client, mut to_server) = (client.try_clone()?, server.try_clone()?);
    let upstream = std::thread::Builder::new()
        .name("foxglove-conn-up".into())
        .spawn(move || {
            let _ = io::copy(&mut from_client, &mut to_server);
            let _ = to_server.shutdown(Shutdown::Write);
        })?;
    let _ = io::copy(&mut server, &mut client);
    let _ = client.shutdown(Shutdown::Both);
    let _ = upstream.join();
    Ok(())
}

/// Reads up to the end of an HTTP head; the head (as text) and any bytes read past it.
fn read_head(stream: &mut TcpStream) -> io::Result<(String, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            let head = String::from_utf8(buf)
                .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "a non-UTF-8 head"))?;
            return Ok((head, rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "an HTTP head over 16 KiB",
            ));
        }
        let n = stream.read(&mut chunk)?;
        if n == 0 {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// The header's value, if `line` is a `Sec-WebSocket-Protocol` header.
fn protocol_value(line: &str) -> Option<&str> {
    let (name, value) = line.split_once(':')?;
    name.trim()
        .eq_ignore_ascii_case(PROTOCOL_HEADER)
        .then(|| value.trim())
}

/// The request head as the server is to see it, and whether `foxglove.websocket.v1` was
/// renamed (module docs).
pub fn rewrite_request(head: &str) -> (String, bool) {
    let offered: Vec<&str> = head
        .split("\r\n")
        .filter_map(protocol_value)
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .collect();
    let sdk = offered
        .iter()
        .any(|p| *p == SDK_SUBPROTOCOL || *p == SDK_SUBPROTOCOL_1_1);
    if sdk || !offered.contains(&LEGACY_SUBPROTOCOL) {
        return (head.to_string(), false);
    }
    let lines: Vec<String> = head
        .split("\r\n")
        .map(|line| match protocol_value(line) {
            Some(value) => {
                let tokens: Vec<&str> = value
                    .split(',')
                    .map(str::trim)
                    .map(|t| {
                        if t == LEGACY_SUBPROTOCOL {
                            SDK_SUBPROTOCOL
                        } else {
                            t
                        }
                    })
                    .collect();
                format!("Sec-WebSocket-Protocol: {}", tokens.join(", "))
            }
            None => line.to_string(),
        })
        .collect();
    (lines.join("\r\n"), true)
}

/// The server's answer as a client that offered `foxglove.websocket.v1` is to see it: the
/// subprotocol it chose named by the name the client offered. Any other answer unchanged.
pub fn rewrite_response(head: &str) -> String {
    let switching = head
        .split("\r\n")
        .next()
        .is_some_and(|status| status.split_whitespace().nth(1) == Some("101"));
    if !switching {
        return head.to_string();
    }
    head.split("\r\n")
        .map(|line| match protocol_value(line) {
            Some(SDK_SUBPROTOCOL) => format!("Sec-WebSocket-Protocol: {LEGACY_SUBPROTOCOL}"),
            _ => line.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\r\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(protocols: &[&str]) -> String {
        let mut h = String::from(
            "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n",
        );
        for p in protocols {
            h.push_str(&format!("sec-websocket-protocol: {p}\r\n"));
        }
        h.push_str("\r\n");
        h
    }

    #[test]
    fn the_legacy_name_alone_is_offered_as_the_sdk_name() {
        let (head, renamed) = rewrite_request(&request(&["foxglove.websocket.v1"]));
        assert!(renamed);
        assert_eq!(
            head,
            request(&[]).replace(
                "\r\n\r\n",
                "\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
            )
        );
        let (head, renamed) = rewrite_request(&request(&["other, foxglove.websocket.v1"]));
        assert!(renamed);
        assert!(head.contains("Sec-WebSocket-Protocol: other, foxglove.sdk.v1\r\n"));
    }

    #[test]
    fn sdk_offers_and_unknown_offers_pass_unchanged() {
        for offer in [
            vec!["foxglove.sdk.v1"],
            vec!["foxglove.sdk.v1.1, foxglove.websocket.v1"],
            vec!["foxglove.websocket.v1", "foxglove.sdk.v1"],
            vec!["foxglove.websocket.v11"],
            vec![],
        ] {
            let req = request(&offer);
            assert_eq!(rewrite_request(&req), (req.clone(), false), "{offer:?}");
        }
    }

    #[test]
    fn only_a_switching_answer_naming_the_sdk_protocol_is_renamed() {
        let ok = "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\n\
                  sec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
        assert_eq!(
            rewrite_response(ok),
            ok.replace(
                "sec-websocket-protocol: foxglove.sdk.v1",
                "Sec-WebSocket-Protocol: foxglove.websocket.v1"
            )
        );
        let refused = "HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n";
        assert_eq!(rewrite_response(refused), refused);
        let newer = ok.replace("foxglove.sdk.v1", "foxglove.sdk.v1.1");
        assert_eq!(rewrite_response(&newer), newer);
    }
}
