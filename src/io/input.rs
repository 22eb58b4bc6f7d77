//! Network inputs (docs/design.md#input-preparation): RGB in [0, 1] without mean/std
//! normalisation, raw depth in metres with every invalid value set to exactly 0.

/// The depths a sensor reading must lie in to count as valid; anything else becomes 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthRange {
    /// Smallest valid depth (inclusive), metres. Readings at or below 0 are always invalid.
    pub min: f32,
    /// Largest valid depth (inclusive), metres.
    pub max: f32,
}

impl DepthRange {
    /// Every positive finite depth (DREDS: values ≤ 0 become 0).
    pub const ANY: DepthRange = DepthRange {
        min: 0.0,
        max: f32::MAX,
    };
    /// TransCG's [0.3, 1.5] m (applied to the input depth as well as the ground truth).
    pub const TRANSCG: DepthRange = DepthRange { min: 0.3, max: 1.5 };

    /// Whether `d` is a valid reading.
    pub fn contains(&self, d: f32) -> bool {
        d.is_finite() && d > 0.0 && d >= self.min && d <= self.max
    }
}

impl Default for DepthRange {
    fn default() -> Self {
        DepthRange::ANY
    }
}

/// Sets NaN, infinite, non-positive and out-of-range depths to 0, in place; returns how many
/// readings stay valid.
pub fn sanitize_depth(depth: &mut [f32], range: DepthRange) -> usize {
    let mut valid = 0;
    for d in depth.iter_mut() {
        if range.contains(*d) {
            valid += 1;
        } else {
            *d = 0.0;
        }
    }
    valid
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_depths_become_zero() {
        let mut d = [
            f32::NAN,
            f32::INFINITY,
            -1.0,
            0.0,
            0.2,
            0.5,
            1.6,
            -0.0,
            f32::NEG_INFINITY,
        ];
        assert_eq!(sanitize_depth(&mut d.clone(), DepthRange::ANY), 3);
        assert_eq!(sanitize_depth(&mut d, DepthRange::TRANSCG), 1);
        assert_eq!(
            d.map(|v| v.to_bits()),
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0].map(|v: f32| v.to_bits())
        );
    }
}
