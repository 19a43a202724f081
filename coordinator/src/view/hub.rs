//! The live view's hub: what every page gets, and the fan-out that never blocks the run.
//!
//! The run hands it every frame (a pointer swap under a lock). A flusher thread sends the
//! newest frame at most [`FLUSH_HZ`] times a second, so serialising costs the same at 20 steps
//! per second as at 20 000. Metrics and events are small and kept whole (the curves and the
//! fault timeline); they go out in order. Each page has a bounded queue: a frame that does not
//! fit is dropped for that page; a history item that does not fit disconnects it, and the
//! browser's EventSource reconnects and gets the whole state again. A page reload is the same
//! path: scene, history, newest frame, status.
//!
//! What the page could not work out from sampled frames it gets from here: each node's visits
//! so far (counted from every frame), the severity colour map `map.png` uses (with the scene),
//! and how the run ended by the exit code's rule (with the report).

use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use serde::Serialize;
use swarmrank_record::{Scene, StepFrame};

use super::page_json;
use super::playback::{Playback, PlaybackState};

/// Frames sent to pages per second at most.
pub const FLUSH_HZ: u64 = 30;
/// A page's queue beyond the snapshot it gets on connecting.
const CLIENT_QUEUE: usize = 64;

/// One server-sent event, already formatted.
pub type Event = Arc<str>;

fn sse(kind: &str, json: &str) -> Event {
    Arc::from(format!("event: {kind}\ndata: {json}\n\n"))
}

#[derive(Serialize)]
struct Status {
    playback: PlaybackState,
    frames_dropped: u64,
    pages: usize,
    finished: bool,
}

#[derive(Default)]
struct State {
    scene: Option<Event>,
    /// The newest frame not sent yet.
    newest: Option<Arc<StepFrame>>,
    /// Per node: visits in every frame pushed so far.
    visit_counts: Vec<u64>,
    /// Whether the scene has a finite true value (then it sets the colour scale).
    truth_known: bool,
    /// The newest frame as sent (for pages that connect later).
    last_sent: Option<Event>,
    history: Vec<Event>,
    /// History items not sent yet.
    pending: Vec<Event>,
    report: Option<Event>,
    clients: Vec<SyncSender<Event>>,
    frames_dropped: u64,
    closed: bool,
}

pub struct ViewHub {
    state: Mutex<State>,
    /// Held for a whole send (serialising included), so what the flusher and the run's end
    /// send reaches every page in order: the last frame before the report.
    sending: Mutex<()>,
    wake: Condvar,
    pub playback: Playback,
}

impl ViewHub {
    pub fn new(speed_hz: Option<f64>) -> Arc<ViewHub> {
        Arc::new(ViewHub {
            state: Mutex::new(State::default()),
            sending: Mutex::new(()),
            wake: Condvar::new(),
            playback: Playback::new(speed_hz),
        })
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn set_scene(&self, scene: &Scene) {
        let json = page_json::scene(scene);
        let mut s = self.lock();
        s.visit_counts = vec![0; scene.nodes.len()];
        s.truth_known = scene.nodes.iter().any(|n| n.truth.is_finite());
        s.scene = Some(sse("scene", &json));
        let ev = s.scene.clone();
        broadcast_all(&mut s, ev);
    }

    /// The run's newest frame (cheap: the page gets it at the next flush).
    pub fn push_frame(&self, frame: &Arc<StepFrame>) {
        let item = (!frame.metrics.is_empty() || !frame.events.is_empty())
            .then(|| sse("history", &page_json::history(frame)));
        let mut s = self.lock();
        for v in &frame.visits {
            if let Some(c) = s.visit_counts.get_mut(v.node as usize) {
                *c += 1;
            }
        }
        s.newest = Some(Arc::clone(frame));
        if let Some(item) = item {
            s.history.push(item.clone());
            s.pending.push(item);
        }
    }

    /// run.json's content: the run is over. The newest frame goes out first and reliably (a
    /// page that cannot take it is disconnected and gets it again on reconnecting), then the
    /// report.
    pub fn finish(&self, report: &serde_json::Value) {
        let json = page_json::report(report);
        let _sending = self.sending.lock().unwrap_or_else(|p| p.into_inner());
        self.send_new(true);
        let mut s = self.lock();
        let ev = sse("report", &json);
        s.report = Some(ev.clone());
        broadcast_all(&mut s, Some(ev));
        drop(s);
        self.send_status_now();
    }

    /// Sends what is new: history items in order, then the newest frame.
    pub fn flush(&self) {
        let _sending = self.sending.lock().unwrap_or_else(|p| p.into_inner());
        self.send_new(false);
    }

    /// [`Self::flush`]'s work; `reliable`: a page whose queue is full is disconnected rather
    /// than skipped (it reconnects and gets the whole state).
    fn send_new(&self, reliable: bool) {
        let (newest, counts, truth_known) = {
            let mut s = self.lock();
            let newest = s.newest.take();
            let counts = newest.as_ref().map(|_| s.visit_counts.clone());
            (newest, counts, s.truth_known)
        };
        let frame = newest
            .zip(counts)
            .map(|(f, c)| sse("frame", &page_json::frame(&f, &c, truth_known)));
        let mut s = self.lock();
        for item in std::mem::take(&mut s.pending) {
            broadcast_all(&mut s, Some(item));
        }
        let Some(ev) = frame else { return };
        s.last_sent = Some(ev.clone());
        if reliable {
            broadcast_all(&mut s, Some(ev));
            return;
        }
        let mut dropped = 0;
        s.clients.retain(|c| match c.try_send(ev.clone()) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                dropped += 1;
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        });
        s.frames_dropped += dropped;
    }

    pub fn send_status(&self) {
        let _sending = self.sending.lock().unwrap_or_else(|p| p.into_inner());
        self.send_status_now();
    }

    fn send_status_now(&self) {
        let status = self.status_event();
        let mut s = self.lock();
        broadcast_all(&mut s, Some(status));
    }

    fn status_event(&self) -> Event {
        let playback = self.playback.state();
        let s = self.lock();
        let st = Status {
            playback,
            frames_dropped: s.frames_dropped,
            pages: s.clients.len(),
            finished: s.report.is_some(),
        };
        sse("status", &serde_json::to_string(&st).unwrap_or_default())
    }

    pub fn frames_dropped(&self) -> u64 {
        self.lock().frames_dropped
    }

    /// A new page: its queue, filled with the whole state so far.
    pub fn connect(&self) -> Receiver<Event> {
        let status = self.status_event();
        let mut s = self.lock();
        let snapshot: Vec<Event> = s
            .scene
            .iter()
            .chain(&s.history)
            .chain(&s.last_sent)
            .chain(&s.report)
            .cloned()
            .chain(std::iter::once(status))
            .collect();
        let (tx, rx) = sync_channel(snapshot.len() + CLIENT_QUEUE);
        for ev in snapshot {
            let _ = tx.try_send(ev);
        }
        s.clients.push(tx);
        rx
    }

    /// Stops the flusher and lets every page's stream end.
    pub fn close(&self) {
        let mut s = self.lock();
        s.closed = true;
        s.clients.clear();
        self.wake.notify_all();
    }

    /// The flusher: runs until [`Self::close`].
    pub fn run_flusher(self: &Arc<Self>) -> std::thread::JoinHandle<()> {
        let hub = Arc::clone(self);
        std::thread::spawn(move || {
            let period = Duration::from_millis(1000 / FLUSH_HZ);
            loop {
                {
                    let s = hub.lock();
                    if s.closed {
                        return;
                    }
                    let _ = hub.wake.wait_timeout(s, period);
                }
                hub.flush();
            }
        })
    }
}

/// Sends `ev` to every page; a page whose queue is full is disconnected (it reconnects and
/// gets the whole state), so no page silently misses history.
fn broadcast_all(s: &mut State, ev: Option<Event>) {
    let Some(ev) = ev else { return };
    s.clients.retain(|c| c.try_send(ev.clone()).is_ok());
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_record::{EstimatorFrame, EventFrame, VisitFrame};

    fn frame(step: u64, with_event: bool) -> Arc<StepFrame> {
        let events = if with_event {
            vec![EventFrame {
                level: swarmrank_record::EventLevel::Warning,
                source: "fault".into(),
                text: format!("kill at {step}"),
            }]
        } else {
            Vec::new()
        };
        Arc::new(StepFrame {
            step,
            events,
            ..StepFrame::default()
        })
    }

    fn drain(rx: &Receiver<Event>) -> Vec<String> {
        rx.try_iter().map(|e| e.to_string()).collect()
    }

    #[test]
    fn a_late_page_gets_scene_history_and_the_newest_frame() {
        let hub = ViewHub::new(None);
        let early = hub.connect();
        for step in 0..100 {
            hub.push_frame(&frame(step, step % 25 == 0));
        }
        hub.flush();
        let got = drain(&early);
        assert_eq!(
            got.iter()
                .filter(|e| e.starts_with("event: history"))
                .count(),
            4
        );
        // Only the newest of 100 frames was sent: frames are sampled, history is whole.
        let frames: Vec<&String> = got
            .iter()
            .filter(|e| e.starts_with("event: frame"))
            .collect();
        assert_eq!(frames.len(), 1);
        assert!(frames[0].contains("\"step\":99"));
        let late = hub.connect();
        let snap = drain(&late);
        assert_eq!(
            snap.iter()
                .filter(|e| e.starts_with("event: history"))
                .count(),
            4
        );
        assert!(
            snap.iter()
                .any(|e| e.starts_with("event: frame") && e.contains("\"step\":99"))
        );
        assert!(snap.last().is_some_and(|e| e.starts_with("event: status")));
    }

    #[test]
    fn the_last_frame_comes_before_the_report_or_the_page_resyncs() {
        let hub = ViewHub::new(None);
        let reader = hub.connect();
        let stuck = hub.connect();
        for step in 0..(CLIENT_QUEUE as u64 + 10) {
            hub.push_frame(&frame(step, false));
            hub.flush();
            drain(&reader);
        }
        hub.push_frame(&frame(999, false));
        hub.finish(&serde_json::json!({ "done": true }));
        let got = drain(&reader);
        let at = |p: &str| got.iter().position(|e| e.starts_with(p));
        assert!(got.iter().any(|e| e.contains("\"step\":999")));
        assert!(at("event: frame") < at("event: report"), "{got:?}");
        // The page that could not take the last frame was let go; it gets it on reconnecting.
        drop(stuck);
        assert_eq!(hub.lock().clients.len(), 1);
        let snap = drain(&hub.connect());
        assert!(
            snap.iter()
                .any(|e| e.starts_with("event: frame") && e.contains("\"step\":999"))
        );
        assert!(snap.iter().any(|e| e.starts_with("event: report")));
    }

    #[test]
    fn a_page_that_does_not_read_loses_frames_not_the_run() {
        let hub = ViewHub::new(None);
        let _stuck = hub.connect();
        for step in 0..(CLIENT_QUEUE as u64 + 50) {
            hub.push_frame(&frame(step, false));
            hub.flush();
        }
        assert!(hub.frames_dropped() >= 50);
        // A history item it cannot take disconnects it (it would reconnect and resync).
        for step in 0..(CLIENT_QUEUE as u64 + 2) {
            hub.push_frame(&frame(step, true));
            hub.flush();
        }
        assert_eq!(hub.lock().clients.len(), 0);
    }

    #[test]
    fn frames_carry_visits_so_far_and_the_report_how_the_run_ended() {
        let hub = ViewHub::new(None);
        let scene = Scene {
            format: swarmrank_record::FRAME_FORMAT,
            map: "t".into(),
            seed: 1,
            robots: 1,
            steps: 10,
            step_period_ns: 1,
            time_base: Default::default(),
            unit: Default::default(),
            estimators: vec![],
            nodes: (0..3)
                .map(|id| swarmrank_record::SceneNode {
                    id,
                    x: 0.0,
                    y: 0.0,
                    truth: f64::from(id) / 2.0,
                })
                .collect(),
            edges: vec![],
            image: None,
        };
        hub.set_scene(&scene);
        let page = hub.connect();
        let visit = |node| VisitFrame {
            robot: 0,
            node,
            value: 0.0,
            truth: 0.0,
        };
        for (step, nodes) in [(1, vec![0, 2]), (2, vec![2]), (3, vec![])] {
            let visits = nodes.into_iter().map(visit).collect();
            hub.push_frame(&Arc::new(StepFrame {
                step,
                visits,
                ..StepFrame::default()
            }));
        }
        hub.finish(&serde_json::json!({ "launch": { "stop": "step-limit", "problems": ["p"] } }));
        let got = drain(&page);
        assert!(
            got[0].contains("\"colour_map\":{\"stops\":[[68,1,84]"),
            "{}",
            got[0]
        );
        assert!(got[0].contains("\"lo\":0.0,\"hi\":1.0"), "{}", got[0]);
        let frame = got.iter().find(|e| e.starts_with("event: frame")).unwrap();
        assert!(frame.contains("\"visit_counts\":[1,0,2]"), "{frame}");
        assert!(
            frame.contains("\"colour_scale\":null"),
            "truth sets it: {frame}"
        );
        let report = got.iter().find(|e| e.starts_with("event: report")).unwrap();
        assert!(
            report.contains("\"end\":{\"verdict\":\"degraded\",\"exit_code\":4"),
            "{report}"
        );
    }

    #[test]
    fn without_truth_the_estimates_set_the_colour_scale() {
        let hub = ViewHub::new(None);
        let node = |id| swarmrank_record::SceneNode {
            id,
            x: 0.0,
            y: 0.0,
            truth: f64::NAN,
        };
        hub.set_scene(&Scene {
            format: swarmrank_record::FRAME_FORMAT,
            map: "rover".into(),
            seed: 0,
            robots: 1,
            steps: 1,
            step_period_ns: 1,
            time_base: Default::default(),
            unit: swarmrank_record::ValueUnit::Dbm,
            estimators: vec!["gbp".into()],
            nodes: vec![node(0), node(1), node(2)],
            edges: vec![],
            image: None,
        });
        let page = hub.connect();
        let gbp = EstimatorFrame {
            estimator: "gbp".into(),
            collective: swarmrank_record::NodeValues {
                mean: vec![Some(-71.0), None, Some(-52.5)],
                var: vec![Some(1.0), None, Some(2.0)],
            },
            ranking: vec![2, 0],
            unknown: vec![1],
            robots: vec![],
        };
        hub.push_frame(&Arc::new(StepFrame {
            step: 1,
            estimates: vec![gbp],
            ..StepFrame::default()
        }));
        hub.flush();
        let got = drain(&page);
        let frame = got.iter().find(|e| e.starts_with("event: frame")).unwrap();
        assert!(frame.contains("\"colour_scale\":[-71.0,-52.5]"), "{frame}");
    }
}
