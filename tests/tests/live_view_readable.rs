//! The live view reads well, in a real browser at 1400 × 900: node ids on the map, a hover
//! card with the run's own values (the recording's last frame, run.json, visits.csv), charts
//! with a labelled step axis inside the viewport, the colours of `map.png`'s colour map, and a
//! final state that says clean or degraded by the exit code's rule, with the problems.
//!
//! With `SWARMRANK_SCREENSHOT_DIR` set, the clean run's page (a node hovered) is saved there
//! as `live-view.png` (`scripts/live-view-screenshot.sh` regenerates docs/live-view.png).

mod multiprocess_support;
mod view_support;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use multiprocess_support::{SIGINT, SIGKILL, Swarm, kill, launcher, prefix};
use serde_json::Value;
use swarmrank_coordinator::figures::palette;
use view_support::{Browser, browser_or_skip, free_port};

const FINISHED: &str = "document.body.dataset.finished === '1'";
const STEP: &str = "Number(document.getElementById('step').textContent) || 0";

fn wait_for_server(port: u16) {
    let start = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(start.elapsed() < Duration::from_secs(60), "no view server");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn wait_for_file(path: &Path) {
    let start = Instant::now();
    while !path.is_file() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `swarmrank run` with the view, killed (its process only) if the test fails.
struct InProcess(Child);

impl Drop for InProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Node `id`'s circle centre in viewport pixels.
fn node_centre(b: &mut Browser, id: usize) -> (f64, f64) {
    let r = b.eval(&format!(
        "(() => {{ const r = document.querySelector('#nodes circle[data-node=\"{id}\"]')\
         .getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; }})()"
    ));
    (r[0].as_f64().expect("x"), r[1].as_f64().expect("y"))
}

/// The hover card of node `id`, after moving the mouse onto it: its data and its text.
fn hover_card(b: &mut Browser, id: usize) -> (Value, Value) {
    b.mouse_move(5.0, 5.0);
    let (x, y) = node_centre(b, id);
    b.mouse_move(x, y);
    let shown = format!(
        "!document.getElementById('card').hidden && document.getElementById('card').dataset.node === '{id}'"
    );
    assert!(
        b.wait_for(&shown, Duration::from_secs(10)),
        "no card for node {id}"
    );
    let data = b.eval("Object.assign({}, document.getElementById('card').dataset)");
    let text = b.eval(
        "['node', 'estimator', 'estimate', 'true', 'rank', 'visits']\
         .map(k => document.getElementById('card-' + k).textContent)",
    );
    (data, text)
}

fn num(v: &Value) -> f64 {
    v.as_str()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The CSS colour `map.png` gives `v` on the scale `[lo, hi]`.
fn css(v: f64, lo: f64, hi: f64) -> String {
    let c = palette::severity(v, lo, hi);
    format!("rgb({}, {}, {})", c.0, c.1, c.2)
}

/// Visits per node in visits.csv.
fn visit_counts(path: &Path) -> BTreeMap<usize, u64> {
    let mut counts = BTreeMap::new();
    let mut r = csv::Reader::from_path(path).expect("visits.csv");
    let col = r
        .headers()
        .expect("header")
        .iter()
        .position(|h| h == "node")
        .expect("node column");
    for row in r.records() {
        let node: usize = row.expect("row")[col].parse().expect("node id");
        *counts.entry(node).or_default() += 1;
    }
    counts
}

/// Every chart and its step axis inside the 1400 × 900 viewport, not scrolled.
fn check_charts_in_view(b: &mut Browser, steps: u64) {
    let view = b.eval("[window.innerWidth, window.innerHeight, window.scrollY]");
    assert_eq!(view, serde_json::json!([1400, 900, 0]), "viewport");
    for chart in ["chart-std", "chart-mse"] {
        let box_of = |sel: &str| {
            format!(
                "(() => {{ const r = document.querySelector('{sel}').getBoundingClientRect(); \
                 return [r.left, r.top, r.right, r.bottom]; }})()"
            )
        };
        for sel in [format!("#{chart}"), format!("#{chart} .x-label")] {
            let r = b.eval(&box_of(&sel));
            let r: Vec<f64> = r
                .as_array()
                .expect("box")
                .iter()
                .map(|v| v.as_f64().expect("px"))
                .collect();
            assert!(
                r[0] >= 0.0 && r[1] >= 0.0 && r[2] <= 1400.0 && r[3] <= 900.0 && r[3] > r[1],
                "{sel} is not inside the 1400 × 900 viewport: {r:?}"
            );
        }
        let label = b.eval(&format!(
            "document.querySelector('#{chart} .x-label').textContent"
        ));
        assert_eq!(label, "step", "{chart}'s axis label");
        let ticks = b.eval(&format!(
            "[...document.querySelectorAll('#{chart} .x-tick')].map(t => Number(t.textContent))"
        ));
        let ticks: Vec<f64> = ticks
            .as_array()
            .expect("ticks")
            .iter()
            .map(|v| v.as_f64().expect("a numeric tick"))
            .collect();
        assert!(ticks.len() >= 3, "{chart} ticks {ticks:?}");
        assert_eq!(ticks[0], 0.0);
        assert!(ticks.windows(2).all(|w| w[0] < w[1]), "{ticks:?}");
        assert!(
            *ticks.last().expect("a tick") >= steps as f64,
            "the axis reaches step {steps}: {ticks:?}"
        );
        let gbp = b.eval(&format!(
            "document.querySelector('#{chart} polyline[data-estimator=\"gbp\"]')\
             .getAttribute('points').split(' ').length"
        ));
        assert!(gbp.as_u64().unwrap_or(0) >= 2, "{chart}: gbp curve {gbp}");
    }
}

/// A finished in-process run with planned faults: ids, hover cards against the run's own
/// values, map.png's colours, charts in view, and "clean" (exit 0, no launch problems).
#[test]
fn a_finished_run_shows_ids_hover_cards_charts_in_view_and_clean() {
    let Some(mut b) = browser_or_skip("live_view_readable") else {
        return;
    };
    b.viewport(1400, 900);
    let dir = tempfile::tempdir().expect("temp dir");
    let (out, mcap) = (dir.path().join("run"), dir.path().join("run.mcap"));
    let port = free_port();
    let steps = 300u64;
    let child = Command::new(launcher())
        .args(["run", "--view", "--view-port", &port.to_string()])
        .args(["--view-speed", "max", "--view-hold", "300", "--no-picture"])
        .args(["--steps", &steps.to_string(), "--no-stop-at-consensus"])
        .args([
            "--fault",
            "kill:2@60",
            "--fault",
            "restart:2@120",
            "--seed",
            "3",
        ])
        .arg("--mcap")
        .arg(&mcap)
        .arg("--out")
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .expect("swarmrank run");
    let mut child = InProcess(child);
    wait_for_server(port);
    b.navigate(&format!("http://127.0.0.1:{port}/"));
    assert!(
        b.wait_for(FINISHED, Duration::from_secs(120)),
        "never finished"
    );
    wait_for_file(&out.join("run.json"));
    let run: Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).expect("run.json")).unwrap();
    let rec = swarmrank_record::read_recording(&mcap).expect("the recording");
    let truth: Vec<f64> = run["setup"]["truth"]
        .as_array()
        .expect("setup.truth")
        .iter()
        .map(|v| v.as_f64().expect("a true value"))
        .collect();
    let n = truth.len();

    // Every node's id is drawn on the map, inside it.
    let ids = b.eval(
        "(() => { const m = document.getElementById('map').getBoundingClientRect(); \
         return [...document.querySelectorAll('#labels text')].map(t => { \
         const r = t.getBoundingClientRect(); return [Number(t.dataset.node), t.textContent, \
         r.width > 0 && r.left >= m.left && r.right <= m.right && r.top >= m.top && r.bottom <= m.bottom]; }); })()",
    );
    let ids = ids.as_array().expect("labels");
    assert_eq!(ids.len(), n, "one label per node");
    for (i, l) in ids.iter().enumerate() {
        assert_eq!(l, &serde_json::json!([i, i.to_string(), true]), "label {i}");
    }

    // Hover cards: the page's last frame is the recording's frame of that step.
    let step = b.eval(STEP).as_u64().expect("step");
    assert_eq!(step, steps);
    let frame = rec
        .frames
        .iter()
        .find(|f| f.step == step)
        .expect("the recording's last frame");
    let gbp = frame
        .estimates
        .iter()
        .find(|e| e.estimator == "gbp")
        .expect("gbp");
    let ranking: Vec<u64> = run["report"]["final_ranking"]
        .as_array()
        .and_then(|r| r.iter().find(|e| e["estimator"] == "gbp"))
        .and_then(|e| e["nodes"].as_array())
        .expect("final_ranking.gbp")
        .iter()
        .map(|v| v.as_u64().expect("node"))
        .collect();
    let visits = visit_counts(&out.join("visits.csv"));
    let first = ranking[0] as usize;
    let last = *ranking.last().expect("a ranked node") as usize;
    for id in [first, last, 0, n / 2] {
        let (data, text) = hover_card(&mut b, id);
        let mean = gbp.collective.mean[id].expect("a known node");
        let std = gbp.collective.var[id].expect("a variance").sqrt();
        let rank = ranking
            .iter()
            .position(|&r| r as usize == id)
            .expect("ranked")
            + 1;
        let seen = visits.get(&id).copied().unwrap_or(0);
        assert_eq!(data["estimator"], "gbp");
        assert_eq!(num(&data["mean"]), mean, "node {id}'s estimate");
        assert_eq!(num(&data["std"]), std, "node {id}'s std");
        assert_eq!(num(&data["truth"]), truth[id], "node {id}'s true value");
        assert_eq!(num(&data["rank"]), rank as f64, "node {id}'s rank");
        assert_eq!(num(&data["visits"]), seen as f64, "node {id}'s visits");
        assert_eq!(text[0], id.to_string());
        assert_eq!(text[2], format!("{mean:.3} ± {std:.3} severity"), "{text}");
        assert_eq!(text[3], format!("{:.3} severity", truth[id]), "{text}");
        assert!(
            text[4]
                .as_str()
                .is_some_and(|t| t.starts_with(&format!("{rank} of {n} "))),
            "{text}"
        );
        assert_eq!(text[5], seen.to_string());
    }
    if let Some(dir) = std::env::var_os("SWARMRANK_SCREENSHOT_DIR") {
        let (_, _) = hover_card(&mut b, first);
        std::fs::write(Path::new(&dir).join("live-view.png"), b.screenshot()).expect("screenshot");
    }

    // map.png's colour map: true values on the truth's scale, estimates on the same scale.
    let (lo, hi) = palette::severity_scale(truth.iter().copied());
    let fill = |b: &mut Browser, id: usize| {
        b.eval(&format!(
            "getComputedStyle(document.querySelector('#nodes circle[data-node=\"{id}\"]')).fill"
        ))
    };
    for id in [first, last, 1, n - 1] {
        let want = css(gbp.collective.mean[id].expect("known"), lo, hi);
        assert_eq!(fill(&mut b, id), want.as_str(), "node {id} coloured by gbp");
    }
    b.eval(
        "(() => { const s = document.getElementById('estimator'); s.value = 'truth'; \
         s.dispatchEvent(new Event('change')); })()",
    );
    let probe = css(truth[first], lo, hi);
    assert!(b.wait_for(
        &format!(
            "getComputedStyle(document.querySelector('#nodes circle[data-node=\"{first}\"]')).fill === '{probe}'"
        ),
        Duration::from_secs(10)
    ));
    for id in [first, last, 0, 1, n - 1] {
        let want = css(truth[id], lo, hi);
        assert_eq!(
            fill(&mut b, id),
            want.as_str(),
            "node {id} coloured by truth"
        );
    }

    check_charts_in_view(&mut b, steps);

    // Clean: no launch section (an in-process run has no processes to lose), exit 0.
    assert_eq!(b.eval("document.body.dataset.outcome"), "clean");
    let fin = b
        .eval("document.getElementById('final').textContent")
        .to_string();
    assert!(fin.contains("· clean"), "{fin}");
    assert_eq!(
        b.eval("document.getElementById('problems').children.length"),
        0
    );
    assert!(run.get("launch").is_none());
    kill(child.0.id(), SIGINT);
    let status = child.0.wait().expect("run exits");
    assert!(status.success(), "run ended {status}");
}

/// A launch whose agent is SIGKILLed from outside the plan ends degraded (exit 4): the page
/// says so and lists run.json's `launch.problems`.
#[test]
fn an_agent_killed_from_outside_makes_the_page_say_degraded_with_the_problems() {
    let Some(mut b) = browser_or_skip("live_view_readable") else {
        return;
    };
    b.viewport(1400, 900);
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
            "300",
            "--no-stop-at-consensus",
        ],
    );
    wait_for_server(port);
    b.navigate(&format!("http://127.0.0.1:{port}/"));
    assert!(
        b.wait_for(&format!("({STEP}) > 20"), Duration::from_secs(60)),
        "no frames"
    );
    let pid = swarm.agent_pid(3).expect("agent 3's process");
    kill(pid, SIGKILL);
    b.eval("fetch('/control?speed=max', {method: 'POST'})");
    assert!(
        b.wait_for(FINISHED, Duration::from_secs(120)),
        "never finished"
    );
    let outcome = b.eval("document.body.dataset.outcome");
    let fin = b
        .eval("document.getElementById('final').textContent")
        .to_string();
    let shown = b.eval("[...document.querySelectorAll('#problems li')].map(l => l.textContent)");
    check_charts_in_view(&mut b, 300);
    kill(swarm.pid(), SIGINT);
    let status = swarm.wait(Duration::from_secs(60));
    assert_eq!(
        status.code(),
        Some(4),
        "a degraded launch exits 4: {status}"
    );
    let run = swarm.run_json();
    let problems: Vec<String> = run["launch"]["problems"]
        .as_array()
        .expect("launch.problems")
        .iter()
        .map(|p| format!("problem: {}", p.as_str().expect("text")))
        .collect();
    assert!(
        problems
            .iter()
            .any(|p| p.contains("agent 3 died outside the plan")),
        "{problems:?}"
    );
    assert_eq!(outcome, "degraded");
    assert!(fin.contains("· degraded"), "{fin}");
    assert_eq!(shown, serde_json::json!(problems), "the page's problems");
}
