//! Hand-made hostile files: a `.npy` written byte by byte, an EXR or PNG whose header claims
//! another size than its data holds.

/// A `.npy` file (version 1) with the given header dict and payload, the header padded as
/// NumPy pads it.
pub fn npy_bytes(dict: &str, payload: &[u8]) -> Vec<u8> {
    let mut header = dict.to_string();
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(payload);
    out
}

/// `exr` (a file dcirnet wrote) with the box2i attribute `name` (`dataWindow` or
/// `displayWindow`) set to `(0, 0)..=(xmax, ymax)`.
pub fn exr_with_window(exr: &[u8], name: &str, xmax: i32, ymax: i32) -> Vec<u8> {
    let key = format!("{name}\0box2i\0");
    let at = exr
        .windows(key.len())
        .position(|w| w == key.as_bytes())
        .expect("the attribute is present")
        + key.len()
        + 4; // the attribute's size
    let mut out = exr.to_vec();
    out[at + 8..at + 12].copy_from_slice(&xmax.to_le_bytes());
    out[at + 12..at + 16].copy_from_slice(&ymax.to_le_bytes());
    out
}

/// `exr` claiming a `width × height` image in both its windows (its data stays as it was).
pub fn exr_claiming(exr: &[u8], width: i32, height: i32) -> Vec<u8> {
    let data = exr_with_window(exr, "dataWindow", width - 1, height - 1);
    exr_with_window(&data, "displayWindow", width - 1, height - 1)
}

/// `png` with its IHDR width and height replaced (and the chunk's CRC made right again, so
/// that only the size is wrong).
pub fn png_claiming(png: &[u8], width: u32, height: u32) -> Vec<u8> {
    let mut out = png.to_vec();
    out[16..20].copy_from_slice(&width.to_be_bytes());
    out[20..24].copy_from_slice(&height.to_be_bytes());
    let crc = crc32(&out[12..29]);
    out[29..33].copy_from_slice(&crc.to_be_bytes());
    out
}

/// Recomputes the CRC of every whole chunk of a PNG (after the 8-byte signature), so that a
/// mutated file reaches the decoder instead of stopping at the first checksum.
pub fn fix_png_crcs(png: &mut [u8]) {
    let mut at = 8usize;
    while at + 12 <= png.len() {
        let len = u32::from_be_bytes(png[at..at + 4].try_into().expect("4 bytes")) as usize;
        let Some(end) = at.checked_add(8 + len).filter(|&e| e + 4 <= png.len()) else {
            return;
        };
        let crc = crc32(&png[at + 4..end]);
        png[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        at = end + 4;
    }
}

/// The CRC-32 of PNG chunks (ISO 3309).
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}
