//! "Subdivide for sculpting": Loop subdivision of a document's vertex sets, as one topology
//! change (see [`Document::subdivided`]).
//!
//! A low-poly asset (a Kenney car) gives a brush a handful of vertices to move; a few Loop
//! rounds give it a surface. Each set is subdivided on its own (linked duplicates keep sharing
//! it), every primitive's triangles stay a contiguous range (triangle t's children are
//! 4t..4t+3, see [`super::subdivide::loop_step`]), so each instance keeps its material.
//!
//! Vertices at one position (a glTF's copies along a UV seam) are welded before subdividing,
//! so the surface stays smooth and closed across the seam, and split again afterwards by their
//! corner attributes (texture coordinates, colours), which ride along per triangle corner and
//! are interpolated linearly inside each parent triangle: a seam stays a seam. Normals are
//! recomputed from the new positions. The painted mask is carried like the positions (Loop's
//! weights are convex, so it stays in [0, 1]); the loaded positions are subdivided with the
//! same weights, so the heat map still measures the sculpt against the (smoothed) loaded shape.

use super::geometry::{Geometry, Instance, VertexSet};
use super::refine_local::{Split, child_starts, expand, red_green, within_reach};
use super::subdivide::loop_step;
use super::texture::Appearance;
use super::{Document, Source};
use glam::{Mat4, Vec3};
use std::collections::HashMap;
use std::sync::Arc;

/// The most rounds one request may ask for (each quadruples the triangles).
pub const MAX_ROUNDS: u32 = 4;

/// A per-vertex attribute of a subdivided set (up to 4 components).
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// glTF attribute name (`TEXCOORD_0`, `COLOR_0`), or [`OBJ_VT`] for an OBJ's `vt`.
    pub name: String,
    /// Components used (2 for texture coordinates, 3 or 4 for colours).
    pub dims: usize,
    /// One value per vertex of the set.
    pub values: Vec<[f32; 4]>,
}

/// The name of an OBJ's texture coordinates (as OBJ has them: v up).
pub const OBJ_VT: &str = "vt";

/// A corner attribute before subdividing: per triangle of the set, each corner's value.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerChannel {
    /// As [`Channel::name`].
    pub name: String,
    /// As [`Channel::dims`].
    pub dims: usize,
    /// Per triangle, per corner.
    pub corners: Vec<[[f32; 4]; 3]>,
}

/// What a subdivided document has that its source file does not: export writes its sets as
/// new meshes rather than as edits of the file's.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Topology {
    /// Loop rounds applied so far (over every request).
    pub rounds: u32,
    /// Per set: its per-vertex attributes (`None`: the set was not subdivided).
    pub sets: Vec<Option<Vec<Channel>>>,
}

impl Topology {
    /// Whether set `s` was subdivided.
    pub fn is_refined(&self, s: usize) -> bool {
        self.sets.get(s).is_some_and(Option::is_some)
    }

    /// Set `s`'s channel `name`, if it has one.
    pub fn channel(&self, s: usize, name: &str) -> Option<&Channel> {
        self.sets.get(s)?.as_ref()?.iter().find(|c| c.name == name)
    }
}

/// A document's state that a topology change replaces as a whole: what undo swaps back.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The geometry (sets, instances, world layout).
    pub geometry: Geometry,
    /// The viewport's textures and per-triangle corners.
    pub appearance: Arc<Appearance>,
    /// The subdivision state.
    pub topology: Option<Arc<Topology>>,
}

/// Equal when the meshes are equal bit for bit (world positions, triangles, masks) and so is
/// the subdivision state: what a test of undo compares.
impl PartialEq for Snapshot {
    fn eq(&self, other: &Self) -> bool {
        let bits = |g: &Geometry| -> Vec<[u32; 3]> {
            g.world_positions
                .iter()
                .map(|p| p.to_array().map(f32::to_bits))
                .collect()
        };
        let (a, b) = (&self.geometry, &other.geometry);
        bits(a) == bits(b)
            && a.world_triangles == b.world_triangles
            && a.sets.len() == b.sets.len()
            && a.sets.iter().zip(&b.sets).all(|(x, y)| {
                x.triangles == y.triangles
                    && x.mask
                        .iter()
                        .map(|m| m.to_bits())
                        .eq(y.mask.iter().map(|m| m.to_bits()))
            })
            && self.topology == other.topology
    }
}

impl Snapshot {
    /// Roughly the memory it holds (for the undo budget).
    pub fn bytes(&self) -> usize {
        state_bytes(&self.geometry, &self.appearance, self.topology.as_deref())
    }
}

/// Roughly the memory a document state holds.
fn state_bytes(g: &Geometry, appearance: &Appearance, topology: Option<&Topology>) -> usize {
    {
        let sets: usize = g
            .sets
            .iter()
            .map(|s| s.positions.len() * 60 + s.triangles.len() * 36 + s.mask.len() * 4)
            .sum();
        let world = g.world_positions.len() * 24 + g.world_triangles.len() * 20;
        let corners = appearance.corners.len() * 28;
        let channels: usize = topology
            .iter()
            .flat_map(|t| t.sets.iter().flatten().flatten())
            .map(|c| c.values.len() * 16)
            .sum();
        sets + world + corners + channels + size_of::<Snapshot>()
    }
}

fn mid4(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    std::array::from_fn(|i| (a[i] + b[i]) * 0.5)
}

/// Where a request subdivides.
#[derive(Debug, Clone, PartialEq)]
pub enum Reach {
    /// Every triangle, by Loop's rules (smoothing).
    Whole,
    /// The triangles within `radius` of any of the world points `centers` (the brush and,
    /// with symmetry, its mirror images, so that the new vertices are mirrored too), by
    /// red-green refinement at the edge midpoints (no smoothing; see
    /// [`super::refine_local`]).
    Near {
        /// World space.
        centers: Vec<Vec3>,
        /// World units.
        radius: f32,
    },
}

/// A set after [`refine_set`]: the new set, its per-vertex channels, and per round how each
/// triangle was split.
pub struct Refined {
    /// The new set.
    pub set: VertexSet,
    /// Its per-vertex attributes.
    pub channels: Vec<Channel>,
    /// Per round, per parent triangle of that round.
    pub splits: Vec<Vec<Split>>,
}

/// `rounds` rounds of `set` within `reach` (welded by position, split again by `channels`);
/// `frames` are the set's placements (where [`Reach::Near`] measures its distance).
pub fn refine_set(
    set: &VertexSet,
    channels: &[CornerChannel],
    rounds: u32,
    reach: &Reach,
    frames: &[Mat4],
) -> Refined {
    // weld: one vertex per distinct position
    let mut welded_of: HashMap<[u32; 3], u32> = HashMap::with_capacity(set.positions.len());
    let mut first_of: Vec<usize> = Vec::new();
    let weld: Vec<u32> = set
        .positions
        .iter()
        .enumerate()
        .map(|(v, p)| {
            let next = first_of.len() as u32;
            *welded_of
                .entry(p.to_array().map(f32::to_bits))
                .or_insert_with(|| {
                    first_of.push(v);
                    next
                })
        })
        .collect();
    let mut positions: Vec<Vec3> = first_of.iter().map(|&v| set.positions[v]).collect();
    let edited = set.any_edited();
    let mut originals: Vec<Vec3> = first_of.iter().map(|&v| set.original[v]).collect();
    let has_mask = !set.mask.is_empty();
    let mut mask: Vec<Vec3> = if has_mask {
        first_of
            .iter()
            .map(|&v| Vec3::new(set.mask.get(v).copied().unwrap_or(0.0), 0.0, 0.0))
            .collect()
    } else {
        Vec::new()
    };
    let mut triangles: Vec<[u32; 3]> = set
        .triangles
        .iter()
        .map(|t| t.map(|v| weld[v as usize]))
        .collect();
    let mut corners: Vec<Vec<[[f32; 4]; 3]>> = channels.iter().map(|c| c.corners.clone()).collect();
    let mut all_splits = Vec::with_capacity(rounds as usize);
    for _ in 0..rounds {
        let (p, t, splits) = match reach {
            Reach::Whole => {
                let (p, t) = loop_step(&positions, &triangles);
                if edited {
                    originals = loop_step(&originals, &triangles).0;
                }
                if has_mask {
                    mask = loop_step(&mask, &triangles).0;
                }
                (p, t, vec![Split::Four; triangles.len()])
            }
            Reach::Near { centers, radius } => {
                let chosen = within_reach(&positions, &triangles, frames, centers, *radius);
                let (splits, t, mids) = red_green(positions.len(), &triangles, chosen);
                let halfway = |xs: &mut Vec<Vec3>| {
                    let more: Vec<Vec3> = mids
                        .iter()
                        .map(|&(a, b)| (xs[a as usize] + xs[b as usize]) * 0.5)
                        .collect();
                    xs.extend(more);
                };
                let mut p = positions.clone();
                halfway(&mut p);
                if edited {
                    halfway(&mut originals);
                }
                if has_mask {
                    halfway(&mut mask);
                }
                (p, t, splits)
            }
        };
        for c in &mut corners {
            *c = expand(c, &splits, mid4);
        }
        positions = p;
        triangles = t;
        all_splits.push(splits);
    }
    if !edited {
        originals.clone_from(&positions);
    }
    // split again: one vertex per welded vertex and distinct corner values
    let same = |a: [f32; 4], b: [f32; 4]| a.map(f32::to_bits) == b.map(f32::to_bits);
    let mut first_variant = vec![u32::MAX; positions.len()];
    let mut more_variants: HashMap<u32, Vec<u32>> = HashMap::new();
    let mut out_welded: Vec<u32> = Vec::with_capacity(positions.len());
    let mut out_channels: Vec<Channel> = channels
        .iter()
        .map(|c| Channel {
            name: c.name.clone(),
            dims: c.dims,
            values: Vec::with_capacity(positions.len()),
        })
        .collect();
    let mut out_triangles = Vec::with_capacity(triangles.len());
    for (t, tri) in triangles.iter().enumerate() {
        let mut new_tri = [0u32; 3];
        for k in 0..3 {
            let w = tri[k];
            let matches = |id: u32, out: &[Channel]| {
                out.iter()
                    .zip(&corners)
                    .all(|(c, cs)| same(c.values[id as usize], cs[t][k]))
            };
            let first = first_variant[w as usize];
            let found = if first == u32::MAX {
                None
            } else if matches(first, &out_channels) {
                Some(first)
            } else {
                more_variants
                    .get(&w)
                    .and_then(|ids| ids.iter().copied().find(|&id| matches(id, &out_channels)))
            };
            new_tri[k] = found.unwrap_or_else(|| {
                let id = out_welded.len() as u32;
                out_welded.push(w);
                for (c, cs) in out_channels.iter_mut().zip(&corners) {
                    c.values.push(cs[t][k]);
                }
                if first == u32::MAX {
                    first_variant[w as usize] = id;
                } else {
                    more_variants.entry(w).or_default().push(id);
                }
                id
            });
        }
        out_triangles.push(new_tri);
    }
    let at = |xs: &[Vec3]| -> Vec<Vec3> { out_welded.iter().map(|&w| xs[w as usize]).collect() };
    let mut new_set = VertexSet::new(at(&positions), out_triangles, None);
    new_set.original = at(&originals).into();
    if has_mask {
        new_set.mask = out_welded
            .iter()
            .map(|&w| mask[w as usize].x.clamp(0.0, 1.0))
            .collect();
    }
    Refined {
        set: new_set,
        channels: out_channels,
        splits: all_splits,
    }
}

/// Per-world-triangle values (`per_world`, laid out instance by instance over each set's
/// range, as [`Geometry::new`] does) carried through every round of `splits` (per set, per
/// round) by `step`, which gives a block of parents' children.
fn expand_world<T: Clone>(
    g: &Geometry,
    per_world: &[T],
    splits: &[Vec<Vec<Split>>],
    starts: &[Vec<Vec<usize>>],
    step: impl Fn(&[T], &[Split]) -> Vec<T>,
) -> Vec<T> {
    let mut out = Vec::new();
    let mut at = 0;
    for inst in &g.instances {
        let n = inst.triangles.len();
        let Some(block) = per_world.get(at..at + n) else {
            break;
        };
        at += n;
        let mut block = block.to_vec();
        let mut range = inst.triangles.clone();
        for (round, start) in splits[inst.set].iter().zip(&starts[inst.set]) {
            block = step(&block, &round[range.clone()]);
            range = start[range.start]..start[range.end];
        }
        out.extend(block);
    }
    out
}

/// The corner channels of set `s` when it was subdivided before: its per-vertex channels read
/// at each corner.
fn channels_of_refined(set: &VertexSet, channels: &[Channel]) -> Vec<CornerChannel> {
    channels
        .iter()
        .map(|c| CornerChannel {
            name: c.name.clone(),
            dims: c.dims,
            corners: set
                .triangles
                .iter()
                .map(|t| t.map(|v| c.values.get(v as usize).copied().unwrap_or([0.0; 4])))
                .collect(),
        })
        .collect()
}

/// An OBJ's `vt` at each corner of its one set (v up, as OBJ has it), if it has any.
fn obj_channels(src: &super::obj::ObjSource, set: &VertexSet) -> Vec<CornerChannel> {
    let Some(tc) = src.corner_texcoords() else {
        return Vec::new();
    };
    let corners = (0..set.triangles.len())
        .map(|t| {
            let c = tc.corners.get(t).copied().unwrap_or([None; 3]);
            c.map(|i| {
                let [u, v] = i
                    .and_then(|i| tc.texcoords.get(i as usize).copied())
                    .unwrap_or([0.0; 2]);
                [u, v, 0.0, 0.0]
            })
        })
        .collect();
    vec![CornerChannel {
        name: OBJ_VT.into(),
        dims: 2,
        corners,
    }]
}

impl Document {
    /// The current state, as a topology change replaces it.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            geometry: self.geometry.clone(),
            appearance: self.appearance.clone(),
            topology: self.topology.clone(),
        }
    }

    /// Roughly the memory the document's current state holds (see [`Snapshot::bytes`]).
    pub fn snapshot_bytes(&self) -> usize {
        state_bytes(&self.geometry, &self.appearance, self.topology.as_deref())
    }

    /// Swaps the document's geometry, appearance and topology with `other`'s (undo and redo
    /// of a topology change: nothing is recomputed, so both directions are bit-exact).
    pub fn swap_state(&mut self, other: &mut Snapshot) {
        std::mem::swap(&mut self.geometry, &mut other.geometry);
        std::mem::swap(&mut self.appearance, &mut other.appearance);
        std::mem::swap(&mut self.topology, &mut other.topology);
    }

    /// The document after `rounds` Loop rounds of every vertex set (see the module docs); the
    /// error says why a set cannot be subdivided (a skinned or morphed glTF primitive, whose
    /// joints and targets cannot be carried).
    pub fn subdivided(&self, rounds: u32) -> Result<Snapshot, String> {
        self.subdivided_within(rounds, Reach::Whole)
    }

    /// The document after `rounds` rounds within `reach`: the whole mesh by Loop, or the
    /// triangles near a point by red-green refinement ([`super::refine_local`]). The error
    /// says why not (nothing within reach, a skinned or morphed glTF primitive, too many
    /// triangles).
    pub fn subdivided_within(&self, rounds: u32, reach: Reach) -> Result<Snapshot, String> {
        if rounds == 0 || rounds > MAX_ROUNDS {
            return Err(format!(
                "subdivide between 1 and {MAX_ROUNDS} rounds at a time, not {rounds}"
            ));
        }
        let g = &self.geometry;
        let new_triangles = g.world_triangles.len().saturating_mul(4usize.pow(rounds));
        if new_triangles > u32::MAX as usize / 4 {
            return Err(format!(
                "{rounds} rounds would make {new_triangles} triangles, more than Kelvin Sculpt \
                 can hold"
            ));
        }
        let mut sets = Vec::with_capacity(g.sets.len());
        let mut topo_sets = Vec::with_capacity(g.sets.len());
        let mut splits = Vec::with_capacity(g.sets.len());
        for (s, set) in g.sets.iter().enumerate() {
            let channels = match (
                self.topology.as_ref().and_then(|t| t.sets.get(s)),
                &self.source,
            ) {
                (Some(Some(known)), _) => channels_of_refined(set, known),
                (_, Source::Obj(src)) => obj_channels(src, set),
                (_, Source::Gltf(src)) => src
                    .corner_channels(g, s)
                    .map_err(|e| format!("{}: {e}", self.file_name()))?,
            };
            let mut frames: Vec<Mat4> = Vec::new();
            for inst in g.instances.iter().filter(|i| i.set == s) {
                if !frames.contains(&inst.world_from_local) {
                    frames.push(inst.world_from_local);
                }
            }
            let refined = refine_set(set, &channels, rounds, &reach, &frames);
            sets.push(refined.set);
            topo_sets.push(Some(refined.channels));
            splits.push(refined.splits);
        }
        let reached = splits.iter().flatten().flatten().any(|s| *s != Split::Keep);
        if !reached {
            return Err("no triangle is within the brush's reach".into());
        }
        let starts: Vec<Vec<Vec<usize>>> = splits
            .iter()
            .map(|rounds| rounds.iter().map(|r| child_starts(r)).collect())
            .collect();
        let instances: Vec<Instance> = g
            .instances
            .iter()
            .map(|i| {
                let mut range = i.triangles.clone();
                for start in &starts[i.set] {
                    range = start[range.start]..start[range.end];
                }
                Instance {
                    triangles: range,
                    ..i.clone()
                }
            })
            .collect();
        let mut geometry = Geometry::new(sets, instances);
        geometry.surfaces.clone_from(&g.surfaces);
        geometry.triangle_surface = expand_world(
            g,
            &g.triangle_surface.to_vec(),
            &splits,
            &starts,
            |block, round| {
                block
                    .iter()
                    .zip(round)
                    .flat_map(|(&x, s)| std::iter::repeat_n(x, s.children()))
                    .collect()
            },
        )
        .into_iter()
        .collect();
        let mut appearance = (*self.appearance).clone();
        if !appearance.corners.is_empty() {
            let mut corners = std::mem::take(&mut appearance.corners);
            corners.resize(g.world_triangles.len(), None);
            let mid2 = |a: [f32; 2], b: [f32; 2]| [(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5];
            appearance.corners = expand_world(g, &corners, &splits, &starts, |block, round| {
                block
                    .iter()
                    .zip(round)
                    .flat_map(|(c, &s)| match c {
                        Some(c) => expand(&[*c], &[s], mid2).into_iter().map(Some).collect(),
                        None => vec![None; s.children()],
                    })
                    .collect()
            });
        }
        let rounds_before = self.topology.as_ref().map_or(0, |t| t.rounds);
        Ok(Snapshot {
            geometry,
            appearance: Arc::new(appearance),
            topology: Some(Arc::new(Topology {
                rounds: rounds_before + rounds,
                sets: topo_sets,
            })),
        })
    }
}
