//! Raw and completed depth as the page shows them: the library's preview colour map
//! ([`dcirnet::io::preview::depth_panels`], Turbo over one shared range, no reading black), as
//! RGBA bytes for a canvas's `ImageData`.

use dcirnet::io::depth::DepthMap;
use dcirnet::io::image::RgbImage;
use dcirnet::io::preview::depth_panels;

/// The two panels as a canvas shows them.
pub struct DepthPair {
    /// Raw depth, RGBA8.
    pub raw: Vec<u8>,
    /// Completed depth, RGBA8.
    pub completed: Vec<u8>,
    /// The range in metres both are mapped over.
    pub range: (f32, f32),
}

/// Raw and completed depth as RGBA images over one range.
pub fn depth_pair(raw: &DepthMap, completed: &DepthMap) -> dcirnet::Result<DepthPair> {
    let (r, c, range) = depth_panels(raw, completed, None)?;
    Ok(DepthPair {
        raw: rgba(&r),
        completed: rgba(&c),
        range,
    })
}

fn rgba(img: &RgbImage) -> Vec<u8> {
    img.data
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect()
}
