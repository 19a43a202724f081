//! The live view: a self-contained page on 127.0.0.1 that watches a run (`run --view`,
//! `launch --view`) or plays a recording (`swarmrank view FILE.mcap`).
//!
//! Owns the hub (what every page gets, never blocking the run), the playback gate (play,
//! pause, speed), the HTTP/server-sent-events server, what the page receives (`page_json`)
//! and the page itself (`page.html`, in the binary: no CDN, nothing fetched).

pub mod http;
pub mod hub;
pub mod observer;
pub mod page_json;
pub mod playback;
pub mod replay;
pub mod session;

pub use http::ViewServer;
pub use hub::ViewHub;
pub use observer::ViewObserver;
pub use playback::Playback;
pub use session::{ViewSession, ViewSettings};

impl std::fmt::Debug for ViewHub {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewHub").finish_non_exhaustive()
    }
}
