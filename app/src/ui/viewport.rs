//! The 3D view: camera gestures, the brush (hover ring, grab, F-key resize), and handing the
//! changed mesh data to the renderer.

use super::brush_panel::{BrushSettings, RadiusUnit, four_significant_digits};
use super::camera::OrbitCamera;
use super::layout_worker::{Layout, LayoutInput, LayoutWorker, Relaid, moved_from_rest};
use crate::document::Geometry;
use crate::document::field::{BrushKind, Load};
use crate::document::session::{Began, Pick, Session, StrokeEnd};
use crate::document::shared::SharedArray;
use crate::document::stroke::FOLD_TOLERANCE;
use crate::document::symmetry::Symmetry;
use crate::render::facing;
use crate::render::order::{Draw, TriangleOrder};
use crate::render::touched::TouchedSince;
use crate::render::{
    MaskRun, Matcap, MeshData, MeshUpload, Shading, TouchedDraws, Uniforms, UploadQueue,
    ViewportCallback,
};
use egui::{Color32, PointerButton, Pos2, Rect, Sense, Stroke as LineStroke};
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::sync::Arc;
use std::time::Instant;

/// What the view overlays on the mesh (persisted).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewOptions {
    /// Draw the mesh's edges.
    pub wireframe: bool,
    /// Colour the mesh by how far each point moved from the loaded mesh.
    pub heat_map: bool,
    /// Texture, material colour or a matcap.
    pub shading: Shading,
}

/// The view options' surface menu: texture, material colour or one of the matcaps.
pub fn shading_ui(ui: &mut egui::Ui, shading: &mut Shading) {
    let name = |s: Shading| match s {
        Shading::Texture => "Texture".to_owned(),
        Shading::Material => "Material colour".to_owned(),
        Shading::Matcap(m) => format!("Matcap: {}", m.name()),
    };
    egui::ComboBox::from_label("Surface")
        .width(140.0)
        .selected_text(name(*shading))
        .show_ui(ui, |ui| {
            let choices = [Shading::Texture, Shading::Material]
                .into_iter()
                .chain(Matcap::ALL.map(Shading::Matcap));
            for choice in choices {
                ui.selectable_value(shading, choice, name(choice));
            }
        })
        .response
        .on_hover_text(
            "Texture: the base-colour texture where the material has one. Matcap: a studio \
             material that shows the form, whatever the file's colours",
        );
}

enum Gesture {
    None,
    /// A brush stroke: the picked point, the view plane the pointer moves in, and the knob
    /// of a twist.
    Grab {
        anchor: Vec3,
        plane_normal: Vec3,
        knob: Knob,
    },
    /// Painting the mask (Ctrl+drag), or erasing it (Ctrl+Shift+drag): the last dab's centre.
    Mask {
        erase: bool,
        last: Option<Vec3>,
        instance: usize,
    },
    Orbit,
    Pan,
}

/// A twist's angle, following the pointer around the brush centre on screen like a knob: it
/// starts once the pointer is a few pixels from the centre, and accumulates whole turns.
#[derive(Debug, Clone, Copy, Default)]
struct Knob {
    last: Option<f32>,
    angle: f32,
}

impl Knob {
    /// Pixels from the centre before the angle is measured (at the centre it has none).
    const DEAD_ZONE: f32 = 8.0;

    /// Turns the knob to the pointer at `offset` from the centre (screen pixels, y down);
    /// returns the angle so far (counter-clockwise on screen is positive).
    fn turn(&mut self, offset: egui::Vec2) -> f32 {
        if offset.length() >= Self::DEAD_ZONE {
            let now = (-offset.y).atan2(offset.x);
            if let Some(last) = self.last {
                let mut delta = now - last;
                if delta > std::f32::consts::PI {
                    delta -= std::f32::consts::TAU;
                } else if delta < -std::f32::consts::PI {
                    delta += std::f32::consts::TAU;
                }
                self.angle += delta;
            }
            self.last = Some(now);
        }
        self.angle
    }
}

/// A point pinned on the surface (Shift+click): a drag on any pin moves every pin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pin {
    /// Where it is (world space).
    pub point: Vec3,
    /// The instance it was picked on.
    pub instance: usize,
}

/// Within this many pixels of a pin, a drag moves the pins.
const PIN_PICK_PX: f32 = 10.0;

/// F pressed: the ring's screen radius follows the pointer's distance from `anchor`, a point
/// placed so that the radius starts where it was. Shift+F: the strength does, from 0 at the
/// anchor to 1 at [`STRENGTH_PX`] from it.
struct Resize {
    center: Vec3,
    normal: Vec3,
    anchor: Pos2,
    start_px: f32,
    start_fraction: f64,
    start_radius_px: f32,
    /// `Some(strength at the start)` when Shift+F sets the strength.
    strength: Option<f32>,
}

/// Shift+F: the pointer this far from the anchor is full strength.
const STRENGTH_PX: f32 = 200.0;

/// What changed in the mesh since the last upload.
#[derive(Debug, Clone, PartialEq)]
enum Pending {
    Nothing,
    Runs(Vec<Range<u32>>),
    AllVertices,
    Mesh,
}

impl Pending {
    fn add(&mut self, other: Pending) {
        *self = match (std::mem::replace(self, Pending::Nothing), other) {
            (Pending::Mesh, _) | (_, Pending::Mesh) => Pending::Mesh,
            (Pending::AllVertices, _) | (_, Pending::AllVertices) => Pending::AllVertices,
            (Pending::Runs(mut a), Pending::Runs(b)) => {
                a.extend(b);
                Pending::Runs(a)
            }
            (Pending::Nothing, x) | (x, Pending::Nothing) => x,
        };
    }
}

/// The viewport's state.
pub struct Viewport {
    /// The camera.
    pub camera: OrbitCamera,
    /// Overlays.
    pub options: ViewOptions,
    gesture: Gesture,
    hover: Option<Pick>,
    /// Where the brush last was on the mesh: what "subdivide near the brush" refines once the
    /// pointer has left the mesh for the panel.
    last_hover: Option<Pick>,
    resize: Option<Resize>,
    pending: Pending,
    /// Every vertex may have moved (undo, redo): lay the triangles out anew here and now.
    relayout: bool,
    /// A stroke began or reached new vertices: draw the triangles around what it may move
    /// two-sided beside the others (see [`TouchedSince`]), leaving the layout as it is.
    touch_stroke: bool,
    /// Touched draws were added outside a stroke (an undo's or redo's, see
    /// [`Self::steps_moved`]) and are not uploaded yet.
    touched_stale: bool,
    uploads: UploadQueue,
    order: Arc<TriangleOrder>,
    /// The triangles as [`TriangleOrder::layout`] last laid them out, before
    /// [`facing::drop_back_faces`].
    layout: Arc<Layout>,
    /// The triangles strokes may have moved since `layout`, drawn two-sided beside it.
    touched_since: TouchedSince,
    /// Strokes counted so far (this view's, and other views' begun here): what a layout on
    /// the worker takes in.
    strokes: u64,
    /// Counts what makes a layout on the worker stale when it lands (a new mesh, undo,
    /// redo: every vertex may have moved since it started).
    layout_epoch: u64,
    /// The layout that takes the settled strokes in, on its worker.
    layout_worker: Option<LayoutWorker>,
    /// The vertices of the uploaded triangles, while the wireframe is shown: the touched
    /// draws' edges are those its edge list lacks (see [`facing::edges_beside`]).
    on_kept: Option<Vec<bool>>,
    /// Touched draws were queued since the mesh was uploaded, and not cleared since.
    touched_uploaded: bool,
    /// What the uploaded triangles had their back faces dropped for; `None` once the
    /// vertices or the layout changed since.
    facing_for: Option<FacingKey>,
    /// The stroke generation the layout or the touched draws were made for: their two-sided
    /// draws then hold every triangle of every vertex the stroke's updates rewrite, so the
    /// culled draws do not move and their dropped back faces stay right for the whole drag
    /// (see [`Self::touched`]).
    layout_for_stroke: Option<u32>,
    /// Every edge of the mesh, for the wireframe (see [`facing::edges_on`]).
    edges: Arc<Vec<[u32; 2]>>,
    /// Back faces dropped on the drag thread, for the vertices its drag left.
    precomputed: Option<FrontFaces>,
    /// World positions as loaded: the heat map's reference, and what "touched" compares to
    /// (usually the vertex set's own array, see [`Geometry::world_original`]).
    rest: SharedArray<Vec3>,
    max_displacement: f32,
    rect: Rect,
    /// Milliseconds of the last drag update (deform + normals) and of building its upload;
    /// 0 until the mesh has been dragged.
    pub deform_ms: f64,
    /// See [`Self::deform_ms`] (a load's, an undo's or an orbit's upload does not count).
    pub upload_ms: f64,
    /// Something to tell the user in the status bar, until the app has shown it.
    pub notice: Option<String>,
    /// This frame's brush load, applied off the UI thread while the frame is drawn
    /// (see [`Self::take_deferred_drag`]).
    deferred_drag: Option<Load>,
    /// The stroke's [`Stroke::generation`](crate::document::stroke::Stroke::generation) as of
    /// the last layout.
    stroke_generation: Option<u32>,
    /// The pinned points.
    pub pins: Vec<Pin>,
    /// [`Self::render_early`] drew this frame's mesh already.
    rendered_early: bool,
    /// The last frame's scale and brush-range diagonal, for [`Self::render_early`].
    pixels_per_point: f32,
    diagonal: f64,
    /// The pen's latest force in [0, 1] during this stroke, where the platform reports one.
    pressure: Option<f32>,
    /// The masks changed: upload the mask shading.
    pub mask_changed: bool,
    /// Which of the renderer's views this viewport draws into (0: the window's; compare
    /// panes take their own, see [`crate::render::ViewportResources`]).
    pub slot: usize,
    /// The heat map's full-scale distance when several views share one scale (compare
    /// mode); `None`: this mesh's own largest displacement.
    pub shared_heat_scale: Option<f32>,
    /// Where another view's brush is over the mesh: its rings are drawn here too, in this
    /// view's own brush size, while the pointer is not over this view.
    pub ghost_hover: Option<Pick>,
    /// Record each brush stroke's input in world space (see [`StrokeInput`]).
    pub record_strokes: bool,
    recorded: Vec<StrokeInput>,
    /// Leave a stroke's exact end to a worker ([`Session::release_stroke`]; the owner polls
    /// it and hands the runs to [`Self::runs_changed`]) instead of ending it on this thread.
    pub end_on_worker: bool,
    /// The mirrors and the frame of the part under the pointer the partners were last asked
    /// for (see [`Self::watch_partners`]).
    partners_for: Option<(Symmetry, Option<glam::Mat4>, u64)>,
    /// The status bar says the partners are being found: say so again once they are.
    telling_partners: bool,
}

/// A brush stroke's input in world space, for views that repeat it with their own brushes
/// (compare mode): where it began, each frame's pointer motion, its release.
#[derive(Debug, Clone, PartialEq)]
pub enum StrokeInput {
    /// A stroke began at `at` (world space; on `instance`), with the `pins` that move with it.
    Begin {
        /// The picked point (or the pin the drag started on).
        at: Vec3,
        /// The instance it was picked on.
        instance: Option<usize>,
        /// Every pin, when the drag started on one; else empty.
        pins: Vec<Vec3>,
    },
    /// This frame's pointer, as a brush reads it.
    Move(PointerMotion),
    /// The stroke ended (released).
    End,
}

/// A stroke's pointer motion in world space, whatever brush reads it (see [`brush_load`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointerMotion {
    /// The grabbed point's motion in the view plane since the stroke began.
    pub drag: Option<Vec3>,
    /// The twist knob's angle so far.
    pub angle: Option<f32>,
    /// The view axis, towards the eye.
    pub toward_eye: Vec3,
    /// The view's up.
    pub up: Vec3,
    /// The pen's pressure in [0, 1] (1 without one), before the brush's own strength.
    pub pressure: f32,
}

impl PointerMotion {
    /// The load a brush of `settings` applies for this motion on a mesh of diagonal
    /// `diagonal` (its own kind, ε and strength; `None` before there is a motion to read).
    pub fn load(&self, settings: &BrushSettings, diagonal: f64) -> Option<Load> {
        let eps = settings.eps(diagonal) as f32;
        let pressure = if settings.pressure {
            self.pressure
        } else {
            1.0
        };
        let strength = settings.strength.clamp(0.0, 1.0) * pressure;
        brush_load(
            settings.kind,
            self.drag,
            self.angle,
            self.toward_eye,
            self.up,
            eps,
        )
        .map(|l| l.scaled(strength))
    }
}

impl Default for Viewport {
    fn default() -> Self {
        Self {
            camera: OrbitCamera::default(),
            options: ViewOptions::default(),
            gesture: Gesture::None,
            hover: None,
            last_hover: None,
            resize: None,
            pending: Pending::Nothing,
            relayout: false,
            touch_stroke: false,
            touched_stale: false,
            uploads: UploadQueue::default(),
            order: Arc::default(),
            layout: Arc::default(),
            touched_since: TouchedSince::default(),
            strokes: 0,
            layout_epoch: 0,
            layout_worker: None,
            on_kept: None,
            touched_uploaded: false,
            facing_for: None,
            layout_for_stroke: None,
            edges: Arc::default(),
            precomputed: None,
            rest: SharedArray::default(),
            max_displacement: 0.0,
            rect: Rect::NOTHING,
            deform_ms: 0.0,
            upload_ms: 0.0,
            notice: None,
            deferred_drag: None,
            pins: Vec::new(),
            stroke_generation: None,
            rendered_early: false,
            pixels_per_point: 1.0,
            diagonal: 1.0,
            pressure: None,
            mask_changed: false,
            slot: 0,
            shared_heat_scale: None,
            ghost_hover: None,
            record_strokes: false,
            end_on_worker: false,
            recorded: Vec::new(),
            partners_for: None,
            telling_partners: false,
        }
    }
}

/// The eye that back faces are dropped for, and whether the wireframe's edges go with them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FacingKey {
    eye: Vec3,
    wireframe: bool,
}

/// What dropping back faces needs besides the vertices: the layout, the eye, and the edges
/// when the wireframe is shown.
pub struct FacingRequest {
    layout: Arc<Layout>,
    eye: Vec3,
    edges: Option<Arc<Vec<[u32; 2]>>>,
}

/// A layout with the back faces seen from an eye dropped, and the edges left with them.
pub struct FrontFaces {
    request: FacingRequest,
    pub(super) triangles: Vec<[u32; 3]>,
    pub(super) draws: Vec<Draw>,
    edges: Option<Vec<[u32; 2]>>,
    /// With the edges: the vertices of `triangles` ([`facing::vertices_on`]).
    on_kept: Option<Vec<bool>>,
}

impl FacingRequest {
    /// Dropping the back faces of `layout` seen from `eye`, and the `edges` with them.
    pub fn new(layout: Arc<Layout>, eye: Vec3, edges: Option<Arc<Vec<[u32; 2]>>>) -> Self {
        Self { layout, eye, edges }
    }

    fn key(&self) -> FacingKey {
        FacingKey {
            eye: self.eye,
            wireframe: self.edges.is_some(),
        }
    }

    /// Drops the back faces for `positions`, on rayon's threads if `parallel` (see
    /// [`facing::drop_back_faces`]), and the edges that only dropped triangles hold.
    pub fn run(self, positions: &[Vec3], parallel: bool) -> FrontFaces {
        let (triangles, draws) = facing::drop_back_faces(
            positions,
            &self.layout.0,
            &self.layout.1,
            self.eye,
            parallel,
        );
        self.with_front(positions.len(), triangles, draws, parallel)
    }

    /// The front faces `triangles` (their `draws`, what [`facing::drop_back_faces`] left of
    /// this request's layout) and the edges they keep, of a mesh of `num_vertices`.
    pub fn with_front(
        self,
        num_vertices: usize,
        triangles: Vec<[u32; 3]>,
        draws: Vec<Draw>,
        parallel: bool,
    ) -> FrontFaces {
        let on_kept = self
            .edges
            .as_ref()
            .map(|_| facing::vertices_on(num_vertices, &triangles));
        let edges = self
            .edges
            .as_ref()
            .zip(on_kept.as_deref())
            .map(|(edges, on)| facing::edges_on_vertices(on, edges, parallel));
        FrontFaces {
            request: self,
            triangles,
            draws,
            edges,
            on_kept,
        }
    }
}

/// Applies `load` to the session's stroke: whether the brush accepted it, and the seconds it
/// took (the status bar's deform time).
pub fn timed_drag(session: &mut Session, load: Load) -> (bool, f64) {
    let updates = session.stroke().map(|s| s.updates());
    let start = Instant::now();
    let ok = session.drag_load(load).is_ok();
    let seconds = start.elapsed().as_secs_f64();
    // a flow's update to the same load (the pointer did not move) does nothing, and its time
    // says nothing of the brush's cost: the status bar keeps the last real one (NaN here)
    let idle = updates.is_some() && updates == session.stroke().map(|s| s.updates());
    (ok, if idle { f64::NAN } else { seconds })
}

/// `p` in normalised device coordinates of the viewport `rect` (x, y ∈ [−1, 1], y up).
fn ndc_in(rect: Rect, p: Pos2) -> Vec2 {
    Vec2::new(
        (p.x - rect.left()) / rect.width() * 2.0 - 1.0,
        1.0 - (p.y - rect.top()) / rect.height() * 2.0,
    )
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.par_iter()
        .zip(b)
        .map(|(p, q)| p.distance(*q))
        .reduce(|| 0.0, f32::max)
}

/// The load of a stroke of `kind` for the pointer's state: `drag`, the grabbed point's motion
/// in the view plane (world space); `angle`, the twist knob's; the view axis `toward_eye` and
/// the view's `up`.
///
/// - Grab: the drag.
/// - Twist: the knob's angle about the view axis.
/// - Scale: the drag's vertical component over ε (up inflates, down deflates; kept above −1,
///   where the linear step would turn the surface inside out).
/// - Pinch: along the drag's direction, with strain the drag's length over ε.
fn brush_load(
    kind: BrushKind,
    drag: Option<Vec3>,
    angle: Option<f32>,
    toward_eye: Vec3,
    up: Vec3,
    eps: f32,
) -> Option<Load> {
    match kind {
        BrushKind::Grab => drag.map(Load::Grab),
        BrushKind::Twist => angle.map(|a| Load::Twist(toward_eye * a)),
        BrushKind::Scale => drag.map(|d| Load::Scale((d.dot(up) / eps).max(-0.9))),
        BrushKind::Pinch => drag.map(|d| Load::Pinch(d / eps)),
    }
}

/// The key that picks a brush in the window.
fn kind_key(kind: BrushKind) -> egui::Key {
    match kind {
        BrushKind::Grab => egui::Key::G,
        BrushKind::Twist => egui::Key::T,
        BrushKind::Scale => egui::Key::S,
        BrushKind::Pinch => egui::Key::P,
    }
}

/// What the status bar says when the mirrors change: which, and how many vertices have no
/// partner in the part under the pointer (or the first), or that they are being found (on a
/// worker, which this starts if need be).
pub fn symmetry_notice(
    session: &mut Session,
    settings: &BrushSettings,
    hover: Option<Pick>,
) -> String {
    let symmetry = settings.symmetry;
    if !symmetry.is_on() {
        return "mirror: off".into();
    }
    let instance = hover.map_or(0, |h| h.instance);
    match session.find_partners(&symmetry, instance).unpaired() {
        None => finding_partners_notice(&symmetry),
        Some(0) => format!(
            "mirror: {} (every vertex has its mirror partner)",
            symmetry.label()
        ),
        Some(n) => format!(
            "mirror: {}; {n} vertices found no mirror partner within {} of the mesh's size: \
             they follow the mirrored field without the exactness guarantee",
            symmetry.label(),
            crate::document::symmetry::PAIRING_TOLERANCE
        ),
    }
}

/// What the status bar says while a worker finds the mirror partners.
fn finding_partners_notice(symmetry: &Symmetry) -> String {
    format!(
        "mirror: {}; finding mirror partners… (the mirrored brush is ready in a moment)",
        symmetry.label()
    )
}

/// The pen's force in this frame's events, where the platform reports one (winit passes a
/// pen's or touch screen's pressure as a touch force).
fn pen_force(ctx: &egui::Context) -> Option<f32> {
    ctx.input(|i| {
        i.events.iter().rev().find_map(|e| match e {
            egui::Event::Touch { force: Some(f), .. } if f.is_finite() => Some(f.clamp(0.0, 1.0)),
            _ => None,
        })
    })
}

/// Below this fraction of the drag for the vertex that moved most, a stroke gets a hint.
const FOLLOWS_TOO_LITTLE: f32 = 0.25;

/// What to tell the user after a stroke whose vertices all lagged far behind the cursor: the
/// brush is small for the faces it grabbed (a low-poly mesh, or a tiny ε).
fn small_brush_hint(end: StrokeEnd, eps: f64) -> Option<String> {
    let fraction = end.largest_move_fraction?;
    (fraction < FOLLOWS_TOO_LITTLE).then(|| {
        format!(
            "no vertex moved more than {:.0}% of the drag: the brush (ε = {}) is small for \
             the faces here; enlarge it with F or the ε slider, or add vertices with \
             \"Subdivide near the brush\"",
            (fraction * 100.0).floor(),
            four_significant_digits(eps)
        )
    })
}

impl Viewport {
    /// Where the brush last was on the mesh (see [`Self::hover`]), if it has been on it since
    /// the mesh was opened.
    pub fn last_hover(&self) -> Option<Pick> {
        self.last_hover
    }

    /// The largest distance a vertex moved from the mesh as loaded (as of the last upload):
    /// this view's own heat-map scale.
    pub fn max_displacement(&self) -> f32 {
        self.max_displacement
    }

    /// The stroke inputs recorded since the last call (see [`Self::record_strokes`]).
    pub fn take_stroke_inputs(&mut self) -> Vec<StrokeInput> {
        std::mem::take(&mut self.recorded)
    }

    /// A view whose strokes end on a worker (see [`Self::end_on_worker`]).
    pub fn with_ends_on_a_worker() -> Self {
        Self {
            end_on_worker: true,
            ..Self::default()
        }
    }

    /// Another view's stroke was begun on `session` here: draw the triangles around it
    /// two-sided, as a stroke begun in this view does.
    pub fn stroke_begun(&mut self, session: &Session) {
        self.begin_touching();
        self.stroke_generation = session.stroke().map(|s| s.generation());
    }

    /// A stroke began: count it, and draw the triangles around it two-sided.
    fn begin_touching(&mut self) {
        // its first update writes the positions a layout worker may still read
        self.let_go_of_positions();
        self.strokes += 1;
        self.touch_stroke = true;
    }

    /// A stroke ended on this view's session (`end`, from [`Session::end_stroke`]): upload
    /// what its exact evaluation changed.
    pub fn stroke_ended(&mut self, end: &StrokeEnd) {
        self.runs_changed(end.changed_runs.clone());
    }

    /// The session rewrote these world vertices (sorted runs; a settled stroke end's, see
    /// [`Session::take_settled_runs`]): upload them.
    pub fn runs_changed(&mut self, runs: Vec<Range<u32>>) {
        if !runs.is_empty() {
            self.pending.add(Pending::Runs(runs));
        }
    }

    fn record(&mut self, input: StrokeInput) {
        if self.record_strokes {
            self.recorded.push(input);
        }
    }

    /// A new mesh: frame it from the default direction and upload everything.
    pub fn new_mesh(&mut self, session: &Session) {
        self.last_hover = None;
        self.camera.reset_orientation();
        if let Some((lo, hi)) = session.document.geometry.bounds() {
            self.camera.frame(lo, hi);
        }
        self.gesture = Gesture::None;
        self.resize = None;
        self.pending = Pending::Mesh;
        // a new session, with no partners found
        self.partners_for = None;
        self.precomputed = None;
        // the new mesh's upload has no mask: show the session's again
        self.mask_changed = true;
        // the last mesh's timings say nothing about this one
        self.deform_ms = 0.0;
        self.upload_ms = 0.0;
    }

    /// Queues the mask shading: every world vertex's mask (through its instance's set), or
    /// none where nothing is masked (the draws then cost what they did without masks).
    fn push_mask(&self, session: &Session) {
        if !session.has_mask() {
            self.clear_mask();
            return;
        }
        let g = &session.document.geometry;
        let mut values = vec![0.0f32; g.world_positions.len()];
        for inst in &g.instances {
            let mask = &g.sets[inst.set].mask;
            let off = inst.world_offset as usize;
            if let Some(out) = values.get_mut(off..off + mask.len()) {
                out.copy_from_slice(mask);
            }
        }
        self.upload_mask(vec![MaskRun { first: 0, values }]);
    }

    /// The mesh's topology changed (subdivided, or that undone): upload it whole and lay out
    /// its triangles again, keeping the camera where it is.
    pub fn topology_changed(&mut self) {
        self.gesture = Gesture::None;
        self.pending = Pending::Mesh;
        self.relayout = false;
        self.precomputed = None;
        self.mask_changed = true;
    }

    /// Undos or redos settled that moved the world vertices in `far` (sorted runs) by more
    /// than 2⁻¹⁶ of their largest coordinate and the others by a far field's ulps (see
    /// [`crate::document::history::Settled::far`]); the session's settled runs have queued
    /// the upload of what they rewrote. As after a stroke, the triangles around `far` are
    /// drawn two-sided beside the index data, which stays, until the layout on the worker
    /// lands: the window does not wait for a layout of the whole mesh.
    pub fn steps_moved(&mut self, session: &Session, far: &[Range<u32>]) {
        let g = &session.document.geometry;
        if self.order.len() != g.world_triangles.len() || self.pending == Pending::Mesh {
            self.vertices_changed();
            return;
        }
        self.precomputed = None;
        if far.is_empty() {
            return;
        }
        self.strokes += 1;
        self.touched_since
            .set(self.strokes, g.triangles_around(far));
        self.touched_stale = true;
    }

    /// Every vertex may have moved (undo, redo): laid out anew here and now.
    pub fn vertices_changed(&mut self) {
        self.pending.add(Pending::AllVertices);
        self.relayout = true;
        self.precomputed = None;
    }

    /// The surface point under the pointer, if any.
    pub fn hover(&self) -> Option<Pick> {
        self.hover
    }

    /// Where a world point appears on screen (as of the last frame), if in front of the camera.
    pub fn screen_of(&self, p: Vec3) -> Option<Pos2> {
        let rect = self.rect;
        self.to_screen(p, rect.width() / rect.height().max(1.0), rect)
    }

    /// The pin drawn within [`PIN_PICK_PX`] of the screen point `p`, if any (the nearest).
    fn pin_near(&self, p: Pos2, aspect: f32, rect: Rect) -> Option<Pin> {
        self.pins
            .iter()
            .filter_map(|pin| {
                let q = self.to_screen(pin.point, aspect, rect)?;
                let d = q.distance(p);
                (d <= PIN_PICK_PX).then_some((d, *pin))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, pin)| pin)
    }

    /// Whether a grab is in progress.
    pub fn is_grabbing(&self) -> bool {
        matches!(self.gesture, Gesture::Grab { .. })
    }

    /// The displacement of this frame's grab, not yet applied. The app applies it with
    /// [`Session::drag`] on another thread while egui draws the frame (llvmpipe's present blocks
    /// the UI thread until the frame is rendered), then reports back through
    /// [`Self::drag_applied`] before the next frame: the view shows each drag one frame later.
    pub fn take_deferred_drag(&mut self) -> Option<Load> {
        self.deferred_drag.take()
    }

    /// Applies a drag update here and now (see [`timed_drag`]).
    pub fn apply_drag(&mut self, session: &mut Session, load: Load) {
        let (ok, seconds) = timed_drag(session, load);
        self.drag_applied(session, ok, seconds, None);
    }

    /// What the drag thread needs to drop back faces after its update, so that the next
    /// frame need not (the camera does not move during a grab; if it did, the frame drops
    /// them again itself).
    pub fn facing_request(&self) -> FacingRequest {
        FacingRequest {
            layout: Arc::clone(&self.layout),
            eye: self.camera.eye(),
            edges: self.options.wireframe.then(|| Arc::clone(&self.edges)),
        }
    }

    /// What the drag thread should drop back faces for after its update, if anything: nothing
    /// while the layout covers the stroke (the faces dropped at its start stay right).
    pub fn drag_facing_request(&self, session: &Session) -> Option<FacingRequest> {
        (!self.layout_covers_stroke(session)).then(|| self.facing_request())
    }

    /// Whether the layout was laid out for the stroke in progress as it is now (see
    /// [`Self::layout_for_stroke`]).
    fn layout_covers_stroke(&self, session: &Session) -> bool {
        let generation = session.stroke().map(|s| s.generation());
        generation.is_some() && self.layout_for_stroke == generation
    }

    /// A drag update finished (`ok`: the brush accepted it) after `seconds`: upload its runs,
    /// and the triangles `front` left if they were dropped for the vertices it left.
    pub fn drag_applied(
        &mut self,
        session: &Session,
        ok: bool,
        seconds: f64,
        mut front: Option<FrontFaces>,
    ) {
        self.precomputed = None;
        if ok {
            if !seconds.is_nan() {
                self.deform_ms = seconds * 1e3;
            }
            // a flow that reached new vertices: their triangles may fold too
            let generation = session.stroke().map(|s| s.generation());
            if generation != self.stroke_generation {
                self.stroke_generation = generation;
                self.touch_stroke = true;
                front = None;
            }
            if let Some(runs) = session.stroke_runs() {
                self.pending.add(Pending::Runs(runs.to_vec()));
                self.precomputed = front;
            }
        }
    }

    /// Shows `runs` of world-vertex mask values (drawn darker; see [`MaskRun`]) until
    /// [`Self::clear_mask`] or a new mesh. The first call makes the draws masked.
    pub fn upload_mask(&self, runs: Vec<MaskRun>) {
        self.uploads.push(MeshUpload::Mask(runs));
    }

    /// Stops showing a mask: the draws go back to the unmasked pipelines.
    pub fn clear_mask(&self) {
        self.uploads.push(MeshUpload::ClearMask);
    }

    /// This frame's draw of the mesh into a `rect` of the window (logical points, `ppp`
    /// pixels per point).
    fn callback(&self, rect: Rect, ppp: f32, diagonal: f64) -> ViewportCallback {
        let heat_scale = if self.options.heat_map {
            self.shared_heat_scale
                .unwrap_or(self.max_displacement)
                .max(1e-6 * diagonal as f32)
        } else {
            0.0
        };
        let size_px = [
            ((rect.right() * ppp).round() - (rect.left() * ppp).round()).max(1.0) as u32,
            ((rect.bottom() * ppp).round() - (rect.top() * ppp).round()).max(1.0) as u32,
        ];
        let aspect = rect.width() / rect.height().max(1.0);
        ViewportCallback {
            uniforms: Uniforms::new(
                self.camera.clip_from_view(aspect),
                self.camera.view_from_world(),
                size_px,
                heat_scale,
            ),
            uploads: self.uploads.clone(),
            size_px,
            wireframe: self.options.wireframe,
            shading: self.options.shading,
            pre_rendered: false,
            slot: self.slot,
        }
    }

    /// While grabbing, draws the mesh at the start of the frame (with the camera and size of
    /// the last one, which a grab does not change) and submits it at once. llvmpipe's vertex
    /// work then runs while egui lays out and tessellates the rest of the frame, instead of
    /// after it; the frame's paint callback only copies the image.
    pub fn render_early(&mut self, render_state: &egui_wgpu::RenderState, session: &Session) {
        if self.is_grabbing() {
            self.render_ahead(render_state, session);
        }
    }

    /// [`Self::render_early`] whether or not this view is grabbing: a compare pane that
    /// repeats another pane's stroke.
    pub fn render_ahead(&mut self, render_state: &egui_wgpu::RenderState, session: &Session) {
        if self.rect == Rect::NOTHING {
            return;
        }
        self.push_uploads(session);
        let ppp = self.pixels_per_point;
        let callback = self.callback(self.rect, ppp, self.diagonal);
        self.rendered_early = crate::render::render_now(render_state, &callback);
    }

    /// Whether the F-key resize is in progress.
    pub fn is_resizing(&self) -> bool {
        self.resize.is_some()
    }

    /// Frames the mesh (Home).
    pub fn frame(&mut self, session: &Session) {
        if let Some((lo, hi)) = session.document.geometry.bounds() {
            self.camera.frame(lo, hi);
        }
    }

    /// The viewport: input, then the paint callback and the brush rings.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        mut session: Option<&mut Session>,
        settings: &mut BrushSettings,
        diagonal: f64,
    ) {
        let rect = ui.available_rect_before_wrap();
        self.rect = rect;
        self.pixels_per_point = ui.ctx().pixels_per_point();
        self.diagonal = diagonal;
        let response = ui.allocate_rect(rect, Sense::click_and_drag());
        let aspect = rect.width() / rect.height().max(1.0);
        let ndc = |p: Pos2| ndc_in(rect, p);
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        self.follow_screen_radius(settings, diagonal, aspect, rect);
        if self.resize.is_some() {
            self.resize_input(ui, settings);
        } else {
            self.start_resize(ui, &response, settings, diagonal, aspect, rect);
            self.gestures(
                &response,
                session.as_deref_mut(),
                settings,
                diagonal,
                aspect,
                rect,
            );
        }
        if response.hovered()
            && scroll != 0.0
            && let Some(p) = response.hover_pos()
        {
            let ray = self.camera.ray(ndc(p), aspect);
            let surface = session
                .as_deref()
                .and_then(|s| s.pick(ray.origin, ray.direction))
                .map(|pick| pick.hit.point);
            // a ten-thousandth of the mesh's size: far closer than anyone sculpts
            let closest = (diagonal * 1e-4) as f32;
            self.camera
                .zoom_towards((-scroll * 0.002).exp(), ndc(p), aspect, surface, closest);
        }
        // hover pick for the brush cursor
        if self.resize.is_none() {
            self.hover = match (response.hover_pos(), session.as_deref(), &self.gesture) {
                (Some(p), Some(s), Gesture::None | Gesture::Grab { .. } | Gesture::Mask { .. }) => {
                    let ray = self.camera.ray(ndc(p), aspect);
                    s.pick(ray.origin, ray.direction)
                }
                _ => None,
            };
            if self.hover.is_some() {
                self.last_hover = self.hover;
            }
        }
        if let Some(s) = session.as_deref() {
            self.push_uploads(s);
            if std::mem::take(&mut self.mask_changed) {
                self.push_mask(s);
            }
        }
        if self.is_laying_out() {
            // to take the layout in once it lands
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(30));
        }
        let ppp = ui.ctx().pixels_per_point();
        let mut callback = self.callback(rect, ppp, diagonal);
        callback.pre_rendered = std::mem::take(&mut self.rendered_early);
        ui.painter()
            .add(egui_wgpu::Callback::new_paint_callback(rect, callback));
        let images = match (self.hover, session.as_deref()) {
            (Some(pick), Some(s)) if settings.symmetry.is_on() => s
                .mirrors(&settings.symmetry, pick.instance)
                .iter()
                .map(|m| (m.apply(pick.hit.point), m.linear * pick.hit.normal))
                .collect(),
            _ => Vec::new(),
        };
        self.rings_ui(ui, settings, diagonal, aspect, rect, &images);
        self.pins_ui(ui, aspect, rect);
        self.brush_keys(ui, &response, settings, session.as_deref_mut());
        self.watch_partners(ui.ctx(), session, settings);
    }

    /// With the radius in screen pixels, ε follows the zoom: the ring keeps its size on
    /// screen where the pointer is (a stroke keeps the ε it started with).
    fn follow_screen_radius(
        &self,
        settings: &mut BrushSettings,
        diagonal: f64,
        aspect: f32,
        rect: Rect,
    ) {
        if settings.radius_unit != RadiusUnit::Screen || self.is_grabbing() {
            return;
        }
        let Some(pick) = self.hover else { return };
        let p = pick.hit.point;
        // pixels per world unit at the pointer's depth, across the view
        let across = self.camera.up().cross(self.camera.backward());
        let step = (diagonal as f32 * 1e-3).max(f32::MIN_POSITIVE);
        let (Some(a), Some(b)) = (
            self.to_screen(p, aspect, rect),
            self.to_screen(p + across * step, aspect, rect),
        ) else {
            return;
        };
        let px_per_unit = a.distance(b) / step;
        if px_per_unit > 0.0 && px_per_unit.is_finite() {
            let eps = (settings.radius_px / px_per_unit) as f64;
            let (lo, hi) = BrushSettings::EPS_FRACTION_RANGE;
            settings.eps_fraction = (eps / diagonal.max(1e-9)).clamp(lo, hi);
        }
    }

    /// G, T, S, P pick the brush (Blender's letters for grab, and the initials of the
    /// others); Shift+X, Shift+Y, Shift+Z toggle the mirrors; Alt+M clears the mask and Ctrl+I
    /// inverts it (Blender's keys); Esc clears the pins.
    fn brush_keys(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        settings: &mut BrushSettings,
        session: Option<&mut Session>,
    ) {
        if !response.hovered() || ui.ctx().egui_wants_keyboard_input() || self.resize.is_some() {
            return;
        }
        // a mirror toggled here is told of by `watch_partners`, which sees every change
        let (clear, invert) = ui.input_mut(|i| {
            for kind in BrushKind::ALL {
                if i.consume_key(egui::Modifiers::NONE, kind_key(kind)) {
                    settings.kind = kind;
                }
            }
            if !self.pins.is_empty() && i.consume_key(egui::Modifiers::NONE, egui::Key::Escape) {
                self.pins.clear();
            }
            for (k, key) in [egui::Key::X, egui::Key::Y, egui::Key::Z]
                .into_iter()
                .enumerate()
            {
                if i.consume_key(egui::Modifiers::SHIFT, key) {
                    settings.symmetry.axes[k] = !settings.symmetry.axes[k];
                }
            }
            (
                i.consume_key(egui::Modifiers::ALT, egui::Key::M),
                i.consume_key(egui::Modifiers::COMMAND, egui::Key::I),
            )
        });
        let Some(session) = session else { return };
        if clear && session.clear_mask() || invert && session.invert_mask() {
            self.mask_changed = true;
        }
    }

    /// Starts the search for the mirror partners the next stroke needs whenever the mirrors,
    /// or the frame of the part under the pointer, change (on a worker: so that a press
    /// finds them ready, and the window never waits for them), and tells the status bar of a
    /// change of mirrors, again once its partners are found.
    fn watch_partners(
        &mut self,
        ctx: &egui::Context,
        session: Option<&mut Session>,
        settings: &BrushSettings,
    ) {
        let Some(session) = session else { return };
        let instance = self.hover.map_or(0, |h| h.instance);
        let frame = session
            .document
            .geometry
            .instances
            .get(instance)
            .map(|i| i.world_from_local);
        // a topology change forgets the partners: they are searched for again
        let watched = (settings.symmetry, frame, session.partners_epoch());
        if self.partners_for != Some(watched) {
            let toggled = self
                .partners_for
                .is_some_and(|(s, ..)| s != settings.symmetry);
            self.partners_for = Some(watched);
            if toggled {
                self.notice = Some(symmetry_notice(session, settings, self.hover));
                self.telling_partners = true;
            } else {
                session.find_partners(&settings.symmetry, instance);
            }
        }
        if session.poll_partners() && self.telling_partners {
            self.notice = Some(symmetry_notice(session, settings, self.hover));
            // the status bar, drawn before the viewport, shows it next frame: there must be one
            ctx.request_repaint();
        }
        if session.is_finding_partners() {
            // to land the partners once found: a search takes seconds, so a few looks a
            // second, not a frame's worth of work each 30 ms taken from it
            ctx.request_repaint_after(std::time::Duration::from_millis(200));
        } else {
            self.telling_partners = false;
        }
    }

    /// The pins: a dot with a ring, where a drag moves them all.
    fn pins_ui(&self, ui: &egui::Ui, aspect: f32, rect: Rect) {
        let painter = ui.painter().with_clip_rect(rect);
        for pin in &self.pins {
            if let Some(q) = self.to_screen(pin.point, aspect, rect) {
                painter.circle(
                    q,
                    4.0,
                    Color32::from_rgb(90, 200, 255),
                    LineStroke::new(1.5, Color32::from_rgb(20, 40, 60)),
                );
                painter.circle_stroke(
                    q,
                    PIN_PICK_PX,
                    LineStroke::new(1.0, Color32::from_rgba_unmultiplied(90, 200, 255, 120)),
                );
            }
        }
    }

    fn gestures(
        &mut self,
        response: &egui::Response,
        session: Option<&mut Session>,
        settings: &BrushSettings,
        diagonal: f64,
        aspect: f32,
        rect: Rect,
    ) {
        let modifiers = response.ctx.input(|i| i.modifiers);
        let ndc = |p: Pos2| ndc_in(rect, p);
        let Some(session) = session else {
            self.gesture = Gesture::None;
            return;
        };
        if response.drag_started() {
            let primary = response.dragged_by(PointerButton::Primary);
            let middle = response.dragged_by(PointerButton::Middle);
            self.pressure = None;
            let press = response
                .ctx
                .input(|i| i.pointer.press_origin())
                .or(response.interact_pointer_pos());
            let mask_pick = (primary && modifiers.command)
                .then(|| press.map(|at| self.camera.ray(ndc(at), aspect)))
                .flatten()
                .and_then(|r| session.pick(r.origin, r.direction));
            self.gesture = if middle && modifiers.shift {
                Gesture::Pan
            } else if middle || (primary && modifiers.alt) {
                Gesture::Orbit
            } else if primary && modifiers.command {
                match mask_pick {
                    Some(pick) => {
                        session.begin_mask_stroke();
                        Gesture::Mask {
                            erase: modifiers.shift,
                            last: None,
                            instance: pick.instance,
                        }
                    }
                    None => Gesture::Orbit,
                }
            } else if primary {
                // the press position, not where the drag was recognised
                let origin = response
                    .ctx
                    .input(|i| i.pointer.press_origin())
                    .or(response.interact_pointer_pos());
                let tool = settings.tool(diagonal);
                // a press on a pin drags every pin; elsewhere, the surface under the pointer
                let on_pin = origin.and_then(|o| self.pin_near(o, aspect, rect));
                // a mirrored press whose partners are still being found begins nothing: it
                // must not wait for them, nor sculpt unmirrored (see `Began`)
                let mut finding = false;
                let mut began = |r: Result<Began, _>| {
                    finding |= matches!(r, Ok(Began::FindingPartners));
                    matches!(r, Ok(Began::Stroke))
                };
                let begun = match on_pin {
                    Some(pin) => {
                        let pins: Vec<Vec3> = self.pins.iter().map(|p| p.point).collect();
                        let r = session.begin_paired_tool_stroke(
                            pin.point,
                            Some(pin.instance),
                            tool,
                            &pins,
                        );
                        began(r).then_some((pin.point, pin.instance, pins))
                    }
                    None => {
                        let ray = origin.map(|at| self.camera.ray(ndc(at), aspect));
                        match ray.and_then(|r| session.pick(r.origin, r.direction)) {
                            Some(pick) => {
                                let (at, instance) = (pick.hit.point, pick.instance);
                                let r =
                                    session.begin_paired_tool_stroke(at, Some(instance), tool, &[]);
                                began(r).then_some((at, instance, Vec::new()))
                            }
                            None => None,
                        }
                    }
                };
                if finding {
                    self.notice = Some(finding_partners_notice(&settings.symmetry));
                    self.telling_partners = true;
                }
                let begun = begun.map(|(at, instance, pins)| {
                    self.record(StrokeInput::Begin {
                        at,
                        instance: Some(instance),
                        pins,
                    });
                    at
                });
                match begun {
                    Some(anchor) => {
                        self.begin_touching();
                        self.stroke_generation = session.stroke().map(|s| s.generation());
                        Gesture::Grab {
                            anchor,
                            plane_normal: self.camera.backward(),
                            knob: Knob::default(),
                        }
                    }
                    // the press waits for nothing: the artist presses again once told
                    None if finding => Gesture::None,
                    // a drag that starts off the mesh orbits, as in most sculpting apps
                    None => Gesture::Orbit,
                }
            } else {
                Gesture::None
            };
        }
        if response.clicked()
            && modifiers.shift
            && let Some(p) = response.interact_pointer_pos()
        {
            let ray = self.camera.ray(ndc(p), aspect);
            if let Some(pick) = session.pick(ray.origin, ray.direction) {
                self.pins.push(Pin {
                    point: pick.hit.point,
                    instance: pick.instance,
                });
            }
        }
        if let Some(force) = pen_force(&response.ctx) {
            self.pressure = Some(force);
        }
        if (response.dragged() || response.drag_started())
            && let Gesture::Mask {
                erase,
                last,
                instance,
            } = &mut self.gesture
            && let Some(p) = response.interact_pointer_pos()
        {
            let ray = self.camera.ray(ndc(p), aspect);
            if let Some(pick) = session.pick(ray.origin, ray.direction) {
                let radius = settings.eps(diagonal) as f32;
                let to = pick.hit.point;
                // dabs a quarter of the radius apart along the way, so a fast stroke is
                // painted as a slow one
                let from = last.unwrap_or(to);
                let pieces = ((to - from).length() / (radius * 0.25))
                    .ceil()
                    .clamp(1.0, 256.0);
                let mirrors = session.mirrors(&settings.symmetry, *instance);
                let mut centers = Vec::new();
                for k in 1..=pieces as usize {
                    let c = from + (to - from) * (k as f32 / pieces);
                    centers.push(c);
                    centers.extend(mirrors.iter().map(|m| m.apply(c)));
                }
                if session.mask_dab(&centers, Some(*instance), radius, *erase) {
                    self.mask_changed = true;
                }
                *last = Some(to);
            }
        }
        if response.dragged() {
            let delta = response.drag_delta();
            let eps = settings.eps(diagonal) as f32;
            let kind = settings.kind;
            let pressure = if settings.pressure {
                self.pressure.unwrap_or(1.0)
            } else {
                1.0
            };
            let strength = settings.strength.clamp(0.0, 1.0) * pressure;
            let raw_pressure = self.pressure.unwrap_or(1.0);
            match &mut self.gesture {
                Gesture::Orbit => self.camera.orbit(Vec2::new(delta.x, delta.y) * 0.008),
                Gesture::Pan => self.camera.pan(
                    Vec2::new(delta.x / rect.width() * 2.0, -delta.y / rect.height() * 2.0),
                    aspect,
                ),
                Gesture::Grab {
                    anchor,
                    plane_normal,
                    knob,
                } => {
                    let (anchor, plane_normal) = (*anchor, *plane_normal);
                    if let Some(p) = response.interact_pointer_pos() {
                        let ray = self.camera.ray(ndc(p), aspect);
                        let denom = ray.direction.dot(plane_normal);
                        let drag = (denom.abs() > 1e-6).then(|| {
                            let t = (anchor - ray.origin).dot(plane_normal) / denom;
                            ray.origin + ray.direction * t - anchor
                        });
                        let centre = self.camera.project(anchor, aspect).map(|n| {
                            Pos2::new(
                                rect.left() + (n.x + 1.0) * 0.5 * rect.width(),
                                rect.top() + (1.0 - n.y) * 0.5 * rect.height(),
                            )
                        });
                        let angle = centre.map(|c| knob.turn(p - c));
                        let up = self.camera.up();
                        self.deferred_drag = brush_load(kind, drag, angle, plane_normal, up, eps)
                            .map(|l| l.scaled(strength));
                        self.record(StrokeInput::Move(PointerMotion {
                            drag,
                            angle,
                            toward_eye: plane_normal,
                            up,
                            pressure: raw_pressure,
                        }));
                    }
                }
                Gesture::Mask { .. } | Gesture::None => {}
            }
        }
        if response.drag_stopped() {
            if matches!(self.gesture, Gesture::Mask { .. }) {
                session.end_mask_stroke();
            }
            if self.is_grabbing() {
                self.record(StrokeInput::End);
                // the release frame's own motion first, or the stroke would end short of it
                if let Some(d) = self.deferred_drag.take() {
                    self.apply_drag(session, d);
                }
                let end = if self.end_on_worker {
                    // its runs come through `runs_changed`
                    session.release_stroke()
                } else {
                    session.end_stroke()
                };
                if let Some(end) = end {
                    if !end.changed_runs.is_empty() {
                        self.pending.add(Pending::Runs(end.changed_runs.clone()));
                    }
                    if end.carried.len() == self.pins.len() {
                        for (pin, &p) in self.pins.iter_mut().zip(&end.carried) {
                            pin.point = p;
                        }
                    }
                    let unpaired = end.unpaired.filter(|&n| n > 0);
                    self.notice = small_brush_hint(end, settings.eps(diagonal)).or_else(|| {
                        unpaired.map(|_| symmetry_notice(session, settings, self.hover))
                    });
                }
            }
            self.gesture = Gesture::None;
        }
    }

    fn start_resize(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        settings: &BrushSettings,
        diagonal: f64,
        aspect: f32,
        rect: Rect,
    ) {
        let (pressed, strength) =
            if response.hovered() && !self.is_grabbing() && !ui.ctx().egui_wants_keyboard_input() {
                ui.input_mut(|i| {
                    if i.consume_key(egui::Modifiers::SHIFT, egui::Key::F) {
                        (true, true)
                    } else {
                        (i.consume_key(egui::Modifiers::NONE, egui::Key::F), false)
                    }
                })
            } else {
                (false, false)
            };
        if !pressed {
            return;
        }
        let (Some(pick), Some(pointer)) = (self.hover, response.hover_pos()) else {
            // the rings lie on the surface: resizing needs a point of it to draw them at
            self.notice = Some(if strength {
                "Shift+F sets the strength where the pointer is on the mesh".into()
            } else {
                "F resizes the brush where the pointer is on the mesh".into()
            });
            return;
        };
        let eps = settings.eps(diagonal) as f32;
        let center = pick.hit.point;
        let tangent = pick.hit.normal.any_orthonormal_vector();
        let to_screen = |p: Vec3| self.to_screen(p, aspect, rect);
        let (Some(c), Some(edge)) = (to_screen(center), to_screen(center + tangent * eps)) else {
            return;
        };
        let start_px = c.distance(edge).max(2.0);
        let s = settings.strength.clamp(0.0, 1.0);
        self.resize = Some(Resize {
            center,
            normal: pick.hit.normal,
            anchor: if strength {
                pointer - egui::vec2(s * STRENGTH_PX, 0.0)
            } else {
                pointer - egui::vec2(start_px, 0.0)
            },
            start_px,
            start_fraction: settings.eps_fraction,
            start_radius_px: settings.radius_px,
            strength: strength.then_some(s),
        });
    }

    fn resize_input(&mut self, ui: &egui::Ui, settings: &mut BrushSettings) {
        let Some(resize) = &self.resize else { return };
        let (confirm, cancel, pointer) = ui.input_mut(|i| {
            let confirm = i.consume_key(egui::Modifiers::NONE, egui::Key::Enter)
                || i.consume_key(egui::Modifiers::NONE, egui::Key::F)
                || i.pointer.button_pressed(PointerButton::Primary);
            let cancel = i.consume_key(egui::Modifiers::NONE, egui::Key::Escape)
                || i.pointer.button_pressed(PointerButton::Secondary);
            (confirm, cancel, i.pointer.latest_pos())
        });
        if let Some(p) = pointer {
            let px = p.distance(resize.anchor);
            if resize.strength.is_some() {
                settings.strength = (px / STRENGTH_PX).clamp(0.0, 1.0);
            } else {
                let ratio = px.max(1.0) / resize.start_px;
                let (lo, hi) = BrushSettings::EPS_FRACTION_RANGE;
                settings.eps_fraction = (resize.start_fraction * f64::from(ratio)).clamp(lo, hi);
                settings.radius_px = (resize.start_radius_px * ratio).clamp(4.0, 400.0);
            }
        }
        if cancel {
            settings.eps_fraction = resize.start_fraction;
            settings.radius_px = resize.start_radius_px;
            if let Some(s) = resize.strength {
                settings.strength = s;
            }
        }
        if confirm || cancel {
            self.resize = None;
        }
    }

    fn to_screen(&self, p: Vec3, aspect: f32, rect: Rect) -> Option<Pos2> {
        self.camera.project(p, aspect).map(|n| {
            Pos2::new(
                rect.left() + (n.x + 1.0) * 0.5 * rect.width(),
                rect.top() + (1.0 - n.y) * 0.5 * rect.height(),
            )
        })
    }

    /// Brush rings: radius ε, and fainter where the brush still moves 1% of the drag.
    fn rings_ui(
        &self,
        ui: &egui::Ui,
        settings: &BrushSettings,
        diagonal: f64,
        aspect: f32,
        rect: Rect,
        images: &[(Vec3, Vec3)],
    ) {
        let (center, normal) = match (&self.resize, self.hover.or(self.ghost_hover)) {
            (Some(r), _) => (r.center, r.normal),
            (None, Some(pick)) => (pick.hit.point, pick.hit.normal),
            (None, None) => return,
        };
        let shape = settings.shape(diagonal);
        let reach = settings
            .tool(diagonal)
            .influence_radius(FOLD_TOLERANCE)
            .unwrap_or(shape.eps()) as f32;
        let painter = ui.painter().with_clip_rect(rect);
        let orange = |alpha: u8| Color32::from_rgba_unmultiplied(255, 170, 60, alpha);
        let blue = |alpha: u8| Color32::from_rgba_unmultiplied(120, 190, 255, alpha);
        let rings = std::iter::once((center, normal, orange(255), orange(90)))
            .chain(images.iter().map(|&(c, n)| (c, n, blue(220), blue(80))));
        for (center, normal, inner, outer) in rings {
            self.ring_pair_ui(
                &painter,
                center,
                normal,
                [(shape.eps() as f32, inner), (reach, outer)],
                aspect,
                rect,
            );
        }
        if let Some(resize) = &self.resize
            && let Some(p) = ui.input(|i| i.pointer.latest_pos())
        {
            let what = if resize.strength.is_some() {
                painter.line_segment(
                    [resize.anchor, p],
                    LineStroke::new(1.0, Color32::from_rgb(255, 200, 120)),
                );
                format!("strength = {:.2}", settings.strength)
            } else {
                format!("ε = {:.4}", shape.eps())
            };
            painter.text(
                p + egui::vec2(14.0, -14.0),
                egui::Align2::LEFT_BOTTOM,
                format!("{what}  (click or Enter: keep · Esc: cancel)"),
                egui::FontId::proportional(14.0),
                Color32::from_rgb(255, 200, 120),
            );
        }
    }

    /// Two rings on the surface's tangent plane at `center`.
    fn ring_pair_ui(
        &self,
        painter: &egui::Painter,
        center: Vec3,
        normal: Vec3,
        rings: [(f32, Color32); 2],
        aspect: f32,
        rect: Rect,
    ) {
        let u = normal.any_orthonormal_vector();
        let v = normal.cross(u);
        for (radius, color) in rings {
            // a ring larger than the view can pass behind the eye: draw each run of points in
            // front of it on its own, rather than a chord across the view between the runs
            let mut run: Vec<Pos2> = Vec::new();
            for k in 0..=64 {
                let a = k as f32 / 64.0 * std::f32::consts::TAU;
                let p = center + (u * a.cos() + v * a.sin()) * radius;
                match self.to_screen(p, aspect, rect) {
                    Some(q) => run.push(q),
                    None if run.len() > 1 => {
                        let line = std::mem::take(&mut run);
                        painter.add(egui::Shape::line(line, LineStroke::new(1.5, color)));
                    }
                    None => run.clear(),
                }
            }
            if run.len() > 1 {
                painter.add(egui::Shape::line(run, LineStroke::new(1.5, color)));
            }
        }
    }

    /// Queues what changed since the last frame for the GPU (a frame can call this twice,
    /// see [`Self::render_early`]; `upload_ms` times the call that had something to do).
    /// Back faces are dropped for this frame's eye whenever it moved, or every vertex may
    /// have; a stroke's press adds the triangles around what it may move as touched draws,
    /// and the full layout that takes them in runs on a worker once the strokes settle.
    fn push_uploads(&mut self, session: &Session) {
        let key = FacingKey {
            eye: self.camera.eye(),
            wireframe: self.options.wireframe,
        };
        let landed = self.landed_layout();
        if self.pending == Pending::Nothing
            && !self.relayout
            && !self.touch_stroke
            && !self.touched_stale
            && self.facing_for == Some(key)
            && landed.is_none()
        {
            self.start_layout(session);
            return;
        }
        let start = Instant::now();
        let from_drag = matches!(self.pending, Pending::Runs(_));
        let g = &session.document.geometry;
        // a drag's runs lie in the touched draws (or the layout's two-sided ones), so the
        // dropped back faces stay (no culling pass, no index upload per frame); so do they
        // after a stroke's end, whose far field moves every vertex by a few ulps, far less
        // than turns a face by EDGE_ON, until the layout on the worker lands
        if matches!(self.pending, Pending::Mesh | Pending::AllVertices) {
            self.facing_for = None;
        }
        let mut touched_changed = std::mem::take(&mut self.touched_stale);
        let upload = match std::mem::replace(&mut self.pending, Pending::Nothing) {
            Pending::Nothing => None,
            Pending::Mesh => {
                self.order = Arc::new(TriangleOrder::new(
                    &g.world_positions,
                    &g.world_triangles,
                    &g.triangle_surface,
                ));
                self.relayout = false;
                self.forget_touched();
                // the new mesh on the GPU has no touched draws
                self.touched_uploaded = false;
                let data = MeshData::new(g, &self.order).textured(g, &session.document.appearance);
                self.layout = Arc::new((data.triangles.clone(), data.draws.clone()));
                self.layout_for_stroke = None;
                self.edges = Arc::new(data.edges.clone());
                self.rest = data.rest.clone();
                self.max_displacement = max_distance(&g.world_positions, &self.rest);
                Some(MeshUpload::Full(data))
            }
            Pending::AllVertices => {
                self.max_displacement = max_distance(&g.world_positions, &self.rest);
                Some(MeshUpload::runs(
                    g,
                    std::slice::from_ref(&(0..g.world_positions.len() as u32)),
                ))
            }
            Pending::Runs(runs) => {
                for r in &runs {
                    let r = r.start as usize..r.end as usize;
                    if let (Some(p), Some(q)) = (g.world_positions.get(r.clone()), self.rest.get(r))
                    {
                        self.max_displacement = self.max_displacement.max(max_distance(p, q));
                    }
                }
                Some(MeshUpload::runs(g, &runs))
            }
        };
        if let Some(upload) = upload {
            self.uploads.push(upload);
        }
        let laid_out = self.order.len() == g.world_triangles.len();
        if std::mem::take(&mut self.relayout) && laid_out {
            // the stroke in progress, if any, is in the layout's two-sided draws
            self.layout = Arc::new(self.order.layout(&self.touched(session)));
            self.layout_for_stroke = session.stroke().map(|s| s.generation());
            self.facing_for = None;
            self.touch_stroke = false;
            self.forget_touched();
            touched_changed = true;
        } else if let Some((relaid, strokes)) = landed {
            self.layout = relaid.layout;
            self.touched_since.laid_out_up_to(strokes);
            // its front faces, if they are for this frame's eye
            self.precomputed = Some(relaid.front);
            self.facing_for = None;
            touched_changed = true;
        }
        if std::mem::take(&mut self.touch_stroke)
            && laid_out
            && let Some(stroke) = session.stroke()
        {
            self.touched_since
                .set(self.strokes, stroke.world_triangles(g));
            self.layout_for_stroke = Some(stroke.generation());
            touched_changed = true;
        }
        if self.facing_for != Some(key) && self.layout.0.len() == g.world_triangles.len() {
            let front = match self.precomputed.take() {
                Some(f)
                    if f.request.key() == key && Arc::ptr_eq(&f.request.layout, &self.layout) =>
                {
                    f
                }
                _ => self.facing_request().run(&g.world_positions, true),
            };
            self.uploads
                .push(MeshUpload::Triangles(front.triangles, front.draws));
            if let Some(edges) = front.edges {
                self.uploads.push(MeshUpload::Edges(edges));
            }
            self.on_kept = front.on_kept;
            self.facing_for = Some(key);
            // the touched draws' edges are those the new edge list lacks
            touched_changed |= !self.touched_since.is_empty();
        }
        if touched_changed {
            self.upload_touched(g);
        }
        self.start_layout(session);
        if from_drag {
            self.upload_ms = start.elapsed().as_secs_f64() * 1e3;
        }
    }

    /// Queues the touched draws as they are now (none, once a layout took them in).
    fn upload_touched(&mut self, g: &Geometry) {
        if self.touched_since.is_empty() {
            if std::mem::take(&mut self.touched_uploaded) {
                self.uploads
                    .push(MeshUpload::Touched(TouchedDraws::default()));
            }
            return;
        }
        let on_kept = self.on_kept.as_deref().filter(|_| self.options.wireframe);
        let draws = self.touched_since.draws(&self.order, g, on_kept);
        self.uploads.push(MeshUpload::Touched(draws));
        self.touched_uploaded = true;
    }

    /// No stroke is touched any more (a new mesh, or a layout here that took them all in),
    /// and a layout on the worker is stale (dropped, it stops).
    fn forget_touched(&mut self) {
        self.touched_since.clear();
        self.layout_epoch += 1;
        self.layout_worker = None;
    }

    /// Something is about to move vertices (a stroke's press, an undo or redo): a layout on
    /// its worker stops and lets go of the world positions first, so that the write need not
    /// copy them. Its touched strokes stay touched; the next settled moment lays out again.
    pub fn let_go_of_positions(&mut self) {
        if let Some(worker) = self.layout_worker.take() {
            worker.let_go();
        }
    }

    /// The layout from the worker and the strokes it took in, once it is done, unless it is
    /// stale (see [`Self::layout_epoch`]).
    fn landed_layout(&mut self) -> Option<(Relaid, u64)> {
        if !self
            .layout_worker
            .as_ref()
            .is_some_and(LayoutWorker::is_finished)
        {
            return None;
        }
        let worker = self.layout_worker.take()?;
        let (strokes, epoch) = (worker.strokes, worker.epoch);
        let relaid = worker.wait()?;
        let fits = relaid.layout.0.len() == self.order.len();
        (epoch == self.layout_epoch && fits).then_some((relaid, strokes))
    }

    /// Starts the full layout that takes the touched strokes in on its worker, once they
    /// settled (no stroke in progress, no end or undo pending) and none is running. The
    /// worker reads the geometry's world positions as they are (shared, not copied), so that
    /// the next stroke need not wait; the press lets it go ([`Self::let_go_of_positions`]).
    fn start_layout(&mut self, session: &Session) {
        let g = &session.document.geometry;
        let idle = session.stroke().is_none() && !session.is_busy();
        if self.layout_worker.is_some()
            || self.relayout
            || self.pending != Pending::Nothing
            || self.order.len() != g.world_triangles.len()
            || self.touched_since.is_empty()
            || !idle
        {
            return;
        }
        let input = LayoutInput {
            order: Arc::clone(&self.order),
            positions: Arc::clone(&g.world_positions),
            rest: self.rest.clone(),
            max_displacement: self.max_displacement,
            eye: self.camera.eye(),
            edges: self.options.wireframe.then(|| Arc::clone(&self.edges)),
        };
        self.layout_worker = LayoutWorker::spawn(input, self.strokes, self.layout_epoch);
        if self.layout_worker.is_none() {
            // no thread: the next frame lays out here
            self.relayout = true;
        }
    }

    /// Whether a layout runs on its worker (the window repaints until it lands).
    pub fn is_laying_out(&self) -> bool {
        self.layout_worker.is_some()
    }

    /// Per world vertex: whether its triangles are drawn two-sided. That is, it may sit in a
    /// fold (the stroke in progress may move it by more than [`FOLD_TOLERANCE`] of its drag,
    /// or it has moved from where it was loaded by more than that fraction of the largest
    /// move so far), or the stroke's updates may rewrite it at all: then no culled draw moves
    /// during the stroke, and the back faces dropped at its start stay right.
    fn touched(&self, session: &Session) -> Vec<bool> {
        let g = &session.document.geometry;
        let mut touched = moved_from_rest(
            &g.world_positions,
            &self.rest,
            self.max_displacement,
            FOLD_TOLERANCE as f32,
        );
        let stroke_runs = session.stroke().map(|s| s.world_runs()).unwrap_or_default();
        for run in session
            .stroke_fold_runs()
            .unwrap_or_default()
            .iter()
            .chain(stroke_runs)
        {
            let r = run.start as usize..(run.end as usize).min(touched.len());
            touched[r].fill(true);
        }
        touched
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::session::octahedron;

    /// The triangles of the last triangle upload queued.
    fn uploaded_triangles(v: &Viewport) -> Option<Vec<[u32; 3]>> {
        v.uploads.take().into_iter().rev().find_map(|u| match u {
            MeshUpload::Triangles(t, _) => Some(t),
            _ => None,
        })
    }

    fn front_faces(session: &Session, eye: Vec3) -> Vec<[u32; 3]> {
        let g = &session.document.geometry;
        g.world_triangles
            .iter()
            .copied()
            .filter(|&t| !facing::is_back_facing(&g.world_positions, t, eye))
            .collect()
    }

    fn sorted(mut t: Vec<[u32; 3]>) -> Vec<[u32; 3]> {
        t.iter_mut().for_each(|t| {
            let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            t.rotate_left(k);
        });
        t.sort_unstable();
        t
    }

    #[test]
    fn the_uploaded_triangles_are_the_front_faces_of_this_frames_eye() {
        let session = octahedron();
        let mut v = Viewport::default();
        v.new_mesh(&session);
        v.push_uploads(&session);
        let seen = uploaded_triangles(&v).expect("a new mesh uploads its triangles");
        let eye = v.camera.eye();
        assert_eq!(sorted(seen.clone()), sorted(front_faces(&session, eye)));
        assert!(seen.len() < 8, "some of the octahedron faces away");
        // nothing moved: nothing to upload
        v.push_uploads(&session);
        assert!(uploaded_triangles(&v).is_none());
        // the camera moved: the faces towards the new eye
        v.camera.orbit(Vec2::new(2.0, 0.4));
        v.push_uploads(&session);
        let seen = uploaded_triangles(&v).expect("a new eye, new triangles");
        assert_eq!(sorted(seen), sorted(front_faces(&session, v.camera.eye())));
        // the wireframe switched on: the edges of those faces go up with them
        v.options.wireframe = true;
        v.push_uploads(&session);
        let queued = v.uploads.take();
        let (triangles, edges) = match queued.as_slice() {
            [MeshUpload::Triangles(t, _), MeshUpload::Edges(e)] => (t.clone(), e.clone()),
            _ => panic!("expected triangles, then edges"),
        };
        let g = &session.document.geometry;
        let all = crate::render::mesh::unique_edges(&g.world_triangles);
        assert_eq!(
            edges,
            facing::edges_on(g.world_positions.len(), &triangles, &all, true)
        );
        assert!(!edges.is_empty() && edges.len() < all.len());
    }

    #[test]
    fn faces_dropped_elsewhere_are_used_only_for_the_same_eye_and_layout() {
        let session = octahedron();
        let mut v = Viewport::default();
        v.new_mesh(&session);
        v.push_uploads(&session);
        v.uploads.take();
        let positions = &session.document.geometry.world_positions;
        // as if the drag thread had dropped them for another eye: not used
        let mut stale = v.facing_request();
        stale.eye = -stale.eye;
        let stale = stale.run(positions, false);
        v.pending.add(Pending::AllVertices);
        v.precomputed = Some(stale);
        v.push_uploads(&session);
        let seen = uploaded_triangles(&v).expect("vertices moved: new triangles");
        assert_eq!(sorted(seen), sorted(front_faces(&session, v.camera.eye())));
        // for this eye and layout: used as they are
        let mut fresh = v.facing_request().run(positions, false);
        fresh.triangles.truncate(1); // marked, to tell it from a fresh computation
        v.pending.add(Pending::AllVertices);
        v.precomputed = Some(fresh);
        v.push_uploads(&session);
        assert_eq!(uploaded_triangles(&v).map(|t| t.len()), Some(1));
        // a layout laid anew in between (a stroke began): not used
        let mut old = v.facing_request().run(positions, false);
        old.triangles.truncate(1);
        v.pending.add(Pending::AllVertices);
        v.relayout = true;
        v.precomputed = Some(old);
        v.push_uploads(&session);
        let seen = uploaded_triangles(&v).expect("a new layout, new triangles");
        assert_eq!(sorted(seen), sorted(front_faces(&session, v.camera.eye())));
    }

    /// What the GPU holds after the uploads queued so far: the index data's triangles and
    /// edges, and the touched draws' (see [`TouchedDraws`]).
    #[derive(Default)]
    struct Drawn {
        triangles: Vec<[u32; 3]>,
        edges: Vec<[u32; 2]>,
        touched: TouchedDraws,
        /// Index data uploaded since the last look.
        index_uploads: usize,
    }

    impl Drawn {
        fn take(&mut self, v: &Viewport) {
            self.index_uploads = 0;
            for upload in v.uploads.take() {
                match upload {
                    MeshUpload::Full(data) => {
                        (self.triangles, self.edges) = (data.triangles, data.edges);
                        self.touched = TouchedDraws::default();
                        self.index_uploads += 1;
                    }
                    MeshUpload::Triangles(t, _) => {
                        self.triangles = t;
                        self.index_uploads += 1;
                    }
                    MeshUpload::Edges(e) => self.edges = e,
                    MeshUpload::Touched(t) => self.touched = t,
                    _ => {}
                }
            }
        }

        /// Every triangle drawn, by its corners (sorted: the layout may flip a winding).
        fn all_triangles(&self) -> std::collections::BTreeSet<[u32; 3]> {
            let corners = |mut t: [u32; 3]| {
                t.sort_unstable();
                t
            };
            self.triangles
                .iter()
                .chain(&self.touched.triangles)
                .map(|&t| corners(t))
                .collect()
        }
    }

    /// Spot in a viewport whose first uploads are taken, and a vertex to press at.
    fn spot_on_screen(wireframe: bool) -> (Session, Viewport, Drawn, Vec3) {
        let session = Session::new(crate::document::builtin::spot().expect("built in"));
        let mut v = Viewport::default();
        v.options.wireframe = wireframe;
        v.new_mesh(&session);
        let mut drawn = Drawn::default();
        v.push_uploads(&session);
        drawn.take(&v);
        let at = session.document.geometry.world_positions[1000];
        (session, v, drawn, at)
    }

    /// A grab on Spot begun in the view, as its gestures begin one.
    fn begin_grab(session: &mut Session, v: &mut Viewport, at: Vec3) {
        use crate::document::field::{Integrator, Tool};
        use kelvinlets::{BrushShape, Falloff, Material};
        let shape = BrushShape::new(0.08, Material::default(), Falloff::default()).unwrap();
        let mut tool = Tool::grab(shape);
        tool.integrator = Integrator::Linear;
        session.begin_tool_stroke(at, Some(0), tool, &[]).unwrap();
        v.stroke_begun(session);
    }

    /// Checks what is drawn against what it must be, found independently: every triangle
    /// with a corner the stroke may move is in a two-sided draw, every front face is drawn,
    /// and (with the wireframe) every edge of every drawn triangle once.
    fn check_drawn(session: &Session, v: &Viewport, drawn: &Drawn, when: &str) {
        let g = &session.document.geometry;
        let stroke = session.stroke().expect("a stroke in progress");
        let mut may_move = vec![false; g.world_positions.len()];
        for r in stroke.world_runs().iter().chain(stroke.fold_runs()) {
            may_move[r.start as usize..r.end as usize].fill(true);
        }
        let moves = |t: &[u32; 3]| t.iter().any(|&x| may_move[x as usize]);
        let touched = Drawn {
            triangles: drawn.touched.triangles.clone(),
            ..Drawn::default()
        }
        .all_triangles();
        let corners = |t: [u32; 3]| {
            Drawn {
                triangles: vec![t],
                ..Drawn::default()
            }
            .all_triangles()
        };
        let mut movable = 0;
        for &t in g.world_triangles.iter().filter(|t| moves(t)) {
            movable += 1;
            assert!(
                touched.is_superset(&corners(t)),
                "{when}: {t:?} not two-sided"
            );
        }
        assert!(
            movable > 100,
            "{when}: the stroke moves {movable} triangles"
        );
        assert!(
            drawn.touched.draws.iter().all(|d| !d.culled),
            "{when}: touched draws are two-sided"
        );
        let all = drawn.all_triangles();
        for t in front_faces(session, v.camera.eye()) {
            assert!(
                all.is_superset(&corners(t)),
                "{when}: front face {t:?} missing"
            );
        }
        if v.options.wireframe {
            let mut edges = [drawn.edges.clone(), drawn.touched.edges.clone()].concat();
            edges.sort_unstable();
            assert!(
                edges.windows(2).all(|w| w[0] != w[1]),
                "{when}: an edge drawn twice"
            );
            let needed =
                crate::render::mesh::unique_edges(&all.iter().copied().collect::<Vec<_>>());
            for e in needed {
                assert!(
                    edges.binary_search(&e).is_ok(),
                    "{when}: edge {e:?} missing"
                );
            }
        }
    }

    /// A stroke's press draws the triangles around what it may move two-sided beside the
    /// index data, which stays as it was (no layout of the mesh, no index upload, no culling
    /// pass per frame); the picture stays whole as the drag turns them, and once the stroke
    /// settled, the layout from the worker equals a fresh full layout.
    #[test]
    fn a_press_adds_touched_draws_and_the_layout_catches_up_after_the_stroke() {
        for wireframe in [false, true] {
            let (mut session, mut v, mut drawn, at) = spot_on_screen(wireframe);
            begin_grab(&mut session, &mut v, at);
            v.push_uploads(&session);
            drawn.take(&v);
            assert_eq!(drawn.index_uploads, 0, "the press uploads no index data");
            check_drawn(&session, &v, &drawn, "at the press");
            for k in 1..=4 {
                assert!(v.drag_facing_request(&session).is_none(), "frame {k}");
                // far enough to turn the grabbed faces over
                session.drag(Vec3::new(0.0, 0.06 * k as f32, 0.03)).unwrap();
                v.drag_applied(&session, true, 1e-3, None);
                v.push_uploads(&session);
                drawn.take(&v);
                assert_eq!(drawn.index_uploads, 0, "frame {k} uploaded index data");
                check_drawn(&session, &v, &drawn, &format!("frame {k}"));
            }
            assert!(session.document.geometry.world_positions[1000].distance(at) > 0.1);
            // the end settles on this thread here; the layout goes to the worker
            let end = session.end_stroke().expect("a stroke");
            v.stroke_ended(&end);
            v.push_uploads(&session);
            drawn.take(&v);
            assert_eq!(drawn.index_uploads, 0, "the end waits for no layout");
            assert!(v.is_laying_out());
            until_laid_out(&session, &mut v);
            drawn.take(&v);
            assert_eq!(drawn.index_uploads, 1, "the layout landed");
            assert!(drawn.touched.triangles.is_empty(), "the touched draws went");
            let g = &session.document.geometry;
            assert!(*v.layout == fresh_layout(&session, &v), "a fresh layout");
            let front = v.facing_request().run(&g.world_positions, false);
            assert!(front.triangles == drawn.triangles);
            if wireframe {
                assert_eq!(front.edges.as_ref(), Some(&drawn.edges));
            }
            assert!(
                v.layout.1.iter().any(|d| !d.culled),
                "the sculpted triangles stay two-sided"
            );
        }
    }

    /// A stroke pressed while the layout of the last one is still on its worker stops that
    /// worker, which lets go of the geometry's positions, so that the stroke's updates write
    /// them in place (no copy); both strokes stay in the touched draws until the layout that
    /// lands once the second settled takes them in. An undo meanwhile makes a layout stale.
    #[test]
    fn a_press_mid_layout_lets_the_worker_go_and_both_strokes_stay_touched() {
        let (mut session, mut v, mut drawn, at) = spot_on_screen(false);
        begin_grab(&mut session, &mut v, at);
        v.push_uploads(&session);
        drawn.take(&v);
        let first_touched = drawn.touched.triangles.clone();
        assert!(!first_touched.is_empty());
        session.drag(Vec3::new(0.0, 0.05, 0.0)).unwrap();
        v.drag_applied(&session, true, 1e-3, None);
        let end = session.end_stroke().expect("a stroke");
        v.stroke_ended(&end);
        v.push_uploads(&session);
        assert!(v.is_laying_out(), "the layout went to its worker");
        let positions = Arc::as_ptr(&session.document.geometry.world_positions);
        // the next stroke, elsewhere, pressed before the layout lands
        let elsewhere = session.document.geometry.world_positions[20_000];
        begin_grab(&mut session, &mut v, elsewhere);
        assert!(!v.is_laying_out(), "the press stopped the layout");
        assert_eq!(
            Arc::strong_count(&session.document.geometry.world_positions),
            1,
            "the worker let go of the positions"
        );
        v.push_uploads(&session);
        drawn.take(&v);
        assert_eq!(drawn.index_uploads, 0, "the press uploads no index data");
        check_drawn(&session, &v, &drawn, "second press");
        session.drag(Vec3::new(0.05, 0.0, 0.0)).unwrap();
        v.drag_applied(&session, true, 1e-3, None);
        v.push_uploads(&session);
        drawn.take(&v);
        assert_eq!(
            Arc::as_ptr(&session.document.geometry.world_positions),
            positions,
            "the stroke moved the positions in place"
        );
        assert!(
            !v.is_laying_out(),
            "no layout while a stroke is in progress"
        );
        check_drawn(&session, &v, &drawn, "second stroke");
        // the first stroke's triangles are still drawn two-sided beside the index data
        let two_sided: std::collections::HashSet<[u32; 3]> =
            drawn.touched.triangles.iter().copied().collect();
        assert!(
            first_touched.iter().all(|t| two_sided.contains(t)),
            "the first stroke's triangles stay touched"
        );
        let end = session.end_stroke().expect("a stroke");
        v.stroke_ended(&end);
        until_laid_out(&session, &mut v);
        drawn.take(&v);
        assert_eq!(drawn.index_uploads, 1, "the layout of both strokes landed");
        assert!(drawn.touched.triangles.is_empty(), "the touched draws went");
        assert!(*v.layout == fresh_layout(&session, &v), "a fresh layout");
        // a layout started, then an undo (the window lets the worker go first): what it lays
        // out is stale, and the undo writes the positions in place
        begin_grab(&mut session, &mut v, at);
        v.push_uploads(&session);
        session.drag(Vec3::new(0.0, 0.0, 0.05)).unwrap();
        v.drag_applied(&session, true, 1e-3, None);
        let end = session.end_stroke().expect("a stroke");
        v.stroke_ended(&end);
        v.push_uploads(&session);
        assert!(v.is_laying_out());
        v.let_go_of_positions();
        session.undo();
        v.vertices_changed();
        v.push_uploads(&session);
        drawn.take(&v);
        assert_eq!(
            Arc::as_ptr(&session.document.geometry.world_positions),
            positions,
            "the undo moved the positions in place"
        );
        assert!(!v.is_laying_out() && drawn.touched.triangles.is_empty());
        let g = &session.document.geometry;
        assert!(*v.layout == v.order.layout(&v.touched(&session)));
        let front = v.facing_request().run(&g.world_positions, false);
        assert!(front.triangles == drawn.triangles);
    }

    /// The layout the worker makes of the positions as they are now: the triangles of every
    /// vertex moved from rest by the fold tolerance two-sided.
    fn fresh_layout(session: &Session, v: &Viewport) -> Layout {
        let g = &session.document.geometry;
        let touched = moved_from_rest(
            &g.world_positions,
            &v.rest,
            v.max_displacement,
            FOLD_TOLERANCE as f32,
        );
        v.order.layout(&touched)
    }

    /// Polls the layout worker until its layout lands (a minute at most).
    fn until_laid_out(session: &Session, v: &mut Viewport) {
        let waited = Instant::now();
        v.push_uploads(session);
        while v.is_laying_out() {
            assert!(waited.elapsed().as_secs() < 60, "the layout never landed");
            std::thread::sleep(std::time::Duration::from_millis(5));
            v.push_uploads(session);
        }
    }

    /// An undo and a redo on their worker, settled as the window settles them: no layout on
    /// the UI thread (no index upload), the triangles around what each moved far drawn
    /// two-sided, every triangle that faces the eye drawn (found from the positions, not from
    /// the layout); then the layout on the worker takes them in.
    #[test]
    fn an_undo_or_redo_draws_what_it_moved_two_sided_until_the_worker_lays_out() {
        use crate::document::field::{Integrator, Tool};
        use kelvinlets::{BrushShape, Falloff, Material};
        let (mut session, mut v, mut drawn, at) = spot_on_screen(false);
        // a brush small enough that its step moves less than a quarter of Spot
        let shape = BrushShape::new(0.03, Material::default(), Falloff::default()).unwrap();
        let mut tool = Tool::grab(shape);
        tool.integrator = Integrator::Linear;
        session.begin_tool_stroke(at, Some(0), tool, &[]).unwrap();
        v.stroke_begun(&session);
        v.push_uploads(&session);
        session.drag(Vec3::new(0.0, 0.08, 0.02)).unwrap();
        v.drag_applied(&session, true, 1e-3, None);
        let end = session.end_stroke().expect("a stroke");
        v.stroke_ended(&end);
        until_laid_out(&session, &mut v);
        drawn.take(&v);
        assert!(drawn.touched.triangles.is_empty());
        let key = |t: &[u32; 3]| {
            let mut k = *t;
            k.sort_unstable();
            k
        };
        for undo in [true, false] {
            v.let_go_of_positions();
            assert!(if undo {
                session.release_undo()
            } else {
                session.release_redo()
            });
            while session.is_busy() {
                session.poll_pending();
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            v.runs_changed(session.take_settled_runs());
            let turns = session.take_settled_turns();
            let far = turns.far.expect("a step that moved a few vertices far");
            assert!(!far.is_empty());
            v.steps_moved(&session, &far);
            v.push_uploads(&session);
            drawn.take(&v);
            assert_eq!(drawn.index_uploads, 0, "undo {undo}: no layout here");
            let g = &session.document.geometry;
            let two_sided: std::collections::HashSet<[u32; 3]> =
                drawn.touched.triangles.iter().map(key).collect();
            let in_far = |x: u32| far.iter().any(|r| r.contains(&x));
            let indexed: std::collections::HashSet<[u32; 3]> =
                drawn.triangles.iter().map(key).collect();
            for t in g.world_triangles.iter() {
                if t.iter().any(|&x| in_far(x)) {
                    assert!(two_sided.contains(&key(t)), "undo {undo}: {t:?} two-sided");
                }
            }
            // every triangle that faces the eye is drawn, and every one seen from behind
            // within half the edge-on margin (the index data's back faces were dropped before
            // the step, which moved these by ulps: far less than that half)
            let eye = v.camera.eye();
            let seen = |t: &[u32; 3]| {
                let [a, b, c] = t.map(|x| g.world_positions[x as usize]);
                let (normal, to) = ((b - a).cross(c - a), a - eye);
                normal.dot(to) <= 0.5 * facing::EDGE_ON * normal.length() * to.length()
            };
            let missing: Vec<[u32; 3]> = g
                .world_triangles
                .iter()
                .filter(|t| seen(t) && !indexed.contains(&key(t)) && !two_sided.contains(&key(t)))
                .copied()
                .collect();
            assert!(
                missing.is_empty(),
                "undo {undo}: front faces {missing:?} missing"
            );
            until_laid_out(&session, &mut v);
            drawn.take(&v);
            assert_eq!(
                drawn.index_uploads, 1,
                "undo {undo}: the worker's layout landed"
            );
            assert!(drawn.touched.triangles.is_empty());
            assert!(
                *v.layout == fresh_layout(&session, &v),
                "undo {undo}: a fresh layout"
            );
        }
    }

    #[test]
    fn a_stroke_that_left_every_vertex_behind_gets_a_hint() {
        let end = |f| StrokeEnd {
            largest_move_fraction: f,
            changed_runs: Vec::new(),
            carried: Vec::new(),
            unpaired: None,
        };
        let hint = small_brush_hint(end(Some(0.031)), 0.158_2).expect("a hint");
        assert!(
            hint.contains("3% of the drag") && hint.contains("ε = 0.1582"),
            "{hint}"
        );
        assert_eq!(small_brush_hint(end(Some(0.6)), 0.1), None, "it followed");
        assert_eq!(small_brush_hint(end(None), 0.1), None, "it never moved");
    }
}
