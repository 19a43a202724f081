//! swarmrank-record: what a run shows while it happens, and its recording.
//!
//! Owns the frame model ([`frame`]: the scene once, a frame per step) that the drivers of a
//! run build, the MCAP recorder that writes it with Foxglove's well-known schemas beside our
//! own protobuf messages ([`mcap_writer`], [`foxglove_scene`], [`messages`], [`topics`]), and
//! the reader that turns a recording back into frames ([`mcap_reader`]); with the `live`
//! feature, the same messages served live to the Foxglove app ([`foxglove_live`]). It depends on the
//! agent crate only (for its estimate type), so the coordinator and the rover bridge can both
//! record.

pub mod compression;
pub mod error;
#[cfg(feature = "live")]
pub mod foxglove_live;
pub mod foxglove_scene;
pub mod frame;
pub mod mcap_file;
pub mod mcap_reader;
pub mod mcap_thread;
pub mod mcap_writer;
pub mod messages;
pub mod metadata;
pub mod scene;
pub mod sink;
#[cfg(feature = "live")]
pub mod subprotocol_front;
pub mod time_origin;
pub mod topics;
pub mod values;

pub use compression::{ChunkCompression, UnknownCompression};
pub use error::RecordError;
#[cfg(feature = "live")]
pub use foxglove_live::{FoxgloveSink, LiveServer};
pub use frame::{
    EstimatorFrame, EventFrame, EventLevel, FRAME_FORMAT, MapImage, MetricsFrame, NodeValues,
    ReadingFrame, RobotPose, RobotValues, Scene, SceneNode, StepFrame, ValueUnit, VisitFrame,
};
pub use mcap_file::{McapFile, check_replaceable};
pub use mcap_reader::{Recording, parse_recording, read_recording};
pub use mcap_thread::{FrameWriter, QUEUE_FRAMES, ThreadedRecorder, WriterPriority};
pub use mcap_writer::{McapRecorder, RecordStats, Recorder};
pub use metadata::{METADATA_NAME, recording_metadata};
pub use scene::{SceneParams, scene_of_map};
pub use sink::{McapSink, MessageMeta, MessageSink};
pub use time_origin::{TimeBase, TimeOrigin, UnknownTimeOrigin};
pub use values::{estimator_frame, estimator_frame_after, order_by_mean, order_by_mean_hinted};
