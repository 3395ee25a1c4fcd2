//! Morton (Z-order) codes: points close in space get close codes, so sorting by them lays
//! neighbours out next to each other in memory (for caches, and for a rasteriser's vertex
//! cache).

use glam::Vec3;

/// Spreads the low 10 bits of `v` to every third bit.
fn spread_bits(v: u32) -> u32 {
    let mut x = v & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    (x | (x << 2)) & 0x0924_9249
}

/// A 30-bit code for each point, on a 1024³ grid over the points' bounding box.
pub fn codes(points: impl Iterator<Item = Vec3> + Clone) -> Vec<u32> {
    let (lo, hi) = points.clone().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    );
    let scale = 1023.0 / (hi - lo).max(Vec3::splat(1e-30));
    points
        .map(|p| {
            let q = ((p - lo) * scale).clamp(Vec3::ZERO, Vec3::splat(1023.0));
            // NaN coordinates clamp to NaN and cast to 0
            spread_bits(q.x as u32)
                | (spread_bits(q.y as u32) << 1)
                | (spread_bits(q.z as u32) << 2)
        })
        .collect()
}

/// Renumbers a mesh's vertices along a Morton curve and orders its triangles by their
/// vertices, so that neighbours in space are neighbours in memory (the same mesh).
pub fn reorder(positions: &[Vec3], triangles: &[[u32; 3]]) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let (p, t, _) = reorder_with(positions, triangles, &vec![(); triangles.len()]);
    (p, t)
}

/// [`reorder`], carrying a value per triangle (its corners' texture coordinates) along.
pub fn reorder_with<T: Copy>(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    per_triangle: &[T],
) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<T>) {
    let code = codes(positions.iter().copied());
    let mut order: Vec<u32> = (0..positions.len() as u32).collect();
    order.sort_by_key(|&v| (code[v as usize], v));
    let mut new_index = vec![0u32; positions.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old as usize] = new as u32;
    }
    let new_positions = order.iter().map(|&v| positions[v as usize]).collect();
    let renumbered: Vec<[u32; 3]> = triangles
        .iter()
        .map(|t| t.map(|v| new_index[v as usize]))
        .collect();
    let mut tri_order: Vec<usize> = (0..triangles.len()).collect();
    tri_order.sort_by_key(|&i| {
        let t = renumbered[i];
        let smallest = *t.iter().min().unwrap_or(&0);
        (smallest, t)
    });
    let new_triangles = tri_order.iter().map(|&i| renumbered[i]).collect();
    let carried = tri_order.iter().map(|&i| per_triangle[i]).collect();
    (new_positions, new_triangles, carried)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_interleave() {
        assert_eq!(spread_bits(0b11), 0b1001);
        assert_eq!(spread_bits(0x3ff).count_ones(), 10);
        assert_eq!(spread_bits(1 << 9), 1 << 27);
    }

    #[test]
    fn codes_follow_the_z_curve() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ONE];
        let c = codes(p.iter().copied());
        assert_eq!(c[0], 0);
        assert_eq!(c[1], spread_bits(1023));
        assert_eq!(c[2], spread_bits(1023) << 1);
        assert_eq!(c[3], spread_bits(1023) * 7);
    }

    #[test]
    fn reordering_keeps_the_mesh() {
        let p = vec![Vec3::ONE, Vec3::ZERO, Vec3::X, Vec3::Y];
        let t = vec![[0, 1, 2], [0, 2, 3], [1, 3, 2]];
        let (q, u) = reorder(&p, &t);
        assert_eq!(q[0], Vec3::ZERO);
        let corners = |pts: &[Vec3], tris: &[[u32; 3]]| {
            let mut all: Vec<[[u32; 3]; 3]> = tris
                .iter()
                .map(|tri| tri.map(|v| pts[v as usize].to_array().map(f32::to_bits)))
                .collect();
            // the same triangles, same winding, starting anywhere: compare as sets
            for c in &mut all {
                let start = (0..3).min_by_key(|&k| c[k]).unwrap_or(0);
                c.rotate_left(start);
            }
            all.sort();
            all
        };
        assert_eq!(corners(&p, &t), corners(&q, &u));
    }
}
