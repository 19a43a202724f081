//! One module per `swarmrank` verb.

pub mod calibrate;
pub mod estimate;
pub mod launch;
pub mod maps;
pub mod replay;
pub mod run;
pub mod sweep;
pub mod view;
