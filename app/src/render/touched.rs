//! The triangles that strokes may have moved since the mesh's triangles were last laid out,
//! stroke by stroke: what the viewport draws two-sided beside its culled index buffer (see
//! [`super::TouchedDraws`]) until a full layout that includes those strokes takes over.

use super::TouchedDraws;
use super::facing;
use super::order::TriangleOrder;
use crate::document::Geometry;

/// Per stroke since the layout (by the viewport's count of strokes), its triangles.
#[derive(Debug, Clone, Default)]
pub struct TouchedSince {
    /// (stroke, ascending world triangle indices), strokes ascending.
    strokes: Vec<(u64, Vec<u32>)>,
}

impl TouchedSince {
    /// The world triangles (ascending, as [`crate::document::stroke::Stroke::world_triangles`]
    /// and [`crate::document::Geometry::triangles_around`] list them) that `stroke` may move; a stroke that reached new vertices replaces what
    /// it had.
    pub fn set(&mut self, stroke: u64, triangles: Vec<u32>) {
        match self.strokes.last_mut() {
            Some((last, had)) if *last == stroke => *had = triangles,
            _ => self.strokes.push((stroke, triangles)),
        }
    }

    /// A layout took in every stroke up to `stroke`: the later ones stay.
    pub fn laid_out_up_to(&mut self, stroke: u64) {
        self.strokes.retain(|&(s, _)| s > stroke);
    }

    /// A layout took in every stroke.
    pub fn clear(&mut self) {
        self.strokes.clear();
    }

    /// Whether no stroke since the layout touched a triangle.
    pub fn is_empty(&self) -> bool {
        self.strokes.iter().all(|(_, t)| t.is_empty())
    }

    /// Every stroke's triangles, ascending, each once.
    pub fn union(&self) -> Vec<u32> {
        match self.strokes.as_slice() {
            [] => Vec::new(),
            [(_, only)] => only.clone(),
            all => {
                let mut ids: Vec<u32> = all.iter().flat_map(|(_, t)| t).copied().collect();
                ids.sort_unstable();
                ids.dedup();
                ids
            }
        }
    }

    /// Their two-sided draws in `order` (made from `geometry`'s world triangles), with the
    /// edges that the wireframe's list lacks when `on_kept` holds the vertices of the
    /// triangles uploaded ([`facing::vertices_on`]).
    pub fn draws(
        &self,
        order: &TriangleOrder,
        geometry: &Geometry,
        on_kept: Option<&[bool]>,
    ) -> TouchedDraws {
        let (triangles, draws) = order.two_sided(
            &self.union(),
            &geometry.world_triangles,
            &geometry.triangle_surface,
        );
        let edges = on_kept.map_or_else(Vec::new, |on| facing::edges_beside(on, &triangles));
        TouchedDraws {
            triangles,
            draws,
            edges,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strokes_since_the_layout_add_up_and_leave_once_laid_out() {
        let mut since = TouchedSince::default();
        assert!(since.is_empty() && since.union().is_empty());
        since.set(1, vec![2, 5]);
        since.set(1, vec![2, 5, 9]); // the flow reached further
        since.set(2, vec![0, 5]);
        assert_eq!(since.union(), [0, 2, 5, 9]);
        since.laid_out_up_to(1);
        assert_eq!(since.union(), [0, 5]);
        since.set(3, Vec::new());
        since.laid_out_up_to(2);
        assert!(since.is_empty());
        since.set(4, vec![7]);
        since.clear();
        assert!(since.is_empty());
    }
}
