//! swarmrank's own MCAP messages: protobuf, with the schema Foxglove needs and a decoder.
//!
//! Each type derives `foxglove::Encode` (which writes the message and its protobuf
//! `FileDescriptorSet`, so Foxglove's Plot and Raw Messages panels read it) and
//! `prost::Message` (which decodes it back, for `swarmrank view` and the tests). The two
//! derives must agree field by field: the `#[prost(tag)]` of each field is its position (the
//! foxglove derive numbers fields in order from 1), and a test encodes with one and decodes
//! with the other. Unknown values are NaN: protobuf has no null in a repeated field, and NaN is
//! what Foxglove's plots skip.
//!
//! **Units.** What a user of the Foxglove app or of a schema-reading tool sees of a message
//! is its field names and values (a schema's comments do not reach them), so every value
//! says its unit there: a fixed unit is in the field's name (`x_m`, `rssi_dbm`), and the unit
//! of a measured value, which is the run's (`severity` in a simulation, `dBm` on a rover), is
//! a string field beside it (`unit`, `var_unit`, ...: see [`crate::ValueUnit`]). Ids, steps
//! and counts have none; Spearman's ρ, Kendall's τ and the top-k precision are ratios.

/// One robot's own per-node means and variances of one estimator.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct NodeEstimates {
    #[prost(uint64, tag = "1")]
    pub step: u64,
    #[prost(uint32, tag = "2")]
    pub robot: u32,
    #[prost(string, tag = "3")]
    pub estimator: String,
    #[prost(double, repeated, tag = "4")]
    pub mean: Vec<f64>,
    #[prost(double, repeated, tag = "5")]
    pub var: Vec<f64>,
    /// The unit of `mean` (`severity`, `dBm`).
    #[prost(string, tag = "6")]
    pub unit: String,
    /// The unit of `var` (`severity²`, `dBm²`).
    #[prost(string, tag = "7")]
    pub var_unit: String,
}

/// The swarm's collective estimate of one estimator: per node, the mean of the live robots'
/// estimates (what the run's figures rank) and its variance. No robot: it is the swarm's.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct SwarmEstimates {
    #[prost(uint64, tag = "1")]
    pub step: u64,
    #[prost(string, tag = "2")]
    pub estimator: String,
    #[prost(double, repeated, tag = "3")]
    pub mean: Vec<f64>,
    #[prost(double, repeated, tag = "4")]
    pub var: Vec<f64>,
    /// The unit of `mean`.
    #[prost(string, tag = "5")]
    pub unit: String,
    /// The unit of `var`.
    #[prost(string, tag = "6")]
    pub var_unit: String,
}

/// The `robot` that recordings made before [`SwarmEstimates`] gave a collective estimate (in
/// a [`NodeEstimates`] on the collective topic); read back as the collective.
pub const LEGACY_COLLECTIVE: u32 = u32::MAX;

/// The schema name recordings made before [`SwarmEstimates`] used on the collective topic.
pub const LEGACY_COLLECTIVE_SCHEMA: &str = "nodeestimates.NodeEstimates";

/// The collective ranking of one estimator at one step.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct Ranking {
    #[prost(uint64, tag = "1")]
    pub step: u64,
    #[prost(string, tag = "2")]
    pub estimator: String,
    /// Node ids, highest estimated severity first.
    #[prost(uint32, repeated, tag = "3")]
    pub nodes: Vec<u32>,
    /// Nodes no live robot knows.
    #[prost(uint32, repeated, tag = "4")]
    pub unknown: Vec<u32>,
}

/// Where each robot of a frame is, where it is going and whether its process lives: entry
/// `i` of every array is one robot. One message per step for all robots, not one per robot:
/// a recording's cost is mostly its number of messages (Foxglove plots `.x[2]` as well).
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct RobotStates {
    #[prost(uint64, tag = "1")]
    pub step: u64,
    #[prost(uint32, repeated, tag = "2")]
    pub robot: Vec<u32>,
    /// Map frame, metres.
    #[prost(double, repeated, tag = "3")]
    pub x_m: Vec<f64>,
    #[prost(double, repeated, tag = "4")]
    pub y_m: Vec<f64>,
    #[prost(uint32, repeated, tag = "5")]
    pub target: Vec<u32>,
    #[prost(bool, repeated, tag = "6")]
    pub alive: Vec<bool>,
}

/// One measurement (a row of visits.csv).
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct Visit {
    #[prost(uint64, tag = "1")]
    pub step: u64,
    #[prost(uint32, tag = "2")]
    pub robot: u32,
    #[prost(uint32, tag = "3")]
    pub node: u32,
    #[prost(double, tag = "4")]
    pub value: f64,
    #[prost(double, tag = "5")]
    pub truth: f64,
    /// The unit of `value` and `truth` (`severity`, `dBm`).
    #[prost(string, tag = "6")]
    pub unit: String,
}

/// One raw RSSI reading of a rover's radio (before the dwell means that `Visit`s carry). Its
/// log time is when it was taken.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct RssiReading {
    /// The frame it was recorded in (on a rover, ms of the bridge's clock).
    #[prost(uint64, tag = "1")]
    pub step: u64,
    #[prost(uint32, tag = "2")]
    pub robot: u32,
    #[prost(double, tag = "3")]
    pub rssi_dbm: f64,
    /// Whether the rover was at (or dwelling at) a node; `node` is that node.
    #[prost(bool, tag = "4")]
    pub at_node: bool,
    #[prost(uint32, tag = "5")]
    pub node: u32,
    /// The rover's last position, map frame, metres (NaN before its first pose).
    #[prost(double, tag = "6")]
    pub x_m: f64,
    #[prost(double, tag = "7")]
    pub y_m: f64,
    /// The radio's beacon packet it belongs to.
    #[prost(uint64, tag = "8")]
    pub packet: u64,
}

/// One estimator's consensus and error figures (a row of series.csv); NaN where undefined.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct Metrics {
    #[prost(uint64, tag = "1")]
    pub step: u64,
    #[prost(string, tag = "2")]
    pub estimator: String,
    #[prost(double, tag = "3")]
    pub max_std: f64,
    #[prost(uint64, tag = "4")]
    pub unknown_entries: u64,
    #[prost(double, tag = "5")]
    pub mse_sum: f64,
    #[prost(double, tag = "6")]
    pub spearman: f64,
    #[prost(double, tag = "7")]
    pub kendall: f64,
    #[prost(double, tag = "8")]
    pub topk_precision: f64,
    /// The unit of `max_std` (a standard deviation: `severity`, `dB`).
    #[prost(string, tag = "9")]
    pub max_std_unit: String,
    /// The unit of `mse_sum` (`severity²`, `dBm²`).
    #[prost(string, tag = "10")]
    pub mse_sum_unit: String,
}

/// `None` as NaN, for the protobuf messages.
pub fn or_nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// NaN as `None`, reading them back.
pub fn from_nan(v: f64) -> Option<f64> {
    (!v.is_nan()).then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Encode;

    /// Encodes with the foxglove derive, decodes with prost: equal only if the tags agree
    /// (the schema is the foxglove derive's, the recorder's bytes are prost's).
    fn round_trip<T: Encode + prost::Message + Default + PartialEq + std::fmt::Debug>(m: T) {
        let mut buf = Vec::new();
        Encode::encode(&m, &mut buf).expect("encode");
        let back = T::decode(buf.as_slice()).expect("decode");
        assert_eq!(back, m);
        // What the recorder writes (prost: repeated numbers packed) reads back too, in no
        // more bytes.
        let packed = prost::Message::encode_to_vec(&m);
        assert_eq!(T::decode(packed.as_slice()).expect("decode packed"), m);
        assert!(packed.len() <= buf.len());
        assert_eq!(T::get_message_encoding(), "protobuf");
        let schema = T::get_schema().expect("a schema");
        assert_eq!(schema.encoding, "protobuf");
        assert!(!schema.data.is_empty());
    }

    #[test]
    fn foxglove_encoding_decodes_with_prost() {
        round_trip(NodeEstimates {
            step: 7,
            robot: 3,
            estimator: "gbp".into(),
            mean: vec![0.25, -1.5, 3.0],
            var: vec![0.5, 1e-9, 2.0],
            unit: "severity".into(),
            var_unit: "severity²".into(),
        });
        round_trip(SwarmEstimates {
            step: 7,
            estimator: "gbp".into(),
            mean: vec![0.25, -1.5, 3.0],
            var: vec![0.5, 1e-9, 2.0],
            unit: "dBm".into(),
            var_unit: "dBm²".into(),
        });
        round_trip(RssiReading {
            step: 12,
            robot: 1,
            rssi_dbm: -61.0,
            at_node: true,
            node: 4,
            x_m: 1.5,
            y_m: f64::MAX,
            packet: 9,
        });
        round_trip(Ranking {
            step: u64::MAX,
            estimator: "simple".into(),
            nodes: vec![3, 0, 2],
            unknown: vec![1],
        });
        round_trip(RobotStates {
            step: 1,
            robot: vec![4, 0],
            x_m: vec![-2.5, 3.0],
            y_m: vec![10.125, 0.0],
            target: vec![9, u32::MAX],
            alive: vec![true, false],
        });
        round_trip(Visit {
            step: 12,
            robot: 0,
            node: 39,
            value: 0.75,
            truth: 0.5,
            unit: "severity".into(),
        });
        round_trip(Metrics {
            step: 100,
            estimator: "weighted".into(),
            max_std: 0.1,
            unknown_entries: 3,
            mse_sum: 2.5,
            spearman: 0.9,
            kendall: -0.25,
            topk_precision: 1.0,
            max_std_unit: "dB".into(),
            mse_sum_unit: "dBm²".into(),
        });
    }

    #[test]
    fn nan_stands_for_unknown() {
        assert!(or_nan(None).is_nan());
        assert_eq!(from_nan(or_nan(Some(1.5))), Some(1.5));
        assert_eq!(from_nan(f64::NAN), None);
    }
}
