//! The command line's commands, one file each, and what they share: the default weights
//! rule, the frame runner, input pairing, the output rule, batch shards and the progress bar.

pub mod bench;
pub mod complete;
pub mod default_weights;
pub mod eval;
pub mod outputs;
pub mod pairing;
pub mod progress;
pub mod runner;
pub mod serve;
pub mod shard;
