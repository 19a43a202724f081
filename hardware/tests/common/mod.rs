//! The XBee test vectors (docs/hardware.md), shared by the codec and decode-tool tests.
#![allow(dead_code)]

pub fn unhex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).unwrap())
        .collect()
}
/// (name, AP=1 bytes, expected frame type, expected RSSI in dBm)
pub fn vectors() -> Vec<(&'static str, Vec<u8>, u8, Option<i16>)> {
    [
        ("V1", "7E 00 05 08 01 42 44 08 68", 0x08, None),
        ("V2", "7E 00 06 08 01 42 44 04 B0 BC", 0x08, None),
        ("V3", "7E 00 08 08 4D 44 4C 00 00 FF FF 1C", 0x08, None),
        ("V4", "7E 00 04 08 01 4E 49 5F", 0x08, None),
        ("V5", "7E 00 04 08 41 4D 59 10", 0x08, None),
        ("V6", "7E 00 06 08 41 4D 59 00 00 10", 0x08, None),
        ("V7", "7E 00 04 08 01 44 42 70", 0x08, None),
        ("V8", "7E 00 05 88 01 42 44 00 F0", 0x88, None),
        ("V9", "7E 00 05 88 44 4D 59 01 8C", 0x88, None),
        ("V10", "7E 00 08 88 44 4D 59 01 00 00 00 8C", 0x88, None),
        ("V11", "7E 00 06 88 01 44 42 00 28 C8", 0x88, Some(-40)),
        ("V12", "7E 00 06 88 01 44 42 00 3E B2", 0x88, Some(-62)),
        ("V13", "7E 00 06 88 01 44 42 00 5E 92", 0x88, Some(-94)),
        ("V14", "7E 00 02 23 11 CB", 0x23, None),
        (
            "V15",
            "7E 00 0A 01 01 50 01 00 48 65 6C 6C 6F B8",
            0x01,
            None,
        ),
        (
            "V16",
            "7E 00 0B 81 12 34 5E 01 54 78 44 61 74 61 93",
            0x81,
            Some(-94),
        ),
        (
            "V17",
            "7E 00 0C 83 00 01 28 00 01 02 AA 00 AA 00 FF FD",
            0x83,
            Some(-40),
        ),
        ("V18", "7E 00 02 8A 00 75", 0x8A, None),
        ("V19", "7E 00 01 00 FF", 0x00, None),
    ]
    .into_iter()
    .map(|(n, h, t, r)| (n, unhex(h), t, r))
    .collect()
}

pub const N1: &str = "7E 00 01 00 F6";

/// The AP=2 form of an AP=1 frame: escape every byte after the delimiter.
pub fn to_ap2(ap1: &[u8]) -> Vec<u8> {
    let mut out = vec![ap1[0]];
    for &b in &ap1[1..] {
        if matches!(b, 0x7E | 0x7D | 0x11 | 0x13) {
            out.push(0x7D);
            out.push(b ^ 0x20);
        } else {
            out.push(b);
        }
    }
    out
}
