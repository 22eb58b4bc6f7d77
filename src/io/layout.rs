//! Conversions between PyTorch's channels-first tensors and the engine's channels-last ones.

/// `[C, H·W]` (one image of an NCHW tensor) to `[H·W, C]`.
pub fn chw_to_hwc(data: &[f32], c: usize) -> Vec<f32> {
    let hw = data.len() / c.max(1);
    let mut out = vec![0.0; data.len()];
    for ch in 0..c {
        for p in 0..hw {
            out[p * c + ch] = data[ch * hw + p];
        }
    }
    out
}

/// `[H·W, C]` to `[C, H·W]`.
pub fn hwc_to_chw(data: &[f32], c: usize) -> Vec<f32> {
    let hw = data.len() / c.max(1);
    let mut out = vec![0.0; data.len()];
    for p in 0..hw {
        for ch in 0..c {
            out[ch * hw + p] = data[p * c + ch];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn round_trip() {
        let x: Vec<f32> = (0..24).map(|v| v as f32).collect();
        let hwc = super::chw_to_hwc(&x, 3);
        assert_eq!(hwc[..6], [0.0, 8.0, 16.0, 1.0, 9.0, 17.0]);
        assert_eq!(super::hwc_to_chw(&hwc, 3), x);
    }
}
