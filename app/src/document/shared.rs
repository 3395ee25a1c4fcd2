//! Read-only arrays shared between owners without copies.
//!
//! A 10M-vertex mesh holds its loaded positions (120 MB) and triangles (240 MB) in the vertex
//! set, its world triangles again in the geometry, and both once more in the source file's
//! buffer that the lossless export writes back. None of them is written after the load, so a
//! [`SharedArray`] lets them be one allocation: either an array of its own behind an `Arc`, or
//! a view of a source buffer's bytes whose bits were checked to be the array's.

use bytemuck::Pod;
use std::fmt;
use std::ops::{Deref, Range};
use std::sync::Arc;

/// The bytes of a file's buffer, shared by the source (for export) and the arrays viewing it.
pub type SharedBytes = Arc<Vec<u8>>;

/// An immutable array of `T`: cloning it clones a reference, never the elements.
#[derive(Clone)]
pub struct SharedArray<T: Pod> {
    backing: Backing<T>,
}

#[derive(Clone)]
enum Backing<T: Pod> {
    Owned(Arc<[T]>),
    /// `len` elements at byte `start` of `bytes` (aligned for `T`: checked when made).
    Bytes {
        bytes: SharedBytes,
        start: usize,
        len: usize,
    },
}

impl<T: Pod> SharedArray<T> {
    /// A view of `bytes[range]` as elements of `T`, if the range holds whole, aligned elements
    /// and they equal `expected` bit for bit (so the view can stand in for an array read from
    /// those bytes by any decoder, whatever it did).
    pub fn view_if_equal(bytes: &SharedBytes, range: Range<usize>, expected: &[T]) -> Option<Self> {
        let slice = bytes.get(range.clone())?;
        let elements: &[T] = bytemuck::try_cast_slice(slice).ok()?;
        (bytemuck::cast_slice::<T, u8>(elements) == bytemuck::cast_slice::<T, u8>(expected)).then(
            || Self {
                backing: Backing::Bytes {
                    bytes: Arc::clone(bytes),
                    start: range.start,
                    len: elements.len(),
                },
            },
        )
    }

    /// Whether the two are the same allocation (not merely equal).
    pub fn shares_with(&self, other: &Self) -> bool {
        std::ptr::eq(self.as_ptr(), other.as_ptr()) && self.len() == other.len()
    }

    /// Whether this views a source buffer rather than owning its elements.
    pub fn is_view(&self) -> bool {
        matches!(self.backing, Backing::Bytes { .. })
    }
}

impl<T: Pod> Deref for SharedArray<T> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        match &self.backing {
            Backing::Owned(v) => v,
            Backing::Bytes { bytes, start, len } => {
                bytemuck::cast_slice(&bytes[*start..*start + len * size_of::<T>()])
            }
        }
    }
}

impl<T: Pod> SharedArray<T> {
    /// The elements.
    pub fn as_slice(&self) -> &[T] {
        self
    }
}

impl<'a, T: Pod> IntoIterator for &'a SharedArray<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;

    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<'a, T: Pod + Sync> rayon::iter::IntoParallelIterator for &'a SharedArray<T> {
    type Item = &'a T;
    type Iter = rayon::slice::Iter<'a, T>;

    fn into_par_iter(self) -> Self::Iter {
        self.as_slice().into_par_iter()
    }
}

impl<T: Pod> From<Vec<T>> for SharedArray<T> {
    fn from(v: Vec<T>) -> Self {
        Self {
            backing: Backing::Owned(v.into()),
        }
    }
}

impl<T: Pod> Default for SharedArray<T> {
    fn default() -> Self {
        Vec::new().into()
    }
}

impl<T: Pod + fmt::Debug> fmt::Debug for SharedArray<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<T: Pod + PartialEq> PartialEq for SharedArray<T> {
    fn eq(&self, other: &Self) -> bool {
        self[..] == other[..]
    }
}

impl<T: Pod + PartialEq> PartialEq<Vec<T>> for SharedArray<T> {
    fn eq(&self, other: &Vec<T>) -> bool {
        self[..] == other[..]
    }
}

impl<T: Pod + PartialEq, const N: usize> PartialEq<[T; N]> for SharedArray<T> {
    fn eq(&self, other: &[T; N]) -> bool {
        self[..] == other[..]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_is_the_buffers_bytes_and_only_when_they_are_the_array() {
        let values: Vec<u32> = vec![7, 0xdead_beef, 3];
        let mut bytes = vec![0u8; 4];
        bytes.extend(values.iter().flat_map(|v| v.to_le_bytes()));
        let bytes: SharedBytes = Arc::new(bytes);
        let view = SharedArray::view_if_equal(&bytes, 4..16, &values).expect("aligned and equal");
        assert!(view.is_view());
        assert_eq!(view, values);
        assert!(std::ptr::eq(
            view.as_ptr().cast::<u8>(),
            bytes[4..].as_ptr()
        ));
        // a clone is the same allocation
        assert!(view.clone().shares_with(&view));
        assert!(!SharedArray::from(values.clone()).shares_with(&view));
        // different bits, a partial element, a misaligned start, a range past the end
        assert!(SharedArray::view_if_equal(&bytes, 4..16, &[7u32, 0xdead_beef, 4]).is_none());
        assert!(SharedArray::<u32>::view_if_equal(&bytes, 4..15, &values[..2]).is_none());
        assert!(SharedArray::<u32>::view_if_equal(&bytes, 5..9, &[0]).is_none());
        assert!(SharedArray::<u32>::view_if_equal(&bytes, 8..20, &values).is_none());
    }

    #[test]
    fn an_owned_array_derefs_to_its_elements() {
        let a: SharedArray<[u32; 3]> = vec![[1, 2, 3], [4, 5, 6]].into();
        assert!(!a.is_view());
        assert_eq!(a.len(), 2);
        assert_eq!(a[1], [4, 5, 6]);
        assert_eq!(SharedArray::<u32>::default().len(), 0);
    }
}
