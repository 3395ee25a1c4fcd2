//! The 2D canvas: a planar grid deformed by the paper's 2D kernels (appendix A), GUI-free.
//!
//! **Canvas units.** The 2D Kelvinlet and 2D cusp contain ln r_ε in world units, so the
//! result of a drag depends on the unit lengths are measured in. The canvas is therefore
//! always the square [−1, 1]² ([`CANVAS_SIZE`] = 2 units wide) whatever the size of the
//! window that shows it: the window maps its pixels onto that square ([`CanvasView`]), ε is
//! given in canvas units, and the same drag in canvas units gives the same grid at any window
//! size. The y axis points down, as the rows of an image do.
//!
//! A stroke is the paper's closed-form grab evaluated from the stroke-start grid at every
//! update (live, no accumulation); [`Canvas2d::end_stroke`] makes it one undo step, and undo
//! restores the grid bit for bit.

pub mod brush;
pub mod export;

pub use brush::Brush2d;

use glam::DVec2;

/// The canvas' side in canvas units: it spans [−1, 1]².
pub const CANVAS_SIZE: f64 = 2.0;

/// A regular grid of `num_x` × `num_y` vertices over the canvas, row by row from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    num_x: usize,
    num_y: usize,
    /// Current vertex positions, canvas units.
    pub positions: Vec<DVec2>,
}

impl Grid {
    /// An undeformed grid with `num_x`, `num_y` ≥ 2 vertices a side.
    pub fn new(num_x: usize, num_y: usize) -> Self {
        let (num_x, num_y) = (num_x.max(2), num_y.max(2));
        let positions = (0..num_y)
            .flat_map(|j| (0..num_x).map(move |i| (i, j)))
            .map(|(i, j)| {
                let (u, v) = Self::uv_of(i, j, num_x, num_y);
                DVec2::new(u, v) * CANVAS_SIZE - DVec2::splat(CANVAS_SIZE / 2.0)
            })
            .collect();
        Self {
            num_x,
            num_y,
            positions,
        }
    }

    fn uv_of(i: usize, j: usize, num_x: usize, num_y: usize) -> (f64, f64) {
        (i as f64 / (num_x - 1) as f64, j as f64 / (num_y - 1) as f64)
    }

    /// Vertices per row.
    pub fn num_x(&self) -> usize {
        self.num_x
    }

    /// Rows.
    pub fn num_y(&self) -> usize {
        self.num_y
    }

    /// The vertex in column `i`, row `j`.
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.num_x + i
    }

    /// Texture coordinates of every vertex, (0, 0) at the top left, (1, 1) at the bottom right.
    pub fn uvs(&self) -> Vec<DVec2> {
        (0..self.num_y)
            .flat_map(|j| (0..self.num_x).map(move |i| (i, j)))
            .map(|(i, j)| {
                let (u, v) = Self::uv_of(i, j, self.num_x, self.num_y);
                DVec2::new(u, v)
            })
            .collect()
    }

    /// Two triangles a cell, each of positive signed area in canvas coordinates (y down).
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        let mut out = Vec::with_capacity(2 * (self.num_x - 1) * (self.num_y - 1));
        for j in 0..self.num_y - 1 {
            for i in 0..self.num_x - 1 {
                let a = self.index(i, j) as u32;
                let b = self.index(i + 1, j) as u32;
                let c = self.index(i + 1, j + 1) as u32;
                let d = self.index(i, j + 1) as u32;
                out.push([a, b, c]);
                out.push([a, c, d]);
            }
        }
        out
    }

    /// The signed area of cell (i, j) (shoelace over its four corners), canvas units².
    pub fn cell_area(&self, i: usize, j: usize) -> f64 {
        let corners = [
            self.positions[self.index(i, j)],
            self.positions[self.index(i + 1, j)],
            self.positions[self.index(i + 1, j + 1)],
            self.positions[self.index(i, j + 1)],
        ];
        0.5 * (0..4)
            .map(|k| corners[k].perp_dot(corners[(k + 1) % 4]))
            .sum::<f64>()
    }
}

/// How a window shows the canvas: the largest centred square in a rectangle of pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CanvasView {
    /// The square's top-left corner, pixels.
    pub origin_px: [f32; 2],
    /// The square's side, pixels.
    pub side_px: f32,
}

impl CanvasView {
    /// The square that fits a rectangle at `min_px` of size `size_px`.
    pub fn fit(min_px: [f32; 2], size_px: [f32; 2]) -> Self {
        let side_px = size_px[0].min(size_px[1]).max(1.0);
        Self {
            origin_px: [
                min_px[0] + 0.5 * (size_px[0] - side_px),
                min_px[1] + 0.5 * (size_px[1] - side_px),
            ],
            side_px,
        }
    }

    /// Canvas units per pixel.
    pub fn units_per_px(&self) -> f64 {
        CANVAS_SIZE / f64::from(self.side_px)
    }

    /// A point in pixels, in canvas units.
    pub fn canvas_from_screen(&self, p_px: [f32; 2]) -> DVec2 {
        let rel = DVec2::new(
            f64::from(p_px[0] - self.origin_px[0]),
            f64::from(p_px[1] - self.origin_px[1]),
        );
        rel * self.units_per_px() - DVec2::splat(CANVAS_SIZE / 2.0)
    }

    /// A point in canvas units, in pixels.
    pub fn screen_from_canvas(&self, p: DVec2) -> [f32; 2] {
        let rel = (p + DVec2::splat(CANVAS_SIZE / 2.0)) / self.units_per_px();
        [
            self.origin_px[0] + rel.x as f32,
            self.origin_px[1] + rel.y as f32,
        ]
    }
}

/// A stroke in progress: the grid it started from, where it grabbed, and its brush.
#[derive(Debug, Clone)]
struct Stroke {
    start: Vec<DVec2>,
    center: DVec2,
    brush: Brush2d,
}

/// One undo step: the whole grid before and after a stroke (a grid is small).
#[derive(Debug, Clone)]
struct Step {
    before: Vec<DVec2>,
    after: Vec<DVec2>,
}

/// The canvas document: the grid, the stroke being dragged, and the undo history.
#[derive(Debug, Clone)]
pub struct Canvas2d {
    /// The deformed grid.
    pub grid: Grid,
    stroke: Option<Stroke>,
    undo: Vec<Step>,
    redo: Vec<Step>,
}

impl Default for Canvas2d {
    fn default() -> Self {
        Self::new(Self::DEFAULT_VERTICES, Self::DEFAULT_VERTICES)
    }
}

impl Canvas2d {
    /// Vertices a side of the default grid: cells of 1/20 of the canvas, fine enough that a
    /// grid line bends visibly under a brush of ε = 0.1 units.
    pub const DEFAULT_VERTICES: usize = 41;

    /// An undeformed canvas of `num_x` × `num_y` vertices.
    pub fn new(num_x: usize, num_y: usize) -> Self {
        Self {
            grid: Grid::new(num_x, num_y),
            stroke: None,
            undo: Vec::new(),
            redo: Vec::new(),
        }
    }

    /// Starts a grab at `center` (canvas units); a stroke already in progress ends first.
    pub fn begin_stroke(&mut self, center: DVec2, brush: Brush2d) {
        self.end_stroke();
        self.stroke = Some(Stroke {
            start: self.grid.positions.clone(),
            center,
            brush,
        });
    }

    /// Whether a stroke is in progress.
    pub fn is_stroking(&self) -> bool {
        self.stroke.is_some()
    }

    /// The grabbed point of the stroke in progress.
    pub fn stroke_center(&self) -> Option<DVec2> {
        self.stroke.as_ref().map(|s| s.center)
    }

    /// Moves the grabbed point by `drag` from where the stroke started: every vertex is the
    /// stroke-start vertex plus the brush's displacement, so updates never accumulate.
    pub fn drag_by(&mut self, drag: DVec2) {
        let Some(stroke) = &self.stroke else {
            return;
        };
        for (p, &p0) in self.grid.positions.iter_mut().zip(&stroke.start) {
            *p = p0 + stroke.brush.displacement(p0 - stroke.center, drag);
        }
    }

    /// Ends the stroke in progress as one undo step (none if it moved nothing).
    pub fn end_stroke(&mut self) {
        let Some(stroke) = self.stroke.take() else {
            return;
        };
        if stroke.start != self.grid.positions {
            self.undo.push(Step {
                before: stroke.start,
                after: self.grid.positions.clone(),
            });
            self.redo.clear();
        }
    }

    /// Drops the stroke in progress and puts its start back.
    pub fn cancel_stroke(&mut self) {
        if let Some(stroke) = self.stroke.take() {
            self.grid.positions = stroke.start;
        }
    }

    /// Undoes the last stroke; false if there is none.
    pub fn undo(&mut self) -> bool {
        self.end_stroke();
        let Some(step) = self.undo.pop() else {
            return false;
        };
        self.grid.positions.clone_from(&step.before);
        self.redo.push(step);
        true
    }

    /// Redoes the last undone stroke; false if there is none.
    pub fn redo(&mut self) -> bool {
        self.end_stroke();
        let Some(step) = self.redo.pop() else {
            return false;
        };
        self.grid.positions.clone_from(&step.after);
        self.undo.push(step);
        true
    }

    /// Undo steps available.
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }

    /// Redo steps available.
    pub fn redo_len(&self) -> usize {
        self.redo.len()
    }

    /// Puts the grid back to rest as one undo step.
    pub fn reset(&mut self) {
        self.end_stroke();
        let rest = Grid::new(self.grid.num_x, self.grid.num_y);
        if rest.positions != self.grid.positions {
            self.undo.push(Step {
                before: std::mem::replace(&mut self.grid.positions, rest.positions.clone()),
                after: rest.positions,
            });
            self.redo.clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kelvinlets::Material;

    fn brush(eps: f64, nu: f64) -> Brush2d {
        Brush2d::new(eps, Material::new(1.0, nu).unwrap(), 0.0, 1.0).unwrap()
    }

    #[test]
    fn the_grid_spans_the_canvas_square() {
        let g = Grid::new(5, 3);
        assert_eq!(g.positions.len(), 15);
        assert_eq!(g.positions[0], DVec2::new(-1.0, -1.0));
        assert_eq!(g.positions[14], DVec2::new(1.0, 1.0));
        assert_eq!(g.triangles().len(), 2 * 4 * 2);
        let total: f64 = (0..2)
            .flat_map(|j| (0..4).map(move |i| (i, j)))
            .map(|(i, j)| g.cell_area(i, j))
            .sum();
        assert!((total - 4.0).abs() < 1e-12);
    }

    #[test]
    fn the_vertex_under_the_brush_follows_the_drag_exactly() {
        let mut c = Canvas2d::new(21, 21);
        let center = c.grid.positions[c.grid.index(10, 10)];
        assert_eq!(center, DVec2::ZERO);
        c.begin_stroke(
            center,
            Brush2d::new(0.2, Material::new(1.0, 0.3).unwrap(), 0.6, 1.4).unwrap(),
        );
        let d = DVec2::new(0.15, -0.05);
        c.drag_by(d);
        let moved = c.grid.positions[c.grid.index(10, 10)];
        assert!((moved - d).length() < 1e-14, "{moved}");
        // a far corner moves much less than the centre
        assert!((c.grid.positions[0] - DVec2::new(-1.0, -1.0)).length() < 0.05 * d.length());
    }

    #[test]
    fn live_updates_start_from_the_stroke_start_grid() {
        let mut a = Canvas2d::new(11, 11);
        let mut b = a.clone();
        a.begin_stroke(DVec2::ZERO, brush(0.3, 0.4));
        for k in 1..=10 {
            a.drag_by(DVec2::new(0.02 * k as f64, 0.0));
        }
        b.begin_stroke(DVec2::ZERO, brush(0.3, 0.4));
        b.drag_by(DVec2::new(0.2, 0.0));
        assert_eq!(a.grid.positions, b.grid.positions);
    }

    #[test]
    fn undo_and_redo_restore_whole_strokes_bit_for_bit() {
        let mut c = Canvas2d::new(9, 9);
        let rest = c.grid.positions.clone();
        c.begin_stroke(DVec2::new(0.1, 0.2), brush(0.25, 0.2));
        c.drag_by(DVec2::new(0.05, 0.0));
        c.drag_by(DVec2::new(0.1, 0.1));
        c.end_stroke();
        let first = c.grid.positions.clone();
        c.begin_stroke(DVec2::new(-0.3, 0.0), brush(0.4, 0.5));
        c.drag_by(DVec2::new(0.0, -0.2));
        c.end_stroke();
        let second = c.grid.positions.clone();
        assert_eq!(c.undo_len(), 2);
        assert!(c.undo());
        assert_eq!(c.grid.positions, first);
        assert!(c.undo());
        assert_eq!(c.grid.positions, rest);
        assert!(!c.undo());
        assert!(c.redo());
        assert!(c.redo());
        assert_eq!(c.grid.positions, second);
        assert!(!c.redo());
        // a stroke that moves nothing is no step; a new stroke clears redo
        c.begin_stroke(DVec2::ZERO, brush(0.2, 0.3));
        c.end_stroke();
        assert_eq!(c.undo_len(), 2);
        c.undo();
        c.begin_stroke(DVec2::ZERO, brush(0.2, 0.3));
        c.drag_by(DVec2::X * 0.01);
        c.end_stroke();
        assert_eq!(c.redo_len(), 0);
        c.cancel_stroke();
        c.reset();
        assert_eq!(c.grid.positions, rest);
        assert!(c.undo());
        assert_ne!(c.grid.positions, rest);
    }

    /// Relative area change of the cell ahead of the brush (along the drag, about ε away).
    fn area_change_ahead(nu: f64) -> f64 {
        let mut c = Canvas2d::new(41, 41);
        let (i, j) = (22, 20); // the cell from x = 0.1 to 0.15, y = 0 to 0.05
        let before = c.grid.cell_area(i, j);
        c.begin_stroke(DVec2::ZERO, brush(0.15, nu));
        c.drag_by(DVec2::new(0.01, 0.0));
        (c.grid.cell_area(i, j) - before) / before
    }

    #[test]
    fn nu_one_half_keeps_cell_areas_and_nu_zero_compresses_ahead_of_the_brush() {
        let incompressible = area_change_ahead(0.5);
        let compressible = area_change_ahead(0.0);
        // a 1/15 ε drag: ν = 0 squeezes the cell ahead by a few percent, ν = ½ only to
        // second order in the drag
        assert!(compressible < -0.01, "{compressible}");
        assert!(
            incompressible.abs() < 0.05 * compressible.abs(),
            "{incompressible} vs {compressible}"
        );
    }

    #[test]
    fn the_result_does_not_depend_on_the_window_size() {
        let run = |view: CanvasView| {
            let mut c = Canvas2d::new(21, 21);
            // the same gesture in canvas terms: from 30% to 45% across, 50% down
            let at = |fx: f32, fy: f32| {
                [
                    view.origin_px[0] + fx * view.side_px,
                    view.origin_px[1] + fy * view.side_px,
                ]
            };
            let start = view.canvas_from_screen(at(0.3, 0.5));
            c.begin_stroke(start, brush(0.2, 0.3));
            c.drag_by(view.canvas_from_screen(at(0.45, 0.5)) - start);
            c.end_stroke();
            c.grid.positions
        };
        let small = run(CanvasView::fit([0.0, 0.0], [400.0, 300.0]));
        let large = run(CanvasView::fit([120.0, 40.0], [1600.0, 1200.0]));
        for (a, b) in small.iter().zip(&large) {
            assert!((*a - *b).length() < 1e-6, "{a} {b}");
        }
        let view = CanvasView::fit([10.0, 20.0], [300.0, 200.0]);
        assert_eq!(view.side_px, 200.0);
        let p = DVec2::new(0.25, -0.5);
        let back = view.canvas_from_screen(view.screen_from_canvas(p));
        assert!((back - p).length() < 1e-5);
    }
}
