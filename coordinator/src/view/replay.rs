//! `swarmrank view FILE.mcap`: a recording played through the live view, at the page's speed.

use std::sync::Arc;

use swarmrank_protocol::transport::supervise;
use swarmrank_record::Recording;

use super::hub::ViewHub;

/// Plays `rec` into `hub`: the scene, then each frame through the playback gate, then the
/// report. Returns early on a stop request.
pub fn play(rec: &Recording, hub: &ViewHub) {
    hub.set_scene(&rec.scene);
    for f in &rec.frames {
        if supervise::stop_requested() {
            return;
        }
        hub.push_frame(&Arc::new(f.clone()));
        hub.playback.gate(supervise::stop_requested);
    }
    if let Some(r) = &rec.report {
        hub.finish(r);
    }
}
