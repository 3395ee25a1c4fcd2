//! A set of small integers as bits that several threads can add to at once: how the
//! region searches of a press (the vertices near the brush, the normals around them) mark
//! what they found in parallel and read it out in ascending order, the same whoever found
//! it first.
//!
//! The bits of a 10M-vertex mesh are megabytes, of which a press touches a few pages: they
//! are a zeroed allocation (untouched pages cost nothing) and each marking task notes the
//! words it was first to write, so reading out costs what was found, not the mesh.

use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// Bits `0..len`, all clear at first.
pub struct AtomicBits {
    words: Vec<AtomicU64>,
    len: usize,
}

/// One task's marks on an [`AtomicBits`]: the words it was first to write.
pub struct Marker<'a> {
    bits: &'a AtomicBits,
    fresh: Vec<u32>,
}

impl AtomicBits {
    /// `len` clear bits.
    pub fn new(len: usize) -> Self {
        let words = bytemuck::allocation::zeroed_vec(len.div_ceil(64));
        Self { words, len }
    }

    /// A marker for one task.
    pub fn marker(&self) -> Marker<'_> {
        Marker {
            bits: self,
            fresh: Vec::new(),
        }
    }

    /// Sets, on the rayon threads, the bits `each` sets for every item (through a marker per
    /// task of `per_task` items), and reads them out.
    pub fn mark<T: Sync>(
        &self,
        items: &[T],
        per_task: usize,
        each: impl Fn(&T, &mut Marker) + Sync,
    ) -> Marked<'_> {
        let words = items
            .par_chunks(per_task.max(1))
            .map(|chunk| {
                let mut marker = self.marker();
                for item in chunk {
                    each(item, &mut marker);
                }
                marker.into_words()
            })
            .collect();
        self.marked(words)
    }

    /// Sets bit `i` (ignored past the end); true if this call set it. For bits that are
    /// tested, not read out (a [`Marker`] notes the words it writes for the read-out).
    pub fn set(&self, i: usize) -> bool {
        self.set_in_word(i)
            .is_some_and(|before| before & (1 << (i % 64)) == 0)
    }

    /// Sets bit `i` unless it is already set (or past the end): the word as it was, where
    /// this call wrote it. A set bit is seen by a plain load, so a bit set many times costs
    /// one read-modify-write.
    fn set_in_word(&self, i: usize) -> Option<u64> {
        let word = self.words.get(i / 64).filter(|_| i < self.len)?;
        let bit = 1u64 << (i % 64);
        (word.load(Relaxed) & bit == 0).then(|| word.fetch_or(bit, Relaxed))
    }

    /// The bits set through `markers` (every one of them), ascending.
    pub fn marked(&self, markers: Vec<Vec<u32>>) -> Marked<'_> {
        let mut words: Vec<u32> = markers.into_iter().flatten().collect();
        words.par_sort_unstable();
        Marked { bits: self, words }
    }

    fn word(&self, w: u32) -> u64 {
        self.words[w as usize].load(Relaxed)
    }
}

impl Marker<'_> {
    /// Sets bit `i` (ignored past the end); true if this call set it.
    pub fn set(&mut self, i: usize) -> bool {
        let Some(before) = self.bits.set_in_word(i) else {
            return false;
        };
        if before == 0 {
            self.fresh.push((i / 64) as u32);
        }
        before & (1 << (i % 64)) == 0
    }

    /// The words this marker was first to write, for [`AtomicBits::marked`].
    pub fn into_words(self) -> Vec<u32> {
        self.fresh
    }
}

/// The set bits of an [`AtomicBits`] once marking is over.
pub struct Marked<'a> {
    bits: &'a AtomicBits,
    /// The words with a set bit, ascending.
    words: Vec<u32>,
}

/// Words per parallel task of the read-outs.
const WORDS_PER_TASK: usize = 1024;

impl Marked<'_> {
    /// The set bits, ascending, each plus `offset`.
    pub fn ones(&self, offset: u32) -> Vec<u32> {
        self.words
            .par_chunks(WORDS_PER_TASK)
            .flat_map_iter(|words| {
                words.iter().flat_map(move |&w| {
                    let base = w * 64 + offset;
                    Ones(self.bits.word(w)).map(move |k| base + k)
                })
            })
            .collect()
    }

    /// [`Self::ones`] with no offset, and the rank of each set bit in it.
    pub fn ones_ranked(&self) -> (Vec<u32>, Ranks<'_>) {
        // set bits before each word with any, in a zeroed array over all words (only the
        // pages around what was marked are written)
        let mut before: Vec<u32> = bytemuck::allocation::zeroed_vec(self.bits.words.len());
        let mut total = 0;
        for &w in &self.words {
            before[w as usize] = total;
            total += self.bits.word(w).count_ones();
        }
        (
            self.ones(0),
            Ranks {
                bits: self.bits,
                before,
            },
        )
    }
}

/// The ranks of the set bits (see [`Marked::ones_ranked`]).
pub struct Ranks<'a> {
    bits: &'a AtomicBits,
    /// Set bits in the words before each word that has one.
    before: Vec<u32>,
}

impl Ranks<'_> {
    /// The place of bit `i` among the set bits (bit `i` must be set).
    pub fn rank(&self, i: usize) -> u32 {
        let w = i / 64;
        let below = self.bits.word(w as u32) & ((1u64 << (i % 64)) - 1);
        self.before[w] + below.count_ones()
    }
}

/// The integers in some ranges as plain bits, for tests of membership in O(1) where a
/// binary search over the ranges would be one per test.
pub struct RunBits {
    words: Vec<u64>,
}

impl RunBits {
    /// The members of `runs` below `len` (a zeroed allocation: only the pages around the runs
    /// are written).
    pub fn new(len: usize, runs: &[Range<u32>]) -> Self {
        let mut words: Vec<u64> = bytemuck::allocation::zeroed_vec(len.div_ceil(64));
        for run in runs {
            let (mut i, end) = (run.start as usize, (run.end as usize).min(len));
            while i < end {
                let (w, b) = (i / 64, i % 64);
                let n = (end - i).min(64 - b);
                words[w] |= (u64::MAX >> (64 - n)) << b;
                i += n;
            }
        }
        Self { words }
    }

    /// Whether `i` is in one of the runs.
    pub fn contains(&self, i: u32) -> bool {
        self.words
            .get(i as usize / 64)
            .is_some_and(|w| w >> (i % 64) & 1 == 1)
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

    /// Bits set from many tasks, many twice, read out as the sorted set of what was set,
    /// with ranks their places; `set` says true once per bit.
    #[test]
    fn bits_set_in_parallel_read_out_sorted_and_ranked() {
        for len in [0usize, 1, 63, 64, 65, 200_000] {
            let bits = AtomicBits::new(len);
            let wanted: Vec<usize> = (0..len).filter(|i| (i * 7919) % 13 < 4).collect();
            let (firsts, markers): (Vec<usize>, Vec<Vec<u32>>) = (0..8)
                .into_par_iter()
                .map(|task| {
                    let mut m = bits.marker();
                    // each task marks a half of the bits, overlapping the others'
                    let mine = wanted.iter().skip(task % 2).step_by(2);
                    let firsts = mine.filter(|&&i| m.set(i)).count();
                    assert!(!m.set(len), "past the end");
                    (firsts, m.into_words())
                })
                .unzip();
            assert_eq!(firsts.iter().sum::<usize>(), wanted.len(), "len {len}");
            let marked = bits.marked(markers);
            let (ones, ranks) = marked.ones_ranked();
            let want: Vec<u32> = wanted.iter().map(|&i| i as u32).collect();
            assert_eq!(ones, want, "len {len}");
            for (place, &i) in wanted.iter().enumerate() {
                assert_eq!(ranks.rank(i), place as u32);
            }
            let shifted: Vec<u32> = want.iter().map(|i| i + 10).collect();
            assert_eq!(marked.ones(10), shifted);
            // the same through `mark` (items marking a bit each, many twice), and plain sets
            let again = AtomicBits::new(len);
            let twice: Vec<usize> = wanted.iter().chain(&wanted).copied().collect();
            let marked = again.mark(&twice, 97, |&i, m| {
                m.set(i);
            });
            assert_eq!(marked.ones(0), want, "len {len}");
            let plain = AtomicBits::new(len);
            assert!(wanted.iter().all(|&i| plain.set(i)));
            assert!(!wanted.iter().any(|&i| plain.set(i)));
            assert!(!plain.set(len), "past the end");
        }
    }

    /// Run bits hold exactly the members of their runs below their length, across word
    /// boundaries, empty and overlapping runs and runs past the end.
    #[test]
    fn run_bits_hold_the_runs_members() {
        for len in [0usize, 1, 63, 64, 65, 130, 1000] {
            let runs: Vec<Range<u32>> = vec![0..0, 1..2, 3..63, 60..70, 127..129, 200..1200];
            let bits = RunBits::new(len, &runs);
            for i in 0..len as u32 + 70 {
                let want = (i as usize) < len && runs.iter().any(|r| r.contains(&i));
                assert_eq!(bits.contains(i), want, "len {len}, {i}");
            }
        }
        let whole = RunBits::new(128, std::slice::from_ref(&(0..128)));
        assert!((0..128).all(|i| whole.contains(i)) && !whole.contains(128));
    }
}
