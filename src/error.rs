//! The one error type of the library: every failure a user can cause or meet is a value here,
//! never a panic.

use std::path::PathBuf;

/// Everything that can go wrong in dcirnet.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No GPU adapter matched the request.
    #[error("{0}")]
    NoAdapter(String),
    /// The adapter refused to create a device.
    #[error("could not create a GPU device on '{adapter}': {reason}")]
    DeviceRequest { adapter: String, reason: String },
    /// The device lacks a feature or limit that dcirnet needs.
    #[error("the GPU device lacks what dcirnet needs: {0}")]
    MissingCapability(String),
    /// A shader failed to preprocess or validate.
    #[error("shader '{shader}': {reason}")]
    Shader { shader: String, reason: String },
    /// wgpu reported a validation or out-of-memory error.
    #[error("GPU error while {action}: {reason}")]
    Gpu { action: String, reason: String },
    /// A tensor would exceed what the device can bind or allocate.
    #[error("tensor '{name}' needs {bytes} bytes, over the device's {limit_name} of {limit} bytes; run the network at a smaller size (--size H W; CompleterOptions::net_size in the library)")]
    TensorTooLarge {
        name: String,
        bytes: u64,
        limit_name: &'static str,
        limit: u64,
    },
    /// A dispatch would exceed the device's workgroup-count limit.
    #[error("kernel '{label}' needs {groups} workgroups in one dimension, over the device's limit of {limit}; run the network at a smaller size (--size H W; CompleterOptions::net_size in the library)")]
    TooManyWorkgroups {
        label: String,
        groups: u32,
        limit: u32,
    },
    /// Data handed to the graph does not match the tensor it is meant for.
    #[error("tensor '{name}': {reason}")]
    Tensor { name: String, reason: String },
    /// A shape or configuration that the network cannot run with.
    #[error("invalid shape: {0}")]
    Shape(String),
    /// A file could not be read or written.
    #[error("{}: {reason}", path.display())]
    File { path: PathBuf, reason: String },
}

/// Shorthand for results with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::File`]: `path` and what is wrong with it (one line, no trailing period).
    pub fn file(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::File {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
