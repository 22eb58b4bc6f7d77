//! The depth-completion metrics of the two evaluation protocols, each in an
//! **official** variant that reproduces the published code, quirks included, and a
//! **strict** variant beside it (docs/design.md#evaluation-protocols).
//!
//! All metrics are in metres, δ in percent; per image, then averaged over images.
//!
//! | | DREDS (SwinDRNet) | TransCG (`Masked*`) |
//! |---|---|---|
//! | region `M` | `GT > 0` (NaN/inf → 0) ∧ object mask, after the 224-rows × 126-cols nearest resample | `GT ≥ 0.01` ∧ `gt-mask ≠ 0` |
//! | RMSE | `sqrt(mean_M (g−p)²)` | same |
//! | REL | `mean_M |g−p| / g` | `mean_M |p−g| / (g + 1e-8)` |
//! | MAE | `mean_M |g−p|` | same |
//! | δ_x | `mean_M [max(g/p, p/g) < x]` | `mean_M [max(p/(g+1e-8), g/p) < x]` |
//! | official, empty `M` | image skipped | errors 0, δ 100 %, and the image counts |
//! | official, `p < 0` | passes every δ (both ratios negative); `p = +0` fails | same |
//! | official, NaN/inf anywhere in `p` | NaN propagates into the image's values and the average | errors 0 for that image (mask multiplies instead of selects, then non-finite → 0); δ as computed |
//! | strict | empty `M` skipped; `p ≤ 0` or non-finite fails δ; non-finite `p` inside `M` makes the errors non-finite (never hidden) | same |
//!
//! Per-pixel arithmetic is float32, as in the official PyTorch code (so `2.5/2 = 1.25` is not
//! `< 1.25`); sums are accumulated in float64.
//!
//! ```
//! use dcirnet::eval::metrics::{dreds_image_metrics, Variant};
//!
//! // GT 1, 2, 4 m; predictions 1.02, 2.5, 4 m (see the tests for the arithmetic).
//! let r = dreds_image_metrics(&[1.02, 2.5, 4.0], &[1.0, 2.0, 4.0], &[true; 3]);
//! let m = r.get(Variant::Official).unwrap();
//! assert!((m.mae - 0.52 / 3.0).abs() < 1e-6);
//! assert!((m.delta105 - 200.0 / 3.0).abs() < 1e-4);
//! ```

use serde::Serialize;

/// DREDS metric rows (the tensor height after SwinDRNet's `size=[224, 126]`).
pub const DREDS_METRIC_ROWS: usize = 224;
/// DREDS metric columns.
pub const DREDS_METRIC_COLS: usize = 126;
/// TransCG's valid-GT threshold (`zero_mask = GT ≥ 0.01`).
pub const TRANSCG_ZERO_THRESHOLD: f32 = 0.01;
/// TransCG's epsilon in REL and δ.
pub const TRANSCG_EPS: f32 = 1e-8;

/// Which protocol's formulas.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Protocol {
    /// SwinDRNet's `get_metrics_depth_restoration_inference` (docs/design.md#dreds).
    Dreds,
    /// TransCG's `Masked*` metrics (docs/design.md#transcg).
    TransCg,
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Protocol::Dreds => "DREDS",
            Protocol::TransCg => "TransCG",
        })
    }
}

/// Official (reproduces the published code) or strict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Variant {
    /// As the published code computes it, errata included.
    Official,
    /// Empty masks skipped, `p ≤ 0` and non-finite predictions fail.
    Strict,
}

/// One set of values: errors in metres, δ in percent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Root mean squared error.
    pub rmse: f64,
    /// Mean absolute relative error.
    pub rel: f64,
    /// Mean absolute error.
    pub mae: f64,
    /// % of pixels with `max(g/p, p/g) < 1.05`.
    pub delta105: f64,
    /// ... `< 1.10`.
    pub delta110: f64,
    /// ... `< 1.25`.
    pub delta125: f64,
}

impl Metrics {
    fn add(&mut self, o: &Metrics) {
        self.rmse += o.rmse;
        self.rel += o.rel;
        self.mae += o.mae;
        self.delta105 += o.delta105;
        self.delta110 += o.delta110;
        self.delta125 += o.delta125;
    }

    fn scaled(&self, s: f64) -> Metrics {
        Metrics {
            rmse: self.rmse * s,
            rel: self.rel * s,
            mae: self.mae * s,
            delta105: self.delta105 * s,
            delta110: self.delta110 * s,
            delta125: self.delta125 * s,
        }
    }

    /// The values in table order: RMSE, REL, MAE, δ1.05, δ1.10, δ1.25.
    pub fn as_array(&self) -> [f64; 6] {
        [
            self.rmse,
            self.rel,
            self.mae,
            self.delta105,
            self.delta110,
            self.delta125,
        ]
    }
}

/// The metrics of one image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageMetrics {
    /// `|M|`, the pixels evaluated.
    pub pixels: usize,
    /// Prediction pixels that are NaN or infinite, anywhere in the image.
    pub nonfinite: usize,
    /// The official values, `None` when the official code skips the image (DREDS, empty `M`).
    pub official: Option<Metrics>,
    /// The strict values, `None` when the image is skipped (empty `M`).
    pub strict: Option<Metrics>,
}

impl ImageMetrics {
    /// One variant's values.
    pub fn get(&self, v: Variant) -> Option<&Metrics> {
        match v {
            Variant::Official => self.official.as_ref(),
            Variant::Strict => self.strict.as_ref(),
        }
    }
}

const THRESHOLDS: [f32; 3] = [1.05, 1.10, 1.25];

/// `torch.max`/`torch.maximum` of two float32 values: NaN if either is NaN.
fn torch_max(a: f32, b: f32) -> f32 {
    if a.is_nan() || b.is_nan() {
        f32::NAN
    } else if a >= b {
        a
    } else {
        b
    }
}

fn nonfinite(pred: &[f32]) -> usize {
    pred.iter().filter(|p| !p.is_finite()).count()
}

/// Mean over the selected pixels, `(Σ sq, Σ rel, Σ abs, hits per δ)`, of selected pairs.
struct Sums {
    n: usize,
    sq: f64,
    rel: f64,
    abs: f64,
    hits: [usize; 3],
}

impl Sums {
    fn new() -> Self {
        Sums {
            n: 0,
            sq: 0.0,
            rel: 0.0,
            abs: 0.0,
            hits: [0; 3],
        }
    }

    fn metrics(&self) -> Metrics {
        let n = self.n as f64;
        let pct = |h: usize| h as f64 / n * 100.0;
        Metrics {
            rmse: (self.sq / n).sqrt(),
            rel: self.rel / n,
            mae: self.abs / n,
            delta105: pct(self.hits[0]),
            delta110: pct(self.hits[1]),
            delta125: pct(self.hits[2]),
        }
    }
}

/// The DREDS metrics of one image whose maps are already at the metric size (any size works;
/// see [`dreds_resample`]): `pred`, `gt` in metres and the object mask, all the same length.
///
/// # Panics
/// When the slices differ in length (callers check sizes and return errors first).
pub fn dreds_image_metrics(pred: &[f32], gt: &[f32], object_mask: &[bool]) -> ImageMetrics {
    assert!(
        pred.len() == gt.len() && gt.len() == object_mask.len(),
        "metric inputs differ in length"
    );
    let mut off = Sums::new();
    let mut strict = Sums::new();
    for i in 0..gt.len() {
        let g = if gt[i].is_finite() { gt[i] } else { 0.0 };
        if !(g > 0.0 && object_mask[i]) {
            continue;
        }
        let p = pred[i];
        let d = g - p;
        let sq = (d * d) as f64;
        let rel = (d.abs() / g) as f64;
        let abs = d.abs() as f64;
        let thr = torch_max(g / p, p / g);
        let p_ok = p.is_finite() && p > 0.0;
        for s in [&mut off, &mut strict] {
            s.n += 1;
            s.sq += sq;
            s.rel += rel;
            s.abs += abs;
        }
        for (k, &x) in THRESHOLDS.iter().enumerate() {
            let hit = thr < x;
            off.hits[k] += hit as usize;
            strict.hits[k] += (hit && p_ok) as usize;
        }
    }
    let n = off.n;
    ImageMetrics {
        pixels: n,
        nonfinite: nonfinite(pred),
        official: (n > 0).then(|| off.metrics()),
        strict: (n > 0).then(|| strict.metrics()),
    }
}

/// SwinDRNet's metric resample of a row-major `w×h` map: nearest to 224 rows × 126 columns
/// (`F.interpolate(x, size=[224, 126], mode='nearest')`; an axis quirk: the tensor's
/// rows are the first size, so a 224×224 prediction keeps every row and 126 of its columns).
pub fn dreds_resample<T: Copy>(data: &[T], w: usize, h: usize) -> Vec<T> {
    crate::io::resize::resize_nearest(data, w, h, 1, DREDS_METRIC_COLS, DREDS_METRIC_ROWS)
}

/// The DREDS metrics of one image at the network's size (`w×h`, 224×224 in the protocol):
/// prediction, GT and object mask resampled by [`dreds_resample`], then
/// [`dreds_image_metrics`].
pub fn dreds_image(
    pred: &[f32],
    gt: &[f32],
    object_mask: &[bool],
    w: usize,
    h: usize,
) -> ImageMetrics {
    dreds_image_metrics(
        &dreds_resample(pred, w, h),
        &dreds_resample(gt, w, h),
        &dreds_resample(object_mask, w, h),
    )
}

/// The TransCG `Masked*` metrics of one image (no resampling: the protocol evaluates at
/// the 240×320 inference size): `pred`, `gt` in metres (pre-processed: [0.3, 1.5] m, else 0)
/// and the transparent-object mask `gt_mask` (`depth{c}-gt-mask ≠ 0`).
///
/// # Panics
/// When the slices differ in length.
pub fn transcg_image_metrics(pred: &[f32], gt: &[f32], gt_mask: &[bool]) -> ImageMetrics {
    assert!(
        pred.len() == gt.len() && gt.len() == gt_mask.len(),
        "metric inputs differ in length"
    );
    // Official: every pixel contributes `term · mask` (so NaN·0 = NaN poisons the sum).
    let (mut sq, mut rel, mut abs) = (0.0f64, 0.0f64, 0.0f64);
    let mut off_hits = [0usize; 3];
    let mut strict = Sums::new();
    let mut n = 0usize;
    for i in 0..gt.len() {
        let (p, g) = (pred[i], gt[i]);
        let m = gt_mask[i] && g >= TRANSCG_ZERO_THRESHOLD;
        let mf = if m { 1.0f32 } else { 0.0 };
        let d = p - g;
        let t_sq = d * d;
        let t_rel = d.abs() / (g + TRANSCG_EPS);
        let t_abs = d.abs();
        sq += (t_sq * mf) as f64;
        rel += (t_rel * mf) as f64;
        abs += (t_abs * mf) as f64;
        if !m {
            continue;
        }
        n += 1;
        let thr = torch_max(p / (g + TRANSCG_EPS), g / p);
        let p_ok = p.is_finite() && p > 0.0;
        strict.n += 1;
        strict.sq += t_sq as f64;
        strict.rel += t_rel as f64;
        strict.abs += t_abs as f64;
        for (k, &x) in THRESHOLDS.iter().enumerate() {
            let hit = thr < x;
            off_hits[k] += hit as usize;
            strict.hits[k] += (hit && p_ok) as usize;
        }
    }
    let nf = n as f64;
    // `safe_mean_without_inf` over a batch of one: a non-finite value becomes the default.
    let safe = |v: f64, default: f64| if v.is_finite() { v } else { default };
    let mse = sq / nf;
    let official = Metrics {
        rmse: safe(mse.sqrt(), 0.0),
        rel: safe(rel / nf, 0.0),
        mae: safe(abs / nf, 0.0),
        delta105: safe(off_hits[0] as f64 / nf, 1.0) * 100.0,
        delta110: safe(off_hits[1] as f64 / nf, 1.0) * 100.0,
        delta125: safe(off_hits[2] as f64 / nf, 1.0) * 100.0,
    };
    ImageMetrics {
        pixels: n,
        nonfinite: nonfinite(pred),
        official: Some(official),
        strict: (n > 0).then(|| strict.metrics()),
    }
}

/// The average of one variant over a test set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Table {
    /// Which variant.
    pub variant: Variant,
    /// The images averaged over.
    pub images: usize,
    /// The averages (all 0 when `images` is 0).
    pub metrics: Metrics,
}

/// Both variants' averages over a test set, and what was skipped.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The protocol.
    pub protocol: Protocol,
    /// Images seen.
    pub images: usize,
    /// Images whose region `M` was empty.
    pub empty_mask: usize,
    /// Images whose prediction had NaN or infinite pixels.
    pub nonfinite_images: usize,
    /// The official variant.
    pub official: Table,
    /// The strict variant.
    pub strict: Table,
}

/// Sums per-image metrics into a [`Report`]: per image, then averaged over the images each
/// variant counts.
#[derive(Clone, Debug)]
pub struct Accumulator {
    protocol: Protocol,
    images: usize,
    empty: usize,
    nonfinite: usize,
    sums: [(Metrics, usize); 2],
}

impl Accumulator {
    /// An empty accumulator.
    pub fn new(protocol: Protocol) -> Self {
        Accumulator {
            protocol,
            images: 0,
            empty: 0,
            nonfinite: 0,
            sums: [(Metrics::default(), 0); 2],
        }
    }

    /// Adds one image's metrics.
    pub fn add(&mut self, m: &ImageMetrics) {
        self.images += 1;
        self.empty += (m.pixels == 0) as usize;
        self.nonfinite += (m.nonfinite > 0) as usize;
        for (k, v) in [m.official, m.strict].iter().enumerate() {
            if let Some(v) = v {
                self.sums[k].0.add(v);
                self.sums[k].1 += 1;
            }
        }
    }

    /// The averages so far.
    pub fn report(&self) -> Report {
        let table = |k: usize, variant| {
            let (sum, n) = self.sums[k];
            Table {
                variant,
                images: n,
                metrics: if n > 0 {
                    sum.scaled(1.0 / n as f64)
                } else {
                    Metrics::default()
                },
            }
        };
        Report {
            protocol: self.protocol,
            images: self.images,
            empty_mask: self.empty,
            nonfinite_images: self.nonfinite,
            official: table(0, Variant::Official),
            strict: table(1, Variant::Strict),
        }
    }
}

impl std::fmt::Display for Report {
    /// The paper's table layout: RMSE, REL, MAE (metres, 3 decimals), δ1.05, δ1.10, δ1.25
    /// (percent, 2 decimals); `{:#}` prints 6 decimals for errors and 4 for δ.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (ed, dd) = if f.alternate() { (6, 4) } else { (3, 2) };
        let source = match self.protocol {
            Protocol::Dreds => "SwinDRNet metrics",
            Protocol::TransCg => "TransCG Masked* metrics",
        };
        writeln!(
            f,
            "{} protocol ({source}): {} images, {} with an empty mask, {} with non-finite predictions",
            self.protocol, self.images, self.empty_mask, self.nonfinite_images
        )?;
        writeln!(
            f,
            "| variant  | images |     RMSE |      REL |      MAE |   δ1.05 |   δ1.10 |   δ1.25 |"
        )?;
        writeln!(
            f,
            "|----------|-------:|---------:|---------:|---------:|--------:|--------:|--------:|"
        )?;
        for t in [&self.official, &self.strict] {
            let name = match t.variant {
                Variant::Official => "official",
                Variant::Strict => "strict",
            };
            let m = &t.metrics;
            writeln!(
                f,
                "| {name:<8} | {:>6} | {:>8.ed$} | {:>8.ed$} | {:>8.ed$} | {:>7.dd$} | {:>7.dd$} | {:>7.dd$} |",
                t.images, m.rmse, m.rel, m.mae, m.delta105, m.delta110, m.delta125
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-6 * b.abs().max(1e-3)
    }

    fn assert_metrics(m: &Metrics, want: [f64; 6]) {
        for (k, (a, b)) in m.as_array().iter().zip(want).enumerate() {
            assert!(close(*a, b), "value {k}: got {a}, want {b} ({m:?})");
        }
    }

    #[test]
    fn dreds_by_hand() {
        // g = 1, 2, 4 and 0 (no GT: outside M); p = 1.02, 2.5, 4, 9.
        // |g−p| = 0.02, 0.5, 0      → MAE  = 0.52/3          = 0.173333
        // (g−p)² = 0.0004, 0.25, 0  → RMSE = sqrt(0.2504/3)  = 0.288906
        // |g−p|/g = 0.02, 0.25, 0   → REL  = 0.27/3          = 0.09
        // max(g/p, p/g) = 1.02, 1.25, 1 → δ1.05 = δ1.10 = 2/3; δ1.25 also 2/3 because
        // 1.25 < 1.25 is false (2.5/2 is exactly 1.25 in float32).
        let r = dreds_image_metrics(&[1.02, 2.5, 4.0, 9.0], &[1.0, 2.0, 4.0, 0.0], &[true; 4]);
        assert_eq!(r.pixels, 3);
        let want = [
            (0.2504f64 / 3.0).sqrt(),
            0.09,
            0.52 / 3.0,
            200.0 / 3.0,
            200.0 / 3.0,
            200.0 / 3.0,
        ];
        assert_metrics(r.get(Variant::Official).unwrap(), want);
        assert_metrics(r.get(Variant::Strict).unwrap(), want);
        // The object mask removes the first pixel: g = 2, 4; p = 2.5, 4.
        let r = dreds_image_metrics(
            &[1.02, 2.5, 4.0, 9.0],
            &[1.0, 2.0, 4.0, 0.0],
            &[false, true, true, true],
        );
        assert_metrics(
            r.get(Variant::Official).unwrap(),
            [(0.25f64 / 2.0).sqrt(), 0.125, 0.25, 50.0, 50.0, 50.0],
        );
    }

    #[test]
    fn dreds_nan_and_inf_gt_are_outside_the_region_and_empty_is_skipped() {
        let r = dreds_image_metrics(
            &[1.0, 1.0, 1.0],
            &[f32::NAN, f32::INFINITY, -1.0],
            &[true; 3],
        );
        assert_eq!(r.pixels, 0);
        assert!(r.official.is_none() && r.strict.is_none());
    }

    #[test]
    fn e1_negative_predictions_pass_official_delta() {
        // g = 1, 1, 1, 1; p = −1, −0, +0, 1.
        // Official: −1 → max(−1, −1) = −1 < x passes; −0 → max(−inf, −0) = −0 passes;
        // +0 → max(inf, 0) = inf fails; 1 passes. δ = 3/4 for every x.
        // Strict: only p = 1 passes → 1/4.
        // Errors: |g−p| = 2, 1, 1, 0 → MAE 1, REL 1, RMSE sqrt(6/4).
        let p = [-1.0, -0.0, 0.0, 1.0];
        let g = [1.0; 4];
        let r = dreds_image_metrics(&p, &g, &[true; 4]);
        let e = [1.5f64.sqrt(), 1.0, 1.0];
        let o = r.get(Variant::Official).unwrap();
        assert_metrics(o, [e[0], e[1], e[2], 75.0, 75.0, 75.0]);
        assert_metrics(
            r.get(Variant::Strict).unwrap(),
            [e[0], e[1], e[2], 25.0, 25.0, 25.0],
        );
        // The same in TransCG (+1e-8 is lost in float32 next to 1).
        let r = transcg_image_metrics(&p, &g, &[true; 4]);
        assert_metrics(
            r.get(Variant::Official).unwrap(),
            [e[0], e[1], e[2], 75.0, 75.0, 75.0],
        );
        assert_metrics(
            r.get(Variant::Strict).unwrap(),
            [e[0], e[1], e[2], 25.0, 25.0, 25.0],
        );
        // An all-negative prediction scores δ1.05 = 100 % officially.
        let r = transcg_image_metrics(&[-0.5; 3], &[0.5; 3], &[true; 3]);
        assert_eq!(r.official.unwrap().delta105, 100.0);
        assert_eq!(r.strict.unwrap().delta105, 0.0);
    }

    #[test]
    fn transcg_by_hand() {
        // g = 0.5, 1.0, 0.0 (invalid), 1.2 (not in the object mask); p = 0.55, 0.9, 7, 1.
        // M = first two. |p−g| = 0.05, 0.1 → MAE 0.075; (p−g)² = 0.0025, 0.01 → RMSE
        // sqrt(0.00625) = 0.0790569; |p−g|/g = 0.1, 0.1 → REL 0.1.
        // max(p/g, g/p) = 1.1, 1.1111 → δ1.05 0 %; δ1.10 0 % (0.55f32/0.5 is exactly 1.1f32,
        // which is not < 1.1f32, and 1/0.9 = 1.111); δ1.25 100 %.
        let r = transcg_image_metrics(
            &[0.55, 0.9, 7.0, 1.0],
            &[0.5, 1.0, 0.0, 1.2],
            &[true, true, true, false],
        );
        assert_eq!(r.pixels, 2);
        let want = [0.00625f64.sqrt(), 0.1, 0.075, 0.0, 0.0, 100.0];
        assert_metrics(r.get(Variant::Official).unwrap(), want);
        assert_metrics(r.get(Variant::Strict).unwrap(), want);
    }

    #[test]
    fn transcg_empty_mask_rule() {
        // No valid GT under the mask: officially errors 0 and δ 100 %, and the image counts.
        let r = transcg_image_metrics(&[0.4, 0.6], &[0.0, 0.005], &[true, true]);
        assert_eq!(r.pixels, 0);
        assert_eq!(
            r.official.unwrap(),
            Metrics {
                delta105: 100.0,
                delta110: 100.0,
                delta125: 100.0,
                ..Metrics::default()
            }
        );
        assert!(r.strict.is_none());
        // Averaged with a real image (MAE 0.2, ratio 1.2 so δ1.05 0 %): official mean 0.1 and
        // 50 %, strict 0.2 and 0 %.
        let real = transcg_image_metrics(&[1.2], &[1.0], &[true]);
        let mut acc = Accumulator::new(Protocol::TransCg);
        acc.add(&r);
        acc.add(&real);
        let rep = acc.report();
        assert_eq!((rep.images, rep.empty_mask), (2, 1));
        assert_eq!(rep.official.images, 2);
        assert_eq!(rep.strict.images, 1);
        assert!(close(rep.official.metrics.mae, 0.1));
        assert!(close(rep.official.metrics.delta105, 50.0));
        assert!(close(rep.strict.metrics.mae, 0.2));
        assert_eq!(rep.strict.metrics.delta105, 0.0);
    }

    #[test]
    fn e2_nan_prediction_scores_as_perfect_officially() {
        // One NaN outside the mask: the official errors become NaN, then 0. δ is computed on
        // the masked pixels: p = 0.6 vs g = 0.5 → ratio 1.2 → δ1.05 0, δ1.25 100.
        let r = transcg_image_metrics(&[0.6, f32::NAN], &[0.5, 0.0], &[true, false]);
        assert_eq!(r.nonfinite, 1);
        let o = r.official.unwrap();
        assert_eq!((o.rmse, o.rel, o.mae), (0.0, 0.0, 0.0));
        assert_eq!((o.delta105, o.delta125), (0.0, 100.0));
        // Strict: errors are over M only (the NaN is outside), so they are the real ones.
        let s = r.strict.unwrap();
        assert!(close(s.mae, 0.1) && close(s.rmse, 0.1) && close(s.rel, 0.2));
        // A NaN inside M: strict errors are NaN (never hidden), δ counts it as a failure.
        let r = transcg_image_metrics(&[f32::NAN, 0.5], &[0.5, 0.5], &[true, true]);
        assert_eq!(r.official.unwrap().mae, 0.0);
        let s = r.strict.unwrap();
        assert!(s.mae.is_nan() && s.rmse.is_nan());
        assert_eq!(s.delta105, 50.0);
        // +inf inside M: official errors inf → 0; strict δ fails it. −inf passes δ officially
        // (max(−inf, −0) = −0 < x), fails strictly.
        let r = transcg_image_metrics(
            &[f32::INFINITY, f32::NEG_INFINITY],
            &[0.5, 0.5],
            &[true, true],
        );
        assert_eq!(r.official.unwrap().rmse, 0.0);
        assert_eq!(r.official.unwrap().delta105, 50.0);
        assert_eq!(r.strict.unwrap().delta105, 0.0);
        // DREDS official: a NaN inside M propagates; the δ test fails for it.
        let r = dreds_image_metrics(&[f32::NAN, 1.0], &[1.0, 1.0], &[true, true]);
        let o = r.official.unwrap();
        assert!(o.rmse.is_nan() && o.mae.is_nan());
        assert_eq!(o.delta105, 50.0);
    }

    #[test]
    fn dreds_resample_keeps_rows_and_126_columns() {
        // A 224×224 map whose value is its column index: after the resample, column j holds
        // floor(j·224/126), every row unchanged.
        let w = 224;
        let cols: Vec<f32> = (0..w * w).map(|i| (i % w) as f32).collect();
        let rows: Vec<f32> = (0..w * w).map(|i| (i / w) as f32).collect();
        let c = dreds_resample(&cols, w, w);
        let r = dreds_resample(&rows, w, w);
        assert_eq!(c.len(), 224 * 126);
        for y in 0..224 {
            for x in 0..126 {
                assert_eq!(c[y * 126 + x], ((x * 224) / 126) as f32);
                assert_eq!(r[y * 126 + x], y as f32);
            }
        }
        // dreds_image evaluates only the kept columns: an error in column 2 (dropped) is
        // invisible, one in column 3 (kept) is not.
        let gt = vec![1.0f32; w * w];
        let mask = vec![true; w * w];
        let mut pred = gt.clone();
        pred[2] = 5.0;
        let m = dreds_image(&pred, &gt, &mask, w, w);
        assert_eq!(m.pixels, 224 * 126);
        assert_eq!(m.official.unwrap().mae, 0.0);
        pred[3] = 2.0;
        let m = dreds_image(&pred, &gt, &mask, w, w);
        assert!(close(m.official.unwrap().mae, 1.0 / (224.0 * 126.0)));
    }

    #[test]
    fn transcg_threshold_and_epsilon_by_hand() {
        // zero_mask is GT ≥ 0.01, inclusive: g = 0.01 counts, g = 0.0099 does not.
        // With g = 0.01 the 1e-8 is not lost in float32 (ulp(0.01) ≈ 9.3e-10):
        // p = 0.02 → |p−g| = 0.01, REL = 0.01/(0.01 + 1e-8) = 0.999999, not 1.
        let (p, g) = ([0.02f32, 5.0], [0.01f32, 0.0099]);
        let r = transcg_image_metrics(&p, &g, &[true, true]);
        assert_eq!(r.pixels, 1);
        let o = r.official.unwrap();
        let g32 = 0.01f32;
        let want_rel = ((0.02f32 - g32).abs() / (g32 + TRANSCG_EPS)) as f64;
        assert!(want_rel < 0.999_999_5 && want_rel > 0.999_998, "{want_rel}");
        assert_eq!(o.rel, want_rel);
        assert!(close(o.mae, 0.01) && close(o.rmse, 0.01));
        // max(p/(g+1e-8), g/p) = 1.99999…: fails every δ.
        assert_eq!((o.delta105, o.delta110, o.delta125), (0.0, 0.0, 0.0));
        // DREDS has no epsilon and no 0.01 threshold: g = 0.0099 counts there.
        let r = dreds_image_metrics(&p, &g, &[true, true]);
        assert_eq!(r.pixels, 2);
        assert_eq!(r.official.unwrap().rel, {
            let a = (0.01f32 - 0.02).abs() / 0.01;
            let b = (0.0099f32 - 5.0).abs() / 0.0099;
            (a as f64 + b as f64) / 2.0
        });
    }

    #[test]
    fn images_are_averaged_not_pooled() {
        // Image A: one pixel, |e| = 0.4 → MAE 0.4, RMSE 0.4. Image B: four pixels, |e| = 0,
        // 0, 0, 0.2 → MAE 0.05, RMSE sqrt(0.04/4) = 0.1. Per image then averaged:
        // MAE (0.4 + 0.05)/2 = 0.225, RMSE (0.4 + 0.1)/2 = 0.25 (pooled would be 0.12 and
        // sqrt(0.2/5) = 0.2). δ1.05: A fails (1.4/1.0), B 3/4 → (0 + 75)/2 = 37.5 %.
        for protocol in [Protocol::Dreds, Protocol::TransCg] {
            let f: fn(&[f32], &[f32], &[bool]) -> ImageMetrics = match protocol {
                Protocol::Dreds => dreds_image_metrics,
                Protocol::TransCg => transcg_image_metrics,
            };
            let mut acc = Accumulator::new(protocol);
            acc.add(&f(&[1.4], &[1.0], &[true]));
            acc.add(&f(&[1.0, 1.0, 1.0, 1.2], &[1.0; 4], &[true; 4]));
            let rep = acc.report();
            assert_eq!(rep.official.images, 2);
            let m = rep.official.metrics;
            assert!(close(m.mae, 0.225), "{protocol}: {m:?}");
            assert!(close(m.rmse, 0.25), "{protocol}: {m:?}");
            assert!(close(m.delta105, 37.5), "{protocol}: {m:?}");
            assert_eq!(rep.strict.metrics, m);
        }
    }

    #[test]
    fn report_prints_the_paper_table() {
        let mut acc = Accumulator::new(Protocol::Dreds);
        acc.add(&dreds_image_metrics(
            &[1.02, 2.5, 4.0],
            &[1.0, 2.0, 4.0],
            &[true; 3],
        ));
        acc.add(&dreds_image_metrics(&[1.0], &[0.0], &[true]));
        let text = acc.report().to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "DREDS protocol (SwinDRNet metrics): 2 images, 1 with an empty mask, 0 with non-finite predictions"
        );
        assert_eq!(
            lines[1],
            "| variant  | images |     RMSE |      REL |      MAE |   δ1.05 |   δ1.10 |   δ1.25 |"
        );
        assert_eq!(
            lines[3],
            "| official |      1 |    0.289 |    0.090 |    0.173 |   66.67 |   66.67 |   66.67 |"
        );
        assert!(lines[4].starts_with("| strict   |      1 |"));
        let precise = format!("{:#}", acc.report());
        assert!(precise.contains("0.288906"), "{precise}");
    }
}
