//! Bounding volume hierarchy over world-space triangles, for picking the
//! surface under the cursor while sculpting.
//!
//! The tree does not own the mesh: every call takes the current `positions`
//! and `triangles`, so a sculpt stroke can move vertices and [`Bvh::refit`]
//! without copying geometry. Ray hits are bitwise identical to
//! [`raycast_brute_force`], which makes the brute force a trustworthy oracle.

use glam::{DVec3, Vec3, Vec3A};

mod build;
mod near;

/// Subtrees with more nodes than this are refitted on separate rayon tasks.
const PAR_REFIT: usize = 8 * 1024;
/// The most a tree's summed [`Bvh::refit_region`] slack may grow, relative to the size of its
/// root box, before a full refit: looser boxes make picks visit more nodes.
pub const MAX_SLACK: f32 = 1e-4;
/// Traversal stack size; the depth bound above keeps trees well below it.
const STACK: usize = 128;
/// Multiple of the rounding-error bound by which a barycentric may be negative.
const BARY_TOLERANCE: f32 = 16.0 * f32::EPSILON;
/// Relative widening of ray/box intervals, so that box tests never reject a
/// hit the triangle test accepts.
const BOX_SLACK: f32 = 1e-3;

/// Acceleration structure for nearest-hit ray queries against a triangle mesh.
///
/// Nodes live in one flat depth-first `Vec`; leaves index a permutation of the
/// triangle indices, so the caller's triangle order is never changed.
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    /// How far any triangle may reach outside its leaf's box (and so every box's), per
    /// coordinate: what [`Bvh::refit_region`] left unrefitted. Ray tests grow every box by it.
    slack: f32,
    /// The vertices no triangle names, ascending (usually none): [`Bvh::vertices_near`]
    /// cannot find them through the boxes, so it tests each.
    loose: Vec<u32>,
}

/// The nearest surface point along a ray, with what a brush needs to act on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index into the `triangles` slice, so callers can find the vertices.
    pub triangle: u32,
    /// Ray parameter `t` with `point = origin + t * direction`, in units of
    /// `|direction|` so that unnormalised picking rays need no rescaling.
    pub distance: f32,
    /// Weights `[w0, w1, w2]` of the triangle's corners at `point`, for
    /// interpolating vertex attributes.
    pub barycentric: [f32; 3],
    /// `origin + distance * direction`: where the brush lands.
    pub point: Vec3,
    /// Unit geometric normal facing the ray origin, so brushes push the side
    /// the user sees.
    pub normal: Vec3,
}

/// What an edit moved, for the tree's refit ([`Bvh::follow`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refit {
    /// Refit everything (a mirrored stroke, a set drawn more than once, a non-finite vertex).
    All,
    /// Every world vertex outside the preview moved by at most `drift` in each coordinate;
    /// those of the preview were inside `region` (min, max) at the stroke's start.
    Region {
        /// The preview's vertices' box at the stroke's start, in world space.
        region: (Vec3, Vec3),
        /// The largest per-coordinate motion of any other world vertex.
        drift: f32,
    },
}

impl Refit {
    /// Nothing moved.
    pub const NOTHING: Refit = Refit::Region {
        region: (Vec3::INFINITY, Vec3::NEG_INFINITY),
        drift: 0.0,
    };

    /// Both edits' refits as one (what moved in either).
    pub fn merge(self, other: Refit) -> Refit {
        match (self, other) {
            (
                Refit::Region {
                    region: a,
                    drift: x,
                },
                Refit::Region {
                    region: b,
                    drift: y,
                },
            ) => Refit::Region {
                region: (a.0.min(b.0), a.1.max(b.1)),
                drift: x.max(y),
            },
            _ => Refit::All,
        }
    }
}

/// A [`Refit::Region`] gathered while an edit runs (in pieces, then merged): the box of the
/// vertices the edit moved far, as they were, and the largest motion of the others.
#[derive(Debug, Clone, Copy)]
pub struct Motion {
    lo: Vec3,
    hi: Vec3,
    drift: f32,
    finite: bool,
}

impl Default for Motion {
    fn default() -> Self {
        Motion {
            lo: Vec3::INFINITY,
            hi: Vec3::NEG_INFINITY,
            drift: 0.0,
            finite: true,
        }
    }
}

impl Motion {
    /// A vertex that moved far, from `before`: its leaf is refitted.
    pub fn far(&mut self, before: Vec3) {
        self.finite &= before.is_finite();
        self.lo = self.lo.min(before);
        self.hi = self.hi.max(before);
    }

    /// A vertex that moved a little, from `before` to `after`: the slack covers it.
    pub fn near(&mut self, before: Vec3, after: Vec3) {
        self.finite &= before.is_finite() && after.is_finite();
        self.drift = self.drift.max((after - before).abs().max_element());
    }

    /// [`Motion::near`] of every vertex of a span whose `before[i]` and `place(after[i])`
    /// differ in their bits. Over finite values this is one branch-free pass that the compiler
    /// vectorises (at 10M vertices the per-vertex form took most of a stroke end's worker): a
    /// vertex whose bits did not change adds a zero to the maximum, so the test is not needed,
    /// and the bits of non-negative floats order as integers, so the maximum is an integer
    /// one. A span with a non-finite value takes the per-vertex form, whose `finite` is then
    /// exactly the rule's.
    pub fn near_span(&mut self, before: &[Vec3], after: &[Vec3], place: impl Fn(Vec3) -> Vec3) {
        const EXPONENT: u32 = 0x7f80_0000;
        let (mut widest, mut non_finite) = (0u32, false);
        for (&b, &a) in before.iter().zip(after) {
            let p = place(a);
            let d = p - b;
            for x in [d.x, d.y, d.z] {
                widest = widest.max(x.to_bits() & !(1 << 31));
            }
            for x in [b.x, b.y, b.z, p.x, p.y, p.z] {
                non_finite |= x.to_bits() & EXPONENT == EXPONENT;
            }
        }
        if non_finite {
            for (&b, &a) in before.iter().zip(after) {
                let p = place(a);
                if p.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits) {
                    self.near(b, p);
                }
            }
        } else {
            self.drift = self.drift.max(f32::from_bits(widest));
        }
    }

    /// Both pieces' motion.
    pub fn merge(self, o: Motion) -> Motion {
        Motion {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
            drift: self.drift.max(o.drift),
            finite: self.finite && o.finite,
        }
    }

    /// The refit it calls for (everything when a position was not finite).
    pub fn refit(self) -> Refit {
        if self.finite {
            Refit::Region {
                region: (self.lo, self.hi),
                drift: self.drift,
            }
        } else {
            Refit::All
        }
    }
}

/// One 32-byte tree node: two fit a cache line.
#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first position in `Bvh::order`. Interior: offset from this node
    /// to its right child (the left child follows directly), which keeps
    /// subtrees relocatable so parallel builds can concatenate them.
    index: u32,
    /// Triangles in a leaf; zero marks an interior node.
    count: u32,
}

const _: () = assert!(size_of::<Node>() == 32);

impl Node {
    fn new(bounds: Aabb, index: u32, count: u32) -> Self {
        Node {
            min: bounds.min.into(),
            max: bounds.max.into(),
            index,
            count,
        }
    }
}

/// Axis-aligned box; the empty box is inverted so unions need no special
/// case. SIMD lanes keep build-time binning fast.
#[derive(Debug, Clone, Copy)]
struct Aabb {
    min: Vec3A,
    max: Vec3A,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: Vec3A::INFINITY,
        max: Vec3A::NEG_INFINITY,
    };

    fn union(self, other: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Half the surface area: the SAH only compares costs.
    fn half_area(self) -> f32 {
        let e = self.max - self.min;
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    fn is_empty(self) -> bool {
        self.min.x > self.max.x
    }
}

/// Corner positions of a usable triangle; `None` for bad indices or
/// non-finite positions, which are skipped everywhere rather than panicking.
fn corners(positions: &[Vec3], tri: [u32; 3]) -> Option<[Vec3; 3]> {
    let p = [
        *positions.get(tri[0] as usize)?,
        *positions.get(tri[1] as usize)?,
        *positions.get(tri[2] as usize)?,
    ];
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// The one box formula used by build, refit and the triangle test, so that
/// node boxes contain exactly the boxes the triangle test checks against.
fn triangle_box(p: &[Vec3; 3]) -> (Vec3, Vec3) {
    (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
}

fn triangle_bounds(positions: &[Vec3], triangles: &[[u32; 3]], index: u32) -> Aabb {
    triangles
        .get(index as usize)
        .and_then(|&t| corners(positions, t))
        .map_or(Aabb::EMPTY, |p| {
            let (min, max) = triangle_box(&p);
            Aabb {
                min: min.into(),
                max: max.into(),
            }
        })
}

/// Triangle count the tree can index with `u32`.
fn indexable(triangles: &[[u32; 3]]) -> usize {
    triangles.len().min(u32::MAX as usize)
}

/// [`refit_nodes`] restricted to the subtrees whose boxes, grown by `slack`, meet `region`;
/// returns the subtree's box either way.
fn refit_region_nodes(
    nodes: &mut [Node],
    order: &[u32],
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    region: Aabb,
    slack: f32,
) -> Aabb {
    let Some((head, rest)) = nodes.split_first_mut() else {
        return Aabb::EMPTY;
    };
    let old = Aabb {
        min: head.min.into(),
        max: head.max.into(),
    };
    let reaches =
        old.min.cmple(region.max + slack).all() && old.max.cmpge(region.min - slack).all();
    // an empty box (a subtree of unusable triangles) may hold any of them now
    if !reaches && !old.is_empty() {
        return old;
    }
    if head.count > 0 {
        return refit_nodes(std::slice::from_mut(head), order, positions, triangles);
    }
    let split = (head.index as usize).saturating_sub(1).min(rest.len());
    let parallel = rest.len() > PAR_REFIT;
    let (l, r) = rest.split_at_mut(split);
    let side =
        |nodes: &mut [Node]| refit_region_nodes(nodes, order, positions, triangles, region, slack);
    let (a, b) = if parallel {
        rayon::join(|| side(l), || side(r))
    } else {
        (side(l), side(r))
    };
    let bounds = a.union(b);
    head.min = bounds.min.into();
    head.max = bounds.max.into();
    bounds
}

/// Recomputes boxes of the subtree rooted at `nodes[0]`, which spans the
/// whole slice; splitting the slice lets rayon refit siblings safely.
fn refit_nodes(
    nodes: &mut [Node],
    order: &[u32],
    positions: &[Vec3],
    triangles: &[[u32; 3]],
) -> Aabb {
    let Some((head, rest)) = nodes.split_first_mut() else {
        return Aabb::EMPTY;
    };
    let bounds = if head.count > 0 {
        let range = head.index as usize..(head.index + head.count) as usize;
        order
            .get(range)
            .unwrap_or_default()
            .iter()
            .fold(Aabb::EMPTY, |b, &i| {
                b.union(triangle_bounds(positions, triangles, i))
            })
    } else {
        let split = (head.index as usize).saturating_sub(1).min(rest.len());
        let parallel = rest.len() > PAR_REFIT;
        let (l, r) = rest.split_at_mut(split);
        let (a, b) = if parallel {
            rayon::join(
                || refit_nodes(l, order, positions, triangles),
                || refit_nodes(r, order, positions, triangles),
            )
        } else {
            (
                refit_nodes(l, order, positions, triangles),
                refit_nodes(r, order, positions, triangles),
            )
        };
        a.union(b)
    };
    head.min = bounds.min.into();
    head.max = bounds.max.into();
    bounds
}

/// Ray with per-ray constants for the slab test.
struct Ray {
    origin: Vec3,
    dir: Vec3,
    inv: Vec3,
    /// Per axis, whether the ray runs towards -inf, so the near plane is `max`.
    neg: [bool; 3],
}

impl Ray {
    /// `None` for inputs that cannot hit anything (or would only produce NaN).
    fn new(origin: Vec3, dir: Vec3, max_distance: f32) -> Option<Ray> {
        if !origin.is_finite()
            || !dir.is_finite()
            || dir == Vec3::ZERO
            || max_distance.is_nan()
            || max_distance < 0.0
        {
            return None;
        }
        let inv = dir.recip();
        Some(Ray {
            origin,
            dir,
            inv,
            neg: [
                inv.x.is_sign_negative(),
                inv.y.is_sign_negative(),
                inv.z.is_sign_negative(),
            ],
        })
    }

    /// Widened parameter interval inside the box. Every step is monotone in
    /// the box planes, so a box containing another yields a containing
    /// interval; that is what keeps BVH culling consistent with brute force.
    fn interval(&self, min: Vec3, max: Vec3) -> (f32, f32) {
        let pick = |neg: bool, lo: f32, hi: f32| if neg { (hi, lo) } else { (lo, hi) };
        let (nx, fx) = pick(self.neg[0], min.x, max.x);
        let (ny, fy) = pick(self.neg[1], min.y, max.y);
        let (nz, fz) = pick(self.neg[2], min.z, max.z);
        let near = (Vec3::new(nx, ny, nz) - self.origin) * self.inv;
        let far = (Vec3::new(fx, fy, fz) - self.origin) * self.inv;
        // NaN comes only from 0 * inf: a ray parallel to an axis that starts
        // on a box plane, which must not constrain the interval. f32::max/min
        // return the non-NaN operand, so such axes are simply ignored.
        let t_near = f32::NEG_INFINITY.max(near.x).max(near.y).max(near.z);
        let t_far = f32::INFINITY.min(far.x).min(far.y).min(far.z);
        (widen_down(t_near), widen_up(t_far))
    }

    /// Entry parameter if the box overlaps `[0, limit]` along the ray.
    fn enter(&self, node: &Node, limit: f32, slack: f32) -> Option<f32> {
        let (near, far) = self.interval(node.min - slack, node.max + slack);
        (near <= far && near <= limit && far >= 0.0).then_some(near)
    }
}

fn widen_down(t: f32) -> f32 {
    if t > 0.0 {
        t * (1.0 - BOX_SLACK)
    } else {
        t * (1.0 + BOX_SLACK)
    }
}

fn widen_up(t: f32) -> f32 {
    if t > 0.0 {
        t * (1.0 + BOX_SLACK)
    } else {
        t * (1.0 - BOX_SLACK)
    }
}

/// Component-wise bound on `|a x b|` from absolute values, for error bounds.
fn abs_cross(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(
        a.y * b.z + a.z * b.y,
        a.z * b.x + a.x * b.z,
        a.x * b.y + a.y * b.x,
    )
}

struct TriangleHit {
    t: f32,
    barycentric: [f32; 3],
    normal: Vec3,
}

/// Double-sided Möller–Trumbore with `0 <= t <= limit`.
///
/// Barycentrics may be negative by a bound on their rounding error, so rays
/// through a shared edge or vertex hit at least one of its triangles. The
/// hit must also lie in the triangle's own box interval; node boxes contain
/// that box, so the BVH never culls a hit this function accepts.
fn intersect(ray: &Ray, p: &[Vec3; 3], limit: f32) -> Option<TriangleHit> {
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let pvec = ray.dir.cross(e2);
    let det = e1.dot(pvec);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let sign = if det < 0.0 { -1.0 } else { 1.0 };
    let det = det * sign;
    let tvec = ray.origin - p[0];
    let qvec = tvec.cross(e1);
    let u = tvec.dot(pvec) * sign;
    let v = ray.dir.dot(qvec) * sign;
    let w = det - u - v;
    if !(u >= 0.0 && v >= 0.0 && w >= 0.0) {
        // Rare path: compute rounding-error bounds only for near misses.
        let (ad, at, a1, a2) = (ray.dir.abs(), tvec.abs(), e1.abs(), e2.abs());
        let pb = abs_cross(ad, a2);
        let mag_u = at.dot(pb);
        let mag_v = ad.dot(abs_cross(at, a1));
        let mag_w = a1.dot(pb) + mag_u + mag_v;
        let ok = |x: f32, mag: f32| x >= -BARY_TOLERANCE * mag;
        if !(mag_w.is_finite() && ok(u, mag_u) && ok(v, mag_v) && ok(w, mag_w)) {
            return None;
        }
    }
    let t = e2.dot(qvec) * sign / det;
    if !(t >= 0.0 && t <= limit && t.is_finite()) {
        return None;
    }
    let (min, max) = triangle_box(p);
    let (near, far) = ray.interval(min, max);
    if !(near <= t && t <= far) {
        return None;
    }
    // Area test in f64, where products of f32 coordinates are exact enough
    // that collinear corners give exactly zero and nothing under/overflows.
    let [q0, q1, q2] = p.map(|v| v.as_dvec3());
    let n: DVec3 = (q1 - q0).cross(q2 - q0);
    if n == DVec3::ZERO {
        return None;
    }
    let normal = n.normalize().as_vec3();
    let normal = if normal.dot(ray.dir) > 0.0 {
        -normal
    } else {
        normal
    };
    let clamped = [w.max(0.0), u.max(0.0), v.max(0.0)];
    let sum = clamped[0] + clamped[1] + clamped[2];
    let barycentric = if sum > 0.0 {
        clamped.map(|x| x / sum)
    } else {
        [1.0 / 3.0; 3]
    };
    Some(TriangleHit {
        t,
        barycentric,
        normal,
    })
}

/// Running nearest hit. Ties in `t` go to the lower triangle index so the
/// result does not depend on visiting order.
struct Nearest {
    limit: f32,
    triangle: u32,
    hit: Option<TriangleHit>,
}

impl Nearest {
    fn new(max_distance: f32) -> Self {
        Nearest {
            limit: max_distance,
            triangle: u32::MAX,
            hit: None,
        }
    }

    fn test(&mut self, ray: &Ray, positions: &[Vec3], triangles: &[[u32; 3]], index: u32) {
        let Some(p) = triangles
            .get(index as usize)
            .and_then(|&t| corners(positions, t))
        else {
            return;
        };
        if let Some(h) = intersect(ray, &p, self.limit) {
            // `intersect` guarantees h.t <= limit.
            if h.t < self.limit || index < self.triangle {
                self.limit = h.t;
                self.triangle = index;
                self.hit = Some(h);
            }
        }
    }

    fn finish(self, ray: &Ray) -> Option<Hit> {
        let h = self.hit?;
        Some(Hit {
            triangle: self.triangle,
            distance: h.t,
            barycentric: h.barycentric,
            point: ray.origin + ray.dir * h.t,
            normal: h.normal,
        })
    }
}

impl Bvh {
    /// Updates boxes for moved vertices in parallel, keeping the topology:
    /// far cheaper than a rebuild during a stroke, at the cost of looser
    /// boxes as the shape drifts from the one the tree was built for.
    /// `triangles` must be the slice the tree was built with.
    pub fn refit(&mut self, positions: &[Vec3], triangles: &[[u32; 3]]) {
        refit_nodes(&mut self.nodes, &self.order, positions, triangles);
        self.slack = 0.0;
    }

    /// Follows an edit: [`Refit::All`] refits everything, [`Refit::Region`] what it names.
    pub fn follow(&mut self, positions: &[Vec3], triangles: &[[u32; 3]], refit: Refit) {
        match refit {
            Refit::All => self.refit(positions, triangles),
            Refit::Region { region, drift } => {
                self.refit_region(positions, triangles, region, drift)
            }
        }
    }

    /// A refit of only the part of the tree a local edit moved: every leaf whose box meets
    /// `region` (and the nodes above it) gets exact boxes; every other box is left as it was
    /// and ray tests grow all boxes by the `drift` of what it did not refit, summed over such
    /// refits (past [`MAX_SLACK`] of the tree's size a full refit runs instead).
    ///
    /// The caller's promise: since the last refit, every vertex that moved by more than
    /// `drift` in some coordinate was, before it moved, inside `region`, and no other moved
    /// further than `drift`. Then a triangle that moved further has a vertex in `region`, so
    /// its leaf box (which held that vertex, up to the earlier slack) meets it and is refitted,
    /// and every other triangle lies within the summed slack of its old box: the tree stays
    /// conservative and hits stay identical to [`raycast_brute_force`]. A stroke's far field
    /// moves every vertex of a large mesh by a few units in the last place; this refits the
    /// brush's neighbourhood instead of the whole tree (10M vertices: a full refit reads
    /// 20M triangles' corners, ~200 ms).
    pub fn refit_region(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        region: (Vec3, Vec3),
        drift: f32,
    ) {
        let (lo, hi) = self.bounds();
        let size = (hi - lo).max_element();
        let magnitude = lo.abs().max(hi.abs()).max_element();
        // the drift as measured, widened for the rounding of the box arithmetic
        let drift = drift * (1.0 + 1e-3) + 4.0 * f32::EPSILON * magnitude;
        let slack = self.slack + drift;
        // an inverted box (nothing listed) reaches no node; any other non-finite corner is
        // no promise at all
        let empty = region.0.cmpgt(region.1).any() && !region.0.is_nan() && !region.1.is_nan();
        let finite = region.0.is_finite() && region.1.is_finite();
        // (a NaN drift or size fails the first test too)
        let within = slack <= MAX_SLACK * size;
        if !within || !(finite || empty) {
            self.refit(positions, triangles);
            return;
        }
        let region = Aabb {
            min: region.0.into(),
            max: region.1.into(),
        };
        let grown = self.slack;
        refit_region_nodes(
            &mut self.nodes,
            &self.order,
            positions,
            triangles,
            region,
            grown,
        );
        self.slack = slack;
    }

    /// Nearest hit with `0 <= distance <= max_distance`, identical to
    /// [`raycast_brute_force`] but visiting only boxes along the ray.
    pub fn raycast(
        &self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        origin: Vec3,
        direction: Vec3,
        max_distance: f32,
    ) -> Option<Hit> {
        let ray = Ray::new(origin, direction, max_distance)?;
        let mut nearest = Nearest::new(max_distance);
        let root = self.nodes.first()?;
        ray.enter(root, nearest.limit, self.slack)?;
        // Far children waiting to be visited, with their entry parameter so
        // they can be dropped once a closer hit is known.
        let mut stack = [(0u32, 0.0f32); STACK];
        let mut len = 0;
        let mut current = 0usize;
        loop {
            let node = &self.nodes[current];
            if node.count > 0 {
                let range = node.index as usize..(node.index + node.count) as usize;
                for &index in self.order.get(range).unwrap_or_default() {
                    nearest.test(&ray, positions, triangles, index);
                }
            } else {
                let (l, r) = (current + 1, current + node.index as usize);
                let hit_l = ray.enter(&self.nodes[l], nearest.limit, self.slack);
                let hit_r = ray.enter(&self.nodes[r], nearest.limit, self.slack);
                match (hit_l, hit_r) {
                    (Some(tl), Some(tr)) => {
                        let (near, far, t_far) = if tl <= tr { (l, r, tr) } else { (r, l, tl) };
                        stack[len] = (far as u32, t_far);
                        len += 1;
                        current = near;
                        continue;
                    }
                    (Some(_), None) => {
                        current = l;
                        continue;
                    }
                    (None, Some(_)) => {
                        current = r;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            loop {
                if len == 0 {
                    return nearest.finish(&ray);
                }
                len -= 1;
                let (index, t_near) = stack[len];
                if t_near <= nearest.limit {
                    current = index as usize;
                    break;
                }
            }
        }
    }

    /// Triangle count at build time, so callers can tell a stale tree.
    pub fn num_triangles(&self) -> usize {
        self.order.len()
    }

    /// Root box `(min, max)` for framing the camera; `(Vec3::ZERO, Vec3::ZERO)`
    /// when no triangle is usable, as there is nothing to frame.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        match self.nodes.first() {
            Some(n) if n.min.x <= n.max.x => (n.min, n.max),
            _ => (Vec3::ZERO, Vec3::ZERO),
        }
    }
}

/// Tests every triangle: the reference the BVH must reproduce exactly, and a
/// fallback for meshes too small to be worth a tree.
pub fn raycast_brute_force(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    origin: Vec3,
    direction: Vec3,
    max_distance: f32,
) -> Option<Hit> {
    let ray = Ray::new(origin, direction, max_distance)?;
    let mut nearest = Nearest::new(max_distance);
    for index in 0..indexable(triangles) as u32 {
        nearest.test(&ray, positions, triangles, index);
    }
    nearest.finish(&ray)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::HashMap;

    type Mesh = (Vec<Vec3>, Vec<[u32; 3]>);

    /// xorshift64*: deterministic rays without extra dependencies.
    pub(super) struct Rng(pub(super) u64);

    impl Rng {
        pub(super) fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
        pub(super) fn unit(&mut self) -> f32 {
            (self.next() >> 40) as f32 / (1u64 << 24) as f32
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.unit()
        }
        pub(super) fn vec(&mut self, r: f32) -> Vec3 {
            Vec3::new(self.range(-r, r), self.range(-r, r), self.range(-r, r))
        }
        fn dir(&mut self) -> Vec3 {
            loop {
                let v = self.vec(1.0);
                if v.length_squared() > 1e-3 && v.length_squared() <= 1.0 {
                    return v.normalize();
                }
            }
        }
    }

    /// A span's motion in one pass is the per-vertex rule's: the same drift, to the bit, and
    /// the same finiteness, for far and small moves, unmoved vertices, signed zeros, and
    /// non-finite values moved or left as they were; placed as they are and transformed.
    #[test]
    fn motion_of_a_span_is_each_vertex_s() {
        let mut rng = Rng(0x5eed);
        let specials = [
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            3.0e38,
            1e-40,
        ];
        let transform = glam::Mat4::from_scale_rotation_translation(
            Vec3::new(1.5, 0.5, 2.0),
            glam::Quat::from_rotation_y(0.7),
            Vec3::new(0.25, -3.0, 1.0),
        );
        let mut kinds = [0usize; 2];
        for case in 0..400 {
            let len = (rng.next() % 40) as usize;
            let special = case % 4 == 3;
            let before: Vec<Vec3> = (0..len)
                .map(|_| {
                    let mut p = rng.vec(10.0);
                    if special && rng.next().is_multiple_of(8) {
                        p.y = specials[(rng.next() % specials.len() as u64) as usize];
                    }
                    p
                })
                .collect();
            let after: Vec<Vec3> = before
                .iter()
                .map(|&p| match rng.next() % 4 {
                    0 => p,
                    1 => p + rng.vec(1e-4),
                    2 => p + rng.vec(5.0),
                    _ if special => Vec3::new(-p.x, specials[(rng.next() % 7) as usize], p.z),
                    _ => Vec3::new(-p.x, p.y, p.z),
                })
                .collect();
            let placed = case % 2 == 1;
            let place = |p: Vec3| {
                if placed {
                    transform.transform_point3(p)
                } else {
                    p
                }
            };
            // (placed, the span compares a transformed position with an untransformed one,
            // as the end compares each vertex's world pose with its moved local one)
            let mut one = Motion::default();
            for (&b, &a) in before.iter().zip(&after) {
                let p = place(a);
                if p.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits) {
                    one.near(b, p);
                }
            }
            let mut span = Motion::default();
            span.near_span(&before, &after, place);
            assert_eq!(span.finite, one.finite, "case {case}");
            if one.finite {
                assert_eq!(span.drift.to_bits(), one.drift.to_bits(), "case {case}");
            }
            kinds[one.finite as usize] += 1;
        }
        // both kinds of span were tried
        assert!(kinds[0] > 20 && kinds[1] > 200, "{kinds:?}");
    }

    fn icosphere(subdivisions: u32) -> Mesh {
        let t = (1.0 + 5.0f32.sqrt()) / 2.0;
        let mut pos: Vec<Vec3> = [
            (-1.0, t, 0.0),
            (1.0, t, 0.0),
            (-1.0, -t, 0.0),
            (1.0, -t, 0.0),
            (0.0, -1.0, t),
            (0.0, 1.0, t),
            (0.0, -1.0, -t),
            (0.0, 1.0, -t),
            (t, 0.0, -1.0),
            (t, 0.0, 1.0),
            (-t, 0.0, -1.0),
            (-t, 0.0, 1.0),
        ]
        .iter()
        .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
        .collect();
        let mut tris: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..subdivisions {
            let mut cache = HashMap::new();
            let mut mid = |a: u32, b: u32, pos: &mut Vec<Vec3>| {
                *cache.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    pos.push(((pos[a as usize] + pos[b as usize]) * 0.5).normalize());
                    pos.len() as u32 - 1
                })
            };
            let mut next = Vec::with_capacity(tris.len() * 4);
            for [a, b, c] in tris {
                let (ab, bc, ca) = (
                    mid(a, b, &mut pos),
                    mid(b, c, &mut pos),
                    mid(c, a, &mut pos),
                );
                next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            tris = next;
        }
        (pos, tris)
    }

    /// `n` x `n` cells over [-1, 1]^2, two triangles each, alternating diagonals.
    fn grid(n: u32, height: impl Fn(f32, f32) -> f32) -> Mesh {
        let coord = |i: u32| -1.0 + 2.0 * i as f32 / n as f32;
        let mut pos = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                pos.push(Vec3::new(coord(i), coord(j), height(coord(i), coord(j))));
            }
        }
        let id = |i: u32, j: u32| j * (n + 1) + i;
        let mut tris = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if (i + j) % 2 == 0 {
                    tris.extend([[a, b, c], [a, c, d]]);
                } else {
                    tris.extend([[a, b, d], [b, c, d]]);
                }
            }
        }
        (pos, tris)
    }

    fn wave(x: f32, y: f32) -> f32 {
        0.2 * (3.0 * x).sin() * (2.0 * y).cos()
    }

    /// The BVH promises bitwise-identical results to brute force (same
    /// triangle test, index tie-break), so compare exactly; this is stricter
    /// than "same triangle or same distance within tolerance".
    fn agree(bvh: &Bvh, mesh: &Mesh, o: Vec3, d: Vec3, max: f32) -> Option<Hit> {
        let fast = bvh.raycast(&mesh.0, &mesh.1, o, d, max);
        let slow = raycast_brute_force(&mesh.0, &mesh.1, o, d, max);
        assert_eq!(fast, slow, "origin {o:?} direction {d:?} max {max}");
        if let Some(h) = fast {
            assert!((0.0..=max).contains(&h.distance));
            assert!((h.normal.length() - 1.0).abs() < 1e-5);
            assert!(h.normal.dot(d) <= 0.0);
            // Grazing rays make t (and so `point`) ill-conditioned along the
            // ray; only check the barycentric point where that is mild.
            if h.normal.dot(d).abs() < 0.05 * d.length() {
                return fast;
            }
            let p = mesh.1[h.triangle as usize].map(|i| mesh.0[i as usize]);
            let b = h.barycentric;
            let q = p[0] * b[0] + p[1] * b[1] + p[2] * b[2];
            let scale = 1.0 + o.length() + (d * h.distance).length();
            assert!(
                (q - h.point).length() < 1e-4 * scale,
                "{q:?} vs {:?}",
                h.point
            );
        }
        fast
    }

    #[test]
    fn random_rays_match_brute_force() {
        let mesh = icosphere(3);
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.num_triangles(), mesh.1.len());
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..2000 {
            // Outside, random direction and length: mostly misses.
            let o = rng.dir() * rng.range(1.5, 4.0);
            let d = rng.dir() * rng.range(0.1, 10.0);
            match agree(&bvh, &mesh, o, d, f32::INFINITY) {
                Some(_) => hits += 1,
                None => misses += 1,
            }
            // Outside, aimed at the sphere.
            let target = rng.vec(1.0);
            agree(&bvh, &mesh, o, target - o, f32::INFINITY);
        }
        assert!(hits > 50 && misses > 50, "{hits} hits, {misses} misses");
        for _ in 0..2000 {
            // Inside a closed mesh every ray must hit: no gaps at shared edges.
            let o = rng.dir() * rng.range(0.0, 0.9);
            let d = rng.dir() * rng.range(0.01, 100.0);
            assert!(agree(&bvh, &mesh, o, d, f32::INFINITY).is_some());
        }
    }

    #[test]
    fn grazing_rays_match_brute_force() {
        let sphere = icosphere(3);
        let bvh = Bvh::build(&sphere.0, &sphere.1);
        let mut rng = Rng(42);
        for _ in 0..2000 {
            let q = rng.dir();
            let tangent = q.cross(rng.dir()).normalize();
            for tilt in [0.0, 1e-6, 1e-4, 1e-2] {
                let d = (tangent - q * tilt).normalize();
                let r = rng.range(0.995, 1.0);
                agree(&bvh, &sphere, q * r - d * 3.0, d, f32::INFINITY);
            }
        }
        let terrain = grid(40, wave);
        let bvh = Bvh::build(&terrain.0, &terrain.1);
        for _ in 0..2000 {
            let o = Vec3::new(-1.5, rng.range(-1.0, 1.0), rng.range(-0.2, 0.3));
            let d = Vec3::new(1.0, rng.range(-0.3, 0.3), rng.range(-0.05, 0.05));
            agree(&bvh, &terrain, o, d, f32::INFINITY);
        }
    }

    /// Strokes as the document makes them: a neighbourhood moved far, every other vertex by
    /// at most a small drift. Refitting only the neighbourhood keeps every hit identical to the
    /// brute force, stroke after stroke, with rays aimed at what moved; the summed slack
    /// eventually forces a full refit, which clears it.
    #[test]
    fn a_region_refit_keeps_hits_exact_through_many_local_strokes() {
        let mut rng = Rng(23);
        let mut mesh = icosphere(4);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        let mut full_refits = 0;
        for round in 0..60 {
            let center = rng.dir();
            let radius = rng.range(0.1, 0.4);
            let pull = rng.vec(0.3);
            // some strokes drift below, some above the full-refit limit
            // (rays start close to the surface, where the boxes' relative widening along the
            // ray is far smaller than the drift, so the slack is what keeps them conservative)
            let drift = if round % 10 == 9 {
                1e-3
            } else {
                rng.range(0.0, 3e-5)
            };
            let mut lo = Vec3::INFINITY;
            let mut hi = Vec3::NEG_INFINITY;
            let mut measured: f32 = 0.0;
            for p in &mut mesh.0 {
                let old = *p;
                if old.distance(center) < radius {
                    lo = lo.min(old);
                    hi = hi.max(old);
                    *p += pull * (1.0 - old.distance(center) / radius);
                } else {
                    *p += rng.vec(drift);
                    measured = measured.max((*p - old).abs().max_element());
                }
            }
            let before = bvh.slack;
            bvh.refit_region(&mesh.0, &mesh.1, (lo, hi), measured);
            if bvh.slack < before || (bvh.slack == 0.0 && measured > 0.0) {
                full_refits += 1;
            }
            for _ in 0..150 {
                let target = center + rng.vec(radius);
                let o = target + rng.dir() * 3.0;
                agree(&bvh, &mesh, o, target - o, f32::INFINITY);
                let target = rng.dir();
                let o = target * rng.range(1.001, 1.02);
                agree(&bvh, &mesh, o, target * 0.9 - o, f32::INFINITY);
            }
        }
        assert!(full_refits >= 3, "{full_refits} full refits");
        assert!(bvh.slack <= MAX_SLACK * 3.0);
    }

    /// A drift the tree did not refit is what the ray tests grow the boxes by: a plane lifted
    /// by δ is still hit by a ray from 2δ above the old plane that stops at 1.5δ, short of the
    /// unrefitted boxes (at z = 0).
    #[test]
    fn the_drift_grows_every_box_in_the_ray_test() {
        let mut mesh = grid(16, |_, _| 0.0);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        let lift = 5e-5;
        for p in &mut mesh.0 {
            p.z += lift;
        }
        let nothing = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        bvh.refit_region(&mesh.0, &mesh.1, nothing, lift);
        assert!(bvh.slack >= lift && bvh.bounds().1.z == 0.0, "not refitted");
        let mut rng = Rng(5);
        for _ in 0..200 {
            let o = Vec3::new(rng.range(-0.9, 0.9), rng.range(-0.9, 0.9), 2.0 * lift);
            let hit = agree(&bvh, &mesh, o, -Vec3::Z, 1.5 * lift);
            assert!(hit.is_some(), "missed from {o}");
        }
    }

    /// The region refit leaves the boxes away from the region as they were (though a small
    /// drift moved their triangles), and gives the leaves in it the boxes a full refit gives.
    #[test]
    fn a_region_refit_touches_only_the_region() {
        let mut mesh = grid(64, |_, _| 0.0);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        let (lo, hi) = (Vec3::new(-0.2, -0.2, -1.0), Vec3::new(0.2, 0.2, 1.0));
        for p in &mut mesh.0 {
            if p.cmpge(lo).all() && p.cmple(hi).all() {
                p.z += 0.1;
            } else {
                p.z += 1e-6;
            }
        }
        let untouched = bvh.clone();
        bvh.refit_region(&mesh.0, &mesh.1, (lo, hi), 1e-6);
        let mut full = untouched.clone();
        full.refit(&mesh.0, &mesh.1);
        let (mut kept, mut refitted) = (0, 0);
        for ((a, b), f) in bvh.nodes.iter().zip(&untouched.nodes).zip(&full.nodes) {
            let meets = b.min.cmple(hi).all() && b.max.cmpge(lo).all();
            if !meets {
                assert_eq!((a.min, a.max), (b.min, b.max));
                assert_ne!((a.min, a.max), (f.min, f.max));
                kept += 1;
            } else if a.count > 0 {
                assert_eq!((a.min, a.max), (f.min, f.max));
                refitted += 1;
            }
        }
        assert!(
            kept > refitted && refitted > 10,
            "{kept} kept, {refitted} refitted"
        );
        assert!(bvh.slack >= 1e-6);
    }

    #[test]
    fn rays_at_grid_edges_and_vertices_never_fall_through() {
        let mut rng = Rng(7);
        for mesh in [grid(16, |_, _| 0.0), grid(16, wave)] {
            let bvh = Bvh::build(&mesh.0, &mesh.1);
            let mut targets: Vec<(Vec3, bool)> = Vec::new();
            for &[a, b, c] in &mesh.1 {
                let p = [a, b, c].map(|i| mesh.0[i as usize]);
                let inside = |v: Vec3| v.x.abs() < 1.0 && v.y.abs() < 1.0;
                for k in 0..3 {
                    let (s, e) = (p[k], p[(k + 1) % 3]);
                    let m = (s + e) * 0.5;
                    targets.push((s, inside(s)));
                    targets.push((m, inside(m)));
                }
            }
            for (target, interior) in targets {
                for side in [1.0, -1.0] {
                    let straight = Vec3::new(0.0, 0.0, -side);
                    let o = target - straight * 2.0;
                    let oblique = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 2.0 * side);
                    let rays = [
                        (o, straight),
                        (o, Vec3::new(-0.0, -0.0, -side)),
                        (target + oblique, -oblique),
                    ];
                    for (o, d) in rays {
                        let hit = agree(&bvh, &mesh, o, d, f32::INFINITY);
                        if interior {
                            assert!(hit.is_some(), "fell through at {target:?} from {o:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn near_misses_at_open_borders_agree() {
        // Barycentric tolerance accepts rays just outside a border edge; the
        // BVH must accept exactly the same ones as brute force.
        let mesh = grid(2, |x, y| 0.1 * x * y);
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let mut rng = Rng(17);
        let corners = [
            (-1.0, -1.0),
            (1.0, -1.0),
            (1.0, 1.0),
            (-1.0, 1.0),
            (0.0, 1.0),
            (1.0, 0.3),
        ];
        for (cx, cy) in corners {
            let (mut hits, mut misses) = (0, 0);
            for k in 0..40 {
                let offset = 2.0f32.powi(-(k % 20) - 4);
                let out = Vec3::new(cx, cy, 0.0).normalize() * offset;
                let target = Vec3::new(cx, cy, 0.1 * cx * cy) + out;
                for distance in [1.0, 10.0, 100.0, 1000.0] {
                    let o = target + rng.dir() * distance;
                    match agree(&bvh, &mesh, o, target - o, f32::INFINITY) {
                        Some(_) => hits += 1,
                        None => misses += 1,
                    }
                }
            }
            assert!(hits > 0 && misses > 0, "{hits} {misses}");
        }
    }

    #[test]
    fn refit_matches_brute_force_on_moved_vertices() {
        let mut mesh = icosphere(3);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        for p in &mut mesh.0 {
            let warp = Vec3::new((2.0 * p.y).sin(), (3.0 * p.z).cos(), (1.5 * p.x).sin());
            *p = *p * 1.3 + warp * 0.4;
        }
        bvh.refit(&mesh.0, &mesh.1);
        let fresh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.bounds(), fresh.bounds());
        let mut rng = Rng(3);
        for _ in 0..3000 {
            let o = rng.dir() * rng.range(0.0, 4.0);
            let d = rng.dir();
            let hit = agree(&bvh, &mesh, o, d, f32::INFINITY);
            assert_eq!(hit, fresh.raycast(&mesh.0, &mesh.1, o, d, f32::INFINITY));
        }
    }

    #[test]
    fn empty_mesh() {
        let mut bvh = Bvh::build(&[], &[]);
        assert_eq!(bvh.num_triangles(), 0);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::ZERO));
        bvh.refit(&[], &[]);
        assert_eq!(
            bvh.raycast(&[], &[], Vec3::ZERO, Vec3::X, f32::INFINITY),
            None
        );
        assert_eq!(
            raycast_brute_force(&[], &[], Vec3::ZERO, Vec3::X, 1.0),
            None
        );
    }

    fn one_triangle() -> Mesh {
        (vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]])
    }

    #[test]
    fn one_triangle_hit_details() {
        let mesh = one_triangle();
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)));
        let from_above = Vec3::new(0.25, 0.25, 2.0);
        let hit = agree(
            &bvh,
            &mesh,
            from_above,
            Vec3::new(0.0, 0.0, -2.0),
            f32::INFINITY,
        );
        let hit = hit.expect("hit from above");
        assert_eq!(hit.triangle, 0);
        assert_eq!(hit.distance, 1.0);
        assert_eq!(hit.barycentric, [0.5, 0.25, 0.25]);
        assert_eq!(hit.point, Vec3::new(0.25, 0.25, 0.0));
        assert_eq!(hit.normal, Vec3::Z);
        // Double-sided, normal facing the origin.
        let from_below = Vec3::new(0.25, 0.25, -1.0);
        let hit = agree(&bvh, &mesh, from_below, Vec3::Z, f32::INFINITY);
        assert_eq!(hit.map(|h| h.normal), Some(-Vec3::Z));
        // Pointing away, parallel, zero or non-finite direction: no hit.
        for d in [Vec3::Z, Vec3::X, Vec3::ZERO, Vec3::NAN, Vec3::INFINITY] {
            assert_eq!(agree(&bvh, &mesh, from_above, d, f32::INFINITY), None);
        }
        assert_eq!(agree(&bvh, &mesh, Vec3::NAN, -Vec3::Z, f32::INFINITY), None);
    }

    #[test]
    fn max_distance_is_respected() {
        let mesh = one_triangle();
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let o = Vec3::new(0.2, 0.2, 1.0);
        let d = Vec3::new(0.0, 0.0, -0.5); // hits at t = 2
        assert_eq!(agree(&bvh, &mesh, o, d, 2.0).map(|h| h.distance), Some(2.0));
        assert_eq!(agree(&bvh, &mesh, o, d, 1.999), None);
        assert_eq!(agree(&bvh, &mesh, o, d, 0.0), None);
        assert_eq!(agree(&bvh, &mesh, o, d, -1.0), None);
        assert_eq!(agree(&bvh, &mesh, o, d, f32::NAN), None);
        // The nearest of two layers, unless it is beyond the limit.
        let sphere = icosphere(2);
        let bvh = Bvh::build(&sphere.0, &sphere.1);
        let far = Vec3::new(0.0, 0.0, -3.0);
        let near = agree(&bvh, &sphere, far, Vec3::Z, f32::INFINITY).map(|h| h.point.z);
        assert!(near.is_some_and(|z| z < -0.9));
        let beyond = agree(&bvh, &sphere, Vec3::new(0.0, 0.0, -0.5), Vec3::Z, 0.1);
        assert_eq!(beyond, None);
        let mut rng = Rng(11);
        for _ in 0..500 {
            let o = rng.dir() * 3.0;
            agree(&bvh, &sphere, o, -o, rng.range(0.0, 1.0));
        }
    }

    #[test]
    fn degenerate_triangles_never_hit() {
        let positions = vec![
            Vec3::ZERO,
            Vec3::ONE,
            Vec3::splat(2.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let zero_area = (
            positions.clone(),
            vec![[0, 1, 2], [0, 0, 0], [3, 3, 4], [1, 0, 2]],
        );
        let bvh = Bvh::build(&zero_area.0, &zero_area.1);
        let mut rng = Rng(5);
        for _ in 0..500 {
            let o = rng.vec(3.0);
            let target = rng.vec(2.0).abs();
            assert_eq!(agree(&bvh, &zero_area, o, target - o, f32::INFINITY), None);
        }
        // Mixed with a real triangle, only the real one is ever hit.
        let mixed = (positions, vec![[0, 1, 2], [0, 3, 4], [3, 3, 4]]);
        let bvh = Bvh::build(&mixed.0, &mixed.1);
        let hit = agree(
            &bvh,
            &mixed,
            Vec3::new(0.1, 0.1, 1.0),
            -Vec3::Z,
            f32::INFINITY,
        );
        assert_eq!(hit.map(|h| h.triangle), Some(1));
    }

    #[test]
    fn bad_indices_and_nan_vertices_are_skipped() {
        let mut positions = vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::Y,
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let triangles = vec![
            [0, 1, 2],
            [1, 4, 99],
            [u32::MAX, 0, 1],
            [1, 3, 2],
            [1, 4, 2],
        ];
        let mut bvh = Bvh::build(&positions, &triangles);
        assert_eq!(bvh.num_triangles(), 5);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)));
        let mesh = (positions.clone(), triangles.clone());
        let mut rng = Rng(9);
        for _ in 0..500 {
            let o = rng.vec(2.0) + Vec3::Z * 3.0;
            if let Some(h) = agree(&bvh, &mesh, o, rng.vec(1.0) - o, f32::INFINITY) {
                assert!(h.triangle == 0 || h.triangle == 4);
            }
        }
        // The NaN vertex becomes valid: refit must make its triangle pickable.
        positions[3] = Vec3::ONE;
        bvh.refit(&positions, &triangles);
        let mesh = (positions, triangles);
        let o = Vec3::new(0.7, 0.7, 2.0);
        let hit = agree(&bvh, &mesh, o, -Vec3::Z, f32::INFINITY);
        assert_eq!(hit.map(|h| h.triangle), Some(3));
        // Only unusable triangles: nothing to frame or hit, and no panic.
        let nan_only = (vec![Vec3::NAN; 3], vec![[0, 1, 2], [0, 1, 7]]);
        let mut bvh = Bvh::build(&nan_only.0, &nan_only.1);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::ZERO));
        assert_eq!(
            agree(&bvh, &nan_only, Vec3::Z, -Vec3::Z, f32::INFINITY),
            None
        );
        bvh.refit(&[], &[]);
        assert_eq!(
            bvh.raycast(&[], &[], Vec3::Z, -Vec3::Z, f32::INFINITY),
            None
        );
    }

    #[test]
    fn corrupted_mesh_matches_brute_force_and_recovers_on_refit() {
        let (clean, mut tris) = grid(120, wave);
        let mut pos = clean.clone();
        let mut rng = Rng(21);
        for _ in 0..400 {
            let v = (rng.next() % pos.len() as u64) as usize;
            pos[v] = Vec3::new(f32::NAN, 0.0, f32::INFINITY);
        }
        for _ in 0..200 {
            let t = (rng.next() % tris.len() as u64) as usize;
            tris[t][(rng.next() % 3) as usize] = u32::MAX - (rng.next() % 5) as u32;
        }
        let mut bvh = Bvh::build(&pos, &tris);
        let rays: Vec<(Vec3, Vec3)> = (0..500)
            .map(|_| {
                let o = rng.vec(1.5) + Vec3::Z * 2.0;
                (o, rng.vec(1.0) - o)
            })
            .collect();
        let corrupted = (pos, tris.clone());
        for &(o, d) in &rays {
            agree(&bvh, &corrupted, o, d, f32::INFINITY);
        }
        // Repaired vertices become pickable after a refit alone.
        bvh.refit(&clean, &tris);
        let repaired = (clean, tris);
        for &(o, d) in &rays {
            agree(&bvh, &repaired, o, d, f32::INFINITY);
        }
    }

    #[test]
    fn stacked_duplicates_and_extreme_coordinates() {
        // Identical centroids defeat SAH; the median fallback must cope.
        let mut mesh = one_triangle();
        mesh.1 = vec![[0, 1, 2]; 3000];
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let hit = agree(
            &bvh,
            &mesh,
            Vec3::new(0.2, 0.2, 1.0),
            -Vec3::Z,
            f32::INFINITY,
        );
        assert_eq!(hit.map(|h| h.triangle), Some(0));
        // Coordinates near the f32 limits must not panic or overflow the build.
        let big = f32::MAX / 4.0;
        let pos = vec![
            Vec3::new(-big, -big, 0.0),
            Vec3::new(big, -big, 0.0),
            Vec3::new(0.0, big, 0.0),
            Vec3::new(-1e-30, 0.0, 1e-30),
            Vec3::new(1e-30, 0.0, 1e-30),
            Vec3::new(0.0, 1e-30, 1e-30),
        ];
        let mesh = (pos, vec![[0, 1, 2], [3, 4, 5], [0, 4, 2]]);
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let mut rng = Rng(23);
        for _ in 0..200 {
            let o = rng.vec(2.0);
            agree(&bvh, &mesh, o, rng.dir(), f32::INFINITY);
            agree(&bvh, &mesh, o * 1e30, rng.dir(), f32::INFINITY);
        }
    }

    #[test]
    fn large_grid_smoke_test() {
        let mesh = grid(317, wave); // 200,978 triangles
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.num_triangles(), mesh.1.len());
        let (min, max) = bvh.bounds();
        assert_eq!((min.x, min.y, max.x, max.y), (-1.0, -1.0, 1.0, 1.0));
        let mut rng = Rng(13);
        for _ in 0..10 {
            let o = Vec3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), 2.0);
            let d = Vec3::new(rng.range(-0.2, 0.2), rng.range(-0.2, 0.2), -1.0);
            assert!(agree(&bvh, &mesh, o, d, f32::INFINITY).is_some());
        }
        bvh.refit(&mesh.0, &mesh.1);
        assert_eq!(bvh.bounds(), (min, max));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Small integer coordinates make shared edges, coplanar and
        /// degenerate triangles, and axis-aligned rays common.
        #[test]
        fn soups_match_brute_force(
            verts in prop::collection::vec((-3i8..=3, -3i8..=3, -3i8..=3), 1..12),
            tris in prop::collection::vec((0u32..14, 0u32..14, 0u32..14), 0..40),
            rays in prop::collection::vec(
                ((-4i8..=4, -4i8..=4, -4i8..=4), (-2i8..=2, -2i8..=2, -2i8..=2), 0u8..4),
                1..40,
            ),
        ) {
            let v = |(x, y, z): (i8, i8, i8)| Vec3::new(x as f32, y as f32, z as f32);
            let positions: Vec<Vec3> = verts.into_iter().map(v).collect();
            let triangles: Vec<[u32; 3]> = tris.into_iter().map(|(a, b, c)| [a, b, c]).collect();
            let mesh = (positions, triangles);
            let bvh = Bvh::build(&mesh.0, &mesh.1);
            for (o, d, m) in rays {
                let max = [f32::INFINITY, 0.5, 1.0, 3.0][m as usize];
                let o = v(o) * 0.5;
                agree(&bvh, &mesh, o, v(d), max);
            }
        }
    }
}
