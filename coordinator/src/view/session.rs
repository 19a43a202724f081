//! What watches one command: the page and/or the Foxglove server, started before the run,
//! held open after it, with the playback gate that paces the run for both.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrank_protocol::transport::supervise;
use swarmrank_record::LiveServer;

use super::{ViewHub, ViewServer};

/// How a command is watched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewSettings {
    /// Serve the page on this 127.0.0.1 port (0: any free one; the URL is printed).
    pub page_port: Option<u16>,
    /// Serve the Foxglove WebSocket protocol on this 127.0.0.1 port (0: any free one).
    pub foxglove_port: Option<u16>,
    /// Steps per second to start at (`None`: as fast as the run goes).
    pub speed_hz: Option<f64>,
    /// After the run: keep serving this long (`None`: until Ctrl-C).
    pub hold: Option<Duration>,
}

pub struct ViewSession {
    /// The frames for the page and the playback gate (there even without a page: it paces
    /// a run watched in Foxglove).
    pub hub: Arc<ViewHub>,
    server: Option<ViewServer>,
    pub foxglove: Option<Arc<LiveServer>>,
    hold: Option<Duration>,
}

impl ViewSession {
    /// Starts the servers and says where (stderr, so stdout stays the run's summary).
    pub fn start(s: ViewSettings) -> Result<ViewSession> {
        supervise::install_stop_handler()?;
        let hub = ViewHub::new(s.speed_hz);
        let server = match s.page_port {
            Some(port) => {
                let server = ViewServer::start(Arc::clone(&hub), port)?;
                eprintln!("view: {}", server.url());
                Some(server)
            }
            None => None,
        };
        let foxglove = match s.foxglove_port {
            Some(port) => {
                let live = LiveServer::start(port, "swarmrank")
                    .context("starting the Foxglove WebSocket server")?;
                eprintln!(
                    "foxglove: {} (Foxglove app: Open connection → Foxglove WebSocket)",
                    live.url()
                );
                Some(Arc::new(live))
            }
            None => None,
        };
        Ok(ViewSession {
            hub,
            server,
            foxglove,
            hold: s.hold,
        })
    }

    /// The page's URL, if it is served.
    pub fn url(&self) -> Option<String> {
        self.server.as_ref().map(ViewServer::url)
    }

    /// What is being served, for the messages.
    fn endpoints(&self) -> String {
        let fox = self.foxglove.as_ref().map(|f| f.url());
        let all: Vec<String> = self.url().into_iter().chain(fox).collect();
        all.join(" and ")
    }

    /// Keeps serving the finished run until Ctrl-C or the hold time ran out.
    pub fn hold(self) {
        let until = self.hold.map(|d| Instant::now() + d);
        if until.is_none() {
            eprintln!(
                "view: the run is over; still serving {} until Ctrl-C",
                self.endpoints()
            );
        }
        while !supervise::stop_requested() && until.is_none_or(|u| Instant::now() < u) {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}
