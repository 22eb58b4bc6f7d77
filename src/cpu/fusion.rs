//! Reference spatial gating of the cross-modal fusion module (eqs. 1-4), unfolded (conv,
//! BatchNorm, SiLU as PyTorch runs them), in f64 (docs/design.md#cross-modal-fusion).

use super::conv::{conv2d, Conv, Map};
use crate::ops::fusion_gate::{Gate, Mode};

/// The eight CBS layers of one fusion stage's gating, in PyTorch form (act = SiLU).
pub struct GateLayers<'a> {
    /// proj_rgb, ms_rgb_3, ms_rgb_7.
    pub rgb: [Conv<'a>; 3],
    /// proj_depth, ms_depth_3, ms_depth_7.
    pub depth: [Conv<'a>; 3],
    /// mix_rgb, mix_depth (2→1, 5×5).
    pub mix: [Conv<'a>; 2],
}

fn gate_map(v: &[f64], gate: Gate) -> Vec<f64> {
    match gate {
        Gate::Sigmoid => v.iter().map(|x| 1.0 / (1.0 + (-x).exp())).collect(),
        Gate::Softmax => {
            let m = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let s: f64 = v.iter().map(|x| (x - m).exp()).sum();
            v.iter().map(|x| (x - m).exp() / s).collect()
        }
    }
}

/// `(X, A_rgb, A_dep)` for R, D of `[h, w, C]`: X = cat[R·Ad, D·Ar] or R·Ad + D·Ar.
pub fn spatial_gating(
    r: &Map,
    d: &Map,
    l: &GateLayers,
    gate: Gate,
    mode: Mode,
) -> (Map, Vec<f64>, Vec<f64>) {
    let f64s = |m: &Map| m.data.iter().map(|&v| v as f64).collect::<Vec<f64>>();
    let [pr, r3, r7] = [0, 1, 2].map(|i| conv2d(r, &l.rgb[i], None));
    let [pd, d3, d7] = [0, 1, 2].map(|i| conv2d(d, &l.depth[i], None));
    let wr = f64s(&conv2d(&super::conv::concat(&[&r3, &r7]), &l.mix[0], None));
    let wd = f64s(&conv2d(&super::conv::concat(&[&d3, &d7]), &l.mix[1], None));
    let wf: Vec<f64> = f64s(&pr)
        .iter()
        .zip(f64s(&pd))
        .map(|(a, b)| a + b)
        .collect();
    let g = gate_map(&wf, gate);
    let ar = gate_map(
        &wr.iter().zip(&g).map(|(a, b)| a + b).collect::<Vec<_>>(),
        gate,
    );
    let ad = gate_map(
        &wd.iter().zip(&g).map(|(a, b)| a + b).collect::<Vec<_>>(),
        gate,
    );
    let c = r.c;
    let xc = if mode == Mode::Concat { 2 * c } else { c };
    let mut x = vec![0.0f32; r.h * r.w * xc];
    for p in 0..r.h * r.w {
        for ch in 0..c {
            let rv = r.data[p * c + ch] as f64 * ad[p];
            let dv = d.data[p * c + ch] as f64 * ar[p];
            match mode {
                Mode::Concat => {
                    x[p * xc + ch] = rv as f32;
                    x[p * xc + c + ch] = dv as f32;
                }
                Mode::Sum => x[p * xc + ch] = (rv + dv) as f32,
            }
        }
    }
    (Map::new(r.h, r.w, xc, x), ar, ad)
}
