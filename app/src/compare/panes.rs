//! Compare mode's panes, GUI-free: copies of one session sculpted side by side, each with its
//! own brush (any type `B`), one of them active; undo and redo that act on all of them
//! together; and where the panes go in the view.
//!
//! Every pane starts as a copy of the document's session, its undo history included, so the
//! steps from before compare mode are the same in every pane. Each stroke in compare mode is
//! repeated in every pane; [`Panes::record`] notes which panes it left an undo step in (a
//! stroke that moved nothing in a pane leaves none there), and [`Panes::undo`] undoes exactly
//! those panes, so the panes stay in step. Leaving compare mode keeps the active pane's
//! session ([`Panes::into_active`]): its history is then the document's, the steps from before
//! compare mode and that pane's strokes after them, and its unexported-edits state is the
//! pane's own.

use crate::document::session::Session;

/// The fewest panes compare mode shows.
pub const MIN_PANES: usize = 2;
/// The most panes compare mode shows.
pub const MAX_PANES: usize = 4;

/// One pane: its copy of the session and its brush.
#[derive(Debug, Clone)]
pub struct Pane<B> {
    /// The mesh this pane sculpts, with its own undo history.
    pub session: Session,
    /// The brush this pane's strokes use.
    pub brush: B,
    /// The history state [`Panes::record`] last saw.
    seen: u64,
}

impl<B> Pane<B> {
    fn new(session: Session, brush: B) -> Self {
        let seen = session.history.state_id();
        Self {
            session,
            brush,
            seen,
        }
    }
}

/// The panes, the active one, and compare mode's undo and redo steps.
#[derive(Debug, Clone)]
pub struct Panes<B> {
    panes: Vec<Pane<B>>,
    active: usize,
    /// Per compare-mode undo step, newest last: the panes it left a step in.
    undo: Vec<Vec<usize>>,
    /// Steps undone, newest last.
    redo: Vec<Vec<usize>>,
}

impl<B: Clone> Panes<B> {
    /// A pane with brush `first` on `session`, then one per brush of `others` (up to
    /// [`MAX_PANES`] in all) on a copy of it; the first is active.
    pub fn new(session: Session, first: B, others: Vec<B>) -> Self {
        let mut panes: Vec<Pane<B>> = others
            .into_iter()
            .take(MAX_PANES - 1)
            .map(|brush| Pane::new(session.clone(), brush))
            .collect();
        panes.insert(0, Pane::new(session, first));
        Self {
            panes,
            active: 0,
            undo: Vec::new(),
            redo: Vec::new(),
        }
    }

    /// How many panes there are.
    pub fn len(&self) -> usize {
        self.panes.len()
    }

    /// Never: there is always a pane.
    pub fn is_empty(&self) -> bool {
        self.panes.is_empty()
    }

    /// The panes, in order.
    pub fn panes(&self) -> &[Pane<B>] {
        &self.panes
    }

    /// The panes, to sculpt them (then call [`Self::record`]).
    pub fn panes_mut(&mut self) -> &mut [Pane<B>] {
        &mut self.panes
    }

    /// The active pane's index: the brush panel edits its brush, and leaving compare mode
    /// keeps its mesh.
    pub fn active(&self) -> usize {
        self.active
    }

    /// Makes pane `i` active (nothing happens past the last pane).
    pub fn set_active(&mut self, i: usize) {
        if i < self.panes.len() {
            self.active = i;
        }
    }

    /// The active pane.
    pub fn active_pane(&self) -> &Pane<B> {
        &self.panes[self.active.min(self.panes.len() - 1)]
    }

    /// The active pane, to change its brush.
    pub fn active_pane_mut(&mut self) -> &mut Pane<B> {
        let i = self.active.min(self.panes.len() - 1);
        &mut self.panes[i]
    }

    /// Adds a pane with `brush` on a copy of the active pane's session (its mesh and its undo
    /// history, so undo keeps every pane in step); false at [`MAX_PANES`].
    pub fn add(&mut self, brush: B) -> bool {
        if self.panes.len() >= MAX_PANES {
            return false;
        }
        let new = self.panes.len();
        let source = self.active_pane().session.clone();
        self.panes.push(Pane::new(source, brush));
        // the copy carries the active pane's steps: undoing one undoes it in the copy too
        for step in self.undo.iter_mut().chain(self.redo.iter_mut()) {
            if step.contains(&self.active) {
                step.push(new);
            }
        }
        true
    }

    /// Removes pane `i` (its mesh and brush are dropped); false at [`MIN_PANES`] or past the
    /// last pane. The active pane stays active (the one before it, if it was `i`).
    pub fn remove(&mut self, i: usize) -> bool {
        if self.panes.len() <= MIN_PANES || i >= self.panes.len() {
            return false;
        }
        self.panes.remove(i);
        for step in self.undo.iter_mut().chain(self.redo.iter_mut()) {
            step.retain(|&p| p != i);
            for p in step.iter_mut() {
                if *p > i {
                    *p -= 1;
                }
            }
        }
        self.undo.retain(|s| !s.is_empty());
        self.redo.retain(|s| !s.is_empty());
        if self.active > i || self.active >= self.panes.len() {
            self.active = self.active.saturating_sub(1);
        }
        true
    }

    /// Notes the panes whose history gained a step since the last call (a stroke ended, a
    /// mask painted) as one compare-mode undo step; true if there was one. Call after each
    /// frame's edits.
    pub fn record(&mut self) -> bool {
        let changed: Vec<usize> = self
            .panes
            .iter_mut()
            .enumerate()
            .filter_map(|(i, p)| {
                let now = p.session.history.state_id();
                (now != p.seen).then(|| {
                    p.seen = now;
                    i
                })
            })
            .collect();
        if changed.is_empty() {
            return false;
        }
        self.undo.push(changed);
        self.redo.clear();
        true
    }

    /// Whether [`Self::undo`] would change something.
    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty() || self.panes.iter().any(|p| p.session.history.undo_len() > 0)
    }

    /// Whether [`Self::redo`] would change something.
    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty() || self.panes.iter().any(|p| p.session.history.redo_len() > 0)
    }

    /// Undoes the last step in every pane it was made in (before compare mode's first step:
    /// the step every pane shares); returns the panes that changed.
    pub fn undo(&mut self) -> Vec<usize> {
        self.record();
        let step = self.undo.pop();
        let targets = step.unwrap_or_else(|| (0..self.panes.len()).collect());
        let done = self.step(&targets, Session::undo);
        if !done.is_empty() {
            self.redo.push(done.clone());
        }
        done
    }

    /// Redoes the last undone step in the panes it was undone in; returns the panes that
    /// changed.
    pub fn redo(&mut self) -> Vec<usize> {
        self.record();
        let step = self.redo.pop();
        let targets = step.unwrap_or_else(|| (0..self.panes.len()).collect());
        let done = self.step(&targets, Session::redo);
        if !done.is_empty() {
            self.undo.push(done.clone());
        }
        done
    }

    fn step(&mut self, targets: &[usize], step: fn(&mut Session) -> bool) -> Vec<usize> {
        let mut done = Vec::new();
        for &i in targets {
            if let Some(p) = self.panes.get_mut(i)
                && step(&mut p.session)
            {
                p.seen = p.session.history.state_id();
                done.push(i);
            }
        }
        done
    }

    /// Leaves compare mode: the active pane's session and brush (the other panes are
    /// dropped).
    pub fn into_active(mut self) -> (Session, B) {
        let i = self.active.min(self.panes.len() - 1);
        let pane = self.panes.swap_remove(i);
        (pane.session, pane.brush)
    }
}

/// The columns and rows of `n` panes: up to three side by side, four as 2 × 2.
pub fn grid(n: usize) -> (usize, usize) {
    match n {
        0 | 1 => (1, 1),
        2 | 3 => (n, 1),
        _ => (2, n.div_ceil(2)),
    }
}

/// Where `n` panes go in `area` (`[x, y, width, height]`), `gap` apart, in reading order:
/// cells of equal size that fill the area.
pub fn pane_rects(n: usize, [x, y, w, h]: [f32; 4], gap: f32) -> Vec<[f32; 4]> {
    let (cols, rows) = grid(n);
    let cell_w = ((w - gap * (cols as f32 - 1.0)) / cols as f32).max(1.0);
    let cell_h = ((h - gap * (rows as f32 - 1.0)) / rows as f32).max(1.0);
    (0..n)
        .map(|i| {
            let (r, c) = ((i / cols) as f32, (i % cols) as f32);
            [
                x + c * (cell_w + gap),
                y + r * (cell_h + gap),
                cell_w,
                cell_h,
            ]
        })
        .collect()
}

/// One colour scale for every pane: the largest of their displacements (finite, positive),
/// or `None` when nothing moved.
pub fn shared_scale(displacements: impl IntoIterator<Item = f32>) -> Option<f32> {
    displacements
        .into_iter()
        .filter(|d| d.is_finite() && *d > 0.0)
        .reduce(f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::field::Tool;
    use crate::document::session::octahedron;
    use glam::Vec3;
    use kelvinlets::{BrushShape, Falloff, Material};

    /// A grab of the top vertex by `d` with a brush of scale `eps` (a huge one reaches every
    /// vertex; a tiny one, far away, none).
    fn grab(session: &mut Session, at: Vec3, d: Vec3, eps: f64) {
        let shape = BrushShape::new(eps, Material::default(), Falloff::default()).unwrap();
        session
            .begin_tool_stroke(at, Some(0), Tool::grab(shape), &[])
            .unwrap();
        session.drag(d).unwrap();
        session.end_stroke();
    }

    fn positions(s: &Session) -> Vec<[u32; 3]> {
        s.document
            .geometry
            .world_positions
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect()
    }

    #[test]
    fn every_pane_starts_as_the_session_with_its_history() {
        let mut s = octahedron();
        grab(&mut s, Vec3::Y, Vec3::new(0.0, 0.3, 0.0), 1.0);
        let before = positions(&s);
        let panes = Panes::new(s, 'a', vec!['b', 'c']);
        assert_eq!(panes.len(), 3);
        assert_eq!(panes.active(), 0);
        for p in panes.panes() {
            assert_eq!(positions(&p.session), before);
            assert_eq!(p.session.history.undo_len(), 1);
            assert!(p.session.is_modified());
        }
        assert_eq!(Panes::new(octahedron(), 'a', Vec::new()).len(), 1);
        let many = Panes::new(octahedron(), 0, vec![0; 9]);
        assert_eq!(many.len(), MAX_PANES);
    }

    #[test]
    fn undo_and_redo_act_on_every_pane_that_took_the_step() {
        // each pane's "brush" is the strength of its grab; the last one's is zero
        let mut panes = Panes::new(octahedron(), 1.0, vec![0.5, 0.0]);
        let start = positions(&panes.panes()[0].session);
        // the same stroke in every pane, each with its brush: the zero one moves nothing,
        // and leaves no undo step
        let at = Vec3::new(0.0, 1.5, 0.0);
        for p in panes.panes_mut() {
            grab(&mut p.session, at, Vec3::new(0.2, 0.0, 0.0) * p.brush, 1.0);
        }
        assert!(panes.record());
        assert!(!panes.record(), "nothing new since");
        let after: Vec<_> = panes
            .panes()
            .iter()
            .map(|p| positions(&p.session))
            .collect();
        assert_ne!(after[0], start);
        assert_ne!(after[1], start);
        assert_ne!(after[0], after[1], "each pane with its own brush");
        assert_eq!(after[2], start, "the zero grab moved nothing");
        assert_eq!(panes.panes()[2].session.history.undo_len(), 0);

        assert_eq!(panes.undo(), vec![0, 1]);
        for p in panes.panes() {
            assert_eq!(positions(&p.session), start);
        }
        // nothing left from compare mode, nor from before it
        assert!(!panes.can_undo());
        assert!(panes.undo().is_empty());
        assert!(panes.can_redo());
        assert_eq!(panes.redo(), vec![0, 1]);
        let redone: Vec<_> = panes
            .panes()
            .iter()
            .map(|p| positions(&p.session))
            .collect();
        assert_eq!(redone, after, "redo restores every bit");
        assert!(!panes.can_redo());
    }

    #[test]
    fn steps_from_before_compare_mode_undo_in_every_pane() {
        let mut s = octahedron();
        let start = positions(&s);
        grab(&mut s, Vec3::Y, Vec3::new(0.0, 0.3, 0.0), 1.0);
        let mut panes = Panes::new(s, (), vec![()]);
        assert!(panes.can_undo());
        assert_eq!(panes.undo(), vec![0, 1]);
        for p in panes.panes() {
            assert_eq!(positions(&p.session), start);
            assert!(!p.session.is_modified(), "back to the file as loaded");
        }
        assert_eq!(panes.redo(), vec![0, 1]);
    }

    #[test]
    fn an_added_pane_copies_the_active_one_and_undoes_with_it() {
        let mut panes = Panes::new(octahedron(), 1.0, vec![2.0]);
        let start = positions(&panes.panes()[0].session);
        let at = Vec3::new(0.0, 1.5, 0.0);
        for p in panes.panes_mut() {
            grab(&mut p.session, at, Vec3::new(0.0, 0.0, 0.3), p.brush);
        }
        panes.record();
        panes.set_active(1);
        assert!(panes.add(3.0));
        assert_eq!(
            positions(&panes.panes()[2].session),
            positions(&panes.panes()[1].session),
            "the new pane starts as the active one is"
        );
        assert!(panes.add(4.0));
        assert!(!panes.add(5.0), "four at most");
        assert_eq!(panes.undo(), vec![0, 1, 2, 3]);
        for p in panes.panes() {
            assert_eq!(positions(&p.session), start);
        }
        // removing a pane renumbers the steps of the ones after it
        assert!(panes.remove(0));
        assert_eq!(panes.active(), 0, "the active pane (was 1) moved down");
        assert_eq!(panes.panes()[0].brush, 2.0);
        assert_eq!(panes.redo(), vec![0, 1, 2]);
        assert!(panes.remove(2));
        assert!(!panes.remove(0), "two at least");
        assert!(!panes.remove(7));
    }

    #[test]
    fn leaving_keeps_the_active_panes_session_and_brush() {
        let mut panes = Panes::new(octahedron(), 'a', vec!['b', 'c']);
        let at = Vec3::new(0.0, 1.5, 0.0);
        let eps = [0.5, 1.0, 2.0];
        for (p, e) in panes.panes_mut().iter_mut().zip(eps) {
            grab(&mut p.session, at, Vec3::new(0.0, 0.4, 0.0), e);
        }
        panes.record();
        let kept = positions(&panes.panes()[1].session);
        panes.set_active(1);
        panes.set_active(9); // past the last: no change
        let (mut session, brush) = panes.into_active();
        assert_eq!(brush, 'b');
        assert_eq!(positions(&session), kept);
        assert!(session.is_modified());
        // its history is the document's now: one undo back to the file
        assert!(session.undo());
        assert_eq!(positions(&session), positions(&octahedron()));
        assert!(!session.is_modified());
    }

    #[test]
    fn panes_fill_the_area_in_a_row_or_two_by_two() {
        assert_eq!(grid(2), (2, 1));
        assert_eq!(grid(3), (3, 1));
        assert_eq!(grid(4), (2, 2));
        let r = pane_rects(3, [10.0, 20.0, 304.0, 100.0], 2.0);
        assert_eq!(
            r,
            vec![
                [10.0, 20.0, 100.0, 100.0],
                [112.0, 20.0, 100.0, 100.0],
                [214.0, 20.0, 100.0, 100.0],
            ]
        );
        let q = pane_rects(4, [0.0, 0.0, 202.0, 102.0], 2.0);
        assert_eq!(q[3], [102.0, 52.0, 100.0, 50.0]);
        assert_eq!(shared_scale([0.1, 0.4, f32::NAN, 0.2]), Some(0.4));
        assert_eq!(shared_scale([0.0, 0.0]), None);
    }
}
