//! A headless Chromium driven over the DevTools protocol (a WebSocket, with tungstenite), for
//! the live-view tests: open a page, evaluate JavaScript, reload, take screenshots.
//!
//! Chromium is Debian's (`scripts/install-test-deps.sh` installs it). Where it is missing the
//! test says so and is skipped — except under CI (`CI` set), where a missing browser fails:
//! CI must run the browser test. Every Chromium started here gets its own profile folder and
//! is killed (with its process group) on drop.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

pub fn chromium() -> Option<PathBuf> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
}

/// The browser, or `None` (with a clear message) where it is missing outside CI.
pub fn browser_or_skip(test: &str) -> Option<Browser> {
    match chromium() {
        Some(bin) => Some(Browser::launch(&bin)),
        None if std::env::var_os("CI").is_some() => {
            panic!("{test}: chromium is missing under CI; scripts/install-test-deps.sh installs it")
        }
        None => {
            eprintln!(
                "SKIPPED {test}: chromium is not installed (scripts/install-test-deps.sh \
                 installs it; CI runs this test)"
            );
            None
        }
    }
}

pub struct Browser {
    child: Child,
    _profile: tempfile::TempDir,
    ws: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
}

/// One GET; the body by its Content-Length (DevTools keeps connections open).
fn http_get(port: u16, path: &str) -> std::io::Result<String> {
    let mut s = TcpStream::connect(("127.0.0.1", port))?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )?;
    let mut got = Vec::new();
    let mut buf = [0u8; 8192];
    loop {
        let n = s.read(&mut buf)?;
        got.extend_from_slice(&buf[..n]);
        let text = String::from_utf8_lossy(&got).to_string();
        if let Some((head, body)) = text.split_once("\r\n\r\n") {
            let len = head
                .lines()
                .find_map(|l| {
                    l.to_ascii_lowercase()
                        .strip_prefix("content-length:")
                        .map(|v| v.trim().to_string())
                })
                .and_then(|v| v.parse::<usize>().ok());
            if n == 0 || len.is_some_and(|l| body.len() >= l) {
                return Ok(body.to_string());
            }
        } else if n == 0 {
            return Ok(String::new());
        }
    }
}

fn devtools_port(profile: &Path) -> u16 {
    let file = profile.join("DevToolsActivePort");
    let start = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(&file)
            && let Some(port) = text.lines().next().and_then(|l| l.trim().parse().ok())
        {
            return port;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "chromium did not open DevTools"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

impl Browser {
    pub fn launch(bin: &Path) -> Browser {
        let profile = tempfile::tempdir().expect("profile dir");
        let child = Command::new(bin)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-port=0",
                "--window-size=1400,1000",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("starting chromium");
        let port = devtools_port(profile.path());
        let ws_url = page_socket(port);
        let (ws, _) = tungstenite::connect(ws_url.as_str()).expect("DevTools WebSocket");
        // No DevTools answer may hang a test: a read waits this long at most.
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            s.set_read_timeout(Some(Duration::from_secs(60)))
                .expect("DevTools read timeout");
        }
        Browser {
            child,
            _profile: profile,
            ws,
            next_id: 1,
        }
    }

    /// A DevTools command's result (events in between are skipped).
    pub fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let msg = json!({ "id": id, "method": method, "params": params }).to_string();
        self.ws.send(Message::text(msg)).expect("DevTools send");
        loop {
            let m = self.ws.read().expect("DevTools read");
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(t.as_str()).expect("DevTools JSON");
            if v["id"].as_u64() == Some(id) {
                assert!(v.get("error").is_none(), "{method} failed: {}", v["error"]);
                return v["result"].clone();
            }
        }
    }

    pub fn navigate(&mut self, url: &str) {
        self.call("Page.enable", json!({}));
        self.call("Page.navigate", json!({ "url": url }));
    }

    pub fn reload(&mut self) {
        self.call("Page.reload", json!({ "ignoreCache": true }));
    }

    /// The value of a JavaScript expression (JSON-serialisable), or what it threw.
    fn try_eval(&mut self, expr: &str) -> Result<Value, Value> {
        let r = self.call(
            "Runtime.evaluate",
            json!({ "expression": expr, "returnByValue": true }),
        );
        match r.get("exceptionDetails") {
            Some(e) => Err(e.clone()),
            None => Ok(r["result"]["value"].clone()),
        }
    }

    /// The value of a JavaScript expression; it must not throw.
    pub fn eval(&mut self, expr: &str) -> Value {
        self.try_eval(expr)
            .unwrap_or_else(|e| panic!("{expr} threw: {e}"))
    }

    /// Polls `expr` until it is `true` or `limit` passes; whether it became true. Throwing
    /// counts as not yet (the page may still be loading).
    pub fn wait_for(&mut self, expr: &str, limit: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < limit {
            if self.try_eval(expr) == Ok(Value::Bool(true)) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        false
    }

    /// The page's viewport: `width` × `height` CSS pixels at scale 1 (what a 1400 × 900
    /// browser window shows).
    pub fn viewport(&mut self, width: u32, height: u32) {
        self.call(
            "Emulation.setDeviceMetricsOverride",
            json!({ "width": width, "height": height, "deviceScaleFactor": 1, "mobile": false }),
        );
    }

    /// Moves the mouse to (`x`, `y`) in CSS pixels of the viewport: the page gets real
    /// `mousemove` events (hover).
    pub fn mouse_move(&mut self, x: f64, y: f64) {
        self.call(
            "Input.dispatchMouseEvent",
            json!({ "type": "mouseMoved", "x": x, "y": y }),
        );
    }

    /// A PNG of the page.
    pub fn screenshot(&mut self) -> Vec<u8> {
        use base64::Engine;
        let r = self.call("Page.captureScreenshot", json!({ "format": "png" }));
        let data = r["data"].as_str().expect("screenshot data");
        base64::engine::general_purpose::STANDARD
            .decode(data)
            .expect("screenshot base64")
    }
}

/// The WebSocket of the browser's first page.
fn page_socket(port: u16) -> String {
    let start = Instant::now();
    loop {
        if let Ok(body) = http_get(port, "/json/list")
            && let Ok(list) = serde_json::from_str::<Vec<Value>>(&body)
            && let Some(url) = list
                .iter()
                .find(|t| t["type"] == "page")
                .and_then(|t| t["webSocketDebuggerUrl"].as_str())
        {
            return url.to_string();
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no page target in chromium"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.ws.close(None);
        // The whole group: chromium's renderer and GPU helpers too.
        // SAFETY: kill(2) on our own child's process group; no memory is involved.
        unsafe {
            libc::kill(-(self.child.id() as i32), libc::SIGKILL);
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A free port on 127.0.0.1 (bound and released; the view binds it right after).
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    l.local_addr().expect("local addr").port()
}
