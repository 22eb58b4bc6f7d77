//! The browser's depth (`window.dcirnetTest.depth_b64`: little-endian float32 metres, base64)
//! decoded and compared with the native command line's, for `cargo xtask web-test`.
//!
//! Self-contained (std only): `xtask/tests/web.rs` includes this file to test it.

/// Standard base64 (`+/`, `=` padding optional, ASCII whitespace ignored) decoded.
pub fn base64_decode(s: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    let mut padding = 0;
    for (i, c) in s.bytes().enumerate() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => {
                padding += 1;
                continue;
            }
            c if c.is_ascii_whitespace() => continue,
            c => return Err(format!("not base64: byte {c:#04x} at {i}")),
        };
        if padding > 0 {
            return Err(format!("base64 data after '=' padding at {i}"));
        }
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    if bits >= 6 {
        return Err("truncated base64 (a lone final character)".into());
    }
    Ok(out)
}

/// `bytes` as little-endian float32 values; errors unless the length is a multiple of 4.
pub fn f32_le(bytes: &[u8]) -> Result<Vec<f32>, String> {
    if !bytes.len().is_multiple_of(4) {
        return Err(format!(
            "{} bytes is not a whole number of float32",
            bytes.len()
        ));
    }
    Ok(bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// The browser's depth against the native one, pixel by pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Agreement {
    /// All pixels.
    pub pixels: usize,
    /// Largest `|browser − native|` over the pixels finite in both, metres.
    pub max_abs: f64,
    /// Mean `|browser − native|` over the pixels finite in both, metres.
    pub mean_abs: f64,
    /// Non-finite values in the browser's map.
    pub browser_non_finite: usize,
    /// Non-finite values in the native map.
    pub native_non_finite: usize,
    /// Pixels finite in one map and not in the other.
    pub mismatched: usize,
    /// The tolerance on `max_abs`, metres.
    pub tolerance: f64,
}

impl Agreement {
    /// Within tolerance, and no pixel finite in one map only.
    pub fn ok(&self) -> bool {
        self.max_abs <= self.tolerance && self.mismatched == 0
    }

    /// The line `web-test` prints last.
    pub fn line(&self) -> String {
        let mut s = format!(
            "web-test: browser vs native CLI over {} pixels: max |diff| {:.1e} m, mean {:.1e} m \
             (tolerance {:.0e} m)",
            self.pixels, self.max_abs, self.mean_abs, self.tolerance
        );
        if self.browser_non_finite + self.native_non_finite > 0 {
            s += &format!(
                ", non-finite: {} in the browser's, {} in the native, {} finite in one only",
                self.browser_non_finite, self.native_non_finite, self.mismatched
            );
        }
        s + if self.ok() { ": ok" } else { ": MISMATCH" }
    }
}

/// Compares `browser` with `native` (same length required) under `tolerance` metres.
pub fn agreement(browser: &[f32], native: &[f32], tolerance: f64) -> Result<Agreement, String> {
    if browser.len() != native.len() {
        return Err(format!(
            "the browser's depth has {} values, the native {}",
            browser.len(),
            native.len()
        ));
    }
    let (mut max_abs, mut sum, mut n) = (0f64, 0f64, 0usize);
    let (mut bnf, mut nnf, mut mismatched) = (0, 0, 0);
    for (&b, &r) in browser.iter().zip(native) {
        bnf += !b.is_finite() as usize;
        nnf += !r.is_finite() as usize;
        if b.is_finite() && r.is_finite() {
            let d = (b as f64 - r as f64).abs();
            max_abs = max_abs.max(d);
            sum += d;
            n += 1;
        } else if b.is_finite() != r.is_finite() {
            mismatched += 1;
        }
    }
    Ok(Agreement {
        pixels: browser.len(),
        max_abs,
        mean_abs: if n > 0 { sum / n as f64 } else { 0.0 },
        browser_non_finite: bnf,
        native_non_finite: nnf,
        mismatched,
        tolerance,
    })
}
