//! The mutator: a seeded generator and [`mutate`], which applies one to four random edits to a
//! valid file.

/// A small seeded generator (SplitMix64): the same seed gives the same cases on every machine.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (`n > 0`).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }
}

/// Numbers that break size arithmetic: zero, one, powers of two and their neighbours, the
/// extremes of each integer width.
const INTERESTING: [u64; 20] = [
    0,
    1,
    2,
    3,
    7,
    0x7f,
    0xff,
    0x100,
    0x7fff,
    0xffff,
    0x1_0000,
    100_000,
    1 << 24,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    1 << 32,
    1 << 40,
    0x7fff_ffff_ffff_ffff,
    u64::MAX,
];

/// Text that breaks number parsing when written over a number in a text file.
const INTERESTING_TEXT: [&str; 12] = [
    "0",
    "-1",
    "1e309",
    "NaN",
    "100000",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999",
    "-0",
    "0.5",
    "1000000000",
    "\"x\"",
];

/// `seed` with one to four random edits: a bit flip, a byte set to an extreme value, a
/// truncation, a little- or big-endian integer field (2, 4 or 8 bytes) set to an
/// `INTERESTING` value or grown or shrunk by a little, a decimal number in text replaced by
/// an extreme one, a range deleted or duplicated, random bytes.
pub fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut out = seed.to_vec();
    let edits = 1 + rng.below(4);
    for _ in 0..edits {
        if out.is_empty() {
            out.push(rng.next_u64() as u8);
            continue;
        }
        let len = out.len() as u64;
        let at = rng.below(len) as usize;
        match rng.below(9) {
            0 | 1 => out[at] ^= 1 << rng.below(8),
            2 => out[at] = [0, 0xff, 0x7f, 0x80, rng.next_u64() as u8][rng.below(5) as usize],
            3 => out.truncate(rng.below(len) as usize),
            4 | 5 => {
                let width = [2usize, 4, 8][rng.below(3) as usize];
                if at + width <= out.len() {
                    let big_endian = rng.below(2) == 1;
                    let field = &mut out[at..at + width];
                    let mut v = [0u8; 8];
                    let read = |f: &[u8], v: &mut [u8; 8]| {
                        if big_endian {
                            v[8 - width..].copy_from_slice(f);
                            u64::from_be_bytes(*v)
                        } else {
                            v[..width].copy_from_slice(f);
                            u64::from_le_bytes(*v)
                        }
                    };
                    let old = read(field, &mut v);
                    let new = match rng.below(3) {
                        0 => INTERESTING[rng.below(INTERESTING.len() as u64) as usize],
                        1 => old.wrapping_add(1 + rng.below(64)),
                        _ => old.wrapping_sub(1 + rng.below(64)),
                    };
                    if big_endian {
                        field.copy_from_slice(&new.to_be_bytes()[8 - width..]);
                    } else {
                        field.copy_from_slice(&new.to_le_bytes()[..width]);
                    }
                }
            }
            6 => replace_number(&mut out, rng),
            7 => {
                let end = (at + 1 + rng.below(64) as usize).min(out.len());
                if rng.below(2) == 0 {
                    out.drain(at..end);
                } else {
                    let copy = out[at..end].to_vec();
                    out.splice(at..at, copy);
                }
            }
            _ => {
                let n = 1 + rng.below(16) as usize;
                let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                let end = (at + n).min(out.len());
                out.splice(at..end, bytes);
            }
        }
    }
    out
}

/// Replaces one run of ASCII digits (picked at random) with an [`INTERESTING_TEXT`] value.
fn replace_number(out: &mut Vec<u8>, rng: &mut Rng) {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < out.len() {
        if out[i].is_ascii_digit() {
            let start = i;
            while i < out.len() && out[i].is_ascii_digit() {
                i += 1;
            }
            runs.push(start..i);
        } else {
            i += 1;
        }
    }
    if runs.is_empty() {
        return;
    }
    let run = runs[rng.below(runs.len() as u64) as usize].clone();
    let text = INTERESTING_TEXT[rng.below(INTERESTING_TEXT.len() as u64) as usize];
    out.splice(run, text.bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_mutations() {
        let seed: Vec<u8> = (0..200).map(|i| i as u8).collect();
        let a: Vec<Vec<u8>> = (0..50).map(|i| mutate(&seed, &mut Rng::new(i))).collect();
        let b: Vec<Vec<u8>> = (0..50).map(|i| mutate(&seed, &mut Rng::new(i))).collect();
        assert_eq!(a, b);
        assert!(a.iter().filter(|m| **m != seed).count() > 40);
        assert!(a.iter().any(|m| m.len() < seed.len()));
        let text = b"{\"shape\": (12, 34)}";
        let changed = (0..200)
            .map(|i| mutate(text, &mut Rng::new(i)))
            .any(|m| m.windows(5).any(|w| w == b"1e309"));
        assert!(changed);
    }
}
