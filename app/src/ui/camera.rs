//! An orbit camera as Blender users expect it: orbit about a target, pan, zoom towards the
//! cursor, frame the mesh. Pure math, no egui: tested on its own.

use glam::{Mat4, Vec2, Vec3};

/// Orbit camera (right-handed, Y up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// The point orbited about.
    pub target: Vec3,
    /// Distance from the target to the eye.
    pub distance: f32,
    /// Rotation about the world Y axis, radians.
    pub yaw: f32,
    /// Elevation, radians, kept inside (−π/2, π/2).
    pub pitch: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: Vec3::ZERO,
            distance: 3.0,
            yaw: 0.6,
            pitch: 0.3,
            fov_y: 40f32.to_radians(),
        }
    }
}

/// A ray in world space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start.
    pub origin: Vec3,
    /// Unit direction.
    pub direction: Vec3,
}

impl OrbitCamera {
    /// Unit vector from the target to the eye.
    pub fn backward(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vec3::new(cp * sy, sp, cp * cy)
    }

    /// The view's up direction on screen, in world space (unit, perpendicular to
    /// [`Self::backward`]).
    pub fn up(&self) -> Vec3 {
        let forward = -self.backward();
        let side = forward.cross(Vec3::Y).normalize_or_zero();
        side.cross(forward).normalize_or(Vec3::Y)
    }

    /// The eye position.
    pub fn eye(&self) -> Vec3 {
        self.target + self.backward() * self.distance
    }

    /// World → view.
    pub fn view_from_world(&self) -> Mat4 {
        let eye = self.eye();
        let forward = (self.target - eye).normalize_or_zero();
        let side = forward.cross(Vec3::Y).normalize_or_zero();
        let up = side.cross(forward);
        Mat4::from_cols(
            side.extend(0.0).with_w(0.0),
            up.extend(0.0),
            (-forward).extend(0.0),
            Vec3::ZERO.extend(1.0),
        )
        .transpose()
            * Mat4::from_translation(-eye)
    }

    fn planes(&self) -> (f32, f32) {
        (self.distance * 1e-3, self.distance * 1e3)
    }

    /// View → clip for a viewport of `aspect` = width / height (wgpu depth 0..1).
    pub fn clip_from_view(&self, aspect: f32) -> Mat4 {
        // right-handed, depth 0..1 (wgpu)
        let (near, far) = self.planes();
        let f = 1.0 / (self.fov_y * 0.5).tan();
        let depth = far / (near - far);
        Mat4::from_cols(
            glam::Vec4::new(f / aspect.max(1e-3), 0.0, 0.0, 0.0),
            glam::Vec4::new(0.0, f, 0.0, 0.0),
            glam::Vec4::new(0.0, 0.0, depth, -1.0),
            glam::Vec4::new(0.0, 0.0, near * depth, 0.0),
        )
    }

    /// World → clip.
    pub fn clip_from_world(&self, aspect: f32) -> Mat4 {
        self.clip_from_view(aspect) * self.view_from_world()
    }

    /// The ray through a point given in normalised device coordinates (x, y ∈ [−1, 1], y up).
    pub fn ray(&self, ndc: Vec2, aspect: f32) -> Ray {
        // straight from the camera basis: an inverse projection loses digits at the near plane
        let forward = -self.backward();
        let side = forward.cross(Vec3::Y).normalize_or_zero();
        let up = side.cross(forward);
        let half = (self.fov_y * 0.5).tan();
        Ray {
            origin: self.eye(),
            direction: (forward + side * (ndc.x * half * aspect) + up * (ndc.y * half))
                .normalize_or_zero(),
        }
    }

    /// Projects a world point to NDC (x, y) and depth; `None` behind the eye.
    pub fn project(&self, p: Vec3, aspect: f32) -> Option<Vec3> {
        let clip = self.clip_from_world(aspect) * p.extend(1.0);
        (clip.w > 0.0).then(|| clip.truncate() / clip.w)
    }

    /// Turns by a drag of `delta` radians (x: yaw, y: pitch).
    pub fn orbit(&mut self, delta: Vec2) {
        self.yaw -= delta.x;
        self.pitch = (self.pitch + delta.y).clamp(-1.55, 1.55);
    }

    /// Moves the target in the view plane by a drag of `delta` in NDC units.
    pub fn pan(&mut self, delta: Vec2, aspect: f32) {
        let half_h = (self.fov_y * 0.5).tan() * self.distance;
        let right = Vec3::Y.cross(self.backward()).normalize_or_zero();
        let up = self.backward().cross(right);
        self.target -= right * delta.x * half_h * aspect + up * delta.y * half_h;
    }

    /// Zooms by `factor` (< 1 closer) towards the point under `ndc`: `surface`, the point of
    /// the mesh there when the cursor is over it, else the point at the target's depth. That
    /// point stays under the cursor and the eye's distance to it scales by `factor`, so zooming
    /// in on the surface slows as it nears it and never passes through it. It stops
    /// `closest` from that point (where `f32` eye positions would run out of digits).
    pub fn zoom_towards(
        &mut self,
        factor: f32,
        ndc: Vec2,
        aspect: f32,
        surface: Option<Vec3>,
        closest: f32,
    ) {
        let ray = self.ray(ndc, aspect);
        let focus = surface.unwrap_or_else(|| {
            let depth = (self.target - ray.origin).dot(-self.backward());
            let cos = ray.direction.dot(-self.backward()).max(1e-3);
            ray.origin + ray.direction * (depth / cos)
        });
        let away = focus.distance(ray.origin);
        let factor = factor.clamp(0.05, 20.0);
        let factor = if factor < 1.0 && away > 0.0 {
            factor.max((closest / away).min(1.0))
        } else {
            factor
        };
        // eye and target both move towards the focus by the same factor: the view direction
        // is kept, and the eye–focus distance scales by `factor`
        self.target = focus + (self.target - focus) * factor;
        self.distance *= factor;
    }

    /// The default view direction, looking at the same target from the same distance.
    pub fn reset_orientation(&mut self) {
        let default = Self::default();
        self.yaw = default.yaw;
        self.pitch = default.pitch;
    }

    /// Frames a bounding box so all of it is in view.
    pub fn frame(&mut self, lo: Vec3, hi: Vec3) {
        self.target = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-6);
        self.distance = radius / (self.fov_y * 0.5).sin() * 1.1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_centre_ray_points_at_the_target() {
        let cam = OrbitCamera::default();
        let ray = cam.ray(Vec2::ZERO, 1.5);
        let to_target = (cam.target - ray.origin).normalize();
        assert!(ray.direction.dot(to_target) > 0.99999);
    }

    #[test]
    fn project_inverts_ray() {
        let cam = OrbitCamera::default();
        let p = Vec3::new(0.3, -0.2, 0.1);
        let ndc = cam.project(p, 1.3).unwrap();
        let ray = cam.ray(ndc.truncate(), 1.3);
        let along = (p - ray.origin).dot(ray.direction);
        assert!((ray.origin + ray.direction * along - p).length() < 1e-4);
    }

    #[test]
    fn zoom_keeps_the_point_under_the_cursor() {
        let mut cam = OrbitCamera::default();
        let ndc = Vec2::new(0.4, -0.3);
        let before = cam.ray(ndc, 1.0);
        let depth = (cam.target - before.origin).dot(-cam.backward())
            / before.direction.dot(-cam.backward());
        let focus = before.origin + before.direction * depth;
        cam.zoom_towards(0.5, ndc, 1.0, None, 0.0);
        let after = cam.project(focus, 1.0).unwrap();
        assert!((after.truncate() - ndc).length() < 1e-4, "{after}");
    }

    /// Zooming in on a surface point in front of the target: however many wheel steps, the
    /// eye stays in front of it (zooming about the target's depth would pass through it).
    #[test]
    fn zoom_on_the_surface_never_passes_it() {
        let mut cam = OrbitCamera::default();
        let ndc = Vec2::new(0.2, 0.1);
        let ray = cam.ray(ndc, 1.0);
        let surface = ray.origin + ray.direction * 1.2; // nearer than the target (3.0)
        let closest = 1e-3;
        for _ in 0..200 {
            cam.zoom_towards(0.8, ndc, 1.0, Some(surface), closest);
            let ahead = (surface - cam.eye()).dot(-cam.backward());
            assert!(ahead > 0.0, "the eye passed the surface");
            let on_screen = cam.project(surface, 1.0).unwrap().truncate();
            assert!((on_screen - ndc).length() < 1e-3, "{on_screen}");
        }
        let left = surface.distance(cam.eye());
        assert!(
            (left - closest).abs() < 1e-5,
            "stops {closest} away, not {left}"
        );
        // in and out again: back where it was
        let mut cam = OrbitCamera::default();
        let before = cam;
        cam.zoom_towards(0.5, ndc, 1.0, Some(surface), closest);
        cam.zoom_towards(2.0, ndc, 1.0, Some(surface), closest);
        assert!((cam.eye() - before.eye()).length() < 1e-5, "{}", cam.eye());
    }

    #[test]
    fn framing_puts_the_box_in_view() {
        let mut cam = OrbitCamera::default();
        let (lo, hi) = (Vec3::new(-2.0, 0.0, -1.0), Vec3::new(4.0, 3.0, 1.0));
        cam.frame(lo, hi);
        for corner in [
            lo,
            hi,
            Vec3::new(lo.x, hi.y, lo.z),
            Vec3::new(hi.x, lo.y, hi.z),
        ] {
            let ndc = cam.project(corner, 1.0).unwrap();
            assert!(ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0, "{corner} → {ndc}");
        }
    }
}
