//! # dcirnet
//!
//! DCIRNet depth completion for transparent and reflective objects, run on any GPU through
//! wgpu and WGSL compute shaders.
//!
//! The crate is layered as the network is run:
//! - [`context`]: adapter and device, the kernel profile, the pipeline cache;
//! - [`shader`]: WGSL sources, snippets and variants (validated by naga);
//! - [`graph`]: tensors, nodes, the memory plan and the recordable [`graph::PreparedGraph`];
//! - [`ops`]: the kernels, one family per file; `cpu`: their CPU oracles (feature `testing`);
//! - [`io`]: depth maps, images, resizes, previews, point clouds, atomic writes;
//! - [`eval`]: the DREDS and TransCG metrics and dataset readers;
//! - [`warning`]: what a result carries when its input was degenerate;
//! - `testing`: the mutation fuzzer of the loaders (for the test suite and `cargo xtask fuzz`;
//!   feature `testing`, as are `cpu` and `eval::fixtures`).
//!
//! Features: `cli` (default) builds the `dcirnet` command and its dependencies (clap,
//! indicatif, tokio, axum); a host embedding the library sets `default-features = false`.

pub mod completer;
pub mod context;
#[cfg(any(test, feature = "testing"))]
pub mod cpu;
pub mod error;
pub mod eval;
pub mod graph;
pub mod io;
pub mod model;
pub mod net_size;
pub mod ops;
pub mod shader;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod warning;

pub use completer::{CompleterOptions, Completion, DepthCompleter, FrameInput};
pub use context::{ContextOptions, GpuContext, KernelProfile};
pub use error::{Error, Result};
pub use model::{DcirConfig, DcirNet};
pub use net_size::{NetSizeSource, SizeReduction};
pub use warning::Warning;
pub use wgpu;
