//! Tensors of a graph: shape, element type, layout and role.

use std::sync::Arc;

/// Handle of a tensor inside one [`Graph`](super::Graph).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TensorId(pub(crate) usize);

impl TensorId {
    /// The index of the tensor in its graph.
    pub fn index(self) -> usize {
        self.0
    }
}

/// Element type in device memory. The engine computes in f32 throughout, as the CSPN++
/// refinement must (docs/design.md#numerical-conventions); with
/// [f16 storage](super::Graph::set_f16_storage) GEMM weights and some activations are stored as
/// f16 and widened as they are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DType {
    /// 32-bit float.
    F32,
    /// 16-bit float (IEEE binary16): weights are uploaded rounded to nearest even, kernels round
    /// what they store.
    F16,
}

impl DType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F32 => 4,
            DType::F16 => 2,
        }
    }
}

/// How the elements of a tensor are laid out. Every layout but [`Layout::Texture`] is a buffer,
/// dense and row-major over its shape; the variant says what the axes mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layout {
    /// A matrix or plain array: `[rows, cols]` or any shape.
    RowMajor,
    /// A feature map, channels last: `[H, W, C]` (tokens of a Swin stage are `[h·w, C]` in this order).
    Hwc,
    /// A weight re-laid out for the kernel that reads it (e.g. `[K, N]` for GEMM).
    Packed,
    /// Held in an rgba32float 2-D array texture ([`TensorInfo::texels`]): an intermediate
    /// feature map `[H, W, C]`, C a multiple of 4, as W × H texels and C/4 layers (channels
    /// `4l..4l + 4` in layer `l`), or a packed GEMM weight `[K, N]`, N a multiple of 4, as N/4
    /// texels a row and [`B_LAYER_ROWS`] rows a layer (columns `4q..4q + 4` of row `k` at texel
    /// `(q, k mod B_LAYER_ROWS)` of layer `k / B_LAYER_ROWS`). Kernels bind it as a texture or a
    /// storage texture, never as a buffer: on CPU adapters a texel fetch costs lavapipe less
    /// than a storage-buffer read, which it makes one lane at a time (notes/thin-layers.md).
    /// Never in the memory plan's shared slots.
    Texture,
}

/// Rows of a texture-held GEMM weight per texture layer (`B_LAYER_ROWS` in
/// `shaders/shared/operands.wgsl`): within the `max_texture_dimension_2d` of wgpu's downlevel
/// limits (2048) and WebGPU's (8192), and a power of two so that the shader splits a row index
/// with a mask and a shift.
pub const B_LAYER_ROWS: usize = 2048;

/// What a tensor is for; decides where its memory comes from.
#[derive(Clone, Debug)]
pub enum TensorKind {
    /// Written by the host before each run.
    Input,
    /// Constant data, uploaded once when the graph is prepared.
    Weight(Arc<Vec<f32>>),
    /// Produced and consumed inside the graph; its buffer is shared with others by liveness.
    Intermediate,
}

/// Everything the graph knows about one tensor.
#[derive(Clone, Debug)]
pub struct TensorInfo {
    /// A name for errors and reports.
    pub name: String,
    /// Shape, outermost first.
    pub shape: Vec<usize>,
    /// Element type.
    pub dtype: DType,
    /// Meaning of the axes.
    pub layout: Layout,
    /// Role.
    pub kind: TensorKind,
    /// Read back by the host after a run (gets a buffer of its own).
    pub is_output: bool,
}

impl TensorInfo {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// Whether the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Size in bytes.
    pub fn bytes(&self) -> u64 {
        (self.len() * self.dtype.size()) as u64
    }
    /// Whether the tensor lives in a texture ([`Layout::Texture`]).
    pub fn in_texture(&self) -> bool {
        self.layout == Layout::Texture
    }
    /// The texture of a texture-held tensor, `[width, height, layers]`: `None` for any other
    /// tensor, and for one that is neither an intermediate `[H, W, C]` with C a multiple of 4
    /// nor a weight `[K, N]` with N a multiple of 4 ([`Layout::Texture`]).
    pub fn texels(&self) -> Option<[usize; 3]> {
        if !self.in_texture() {
            return None;
        }
        match (&self.kind, &self.shape[..]) {
            (TensorKind::Intermediate, &[h, w, c]) if c % 4 == 0 => Some([w, h, c / 4]),
            (TensorKind::Weight(_), &[k, n]) if n % 4 == 0 && k > 0 => {
                Some([n / 4, k.min(B_LAYER_ROWS), k.div_ceil(B_LAYER_ROWS)])
            }
            _ => None,
        }
    }
}
