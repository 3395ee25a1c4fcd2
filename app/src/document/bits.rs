//! A set of small integers as bits that several threads can add to at once: how the
//! region searches of a press (the vertices near the brush, the normals around them) mark
//! what they found in parallel and read it out in ascending order, the same whoever found
//! it first.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// Bits `0..len`, all clear at first.
pub struct AtomicBits {
    words: Vec<AtomicU64>,
    len: usize,
}

/// Words per parallel task of the read-outs (a task's bits fit a few pages).
const WORDS_PER_TASK: usize = 4096;

impl AtomicBits {
    /// `len` clear bits (one word written per 64; at 10M bits, 1.25 MB).
    pub fn new(len: usize) -> Self {
        let words = (0..len.div_ceil(64)).map(|_| AtomicU64::new(0)).collect();
        Self { words, len }
    }

    /// Sets bit `i` (ignored past the end); true if this call set it. A set bit is seen by
    /// a plain load, so a bit set many times costs one read-modify-write.
    pub fn set(&self, i: usize) -> bool {
        let Some(word) = self.words.get(i / 64).filter(|_| i < self.len) else {
            return false;
        };
        let bit = 1u64 << (i % 64);
        word.load(Relaxed) & bit == 0 && word.fetch_or(bit, Relaxed) & bit == 0
    }

    /// Whether bit `i` is set.
    #[cfg(test)]
    pub fn get(&self, i: usize) -> bool {
        self.words
            .get(i / 64)
            .is_some_and(|w| i < self.len && w.load(Relaxed) >> (i % 64) & 1 != 0)
    }

    /// The set bits, ascending, each plus `offset` (after every `set` has returned).
    pub fn ones(&self, offset: u32) -> Vec<u32> {
        self.words
            .par_chunks(WORDS_PER_TASK)
            .enumerate()
            .flat_map_iter(|(c, words)| {
                words.iter().enumerate().flat_map(move |(w, word)| {
                    let base = ((c * WORDS_PER_TASK + w) * 64) as u32 + offset;
                    Ones(word.load(Relaxed)).map(move |k| base + k)
                })
            })
            .collect()
    }

    /// [`Self::ones`] with no offset, and the rank of each set bit in it: `rank(i)` is the
    /// place of set bit `i` in the list.
    pub fn ones_ranked(&self) -> (Vec<u32>, Ranks<'_>) {
        let counts: Vec<u32> = self
            .words
            .par_iter()
            .map(|w| w.load(Relaxed).count_ones())
            .collect();
        let mut before = Vec::with_capacity(counts.len());
        let mut total = 0u32;
        for c in counts {
            before.push(total);
            total += c;
        }
        (self.ones(0), Ranks { bits: self, before })
    }
}

/// The ranks of an [`AtomicBits`]' set bits (see [`AtomicBits::ones_ranked`]).
pub struct Ranks<'a> {
    bits: &'a AtomicBits,
    /// Set bits in the words before each word.
    before: Vec<u32>,
}

impl Ranks<'_> {
    /// The place of bit `i` among the set bits (bit `i` must be set).
    pub fn rank(&self, i: usize) -> u32 {
        let word = self.bits.words[i / 64].load(Relaxed);
        let below = word & ((1u64 << (i % 64)) - 1);
        self.before[i / 64] + below.count_ones()
    }
}

/// The positions of a word's set bits, ascending.
struct Ones(u64);

impl Iterator for Ones {
    type Item = u32;

    fn next(&mut self) -> Option<u32> {
        (self.0 != 0).then(|| {
            let k = self.0.trailing_zeros();
            self.0 &= self.0 - 1;
            k
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bits set from many threads, some many times, read out as the sorted set of what was
    /// set, with ranks their places; `set` says true once per bit.
    #[test]
    fn bits_set_in_parallel_read_out_sorted_and_ranked() {
        for len in [0usize, 1, 63, 64, 65, 200_000] {
            let bits = AtomicBits::new(len);
            let wanted: Vec<usize> = (0..len).filter(|i| (i * 7919) % 13 < 4).collect();
            let firsts: usize = (0..4)
                .into_par_iter()
                .map(|_| wanted.iter().filter(|&&i| bits.set(i)).count())
                .sum();
            assert_eq!(firsts, wanted.len(), "len {len}");
            assert!(!bits.set(len), "past the end");
            let (ones, ranks) = bits.ones_ranked();
            let want: Vec<u32> = wanted.iter().map(|&i| i as u32).collect();
            assert_eq!(ones, want, "len {len}");
            for (place, &i) in wanted.iter().enumerate() {
                assert!(bits.get(i));
                assert_eq!(ranks.rank(i), place as u32);
            }
            assert_eq!(
                bits.ones(10),
                want.iter().map(|i| i + 10).collect::<Vec<_>>()
            );
            assert!((0..len).all(|i| bits.get(i) == wanted.binary_search(&i).is_ok()));
        }
    }
}
