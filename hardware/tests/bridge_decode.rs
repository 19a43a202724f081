//! `swarmrank-bridge decode` on the committed captures in `tests/data/`, which are built from the
//! XBee vectors of docs/hardware.md: 7 bytes of transparent-mode text, V1..V19 with the negative vector N1 after
//! V7, and a frame cut short at the end. `capture_ap1.bin` is the AP=1 form, `capture_ap2.bin`
//! the AP=2 form (escaped). Regenerate with `SWARMRANK_REGEN_CAPTURES=1 cargo test -p
//! swarmrank-hardware --test bridge_decode`.

mod common;

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use common::{N1, to_ap2, unhex, vectors};
use serde_json::Value;

fn capture(ap2: bool) -> Vec<u8> {
    let w = |v: &[u8]| if ap2 { to_ap2(v) } else { v.to_vec() };
    let mut out = b"hello\r\n".to_vec();
    for (name, v, _, _) in vectors() {
        out.extend(w(&v));
        if name == "V7" {
            out.extend(unhex(N1));
        }
    }
    out.extend(w(&unhex("7E 00 06 88 01")));
    out
}

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

#[test]
fn committed_captures_are_current() {
    for (ap2, name) in [(false, "capture_ap1.bin"), (true, "capture_ap2.bin")] {
        let want = capture(ap2);
        if std::env::var_os("SWARMRANK_REGEN_CAPTURES").is_some() {
            std::fs::write(data(name), &want).unwrap();
        }
        let got = std::fs::read(data(name)).expect("committed capture");
        assert_eq!(got, want, "{name} differs from the generator");
    }
}

fn run(args: &[&str], stdin: Option<&[u8]>) -> (Vec<Value>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_swarmrank-bridge"))
        .args(args)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(bytes) = stdin {
        child.stdin.take().unwrap().write_all(bytes).unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (lines, String::from_utf8_lossy(&out.stderr).into_owned())
}

fn check(lines: &[Value], ap: u64) {
    let frames: Vec<&Value> = lines.iter().filter(|l| l.get("name").is_some()).collect();
    assert_eq!(frames.len(), 19);
    assert!(frames.iter().all(|f| f["checksum"] == "ok"));
    let rssi: Vec<i64> = frames
        .iter()
        .filter_map(|f| f.get("rssi_dbm").and_then(Value::as_i64))
        .collect();
    assert_eq!(rssi, vec![-40, -62, -94, -94, -40]);
    // V11, the DB reply
    let v11 = frames[10];
    assert_eq!(v11["type"], "0x88");
    assert_eq!(v11["fields"]["command"], "DB");
    assert_eq!(v11["fields"]["status"], "ok");
    assert_eq!(v11["fields"]["data"], "28");
    // V16 carries text
    assert_eq!(frames[15]["fields"]["data_text"], "TxData");
    assert_eq!(frames[15]["fields"]["src16"], "1234");
    // V14 and V15 are raw
    assert_eq!(frames[13]["name"], "raw");
    assert_eq!(frames[14]["name"], "raw");
    let dropped: Vec<&Value> = lines
        .iter()
        .filter(|l| l.get("dropped").is_some())
        .collect();
    assert_eq!(dropped[0]["dropped"], "garbage");
    assert_eq!(dropped[0]["len"], 7);
    assert!(
        dropped
            .iter()
            .any(|d| d["dropped"] == "bad_checksum" && d["checksum"] == "bad")
    );
    assert_eq!(dropped.last().unwrap()["dropped"], "truncated");
    let summary = &lines.last().unwrap()["summary"];
    assert_eq!(summary["ap"], ap);
    assert_eq!(summary["frames"], 19);
    assert_eq!(summary["drops"]["bad_checksum"], 1);
    assert_eq!(summary["drops"]["truncated"], 1);
    assert_eq!(summary["drops"]["garbage_bytes"], 7);
}

#[test]
fn decode_ap1_capture_from_a_file() {
    let path = data("capture_ap1.bin");
    let (lines, _) = run(&["decode", path.to_str().unwrap(), "--ap", "1"], None);
    check(&lines, 1);
}

#[test]
fn decode_ap2_capture_from_stdin_and_auto_mode() {
    let bytes = std::fs::read(data("capture_ap2.bin")).unwrap();
    let (lines, _) = run(&["decode", "-", "--ap", "2"], Some(&bytes));
    check(&lines, 2);
    let path = data("capture_ap2.bin");
    let (lines, err) = run(&["decode", path.to_str().unwrap(), "--ap", "auto"], None);
    assert!(err.contains("AP=2"), "{err}");
    check(&lines, 2);
}

#[test]
fn decode_of_transparent_text_explains_itself() {
    let (lines, err) = run(
        &["decode", "--summary-only"],
        Some(b"beacon 1\r\nbeacon 2\r\n"),
    );
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0]["summary"]["frames"], 0);
    assert!(err.contains("transparent mode"), "{err}");
}

#[test]
fn check_config_and_example_config() {
    let out = Command::new(env!("CARGO_BIN_EXE_swarmrank-bridge"))
        .arg("example-config")
        .output()
        .unwrap();
    assert!(out.status.success());
    let dir = std::env::temp_dir().join(format!("swarmrank-bridge-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.toml");
    std::fs::write(&good, &out.stdout).unwrap();
    let ok = Command::new(env!("CARGO_BIN_EXE_swarmrank-bridge"))
        .args(["check-config", good.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("14 nodes"));
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[serial]\nport = \"/dev/ttyUSB0\"\nbaud = 1234\n").unwrap();
    let e = Command::new(env!("CARGO_BIN_EXE_swarmrank-bridge"))
        .args(["check-config", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("serial.baud"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `decode -` streams: the frames of a capture come out while its standard input is still
/// open, and an endless stream of noise is decoded as it comes in bounded memory (it used to
/// read everything before decoding anything).
#[test]
fn decode_from_stdin_streams_in_bounded_memory() {
    use std::io::{BufRead, BufReader};
    use std::sync::mpsc;
    use std::time::Duration;
    let mut child = Command::new(env!("CARGO_BIN_EXE_swarmrank-bridge"))
        .args(["decode", "-", "--ap", "2"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel::<bool>();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let v: Value = serde_json::from_str(&line.unwrap()).unwrap();
            let _ = tx.send(v.get("name").is_some());
        }
    });
    let mut stdin = child.stdin.take().unwrap();
    // The capture without its cut-short last frame (which waits for more bytes).
    let mut whole = capture(true);
    whole.truncate(whole.len() - to_ap2(&unhex("7E 00 06 88 01")).len());
    stdin.write_all(&whole).unwrap();
    stdin.flush().unwrap();
    // A bound for a hang, not a speed: without streaming nothing would ever come.
    let mut frames = 0;
    while frames < 19 {
        let named = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("frames while stdin is open");
        frames += usize::from(named);
    }
    // 16 MiB of noise (a fixed LCG) while the output is drained.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut chunk = vec![0u8; 1 << 16];
    for _ in 0..256 {
        for b in chunk.iter_mut() {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            *b = (x >> 56) as u8;
        }
        stdin.write_all(&chunk).unwrap();
    }
    let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap();
    let rss_kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS");
    drop(stdin);
    assert!(child.wait().unwrap().success());
    reader.join().unwrap();
    assert!(
        rss_kb < 64 * 1024,
        "decode held {rss_kb} kB after 16 MiB of input"
    );
    assert!(rx.try_iter().count() > 0, "the noise gave no drop lines");
}
