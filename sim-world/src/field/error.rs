//! Errors raised while building a field or a sensor from user-supplied parameters.

use thiserror::Error;

/// Why a field or sensor could not be built. Every variant names the offending value so a
/// config mistake can be fixed without reading the code.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FieldError {
    #[error("Beta shape parameters must be finite and > 0 (got alpha = {alpha}, beta = {beta})")]
    BadShape { alpha: f64, beta: f64 },
    #[error("the patrol graph has no nodes, so there is nothing to assign a field to")]
    EmptyGraph,
    #[error("signal centre must be finite (got ({x}, {y}))")]
    BadCentre { x: f64, y: f64 },
    #[error("sensor noise sigma must be finite and >= 0 (got {0})")]
    BadSigma(f64),
}
