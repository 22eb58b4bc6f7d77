//! Scoped weight names, in the manner of candle's `VarBuilder::pp`: each module declares its
//! tensors once, as a path under its parent's (`backbone_rgb_branch` → `layers.0` → `blocks.1`
//! → `attn.qkv`) with a shape. The builders read the tensors their declarations name, and
//! [`super::schema`] lists the same declarations, recorded ([`WeightPath::recording`]), so the
//! names and shapes a weights file must hold are written in one place.

use super::schema::Schema;
use super::WeightStore;
use crate::error::Result;
use std::cell::RefCell;
use std::fmt::Display;

/// A path in the state dict; [`WeightPath::pp`] descends, the layer methods declare tensors.
#[derive(Clone, Debug)]
pub struct WeightPath<'a> {
    path: String,
    schema: Option<&'a RefCell<Schema>>,
}

/// One declared tensor: its state-dict name and shape.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    /// The full state-dict name, e.g. `refine.neck_fuse.conv.weight`.
    pub name: String,
    /// Its shape.
    pub shape: Vec<usize>,
}

impl TensorSpec {
    /// The tensor from `store` as f32, its shape checked.
    pub fn read(&self, store: &WeightStore) -> Result<Vec<f32>> {
        store.get(&self.name, &self.shape)
    }
}

/// `nn.Linear(k, n)`: `weight` `[n, k]` and, when it has one, `bias` `[n]`.
#[derive(Clone, Debug)]
pub struct LinearSpec {
    /// The layer's path (its node label and packing key).
    pub name: String,
    /// Outputs.
    pub n: usize,
    /// Inputs.
    pub k: usize,
    /// `weight`.
    pub weight: TensorSpec,
    /// `bias`, if the layer has one.
    pub bias: Option<TensorSpec>,
}

/// `nn.LayerNorm(c)`: `weight` (γ) and `bias` (β), `[c]` each.
#[derive(Clone, Debug)]
pub struct LayerNormSpec {
    /// The layer's path.
    pub name: String,
    /// Channels.
    pub c: usize,
    /// `weight` (γ).
    pub weight: TensorSpec,
    /// `bias` (β).
    pub bias: TensorSpec,
}

/// `nn.BatchNorm2d(c)` in inference form: affine and running statistics, `[c]` each.
#[derive(Clone, Debug)]
pub struct BatchNormSpec {
    /// `weight` (γ).
    pub weight: TensorSpec,
    /// `bias` (β).
    pub bias: TensorSpec,
    /// `running_mean`.
    pub running_mean: TensorSpec,
    /// `running_var`.
    pub running_var: TensorSpec,
}

/// An `nn.Conv2d` with an optional bias, optionally followed by a BatchNorm2d to fold.
#[derive(Clone, Debug)]
pub struct ConvLayer {
    /// The module's path: `X` for a ConvModule `X.conv` + `X.bn`, else the Conv2d's own.
    pub module: String,
    /// The Conv2d's path, e.g. `decode_head_depth_restoration.fpn_convs.0.conv` (its node label
    /// and packing key).
    pub name: String,
    /// `[cout, cin, kh, kw]` (cin per group).
    pub shape: [usize; 4],
    /// `weight`.
    pub weight: TensorSpec,
    /// `bias`, if the Conv2d has one.
    pub bias: Option<TensorSpec>,
    /// The BatchNorm2d after it, e.g. `decode_head_depth_restoration.fpn_convs.0.bn`.
    pub bn: Option<BatchNormSpec>,
}

impl ConvLayer {
    /// Whether the folded layer has a bias (its own, or the BatchNorm's shift).
    pub fn has_bias(&self) -> bool {
        self.bias.is_some() || self.bn.is_some()
    }
}

impl WeightPath<'static> {
    /// The path `root` (empty for the state dict's top), declaring without recording.
    pub fn new(root: impl Display) -> Self {
        WeightPath {
            path: root.to_string(),
            schema: None,
        }
    }
}

impl<'a> WeightPath<'a> {
    /// The path `root`, recording every tensor declared under it into `schema`.
    pub fn recording(root: impl Display, schema: &'a RefCell<Schema>) -> Self {
        WeightPath {
            path: root.to_string(),
            schema: Some(schema),
        }
    }

    /// The path one level down: `self.name`.
    pub fn pp(&self, name: impl Display) -> Self {
        WeightPath {
            path: self.join(name),
            schema: self.schema,
        }
    }

    /// The path as a string (a module's node label or stage).
    pub fn path(&self) -> &str {
        &self.path
    }

    fn join(&self, name: impl Display) -> String {
        if self.path.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.path)
        }
    }

    /// Declares the tensor `name` of `shape` under this path.
    pub fn tensor(&self, name: &str, shape: &[usize]) -> TensorSpec {
        let spec = TensorSpec {
            name: self.join(name),
            shape: shape.to_vec(),
        };
        if let Some(schema) = self.schema {
            schema
                .borrow_mut()
                .insert(spec.name.clone(), spec.shape.clone());
        }
        spec
    }

    /// Declares `nn.Linear(k, n)` at this path.
    pub fn linear(&self, n: usize, k: usize, bias: bool) -> LinearSpec {
        LinearSpec {
            name: self.path.clone(),
            n,
            k,
            weight: self.tensor("weight", &[n, k]),
            bias: bias.then(|| self.tensor("bias", &[n])),
        }
    }

    /// Declares `nn.LayerNorm(c)` at this path.
    pub fn layer_norm(&self, c: usize) -> LayerNormSpec {
        LayerNormSpec {
            name: self.path.clone(),
            c,
            weight: self.tensor("weight", &[c]),
            bias: self.tensor("bias", &[c]),
        }
    }

    /// Declares `nn.BatchNorm2d(c)` at this path.
    pub fn batch_norm(&self, c: usize) -> BatchNormSpec {
        BatchNormSpec {
            weight: self.tensor("weight", &[c]),
            bias: self.tensor("bias", &[c]),
            running_mean: self.tensor("running_mean", &[c]),
            running_var: self.tensor("running_var", &[c]),
        }
    }

    /// Declares `nn.Conv2d(cin, cout, k)` at this path.
    pub fn conv(&self, cout: usize, cin: usize, k: usize, bias: bool) -> ConvLayer {
        self.conv_shaped([cout, cin, k, k], bias)
    }

    /// Declares a depthwise `nn.Conv2d(c, c, k, groups=c)` with a bias at this path.
    pub fn depthwise(&self, c: usize, k: usize) -> ConvLayer {
        self.conv_shaped([c, 1, k, k], true)
    }

    fn conv_shaped(&self, shape: [usize; 4], bias: bool) -> ConvLayer {
        ConvLayer {
            module: self.path.clone(),
            name: self.path.clone(),
            shape,
            weight: self.tensor("weight", &shape),
            bias: bias.then(|| self.tensor("bias", &[shape[0]])),
            bn: None,
        }
    }

    /// Declares `conv` (Conv2d without bias) followed by `bn` at this path: ultralytics' CBS
    /// and mmseg's ConvModule.
    pub fn conv_bn(&self, cout: usize, cin: usize, k: usize) -> ConvLayer {
        ConvLayer {
            module: self.path.clone(),
            bn: Some(self.pp("bn").batch_norm(cout)),
            ..self.pp("conv").conv(cout, cin, k, false)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_nest_and_recording_keeps_every_declared_tensor() {
        let schema = RefCell::new(Schema::new());
        let root = WeightPath::recording("decode_head", &schema);
        let l = root.pp("fpn_convs").pp(2).conv_bn(8, 4, 3);
        assert_eq!(l.module, "decode_head.fpn_convs.2");
        assert_eq!(l.name, "decode_head.fpn_convs.2.conv");
        assert_eq!(l.weight.name, "decode_head.fpn_convs.2.conv.weight");
        assert_eq!(l.shape, [8, 4, 3, 3]);
        assert!(l.bias.is_none() && l.has_bias());
        let names: Vec<String> = schema.borrow().keys().cloned().collect();
        assert_eq!(
            names,
            [
                "decode_head.fpn_convs.2.bn.bias",
                "decode_head.fpn_convs.2.bn.running_mean",
                "decode_head.fpn_convs.2.bn.running_var",
                "decode_head.fpn_convs.2.bn.weight",
                "decode_head.fpn_convs.2.conv.weight",
            ]
        );
        // A path that does not record declares the same names and records nothing.
        let plain = WeightPath::new("decode_head")
            .pp("fpn_convs")
            .pp(2)
            .conv_bn(8, 4, 3);
        assert_eq!(plain.weight, l.weight);
        assert_eq!(schema.borrow().len(), 5);
        assert_eq!(WeightPath::new("").pp("norm0").path(), "norm0");
    }
}
