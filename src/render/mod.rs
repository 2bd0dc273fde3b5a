//! A small software renderer (orthographic z-buffer rasterizer) for looking at layered
//! horse models without another program.
//!
//! Build a [`Scene`] of triangle meshes, point markers and polylines in world
//! coordinates, pick a [`View`] in [`RenderOptions`], call [`render`] and save
//! [`Image::to_png`]'s bytes wherever you like (this module does no file IO).
//!
//! ```ignore
//! let scene = Scene { meshes: vec![skin], ..Default::default() };
//! let image = render(&scene, &RenderOptions { view: View::ThreeQuarter, ..Default::default() });
//! std::fs::write("horse.png", image.to_png()?)?;
//! ```
//!
//! # Conventions
//! World frame as in glTF: +Y up, +Z toward the horse's head, +X to the horse's left,
//! metres, ground at y = 0. Cameras are orthographic and auto-framed: the projected
//! bounding box of everything drawn fills the image less a 5% margin on each side, with
//! the aspect ratio kept, unless [`RenderOptions::focus`] names the points to frame
//! instead. A caption's band at the top is left out of the framing area so
//! the caption never covers the model. See [`View`] for each camera.
//!
//! # Pipeline
//! 1. Background, then the ground cue (if [`RenderOptions::ground`]).
//! 2. Opaque meshes, z-buffered, lit with ambient + key + fill Lambert lighting in linear
//!    light, two-sided (faces turned away from the camera are lit as if facing it).
//! 3. Depth-tested polylines, then depth-tested points. They are tested as round tubes
//!    and balls of their on-screen size and pulled 0.5% of the scene depth toward the
//!    camera, so markers lying on a surface stay visible even where it is tilted.
//! 4. Translucent meshes (`opacity < 1`), farthest (by mean depth) first: each keeps its
//!    own nearest fragment per pixel, in front of the opaque depth, and is alpha-blended
//!    over the image.
//! 5. `on_top` polylines, then `on_top` points, ignoring depth.
//! 6. Box-filter downsampling of the supersampled image (in linear light), then the
//!    labels and the caption at output resolution.
//!
//! Bad input never panics: triangles with out-of-range indices, non-finite or
//! coincident vertices, non-finite points and non-positive sizes are skipped.

mod camera;
mod draw;
mod font;
mod ground;
mod png_out;
mod raster;

use std::fmt;
use std::str::FromStr;

use glam::DVec3;

use camera::{Frame, mesh_visible};
use draw::{Ctx, Lighting, Planes};
use raster::{ColorLut, Target};

/// Largest output width or height; larger requests are clamped to it.
pub const MAX_DIMENSION: u32 = 8192;
/// Largest supersampling factor honoured; larger requests are clamped to it.
pub const MAX_SUPERSAMPLE: u32 = 4;
/// Supersampling is reduced until the internal image has at most this many pixels.
pub const MAX_INTERNAL_PIXELS: usize = 64 * 1024 * 1024;

/// Everything to draw: meshes, point markers and polylines, in world coordinates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// Triangle meshes (opaque or translucent).
    pub meshes: Vec<SceneMesh>,
    /// Disc markers, for landmarks or joints.
    pub points: Vec<ScenePoint>,
    /// Thick lines, for axes, outlines or skeleton bones.
    pub polylines: Vec<ScenePolyline>,
    /// Text tags beside points, such as marker ids.
    pub labels: Vec<SceneLabel>,
}

/// An indexed triangle mesh with its colouring, shading and opacity.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneMesh {
    /// Vertex positions in metres (world frame).
    pub positions: Vec<DVec3>,
    /// Triangles as indices into `positions`; bad triangles are skipped.
    pub triangles: Vec<[u32; 3]>,
    /// How the surface is coloured.
    pub colors: MeshColors,
    /// Faceted or smooth lighting.
    pub shading: Shading,
    /// 1.0 is opaque; below 1 the mesh is blended over the opaque image; 0 or less is
    /// not drawn (and not framed); NaN counts as opaque.
    pub opacity: f64,
}

impl Default for SceneMesh {
    /// An empty, opaque, smooth-shaded, uniformly grey mesh (handy with `..Default`).
    fn default() -> SceneMesh {
        SceneMesh {
            positions: Vec::new(),
            triangles: Vec::new(),
            colors: MeshColors::Uniform([180, 180, 180]),
            shading: Shading::Smooth,
            opacity: 1.0,
        }
    }
}

/// Surface colour of a mesh (sRGB). Lists shorter than needed fall back to mid grey
/// for the missing entries.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshColors {
    /// One colour for the whole mesh.
    Uniform([u8; 3]),
    /// One colour per vertex (indexed like `positions`), interpolated across faces.
    PerVertex(Vec<[u8; 3]>),
    /// One colour per triangle (indexed like `triangles`).
    PerTriangle(Vec<[u8; 3]>),
}

/// How normals are chosen for lighting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Shading {
    /// One normal per triangle: faceted look, shows the tessellation.
    Flat,
    /// Per-vertex normals averaged from adjacent faces (area weighted), interpolated per
    /// pixel: smooth look.
    #[default]
    Smooth,
}

/// A filled disc marker with a one-pixel dark outline.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenePoint {
    /// Centre in metres (world frame).
    pub position: DVec3,
    /// Fill colour (sRGB); the outline is a darker shade of it.
    pub color: [u8; 3],
    /// Radius in output pixels (independent of zoom); non-positive is not drawn.
    pub radius_px: f64,
    /// Draw over everything, ignoring depth.
    pub on_top: bool,
}

impl Default for ScenePoint {
    /// A red 6 px marker at the origin, drawn on top.
    fn default() -> ScenePoint {
        ScenePoint {
            position: DVec3::ZERO,
            color: [220, 40, 40],
            radius_px: 6.0,
            on_top: true,
        }
    }
}

/// A connected line through `points`, drawn with round joins and caps.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenePolyline {
    /// Vertices in metres (world frame); segments touching a non-finite point are
    /// skipped; a single point draws a dot.
    pub points: Vec<DVec3>,
    /// Line colour (sRGB).
    pub color: [u8; 3],
    /// Width in output pixels (at least one pixel is drawn); non-positive is not drawn.
    pub width_px: f64,
    /// Draw over everything, ignoring depth.
    pub on_top: bool,
}

impl Default for ScenePolyline {
    /// An empty, dark, 2 px, depth-tested line.
    fn default() -> ScenePolyline {
        ScenePolyline {
            points: Vec::new(),
            color: [30, 30, 30],
            width_px: 2.0,
            on_top: false,
        }
    }
}

/// A short text tag beside a world point (a marker's id), drawn over everything at
/// output resolution in small dark letters on a light panel. It is put beside the point
/// where it overlaps no other label, label's point or the caption, moved farther out
/// with a thin leader line when the near places are taken. Labels are not framed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneLabel {
    /// The point labelled, metres (world frame); a non-finite point is not labelled.
    pub anchor: DVec3,
    /// The text (printable ASCII; other characters show as `?`).
    pub text: String,
    /// Radius kept clear around the anchor, output pixels: the marker's radius.
    pub clear_px: f64,
}

/// The fixed orthographic cameras.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum View {
    /// Camera on +X looking toward -X, up +Y: the horse's left side, head on the
    /// image's left.
    #[default]
    Side,
    /// Camera on +Z looking toward -Z, up +Y: facing the horse's face; its left (+X) is
    /// on the image's right.
    Front,
    /// Camera above looking down -Y, head (+Z) toward the image top; the horse's left
    /// (+X) is on the image's left, as on a map.
    Top,
    /// The side camera swung 35 degrees about +Y toward the head, then tilted to look
    /// down 20 degrees: from front-left-above.
    ThreeQuarter,
    /// Camera on -X looking toward +X, up +Y: the horse's right side, head on the
    /// image's right (the side view from the other side).
    Right,
}

impl View {
    /// Every view, in the order of [`View::NAMES`].
    pub const ALL: [View; 5] = [
        View::Side,
        View::Front,
        View::Top,
        View::ThreeQuarter,
        View::Right,
    ];
    /// The names accepted by [`View::from_str`] (and printed by `Display`).
    pub const NAMES: [&'static str; 5] = ["side", "front", "top", "three-quarter", "right"];

    /// The view's canonical lowercase name, e.g. `"three-quarter"`.
    pub fn name(self) -> &'static str {
        match self {
            View::Side => Self::NAMES[0],
            View::Front => Self::NAMES[1],
            View::Top => Self::NAMES[2],
            View::ThreeQuarter => Self::NAMES[3],
            View::Right => Self::NAMES[4],
        }
    }
}

impl fmt::Display for View {
    /// Writes the canonical name, so `view.to_string().parse()` round-trips.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for View {
    type Err = RenderError;

    /// Parses a view name, ignoring case and surrounding space and accepting `_` or a
    /// space for `-`; an unknown name's error lists the valid ones.
    fn from_str(s: &str) -> Result<View, RenderError> {
        let norm = s.trim().to_ascii_lowercase().replace(['_', ' '], "-");
        View::ALL
            .into_iter()
            .find(|v| v.name() == norm)
            .ok_or_else(|| RenderError::UnknownView {
                given: s.to_string(),
            })
    }
}

/// Image size, camera and decoration settings for [`render`].
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Output width in pixels (clamped to [`MAX_DIMENSION`]).
    pub width: u32,
    /// Output height in pixels (clamped to [`MAX_DIMENSION`]).
    pub height: u32,
    /// Camera.
    pub view: View,
    /// Background colour (sRGB).
    pub background: [u8; 3],
    /// Supersampling factor per axis for antialiasing (0 and 1 mean none; clamped to
    /// [`MAX_SUPERSAMPLE`] and reduced for very large images).
    pub supersample: u32,
    /// Text drawn in the top-left corner (printable ASCII; `\n` breaks lines; long
    /// lines wrap; other characters show as `?`). The model is framed below it.
    pub caption: Option<String>,
    /// Draw a faint ground line and contact shadow at y = 0 (all views but Top).
    pub ground: bool,
    /// World points to frame instead of the whole scene (empty: the whole scene). The
    /// camera fits their bounding box, padded and at least two fifths of the scene across,
    /// so a few markers fill the image and the rest of the scene is cropped.
    pub focus: Vec<DVec3>,
}

impl Default for RenderOptions {
    /// 1600 x 1000, side view, light grey-blue background, 2x supersampling, no caption,
    /// ground on, the whole scene framed.
    fn default() -> RenderOptions {
        RenderOptions {
            width: 1600,
            height: 1000,
            view: View::Side,
            background: [214, 222, 232],
            supersample: 2,
            caption: None,
            ground: true,
            focus: Vec::new(),
        }
    }
}

/// An 8-bit sRGB image, rows top to bottom, three bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes, R G B per pixel, row-major from the top-left.
    pub rgb: Vec<u8>,
}

impl Image {
    /// `self` and `other` side by side (tops aligned, the gap filled with `self`'s
    /// top-left colour): before-and-after pictures.
    pub fn beside(&self, other: &Image) -> Image {
        let (w, h) = (self.width + other.width, self.height.max(other.height));
        let fill = self.pixel(0, 0);
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for img in [self, other] {
                for x in 0..img.width {
                    rgb.extend_from_slice(&img.get_pixel(x, y).unwrap_or(fill));
                }
            }
        }
        Image {
            width: w,
            height: h,
            rgb,
        }
    }

    /// The colour at (`x`, `y`) from the top-left, or black if outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        self.get_pixel(x, y).unwrap_or([0, 0, 0])
    }

    /// The colour at (`x`, `y`) from the top-left, or `None` if outside the image.
    pub fn get_pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        self.rgb.get(i..i + 3).map(|p| [p[0], p[1], p[2]])
    }

    /// Encodes the image as an 8-bit RGB PNG file's bytes.
    pub fn to_png(&self) -> Result<Vec<u8>, RenderError> {
        png_out::encode(self)
    }
}

/// Errors from parsing a view name or encoding an image.
#[derive(thiserror::Error, Debug)]
pub enum RenderError {
    /// The string names no view.
    #[error("unknown view {given:?}; valid views are: {}", View::NAMES.join(", "))]
    UnknownView {
        /// The string that was given.
        given: String,
    },
    /// A PNG must have at least one pixel.
    #[error("cannot encode an empty {width}x{height} image as PNG")]
    EmptyImage {
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// The pixel buffer's length does not match the dimensions.
    #[error(
        "pixel buffer holds {actual} bytes but a {width}x{height} RGB image needs {}",
        u64::from(*width) * u64::from(*height) * 3
    )]
    BufferSize {
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Length of the buffer found.
        actual: usize,
    },
    /// The PNG encoder failed.
    #[error("PNG encoding failed: {0}")]
    Png(#[from] png::EncodingError),
}

/// Supersampling factor actually used for a `width` x `height` output.
fn effective_supersample(width: u32, height: u32, requested: u32) -> usize {
    let mut ss = requested.clamp(1, MAX_SUPERSAMPLE) as usize;
    let pixels = width as usize * height as usize;
    while ss > 1 && pixels * ss * ss > MAX_INTERNAL_PIXELS {
        ss -= 1;
    }
    ss
}

/// Renders the scene into a new image of `options.width` x `options.height` (after
/// clamping; a zero dimension gives an empty image). Never panics on bad geometry.
pub fn render(scene: &Scene, options: &RenderOptions) -> Image {
    let width = options.width.min(MAX_DIMENSION);
    let height = options.height.min(MAX_DIMENSION);
    if width == 0 || height == 0 {
        return Image {
            width,
            height,
            rgb: Vec::new(),
        };
    }
    let ss = effective_supersample(width, height, options.supersample);
    let (tw, th) = (width as usize * ss, height as usize * ss);
    let lut = ColorLut::new();
    let mut target = Target::new(tw, th, options.background);
    let caption = options.caption.as_deref().unwrap_or("");
    let band = font::caption_band(width, height, caption);
    let reserved = (band * ss) as f64;
    let frame = Frame::fit(scene, options.view, tw, th, reserved, &options.focus);
    if let Some(frame) = &frame {
        if options.ground {
            ground::draw(&mut target, frame, options.view, ss as f64, &lut);
        }
        let light = Lighting::standard();
        let ctx = Ctx {
            frame,
            lut: &lut,
            light: &light,
            ss: ss as f64,
        };
        draw_scene(scene, &ctx, &mut target);
    }
    let mut image = raster::downsample(&target, ss, &lut);
    if let Some(frame) = &frame {
        let spots: Vec<font::LabelSpot> = scene
            .labels
            .iter()
            .filter_map(|l| {
                let p = frame.project(l.anchor)?;
                Some(font::LabelSpot {
                    x: p.x / ss as f64,
                    y: p.y / ss as f64,
                    clear: l.clear_px.clamp(0.0, f64::from(MAX_DIMENSION)),
                    text: &l.text,
                })
            })
            .collect();
        font::draw_labels(&mut image, &spots, band);
    }
    font::draw_caption(&mut image, caption);
    image
}

/// Steps 2 to 5 of the pipeline (see the module docs).
fn draw_scene(scene: &Scene, ctx: &Ctx, target: &mut Target) {
    let (w, h) = (target.w, target.h);
    let (opaque, mut translucent): (Vec<_>, Vec<_>) = scene
        .meshes
        .iter()
        .filter(|m| mesh_visible(m.opacity))
        .map(|m| draw::prepare(m, ctx.frame, ctx.lut, w, h))
        .partition(|pm| pm.alpha >= 1.0);
    let planes = Planes {
        w,
        h,
        color: &mut target.color,
        depth: &mut target.depth,
    };
    draw::draw_opaque(&opaque, ctx, planes);
    for line in scene.polylines.iter().filter(|l| !l.on_top) {
        draw::draw_polyline(line, ctx, target);
    }
    for point in scene.points.iter().filter(|p| !p.on_top) {
        draw::draw_point(point, ctx, target);
    }
    if !translucent.is_empty() {
        // Far to near, so nearer shells blend over farther ones.
        translucent.sort_by(|a, b| b.mean_depth.total_cmp(&a.mean_depth));
        let mut layer_color = vec![[0u8; 3]; w * h];
        let mut layer_depth = vec![f32::INFINITY; w * h];
        for pm in &translucent {
            let Some(r) = pm.rect else {
                continue;
            };
            for y in r.y0..=r.y1 {
                layer_depth[y * w + r.x0..=y * w + r.x1].fill(f32::INFINITY);
            }
            let opaque_depth = &target.depth;
            let planes = Planes {
                w,
                h,
                color: &mut layer_color,
                depth: &mut layer_depth,
            };
            draw::draw_mesh(pm, ctx, planes, |i, z| z < opaque_depth[i]);
            for y in r.y0..=r.y1 {
                for i in y * w + r.x0..=y * w + r.x1 {
                    if layer_depth[i] < f32::INFINITY {
                        target.color[i] = ctx.lut.blend(target.color[i], layer_color[i], pm.alpha);
                    }
                }
            }
        }
    }
    for line in scene.polylines.iter().filter(|l| l.on_top) {
        draw::draw_polyline(line, ctx, target);
    }
    for point in scene.points.iter().filter(|p| p.on_top) {
        draw::draw_point(point, ctx, target);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BG: [u8; 3] = [0, 0, 0];

    fn opts(width: u32, height: u32, view: View) -> RenderOptions {
        RenderOptions {
            width,
            height,
            view,
            background: BG,
            supersample: 1,
            caption: None,
            ground: false,
            focus: Vec::new(),
        }
    }

    /// Axis-aligned box from `lo` to `hi` (12 triangles, outward winding).
    fn cuboid(lo: DVec3, hi: DVec3, color: [u8; 3]) -> SceneMesh {
        let positions = (0..8)
            .map(|k| {
                DVec3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                )
            })
            .collect();
        let quads = [
            [0, 4, 6, 2],
            [1, 3, 7, 5],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 2, 3, 1],
            [4, 5, 7, 6],
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        SceneMesh {
            positions,
            triangles,
            colors: MeshColors::Uniform(color),
            shading: Shading::Flat,
            opacity: 1.0,
        }
    }

    /// A square facing +Z at depth `z`, spanning `-half..half` in x and y.
    fn quad_z(z: f64, half: f64, color: [u8; 3], opacity: f64) -> SceneMesh {
        SceneMesh {
            positions: vec![
                DVec3::new(-half, -half, z),
                DVec3::new(half, -half, z),
                DVec3::new(half, half, z),
                DVec3::new(-half, half, z),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            colors: MeshColors::Uniform(color),
            shading: Shading::Flat,
            opacity,
        }
    }

    fn scene_of(meshes: Vec<SceneMesh>) -> Scene {
        Scene {
            meshes,
            ..Scene::default()
        }
    }

    /// Inclusive bounding box of pixels differing from the background.
    fn drawn_bbox(img: &Image) -> Option<(u32, u32, u32, u32)> {
        let mut b: Option<(u32, u32, u32, u32)> = None;
        for y in 0..img.height {
            for x in 0..img.width {
                if img.pixel(x, y) != BG {
                    b = Some(b.map_or((x, y, x, y), |(x0, y0, x1, y1)| {
                        (x0.min(x), y0.min(y), x1.max(x), y1.max(y))
                    }));
                }
            }
        }
        b
    }

    #[test]
    fn unit_cube_side_view_covers_the_expected_rectangle() {
        let cube = cuboid(DVec3::splat(-0.5), DVec3::splat(0.5), [200, 200, 200]);
        let img = render(&scene_of(vec![cube]), &opts(200, 100, View::Side));
        assert_eq!(img.rgb.len(), 200 * 100 * 3);
        // 1 m fills 90% of the 100 px height: 90 px square centred in the image.
        assert_eq!(drawn_bbox(&img), Some((55, 5, 144, 94)));
        // The +X face looks at the camera; flat-lit, so one uniform colour.
        let c = img.pixel(100, 50);
        assert!(c[0] > 150 && c[0] < 200, "{c:?}");
        assert_eq!(img.pixel(56, 6), c);
        assert_eq!(img.pixel(143, 93), c);
    }

    #[test]
    fn views_put_the_head_and_left_side_where_documented() {
        // A marker at the head (+Z) and one on the horse's left (+X), plus a body.
        let scene = Scene {
            meshes: vec![cuboid(
                DVec3::new(-0.3, 0.0, -1.0),
                DVec3::new(0.3, 1.0, 1.0),
                [90; 3],
            )],
            points: vec![
                ScenePoint {
                    position: DVec3::new(0.0, 0.5, 1.0),
                    color: [255, 0, 0],
                    ..ScenePoint::default()
                },
                ScenePoint {
                    position: DVec3::new(0.3, 0.5, 0.0),
                    color: [0, 255, 0],
                    ..ScenePoint::default()
                },
            ],
            ..Scene::default()
        };
        let find = |view: View, color: [u8; 3]| {
            let img = render(&scene, &opts(120, 120, view));
            let mut hits = (0u64, 0u64, 0u64);
            for y in 0..img.height {
                for x in 0..img.width {
                    if img.pixel(x, y) == color {
                        hits = (hits.0 + u64::from(x), hits.1 + u64::from(y), hits.2 + 1);
                    }
                }
            }
            assert!(hits.2 > 0, "{view}: {color:?} not drawn");
            (hits.0 / hits.2, hits.1 / hits.2)
        };
        assert!(
            find(View::Side, [255, 0, 0]).0 < 30,
            "side: head on the left"
        );
        assert!(
            find(View::Front, [0, 255, 0]).0 > 70,
            "front: left flank on the right"
        );
        let (hx, hy) = find(View::Top, [255, 0, 0]);
        assert!(hy < 30 && (50..70).contains(&hx), "top: head at the top");
        assert!(
            find(View::Top, [0, 255, 0]).0 < 50,
            "top: left flank on the left"
        );
        assert!(
            find(View::ThreeQuarter, [255, 0, 0]).0 < 50,
            "3/4: head toward the left"
        );
        assert!(
            find(View::Right, [255, 0, 0]).0 > 90,
            "right: head on the right"
        );
    }

    #[test]
    fn labels_draw_beside_their_point_and_focus_zooms_in() {
        let body = cuboid(
            DVec3::new(-0.3, 0.0, -1.0),
            DVec3::new(0.3, 1.0, 1.0),
            [90; 3],
        );
        let at = DVec3::new(0.3, 0.5, 0.0);
        let mut scene = scene_of(vec![body]);
        scene.points.push(ScenePoint {
            position: at,
            color: [255, 0, 0],
            radius_px: 4.0,
            on_top: true,
        });
        let plain = render(&scene, &opts(200, 120, View::Side));
        scene.labels.push(SceneLabel {
            anchor: at,
            text: "withers".into(),
            clear_px: 4.0,
        });
        let labelled = render(&scene, &opts(200, 120, View::Side));
        // Dark ink appears right of the marker (at the image centre), nowhere left of it.
        let ink = |img: &Image, xs: std::ops::Range<u32>| {
            xs.flat_map(|x| (0..img.height).map(move |y| (x, y)))
                .filter(|&(x, y)| img.pixel(x, y) == [24, 28, 36])
                .count()
        };
        assert!(ink(&labelled, 100..200) > 20);
        assert_eq!(ink(&labelled, 0..95), 0);
        assert_eq!(ink(&plain, 0..200), 0);
        assert_eq!(labelled.pixel(100, 60), [255, 0, 0], "the marker stays");
        // Focusing on the one point frames two fifths of the scene around it: the body
        // (2 m long) overflows the image and the marker stays centred.
        let mut o = opts(200, 120, View::Side);
        o.focus = vec![at];
        let zoomed = render(&scene, &o);
        assert_eq!(zoomed.pixel(100, 60), [255, 0, 0]);
        assert_ne!(zoomed.pixel(2, 60), BG, "body reaches the left edge");
        assert_ne!(zoomed.pixel(197, 60), BG, "and the right edge");
        assert_eq!(plain.pixel(2, 60), BG);
    }

    #[test]
    fn z_buffer_keeps_the_nearer_quad_whatever_the_order() {
        let red = [255, 0, 0];
        let blue = [0, 0, 255];
        let center = |meshes| {
            let img = render(&scene_of(meshes), &opts(64, 64, View::Front));
            img.pixel(32, 32)
        };
        // The front camera is on +Z, so z = 0.5 is nearer than z = -0.5.
        let a = center(vec![
            quad_z(0.5, 1.0, red, 1.0),
            quad_z(-0.5, 1.0, blue, 1.0),
        ]);
        let b = center(vec![
            quad_z(-0.5, 1.0, blue, 1.0),
            quad_z(0.5, 1.0, red, 1.0),
        ]);
        assert_eq!(a, b);
        assert!(a[0] > 150 && a[2] == 0, "{a:?}");
        let swapped = center(vec![
            quad_z(-0.5, 1.0, red, 1.0),
            quad_z(0.5, 1.0, blue, 1.0),
        ]);
        assert!(swapped[2] > 150 && swapped[0] == 0, "{swapped:?}");
    }

    #[test]
    fn on_top_points_beat_depth_and_hidden_points_stay_hidden() {
        let wall = quad_z(0.5, 1.0, [128, 128, 128], 1.0);
        let point = |on_top, color| ScenePoint {
            position: DVec3::new(0.0, 0.0, -0.5),
            color,
            radius_px: 5.0,
            on_top,
        };
        let mut scene = scene_of(vec![wall, quad_z(-0.5, 1.0, [9, 9, 9], 1.0)]);
        scene.points = vec![point(false, [255, 255, 0])];
        let hidden = render(&scene, &opts(64, 64, View::Front)).pixel(32, 32);
        assert_ne!(hidden, [255, 255, 0]);
        scene.points = vec![point(true, [255, 255, 0])];
        let img = render(&scene, &opts(64, 64, View::Front));
        assert_eq!(img.pixel(32, 32), [255, 255, 0]);
        // The outline ring is a darker shade of the fill.
        assert_eq!(img.pixel(32, 27), [76, 76, 0]);
    }

    #[test]
    fn depth_tested_markers_on_a_tilted_surface_show_as_balls_not_half_discs() {
        // The plane z = x, seen from the front, recedes to the right.
        let slope = SceneMesh {
            positions: vec![
                DVec3::new(-1.0, -1.0, -1.0),
                DVec3::new(1.0, -1.0, 1.0),
                DVec3::new(1.0, 1.0, 1.0),
                DVec3::new(-1.0, 1.0, -1.0),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..SceneMesh::default()
        };
        let yellow = [255, 255, 0];
        let count = |on_top| {
            let mut scene = scene_of(vec![slope.clone()]);
            scene.points = vec![ScenePoint {
                position: DVec3::ZERO,
                color: yellow,
                radius_px: 8.0,
                on_top,
            }];
            let img = render(&scene, &opts(100, 100, View::Front));
            img.rgb.chunks(3).filter(|p| *p == yellow).count()
        };
        let (shown, full) = (count(false), count(true));
        assert!(full > 100, "{full}");
        assert!(shown * 10 > full * 8, "{shown} of {full} visible");
    }

    #[test]
    fn depth_tested_lines_hide_behind_meshes_unless_on_top() {
        let line = |on_top| ScenePolyline {
            points: vec![DVec3::new(-0.9, 0.0, -0.5), DVec3::new(0.9, 0.0, -0.5)],
            color: [0, 255, 255],
            width_px: 3.0,
            on_top,
        };
        let mut scene = scene_of(vec![quad_z(0.5, 0.5, [128, 128, 128], 1.0)]);
        scene.polylines = vec![line(false)];
        let img = render(&scene, &opts(100, 100, View::Front));
        assert_ne!(img.pixel(50, 50), [0, 255, 255], "behind the quad");
        assert_eq!(img.pixel(10, 50), [0, 255, 255], "visible beside it");
        scene.polylines = vec![line(true)];
        assert_eq!(
            render(&scene, &opts(100, 100, View::Front)).pixel(50, 50),
            [0, 255, 255]
        );
    }

    #[test]
    fn translucent_meshes_blend_only_in_front_of_opaque_depth() {
        let red = quad_z(0.0, 1.0, [255, 0, 0], 1.0);
        let front = render(
            &scene_of(vec![quad_z(0.5, 0.5, [0, 0, 255], 0.5), red.clone()]),
            &opts(64, 64, View::Front),
        )
        .pixel(32, 32);
        assert!(
            front[0] > 60 && front[2] > 60,
            "blend of red and blue: {front:?}"
        );
        let behind = render(
            &scene_of(vec![quad_z(-0.5, 0.5, [0, 0, 255], 0.5), red]),
            &opts(64, 64, View::Front),
        )
        .pixel(32, 32);
        assert_eq!(
            behind[2], 0,
            "shell behind the opaque quad is hidden: {behind:?}"
        );
        // Only the nearest layer of a translucent mesh counts: two stacked quads in one
        // mesh give the same colour as one.
        let mut double = quad_z(0.2, 0.5, [0, 0, 255], 0.5);
        let single = double.clone();
        double
            .positions
            .extend(quad_z(0.4, 0.5, [0; 3], 1.0).positions);
        double.triangles.extend([[4, 5, 6], [4, 6, 7]]);
        let one = render(&scene_of(vec![single]), &opts(32, 32, View::Front)).pixel(16, 16);
        let two = render(&scene_of(vec![double]), &opts(32, 32, View::Front)).pixel(16, 16);
        assert_eq!(one, two);
    }

    #[test]
    fn smooth_shading_varies_across_a_curved_surface_and_flat_does_not_per_face() {
        // A shallow roof: two faces, both tilted toward the camera.
        let mut roof = SceneMesh {
            positions: vec![
                DVec3::new(-1.0, -1.0, 0.0),
                DVec3::new(0.0, -1.0, 0.5),
                DVec3::new(1.0, -1.0, 0.0),
                DVec3::new(-1.0, 1.0, 0.0),
                DVec3::new(0.0, 1.0, 0.5),
                DVec3::new(1.0, 1.0, 0.0),
            ],
            triangles: vec![[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]],
            colors: MeshColors::Uniform([200, 200, 200]),
            shading: Shading::Flat,
            opacity: 1.0,
        };
        let flat = render(&scene_of(vec![roof.clone()]), &opts(80, 80, View::Front));
        assert_eq!(
            flat.pixel(15, 40),
            flat.pixel(30, 40),
            "one colour per flat face"
        );
        assert_ne!(flat.pixel(30, 40), flat.pixel(50, 40), "faces differ");
        roof.shading = Shading::Smooth;
        let smooth = render(&scene_of(vec![roof]), &opts(80, 80, View::Front));
        // The right face turns away from the key light, so the gradient shows there.
        assert_ne!(smooth.pixel(50, 40), smooth.pixel(70, 40), "smooth varies");
        assert_eq!(flat.pixel(50, 40), flat.pixel(70, 40));
        // At the ridge the averaged normal faces the camera on both sides.
        let l = smooth.pixel(39, 40);
        let r = smooth.pixel(40, 40);
        assert!(l[0].abs_diff(r[0]) <= 3, "{l:?} vs {r:?}");
    }

    #[test]
    fn inward_facing_surfaces_are_lit_two_sided() {
        let front = quad_z(0.0, 1.0, [200, 200, 200], 1.0);
        let mut back = front.clone();
        back.triangles = vec![[0, 2, 1], [0, 3, 2]];
        let a = render(&scene_of(vec![front]), &opts(32, 32, View::Front)).pixel(16, 16);
        let b = render(&scene_of(vec![back]), &opts(32, 32, View::Front)).pixel(16, 16);
        assert_eq!(a, b);
    }

    #[test]
    fn render_output_decodes_from_png() {
        let mut o = opts(40, 30, View::ThreeQuarter);
        o.supersample = 2;
        o.ground = true;
        o.background = [214, 222, 232];
        let img = render(
            &scene_of(vec![cuboid(DVec3::ZERO, DVec3::ONE, [150, 90, 60])]),
            &o,
        );
        let bytes = img.to_png().expect("encodes");
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .expect("header");
        let mut buf = vec![0; reader.output_buffer_size().expect("size")];
        let info = reader.next_frame(&mut buf).expect("frame");
        assert_eq!((info.width, info.height), (40, 30));
        assert_eq!(&buf[..info.buffer_size()], img.rgb.as_slice());
    }

    #[test]
    fn caption_and_ground_change_the_image() {
        let scene = scene_of(vec![cuboid(
            DVec3::new(-1.0, 0.0, -1.0),
            DVec3::ONE,
            [150; 3],
        )]);
        let plain = render(&scene, &opts(200, 100, View::Side));
        let mut o = opts(200, 100, View::Side);
        o.caption = Some("Side: skin".into());
        let captioned = render(&scene, &o);
        assert_ne!(plain.pixel(8, 8), captioned.pixel(8, 8));
        assert_eq!(plain.pixel(190, 90), captioned.pixel(190, 90));
        o.caption = None;
        o.ground = true;
        let grounded = render(&scene, &o);
        // The ground line is at y = 0, the cube's bottom edge (row 95); beside the cube
        // the background is darkened there but not well above it.
        assert_ne!(grounded.pixel(5, 95), plain.pixel(5, 95));
        assert_eq!(grounded.pixel(5, 50), plain.pixel(5, 50));
    }

    #[test]
    fn view_names_parse_round_trip_and_errors_list_choices() {
        for v in View::ALL {
            assert_eq!(v.to_string().parse::<View>().ok(), Some(v));
        }
        assert_eq!(
            " Three_Quarter ".parse::<View>().ok(),
            Some(View::ThreeQuarter)
        );
        let err = "back".parse::<View>().expect_err("not a view");
        let msg = err.to_string();
        assert!(msg.contains("\"back\""), "{msg}");
        for name in View::NAMES {
            assert!(msg.contains(name), "{msg} should list {name}");
        }
    }

    #[test]
    fn degenerate_input_never_panics() {
        let nan = DVec3::splat(f64::NAN);
        let bad = SceneMesh {
            positions: vec![
                DVec3::ZERO,
                DVec3::X,
                DVec3::Y,
                nan,
                DVec3::INFINITY,
                DVec3::X,
            ],
            // Out of range, NaN, infinite, zero-area (repeated and collinear) triangles.
            triangles: vec![
                [0, 1, 99],
                [0, 1, 3],
                [0, 1, 4],
                [0, 0, 1],
                [0, 1, 5],
                [u32::MAX; 3],
            ],
            colors: MeshColors::PerVertex(vec![[1, 2, 3]]),
            shading: Shading::Smooth,
            opacity: f64::NAN,
        };
        let short_colors = SceneMesh {
            colors: MeshColors::PerTriangle(Vec::new()),
            shading: Shading::Flat,
            opacity: 0.5,
            ..quad_z(0.0, 1.0, [0; 3], 1.0)
        };
        let scene = Scene {
            meshes: vec![bad, short_colors, SceneMesh::default()],
            points: vec![
                ScenePoint {
                    position: nan,
                    ..ScenePoint::default()
                },
                ScenePoint {
                    radius_px: f64::NAN,
                    ..ScenePoint::default()
                },
                ScenePoint {
                    radius_px: 1e300,
                    on_top: false,
                    ..ScenePoint::default()
                },
            ],
            polylines: vec![
                ScenePolyline::default(),
                ScenePolyline {
                    points: vec![DVec3::ZERO],
                    ..ScenePolyline::default()
                },
                ScenePolyline {
                    points: vec![DVec3::ZERO, nan, DVec3::ONE, DVec3::ONE],
                    width_px: f64::INFINITY,
                    ..ScenePolyline::default()
                },
            ],
            labels: vec![
                SceneLabel {
                    anchor: nan,
                    text: "nan".into(),
                    clear_px: 4.0,
                },
                SceneLabel {
                    anchor: DVec3::ONE,
                    text: "a label far too long for a tiny image \u{e9}\n".into(),
                    clear_px: f64::INFINITY,
                },
                SceneLabel::default(),
            ],
        };
        for view in View::ALL {
            let img = render(&scene, &opts(24, 16, view));
            assert_eq!(img.rgb.len(), 24 * 16 * 3);
        }
        let empty = render(&Scene::default(), &opts(8, 8, View::Side));
        assert!(empty.rgb.chunks(3).all(|p| p == BG));
        let mut o = opts(0, 10, View::Top);
        o.caption = Some("x".into());
        let zero = render(&scene, &o);
        assert!(zero.rgb.is_empty() && zero.to_png().is_err());
        assert_eq!(zero.pixel(3, 3), [0, 0, 0]);
        o.width = 1;
        o.height = 1;
        o.supersample = u32::MAX;
        assert_eq!(render(&scene, &o).rgb.len(), 3);
        // A lone point (no extent) and points too far apart to frame.
        let lone = Scene {
            points: vec![ScenePoint::default()],
            ..Scene::default()
        };
        assert_ne!(drawn_bbox(&render(&lone, &opts(20, 20, View::Side))), None);
        let far = Scene {
            points: vec![
                ScenePoint {
                    position: DVec3::splat(-f64::MAX),
                    ..ScenePoint::default()
                },
                ScenePoint {
                    position: DVec3::splat(f64::MAX),
                    ..ScenePoint::default()
                },
            ],
            ..Scene::default()
        };
        assert_eq!(render(&far, &opts(8, 8, View::Front)).rgb.len(), 8 * 8 * 3);
    }

    #[test]
    fn supersampling_is_clamped_for_huge_requests() {
        assert_eq!(effective_supersample(1600, 1000, 0), 1);
        assert_eq!(effective_supersample(1600, 1000, 2), 2);
        assert_eq!(effective_supersample(1600, 1000, 99), 4);
        assert_eq!(effective_supersample(8192, 8192, 4), 1);
    }
}
