//! Scene primitives onto the supersampled target: lit meshes (opaque and
//! translucent passes), point markers and thick polylines.
//!
//! Lighting is computed in camera space (x right, y up, z toward the viewer) in linear
//! light: ambient plus a Lambert key light from the viewer's upper-front-left and a
//! weaker fill from the lower right. Lighting is two-sided: a face whose normal points
//! away from the camera is lit as if it faced it, so open or inward-facing surfaces
//! (a cut-away skin, the inside of a hoof wall) still read correctly.

use glam::DVec3;

use super::camera::{Frame, ScreenPoint};
use super::raster::{self, ColorLut, PixelRect, Target};
use super::{MeshColors, SceneMesh, ScenePoint, ScenePolyline, Shading};

/// Colour used where a per-vertex or per-triangle colour list is too short.
pub(super) const FALLBACK_COLOR: [u8; 3] = [160, 160, 160];

/// Normalised-depth offset toward the camera for depth-tested points and polylines, so
/// markers lying on a surface are not lost to z-fighting (0.5% of the scene's depth).
const MARKER_DEPTH_BIAS: f32 = 0.005;

/// Largest marker radius or line width honoured, in output pixels.
const MAX_MARKER_PX: f64 = 4096.0;

/// Directional lights in camera space, as unit vectors toward the light.
#[derive(Clone, Copy, Debug)]
pub(super) struct Lighting {
    /// Toward the key light.
    key_dir: [f32; 3],
    /// Key light strength (linear).
    key: f32,
    /// Toward the fill light.
    fill_dir: [f32; 3],
    /// Fill light strength (linear).
    fill: f32,
    /// Light reaching every surface.
    ambient: f32,
}

/// Unit vector along `v`, or +z (facing the camera) if `v` is zero or not finite.
fn normalize3(v: [f32; 3]) -> [f32; 3] {
    let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if len > 0.0 && len.is_finite() {
        v.map(|c| c / len)
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// Dot product.
#[inline]
fn dot3(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Lighting {
    /// Key light from the viewer's upper-front-left, fill from the lower right.
    pub fn standard() -> Lighting {
        Lighting {
            key_dir: normalize3([-0.45, 0.65, 0.6]),
            key: 0.78,
            fill_dir: normalize3([0.6, -0.2, 0.55]),
            fill: 0.28,
            ambient: 0.2,
        }
    }

    /// Light reaching a surface with (approximately unit) camera-space normal `n`.
    #[inline]
    pub fn intensity(&self, n: [f32; 3]) -> f32 {
        self.ambient
            + self.key * dot3(n, self.key_dir).max(0.0)
            + self.fill * dot3(n, self.fill_dir).max(0.0)
    }
}

/// Colours of a mesh converted to linear light.
enum LinearColors {
    /// See [`MeshColors::Uniform`].
    Uniform([f32; 3]),
    /// See [`MeshColors::PerVertex`].
    PerVertex(Vec<[f32; 3]>),
    /// See [`MeshColors::PerTriangle`].
    PerTriangle(Vec<[f32; 3]>),
}

/// A mesh projected to the screen, with everything per-vertex precomputed.
pub(super) struct PreparedMesh<'a> {
    /// The source mesh.
    mesh: &'a SceneMesh,
    /// Pixel-space position of each vertex, `None` where not finite.
    screen: Vec<Option<ScreenPoint>>,
    /// Camera-space unit vertex normals (Smooth shading only, else empty).
    normals: Vec<[f32; 3]>,
    /// Surface colours in linear light.
    colors: LinearColors,
    /// Pixels the mesh may touch, `None` if it has no valid vertex on screen.
    pub rect: Option<PixelRect>,
    /// Mean normalised depth of its vertices (for back-to-front sorting).
    pub mean_depth: f64,
    /// Opacity in `0..=1`.
    pub alpha: f32,
}

/// Vertex indices of a triangle when all are in range and have finite positions.
fn valid_triangle(mesh: &SceneMesh, tri: [u32; 3]) -> Option<[usize; 3]> {
    let idx = tri.map(|i| i as usize);
    idx.iter()
        .all(|&i| mesh.positions.get(i).is_some_and(|p| p.is_finite()))
        .then_some(idx)
}

/// How much of the image a mesh covers and how it is coloured, ready for drawing.
pub(super) fn prepare<'a>(
    mesh: &'a SceneMesh,
    frame: &Frame,
    lut: &ColorLut,
    w: usize,
    h: usize,
) -> PreparedMesh<'a> {
    let screen: Vec<Option<ScreenPoint>> =
        mesh.positions.iter().map(|p| frame.project(*p)).collect();
    let mut rect: Option<PixelRect> = None;
    let (mut depth_sum, mut depth_n) = (0.0f64, 0usize);
    for s in screen.iter().flatten() {
        if let Some(r) = PixelRect::covering(s.x - 1.0, s.y - 1.0, s.x + 1.0, s.y + 1.0, w, h) {
            rect = Some(rect.map_or(r, |q| q.union(r)));
        }
        depth_sum += f64::from(s.z);
        depth_n += 1;
    }
    let normals = match mesh.shading {
        Shading::Flat => Vec::new(),
        Shading::Smooth => vertex_normals(mesh, frame),
    };
    let lin = |c: &[u8; 3]| lut.linear3(*c);
    let colors = match &mesh.colors {
        MeshColors::Uniform(c) => LinearColors::Uniform(lin(c)),
        MeshColors::PerVertex(v) => LinearColors::PerVertex(v.iter().map(lin).collect()),
        MeshColors::PerTriangle(v) => LinearColors::PerTriangle(v.iter().map(lin).collect()),
    };
    let alpha = if mesh.opacity.is_nan() {
        1.0
    } else {
        mesh.opacity.clamp(0.0, 1.0) as f32
    };
    PreparedMesh {
        mesh,
        screen,
        normals,
        colors,
        rect,
        mean_depth: if depth_n > 0 {
            depth_sum / depth_n as f64
        } else {
            0.0
        },
        alpha,
    }
}

/// Area-weighted vertex normals in camera space (unweighted cross products are twice
/// the triangle area times its unit normal, so summing them weights by area).
fn vertex_normals(mesh: &SceneMesh, frame: &Frame) -> Vec<[f32; 3]> {
    let mut acc = vec![DVec3::ZERO; mesh.positions.len()];
    for tri in &mesh.triangles {
        let Some([a, b, c]) = valid_triangle(mesh, *tri) else {
            continue;
        };
        let p = &mesh.positions;
        let n = (p[b] - p[a]).cross(p[c] - p[a]);
        if n.is_finite() {
            acc[a] += n;
            acc[b] += n;
            acc[c] += n;
        }
    }
    acc.into_iter()
        .map(|n| {
            let c = frame.basis.camera_dir(n);
            normalize3([c.x as f32, c.y as f32, c.z as f32])
        })
        .collect()
}

/// How one triangle's fragments get their colour.
enum Paint {
    /// Flat-lit single colour: nothing to compute per pixel.
    Solid([u8; 3]),
    /// Flat light intensity with interpolated (linear) vertex colours.
    Flat {
        /// Light intensity of the face.
        light: f32,
        /// Vertex colours.
        c: [[f32; 3]; 3],
    },
    /// Interpolated normals and colours, lit per pixel.
    Smooth {
        /// Vertex normals (camera space, flipped toward the camera for back faces).
        n: [[f32; 3]; 3],
        /// Vertex colours.
        c: [[f32; 3]; 3],
    },
    /// Interpolated normals with one (linear) colour, lit per pixel.
    SmoothSolid {
        /// Vertex normals (camera space, flipped toward the camera for back faces).
        n: [[f32; 3]; 3],
        /// The colour.
        c: [f32; 3],
    },
}

/// Barycentric interpolation of three vertex values.
#[inline]
fn interp(v: &[[f32; 3]; 3], l1: f32, l2: f32) -> [f32; 3] {
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        *o = v[0][k] + l1 * (v[1][k] - v[0][k]) + l2 * (v[2][k] - v[0][k]);
    }
    out
}

impl Paint {
    /// sRGB colour of the fragment with barycentric weights `l1`, `l2`.
    #[inline]
    fn shade(&self, l1: f32, l2: f32, lut: &ColorLut, light: &Lighting) -> [u8; 3] {
        match self {
            Paint::Solid(c) => *c,
            Paint::Flat { light: i, c } => lut.srgb3(interp(c, l1, l2).map(|v| v * i)),
            Paint::Smooth { n, c } => {
                let i = light.intensity(normalize3(interp(n, l1, l2)));
                lut.srgb3(interp(c, l1, l2).map(|v| v * i))
            }
            Paint::SmoothSolid { n, c } => {
                let i = light.intensity(normalize3(interp(n, l1, l2)));
                lut.srgb3(c.map(|v| v * i))
            }
        }
    }
}

/// Shared read-only state for drawing.
pub(super) struct Ctx<'a> {
    /// The projection in use.
    pub frame: &'a Frame,
    /// Colour conversion tables.
    pub lut: &'a ColorLut,
    /// The lights.
    pub light: &'a Lighting,
    /// Supersampling factor (output pixel size in target pixels).
    pub ss: f64,
}

/// Colour and depth planes a mesh is drawn into (the main target or the translucent
/// scratch layer).
pub(super) struct Planes<'a> {
    /// Width in pixels.
    pub w: usize,
    /// Height in pixels.
    pub h: usize,
    /// sRGB colour per pixel.
    pub color: &'a mut [[u8; 3]],
    /// Normalised depth per pixel.
    pub depth: &'a mut [f32],
}

/// Z-buffers every well-formed triangle of `pm` into `planes`; a fragment is kept when
/// it is nearer than `planes.depth` and `accept(pixel, depth)` agrees.
pub(super) fn draw_mesh(
    pm: &PreparedMesh,
    ctx: &Ctx,
    mut planes: Planes,
    accept: impl Fn(usize, f32) -> bool,
) {
    for ti in 0..pm.mesh.triangles.len() {
        draw_triangle(pm, ti, ctx, &mut planes, &accept);
    }
}

/// Sort key of a triangle: its nearest vertex depth, or `None` if it cannot be drawn.
fn depth_key(pm: &PreparedMesh, tri: [u32; 3]) -> Option<u32> {
    let idx = valid_triangle(pm.mesh, tri)?;
    let mut z = f32::INFINITY;
    for i in idx {
        z = z.min(pm.screen[i]?.z);
    }
    // Framed depths lie in 0..=1; 24 bits keep the order fine enough.
    Some((z.clamp(0.0, 1.0) * 16_777_215.0) as u32)
}

/// Z-buffers all triangles of all `meshes` into `planes`, meshes with the nearest
/// triangle first (each in its own triangle order, which keeps memory access local), so
/// hidden fragments of inner anatomical layers mostly fail the depth test before they
/// are shaded.
pub(super) fn draw_opaque(meshes: &[PreparedMesh], ctx: &Ctx, mut planes: Planes) {
    let mut order: Vec<(u32, usize)> = Vec::new();
    for (mi, pm) in meshes.iter().enumerate() {
        let key = pm
            .mesh
            .triangles
            .iter()
            .filter_map(|t| depth_key(pm, *t))
            .min();
        if let Some(key) = key {
            order.push((key, mi));
        }
    }
    order.sort_unstable_by_key(|o| o.0);
    for (_, mi) in order {
        for ti in 0..meshes[mi].mesh.triangles.len() {
            draw_triangle(&meshes[mi], ti, ctx, &mut planes, &|_, _| true);
        }
    }
}

/// Rasterizes triangle `ti` of `pm` (skipping it if malformed or zero-area).
fn draw_triangle(
    pm: &PreparedMesh,
    ti: usize,
    ctx: &Ctx,
    planes: &mut Planes,
    accept: &impl Fn(usize, f32) -> bool,
) {
    let mesh = pm.mesh;
    let Some(idx) = mesh
        .triangles
        .get(ti)
        .and_then(|t| valid_triangle(mesh, *t))
    else {
        return;
    };
    let (Some(sa), Some(sb), Some(sc)) = (pm.screen[idx[0]], pm.screen[idx[1]], pm.screen[idx[2]])
    else {
        return;
    };
    let p = &mesh.positions;
    let face = ctx
        .frame
        .basis
        .camera_dir((p[idx[1]] - p[idx[0]]).cross(p[idx[2]] - p[idx[0]]));
    let len = face.length();
    if !(len > 0.0 && len.is_finite()) {
        return; // zero-area triangle
    }
    // Two-sided lighting: turn faces that point away from the camera around.
    let sign = if face.z < 0.0 { -1.0 } else { 1.0 };
    let face_n = (face * (sign / len)).as_vec3().to_array();
    let fallback = || ctx.lut.linear3(FALLBACK_COLOR);
    let paint = match (&pm.colors, pm.normals.is_empty()) {
        (LinearColors::PerVertex(v), flat) => {
            let c = idx.map(|i| v.get(i).copied().unwrap_or_else(fallback));
            if flat {
                Paint::Flat {
                    light: ctx.light.intensity(face_n),
                    c,
                }
            } else {
                let s = sign as f32;
                Paint::Smooth {
                    n: idx.map(|i| pm.normals[i].map(|v| v * s)),
                    c,
                }
            }
        }
        (uniform, flat) => {
            let c = match uniform {
                LinearColors::PerTriangle(v) => v.get(ti).copied().unwrap_or_else(fallback),
                LinearColors::Uniform(c) => *c,
                LinearColors::PerVertex(_) => fallback(),
            };
            if flat {
                Paint::Solid(ctx.lut.srgb3(c.map(|v| v * ctx.light.intensity(face_n))))
            } else {
                let s = sign as f32;
                Paint::SmoothSolid {
                    n: idx.map(|i| pm.normals[i].map(|v| v * s)),
                    c,
                }
            }
        }
    };
    let Planes { w, h, color, depth } = planes;
    let (za, dzb, dzc) = (sa.z, sb.z - sa.z, sc.z - sa.z);
    raster::triangle(
        [[sa.x, sa.y], [sb.x, sb.y], [sc.x, sc.y]],
        *w,
        *h,
        |i, l1, l2| {
            let z = za + l1 * dzb + l2 * dzc;
            if z < depth[i] && accept(i, z) {
                depth[i] = z;
                color[i] = paint.shade(l1, l2, ctx.lut, ctx.light);
            }
        },
    );
}

/// Darkened version of a colour, for marker outlines.
fn outline_color(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| (u16::from(v) * 3 / 10) as u8)
}

/// Normalised depth a ball or tube marker's surface stands out toward the camera at a
/// pixel `d` target pixels from its axis, for a marker `r` target pixels in radius.
fn bulge(ctx: &Ctx, r: f64, d: f64) -> f32 {
    ((r * r - d * d).max(0.0).sqrt() / ctx.frame.scale * ctx.frame.inv_drange) as f32
}

/// Draws a filled disc with a one-output-pixel dark outline. Unless the point is
/// `on_top`, it is depth-tested (and writes depth) as a ball of its on-screen radius, so
/// a marker centred on a surface shows fully even where the surface is tilted.
pub(super) fn draw_point(point: &ScenePoint, ctx: &Ctx, target: &mut Target) {
    if point.radius_px.is_nan() || point.radius_px <= 0.0 {
        return;
    }
    let Some(sp) = ctx.frame.project(point.position) else {
        return;
    };
    let r = point.radius_px.min(MAX_MARKER_PX) * ctx.ss;
    let outline = ctx.ss.min(r / 3.0);
    let fill = point.color;
    let dark = outline_color(point.color);
    let z = sp.z - MARKER_DEPTH_BIAS;
    let (w, h) = (target.w, target.h);
    let Target { color, depth, .. } = target;
    raster::disc(sp.x, sp.y, r, w, h, |i, d| {
        if !point.on_top {
            let z = z - bulge(ctx, r, d);
            if z >= depth[i] {
                return;
            }
            depth[i] = z;
        }
        color[i] = if d > r - outline { dark } else { fill };
    });
}

/// Draws a polyline as round-capped thick segments (at least one output pixel wide).
/// Segments touching a non-finite point are skipped. Unless `on_top`, depth-tested as a
/// round tube of the line's on-screen width.
pub(super) fn draw_polyline(line: &ScenePolyline, ctx: &Ctx, target: &mut Target) {
    if line.width_px.is_nan() || line.width_px <= 0.0 {
        return;
    }
    let half = (line.width_px.min(MAX_MARKER_PX) * ctx.ss * 0.5).max(0.5 * ctx.ss);
    let pts: Vec<Option<ScreenPoint>> = line.points.iter().map(|p| ctx.frame.project(*p)).collect();
    let (w, h) = (target.w, target.h);
    let Target { color, depth, .. } = target;
    let mut segment = |a: ScreenPoint, b: ScreenPoint| {
        let (za, dz) = (a.z - MARKER_DEPTH_BIAS, b.z - a.z);
        raster::capsule([a.x, a.y], [b.x, b.y], half, w, h, |i, t, d| {
            if !line.on_top {
                let z = za + t as f32 * dz - bulge(ctx, half, d);
                if z >= depth[i] {
                    return;
                }
                depth[i] = z;
            }
            color[i] = line.color;
        });
    };
    if let [Some(only)] = pts.as_slice() {
        segment(*only, *only);
    }
    for pair in pts.windows(2) {
        if let [Some(a), Some(b)] = pair {
            segment(*a, *b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lighting_is_brighter_toward_the_key_light() {
        let l = Lighting::standard();
        let facing = l.intensity([0.0, 0.0, 1.0]);
        let toward_key = l.intensity(l.key_dir);
        let away = l.intensity([0.45, -0.65, -0.6]);
        assert!(toward_key > facing && facing > away);
        assert!((away - l.ambient).abs() < 0.2);
        assert!(toward_key <= 1.1);
    }

    #[test]
    fn normalize_handles_zero_and_nan() {
        assert_eq!(normalize3([0.0, 0.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(normalize3([f32::NAN, 0.0, 0.0]), [0.0, 0.0, 1.0]);
        let n = normalize3([3.0, 4.0, 0.0]);
        assert!((n[0] - 0.6).abs() < 1e-6 && (n[1] - 0.8).abs() < 1e-6);
    }

    #[test]
    fn outline_is_darker() {
        assert_eq!(outline_color([255, 100, 0]), [76, 30, 0]);
    }
}
