//! Evaluation: the metrics of the DREDS and TransCG protocols (official and strict variants).

pub mod metrics;

pub use metrics::{Accumulator, ImageMetrics, Metrics, Protocol, Report, Table, Variant};
