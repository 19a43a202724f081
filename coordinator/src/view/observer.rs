//! The live view as a run observer: frames to the hub, and the run held at the playback gate.

use std::sync::Arc;

use anyhow::Result;
use swarmrank_protocol::transport::supervise;
use swarmrank_record::{Scene, StepFrame};

use super::hub::ViewHub;
use crate::observe::RunObserver;

pub struct ViewObserver {
    hub: Arc<ViewHub>,
}

impl ViewObserver {
    pub fn new(hub: Arc<ViewHub>) -> ViewObserver {
        ViewObserver { hub }
    }
}

impl RunObserver for ViewObserver {
    fn scene(&mut self, scene: &Scene) -> Result<()> {
        self.hub.set_scene(scene);
        Ok(())
    }

    fn step(&mut self, frame: &Arc<StepFrame>) -> Result<()> {
        self.hub.push_frame(frame);
        self.hub.playback.gate(supervise::stop_requested);
        Ok(())
    }

    fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        self.hub.finish(report);
        Ok(())
    }
}
