//! A view served for one command: started before the run, held open after it.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use swarmrank_protocol::transport::supervise;

use super::{ViewHub, ViewServer};

/// How the view of a command is served.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewSettings {
    /// 127.0.0.1 port (0: any free one; the URL is printed).
    pub port: u16,
    /// Steps per second to start at (`None`: as fast as the run goes).
    pub speed_hz: Option<f64>,
    /// After the run: keep serving this long (`None`: until Ctrl-C).
    pub hold: Option<Duration>,
}

pub struct ViewSession {
    pub hub: Arc<ViewHub>,
    server: ViewServer,
    hold: Option<Duration>,
}

impl ViewSession {
    /// Starts the server and says where (stderr, so stdout stays the run's summary).
    pub fn start(s: ViewSettings) -> Result<ViewSession> {
        supervise::install_stop_handler()?;
        let hub = ViewHub::new(s.speed_hz);
        let server = ViewServer::start(Arc::clone(&hub), s.port)?;
        eprintln!("view: {}", server.url());
        Ok(ViewSession {
            hub,
            server,
            hold: s.hold,
        })
    }

    pub fn url(&self) -> String {
        self.server.url()
    }

    /// Keeps serving the finished run until Ctrl-C or the hold time ran out.
    pub fn hold(self) {
        let until = self.hold.map(|d| Instant::now() + d);
        if until.is_none() {
            eprintln!(
                "view: the run is over; still serving {} until Ctrl-C",
                self.url()
            );
        }
        while !supervise::stop_requested() && until.is_none_or(|u| Instant::now() < u) {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}
