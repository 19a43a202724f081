//! The link shaper's relay on loopback: bytes arrive intact and in order through a shaped
//! link, the tee sees them, a cut closes the live connection and refuses new ones, and a
//! restore accepts again.

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::time::Duration;

use swarmrank_hardware::emulation::link_shaper::{
    Direction, LinkState, Relay, RelayConfig, ShapeParams,
};

/// An upstream that answers every connection with what it read, upper-cased, after EOF
/// (connections the relay closes early just end). Its thread ends with the test process.
fn upper_echo() -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    std::thread::spawn(move || {
        for mut s in l.incoming().flatten() {
            std::thread::spawn(move || {
                let mut got = Vec::new();
                if s.read_to_end(&mut got).is_ok() {
                    let _ = s.write_all(&got.to_ascii_uppercase());
                }
            });
        }
    });
    addr
}

fn exchange(addr: SocketAddr, payload: &[u8]) -> Vec<u8> {
    let mut c = TcpStream::connect(addr).unwrap();
    c.write_all(payload).unwrap();
    c.shutdown(Shutdown::Write).unwrap();
    let mut back = Vec::new();
    c.read_to_end(&mut back).unwrap();
    back
}

#[test]
fn shaped_bytes_arrive_intact_the_tee_sees_them_and_a_cut_heals() {
    let upstream = upper_echo();
    let shape = ShapeParams {
        delay: Duration::from_millis(5),
        jitter: Duration::from_millis(3),
        loss: 0.3,
        rto: Duration::from_millis(20),
    };
    let relay = Relay::start(RelayConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        upstream,
        forward: shape,
        back: shape,
        seed: 5,
        link: 0,
        tee_bytes: 1 << 20,
    })
    .unwrap();
    let payload: Vec<u8> = (0..200_000u32)
        .map(|i| b"abcdefgh"[(i % 8) as usize])
        .collect();
    let back = exchange(relay.addr(), &payload);
    assert_eq!(back, payload.to_ascii_uppercase());

    let cap = relay.capture();
    assert_eq!(cap.seen_forward, payload.len() as u64);
    assert_eq!(cap.seen_back, payload.len() as u64);
    let err = cap.check_unreadable(b"ABCDEFGH").unwrap_err();
    assert_eq!((err.direction, err.offset), (Direction::Back, 0));
    assert_eq!(cap.check_unreadable(b"no such bytes"), Ok(()));

    // A live connection, then a cut: it is closed, and a new one is refused.
    let mut live = TcpStream::connect(relay.addr()).unwrap();
    while relay.counts().live == 0 {
        std::thread::sleep(Duration::from_millis(5));
    }
    relay.cut();
    assert_eq!(relay.state(), LinkState::Cut);
    let mut buf = [0u8; 16];
    // Closed: EOF (or a reset), never data.
    assert!(matches!(live.read(&mut buf), Ok(0) | Err(_)));
    // The listener goes within one poll; until then a connect may still be accepted and
    // closed at once, so wait for the refusal itself.
    loop {
        match TcpStream::connect(relay.addr()) {
            Err(e) => {
                assert_eq!(e.kind(), std::io::ErrorKind::ConnectionRefused);
                break;
            }
            Ok(s) => drop(s),
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    relay.restore();
    let back = loop {
        if let Ok(mut c) = TcpStream::connect(relay.addr()) {
            c.write_all(b"healed").unwrap();
            c.shutdown(Shutdown::Write).unwrap();
            let mut v = Vec::new();
            c.read_to_end(&mut v).unwrap();
            break v;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(back, b"HEALED");
    let counts = relay.counts();
    assert_eq!(counts.closed_by_cut, 1);
    assert_eq!(counts.bytes_forward, payload.len() as u64 + 6);
    assert!(counts.retransmissions > 0, "{counts:?}");
    relay.stop();
}
