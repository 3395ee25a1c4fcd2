//! Which triangles use each vertex: how a stroke's press finds the triangles it can move
//! (see [`super::order::TriangleOrder::around`]) in time that grows with the vertices it
//! reaches, not with the mesh.
//!
//! Compressed rows, 4 bytes per vertex and 12 per triangle, built in place (no second
//! array of counts while it is filled): at 10M vertices the viewport's largest array after
//! its index data.

use std::ops::Range;

/// Per vertex, the triangles (indices into the slice it was built from) with a corner on it.
#[derive(Debug, Clone, Default)]
pub struct VertexTriangles {
    /// Vertex v's triangles are `triangles[starts[v]..starts[v + 1]]`.
    starts: Vec<u32>,
    triangles: Vec<u32>,
}

impl VertexTriangles {
    /// The triangles around each of `num_vertices` vertices; a corner out of range is left
    /// out (its triangle is never cullable, see [`super::order::cullable_triangles`]).
    pub fn new(num_vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let in_range = |v: u32| (v as usize) < num_vertices;
        // counts in starts[v + 1], summed to each row's start
        // each distinct corner once (a degenerate triangle is in its vertex's row once)
        let corners = |t: &[u32; 3]| {
            let [a, b, c] = *t;
            [
                Some(a),
                (b != a).then_some(b),
                (c != a && c != b).then_some(c),
            ]
            .into_iter()
            .flatten()
            .filter(|&v| in_range(v))
        };
        let mut starts = vec![0u32; num_vertices + 1];
        for v in triangles.iter().flat_map(corners) {
            starts[v as usize + 1] += 1;
        }
        for v in 0..num_vertices {
            starts[v + 1] += starts[v];
        }
        // filled with starts[v + 1] as row v's cursor; the cursors end at the next row's start,
        // so the rows then begin one place on: shifted back, they begin where they should
        let mut items = vec![0u32; starts[num_vertices] as usize];
        for (t, triangle) in triangles.iter().enumerate() {
            for v in corners(triangle) {
                let cursor = &mut starts[v as usize];
                items[*cursor as usize] = t as u32;
                *cursor += 1;
            }
        }
        starts.rotate_right(1);
        starts[0] = 0;
        Self {
            starts,
            triangles: items,
        }
    }

    /// The triangles with a corner on `v`, each once (none where `v` is out of range).
    pub fn of(&self, v: u32) -> &[u32] {
        let v = v as usize;
        match (self.starts.get(v), self.starts.get(v + 1)) {
            (Some(&a), Some(&b)) => &self.triangles[a as usize..b as usize],
            _ => &[],
        }
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }

    /// The triangles of `triangles` (the slice this was built from) with a corner in one of
    /// the sorted vertex `runs`, each once, ascending (corners out of range do not count).
    /// Each triangle is taken from its first corner in the runs, so none needs removing twice.
    pub fn around(&self, triangles: &[[u32; 3]], runs: &[Range<u32>]) -> Vec<u32> {
        let in_runs = |v: u32| {
            let i = runs.partition_point(|r| r.end <= v);
            runs.get(i).is_some_and(|r| r.contains(&v))
        };
        let mut out = Vec::new();
        let end = self.num_vertices() as u32;
        for run in runs {
            for v in run.start.min(end)..run.end.min(end) {
                for &t in self.of(v) {
                    let first = triangles[t as usize]
                        .iter()
                        .copied()
                        .find(|&u| u < end && in_runs(u));
                    if first == Some(v) {
                        out.push(t);
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of quads, two triangles each, over a 2 × `n` grid of vertices.
    fn strip(n: u32) -> Vec<[u32; 3]> {
        (0..n - 1)
            .flat_map(|i| [[i, i + n, i + 1], [i + 1, i + n, i + n + 1]])
            .collect()
    }

    #[test]
    fn each_vertex_lists_exactly_the_triangles_on_it() {
        let triangles = strip(7);
        let around = VertexTriangles::new(14, &triangles);
        assert_eq!(around.num_vertices(), 14);
        for v in 0..14u32 {
            let expected: Vec<u32> = (0..triangles.len() as u32)
                .filter(|&t| triangles[t as usize].contains(&v))
                .collect();
            assert_eq!(around.of(v), expected, "vertex {v}");
        }
        assert!(around.of(14).is_empty() && around.of(u32::MAX).is_empty());
    }

    // lists of runs, some of one run
    #[allow(clippy::single_range_in_vec_init)]
    #[test]
    fn the_triangles_around_runs_are_those_with_a_corner_in_them_once_each() {
        let mut triangles = strip(9);
        // one naming a vertex that does not exist (first), and a degenerate one
        triangles.push([99, 3, 4]);
        triangles.push([5, 5, 5]);
        let around = VertexTriangles::new(18, &triangles);
        for runs in [
            vec![0..1],
            vec![2..5, 11..12],
            vec![0..18],
            vec![17..40],
            vec![],
        ] {
            let expected: Vec<u32> = (0..triangles.len() as u32)
                .filter(|&t| {
                    triangles[t as usize]
                        .iter()
                        .any(|v| *v < 18 && runs.iter().any(|r| r.contains(v)))
                })
                .collect();
            assert_eq!(around.around(&triangles, &runs), expected, "{runs:?}");
        }
    }
}
