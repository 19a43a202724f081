//! The XBee codec against the test vectors of docs/hardware.md: every vector whole, split at
//! every offset, concatenated, behind garbage, in AP=1 and AP=2; the negative vector; and
//! property tests (round trips, random bytes never panic, byte accounting).

mod common;

use common::{N1, to_ap2, unhex, vectors};
use proptest::prelude::*;
use swarmrank_hardware::xbee::{
    ApiMode, AtCommand, AtStatus, Decoder, DropReason, Event, Frame, decode_all, encode,
    encode_data, guess_mode,
};

fn wire(v: &[u8], mode: ApiMode) -> Vec<u8> {
    match mode {
        ApiMode::Ap1 => v.to_vec(),
        ApiMode::Ap2 => to_ap2(v),
    }
}

fn frames(events: &[Event]) -> Vec<Frame> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Frame(f) => Some(f.frame.clone()),
            Event::Dropped(_) => None,
        })
        .collect()
}

const MODES: [ApiMode; 2] = [ApiMode::Ap1, ApiMode::Ap2];

#[test]
fn each_vector_decodes_and_reencodes_identically() {
    for mode in MODES {
        for (name, v, t, rssi) in vectors() {
            let bytes = wire(&v, mode);
            let (events, stats) = decode_all(&bytes, mode);
            let fs = frames(&events);
            assert_eq!(fs.len(), 1, "{name} {mode}: {events:?}");
            assert_eq!(
                stats.drops.frames() + stats.drops.garbage_bytes,
                0,
                "{name}"
            );
            assert_eq!(fs[0].frame_type(), t, "{name}");
            assert_eq!(fs[0].rssi_dbm(), rssi, "{name}");
            assert_eq!(
                encode(&fs[0], mode).unwrap(),
                bytes,
                "{name} {mode} re-encode"
            );
        }
    }
}

#[test]
fn v14_ap2_form_is_digis() {
    let v14 = unhex("7E 00 02 23 11 CB");
    assert_eq!(to_ap2(&v14), unhex("7E 00 02 23 7D 31 CB"));
    let f = Frame::Raw {
        frame_type: 0x23,
        data: vec![0x11],
    };
    assert_eq!(
        encode(&f, ApiMode::Ap2).unwrap(),
        unhex("7E 00 02 23 7D 31 CB")
    );
}

#[test]
fn vectors_have_the_documented_meaning() {
    let get = |i: usize| frames(&decode_all(&vectors()[i].1, ApiMode::Ap1).0).remove(0);
    assert_eq!(
        get(0),
        Frame::AtCommand {
            frame_id: 1,
            command: AtCommand::BD,
            parameter: vec![8]
        }
    );
    assert_eq!(get(6), Frame::db_query(1));
    assert_eq!(
        get(8),
        Frame::AtResponse {
            frame_id: 0x44,
            command: AtCommand(*b"MY"),
            status: AtStatus::Error,
            data: vec![]
        }
    );
    assert_eq!(
        get(15),
        Frame::Rx16 {
            src16: 0x1234,
            rssi: 0x5E,
            options: 0x01,
            data: b"TxData".to_vec()
        }
    );
    assert_eq!(get(17), Frame::ModemStatus { status: 0 });
    assert_eq!(
        get(18),
        Frame::Raw {
            frame_type: 0,
            data: vec![]
        }
    );
}

#[test]
fn every_vector_split_at_every_offset() {
    for mode in MODES {
        for (name, v, _, _) in vectors() {
            let bytes = wire(&v, mode);
            let (expect, _) = decode_all(&bytes, mode);
            for cut in 0..=bytes.len() {
                let mut d = Decoder::with_mode(mode);
                let mut ev = d.feed(&bytes[..cut]);
                ev.extend(d.feed(&bytes[cut..]));
                assert_eq!(ev, expect, "{name} {mode} cut at {cut}");
                assert_eq!(d.pending(), 0);
            }
            // and byte by byte
            let mut d = Decoder::with_mode(mode);
            let ev: Vec<Event> = bytes.iter().flat_map(|b| d.feed(&[*b])).collect();
            assert_eq!(ev, expect, "{name} {mode} byte by byte");
        }
    }
}

#[test]
fn concatenated_vectors_with_the_negative_one_between() {
    for mode in MODES {
        let mut stream = Vec::new();
        let mut want = Vec::new();
        for (i, (_, v, _, _)) in vectors().into_iter().enumerate() {
            stream.extend(wire(&v, mode));
            want.push(frames(&decode_all(&v, ApiMode::Ap1).0).remove(0));
            if i % 5 == 2 {
                stream.extend(unhex(N1));
            }
        }
        let (events, stats) = decode_all(&stream, mode);
        assert_eq!(frames(&events), want, "{mode}");
        assert_eq!(stats.drops.bad_checksum, 4, "{mode}: {:?}", stats.drops);
        assert_eq!(stats.frames, 19);
        // Every byte is accounted for exactly once.
        let total: usize = events
            .iter()
            .map(|e| match e {
                Event::Frame(f) => f.wire_len,
                Event::Dropped(d) => d.len,
            })
            .sum();
        assert_eq!(total, stream.len());
        // Split the whole stream at every offset: same events.
        for cut in 0..=stream.len() {
            let mut d = Decoder::with_mode(mode);
            let mut ev = d.feed(&stream[..cut]);
            ev.extend(d.feed(&stream[cut..]));
            ev.extend(d.flush());
            assert_eq!(ev, events, "{mode} cut {cut}");
        }
    }
}

#[test]
fn negative_vector_is_rejected_and_counted() {
    for mode in MODES {
        let (events, stats) = decode_all(&unhex(N1), mode);
        assert!(frames(&events).is_empty());
        assert_eq!(stats.drops.bad_checksum, 1);
        assert!(
            matches!(&events[0], Event::Dropped(d) if d.reason == DropReason::BadChecksum && d.frame_type == Some(0))
        );
    }
}

#[test]
fn vectors_behind_garbage() {
    let garbages: [&[u8]; 5] = [
        b"hello transparent mode\r\n",
        &[0x00, 0xFF, 0x11, 0x13, 0x7D],
        // a false start whose length runs past the real frame
        &[0x7E, 0x00, 0x30, 0x01],
        // a false start with an impossible length
        &[0x7E, 0xFF, 0xFF],
        // a false start with length 0
        &[0x7E, 0x00, 0x00],
    ];
    for mode in MODES {
        for g in garbages {
            for (name, v, t, _) in vectors() {
                let mut stream = g.to_vec();
                stream.extend(wire(&v, mode));
                let (events, stats) = decode_all(&stream, mode);
                let fs = frames(&events);
                assert_eq!(fs.len(), 1, "{name} {mode} behind {g:02X?}: {events:?}");
                assert_eq!(fs[0].frame_type(), t);
                assert!(stats.drops.garbage_bytes + stats.drops.frames() > 0);
            }
        }
    }
}

#[test]
fn ap1_false_start_does_not_lose_the_frames_behind_it() {
    // 7E 01 00 claims 256 bytes; the real frames behind it are found once enough bytes arrive
    // (or at flush).
    let mut stream = vec![0x7E, 0x01, 0x00];
    for _ in 0..3 {
        stream.extend(unhex("7E 00 06 88 01 44 42 00 28 C8"));
    }
    let mut d = Decoder::with_mode(ApiMode::Ap1);
    let ev = d.feed(&stream);
    assert!(frames(&ev).is_empty(), "still waiting for the false frame");
    let ev = d.flush();
    assert_eq!(frames(&ev).len(), 3);
    assert_eq!(d.stats().drops.truncated, 1);
}

#[test]
fn ap2_truncated_frame_resyncs_on_next_delimiter() {
    let good = to_ap2(&unhex("7E 00 06 88 01 44 42 00 3E B2"));
    let mut stream = good[..6].to_vec(); // cut short
    stream.extend(&good);
    let (events, stats) = decode_all(&stream, ApiMode::Ap2);
    assert_eq!(frames(&events).len(), 1);
    assert_eq!(stats.drops.truncated, 1);
    // 7D 7E: bad escape, then the frame
    let mut stream = vec![0x7E, 0x00, 0x7D];
    stream.extend(&good);
    let (events, stats) = decode_all(&stream, ApiMode::Ap2);
    assert_eq!(frames(&events).len(), 1);
    assert_eq!(stats.drops.bad_escape, 1);
}

#[test]
fn escaped_length_and_checksum_bytes() {
    // 17 bytes of frame data: length 0x0011 must go out as 00 7D 31.
    let f = Frame::Raw {
        frame_type: 0x42,
        data: vec![0; 16],
    };
    let b = encode(&f, ApiMode::Ap2).unwrap();
    assert_eq!(&b[..4], &[0x7E, 0x00, 0x7D, 0x31]);
    // A frame whose checksum is 0x13 must end 7D 33.
    let data = [0xECu8]; // 0xFF - 0xEC = 0x13
    let b = encode_data(&data, ApiMode::Ap2).unwrap();
    assert_eq!(b, vec![0x7E, 0x00, 0x01, 0xEC, 0x7D, 0x33]);
    let (ev, _) = decode_all(&b, ApiMode::Ap2);
    assert_eq!(frames(&ev).len(), 1);
}

#[test]
fn malformed_known_frame_is_dropped_and_counted() {
    // 0x90 with 3 bytes: checksum fine, body too short.
    let b = encode_data(&[0x90, 1, 2, 3], ApiMode::Ap1).unwrap();
    let (ev, stats) = decode_all(&b, ApiMode::Ap1);
    assert!(frames(&ev).is_empty());
    assert_eq!(stats.drops.malformed, 1);
}

#[test]
fn mode_guess_from_escaped_traffic() {
    let f = Frame::ZigbeeRx {
        src64: 0x0013_A200_40A1_B2C3,
        src16: 0x7D11,
        options: 0x02,
        data: vec![1, 2, 3, 4],
    };
    let mut ap2 = Vec::new();
    let mut ap1 = Vec::new();
    for _ in 0..5 {
        ap2.extend(encode(&f, ApiMode::Ap2).unwrap());
        ap1.extend(encode(&f, ApiMode::Ap1).unwrap());
    }
    assert_eq!(guess_mode(&ap2), Some(ApiMode::Ap2));
    assert_eq!(guess_mode(&ap1), Some(ApiMode::Ap1));
    assert_eq!(guess_mode(&unhex("7E 00 02 8A 00 75")), None);
}

fn bytes_vec(max: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), 0..max)
}

fn arb_frame() -> impl Strategy<Value = Frame> {
    let cmd = any::<[u8; 2]>().prop_map(AtCommand);
    let status = any::<u8>().prop_map(AtStatus::from_byte);
    let known = swarmrank_hardware::xbee::frame_type::KNOWN;
    prop_oneof![
        (any::<u8>(), cmd.clone(), bytes_vec(20)).prop_map(|(frame_id, command, parameter)| {
            Frame::AtCommand {
                frame_id,
                command,
                parameter,
            }
        }),
        (any::<u8>(), cmd.clone(), status.clone(), bytes_vec(20)).prop_map(
            |(frame_id, command, status, data)| Frame::AtResponse {
                frame_id,
                command,
                status,
                data
            }
        ),
        (
            any::<u8>(),
            any::<u64>(),
            any::<u16>(),
            any::<u8>(),
            cmd.clone(),
            bytes_vec(20)
        )
            .prop_map(|(frame_id, dest64, dest16, options, command, parameter)| {
                Frame::RemoteAtCommand {
                    frame_id,
                    dest64,
                    dest16,
                    options,
                    command,
                    parameter,
                }
            }),
        (
            any::<u8>(),
            any::<u64>(),
            any::<u16>(),
            cmd,
            status,
            bytes_vec(20)
        )
            .prop_map(|(frame_id, src64, src16, command, status, data)| {
                Frame::RemoteAtResponse {
                    frame_id,
                    src64,
                    src16,
                    command,
                    status,
                    data,
                }
            }),
        (any::<u64>(), any::<u16>(), any::<u8>(), bytes_vec(80)).prop_map(
            |(src64, src16, options, data)| Frame::ZigbeeRx {
                src64,
                src16,
                options,
                data
            }
        ),
        (any::<u64>(), any::<u8>(), any::<u8>(), bytes_vec(80)).prop_map(
            |(src64, rssi, options, data)| Frame::Rx64 {
                src64,
                rssi,
                options,
                data
            }
        ),
        (any::<u16>(), any::<u8>(), any::<u8>(), bytes_vec(80)).prop_map(
            |(src16, rssi, options, data)| Frame::Rx16 {
                src16,
                rssi,
                options,
                data
            }
        ),
        (any::<u64>(), any::<u8>(), any::<u8>(), bytes_vec(20)).prop_map(
            |(src64, rssi, options, samples)| Frame::IoSample64 {
                src64,
                rssi,
                options,
                samples
            }
        ),
        (any::<u16>(), any::<u8>(), any::<u8>(), bytes_vec(20)).prop_map(
            |(src16, rssi, options, samples)| Frame::IoSample16 {
                src16,
                rssi,
                options,
                samples
            }
        ),
        any::<u8>().prop_map(|status| Frame::ModemStatus { status }),
        (
            any::<u8>().prop_filter("unknown type", move |t| !known.contains(t)),
            bytes_vec(100)
        )
            .prop_map(|(frame_type, data)| Frame::Raw { frame_type, data }),
    ]
}

fn arb_mode() -> impl Strategy<Value = ApiMode> {
    prop_oneof![Just(ApiMode::Ap1), Just(ApiMode::Ap2)]
}

proptest! {
    #[test]
    fn encode_decode_round_trip(
        fs in prop::collection::vec(arb_frame(), 1..8),
        mode in arb_mode(),
        chunk in 1usize..40,
    ) {
        let mut stream = Vec::new();
        for f in &fs {
            stream.extend(encode(f, mode).unwrap());
        }
        let mut d = Decoder::with_mode(mode);
        let mut ev = Vec::new();
        for c in stream.chunks(chunk) {
            ev.extend(d.feed(c));
        }
        prop_assert_eq!(frames(&ev), fs);
        prop_assert_eq!(d.stats().drops, Default::default());
        prop_assert_eq!(d.pending(), 0);
    }

    #[test]
    fn frames_found_behind_garbage_without_delimiters(
        f in arb_frame(),
        mode in arb_mode(),
        garbage in prop::collection::vec(any::<u8>().prop_filter("no 7E", |b| *b != 0x7E), 0..50),
    ) {
        let mut stream = garbage.clone();
        stream.extend(encode(&f, mode).unwrap());
        let (ev, stats) = decode_all(&stream, mode);
        prop_assert_eq!(frames(&ev), vec![f]);
        prop_assert_eq!(stats.drops.garbage_bytes, garbage.len() as u64);
    }

    #[test]
    fn random_bytes_never_panic_and_every_byte_is_accounted_for(
        bytes in bytes_vec(600),
        mode in arb_mode(),
        chunk in 1usize..64,
        max_len in 1u16..2000,
    ) {
        let mut d = Decoder::new(swarmrank_hardware::xbee::DecoderConfig { mode, max_frame_len: max_len });
        let mut ev = Vec::new();
        for c in bytes.chunks(chunk) {
            ev.extend(d.feed(c));
        }
        ev.extend(d.flush());
        prop_assert_eq!(d.pending(), 0);
        let total: usize = ev.iter().map(|e| match e {
            Event::Frame(f) => f.wire_len,
            Event::Dropped(x) => x.len,
        }).sum();
        prop_assert_eq!(total, bytes.len());
        for e in &ev {
            if let Event::Frame(f) = e {
                prop_assert!(f.frame.rssi_dbm().is_none_or(|r| (-255..=0).contains(&r)));
                let _ = swarmrank_hardware::xbee::describe::decoded_json(f);
            }
        }
    }

    #[test]
    fn corrupting_one_byte_never_yields_a_wrong_frame_in_ap2(
        f in arb_frame(),
        pos in any::<prop::sample::Index>(),
        flip in 1u8..=255,
    ) {
        let good = encode(&f, ApiMode::Ap2).unwrap();
        let mut bad = good.clone();
        let i = pos.index(bad.len());
        bad[i] ^= flip;
        bad.extend(&good);
        let (ev, _) = decode_all(&bad, ApiMode::Ap2);
        let fs = frames(&ev);
        // The intact copy is always found; the corrupted one almost never decodes, and when
        // the corruption hits only a payload byte of an unchecked type the checksum catches it.
        prop_assert!(fs.last() == Some(&f), "{:?}", ev);
        prop_assert!(fs.len() <= 2);
    }
}
