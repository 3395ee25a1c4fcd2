//! Mirror symmetry that stays exact.
//!
//! A symmetric stroke superposes the brush and its mirror images (a grab at c by d, also at
//! Mc by Md; an affine brush's matrix F as M F M). In exact arithmetic that field maps mirror
//! pairs to mirror pairs and leaves a vertex on a mirror plane on it; in floating point the
//! sums run in different orders at p and at Mp, so the last bits differ and asymmetry would
//! accumulate stroke after stroke. So the field is evaluated once per orbit: at the orbit's
//! representative (its lowest vertex index), whose displacement is projected onto the mirror
//! plane where the vertex is its own mirror image, and every partner takes the representative's
//! result mirrored. Mirroring about the local origin negates coordinates, which is exact in
//! floating point, so a mesh that is exactly symmetric stays exactly symmetric, stroke after
//! stroke.
//!
//! Partners are paired once per stroke, on the stroke-start pose: the nearest vertex to the
//! mirror image within [`PAIRING_TOLERANCE`] of the bounding-box diagonal. A pair that is exact
//! (the partner is bit for bit the mirror image) gets the mirrored position; a pair that is only
//! close gets the mirrored displacement, so a nearly symmetric mesh keeps its small asymmetry
//! and nothing far from the brush is snapped.

mod cache;
mod grid;
mod pairing;

pub use cache::{PairingCache, Wanted};
pub use pairing::{Pairing, asymmetry};

use glam::{DMat3, DMat4, DVec3, Mat3, Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// Partners are searched within this fraction of the bounding-box diagonal of the vertices
/// being paired.
pub const PAIRING_TOLERANCE: f32 = 1e-4;

/// Where the mirror planes pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MirrorCenter {
    /// Through the local origin of the instance being sculpted (where modelling tools put
    /// the plane of a mirrored model).
    #[default]
    Origin,
    /// Through the centre of the bounding box, in the same frame.
    BoundingBox,
}

/// Which axes mirror, and about which centre.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Symmetry {
    /// Mirror across X, Y, Z (the plane x = 0 for X, and so on).
    pub axes: [bool; 3],
    /// Where the planes pass.
    pub center: MirrorCenter,
}

impl Symmetry {
    /// Whether any axis mirrors.
    pub fn is_on(&self) -> bool {
        self.axes.iter().any(|&a| a)
    }

    /// The non-identity elements of the group the mirrored axes generate: each is the set of
    /// axes it flips (1 element for one axis, 3 for two, 7 for three), in a fixed order.
    pub fn flips(&self) -> Vec<[bool; 3]> {
        (1u8..8)
            .map(|m| [m & 1 != 0, m & 2 != 0, m & 4 != 0])
            .filter(|f| (0..3).all(|k| !f[k] || self.axes[k]))
            .collect()
    }

    /// Parses `x`, `x,z`, `xyz`, … (the `--symmetry` argument).
    pub fn parse_axes(s: &str) -> Result<[bool; 3], String> {
        let mut axes = [false; 3];
        for c in s.chars().filter(|c| *c != ',' && !c.is_whitespace()) {
            match c.to_ascii_lowercase() {
                'x' => axes[0] = true,
                'y' => axes[1] = true,
                'z' => axes[2] = true,
                _ => return Err(format!("'{s}': the axes are x, y and z, e.g. x or x,z")),
            }
        }
        if axes == [false; 3] {
            return Err(format!("'{s}' names no axis"));
        }
        Ok(axes)
    }

    /// Short label, e.g. "X", "XZ", or "off".
    pub fn label(&self) -> String {
        let s: String = ["X", "Y", "Z"]
            .iter()
            .zip(self.axes)
            .filter(|(_, on)| *on)
            .map(|(n, _)| *n)
            .collect();
        if s.is_empty() { "off".into() } else { s }
    }
}

/// One mirror image in a vertex set's frame: `p ↦ twice_center − p` on the flipped axes.
/// With the centre at the origin this only negates, which is exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flip {
    /// Which axes it negates.
    pub axes: [bool; 3],
    /// Twice the centre the planes pass through.
    pub twice_center: Vec3,
}

impl Flip {
    /// The mirror image of a point.
    pub fn point(&self, p: Vec3) -> Vec3 {
        let mut q = p;
        for k in 0..3 {
            if self.axes[k] {
                q[k] = self.twice_center[k] - p[k];
            }
        }
        q
    }

    /// The mirror image of a displacement.
    pub fn vector(&self, v: Vec3) -> Vec3 {
        let mut q = v;
        for k in 0..3 {
            if self.axes[k] {
                q[k] = -v[k];
            }
        }
        q
    }

    /// Keeps only the part of a displacement the mirror leaves unchanged (what a vertex
    /// that is its own image may do: slide in the plane).
    fn project(&self, before: Vec3, after: Vec3) -> Vec3 {
        let mut q = after;
        for k in 0..3 {
            if self.axes[k] {
                q[k] = before[k];
            }
        }
        q
    }

    /// As a matrix (`local ← local`).
    pub fn matrix(&self) -> DMat4 {
        let s = |k: usize| if self.axes[k] { -1.0 } else { 1.0 };
        let t = |k: usize| {
            if self.axes[k] {
                self.twice_center[k] as f64
            } else {
                0.0
            }
        };
        DMat4::from_cols(
            glam::DVec4::new(s(0), 0.0, 0.0, 0.0),
            glam::DVec4::new(0.0, s(1), 0.0, 0.0),
            glam::DVec4::new(0.0, 0.0, s(2), 0.0),
            glam::DVec4::new(t(0), t(1), t(2), 1.0),
        )
    }
}

/// The flips of `symmetry` about the centre it names, for vertices `positions` (one frame).
pub fn flips_for(symmetry: &Symmetry, positions: &[&[Vec3]]) -> Vec<Flip> {
    let twice_center = match symmetry.center {
        MirrorCenter::Origin => Vec3::ZERO,
        MirrorCenter::BoundingBox => {
            let mut lo = Vec3::splat(f32::INFINITY);
            let mut hi = Vec3::splat(f32::NEG_INFINITY);
            for p in positions.iter().flat_map(|s| s.iter()) {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
            if lo.cmple(hi).all() {
                lo + hi
            } else {
                Vec3::ZERO
            }
        }
    };
    symmetry
        .flips()
        .into_iter()
        .map(|axes| Flip { axes, twice_center })
        .collect()
}

/// The flips of `symmetry` in the frame `world_from_local`: about the origin, or about the
/// centre of the loaded bounding box of every vertex set placed in that frame. What the
/// strokes, the mirrored rings and the mask dabs all mirror by.
pub fn frame_flips(
    geometry: &super::Geometry,
    symmetry: &Symmetry,
    world_from_local: Mat4,
) -> Vec<Flip> {
    let originals: Vec<&[Vec3]> = sets_in_frame(geometry, world_from_local)
        .into_iter()
        .map(|s| geometry.sets[s].original.as_slice())
        .collect();
    flips_for(symmetry, &originals)
}

/// The vertex sets with an instance placed by `world_from_local`.
pub fn sets_in_frame(geometry: &super::Geometry, world_from_local: Mat4) -> Vec<usize> {
    (0..geometry.sets.len())
        .filter(|&s| {
            geometry
                .instances
                .iter()
                .any(|i| i.set == s && i.world_from_local == world_from_local)
        })
        .collect()
}

/// A mirror image in world space: where a brush's image is placed, and how its load turns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldMirror {
    /// Maps a point to its image (the local flip seen through the instance's transform).
    pub point: DMat4,
    /// The orthogonal part that maps a load: a reflection (or a product of them) about the
    /// world planes that the local planes become.
    pub linear: Mat3,
}

impl WorldMirror {
    /// `flip` (in the frame of an instance whose `world ← local` transform is
    /// `world_from_local`) in world space.
    pub fn new(flip: &Flip, world_from_local: Mat4) -> WorldMirror {
        let t = world_from_local.as_dmat4();
        let point = t * flip.matrix() * t.inverse();
        // each flipped axis is a reflection about the world plane its local plane becomes:
        // the normal is the inverse transpose of the local axis
        let normal_from_local = DMat3::from_mat4(t).inverse().transpose();
        let mut linear = DMat3::IDENTITY;
        for k in 0..3 {
            if flip.axes[k] {
                let n = (normal_from_local * DVec3::AXES[k]).normalize_or_zero();
                let outer = DMat3::from_cols(n * n.x, n * n.y, n * n.z);
                linear *= DMat3::IDENTITY - outer * 2.0;
            }
        }
        WorldMirror {
            point,
            linear: linear.as_mat3(),
        }
    }

    /// The image of a world point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.point.transform_point3(p.as_dvec3()).as_vec3()
    }
}

/// Equal coordinates, with −0 and +0 the same (the mirror image of 0 is −0).
fn same_point(a: Vec3, b: Vec3) -> bool {
    a.cmpeq(b).all()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sym(axes: [bool; 3]) -> Symmetry {
        Symmetry {
            axes,
            center: MirrorCenter::Origin,
        }
    }

    #[test]
    fn the_group_has_the_right_elements() {
        assert!(sym([false; 3]).flips().is_empty());
        assert_eq!(
            sym([true, false, false]).flips(),
            vec![[true, false, false]]
        );
        assert_eq!(sym([true, false, true]).flips().len(), 3);
        assert_eq!(sym([true; 3]).flips().len(), 7);
        assert_eq!(Symmetry::parse_axes("x,Z").unwrap(), [true, false, true]);
        assert_eq!(Symmetry::parse_axes("xyz").unwrap(), [true; 3]);
        assert!(Symmetry::parse_axes("w").is_err());
        assert!(Symmetry::parse_axes(",").is_err());
    }

    #[test]
    fn seam_duplicates_pair_one_to_one_and_the_plane_pairs_with_itself() {
        let p = vec![
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(-1.0, 2.0, 3.0),
            Vec3::new(0.0, 5.0, 0.0),
            Vec3::new(-1.0, 2.0, 3.0),
            Vec3::new(7.0, 0.0, 0.0),
        ];
        let flips = flips_for(&sym([true, false, false]), &[&p]);
        let pairing = Pairing::build(&p, &flips);
        assert_eq!(pairing.partner(0, 0), Some(2));
        assert_eq!(pairing.partner(0, 1), Some(4));
        assert_eq!(pairing.partner(0, 2), Some(0));
        assert_eq!(pairing.partner(0, 4), Some(1));
        assert_eq!(pairing.partner(0, 3), Some(3));
        assert_eq!(pairing.partner(0, 5), None);
        assert_eq!(pairing.unpaired(), 1);
    }

    #[test]
    fn enforcing_mirrors_the_representative_and_projects_the_plane() {
        let before = vec![
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(-1.0, 2.0, 3.0),
            Vec3::new(0.0, 5.0, 0.0),
        ];
        let flips = flips_for(&sym([true, false, false]), &[&before]);
        let pairing = Pairing::build(&before, &flips);
        let mut after = vec![
            Vec3::new(1.2500001, 2.5000002, 3.0),
            Vec3::new(-1.25, 2.5, 3.0),
            Vec3::new(1e-9, 5.5, 0.0),
        ];
        pairing.enforce(&before, &mut after, None);
        // the representative is the first by position: x = −1 before x = 1
        assert_eq!(after[1], Vec3::new(-1.25, 2.5, 3.0));
        assert_eq!(after[0], Vec3::new(1.25, 2.5, 3.0));
        assert_eq!(after[2], Vec3::new(0.0, 5.5, 0.0));
        assert_eq!(asymmetry(&after, &pairing), 0.0);
    }

    #[test]
    fn a_nearly_symmetric_pair_gets_the_mirrored_displacement() {
        let before = vec![Vec3::new(1.0, 0.0, 0.0), Vec3::new(-1.00001, 0.0, 0.0)];
        let flips = flips_for(&sym([true, false, false]), &[&before]);
        let pairing = Pairing::build(&before, &flips);
        let mut after = vec![Vec3::new(1.0, 0.0, 0.0), Vec3::new(-1.50001, 0.25, 0.0)];
        pairing.enforce(&before, &mut after, None);
        assert_eq!(after[1], Vec3::new(-1.50001, 0.25, 0.0));
        assert_eq!(
            after[0],
            before[0] + Vec3::new(-(after[1].x - before[1].x), 0.25, 0.0)
        );
    }

    #[test]
    fn the_world_mirror_of_a_rotated_instance_is_a_reflection() {
        let t = Mat4::from_rotation_z(0.7) * Mat4::from_translation(Vec3::new(3.0, 0.0, 0.0));
        let flip = Flip {
            axes: [true, false, false],
            twice_center: Vec3::ZERO,
        };
        let w = WorldMirror::new(&flip, t);
        let local = Vec3::new(0.5, 1.0, -2.0);
        let image = w.apply(t.transform_point3(local));
        let expected = t.transform_point3(flip.point(local));
        assert!((image - expected).length() < 1e-5);
        let l = w.linear;
        assert!((l * l - Mat3::IDENTITY).abs_diff_eq(Mat3::ZERO, 1e-6));
        assert!((l.determinant() + 1.0).abs() < 1e-6);
    }
}
