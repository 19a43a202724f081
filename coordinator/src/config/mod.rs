//! Run configuration: one TOML schema shared by `swarmrank run`, `launch` and `sweep`, with
//! command-line flags layered on top.

pub mod overrides;
pub mod run_config;

pub use run_config::{
    Attribution, ConsensusConfig, EstimatorConfig, EstimatorSettings, EvaluateAt, FieldConfig,
    FusionMode, GbpIterations, KappaSetting, MeasurementPrecision, NoiseSpec, PoseErrorParams,
    Preset, RobustName, RunConfig, StartPlacement,
};
