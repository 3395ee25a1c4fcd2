//! Painted masks and connected parts: what protects vertices from a brush.
//!
//! A vertex set's mask is a value in [0, 1] per vertex (empty: nothing masked); a stroke's
//! field is multiplied by 1 − mask. Masks live beside the positions, never in an exported
//! file unless the user asks for a vertex-colour channel.

use super::geometry::VertexSet;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::HashMap;

/// How much a mask dab adds at `t` = distance / radius: 1 at the centre, 0 at the rim, with
/// zero slope at both (so strokes of overlapping dabs leave no visible rings).
pub fn dab_falloff(t: f32) -> f32 {
    if !(0.0..1.0).contains(&t) {
        return 0.0;
    }
    let s = 1.0 - t * t;
    s * s
}

/// Paints (or with `erase`, removes) mask around `centers` within `radius`: each vertex's
/// value becomes the largest of its own and the dab's (the smallest of its own and one minus
/// the dab's when erasing), so a stroke does not depend on how many events the pointer sent.
/// `world` holds the set's vertices in the frame of the centres. Returns whether any value
/// changed.
pub fn paint(
    mask: &mut Vec<f32>,
    world: &[Vec3],
    centers: &[Vec3],
    radius: f32,
    erase: bool,
) -> bool {
    if radius <= 0.0 || !radius.is_finite() || centers.is_empty() {
        return false;
    }
    if mask.len() != world.len() {
        if erase {
            return false;
        }
        *mask = vec![0.0; world.len()];
    }
    let r2 = radius * radius;
    mask.par_iter_mut()
        .zip(world.par_iter())
        .map(|(m, p)| {
            // the nearest centre: the same number for a vertex and its mirror image, whose
            // distances to the mirrored centres are the same set
            let d2 = centers
                .iter()
                .map(|c| (*p - *c).length_squared())
                .fold(f32::INFINITY, f32::min);
            if d2 >= r2 {
                return false;
            }
            let dab = dab_falloff((d2 / r2).sqrt());
            let new = if erase { m.min(1.0 - dab) } else { m.max(dab) };
            let changed = new.to_bits() != m.to_bits();
            *m = new;
            changed
        })
        .reduce(|| false, |a, b| a || b)
}

/// `1 − mask` for every vertex (a set with no mask becomes fully masked).
pub fn invert(mask: &mut Vec<f32>, len: usize) {
    if mask.len() != len {
        *mask = vec![0.0; len];
    }
    for m in mask.iter_mut() {
        *m = 1.0 - *m;
    }
}

/// One pass of neighbour averaging: each vertex takes the mean of itself and the vertices it
/// shares an edge with, where coincident vertices (UV seams) count as one.
pub fn smooth(mask: &mut [f32], set: &VertexSet) {
    let n = set.positions.len();
    if mask.len() != n {
        return;
    }
    let weld = weld(&set.positions);
    let groups = weld.iter().copied().max().map_or(0, |g| g as usize + 1);
    // one value per welded point: the mean of its vertices'
    let mut value = vec![0.0f32; groups];
    let mut count = vec![0u32; groups];
    for v in 0..n {
        value[weld[v] as usize] += mask[v];
        count[weld[v] as usize] += 1;
    }
    for (v, c) in value.iter_mut().zip(&count) {
        *v /= (*c).max(1) as f32;
    }
    let mut sum = value.clone();
    let mut weight = vec![1.0f32; groups];
    let mut seen = std::collections::HashSet::new();
    for t in &set.triangles {
        let g = t.map(|v| weld[v as usize]);
        for (a, b) in [(g[0], g[1]), (g[1], g[2]), (g[2], g[0])] {
            if a == b || !seen.insert((a.min(b), a.max(b))) {
                continue;
            }
            sum[a as usize] += value[b as usize];
            sum[b as usize] += value[a as usize];
            weight[a as usize] += 1.0;
            weight[b as usize] += 1.0;
        }
    }
    for v in 0..n {
        let g = weld[v] as usize;
        mask[v] = (sum[g] / weight[g]).clamp(0.0, 1.0);
    }
}

/// Vertex → welded point: coincident vertices (bit-identical positions) share a number.
fn weld(positions: &[Vec3]) -> Vec<u32> {
    let mut ids: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len());
    positions
        .iter()
        .map(|p| {
            let key = p.to_array().map(|c| if c == 0.0 { 0 } else { c.to_bits() });
            let next = ids.len() as u32;
            *ids.entry(key).or_insert(next)
        })
        .collect()
}

/// The connected part of every vertex: vertices joined by triangles, or at the same position
/// (a UV seam splits vertices, not the surface), share a number. Parts are numbered from 0 in
/// the order of their lowest vertex.
pub fn components(set: &VertexSet) -> Vec<u32> {
    let n = set.positions.len();
    let weld = weld(&set.positions);
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            let up = parent[parent[v as usize] as usize];
            parent[v as usize] = up;
            v = up;
        }
        v
    }
    let union = |parent: &mut Vec<u32>, a: u32, b: u32| {
        let (ra, rb) = (find(parent, a), find(parent, b));
        if ra != rb {
            parent[ra.max(rb) as usize] = ra.min(rb);
        }
    };
    // the first vertex at each welded point stands for it
    let mut first = vec![u32::MAX; n];
    for v in 0..n as u32 {
        let w = weld[v as usize] as usize;
        if first[w] == u32::MAX {
            first[w] = v;
        } else {
            union(&mut parent, first[w], v);
        }
    }
    for t in &set.triangles {
        if t.iter().all(|&v| (v as usize) < n) {
            union(&mut parent, t[0], t[1]);
            union(&mut parent, t[1], t[2]);
        }
    }
    let mut number = vec![u32::MAX; n];
    let mut next = 0u32;
    (0..n as u32)
        .map(|v| {
            let r = find(&mut parent, v) as usize;
            if number[r] == u32::MAX {
                number[r] = next;
                next += 1;
            }
            number[r]
        })
        .collect()
}

/// How many connected parts `components` found.
pub fn count(components: &[u32]) -> usize {
    components
        .iter()
        .copied()
        .max()
        .map_or(0, |m| m as usize + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_triangles_and_a_seam() -> VertexSet {
        // triangles 0-1-2 and 3-4-5, where 3 sits on 2 (a seam): one part; 6-7-8 apart
        let p = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(5.0, 0.0, 0.0),
            Vec3::new(6.0, 0.0, 0.0),
            Vec3::new(5.0, 1.0, 0.0),
        ];
        VertexSet::new(p, vec![[0, 1, 2], [3, 4, 5], [6, 7, 8]], None)
    }

    #[test]
    fn seams_join_parts_and_gaps_separate_them() {
        let set = two_triangles_and_a_seam();
        let c = components(&set);
        assert_eq!(c, vec![0, 0, 0, 0, 0, 0, 1, 1, 1]);
        assert_eq!(count(&c), 2);
    }

    #[test]
    fn painting_takes_the_largest_and_erasing_the_smallest() {
        let world: Vec<Vec3> = (0..5).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect();
        let mut mask = Vec::new();
        assert!(paint(&mut mask, &world, &[Vec3::ZERO], 2.0, false));
        assert_eq!(mask[0], 1.0);
        assert_eq!(mask[1], dab_falloff(0.5));
        assert_eq!(mask[2], 0.0);
        // the same dab again changes nothing
        assert!(!paint(&mut mask, &world, &[Vec3::ZERO], 2.0, false));
        assert!(paint(&mut mask, &world, &[Vec3::ZERO], 1.0, true));
        assert_eq!(mask[0], 0.0);
        assert_eq!(mask[1], dab_falloff(0.5));
        invert(&mut mask, 5);
        assert_eq!(mask[0], 1.0);
        assert_eq!(mask[4], 1.0);
    }

    #[test]
    fn smoothing_averages_over_edges_and_across_seams() {
        let set = two_triangles_and_a_seam();
        let mut mask = vec![0.0; 9];
        mask[0] = 1.0;
        smooth(&mut mask, &set);
        // vertex 0 and its two neighbours: 1/3 each; the seam point (2 and 3) counts once
        assert!((mask[0] - 1.0 / 3.0).abs() < 1e-6);
        assert!((mask[1] - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(mask[2], mask[3]);
        assert!(mask[2] > 0.0 && mask[4] == 0.0 && mask[6] == 0.0);
    }
}
