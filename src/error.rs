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
    /// A kernel needs more of a per-kernel resource than the device grants (a browser gives
    /// WebGPU's defaults unless asked for more).
    #[error("kernel {kernel} needs {needs} for {limit_name}, over the device's limit of {limit}")]
    KernelOverLimit {
        kernel: String,
        limit_name: &'static str,
        needs: u32,
        limit: u32,
    },
    /// Data handed to the graph does not match the tensor it is meant for.
    #[error("tensor '{name}': {reason}")]
    Tensor { name: String, reason: String },
    /// A shape that the network or a function cannot work with (mismatched sizes, empty maps).
    #[error("invalid shape: {0}")]
    Shape(String),
    /// A function or command-line argument outside what it accepts (a negative tolerance, a
    /// zero limit, a depth scale that is not a positive number).
    #[error("invalid argument {name}: {reason}")]
    Argument {
        /// The argument, as the caller knows it (`--tol`, `units_per_metre`).
        name: String,
        /// What is wrong and what is accepted.
        reason: String,
    },
    /// A network configuration that dcirnet refuses: a value outside its allowed range,
    /// inconsistent lists, malformed JSON (then `source` holds the parser's error), or a preset
    /// name that does not exist.
    #[error("{}configuration: {reason}", origin.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    Config {
        /// The weights file it came from, when there is one.
        origin: Option<PathBuf>,
        /// The value, its allowed range and what it was.
        reason: String,
        /// The JSON parser's error, for malformed JSON.
        #[source]
        source: Option<serde_json::Error>,
    },
    /// An environment variable whose value dcirnet cannot use.
    #[error("environment variable {name}='{value}': {reason}")]
    Environment {
        /// The variable (`WGPU_BACKEND`, `DCIRNET_PROFILE`).
        name: &'static str,
        /// Its value.
        value: String,
        /// What is wrong and what is accepted.
        reason: String,
    },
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

    /// An [`Error::Argument`]: the argument's name and what is wrong with it.
    pub fn argument(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Argument {
            name: name.into(),
            reason: reason.into(),
        }
    }

    /// An [`Error::Config`] with no file and no underlying cause.
    pub fn config(reason: impl Into<String>) -> Self {
        Error::Config {
            origin: None,
            reason: reason.into(),
            source: None,
        }
    }

    /// This error and its chain of causes, `: `-separated, on one line (what the command line
    /// prints).
    pub fn one_line(&self) -> String {
        let mut msg = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            msg.push_str(": ");
            msg.push_str(&c.to_string());
            cause = c.source();
        }
        msg.replace(['\n', '\r'], " ")
    }
}
