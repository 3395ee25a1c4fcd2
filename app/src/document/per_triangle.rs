//! A value for each world triangle (its instance, its surface), stored as runs.
//!
//! Triangles are laid out instance by instance, and within an instance a material covers long
//! stretches, so a 20M-triangle mesh has a handful of runs: 8 bytes a run instead of 4 bytes a
//! triangle for each such array (160 MB at 10M vertices).

use std::iter::{repeat_n, zip};

/// `len` values, equal within each run: run k covers triangles `starts[k]..starts[k + 1]`
/// (the last up to `len`) and has value `values[k]`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PerTriangle {
    starts: Vec<u32>,
    values: Vec<u32>,
    len: usize,
}

impl PerTriangle {
    /// `value` for each of `len` triangles.
    pub fn uniform(value: u32, len: usize) -> Self {
        repeat_n(value, len).collect()
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The value of triangle `t` (`None` past the end).
    pub fn get(&self, t: usize) -> Option<u32> {
        if t >= self.len {
            return None;
        }
        let run = self.starts.partition_point(|&s| s as usize <= t) - 1;
        Some(self.values[run])
    }

    /// Each run as (value, its triangles), in order.
    pub fn runs(&self) -> impl Iterator<Item = (u32, std::ops::Range<usize>)> + '_ {
        let ends = self.starts.iter().skip(1).map(|&s| s as usize);
        zip(
            zip(&self.values, &self.starts),
            ends.chain(std::iter::once(self.len)),
        )
        .map(|((&v, &s), e)| (v, s as usize..e))
    }

    /// Every value in triangle order.
    pub fn iter(&self) -> impl Iterator<Item = u32> + '_ {
        self.runs().flat_map(|(v, r)| repeat_n(v, r.len()))
    }

    /// Every value in triangle order, as an array.
    pub fn to_vec(&self) -> Vec<u32> {
        self.iter().collect()
    }
}

impl FromIterator<u32> for PerTriangle {
    fn from_iter<I: IntoIterator<Item = u32>>(values: I) -> Self {
        let mut out = Self::default();
        for v in values {
            if out.values.last() != Some(&v) {
                out.starts.push(out.len as u32);
                out.values.push(v);
            }
            out.len += 1;
        }
        out
    }
}

impl<const N: usize> PartialEq<[u32; N]> for PerTriangle {
    fn eq(&self, other: &[u32; N]) -> bool {
        self.len == N && self.iter().eq(other.iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn runs_hold_each_triangles_value() {
        let p: PerTriangle = [3, 3, 0, 0, 0, 7, 3].into_iter().collect();
        assert_eq!(p.len(), 7);
        assert_eq!(p.runs().count(), 4);
        assert_eq!(
            p.runs().collect::<Vec<_>>(),
            [(3, 0..2), (0, 2..5), (7, 5..6), (3, 6..7)]
        );
        assert_eq!((0..8).map(|t| p.get(t)).collect::<Vec<_>>(), {
            let mut want: Vec<_> = [3, 3, 0, 0, 0, 7, 3].map(Some).to_vec();
            want.push(None);
            want
        });
        assert_eq!(p, [3, 3, 0, 0, 0, 7, 3]);
        assert_eq!(PerTriangle::uniform(2, 3), [2, 2, 2]);
        assert!(PerTriangle::default().is_empty());
        assert_eq!(PerTriangle::default().get(0), None);
    }

    proptest! {
        #[test]
        fn any_values_read_back(values in proptest::collection::vec(0u32..4, 0..200)) {
            let p: PerTriangle = values.iter().copied().collect();
            prop_assert_eq!(p.to_vec(), values.clone());
            for (t, &v) in values.iter().enumerate() {
                prop_assert_eq!(p.get(t), Some(v));
            }
            prop_assert_eq!(p.get(values.len()), None);
        }
    }
}
