//! Evaluation: the metrics of the DREDS and TransCG protocols (official and strict variants),
//! the readers of the two dataset layouts ([`datasets`]), a classical hole-filling baseline
//! ([`baseline`]) and small synthetic trees in both layouts (`fixtures`, feature `testing`).
//!
//! [`evaluate`] takes `(prediction, sample)` pairs, a prediction being the network's output at
//! the sample's size, and returns both variants' tables; its [`Report`] prints as the paper's
//! tables (RMSE, REL, MAE, δ1.05, δ1.10, δ1.25).
//!
//! ```
//! use dcirnet::eval::{datasets::Sample, evaluate, metrics::Protocol};
//! use dcirnet::io::{DepthMap, Intrinsics, RgbImage};
//!
//! // One TransCG-style 2×1 sample: GT 0.5 m and 1.0 m, both under the object mask.
//! let gt = DepthMap::new(2, 1, vec![0.5, 1.0]).unwrap();
//! let sample = Sample {
//!     id: "toy".into(),
//!     protocol: Protocol::TransCg,
//!     rgb: RgbImage::new(2, 1, vec![0; 6]).unwrap(),
//!     raw: DepthMap::zeros(2, 1),
//!     gt: gt.clone(),
//!     mask: vec![true, true],
//!     intrinsics: Intrinsics { fx: 1.0, fy: 1.0, cx: 0.5, cy: 0.0, width: 2, height: 1 },
//! };
//! let pred = DepthMap::new(2, 1, vec![0.5, 1.1]).unwrap();
//! let report = evaluate(Protocol::TransCg, [Ok((pred, sample))]).unwrap();
//! assert!((report.official.metrics.mae - 0.05).abs() < 1e-6);
//! println!("{report}");
//! ```

pub mod baseline;
pub mod datasets;
#[cfg(any(test, feature = "testing"))]
pub mod fixtures;
pub mod metrics;

use crate::error::{Error, Result};
use crate::io::DepthMap;
use datasets::Sample;
pub use metrics::{Accumulator, ImageMetrics, Metrics, Protocol, Report, Table, Variant};

/// The metrics of one prediction against its sample, by the sample's protocol. The prediction
/// must have the sample's size (for DREDS the network size, 224×224 in the protocol, before the
/// metric's own 224×126 resample; for TransCG 240×320).
pub fn image_metrics(pred: &DepthMap, sample: &Sample) -> Result<ImageMetrics> {
    if pred.size() != sample.gt.size() {
        return Err(Error::Shape(format!(
            "{}: the prediction is {}×{} but the sample is {}×{}",
            sample.id, pred.width, pred.height, sample.gt.width, sample.gt.height
        )));
    }
    let n = sample.gt.metres.len();
    if pred.metres.len() != n || sample.mask.len() != n {
        return Err(Error::Shape(format!(
            "{}: {} prediction values, {} GT values and {} mask values",
            sample.id,
            pred.metres.len(),
            n,
            sample.mask.len()
        )));
    }
    Ok(match sample.protocol {
        Protocol::Dreds => metrics::dreds_image(
            &pred.metres,
            &sample.gt.metres,
            &sample.mask,
            pred.width as usize,
            pred.height as usize,
        ),
        Protocol::TransCg => {
            metrics::transcg_image_metrics(&pred.metres, &sample.gt.metres, &sample.mask)
        }
    })
}

/// Evaluates `(prediction, sample)` pairs under `protocol` and returns both variants' tables.
/// The first error (a dataset file that cannot be read, a prediction of the wrong size, a
/// sample of another protocol) stops the evaluation and is returned.
pub fn evaluate<I>(protocol: Protocol, pairs: I) -> Result<Report>
where
    I: IntoIterator<Item = Result<(DepthMap, Sample)>>,
{
    evaluate_with(protocol, pairs, |_, _| {})
}

/// [`evaluate`], calling `on_image(sample, metrics)` after each image (for progress bars and
/// per-image logs).
pub fn evaluate_with<I, F>(protocol: Protocol, pairs: I, mut on_image: F) -> Result<Report>
where
    I: IntoIterator<Item = Result<(DepthMap, Sample)>>,
    F: FnMut(&Sample, &ImageMetrics),
{
    let mut acc = Accumulator::new(protocol);
    for pair in pairs {
        let (pred, sample) = pair?;
        if sample.protocol != protocol {
            return Err(Error::Shape(format!(
                "{}: a {} sample in a {} evaluation",
                sample.id, sample.protocol, protocol
            )));
        }
        let m = image_metrics(&pred, &sample)?;
        on_image(&sample, &m);
        acc.add(&m);
    }
    Ok(acc.report())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::{Intrinsics, RgbImage};

    fn sample(protocol: Protocol, gt: Vec<f32>, w: u32, h: u32) -> Sample {
        let n = gt.len();
        Sample {
            id: "s".into(),
            protocol,
            rgb: RgbImage::new(w, h, vec![0; 3 * n]).unwrap(),
            raw: DepthMap::zeros(w, h),
            gt: DepthMap::new(w, h, gt).unwrap(),
            mask: vec![true; n],
            intrinsics: Intrinsics::dreds_sim(w, h),
        }
    }

    #[test]
    fn dreds_end_to_end_on_a_224_square() {
        // A perfect prediction except +0.1 m on one kept column (column 1): MAE is
        // 224·0.1 / (224·126) over the metric's 224×126 grid.
        let gt = vec![1.0f32; 224 * 224];
        let mut pred = gt.clone();
        for y in 0..224 {
            pred[y * 224 + 1] = 1.1;
        }
        let s = sample(Protocol::Dreds, gt, 224, 224);
        let p = DepthMap::new(224, 224, pred).unwrap();
        let mut seen = 0;
        let r = evaluate_with(Protocol::Dreds, [Ok((p, s))], |_, m| {
            seen += 1;
            assert_eq!(m.pixels, 224 * 126);
        })
        .unwrap();
        assert_eq!(seen, 1);
        let mae = r.official.metrics.mae;
        assert!((mae - 0.1 / 126.0).abs() < 1e-8, "{mae}");
        assert_eq!(r.official.images, 1);
    }

    #[test]
    fn errors_are_values() {
        let s = sample(Protocol::TransCg, vec![1.0; 4], 2, 2);
        let e = evaluate(Protocol::TransCg, [Ok((DepthMap::zeros(3, 1), s.clone()))]).unwrap_err();
        assert!(
            e.to_string()
                .contains("s: the prediction is 3×1 but the sample is 2×2"),
            "{e}"
        );
        let e = evaluate(Protocol::Dreds, [Ok((DepthMap::zeros(2, 2), s))]).unwrap_err();
        assert!(
            e.to_string()
                .contains("a TransCG sample in a DREDS evaluation"),
            "{e}"
        );
        let e = evaluate(
            Protocol::Dreds,
            [Err(crate::Error::file("x.png", "no such file"))],
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "x.png: no such file");
    }
}
