//! The normals a stroke's end leaves to a worker of their own.
//!
//! A Kelvinlet's far field moves every vertex of a mesh by a little, so the exact end of a
//! stroke recomputes every normal: at 10M vertices nearly half of the end, for a change of a
//! few ulps away from the brush. A released end ([`super::session::Session::release_stroke`])
//! records its step without them ([`super::stroke::Ending::leaving_far_normals`]); the
//! session then owes those sets their normals, in pieces of [`NORMALS_PIECE`] vertices, and
//! a worker pays them ([`Renormalling::run`]) while the window goes on. A press stops the
//! worker within a piece and leaves the rest owed (the new stroke's preview recomputes its own
//! region's normals as it moves; the normals are a function of the positions, so a piece
//! paid later from later positions is as exact); anything that reads the normals (an export,
//! an undo, an autosave) waits for them all first.
//!
//! [`NORMALS_PIECE`]: super::geometry::NORMALS_PIECE

use super::geometry::{Geometry, VertexSet};
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Per set, the pieces whose normals are owed.
#[derive(Debug, Clone, Default)]
pub(crate) struct OwedNormals {
    sets: Vec<(usize, Vec<bool>)>,
}

impl OwedNormals {
    /// Whether nothing is owed.
    pub fn is_empty(&self) -> bool {
        self.sets.is_empty()
    }

    /// Owes every piece of `set` (of `geometry`).
    pub fn owe_all(&mut self, geometry: &Geometry, set: usize) {
        let pieces = vec![true; geometry.sets[set].num_normal_pieces()];
        self.forgive(set);
        self.sets.push((set, pieces));
    }

    /// Owes nothing of `set` any more (its normals were all recomputed).
    pub fn forgive(&mut self, set: usize) {
        self.sets.retain(|(s, _)| *s != set);
    }

    /// Takes `set`'s pieces out of `geometry` with what they are owed, for a worker; `stop`
    /// stops it. A set whose vertex count changed since is owed all its pieces.
    pub fn take_out(&mut self, geometry: &mut Geometry, stop: Arc<AtomicBool>) -> Renormalling {
        let sets = std::mem::take(&mut self.sets)
            .into_iter()
            .map(|(s, mut owed)| {
                let vertices = geometry.sets[s].take_out();
                if owed.len() != vertices.num_normal_pieces() {
                    owed = vec![true; vertices.num_normal_pieces()];
                }
                (s, vertices, owed)
            })
            .collect();
        Renormalling { sets, stop }
    }

    /// Pays everything owed on this thread; returns the world vertices rewritten.
    pub fn pay_here(&mut self, geometry: &mut Geometry) -> Vec<Range<u32>> {
        if self.is_empty() {
            return Vec::new();
        }
        let paid = self.take_out(geometry, Arc::default()).run();
        self.settle(paid, geometry)
    }

    /// Puts the sets of a [`Renormalling`] back into `geometry` and refreshes the normals of
    /// their world copies where it recomputed them; owes what it did not get to. Returns the
    /// world vertices rewritten.
    pub fn settle(&mut self, paid: Renormalled, geometry: &mut Geometry) -> Vec<Range<u32>> {
        let mut runs = Vec::new();
        for (s, vertices, owed, was_owed) in paid.sets {
            geometry.sets[s].put_back(vertices);
            let done: Vec<bool> = owed.iter().zip(&was_owed).map(|(o, w)| *w && !o).collect();
            runs.extend(geometry.refresh_set_normals(s, &done));
            if owed.iter().any(|&o| o) {
                self.forgive(s);
                self.sets.push((s, owed));
            }
        }
        runs.sort_unstable_by_key(|r| r.start);
        runs
    }
}

/// Sets taken out with the pieces they are owed (see [`OwedNormals::take_out`]). `Send`: the
/// work of a `kelvin-normals` worker.
#[derive(Debug)]
pub(crate) struct Renormalling {
    sets: Vec<(usize, VertexSet, Vec<bool>)>,
    stop: Arc<AtomicBool>,
}

/// What a [`Renormalling`] did: per set, what is still owed and what was.
#[derive(Debug, Clone)]
pub(crate) struct Renormalled {
    sets: Vec<(usize, VertexSet, Vec<bool>, Vec<bool>)>,
}

impl Renormalling {
    /// Recomputes the owed pieces, until stopped. Should it panic (a bug), the sets still
    /// come back, with nothing owed: the same code would only panic again, every frame.
    pub fn run(self) -> Renormalled {
        let stop = self.stop;
        let sets = self
            .sets
            .into_iter()
            .map(|(s, mut vertices, mut owed)| {
                let was_owed = owed.clone();
                let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    vertices.recompute_owed_normals(&mut owed, &stop)
                }));
                if done.is_err() {
                    eprintln!("note: a set's normals could not be recomputed; kept as they are");
                    owed.fill(false);
                }
                (s, vertices, owed, was_owed)
            })
            .collect();
        Renormalled { sets }
    }
}

/// Stops a running [`Renormalling`] (see [`OwedNormals::take_out`]).
pub(crate) fn stop(flag: &AtomicBool) {
    flag.store(true, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::geometry::{Instance, NORMALS_PIECE, bits};
    use glam::{Mat4, Vec3};

    /// A wavy `n` × `n` grid placed by a rotation, its positions then moved everywhere (as a
    /// far field moves them) with the normals left as they were; and the same with every
    /// normal recomputed.
    fn moved_grid(n: u32) -> (Geometry, Geometry) {
        let mut p = Vec::new();
        for j in 0..n {
            for i in 0..n {
                p.push(Vec3::new(
                    i as f32,
                    j as f32,
                    ((i * 3 + j * 5) % 7) as f32 * 0.3,
                ));
            }
        }
        let mut t = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = j * n + i;
                t.extend([[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]);
            }
        }
        let world_from_local = Mat4::from_rotation_x(0.4);
        let count = t.len();
        let mut g = Geometry::new(
            vec![VertexSet::new(p, t, None)],
            vec![Instance {
                set: 0,
                world_from_local,
                local_from_world: world_from_local.inverse(),
                triangles: 0..count,
                world_offset: 0,
                label: "grid".into(),
            }],
        );
        for (v, q) in g.sets[0].positions.iter_mut().enumerate() {
            q.z += (v % 11) as f32 * 0.02;
        }
        g.refresh_set_at(0, None);
        let mut exact = g.clone();
        exact.update_all_set_normals(0);
        assert_ne!(exact.world_normals, g.world_normals);
        (g, exact)
    }

    /// A worker stopped before it starts does nothing and leaves everything owed; one that
    /// got through some pieces refreshes their world normals and owes the rest; paying the
    /// rest gives the bits of every normal recomputed at once.
    #[test]
    fn stopped_workers_owe_what_they_did_not_do_and_paying_it_is_exact() {
        let (mut g, exact) = moved_grid(400);
        let pieces = g.sets[0].num_normal_pieces();
        assert!(pieces >= 3);
        let stale = g.clone();
        let mut owed = OwedNormals::default();
        owed.owe_all(&g, 0);

        let stopped = Arc::new(AtomicBool::new(true));
        let work = owed.take_out(&mut g, stopped);
        assert!(
            owed.is_empty() && g.sets[0].positions.is_empty(),
            "taken out"
        );
        let runs = owed.settle(work.run(), &mut g);
        assert!(runs.is_empty());
        assert_eq!(owed.sets, vec![(0, vec![true; pieces])]);
        assert_eq!(g.sets[0].positions, stale.sets[0].positions, "put back");
        assert_eq!(g.sets[0].normals, stale.sets[0].normals);
        assert_eq!(g.world_normals, stale.world_normals);

        // a worker that did the first piece only, as one stopped after it would have
        let work = owed.take_out(&mut g, Arc::default());
        let sets = work
            .sets
            .into_iter()
            .map(|(s, mut vertices, was)| {
                let mut left = was.clone();
                left[0] = false;
                let mut first = was.clone();
                first[1..].fill(false);
                vertices.recompute_owed_normals(&mut first, &AtomicBool::new(false));
                (s, vertices, left, was)
            })
            .collect();
        let runs = owed.settle(Renormalled { sets }, &mut g);
        assert_eq!(runs, vec![0..NORMALS_PIECE as u32]);
        let mut rest = vec![true; pieces];
        rest[0] = false;
        assert_eq!(owed.sets, vec![(0, rest)]);
        for v in 0..g.world_normals.len() {
            let want = if v < NORMALS_PIECE {
                exact.world_normals[v]
            } else {
                stale.world_normals[v]
            };
            assert_eq!(bits(g.world_normals[v]), bits(want), "world vertex {v}");
        }

        let runs = owed.pay_here(&mut g);
        assert!(owed.is_empty());
        assert_eq!(runs.first().map(|r| r.start), Some(NORMALS_PIECE as u32));
        assert_eq!(
            runs.last().map(|r| r.end),
            Some(g.world_normals.len() as u32)
        );
        assert_eq!(g.sets[0].normals, exact.sets[0].normals);
        assert_eq!(g.world_normals, exact.world_normals);
        assert_eq!(*g.world_positions, *exact.world_positions);
    }

    /// A set whose vertex count changed since its normals were owed is owed all its pieces.
    #[test]
    fn a_set_of_another_size_is_owed_every_piece() {
        let (mut g, exact) = moved_grid(300);
        let mut owed = OwedNormals {
            sets: vec![(0, vec![false])],
        };
        owed.pay_here(&mut g);
        assert!(owed.is_empty());
        assert_eq!(g.world_normals, exact.world_normals);
    }
}
