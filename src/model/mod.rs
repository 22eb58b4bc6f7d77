//! The network, in modules named as in docs/design.md: configuration, weights, the
//! Swin backbone branches, fusion, decoder and refinement.

pub mod backbone;
pub mod config;
pub mod convs;
pub mod dcirnet;
pub mod decoder;
pub mod fusion;
pub mod layers;
pub mod refinement;
pub mod schema;
pub mod weight_path;
pub mod weights;

pub use config::{DcirConfig, FusionGate, FusionMode};
pub use dcirnet::{DcirNet, NetTensors};
pub use weights::WeightStore;
