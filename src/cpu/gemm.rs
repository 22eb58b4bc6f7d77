//! Reference GEMM: `C = act(A·Wᵀ + bias) + residual` with PyTorch's Linear layout.

/// `a` is `[m, k]`, `w` is `[n, k]` (PyTorch Linear), `bias` `[n]`, `residual` `[m, n]`; `(m, k, n)` the GEMM shape.
pub fn linear(
    a: &[f32],
    w: &[f32],
    bias: Option<&[f32]>,
    gelu: bool,
    residual: Option<&[f32]>,
    (m, k, n): (usize, usize, usize),
) -> Vec<f32> {
    let mut c = vec![0.0f32; m * n];
    for i in 0..m {
        for j in 0..n {
            let mut acc = 0.0f64;
            for l in 0..k {
                acc += a[i * k + l] as f64 * w[j * k + l] as f64;
            }
            if let Some(b) = bias {
                acc += b[j] as f64;
            }
            if gelu {
                acc = super::gelu(acc);
            }
            if let Some(r) = residual {
                acc += r[i * n + j] as f64;
            }
            c[i * n + j] = acc as f32;
        }
    }
    c
}
