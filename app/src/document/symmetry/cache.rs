//! Pairings found once per vertex set and flips, kept for every stroke; searched on a worker
//! where a window must not wait for them (the search takes about 2 s at 1M vertices and 20 s
//! at 10M), or on the caller's thread where nothing is drawn meanwhile.

use super::{Flip, Pairing};
use crate::document::geometry::bits;
use crate::document::job::Job;
use crate::document::shared::SharedArray;
use glam::Vec3;
use std::collections::HashMap;
use std::sync::{Arc, Weak};

/// A vertex set and the flips it is paired under (axes and the bits of twice the centre).
type PairingKey = (usize, Vec<([bool; 3], [u32; 3])>);

fn key_of(set: usize, flips: &[Flip]) -> PairingKey {
    (
        set,
        flips
            .iter()
            .map(|f| (f.axes, bits(f.twice_center)))
            .collect(),
    )
}

/// One vertex set to pair: which, its loaded positions (shared, not copied) and the flips.
#[derive(Clone)]
pub struct Wanted {
    /// The set's index.
    pub set: usize,
    /// Its loaded positions.
    pub original: SharedArray<Vec3>,
    /// The flips to pair it under.
    pub flips: Vec<Flip>,
}

impl std::fmt::Debug for Wanted {
    // the positions would print every vertex
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Wanted")
            .field("set", &self.set)
            .field("vertices", &self.original.len())
            .field("flips", &self.flips)
            .finish()
    }
}

/// What a worker found: each wanted set's pairing, by key.
type Found = Vec<(PairingKey, Arc<Pairing>)>;

/// A search on a worker, for `keys`.
#[derive(Debug, Clone)]
struct Finding {
    keys: Vec<PairingKey>,
    job: Job<Found>,
    /// Held by every cache that may land the search (clones share it): once none does, the
    /// worker stops (see [`Pairing::build_unless`]). Only ever dropped.
    _held: Arc<()>,
}

/// Pairings already found, by vertex set and flips: partners are found on the loaded
/// positions (a vertex's mirror partner is the one it had in the file), so one search serves
/// every stroke.
///
/// At most one search runs on a worker at a time; a request for other sets or flips meanwhile
/// waits (the latest only) until it lands. A search running when the cache is cleared (the
/// topology changed) is let go: its handle is dropped with the cache's entries, so its result,
/// found on the old vertices, can land nowhere.
#[derive(Debug, Default, Clone)]
pub struct PairingCache {
    found: HashMap<PairingKey, Arc<Pairing>>,
    /// The search on a worker.
    finding: Option<Finding>,
    /// What to search for once it lands (the latest request it did not cover).
    next: Vec<Wanted>,
    /// How many times the cache was cleared: what a window watches to ask again.
    epoch: u64,
}

impl PairingCache {
    /// The pairing of set `set` (loaded positions `original`) under `flips`, found on this
    /// thread if need be (or taken from the worker searching for it, waiting for it).
    pub fn get(&mut self, set: usize, original: &[Vec3], flips: &[Flip]) -> Arc<Pairing> {
        let key = key_of(set, flips);
        if !self.found.contains_key(&key)
            && self.finding.as_ref().is_some_and(|f| f.keys.contains(&key))
        {
            self.land(true);
        }
        self.found
            .entry(key)
            .or_insert_with(|| Arc::new(Pairing::build(original, flips)))
            .clone()
    }

    /// The pairings of `wanted`, in order, where every one has been found; `None` while some
    /// are being searched for, on a worker this starts where none is searching for them yet.
    /// Never waits for a search (it lands one that has finished).
    pub fn request(&mut self, wanted: Vec<Wanted>) -> Option<Vec<Arc<Pairing>>> {
        self.poll();
        let keys: Vec<PairingKey> = wanted.iter().map(|w| key_of(w.set, &w.flips)).collect();
        if let Some(all) = keys
            .iter()
            .map(|k| self.found.get(k).cloned())
            .collect::<Option<Vec<_>>>()
        {
            return Some(all);
        }
        let missing: Vec<Wanted> = wanted
            .into_iter()
            .zip(&keys)
            .filter(|(_, k)| !self.found.contains_key(*k))
            .map(|(w, _)| w)
            .collect();
        match &self.finding {
            Some(f)
                if keys
                    .iter()
                    .all(|k| self.found.contains_key(k) || f.keys.contains(k)) => {}
            Some(_) => self.next = missing,
            None => self.start(missing),
        }
        None
    }

    /// Lands the search if its worker has finished, and starts the request waiting behind it;
    /// true when a search landed.
    pub fn poll(&mut self) -> bool {
        self.land(false)
    }

    /// Whether a search is running on a worker (or waiting to start behind one).
    pub fn is_finding(&self) -> bool {
        self.finding.is_some() || !self.next.is_empty()
    }

    /// Waits for the searches running or waiting, and lands them.
    pub fn wait(&mut self) {
        while self.is_finding() {
            self.land(true);
        }
    }

    /// Takes the search's result in (waiting for it where `wait`), then starts the next
    /// request's missing pairings; true when a search landed.
    fn land(&mut self, wait: bool) -> bool {
        let ready = self
            .finding
            .as_ref()
            .is_some_and(|f| wait || f.job.is_finished());
        if ready && let Some(finding) = self.finding.take() {
            self.found.extend(finding.job.wait());
        }
        if self.finding.is_none() && !self.next.is_empty() {
            let next: Vec<Wanted> = std::mem::take(&mut self.next)
                .into_iter()
                .filter(|w| !self.found.contains_key(&key_of(w.set, &w.flips)))
                .collect();
            self.start(next);
        }
        ready
    }

    /// Starts searching for `wanted` on a worker (here, where no thread can be started).
    fn start(&mut self, wanted: Vec<Wanted>) {
        if wanted.is_empty() {
            return;
        }
        let keys = wanted.iter().map(|w| key_of(w.set, &w.flips)).collect();
        // the worker keeps as many threads as the window's pool has, in a pool of its own:
        // the window's parallel work (a drag, a layout) would wait in a shared pool for the
        // search's chunks to run out, seconds at 10M vertices
        let threads = rayon::current_num_threads();
        let token = Arc::new(());
        let watched = Arc::downgrade(&token);
        match Job::spawn("kelvin-pairing", (wanted, threads, watched), search) {
            Ok(job) => {
                self.finding = Some(Finding {
                    keys,
                    job,
                    _held: token,
                })
            }
            Err((wanted, ..)) => {
                let found = wanted.iter().map(build);
                self.found.extend(found.collect::<Vec<_>>());
            }
        }
    }

    /// Forgets every pairing and lets go of the search on a worker (the topology changed),
    /// which stops unless a clone of this cache still waits for it.
    pub fn clear(&mut self) {
        self.found.clear();
        self.finding = None;
        self.next.clear();
        self.epoch += 1;
    }

    /// What the worker watches to know whether it is still waited for.
    #[cfg(test)]
    fn watched(&self) -> Option<Weak<()>> {
        self.finding.as_ref().map(|f| Arc::downgrade(&f._held))
    }

    /// How many times the cache was cleared.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
}

fn build(w: &Wanted) -> (PairingKey, Arc<Pairing>) {
    (
        key_of(w.set, &w.flips),
        Arc::new(Pairing::build(&w.original, &w.flips)),
    )
}

/// The worker: every wanted set's pairing, in a pool of `threads` of its own, until no cache
/// holds `watched` any more (then what it found so far, which nobody lands).
fn search((wanted, threads, watched): (Vec<Wanted>, usize, Weak<()>)) -> Found {
    let let_go = || watched.strong_count() == 0;
    let all = || {
        wanted
            .iter()
            .map_while(|w| {
                let pairing = Pairing::build_unless(&w.original, &w.flips, &let_go)?;
                Some((key_of(w.set, &w.flips), Arc::new(pairing)))
            })
            .collect()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("kelvin-pairing-{i}"))
        .build();
    match pool {
        Ok(pool) => pool.install(all),
        // no threads of its own: the shared pool's
        Err(_) => all(),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{MirrorCenter, Symmetry, flips_for};
    use super::*;

    /// A few points, each with its mirror image across x = 0 and one without.
    fn cloud(n: usize) -> Vec<Vec3> {
        let mut p: Vec<Vec3> = (0..n)
            .flat_map(|i| {
                let a = Vec3::new(1.0 + i as f32 * 0.25, (i % 3) as f32, 0.5 * i as f32);
                [a, Vec3::new(-a.x, a.y, a.z)]
            })
            .collect();
        p.push(Vec3::new(3.5, 7.0, -2.0));
        p
    }

    fn wanted(set: usize, p: &[Vec3], axes: [bool; 3]) -> Wanted {
        let symmetry = Symmetry {
            axes,
            center: MirrorCenter::Origin,
        };
        Wanted {
            set,
            original: SharedArray::from(p.to_vec()),
            flips: flips_for(&symmetry, &[p]),
        }
    }

    fn partners(p: &Pairing, flips: usize, n: usize) -> Vec<Option<u32>> {
        (0..flips)
            .flat_map(|g| (0..n as u32).map(move |v| p.partner(g, v)))
            .collect()
    }

    #[test]
    fn a_request_is_answered_once_its_worker_lands_with_the_pairing_found_here() {
        let p = cloud(40);
        let w = wanted(0, &p, [true, false, false]);
        let mut cache = PairingCache::default();
        assert!(
            cache.request(vec![w.clone()]).is_none(),
            "searched on a worker"
        );
        assert!(cache.is_finding());
        cache.wait();
        assert!(!cache.is_finding());
        let found = cache.request(vec![w.clone()]).expect("landed");
        let here = Pairing::build(&p, &w.flips);
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].unpaired(), here.unpaired());
        assert_eq!(here.unpaired(), 1, "the lone point");
        assert_eq!(partners(&found[0], 1, p.len()), partners(&here, 1, p.len()));
        // and the stroke's synchronous path takes the same one
        assert!(Arc::ptr_eq(&cache.get(0, &p, &w.flips), &found[0]));
    }

    #[test]
    fn a_synchronous_get_takes_the_search_in_progress() {
        let p = cloud(10);
        let w = wanted(0, &p, [true, false, false]);
        let mut cache = PairingCache::default();
        assert!(cache.request(vec![w.clone()]).is_none());
        let got = cache.get(0, &p, &w.flips);
        assert!(!cache.is_finding(), "the search landed");
        assert!(Arc::ptr_eq(&got, &cache.request(vec![w]).unwrap()[0]));
    }

    #[test]
    fn a_request_behind_a_search_starts_once_it_lands() {
        let p = cloud(10);
        let q = cloud(12);
        let (a, b) = (
            wanted(0, &p, [true; 3]),
            wanted(1, &q, [true, false, false]),
        );
        let mut cache = PairingCache::default();
        assert!(cache.request(vec![a.clone()]).is_none());
        assert!(cache.request(vec![a.clone(), b.clone()]).is_none());
        cache.wait();
        let both = cache.request(vec![a, b.clone()]).expect("both found");
        assert_eq!(both[1].unpaired(), Pairing::build(&q, &b.flips).unpaired());
    }

    #[test]
    fn clearing_lets_the_search_go_and_its_result_never_lands() {
        let p = cloud(30);
        let w = wanted(0, &p, [true, false, false]);
        let mut cache = PairingCache::default();
        assert!(cache.request(vec![w.clone()]).is_none());
        let watched = cache.watched().expect("a search runs");
        // a clone (compare mode's panes) waits for it too: only the last one lets it go
        let copy = cache.clone();
        cache.clear();
        assert!(!cache.is_finding());
        assert_eq!(watched.strong_count(), 1, "the copy still waits");
        drop(copy);
        assert_eq!(watched.strong_count(), 0, "the worker stops");
        // the same key on other vertices (what a topology change makes of set 0)
        let other = cloud(31);
        let w2 = wanted(0, &other, [true, false, false]);
        assert!(cache.request(vec![w2.clone()]).is_none());
        cache.wait();
        let found = cache.request(vec![w2]).unwrap();
        assert_eq!(
            partners(&found[0], 1, other.len()),
            partners(&Pairing::build(&other, &w.flips), 1, other.len())
        );
        assert!(found[0].partner(0, other.len() as u32 - 2).is_some());
    }
}
