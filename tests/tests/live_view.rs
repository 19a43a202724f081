//! The live view in a real browser: headless Chromium watches a paced `launch --view` with a
//! kill and a restart, sees the robots move, pauses the run, survives a reload, and ends on
//! the ranking that run.json reports.

mod multiprocess_support;
mod view_support;

use std::time::Duration;

use multiprocess_support::{Swarm, kill, prefix};
use view_support::{browser_or_skip, free_port};

const STEP: &str = "Number(document.getElementById('step').textContent) || 0";
const ROBOTS: &str =
    "[...document.querySelectorAll('#robots li')].map(l => [l.dataset.x, l.dataset.y])";
const RANKING: &str = "[...document.querySelectorAll('#ranking tr')]\
    .filter(r => !r.classList.contains('unknown')).map(r => Number(r.dataset.node))";
const TIMELINE: &str = "document.getElementById('timeline').textContent";
const UNITS: &str = "[document.body.dataset.unit, document.getElementById('th-estimate').textContent, \
    document.getElementById('th-true').textContent]";
const RAMP: &str = "document.getElementById('ramp-hi').textContent";

fn wait_for_server(port: u16) {
    let start = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the view never came up"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn step(b: &mut view_support::Browser) -> u64 {
    b.eval(STEP).as_u64().unwrap_or(0)
}

#[test]
fn a_browser_watches_a_paced_launch_pauses_reloads_and_ends_on_run_jsons_ranking() {
    let Some(mut b) = browser_or_skip("live_view") else {
        return;
    };
    let port = free_port();
    let port_s = port.to_string();
    let mut swarm = Swarm::launch(
        &prefix(),
        &[
            "--view",
            "--view-port",
            &port_s,
            "--view-speed",
            "40",
            "--view-hold",
            "120",
            "--steps",
            "400",
            "--no-stop-at-consensus",
            "--fault",
            "kill:2@30",
            "--fault",
            "restart:2@60",
        ],
    );
    wait_for_server(port);
    eprintln!("live_view: the view is up on port {port}");
    b.navigate(&format!("http://127.0.0.1:{port}/"));
    assert!(
        b.wait_for(&format!("({STEP}) > 5"), Duration::from_secs(60)),
        "no frames"
    );
    eprintln!("live_view: frames arrive");
    let (s0, before) = (step(&mut b), b.eval(ROBOTS));
    assert_eq!(
        before.as_array().map(Vec::len),
        Some(8),
        "eight robots drawn: {before}"
    );
    assert!(b.wait_for(&format!("({STEP}) > 70"), Duration::from_secs(60)));
    let after = b.eval(ROBOTS);
    assert_ne!(
        before,
        after,
        "robots did not move between step {s0} and {}",
        step(&mut b)
    );
    let timeline = b.eval(TIMELINE).to_string();
    assert!(
        timeline.contains("kill agent 2"),
        "fault timeline: {timeline}"
    );
    assert!(
        timeline.contains("restart agent 2"),
        "fault timeline: {timeline}"
    );
    let png = b.screenshot();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000);
    // Values carry the scene's unit (a simulated run: severity) where the page shows them.
    let units = b.eval(UNITS);
    assert_eq!(
        units,
        serde_json::json!(["severity", "estimate (severity)", "true (severity)"]),
        "units shown"
    );
    assert!(
        b.eval(RAMP).to_string().ends_with(" severity\""),
        "ramp label"
    );

    eprintln!("live_view: robots moved; pausing");
    // Pause holds the swarm (the world waits on the coordinator's flow control).
    b.eval("document.getElementById('pause').click()");
    assert!(b.wait_for(
        "document.body.dataset.state === 'paused'",
        Duration::from_secs(10)
    ));
    std::thread::sleep(Duration::from_millis(400));
    let held = step(&mut b);
    std::thread::sleep(Duration::from_millis(800));
    assert_eq!(step(&mut b), held, "the run moved while paused");

    eprintln!("live_view: paused at {held}; reloading");
    // A reload gets the whole state back: the frame, the fault timeline, still paused.
    b.reload();
    assert!(b.wait_for(&format!("({STEP}) === {held}"), Duration::from_secs(20)));
    assert!(b.eval(TIMELINE).to_string().contains("kill agent 2"));
    assert!(b.wait_for(
        "document.body.dataset.state === 'paused'",
        Duration::from_secs(10)
    ));

    eprintln!("live_view: reload restored the state; playing to the end");
    // Play at full speed to the end; the last frame's ranking is run.json's.
    b.eval(
        "fetch('/control?speed=max', {method: 'POST'}); document.getElementById('play').click()",
    );
    assert!(b.wait_for(
        "document.body.dataset.finished === '1'",
        Duration::from_secs(120)
    ));
    assert_eq!(step(&mut b), 400);
    let shown = b.eval(RANKING);
    // Planned faults are the experiment: the page says clean, as the exit code will.
    assert_eq!(b.eval("document.body.dataset.outcome"), "clean");
    let png = b.screenshot();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000);
    kill(swarm.pid(), multiprocess_support::SIGINT); // ends the hold
    let status = swarm.wait(Duration::from_secs(60));
    assert!(status.success(), "launch ended {status}");
    let run = swarm.run_json();
    let gbp = run["report"]["final_ranking"]
        .as_array()
        .and_then(|r| r.iter().find(|e| e["estimator"] == "gbp"))
        .expect("final_ranking.gbp in run.json")
        .clone();
    assert_eq!(shown, gbp["nodes"], "page ranking against run.json");
    assert!(!shown.as_array().is_some_and(Vec::is_empty));
    assert_eq!(run["launch"]["problems"], serde_json::json!([]));
}
