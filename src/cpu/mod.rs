//! CPU ports of the kernels, written for clarity and accumulated in f64: the oracles of the GPU
//! tests (and of nothing else: they are not a fast path).

pub mod attention;
pub mod conv;
pub mod cspn;
pub mod fusion;
pub mod gemm;
pub mod layernorm;
pub mod prepare_input;
pub mod resize;
pub mod space_to_depth;

/// Exact GELU, `0.5·x·(1 + erf(x/√2))`, in f64.
pub fn gelu(x: f64) -> f64 {
    0.5 * x * (1.0 + libm::erf(x / std::f64::consts::SQRT_2))
}

/// `a + b` elementwise.
pub fn add(a: &[f32], b: &[f32]) -> Vec<f32> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// The error metric of the kernel tests: `max |got − want| / max(max |want|, tiny)`.
pub fn max_rel_error(got: &[f32], want: &[f32]) -> f64 {
    assert_eq!(got.len(), want.len(), "compared tensors differ in length");
    let scale = want
        .iter()
        .fold(0.0f64, |m, &v| m.max((v as f64).abs()))
        .max(1e-30);
    let mut worst = 0.0f64;
    for (&g, &w) in got.iter().zip(want) {
        let e = (g as f64 - w as f64).abs();
        // NaN (a poisoned element nobody wrote) must fail, not compare false.
        if !e.is_finite() {
            return f64::INFINITY;
        }
        worst = worst.max(e);
    }
    worst / scale
}
