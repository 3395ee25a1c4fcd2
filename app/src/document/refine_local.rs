//! Subdivision of only the triangles within a brush's reach ([`super::refine`]'s local
//! variant), by red-green refinement: the chosen ("red") triangles split 1-to-4 at their edge
//! midpoints; a neighbour with two or three split edges turns red too (repeated until none
//! has), and one with a single split edge is bisected 1-to-2 ("green") from that edge's
//! midpoint to the opposite corner. Every edge is split on both sides or on neither, so the
//! mesh stays conforming: no T-junctions, no cracks.
//!
//! The new vertices sit at the edge midpoints and the old ones stay where they are (no Loop
//! smoothing): smoothing only a patch would pull it away from its unrefined surroundings and
//! leave a visible step at the patch's border, while midpoints keep the surface exactly where
//! it was and simply give the brush vertices to move. Chosen triangles: those whose closest
//! point to the centre, in any placement of the set, is within the radius.

use glam::{Mat4, Vec3};
use std::collections::HashMap;

/// How one round splits a parent triangle (a, b, c), per parent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// Kept as it is.
    Keep,
    /// Bisected at the midpoint of edge k (from corner k to corner k + 1).
    Halve(u8),
    /// Split in four, in [`super::subdivide::loop_step`]'s order.
    Four,
}

/// A child's corner: one of the parent's corners, or the midpoint of its edge k → k + 1.
#[derive(Debug, Clone, Copy)]
enum Point {
    Corner(u8),
    Mid(u8),
}

use Point::{Corner as C, Mid as M};

const KEEP: &[[Point; 3]] = &[[C(0), C(1), C(2)]];
const FOUR: &[[Point; 3]] = &[
    [C(0), M(0), M(2)],
    [C(1), M(1), M(0)],
    [C(2), M(2), M(1)],
    [M(0), M(1), M(2)],
];
const HALVES: [&[[Point; 3]]; 3] = [
    &[[C(0), M(0), C(2)], [M(0), C(1), C(2)]],
    &[[C(1), M(1), C(0)], [M(1), C(2), C(0)]],
    &[[C(2), M(2), C(1)], [M(2), C(0), C(1)]],
];

impl Split {
    fn pattern(self) -> &'static [[Point; 3]] {
        match self {
            Split::Keep => KEEP,
            Split::Halve(k) => HALVES[usize::from(k % 3)],
            Split::Four => FOUR,
        }
    }

    /// How many children it makes.
    pub fn children(self) -> usize {
        self.pattern().len()
    }
}

/// The children's corner values of every parent (`values[t]` split as `splits[t]`), with `mid`
/// making an edge's midpoint value.
pub fn expand<T: Copy>(
    values: &[[T; 3]],
    splits: &[Split],
    mid: impl Fn(T, T) -> T,
) -> Vec<[T; 3]> {
    let mut out = Vec::with_capacity(values.len() * 2);
    for (v, s) in values.iter().zip(splits) {
        for child in s.pattern() {
            out.push(child.map(|p| match p {
                C(k) => v[usize::from(k)],
                M(k) => {
                    let k = usize::from(k);
                    mid(v[k], v[(k + 1) % 3])
                }
            }));
        }
    }
    out
}

/// Where each parent's children start in the round's output, and one past the last.
pub fn child_starts(splits: &[Split]) -> Vec<usize> {
    let mut starts = Vec::with_capacity(splits.len() + 1);
    let mut at = 0;
    starts.push(0);
    for s in splits {
        at += s.children();
        starts.push(at);
    }
    starts
}

/// The point of triangle (a, b, c) nearest to `p` (Ericson, Real-Time Collision Detection
/// 5.1.5).
fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom.abs() <= f32::MIN_POSITIVE {
        // degenerate: the nearest of its corners will do
        return [a, b, c]
            .into_iter()
            .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
            .unwrap_or(a);
    }
    a + ab * (vb / denom) + ac * (vc / denom)
}

/// The triangles (of local `positions`) that come within `radius` of any of the world points
/// `centers` (the brush and its mirror images) in any of the set's placements `frames`.
pub fn within_reach(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    frames: &[Mat4],
    centers: &[Vec3],
    radius: f32,
) -> Vec<bool> {
    triangles
        .iter()
        .map(|t| {
            frames.iter().any(|m| {
                let [a, b, c] = t.map(|v| m.transform_point3(positions[v as usize]));
                centers
                    .iter()
                    .any(|&p| closest_on_triangle(p, a, b, c).distance(p) <= radius)
            })
        })
        .collect()
}

/// One red-green round: each parent's split, the new triangles, and the ends of each split
/// edge (its midpoint is vertex `num_vertices + i`).
pub type RedGreen = (Vec<Split>, Vec<[u32; 3]>, Vec<(u32, u32)>);

/// One red-green round of `triangles` with `red` chosen (see the module docs). New vertices
/// are numbered from `num_vertices` on, one per split edge, in the order of the third value.
pub fn red_green(num_vertices: usize, triangles: &[[u32; 3]], mut red: Vec<bool>) -> RedGreen {
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    // per undirected edge, every triangle on it (two on a manifold, more where parts meet)
    let mut faces_of: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for (f, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            faces_of
                .entry(key(t[k], t[(k + 1) % 3]))
                .or_default()
                .push(f as u32);
        }
    }
    let mut split: HashMap<(u32, u32), u32> = HashMap::new();
    let mut queue: Vec<u32> = (0..triangles.len() as u32)
        .filter(|&f| red[f as usize])
        .collect();
    while let Some(f) = queue.pop() {
        let t = triangles[f as usize];
        for k in 0..3 {
            let e = key(t[k], t[(k + 1) % 3]);
            if split.contains_key(&e) {
                continue;
            }
            split.insert(e, 0);
            for &g in faces_of.get(&e).map_or(&[][..], Vec::as_slice) {
                if red[g as usize] {
                    continue;
                }
                let u = triangles[g as usize];
                let n = (0..3)
                    .filter(|&j| split.contains_key(&key(u[j], u[(j + 1) % 3])))
                    .count();
                if n >= 2 {
                    red[g as usize] = true;
                    queue.push(g);
                }
            }
        }
    }
    // number the midpoints in triangle order, so the result does not depend on hashing
    let mut midpoints = Vec::with_capacity(split.len());
    for t in triangles {
        for k in 0..3 {
            let e = key(t[k], t[(k + 1) % 3]);
            if let Some(slot) = split.get_mut(&e)
                && *slot == 0
            {
                midpoints.push(e);
                *slot = (num_vertices + midpoints.len()) as u32; // 1 past, so 0 means unset
            }
        }
    }
    let mid = |a: u32, b: u32| split.get(&key(a, b)).map(|&s| s - 1);
    let mut splits = Vec::with_capacity(triangles.len());
    let mut out = Vec::with_capacity(triangles.len() * 2);
    for (f, &t) in triangles.iter().enumerate() {
        let edge = |k: usize| mid(t[k], t[(k + 1) % 3]);
        let s = if red[f] {
            Split::Four
        } else {
            match (0..3).find(|&k| edge(k).is_some()) {
                Some(k) => Split::Halve(k as u8),
                None => Split::Keep,
            }
        };
        for child in s.pattern() {
            out.push(child.map(|p| match p {
                C(k) => t[usize::from(k)],
                M(k) => edge(usize::from(k)).unwrap_or(t[usize::from(k)]),
            }));
        }
        splits.push(s);
    }
    (splits, out, midpoints)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat n×n grid of unit squares, two triangles each, facing +z.
    fn grid(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                p.push(Vec3::new(i as f32, j as f32, 0.0));
            }
        }
        let mut t = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let a = j * (n + 1) + i;
                t.push([a, a + 1, a + n + 2]);
                t.push([a, a + n + 2, a + n + 1]);
            }
        }
        (p, t)
    }

    /// Conforming: every directed edge is used once, and every edge without its twin lies on
    /// the n×n grid's outline (a T-junction inside would leave an unsplit edge open).
    fn assert_conforming(p: &[Vec3], mids: &[(u32, u32)], t: &[[u32; 3]], n: u32) {
        let mut q = p.to_vec();
        q.extend(
            mids.iter()
                .map(|&(a, b)| (p[a as usize] + p[b as usize]) * 0.5),
        );
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        for tri in t {
            for k in 0..3 {
                *directed.entry((tri[k], tri[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        let edge = n as f32;
        let on_outline = |v: u32| {
            let x = q[v as usize];
            x.x == 0.0 || x.y == 0.0 || x.x == edge || x.y == edge
        };
        for (&(a, b), &count) in &directed {
            assert_eq!(count, 1, "edge {a}→{b} used {count} times");
            if !directed.contains_key(&(b, a)) {
                assert!(
                    on_outline(a) && on_outline(b),
                    "open edge {a}→{b} inside the grid"
                );
            }
        }
    }

    #[test]
    fn closest_points_on_a_triangle() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let inside = Vec3::new(0.25, 0.25, 3.0);
        assert_eq!(
            closest_on_triangle(inside, a, b, c),
            Vec3::new(0.25, 0.25, 0.0)
        );
        assert_eq!(closest_on_triangle(Vec3::new(-1.0, -1.0, 0.0), a, b, c), a);
        assert_eq!(
            closest_on_triangle(Vec3::new(0.5, -2.0, 0.0), a, b, c),
            Vec3::new(0.5, 0.0, 0.0)
        );
        let far = closest_on_triangle(Vec3::new(1.0, 1.0, 0.0), a, b, c);
        assert!((far - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-6);
    }

    #[test]
    fn a_patch_is_refined_without_t_junctions_and_the_rest_kept() {
        let n = 8;
        let (p, t) = grid(n);
        // a ball at the middle of the grid, smaller than a square: a few triangles chosen
        let chosen = within_reach(&p, &t, &[Mat4::IDENTITY], &[Vec3::new(4.2, 4.6, 0.5)], 1.3);
        let red = chosen.iter().filter(|&&c| c).count();
        assert!((8..40).contains(&red), "{red}");
        let (splits, out, mids) = red_green(p.len(), &t, chosen.clone());
        assert_eq!(splits.len(), t.len());
        assert_eq!(out.len(), child_starts(&splits)[t.len()]);
        assert!(
            out.iter()
                .flatten()
                .all(|&v| (v as usize) < p.len() + mids.len())
        );
        assert_conforming(&p, &mids, &out, n);
        // chosen ones split in four, far ones kept, the ring between bisected or upgraded
        for (f, s) in splits.iter().enumerate() {
            if chosen[f] {
                assert_eq!(*s, Split::Four);
            }
        }
        let kept = splits.iter().filter(|s| **s == Split::Keep).count();
        assert!(kept > t.len() * 3 / 4, "{kept} of {}", t.len());
        assert!(splits.iter().any(|s| matches!(s, Split::Halve(_))));
        // the children tile their parent: areas add up (the surface is where it was)
        let mut q = p.clone();
        q.extend(
            mids.iter()
                .map(|&(a, b)| (p[a as usize] + p[b as usize]) * 0.5),
        );
        let area = |tri: &[u32; 3]| {
            let [a, b, c] = tri.map(|v| q[v as usize]);
            (b - a).cross(c - a).z * 0.5
        };
        let starts = child_starts(&splits);
        for f in 0..t.len() {
            let children: f32 = out[starts[f]..starts[f + 1]].iter().map(area).sum();
            assert!((children - area(&t[f])).abs() < 1e-5, "triangle {f}");
            assert!(
                out[starts[f]..starts[f + 1]].iter().all(|c| area(c) > 0.0),
                "wound as before"
            );
        }
    }

    /// Every choice of two triangles of a small grid (some leave a neighbour between them
    /// with two split edges, which must turn red) refines conformingly.
    #[test]
    fn every_pair_of_chosen_triangles_refines_conformingly() {
        let n = 3;
        let (p, t) = grid(n);
        let mut upgraded = 0;
        for i in 0..t.len() {
            for j in i + 1..t.len() {
                let mut red = vec![false; t.len()];
                red[i] = true;
                red[j] = true;
                let (splits, out, mids) = red_green(p.len(), &t, red);
                assert_conforming(&p, &mids, &out, n);
                assert_eq!(out.len(), child_starts(&splits)[t.len()]);
                assert!(
                    out.iter()
                        .flatten()
                        .all(|&v| (v as usize) < p.len() + mids.len())
                );
                upgraded += splits.iter().filter(|s| **s == Split::Four).count() - 2;
            }
        }
        assert!(upgraded > 0, "some pairs force a third triangle red");
    }

    #[test]
    fn expand_follows_the_patterns() {
        let v = [[[0.0f32, 0.0], [2.0, 0.0], [0.0, 2.0]]; 3];
        let mid = |a: [f32; 2], b: [f32; 2]| [(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5];
        let out = expand(&v, &[Split::Keep, Split::Halve(1), Split::Four], mid);
        assert_eq!(out.len(), 1 + 2 + 4);
        assert_eq!(out[0], v[0]);
        assert_eq!(out[1], [[2.0, 0.0], [1.0, 1.0], [0.0, 0.0]]);
        assert_eq!(out[6], [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    }
}
