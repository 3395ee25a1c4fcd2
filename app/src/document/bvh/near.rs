//! The vertices within a radius of some centres, found through the tree's boxes: how a
//! stroke's press finds the vertices it may move in time that grows with what it reaches,
//! where a scan of every vertex took tens of milliseconds at 10M vertices.
//!
//! The answer is the scan's ([`crate::document::field::near`]) to the bit, wherever the
//! tree is conservative for the positions (as it is for picking: refitted after each edit,
//! boxes grown by the slack) and every vertex is a corner of a triangle with finite corners
//! or names no triangle at all (then [`Bvh::loose`] lists it). A finite vertex whose every
//! triangle has a non-finite corner can be missed: only a stroke's preview would then skip it
//! (the stroke's end moves every vertex).

use super::{Bvh, Node};
use crate::document::bits::{AtomicBits, Marker};
use glam::Vec3;
use rayon::prelude::*;
use std::ops::Range;

/// The vertices of `num_vertices` that no triangle names, ascending.
pub(super) fn loose_vertices(num_vertices: usize, triangles: &[[u32; 3]]) -> Vec<u32> {
    let mut named = vec![0u64; num_vertices.div_ceil(64)];
    for &v in triangles.iter().flatten() {
        if let Some(word) = named.get_mut(v as usize / 64) {
            *word |= 1 << (v % 64);
        }
    }
    (0..num_vertices as u32)
        .filter(|&v| named[v as usize / 64] >> (v % 64) & 1 == 0)
        .collect()
}

/// The scan's test: `p` within `radius` of one of `centers` (the same arithmetic).
fn within(p: Vec3, centers: &[Vec3], r2: f32) -> bool {
    centers.iter().any(|c| (p - *c).length_squared() <= r2)
}

/// Whether `node`'s box, grown by `slack`, may hold a point within the squared radius `r2`
/// of `c`. Rounding is monotone, so for a point in the box each coordinate's gap is at most
/// the point's distance as the scan computes it; `r2` is widened besides.
fn meets(node: &Node, c: Vec3, r2: f32, slack: f32) -> bool {
    let (lo, hi) = (node.min - Vec3::splat(slack), node.max + Vec3::splat(slack));
    // an empty (inverted) box gives positive gaps on both sides: it meets nothing near
    let gap = (lo - c).max(c - hi).max(Vec3::ZERO);
    gap.length_squared() <= r2 * (1.0 + 1e-3)
}

impl Bvh {
    /// The vertices of `range` (world vertices of `positions`, the positions the tree
    /// follows, and `triangles`, the slice it was built with) within `radius` of any of
    /// `centers`, ascending, each once: [`crate::document::field::near`] of that range
    /// (see the module docs for when the two agree), in world indices.
    pub fn vertices_near(
        &self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        range: Range<u32>,
        centers: &[Vec3],
        radius: f32,
    ) -> Vec<u32> {
        let r2 = radius * radius;
        // vertices tested and vertices found, as bits over the range, read out in order at
        // the end: the subtrees are searched in parallel, and a vertex shared by several
        // triangles is tested once
        let (tested, found) = (AtomicBits::new(range.len()), AtomicBits::new(range.len()));
        let take = |v: u32, finds: &mut Marker| {
            if range.contains(&v) {
                let k = (v - range.start) as usize;
                if tested.set(k)
                    && positions
                        .get(v as usize)
                        .is_some_and(|&p| within(p, centers, r2))
                {
                    finds.set(k);
                }
            }
        };
        let mut finds = found.marker();
        for &v in &self.loose {
            take(v, &mut finds);
        }
        let mut marks = vec![finds.into_words()];
        let meets_any = |node: &Node| centers.iter().any(|&c| meets(node, c, r2, self.slack));
        // an inner node's children whose boxes meet the brush
        let children = |current: usize, into: &mut Vec<usize>| {
            let node = &self.nodes[current];
            for child in [current + 1, current + node.index as usize] {
                if self.nodes.get(child).is_some_and(meets_any) {
                    into.push(child);
                }
            }
        };
        // the boxes that meet, split breadth first until there are enough subtrees to share
        let mut frontier = Vec::new();
        if self.nodes.first().is_some_and(meets_any) {
            frontier.push(0usize);
        }
        let mut leaves = Vec::new();
        while !frontier.is_empty() && frontier.len() < SUBTREES {
            let mut next = Vec::with_capacity(2 * frontier.len());
            for current in frontier {
                if self.nodes[current].count > 0 {
                    leaves.push(current);
                } else {
                    children(current, &mut next);
                }
            }
            frontier = next;
        }
        frontier.extend(leaves);
        let subtrees: Vec<Vec<u32>> = frontier
            .into_par_iter()
            .map(|root| {
                let mut finds = found.marker();
                let mut stack = vec![root];
                while let Some(current) = stack.pop() {
                    let node = &self.nodes[current];
                    if node.count > 0 {
                        let first = node.index as usize;
                        for &t in self
                            .order
                            .get(first..first + node.count as usize)
                            .unwrap_or_default()
                        {
                            for &v in triangles.get(t as usize).into_iter().flatten() {
                                take(v, &mut finds);
                            }
                        }
                    } else {
                        children(current, &mut stack);
                    }
                }
                finds.into_words()
            })
            .collect();
        marks.extend(subtrees);
        found.marked(marks).ones(range.start)
    }
}

/// Subtrees [`Bvh::vertices_near`] splits its search into (a few per thread, so that they
/// balance).
const SUBTREES: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::field::near;

    /// A wavy grid of `n` × `n` vertices, two triangles a quad, and `loose` vertices no
    /// triangle names scattered over it.
    fn mesh(n: u32, loose: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut p: Vec<Vec3> = (0..n * n)
            .map(|v| {
                let (x, y) = ((v % n) as f32 / n as f32, (v / n) as f32 / n as f32);
                Vec3::new(x, y, 0.1 * (7.0 * x).sin() * (5.0 * y).cos())
            })
            .collect();
        let mut t = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let a = y * n + x;
                t.extend([[a, a + 1, a + n], [a + 1, a + n + 1, a + n]]);
            }
        }
        p.extend((0..loose).map(|k| Vec3::new(k as f32 * 0.13 % 1.0, k as f32 * 0.29 % 1.0, 0.0)));
        (p, t)
    }

    /// Every few centres and radii, the whole range and a part of it.
    fn check(tree: &Bvh, p: &[Vec3], t: &[[u32; 3]], when: &str) {
        let n = p.len() as u32;
        let mut checked = 0;
        for k in 0..24 {
            let a = k as f32 * 0.41;
            let centers: Vec<Vec3> = (0..1 + k % 3)
                .map(|j| {
                    Vec3::new(
                        (a + j as f32 * 0.3).sin() * 0.6 + 0.5,
                        (a * 1.7).cos() * 0.6 + 0.5,
                        0.05,
                    )
                })
                .collect();
            let radius = [0.0, 0.01, 0.05, 0.2, 2.0][k % 5];
            for range in [0..n, n / 3..n / 2 + 7, 0..0] {
                let (lo, hi) = (range.start as usize, range.end as usize);
                let want: Vec<u32> = near(&p[lo..hi], &centers, radius)
                    .into_iter()
                    .map(|v| v + range.start)
                    .collect();
                let got = tree.vertices_near(p, t, range.clone(), &centers, radius);
                assert_eq!(
                    got, want,
                    "{when}: centres {centers:?}, radius {radius}, {range:?}"
                );
                checked += want.len();
            }
        }
        assert!(checked > 1000, "{when}: only {checked} found");
    }

    #[test]
    fn the_tree_finds_the_vertices_a_scan_finds() {
        let (p, t) = mesh(60, 40);
        let tree = Bvh::build(&p, &t);
        assert_eq!(tree.loose.len(), 40);
        check(&tree, &p, &t, "as built");
    }

    #[test]
    fn loose_vertices_are_those_no_triangle_names() {
        assert_eq!(loose_vertices(6, &[[0, 2, 3], [3, 2, 9]]), [1, 4, 5]);
        assert!(loose_vertices(0, &[]).is_empty());
    }

    /// After a local edit and its region refit (far vertices drifting within the slack), and
    /// after a full refit, the tree still finds what the scan finds where they now are.
    #[test]
    fn the_tree_finds_them_after_refits() {
        let (mut p, t) = mesh(50, 10);
        let mut tree = Bvh::build(&p, &t);
        // a bump around (0.5, 0.5), which moves its vertices far, and a drift of the others
        let (c, drift) = (Vec3::new(0.5, 0.5, 0.0), 2e-6);
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for q in &mut p {
            let d = q.truncate().distance(c.truncate());
            if d < 0.2 {
                (lo, hi) = (lo.min(*q), hi.max(*q));
                *q += Vec3::new(0.05, -0.03, 0.3) * (1.0 - d / 0.2);
            } else {
                *q += Vec3::splat(drift);
            }
        }
        tree.refit_region(&p, &t, (lo, hi), drift);
        assert!(tree.slack > 0.0);
        check(&tree, &p, &t, "region refit");
        tree.refit(&p, &t);
        check(&tree, &p, &t, "full refit");
    }
}
