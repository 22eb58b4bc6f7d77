//! `--shard K/N`: one worker's part of a batch, so that N workers (a SLURM job array, a
//! Kubernetes indexed Job) complete a data set with one command each. The batch's pairs are in
//! the order of their shared names ([`crate::cli::pairing`]), the same for every worker that
//! sees the same files; the pair at position i (from 0) goes to shard `i mod N + 1`. Shards are
//! numbered from 1 to N. Each worker writes only the outputs of its own pairs.

use dcirnet::{Error, Result};

/// Shard `index` of `count` (1 ≤ index ≤ count).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    index: usize,
    count: usize,
}

impl Shard {
    /// Parses `K/N`: whole numbers with 1 ≤ K ≤ N.
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::argument(
                format!("--shard {text:?}"),
                format!(
                    "{why}; expected K/N with 1 ≤ K ≤ N (shards are numbered from 1), e.g. --shard 1/4"
                ),
            )
        };
        let (k, n) = text.split_once('/').ok_or_else(|| bad("no '/'"))?;
        let number = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| bad("not two whole numbers"))
        };
        let (index, count) = (number(k)?, number(n)?);
        if count == 0 {
            return Err(bad("N must be at least 1"));
        }
        if index == 0 || index > count {
            return Err(bad("K must be between 1 and N"));
        }
        Ok(Shard { index, count })
    }

    /// Whether the item at `position` (from 0) of the ordered list is this shard's.
    pub fn owns(&self, position: usize) -> bool {
        position % self.count + 1 == self.index
    }

    /// This shard's items of the ordered list `items`, in their order.
    pub fn select<T>(&self, items: Vec<T>) -> Vec<T> {
        items
            .into_iter()
            .enumerate()
            .filter(|(i, _)| self.owns(*i))
            .map(|(_, t)| t)
            .collect()
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_1_to_n_cover_every_item_exactly_once() {
        for count in 1..=7 {
            for len in [0, 1, count - 1, count, 3 * count + 2] {
                let mut seen = vec![0; len];
                for index in 1..=count {
                    let shard = Shard::parse(&format!("{index}/{count}")).unwrap();
                    let mine = shard.select((0..len).collect());
                    // Balanced: sizes differ by at most one.
                    assert!(mine.len().abs_diff(len / count) <= 1, "{shard}: {mine:?}");
                    for i in mine {
                        seen[i] += 1;
                    }
                }
                assert!(
                    seen.iter().all(|&n| n == 1),
                    "{count} shards of {len}: {seen:?}"
                );
            }
        }
        let second_of_three = Shard::parse("2/3").unwrap().select((0..8).collect());
        assert_eq!(second_of_three, [1, 4, 7]);
    }

    #[test]
    fn bad_values_are_refused_with_the_expected_form() {
        for bad in [
            "0/0", "3/2", "0/4", "x", "1/x", "1/", "/2", "-1/2", "1/2/3", "",
        ] {
            let e = Shard::parse(bad)
                .err()
                .unwrap_or_else(|| panic!("{bad} accepted"));
            let msg = e.to_string();
            assert!(
                msg.contains(&format!("--shard {bad:?}")) && msg.contains("1 ≤ K ≤ N"),
                "{msg}"
            );
            assert_eq!(msg.lines().count(), 1, "{msg}");
        }
        assert_eq!(Shard::parse("4/4").unwrap().to_string(), "4/4");
    }
}
