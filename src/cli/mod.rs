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

use dcirnet::{Error, Result};

/// Checks a `--size H W` argument: both sides at least 1.
pub fn check_size((h, w): (usize, usize)) -> Result<()> {
    if h == 0 || w == 0 {
        return Err(Error::argument("--size", format!("{h} {w} is empty")));
    }
    Ok(())
}
