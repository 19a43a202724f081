//! One module per `swarmrank` verb.

pub mod calibrate;
pub mod estimate;
pub mod launch;
pub mod maps;
pub mod run;
pub mod sweep;
