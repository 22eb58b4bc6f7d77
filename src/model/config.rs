//! The network's configuration: widths, depths and the choices the paper leaves open. Stored as
//! JSON in a weights file's safetensors metadata under `dcirnet.config` (README: weights format).

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// The safetensors metadata value of `format` for dcirnet weights.
pub const FORMAT: &str = "dcirnet/1";
/// The metadata key holding the configuration JSON.
pub const CONFIG_KEY: &str = "dcirnet.config";
/// The metadata key holding the size the model was trained at, which it runs at unless told
/// otherwise: JSON `{"height":H,"width":W}` (optional; README: weights format).
pub const NET_SIZE_KEY: &str = "dcirnet.net_size";
/// The largest side a weights file may claim in `dcirnet.net_size`.
pub const MAX_NET_SIDE: usize = 8192;

/// How the fusion module turns its one-channel weight maps into gates (§15 D7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FusionGate {
    /// `sigmoid(x)`: DEYOLO's DEPA, the default reading.
    Sigmoid,
    /// A softmax over the h·w positions of each map: the paper's literal wording.
    Softmax,
}

/// What the fusion module's ChannelEmbed reads (§15 D9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FusionMode {
    /// `cat[R', D']` (2C channels) with a 1×1 residual projection: CMX's form, the default.
    Concat,
    /// `R' + D'` (C channels) with an identity skip: the fallback variant.
    Sum,
}

/// The DCIRNet configuration. Field names are the JSON keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DcirConfig {
    /// Channels of Swin stage 0 (C0); stage i has C0·2^i.
    pub embed_dim: usize,
    /// Blocks per Swin stage.
    pub depths: Vec<usize>,
    /// Attention heads per Swin stage.
    pub num_heads: Vec<usize>,
    /// Attention window (7).
    pub window_size: usize,
    /// Shift of the odd blocks (3).
    pub shift_size: usize,
    /// MLP hidden width as a multiple of C (4).
    pub mlp_ratio: usize,
    /// Patch size of the embedding (4).
    pub patch_size: usize,
    /// Input channels of each branch's patch embedding (3).
    pub in_chans: usize,
    /// UPerNet width (512 paper, 64 tiny).
    pub decoder_channels: usize,
    /// PPM pool scales (1, 2, 3, 6).
    pub pool_scales: Vec<usize>,
    /// Refinement width Cr (32 paper, 16 tiny).
    pub refine_channels: usize,
    /// CSPN propagation steps T (12).
    pub cspn_steps: usize,
    /// CSPN kernel sizes (3, 5, 7).
    pub cspn_kernels: Vec<usize>,
    /// Fusion gate.
    pub fusion_gate: FusionGate,
    /// Fusion mode.
    pub fusion_mode: FusionMode,
}

impl DcirConfig {
    /// The paper's configuration: Swin-T (96; 2,2,6,2; 3,6,12,24), UPerNet 512, Cr 32.
    pub fn paper() -> Self {
        DcirConfig {
            embed_dim: 96,
            depths: vec![2, 2, 6, 2],
            num_heads: vec![3, 6, 12, 24],
            window_size: 7,
            shift_size: 3,
            mlp_ratio: 4,
            patch_size: 4,
            in_chans: 3,
            decoder_channels: 512,
            pool_scales: vec![1, 2, 3, 6],
            refine_channels: 32,
            cspn_steps: 12,
            cspn_kernels: vec![3, 5, 7],
            fusion_gate: FusionGate::Sigmoid,
            fusion_mode: FusionMode::Concat,
        }
    }

    /// The CPU-trainable configuration (§11): C0 32, depths 2,2,2,2, heads 1,2,4,8, decoder 64, Cr 16.
    pub fn tiny() -> Self {
        DcirConfig {
            embed_dim: 32,
            depths: vec![2, 2, 2, 2],
            num_heads: vec![1, 2, 4, 8],
            decoder_channels: 64,
            refine_channels: 16,
            ..Self::paper()
        }
    }

    /// Tiny widths with depths 1,1,2,1: for unit tests only.
    pub fn micro() -> Self {
        DcirConfig {
            depths: vec![1, 1, 2, 1],
            ..Self::tiny()
        }
    }

    /// A preset by name: `paper`, `tiny` or `micro`.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper()),
            "tiny" => Ok(Self::tiny()),
            "micro" => Ok(Self::micro()),
            other => Err(Error::Shape(format!(
                "unknown configuration preset '{other}' (paper, tiny, micro)"
            ))),
        }
    }

    /// Channels of stage `i`.
    pub fn stage_channels(&self, i: usize) -> usize {
        self.embed_dim << i
    }

    /// Number of Swin stages.
    pub fn num_stages(&self) -> usize {
        self.depths.len()
    }

    /// Checks the invariants the engine relies on.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Shape(format!("configuration: {m}")));
        if self.depths.is_empty() || self.depths.len() != self.num_heads.len() {
            return bad(format!(
                "{} depths but {} head counts",
                self.depths.len(),
                self.num_heads.len()
            ));
        }
        for (i, &h) in self.num_heads.iter().enumerate() {
            if h == 0 || !self.stage_channels(i).is_multiple_of(h) {
                return bad(format!(
                    "stage {i} has {} channels, not divisible by {h} heads",
                    self.stage_channels(i)
                ));
            }
        }
        if self.window_size != 7 {
            return bad(format!(
                "window_size {} (the engine's attention kernel is built for 7)",
                self.window_size
            ));
        }
        if self.shift_size >= self.window_size {
            return bad(format!(
                "shift_size {} must be below window_size",
                self.shift_size
            ));
        }
        if self.cspn_kernels.iter().any(|k| k % 2 == 0 || *k > 7) {
            return bad(format!(
                "cspn_kernels {:?} must be odd and at most 7",
                self.cspn_kernels
            ));
        }
        if self.patch_size == 0
            || self.embed_dim == 0
            || self.decoder_channels == 0
            || self.refine_channels == 0
        {
            return bad("widths must be positive".into());
        }
        Ok(())
    }

    /// Parses the metadata JSON.
    pub fn from_json(text: &str) -> Result<Self> {
        let c: DcirConfig = serde_json::from_str(text)
            .map_err(|e| Error::Shape(format!("configuration JSON: {e}")))?;
        c.validate()?;
        Ok(c)
    }

    /// The metadata JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a config always serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_matches_the_reference_schema() {
        let tiny = r#"{"embed_dim":32,"depths":[2,2,2,2],"num_heads":[1,2,4,8],"window_size":7,"shift_size":3,"mlp_ratio":4,"patch_size":4,"in_chans":3,"decoder_channels":64,"pool_scales":[1,2,3,6],"refine_channels":16,"cspn_steps":12,"cspn_kernels":[3,5,7],"fusion_gate":"sigmoid","fusion_mode":"concat"}"#;
        assert_eq!(DcirConfig::from_json(tiny).unwrap(), DcirConfig::tiny());
        assert_eq!(DcirConfig::tiny().to_json(), tiny);
        assert!(DcirConfig::from_json(&tiny.replace("sigmoid", "tanh")).is_err());
        assert!(DcirConfig::from_json(&tiny.replace("\"in_chans\":3,", "")).is_err());
    }
}
