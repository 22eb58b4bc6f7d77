//! Maps moved from buffers into textures ([`Layout::Texture`]), for kernels that read them with
//! texel fetches: see `shaders/texels.wgsl`.

use crate::error::{Error, Result};
use crate::graph::{grid, groups, Dispatch, Graph, Layout, TensorId};
use crate::shader::{Defines, KernelInterface, KernelKey, KernelVariant};
use bytemuck::{Pod, Zeroable};

/// The uniform block of `shaders/texels.wgsl` (`Params`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct TexelsParams {
    /// Pixels.
    pub npix: u32,
    /// The map's width.
    pub w: u32,
    /// Pixel stride of the source, in vec4s.
    pub x_stride: u32,
    /// The first channel moved, in vec4s.
    pub x_off: u32,
    /// Layers of the texture (channels / 4).
    pub layers: u32,
    /// Keeps the block a multiple of 16 bytes.
    pub _pad: [u32; 3],
}

/// The bindings of `shaders/texels.wgsl`.
pub mod slot {
    use crate::shader::Slot;
    /// The channels-last source map.
    pub const X: Slot = Slot::read(1);
    /// The texture-held copy.
    pub const OUT: Slot = Slot::write_texels(5);
}

fn kernel() -> KernelKey {
    KernelKey::new("texels", Defines::new())
}

/// Every variant, for validation.
pub fn variants() -> Vec<KernelVariant> {
    vec![KernelVariant {
        key: kernel(),
        interface: KernelInterface::new::<TexelsParams>(&[slot::X, slot::OUT]),
    }]
}

/// Channels `off .. off + count` of the map `x` `[H, W, C]` as a texture-held tensor
/// `[H, W, count]`; `C`, `off` and `count` must be multiples of 4.
///
/// ```
/// use dcirnet::graph::Graph;
/// use dcirnet::ops::texels;
/// use dcirnet::KernelProfile;
/// let mut g = Graph::new(KernelProfile::Cpu);
/// let x = g.input("x", &[6, 5, 16]);
/// let t = texels::to_texels(&mut g, x, (4, 8), "x.texels").unwrap();
/// assert_eq!(g.shape(t), [6, 5, 8]);
/// assert!(g.info(t).in_texture());
/// assert!(texels::to_texels(&mut g, x, (2, 8), "bad").is_err());
/// ```
pub fn to_texels(
    g: &mut Graph,
    x: TensorId,
    (off, count): (usize, usize),
    label: &str,
) -> Result<TensorId> {
    let (h, w, c) = g.hwc(x, label)?;
    if c % 4 != 0 || off % 4 != 0 || count % 4 != 0 || count == 0 || off + count > c {
        return Err(Error::Shape(format!(
            "{label}: channels {off}..{} of '{}' ({c} channels) are not whole quads of it",
            off + count,
            g.info(x).name
        )));
    }
    let out = g.tensor(label, &[h, w, count], Layout::Texture);
    let npix = h * w;
    let d = Dispatch::new(kernel(), grid(groups(npix * count / 4, 256)))
        .params(&TexelsParams {
            npix: npix as u32,
            w: w as u32,
            x_stride: (c / 4) as u32,
            x_off: (off / 4) as u32,
            layers: (count / 4) as u32,
            _pad: [0; 3],
        })
        .bind(slot::X, x)
        .bind(slot::OUT, out);
    g.push(label, vec![d], 0);
    Ok(out)
}
