//! The kernels, one Rust file per kernel family (and one WGSL file per family and profile in
//! `shaders/`). Each op function adds a node to a [`Graph`](crate::graph::Graph) and returns the
//! tensor it writes; each family lists its shader variants for validation, each with the
//! interface (uniform struct, named binding slots) its op dispatches it with.

pub mod attention;
pub mod conv;
pub mod cspn;
pub mod depthwise;
pub mod elementwise;
pub mod fusion_gate;
pub mod gemm;
pub mod layernorm;
pub mod pixel;
pub mod prepare_input;
pub mod resize;
pub mod space_to_depth;
pub mod texels;

use crate::context::KernelProfile;
use crate::shader::KernelVariant;

/// Every shader variant that the ops can ask for, for both profiles, with its interface: the
/// naga test validates each one and compares its interface with the WGSL's.
pub fn all_variants() -> Vec<KernelVariant> {
    let mut v = Vec::new();
    for profile in KernelProfile::ALL {
        v.extend(gemm::variants(profile));
        v.extend(layernorm::variants(profile));
    }
    v.extend(elementwise::variants());
    v.extend(attention::variants());
    v.extend(space_to_depth::variants());
    v.extend(prepare_input::variants());
    v.extend(resize::variants());
    v.extend(depthwise::variants());
    v.extend(fusion_gate::variants());
    v.extend(pixel::variants());
    v.extend(cspn::variants());
    v.extend(texels::variants());
    v
}
