//! Warnings: results that dcirnet computed but that may not mean what the caller expects
//! (degenerate inputs, weights that had to be converted). The library returns them with the
//! result ([`crate::Completion::warnings`], [`crate::DcirNet::warnings`]); the command line
//! prints each as one `dcirnet: warning: ...` line on stderr.

/// One warning; `Display` gives the one-line message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Warning {
    /// The raw depth has no valid pixel (none finite, positive and inside the depth range): the
    /// completed depth is the network's guess from the RGB image alone, not a completion.
    NoValidDepth {
        /// Pixels of the frame.
        pixels: usize,
    },
    /// Output pixels that are not finite (NaN or ±inf); the EXR writer stores them as 0
    /// (no depth).
    NonFiniteOutput {
        /// How many.
        pixels: usize,
        /// Pixels of the frame.
        of: usize,
    },
    /// Weight tensors holding NaN or ±inf values: the network's output is not meaningful.
    NonFiniteWeights {
        /// Tensors with at least one such value.
        tensors: usize,
        /// Values in all of them.
        values: u64,
        /// The first such tensor, by name.
        first: String,
    },
    /// Weight tensors stored as float64 and rounded to the float32 the engine computes in.
    ConvertedWeights {
        /// How many tensors.
        tensors: usize,
        /// The stored type (`F64`).
        from: String,
        /// The first such tensor, by name.
        first: String,
    },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Warning::NoValidDepth { pixels } => write!(
                f,
                "the raw depth has no valid pixel (0 of {pixels} finite, positive and in the depth range): the output is guessed from the RGB image alone"
            ),
            Warning::NonFiniteOutput { pixels, of } => write!(
                f,
                "{pixels} of {of} output depths are not finite (NaN or inf) and are written as 0 (no depth)"
            ),
            Warning::NonFiniteWeights {
                tensors,
                values,
                first,
            } => write!(
                f,
                "{values} weight values in {tensors} tensors are NaN or inf (first: {first}); the output is not meaningful"
            ),
            Warning::ConvertedWeights {
                tensors,
                from,
                first,
            } => write!(
                f,
                "{tensors} weight tensors are stored as {from} and were rounded to f32 (first: {first})"
            ),
        }
    }
}
