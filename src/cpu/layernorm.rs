//! Reference LayerNorm over the last axis (biased variance).

/// `x` is `[rows, c]`.
pub fn layer_norm(x: &[f32], gamma: &[f32], beta: &[f32], c: usize, eps: f32) -> Vec<f32> {
    let mut y = vec![0.0f32; x.len()];
    for (row, out) in x.chunks(c).zip(y.chunks_mut(c)) {
        let mean = row.iter().map(|&v| v as f64).sum::<f64>() / c as f64;
        let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / c as f64;
        let rstd = 1.0 / (var + eps as f64).sqrt();
        for i in 0..c {
            out[i] = ((row[i] as f64 - mean) * rstd * gamma[i] as f64 + beta[i] as f64) as f32;
        }
    }
    y
}
