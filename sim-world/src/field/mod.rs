//! The hidden signal field and how robots sense it: the ground-truth value at every patrol node
//! ([`SignalField`], with the paper's synthetic [`BetaField`]), the sensor that adds noise to a
//! reading ([`GaussianSensor`]), and the calibration that turns a target mis-ordering
//! probability into a noise level σ ([`Calibration`]).

pub mod beta_field;
pub mod calibration;
pub mod error;
pub mod noise;
pub mod normal;
pub mod rssi_field;
pub mod signal_field;

pub use beta_field::{BetaField, BetaFieldParams, Centre, draw_severities};
pub use calibration::{Calibration, CalibrationError, MisorderDefinition, PAPER_LEVELS};
pub use error::FieldError;
pub use noise::GaussianSensor;
pub use normal::{erfc, normal_cdf};
pub use rssi_field::{RssiField, RssiFieldError, RssiFieldParams, RssiReceiver, TxPosition};
pub use signal_field::{SignalField, Units, true_ranking};
