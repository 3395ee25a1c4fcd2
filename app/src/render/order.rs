//! Which of a mesh's triangles the viewport may cull, and the order it draws them in.
//!
//! A software rasteriser (llvmpipe) pays per triangle, and the back faces of a closed mesh are
//! always hidden behind its front faces, so culling them halves the work. A grab can fold a
//! closed mesh over itself, though, and a fold seen from behind must not look like a hole: the
//! triangles that a stroke moves, or has moved, are drawn two-sided, and only the untouched
//! triangles of closed, consistently wound components are culled.
//!
//! A stroke's press does not lay the whole mesh out again: the triangles around what it can
//! move (listed by the stroke, [`crate::document::stroke::Stroke::world_triangles`]) are drawn
//! two-sided in draws of their own ([`TriangleOrder::two_sided`]) beside the culled index
//! buffer, which stays as it is until a full layout catches up off the UI thread (see the
//! viewport).

use crate::document::geometry::first_with_equal_key;
use crate::document::per_triangle::PerTriangle;
use glam::Vec3;
use rayon::prelude::*;
use std::borrow::Cow;
use std::ops::Range;

/// One draw call: a surface's material and a range of the index buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Draw {
    /// The surface (material) whose colour the draw uses.
    pub surface: u32,
    /// Indices (three per triangle) of the draw.
    pub indices: Range<u32>,
    /// Back faces culled.
    pub culled: bool,
}

/// Triangles [`TriangleOrder::layout_while`] lays out between two looks at whether to go on.
const LAYOUT_SLICE: usize = 1 << 16;

/// The triangles grouped by surface, what may be culled, and how to lay them out for a given
/// set of touched vertices.
#[derive(Debug, Clone, Default)]
pub struct TriangleOrder {
    /// Grouped by surface, in Morton order within each; the triangles of an inward-wound
    /// closed component are flipped, so every cullable triangle faces out counter-clockwise.
    triangles: Vec<[u32; 3]>,
    /// Per triangle: on a closed, consistently wound component.
    closed: Vec<bool>,
    /// (surface, range of `triangles`).
    surfaces: Vec<(u32, Range<usize>)>,
    /// Per world triangle (as given to [`Self::new`]), a bit: flipped in `triangles`. What
    /// [`Self::two_sided`] needs to wind a world triangle as the layout does, at 1 bit a
    /// triangle instead of an inverse of the order's 4 bytes.
    flipped: Vec<u64>,
}

impl TriangleOrder {
    /// Orders `triangles` (world vertex indices into `positions`, material per triangle in
    /// `triangle_surface`) and finds which lie on closed components.
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]], triangle_surface: &PerTriangle) -> Self {
        let (closed_in, inward) = cullable_triangles(positions, triangles);
        let (order, surfaces) =
            super::mesh::group_by_surface(positions, triangles, triangle_surface);
        let triangles: Vec<[u32; 3]> = order
            .iter()
            .map(|&t| {
                let [a, b, c] = triangles[t as usize];
                if inward[t as usize] {
                    [a, c, b]
                } else {
                    [a, b, c]
                }
            })
            .collect();
        let closed = order.iter().map(|&t| closed_in[t as usize]).collect();
        let mut flipped = vec![0u64; inward.len().div_ceil(64)];
        for (t, _) in inward.iter().enumerate().filter(|&(_, &i)| i) {
            flipped[t / 64] |= 1 << (t % 64);
        }
        drop((closed_in, inward, order));
        // the classification's edge sorts and maps were large temporaries: give them back
        crate::memory::release_free_pages();
        Self {
            triangles,
            closed,
            surfaces,
            flipped,
        }
    }

    /// Whether world triangle `t` is flipped in this order (an inward-wound closed component).
    fn is_flipped(&self, t: u32) -> bool {
        let t = t as usize;
        self.flipped
            .get(t / 64)
            .is_some_and(|w| w >> (t % 64) & 1 == 1)
    }

    /// The world triangles `ids` (ascending indices into `world_triangles`, the list this
    /// order was made from, with its `triangle_surface`) and their draws: one two-sided draw
    /// per surface, surfaces in this order's sequence, each triangle in this order's winding
    /// (so that where it is also in the index buffer both draws give the same depth).
    pub fn two_sided(
        &self,
        ids: &[u32],
        world_triangles: &[[u32; 3]],
        triangle_surface: &PerTriangle,
    ) -> (Vec<[u32; 3]>, Vec<Draw>) {
        // per run of one surface, its slice of `ids`; past the runs, surface 0 (as the order)
        let mut pieces: Vec<(u32, &[u32])> = Vec::new();
        let mut rest = ids;
        for (surface, range) in triangle_surface.runs() {
            let end = rest.partition_point(|&t| (t as usize) < range.end);
            let (piece, after) = rest.split_at(end);
            pieces.push((surface, piece));
            rest = after;
        }
        pieces.push((0, rest));
        pieces.retain(|(_, piece)| !piece.is_empty());
        pieces.sort_by_key(|&(surface, _)| surface);
        let mut triangles = Vec::with_capacity(ids.len());
        let mut draws: Vec<Draw> = Vec::new();
        for (surface, piece) in pieces {
            let start = (triangles.len() * 3) as u32;
            triangles.extend(piece.iter().filter_map(|&t| {
                let [a, b, c] = *world_triangles.get(t as usize)?;
                Some(if self.is_flipped(t) {
                    [a, c, b]
                } else {
                    [a, b, c]
                })
            }));
            let end = (triangles.len() * 3) as u32;
            match draws.last_mut() {
                Some(last) if last.surface == surface => last.indices.end = end,
                _ => draws.push(Draw {
                    surface,
                    indices: start..end,
                    culled: false,
                }),
            }
        }
        draws.retain(|d| !d.indices.is_empty());
        (triangles, draws)
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The index data and draws when the vertices flagged in `touched` may have moved: per
    /// surface, its untouched closed triangles (culled), then the rest (two-sided). A vertex
    /// missing from `touched` counts as touched.
    pub fn layout(&self, touched: &[bool]) -> (Vec<[u32; 3]>, Vec<Draw>) {
        let mut laid = Default::default();
        self.layout_while(touched, &|| true, &mut laid);
        laid
    }

    /// [`Self::layout`] into `laid`, asking `go_on` every [`LAYOUT_SLICE`] triangles whether
    /// to go on: false once it says no, with part of the layout in `laid` (the caller frees
    /// it when it likes: a worker lets go of the positions first). A worker's layout stops
    /// soon after it is told to.
    pub fn layout_while(
        &self,
        touched: &[bool],
        go_on: &dyn Fn() -> bool,
        laid: &mut (Vec<[u32; 3]>, Vec<Draw>),
    ) -> bool {
        let is_touched = |t: &[u32; 3]| {
            t.iter()
                .any(|&v| touched.get(v as usize).copied().unwrap_or(true))
        };
        let cullable = |t: usize| self.closed[t] && !is_touched(&self.triangles[t]);
        let (out, draws) = laid;
        out.clear();
        out.reserve(self.triangles.len());
        draws.clear();
        for (surface, range) in &self.surfaces {
            for culled in [true, false] {
                let start = out.len();
                for from in range.clone().step_by(LAYOUT_SLICE) {
                    if !go_on() {
                        return false;
                    }
                    let to = (from + LAYOUT_SLICE).min(range.end);
                    // a loop of pushes (the capacity is reserved), not `extend` of a filter:
                    // one build left that `extend` out of line, a third slower
                    for t in from..to {
                        if cullable(t) == culled {
                            out.push(self.triangles[t]);
                        }
                    }
                }
                if out.len() > start {
                    draws.push(Draw {
                        surface: *surface,
                        indices: (start * 3) as u32..(out.len() * 3) as u32,
                        culled,
                    });
                }
            }
        }
        true
    }
}

/// Per triangle: whether the viewport may cull its back face, and whether its component is
/// wound inwards (negative volume, so it must be flipped first).
///
/// A triangle may be culled when its connected component is closed and consistently wound
/// (every edge shared by exactly two triangles that traverse it in opposite directions) and
/// it does not lie at a fold, an edge where the surface turns back on itself (the neighbours'
/// normals more than 120° apart): there a back face can lie in front of a front face. Vertices
/// at the same position count as one, so UV and normal seams do not open a mesh.
pub fn cullable_triangles(positions: &[Vec3], triangles: &[[u32; 3]]) -> (Vec<bool>, Vec<bool>) {
    cullable_in_passes(positions, triangles, HalfEdges::PER_PASS)
}

/// [`cullable_triangles`] with at most about `per_pass` half-edges sorted at once.
fn cullable_in_passes(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    per_pass: usize,
) -> (Vec<bool>, Vec<bool>) {
    let weld = first_with_equal_key(positions.len(), |v| {
        positions[v].to_array().map(f32::to_bits)
    });
    // a triangle naming a vertex out of range is left out of everything (it is never culled)
    const LEFT_OUT: [u32; 3] = [u32::MAX; 3];
    let in_range = |t: &[u32; 3]| t.iter().all(|&v| (v as usize) < positions.len());
    // what is no longer needed goes before the next array comes (at 10M vertices the
    // transients of this function were the window's high-water mark): a mesh with no two
    // vertices at one position welds to itself, so its triangles are used as they are
    let unwelded = weld.iter().enumerate().all(|(v, &w)| w as usize == v);
    let welded: Cow<'_, [[u32; 3]]> = if unwelded && triangles.par_iter().all(in_range) {
        Cow::Borrowed(triangles)
    } else {
        let id = |v: u32| weld.get(v as usize).copied();
        Cow::Owned(
            triangles
                .par_iter()
                .map(|t| match (id(t[0]), id(t[1]), id(t[2])) {
                    (Some(a), Some(b), Some(c)) => [a, b, c],
                    _ => LEFT_OUT,
                })
                .collect(),
        )
    };
    drop(weld);
    let included = |t: usize| welded[t] != LEFT_OUT;
    let point = |v: u32| positions[v as usize].as_dvec3();
    let face_normal = |t: usize| {
        let [a, b, c] = welded[t];
        (point(b) - point(a)).cross(point(c) - point(a))
    };
    // the half-edges below carry their triangle in 31 bits
    if triangles.len() > (u32::MAX >> 1) as usize {
        return (vec![false; triangles.len()], vec![false; triangles.len()]);
    }

    let mut parent: Vec<u32> = (0..positions.len() as u32).collect();
    fn root(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            let up = parent[parent[v as usize] as usize];
            parent[v as usize] = up;
            v = up;
        }
        v
    }
    for t in (0..welded.len()).filter(|&t| included(t)) {
        let [a, b, c] = welded[t];
        for (x, y) in [(a, b), (a, c)] {
            let (rx, ry) = (root(&mut parent, x), root(&mut parent, y));
            if rx != ry {
                parent[rx.max(ry) as usize] = rx.min(ry);
            }
        }
    }

    // Half-edges keyed by their undirected edge, [low, high, triangle << 1 | reversed] (12
    // bytes each), sorted in parallel: the two sides of an edge are then neighbours, with no
    // search for the reverse. An edge is closed and consistently wound when it has exactly one
    // half-edge each way; a degenerate one (both ends welded together) when it has one.
    let mut open = vec![false; positions.len()];
    let mut folded = vec![false; triangles.len()];
    let cos_fold = (120f64).to_radians().cos();
    for edges in HalfEdges::new(&welded, positions.len(), per_pass).passes() {
        for group in edges.chunk_by(|x, y| x[0] == y[0] && x[1] == y[1]) {
            let [low, high, _] = group[0];
            let closed = if low == high {
                group.len() == 1
            } else {
                group.len() == 2 && (group[0][2] & 1) != (group[1][2] & 1)
            };
            if !closed {
                let r = root(&mut parent, low);
                open[r as usize] = true;
            } else if low != high {
                let (t, u) = ((group[0][2] >> 1) as usize, (group[1][2] >> 1) as usize);
                let (n, m) = (face_normal(t), face_normal(u));
                if n.dot(m) < cos_fold * n.length() * m.length() {
                    folded[t] = true;
                    folded[u] = true;
                }
            }
        }
    }

    let mut volume = vec![0.0f64; positions.len()];
    for t in (0..welded.len()).filter(|&t| included(t)) {
        let [a, b, c] = welded[t];
        let r = root(&mut parent, a);
        volume[r as usize] += point(a).dot(point(b).cross(point(c)));
    }
    // a component with no volume (flat, or folded onto itself) has no outside to face
    let has_volume = |v: f64| v.abs() > 0.0 && v.is_finite();
    let mut cullable = Vec::with_capacity(triangles.len());
    let mut inward = Vec::with_capacity(triangles.len());
    for t in 0..welded.len() {
        let (c, i) = if included(t) {
            let r = root(&mut parent, welded[t][0]) as usize;
            let closed = !open[r] && has_volume(volume[r]);
            (closed && !folded[t], closed && volume[r] < 0.0)
        } else {
            (false, false)
        };
        cullable.push(c);
        inward.push(i);
    }
    (cullable, inward)
}

/// Half-edges of welded triangles, sorted a range of low vertices at a time: every half-edge of
/// an edge has the same low vertex, so each pass holds whole edges, and no pass holds more
/// than [`Self::PER_PASS`] of them (60M at once, 720 MB, for a 10M-vertex mesh).
struct HalfEdges<'a> {
    triangles: &'a [[u32; 3]],
    passes: u64,
    span: u64,
}

impl<'a> HalfEdges<'a> {
    /// Half-edges a pass holds at most, about: 96 MiB of them.
    const PER_PASS: usize = 8 << 20;
    /// Triangles per parallel task.
    const CHUNK: usize = 1 << 16;

    /// The half-edges of `triangles` (a left-out triangle, all `u32::MAX`, has none) over
    /// `num_vertices`, about `per_pass` at a time.
    fn new(triangles: &'a [[u32; 3]], num_vertices: usize, per_pass: usize) -> Self {
        let passes = (3 * triangles.len()).div_ceil(per_pass.max(1)).max(1) as u64;
        Self {
            triangles,
            passes,
            span: (num_vertices as u64).div_ceil(passes).max(1),
        }
    }

    /// The half-edges of a triangle whose low vertex is in `low`.
    fn of(t: usize, &[a, b, c]: &[u32; 3], low: Range<u64>) -> impl Iterator<Item = [u32; 3]> {
        let kept = [a, b, c] != [u32::MAX; 3];
        [(a, b), (b, c), (c, a)]
            .into_iter()
            .filter(move |&(x, y)| kept && low.contains(&u64::from(x.min(y))))
            .map(move |(x, y)| [x.min(y), x.max(y), (t as u32) << 1 | u32::from(x > y)])
    }

    /// Each pass's half-edges, sorted: counted, then written in place in parallel (a
    /// collected parallel flat map would hold its pieces and the joined array at once).
    fn passes(&self) -> impl Iterator<Item = Vec<[u32; 3]>> + '_ {
        (0..self.passes).map(move |pass| {
            let low = pass * self.span..(pass + 1) * self.span;
            let chunks = self.triangles.par_chunks(Self::CHUNK).enumerate();
            let counts: Vec<usize> = chunks
                .clone()
                .map(|(k, chunk)| {
                    let first = k * Self::CHUNK;
                    (chunk.iter().enumerate())
                        .map(|(i, t)| Self::of(first + i, t, low.clone()).count())
                        .sum()
                })
                .collect();
            let mut edges = vec![[0u32; 3]; counts.iter().sum()];
            let mut rest = &mut edges[..];
            let mut slices = Vec::with_capacity(counts.len());
            for &n in &counts {
                let (head, tail) = rest.split_at_mut(n);
                slices.push(head);
                rest = tail;
            }
            chunks
                .zip(slices.into_par_iter())
                .for_each(|((k, chunk), out)| {
                    let first = k * Self::CHUNK;
                    let all = (chunk.iter().enumerate())
                        .flat_map(|(i, t)| Self::of(first + i, t, low.clone()));
                    for (slot, e) in out.iter_mut().zip(all) {
                        *slot = e;
                    }
                });
            edges.par_sort_unstable();
            edges
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube: 8 corners, 12 outward counter-clockwise triangles.
    fn cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let p = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
            .collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3], // z = 0, facing -z
            [4, 5, 6],
            [5, 7, 6], // z = 1
            [0, 1, 4],
            [1, 5, 4], // y = 0
            [2, 6, 3],
            [3, 6, 7], // y = 1
            [0, 4, 2],
            [2, 4, 6], // x = 0
            [1, 3, 5],
            [3, 7, 5], // x = 1
        ];
        (p, t)
    }

    /// A tetrahedron over the unit equilateral triangle in z = 0 with its apex at `apex`,
    /// wound outwards.
    fn tetrahedron(apex: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let p = vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::new(0.5, 0.75f32.sqrt(), 0.0),
            apex,
        ];
        (p, vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
    }

    /// Neighbouring faces whose normals are more than 120° apart are folds, never culled: a
    /// regular tetrahedron has none (its faces' normals are 109.5° apart), a nearly flat one
    /// folds at every edge of its base.
    #[test]
    fn faces_turning_back_on_each_other_are_folds() {
        let (p, t) = tetrahedron(Vec3::new(0.5, 0.75f32.sqrt() / 3.0, (2.0f32 / 3.0).sqrt()));
        let (closed, inward) = cullable_triangles(&p, &t);
        assert!(closed.iter().all(|&c| c), "{closed:?}");
        assert!(inward.iter().all(|&i| !i));
        let (p, t) = tetrahedron(Vec3::new(0.5, 0.3, 0.01));
        let (closed, inward) = cullable_triangles(&p, &t);
        assert!(closed.iter().all(|&c| !c), "{closed:?}");
        assert!(
            inward.iter().all(|&i| !i),
            "closed and outward all the same"
        );
        // a triangle naming a vertex that does not exist is left out, and changes nothing else
        let (p, mut t) = tetrahedron(Vec3::new(0.5, 0.75f32.sqrt() / 3.0, (2.0f32 / 3.0).sqrt()));
        t.insert(1, [0, 1, 99]);
        let (closed, _) = cullable_triangles(&p, &t);
        assert_eq!(closed, [true, false, true, true, true]);
        // an edge with a third triangle on it is open, folded or not
        let (p, mut t) = tetrahedron(Vec3::new(0.5, 0.75f32.sqrt() / 3.0, (2.0f32 / 3.0).sqrt()));
        t.push([0, 1, 2]);
        assert!(cullable_triangles(&p, &t).0.iter().all(|&c| !c));
    }

    #[test]
    fn a_cube_is_closed_and_outward() {
        let (p, t) = cube();
        let (closed, inward) = cullable_triangles(&p, &t);
        assert!(closed.iter().all(|&c| c));
        assert!(inward.iter().all(|&i| !i));
        let flipped: Vec<[u32; 3]> = t.iter().map(|&[a, b, c]| [a, c, b]).collect();
        let (closed, inward) = cullable_triangles(&p, &flipped);
        assert!(closed.iter().all(|&c| c) && inward.iter().all(|&i| i));
    }

    #[test]
    fn a_missing_face_or_a_flipped_triangle_opens_only_its_component() {
        let (p, t) = cube();
        // a second cube beside the first
        let mut p2 = p.clone();
        p2.extend(p.iter().map(|q| *q + Vec3::X * 3.0));
        let mut t2 = t.clone();
        t2.extend(t.iter().map(|tri| tri.map(|v| v + 8)));
        t2.remove(0); // the first cube loses a triangle
        let (closed, _) = cullable_triangles(&p2, &t2);
        assert!(closed[..11].iter().all(|&c| !c));
        assert!(closed[11..].iter().all(|&c| c));

        let mut t3 = t.clone();
        t3[3] = [5, 6, 7]; // wound against its neighbours
        let (closed, _) = cullable_triangles(&p, &t3);
        assert!(closed.iter().all(|&c| !c));
    }

    /// Sorting the half-edges a few at a time (in many passes over ranges of low vertices)
    /// finds what one sort of them all finds: every half-edge once, each edge whole in one
    /// pass, and the same closed, folded and inward triangles.
    #[test]
    fn half_edges_sorted_in_passes_give_the_same_answer() {
        let (p, t) = cube();
        let mut p2 = p.clone();
        let mut t2 = t.clone();
        // a second cube, open and flipped, a seam welded at corner 0 of the first, a flat
        // tetrahedron (folds), and a triangle naming a vertex that does not exist
        p2.extend(p.iter().map(|q| *q + Vec3::X * 3.0));
        t2.extend(t.iter().skip(1).map(|&[a, b, c]| [a + 8, c + 8, b + 8]));
        p2.push(p[0]);
        t2[4] = t2[4].map(|v| if v == 0 { 16 } else { v });
        let (tp, tt) = tetrahedron(Vec3::new(0.5, 0.3, 0.01));
        let base = p2.len() as u32;
        p2.extend(tp.iter().map(|q| *q + Vec3::Y * 5.0));
        t2.extend(tt.iter().map(|tri| tri.map(|v| v + base)));
        t2.push([0, 1, 999]);
        let whole = cullable_in_passes(&p2, &t2, usize::MAX);
        assert!(
            whole.0[..12].iter().all(|&c| c),
            "the seamed cube is closed"
        );
        assert!(
            whole.0[12..].iter().all(|&c| !c),
            "the rest is open, folded or left out"
        );
        assert!(whole.1[12..23].iter().all(|&i| !i), "open: not flipped");
        for per_pass in [1, 2, 5, 17] {
            let edges = HalfEdges::new(&t2, p2.len(), per_pass);
            let passes: Vec<Vec<[u32; 3]>> = edges.passes().collect();
            assert!(passes.len() > 1);
            let mut all: Vec<[u32; 3]> = passes.concat();
            assert_eq!(
                all.len(),
                3 * t2.len(),
                "every half-edge once (none left out here)"
            );
            let lows: Vec<Vec<[u32; 2]>> = passes
                .iter()
                .map(|es| es.iter().map(|e| [e[0], e[1]]).collect())
                .collect();
            for (k, pass) in lows.iter().enumerate() {
                for edge in pass {
                    assert!(
                        lows.iter()
                            .enumerate()
                            .all(|(j, o)| j == k || !o.contains(edge))
                    );
                }
            }
            all.sort_unstable();
            let one = HalfEdges::new(&t2, p2.len(), usize::MAX);
            assert_eq!(vec![all], one.passes().collect::<Vec<_>>());
            assert_eq!(cullable_in_passes(&p2, &t2, per_pass), whole, "{per_pass}");
        }
    }

    #[test]
    fn seams_do_not_open_a_mesh() {
        // the cube with corner 0 split into two vertices at the same place (a UV seam)
        let (mut p, mut t) = cube();
        p.push(p[0]);
        for tri in t.iter_mut().skip(4) {
            for v in tri.iter_mut() {
                if *v == 0 {
                    *v = 8;
                }
            }
        }
        let (closed, _) = cullable_triangles(&p, &t);
        assert!(closed.iter().all(|&c| c));
    }

    #[test]
    fn touched_triangles_are_drawn_two_sided_and_every_triangle_once() {
        let (p, mut t) = cube();
        // an open flap in a second material
        let mut p = p;
        p.extend([
            Vec3::new(5.0, 0.0, 0.0),
            Vec3::new(6.0, 0.0, 0.0),
            Vec3::new(5.0, 1.0, 0.0),
        ]);
        t.push([8, 9, 10]);
        let mut surface = vec![0; 12];
        surface.push(1);
        let order = TriangleOrder::new(&p, &t, &surface.iter().copied().collect());
        let mut touched = vec![false; p.len()];
        let (tris, draws) = order.layout(&touched);
        assert_eq!(
            draws,
            [
                Draw {
                    surface: 0,
                    indices: 0..36,
                    culled: true
                },
                Draw {
                    surface: 1,
                    indices: 36..39,
                    culled: false
                },
            ]
        );
        assert_eq!(tris.len(), 13);

        touched[7] = true; // corner (1, 1, 1): three triangles touch it
        let (tris, draws) = order.layout(&touched);
        assert_eq!(
            draws[0],
            Draw {
                surface: 0,
                indices: 0..27,
                culled: true
            }
        );
        assert_eq!(
            draws[1],
            Draw {
                surface: 0,
                indices: 27..36,
                culled: false
            }
        );
        assert!(tris[9..12].iter().all(|tri| tri.contains(&7)));
        // the same three, and the flap, by their world indices, in draws per surface
        let ids = [3, 7, 11, 12];
        let surfaces: PerTriangle = surface.iter().copied().collect();
        let (beside, beside_draws) = order.two_sided(&ids, &t, &surfaces);
        assert_eq!(beside, [t[3], t[7], t[11], t[12]]);
        assert_eq!(
            beside_draws,
            [
                Draw {
                    surface: 0,
                    indices: 0..9,
                    culled: false
                },
                Draw {
                    surface: 1,
                    indices: 9..12,
                    culled: false
                }
            ]
        );
        assert!(tris[..9].iter().all(|tri| !tri.contains(&7)));
        let mut all = tris.clone();
        all.sort();
        let mut expected = t.clone();
        expected.sort();
        assert_eq!(all, expected);
    }

    /// Two-sided draws wind each triangle as the layout does (an inward-wound closed mesh is
    /// flipped), and gather a surface's triangles into one draw even where its runs of world
    /// triangles are apart.
    #[test]
    fn two_sided_draws_wind_as_the_layout_and_gather_surfaces() {
        let (p, t) = cube();
        let inward: Vec<[u32; 3]> = t.iter().map(|&[a, b, c]| [a, c, b]).collect();
        // surfaces in runs 1, 0, 1 over the world triangles
        let surface: Vec<u32> = (0..12).map(|k| u32::from(!(4..8).contains(&k))).collect();
        let surfaces: PerTriangle = surface.iter().copied().collect();
        let order = TriangleOrder::new(&p, &inward, &surfaces);
        let (laid_out, _) = order.layout(&vec![true; p.len()]);
        let ids = [0, 2, 5, 6, 9, 11];
        let (beside, draws) = order.two_sided(&ids, &inward, &surfaces);
        assert_eq!(beside.len(), ids.len());
        for (k, tri) in beside.iter().enumerate() {
            // flipped back to the cube's outward winding, as in the layout
            assert!(laid_out.contains(tri), "{tri:?}");
            let world = ids.iter().find(|&&w| {
                let mut a = inward[w as usize];
                let mut b = *tri;
                a.sort_unstable();
                b.sort_unstable();
                a == b
            });
            let world = *world.expect("one of ids");
            assert_eq!(*tri, t[world as usize]);
            let draw = draws
                .iter()
                .find(|d| d.indices.contains(&(k as u32 * 3)))
                .expect("in a draw");
            assert_eq!(draw.surface, surface[world as usize]);
        }
        assert_eq!(
            draws,
            [
                Draw {
                    surface: 0,
                    indices: 0..6,
                    culled: false
                },
                Draw {
                    surface: 1,
                    indices: 6..18,
                    culled: false
                }
            ]
        );
        assert!(order.two_sided(&[], &inward, &surfaces).0.is_empty());
    }
}
