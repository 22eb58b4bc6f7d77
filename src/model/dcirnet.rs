//! The whole network (architecture §3, Fig. 2): two Swin branches, a fusion module per stage,
//! the UPerNet decoder and the CSPN++ refinement.

use super::backbone::swin_branch;
use super::config::DcirConfig;
use super::decoder::{decoder, CatMode};
use super::refinement::refinement;
use super::{fusion::fusion, schema, WeightStore};
use crate::error::{Error, Result};
use crate::graph::{Graph, Layout, TensorId};
use std::path::Path;
use std::sync::Arc;

/// A loaded DCIRNet: its configuration and its checked weights (packed for the GPU on first use
/// and shared by every graph built from it).
///
/// ```no_run
/// # fn main() -> dcirnet::Result<()> {
/// let net = dcirnet::DcirNet::open(std::path::Path::new("assets/dcirnet-tiny.safetensors"))?;
/// println!("{} stages, decoder width {}", net.config().num_stages(), net.config().decoder_channels);
/// # Ok(()) }
/// ```
#[derive(Clone)]
pub struct DcirNet {
    store: Arc<WeightStore>,
    cfg: DcirConfig,
    default_net_size: Option<(usize, usize)>,
}

/// The tensors of one forward pass at the network size (all channels-last).
#[derive(Clone, Debug)]
pub struct NetTensors {
    /// Refined depth D_ref `[H, W, 1]`, metres: the output.
    pub d_ref: TensorId,
    /// Coarse depth D0 `[H, W, 1]`.
    pub d0: TensorId,
    /// Step weights α `[H, W, 3]` (t = 0, T/2, T).
    pub alpha: TensorId,
    /// Kernel weights β `[H, W, 3]` (k = 3, 5, 7).
    pub beta: TensorId,
    /// Confidence φ `[H, W, 3]`.
    pub phi: TensorId,
    /// F_rgb^i and F_dep^i, `[h_i, w_i, C_i]`.
    pub features: Vec<(TensorId, TensorId)>,
    /// The fused features P_i.
    pub fused: Vec<TensorId>,
    /// The decoder features F_dec `[H/4, W/4, channels]`.
    pub f_dec: TensorId,
}

impl DcirNet {
    /// Reads a weights file whose metadata carries the configuration (README: weights format) and
    /// checks every tensor's name and shape.
    pub fn open(path: &Path) -> Result<Self> {
        Self::from_store(WeightStore::open(path)?)
    }

    /// A network from a parsed weights file (configuration from its metadata).
    pub fn from_store(store: WeightStore) -> Result<Self> {
        let cfg = store.config()?;
        Self::with_config(store, cfg)
    }

    /// A network from weights and an explicit configuration.
    pub fn with_config(store: WeightStore, cfg: DcirConfig) -> Result<Self> {
        cfg.validate()?;
        store.check(&schema::model(&cfg), &schema::is_ignored_buffer)?;
        let default_net_size = store.net_size()?;
        Ok(DcirNet {
            store: Arc::new(store),
            cfg,
            default_net_size,
        })
    }

    /// The size (height, width) the model was trained at, from its weights' `dcirnet.net_size`
    /// metadata: what a [`crate::DepthCompleter`] runs it at when
    /// [`crate::CompleterOptions::net_size`] is `None` (frames are resampled to it and the
    /// result back). `None` for weights that do not say: the completer then runs at the frame's
    /// size. The bundled model says 240×320.
    pub fn default_net_size(&self) -> Option<(usize, usize)> {
        self.default_net_size
    }

    /// The configuration.
    pub fn config(&self) -> &DcirConfig {
        &self.cfg
    }

    /// The weights.
    pub fn weights(&self) -> &WeightStore {
        &self.store
    }

    /// Adds the network to `g`: `rgb` `[H, W, 3]` in [0, 1] and `depth` `[H, W, 1]` metres
    /// (invalid = 0), at the network size `(H, W)`.
    pub fn build(
        &self,
        g: &mut Graph,
        rgb: TensorId,
        depth: TensorId,
        (h, w): (usize, usize),
    ) -> Result<NetTensors> {
        if h == 0 || w == 0 {
            return Err(Error::Shape(format!("network size {h}x{w} is empty")));
        }
        let (store, cfg) = (&*self.store, &self.cfg);
        let fr = swin_branch(g, store, cfg, "backbone_rgb_branch", rgb, (h, w))?;
        let fd = swin_branch(g, store, cfg, "backbone_xyz_branch", depth, (h, w))?;
        let mut features = Vec::new();
        let mut fused = Vec::new();
        for (i, (r, d)) in fr.iter().zip(&fd).enumerate() {
            for f in [r, d] {
                g.reshape(f.tensor, &[f.h, f.w, f.c], Layout::Hwc)?;
            }
            features.push((r.tensor, d.tensor));
            fused.push(fusion(g, store, cfg, i, r.tensor, d.tensor)?);
        }
        let dec = decoder(g, store, cfg, &fused, (h, w), CatMode::Auto)?;
        let refined = refinement(g, store, cfg, dec.f_dec, rgb, depth, dec.d0)?;
        Ok(NetTensors {
            d_ref: refined.d_ref,
            d0: dec.d0,
            alpha: refined.alpha,
            beta: refined.beta,
            phi: refined.phi,
            features,
            fused,
            f_dec: dec.f_dec,
        })
    }
}
