//! Orthographic cameras for the five fixed views and automatic framing.
//!
//! Every view is an orthonormal basis (`right`, `up`, `forward`) in the world frame
//! (+Y up, +Z toward the horse's head, +X to the horse's left). [`Frame::fit`] measures
//! the scene in that basis and picks a uniform scale (no stretching) so the scene's
//! projected bounding box, or that of the focus points when there are some, fills the
//! image less a 5% margin on every side. Depth is
//! normalised to `0.0` (nearest) ..= `1.0` (farthest) over the scene so the f32 z-buffer
//! keeps its precision whatever the model's size.

use glam::DVec3;

use super::{Scene, View};

/// Fraction of the image left empty on each side when auto-framing.
pub(super) const MARGIN: f64 = 0.05;
/// Padding added on each side of the focus points' box, as a fraction of its larger
/// extent: room for the markers' labels.
const FOCUS_PAD: f64 = 0.2;
/// Smallest extent of the focused box, as a fraction of the scene's larger extent, so
/// one or two close points still show what is around them.
const FOCUS_MIN: f64 = 0.4;

/// Camera orientation: where image right and up point in the world, and the viewing
/// direction (from the camera into the scene).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Basis {
    /// World direction that maps to image +x (rightward).
    pub right: DVec3,
    /// World direction that maps to image up (rows decrease).
    pub up: DVec3,
    /// World direction the camera looks along; larger `p.dot(forward)` is farther away.
    pub forward: DVec3,
}

impl Basis {
    /// Builds a right-handed basis from a viewing direction and an up hint.
    fn look(forward: DVec3, up_hint: DVec3) -> Basis {
        let forward = forward.normalize();
        let right = forward.cross(up_hint).normalize();
        let up = right.cross(forward);
        Basis { right, up, forward }
    }

    /// Direction from the scene toward the camera (the camera-space +z axis).
    pub fn back(&self) -> DVec3 {
        -self.forward
    }

    /// Camera-space coordinates (right, up, toward-camera) of a world direction.
    pub fn camera_dir(self, v: DVec3) -> DVec3 {
        DVec3::new(v.dot(self.right), v.dot(self.up), v.dot(self.back()))
    }
}

/// Azimuth of the three-quarter camera away from the side camera, toward the head.
pub(super) const THREE_QUARTER_YAW_DEG: f64 = 35.0;
/// Downward tilt of the three-quarter camera.
pub(super) const THREE_QUARTER_PITCH_DEG: f64 = 20.0;

/// The camera basis of a view.
///
/// * Side: camera on +X looking toward -X, up +Y; image right is -Z, so the head is on
///   the left and the horse's left flank faces the viewer.
/// * Front: camera on +Z looking toward -Z (at the face), up +Y; image right is +X.
/// * Top: camera above looking down -Y with +Z (head) toward the image top; image right
///   is -X, so the horse's left is on the image's left, as on a map.
/// * ThreeQuarter: the side camera swung 35 degrees about +Y toward the head, then raised
///   to look down 20 degrees: it sits front-left-above the horse.
/// * Right: camera on -X looking toward +X, up +Y; image right is +Z, so the head is on
///   the right and the horse's right flank faces the viewer.
pub(super) fn basis(view: View) -> Basis {
    match view {
        View::Side => Basis::look(DVec3::NEG_X, DVec3::Y),
        View::Right => Basis::look(DVec3::X, DVec3::Y),
        View::Front => Basis::look(DVec3::NEG_Z, DVec3::Y),
        View::Top => Basis::look(DVec3::NEG_Y, DVec3::Z),
        View::ThreeQuarter => {
            let yaw = THREE_QUARTER_YAW_DEG.to_radians();
            let pitch = THREE_QUARTER_PITCH_DEG.to_radians();
            let eye = DVec3::new(
                pitch.cos() * yaw.cos(),
                pitch.sin(),
                pitch.cos() * yaw.sin(),
            );
            Basis::look(-eye, DVec3::Y)
        }
    }
}

/// A fitted orthographic projection from world space to supersampled pixel space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Frame {
    /// Camera orientation.
    pub basis: Basis,
    /// Camera-space x of the image centre (metres).
    pub cx: f64,
    /// Camera-space y of the image centre (metres).
    pub cy: f64,
    /// Pixels per metre.
    pub scale: f64,
    /// Pixel x where the frame centre lands (half the image width).
    pub ox: f64,
    /// Pixel y where the frame centre lands (middle of the area below any reserved top
    /// band).
    pub oy: f64,
    /// Smallest `p.dot(forward)` in the scene (nearest depth).
    pub dmin: f64,
    /// One over the scene's depth range (0 when the scene is flat in depth).
    pub inv_drange: f64,
    /// World-space bounding box of the framed geometry (min corner).
    pub world_min: DVec3,
    /// World-space bounding box of the framed geometry (max corner).
    pub world_max: DVec3,
}

/// A point in pixel space: `x` rightward and `y` downward in pixels (pixel centres at
/// `+0.5`), `z` the normalised depth (0 nearest, 1 farthest).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct ScreenPoint {
    /// Horizontal pixel coordinate.
    pub x: f64,
    /// Vertical pixel coordinate (downward).
    pub y: f64,
    /// Normalised depth, smaller is nearer.
    pub z: f32,
}

/// Running min/max of a set of 3-vectors.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    /// Componentwise minimum so far.
    min: DVec3,
    /// Componentwise maximum so far.
    max: DVec3,
}

impl Bounds {
    /// Bounds of nothing (min above max).
    fn empty() -> Bounds {
        Bounds {
            min: DVec3::splat(f64::INFINITY),
            max: DVec3::splat(f64::NEG_INFINITY),
        }
    }
    /// Grows the bounds to include `p`.
    fn add(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    /// Whether nothing was added.
    fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }
}

/// Whether a mesh takes part in drawing (and so in framing).
pub(super) fn mesh_visible(opacity: f64) -> bool {
    opacity.is_nan() || opacity > 0.0
}

/// Calls `f` with every finite world position that will be drawn: vertices used by a
/// well-formed triangle of a visible mesh, points with a usable radius, polyline points.
fn for_each_drawn_position(scene: &Scene, mut f: impl FnMut(DVec3)) {
    for mesh in &scene.meshes {
        if !mesh_visible(mesh.opacity) {
            continue;
        }
        let n = mesh.positions.len();
        let mut used = vec![false; n];
        for tri in &mesh.triangles {
            let idx = tri.map(|i| i as usize);
            if idx.iter().all(|&i| i < n && mesh.positions[i].is_finite()) {
                for i in idx {
                    used[i] = true;
                }
            }
        }
        for (p, u) in mesh.positions.iter().zip(&used) {
            if *u {
                f(*p);
            }
        }
    }
    for p in &scene.points {
        if p.position.is_finite() && p.radius_px > 0.0 {
            f(p.position);
        }
    }
    for line in &scene.polylines {
        if line.width_px > 0.0 {
            for p in &line.points {
                if p.is_finite() {
                    f(*p);
                }
            }
        }
    }
}

impl Frame {
    /// Fits the scene into a `width` x `height` pixel image for the given view, leaving
    /// the top `top_reserved` pixels (for a caption; at most half the height) free.
    /// When `focus` holds finite points, their box (padded by [`FOCUS_PAD`], at least
    /// [`FOCUS_MIN`] of the scene across) is framed instead; depth still spans the
    /// whole scene.
    ///
    /// Returns `None` when nothing drawable is in the scene or its extent cannot be
    /// represented (for example coordinates so large that the extent overflows).
    pub fn fit(
        scene: &Scene,
        view: View,
        width: usize,
        height: usize,
        top_reserved: f64,
        focus: &[DVec3],
    ) -> Option<Frame> {
        let basis = basis(view);
        let mut cam = Bounds::empty();
        let mut world = Bounds::empty();
        for_each_drawn_position(scene, |p| {
            world.add(p);
            cam.add(DVec3::new(
                p.dot(basis.right),
                p.dot(basis.up),
                p.dot(basis.forward),
            ));
        });
        if cam.is_empty() || width == 0 || height == 0 {
            return None;
        }
        let top = if top_reserved > 0.0 {
            top_reserved.min(0.5 * height as f64)
        } else {
            0.0
        };
        let (w, h) = (width as f64, height as f64 - top);
        let usable = 1.0 - 2.0 * MARGIN;
        let (mut lo, mut hi) = (cam.min, cam.max);
        let mut shown = Bounds::empty();
        for p in focus.iter().filter(|p| p.is_finite()) {
            shown.add(DVec3::new(p.dot(basis.right), p.dot(basis.up), 0.0));
        }
        if !shown.is_empty() {
            let scene_ext = (cam.max.x - cam.min.x).max(cam.max.y - cam.min.y);
            let ext = shown.max - shown.min;
            let pad = FOCUS_PAD * ext.x.max(ext.y);
            let centre = (shown.min + shown.max) * 0.5;
            let half =
                (ext * 0.5 + DVec3::splat(pad)).max(DVec3::splat(0.5 * FOCUS_MIN * scene_ext));
            lo = DVec3::new(centre.x - half.x, centre.y - half.y, cam.min.z);
            hi = DVec3::new(centre.x + half.x, centre.y + half.y, cam.max.z);
        }
        let ext = hi - lo;
        let fit_x = if ext.x > 0.0 {
            usable * w / ext.x
        } else {
            f64::INFINITY
        };
        let fit_y = if ext.y > 0.0 {
            usable * h / ext.y
        } else {
            f64::INFINITY
        };
        let mut scale = fit_x.min(fit_y);
        if scale == f64::INFINITY {
            // A single point (or a line along the view axis): show one metre across.
            scale = usable * w.min(h);
        }
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        let drange = ext.z;
        let inv_drange = if drange.is_finite() && drange > 0.0 {
            1.0 / drange
        } else {
            0.0
        };
        let frame = Frame {
            basis,
            cx: lo.x * 0.5 + hi.x * 0.5,
            cy: lo.y * 0.5 + hi.y * 0.5,
            scale,
            ox: w * 0.5,
            oy: top + h * 0.5,
            dmin: cam.min.z,
            inv_drange,
            world_min: world.min,
            world_max: world.max,
        };
        (frame.cx.is_finite() && frame.cy.is_finite() && frame.dmin.is_finite()).then_some(frame)
    }

    /// Projects a world point to pixel space; `None` if it is not finite.
    pub fn project(&self, p: DVec3) -> Option<ScreenPoint> {
        if !p.is_finite() {
            return None;
        }
        let x = self.ox + (p.dot(self.basis.right) - self.cx) * self.scale;
        let y = self.oy - (p.dot(self.basis.up) - self.cy) * self.scale;
        let z = ((p.dot(self.basis.forward) - self.dmin) * self.inv_drange) as f32;
        (x.is_finite() && y.is_finite() && z.is_finite()).then_some(ScreenPoint { x, y, z })
    }

    /// Camera-space (right, up) coordinates in metres of a pixel-space position.
    pub fn unproject_xy(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.ox) / self.scale + self.cx,
            (self.oy - y) / self.scale + self.cy,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SceneMesh, ScenePoint};
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9
    }

    #[test]
    fn bases_are_orthonormal_and_right_handed() {
        for view in View::ALL {
            let b = basis(view);
            assert!((b.right.length() - 1.0).abs() < 1e-12, "{view}");
            assert!((b.up.length() - 1.0).abs() < 1e-12, "{view}");
            assert!(b.right.dot(b.up).abs() < 1e-12, "{view}");
            assert!(close(b.right.cross(b.up), b.back()), "{view}");
        }
    }

    #[test]
    fn view_orientations_match_the_conventions() {
        let side = basis(View::Side);
        assert!(close(side.forward, DVec3::NEG_X));
        assert!(
            close(side.right, DVec3::NEG_Z),
            "head (+Z) must be on image left"
        );
        let front = basis(View::Front);
        assert!(close(front.forward, DVec3::NEG_Z));
        assert!(close(front.right, DVec3::X));
        let top = basis(View::Top);
        assert!(close(top.up, DVec3::Z), "head must point to image top");
        assert!(close(top.right, DVec3::NEG_X));
        let tq = basis(View::ThreeQuarter);
        // Camera sits at +X (left), +Z (front) and +Y (above).
        let eye = tq.back();
        assert!(eye.x > 0.0 && eye.y > 0.0 && eye.z > 0.0);
        assert!((eye.y.asin().to_degrees() - 20.0).abs() < 1e-9);
        assert!((eye.z.atan2(eye.x).to_degrees() - 35.0).abs() < 1e-9);
        assert!(tq.up.y > 0.0);
        let right = basis(View::Right);
        assert!(close(right.forward, DVec3::X));
        assert!(close(right.right, DVec3::Z), "head (+Z) on image right");
    }

    #[test]
    fn focus_frames_the_points_padded_and_keeps_the_scene_depth() {
        let pt = |x, y, z| ScenePoint {
            position: DVec3::new(x, y, z),
            ..ScenePoint::default()
        };
        let scene = Scene {
            points: vec![pt(-1.0, 0.0, -5.0), pt(1.0, 2.0, 5.0)],
            ..Scene::default()
        };
        let whole = Frame::fit(&scene, View::Side, 1000, 1000, 0.0, &[]).expect("frame");
        // Two points 4 m apart (side view: along z), padded 20% each side: 5.6 m.
        let focus = [DVec3::new(0.0, 1.0, 0.0), DVec3::new(0.0, 1.0, 4.0)];
        let f = Frame::fit(&scene, View::Side, 1000, 1000, 0.0, &focus).expect("frame");
        assert!((f.scale - 900.0 / 5.6).abs() < 1e-9, "{}", f.scale);
        let mid = f.project(DVec3::new(0.0, 1.0, 2.0)).expect("finite");
        assert!((mid.x - 500.0).abs() < 1e-9 && (mid.y - 500.0).abs() < 1e-9);
        assert_eq!((f.dmin, f.inv_drange), (whole.dmin, whole.inv_drange));
        // One point: at least 40% of the scene's 10 m extent across.
        let f = Frame::fit(&scene, View::Side, 1000, 1000, 0.0, &focus[..1]).expect("frame");
        assert!((f.scale - 900.0 / 4.0).abs() < 1e-9, "{}", f.scale);
        // Non-finite focus points are ignored.
        let nan = [DVec3::splat(f64::NAN)];
        let f = Frame::fit(&scene, View::Side, 1000, 1000, 0.0, &nan).expect("frame");
        assert_eq!(f, whole);
    }

    #[test]
    fn fit_keeps_aspect_and_margin() {
        let scene = Scene {
            points: vec![
                ScenePoint {
                    position: DVec3::new(0.0, 0.0, 2.0),
                    ..ScenePoint::default()
                },
                ScenePoint {
                    position: DVec3::new(0.0, 1.0, -2.0),
                    ..ScenePoint::default()
                },
            ],
            ..Scene::default()
        };
        let f = Frame::fit(&scene, View::Side, 1000, 1000, 0.0, &[]).expect("frame");
        // 4 m wide limits the scale: 900 px / 4 m.
        assert!((f.scale - 225.0).abs() < 1e-9);
        let head = f.project(DVec3::new(0.0, 0.0, 2.0)).expect("finite");
        assert!((head.x - 50.0).abs() < 1e-9 && (head.y - 612.5).abs() < 1e-9);
        assert_eq!(head.z, 0.0);
        // Reserving a top band moves the frame down and shrinks it to fit below.
        let f = Frame::fit(&scene, View::Side, 1000, 1000, 200.0, &[]).expect("frame");
        assert!((f.scale - 225.0).abs() < 1e-9, "width still limits");
        assert!((f.oy - 600.0).abs() < 1e-9);
        let f = Frame::fit(&scene, View::Side, 1000, 100, 1e9, &[]).expect("frame");
        assert!((f.oy - 75.0).abs() < 1e-9 && (f.scale - 45.0).abs() < 1e-9);
    }

    #[test]
    fn fit_ignores_bad_geometry_and_handles_empty() {
        assert!(Frame::fit(&Scene::default(), View::Front, 100, 100, 0.0, &[]).is_none());
        let scene = Scene {
            meshes: vec![SceneMesh {
                positions: vec![
                    DVec3::ZERO,
                    DVec3::X,
                    DVec3::Y,
                    DVec3::splat(f64::NAN),
                    DVec3::splat(1e6),
                ],
                // Second triangle references NaN, third is out of range: both ignored;
                // the far vertex 4 is unused and so not framed.
                triangles: vec![[0, 1, 2], [0, 1, 3], [0, 1, 99]],
                ..SceneMesh::default()
            }],
            ..Scene::default()
        };
        let f = Frame::fit(&scene, View::Front, 100, 100, 0.0, &[]).expect("frame");
        assert!((f.scale - 90.0).abs() < 1e-9);
        let huge = Scene {
            points: vec![
                ScenePoint {
                    position: DVec3::splat(f64::MAX),
                    ..ScenePoint::default()
                },
                ScenePoint {
                    position: DVec3::splat(-f64::MAX),
                    ..ScenePoint::default()
                },
            ],
            ..Scene::default()
        };
        assert!(Frame::fit(&huge, View::ThreeQuarter, 100, 100, 0.0, &[]).is_none());
    }
}
