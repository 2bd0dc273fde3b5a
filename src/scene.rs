//! Turns a creature model into a scene for the software renderer: which layers to draw
//! (skin, bones, muscles, tissue, markers, features, zones, segments) and in what colours,
//! and which markers to highlight with their ids.

use crate::model::{Canonical, Marker};
use crate::render::{MeshColors, Scene, SceneLabel, SceneMesh, ScenePoint, ScenePolyline, Shading};
use std::str::FromStr;

/// One drawable layer of the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layer {
    /// The skin, shaded.
    Skin,
    /// Bone meshes.
    Bones,
    /// Muscle surfaces.
    Muscles,
    /// Tissue ellipsoids.
    Tissue,
    /// Marker vertices as dots.
    Markers,
    /// Feature vertices as dots.
    Features,
    /// The skin coloured by geodesic zone.
    Zones,
    /// The segment hierarchy as lines joint to joint.
    Segments,
}

impl Layer {
    /// Every layer, in drawing order.
    pub const ALL: [Layer; 8] = [
        Layer::Skin,
        Layer::Bones,
        Layer::Muscles,
        Layer::Tissue,
        Layer::Markers,
        Layer::Features,
        Layer::Zones,
        Layer::Segments,
    ];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Layer::Skin => "skin",
            Layer::Bones => "bones",
            Layer::Muscles => "muscles",
            Layer::Tissue => "tissue",
            Layer::Markers => "markers",
            Layer::Features => "features",
            Layer::Zones => "zones",
            Layer::Segments => "segments",
        }
    }
}

impl FromStr for Layer {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Layer::ALL
            .iter()
            .copied()
            .find(|l| l.name() == s.trim())
            .ok_or_else(|| {
                let names: Vec<&str> = Layer::ALL.iter().map(|l| l.name()).collect();
                format!("unknown layer `{s}`; expected one of {}", names.join(", "))
            })
    }
}

/// Parses a comma-separated layer list such as `skin,markers`.
pub fn parse_layers(s: &str) -> Result<Vec<Layer>, String> {
    s.split(',')
        .filter(|x| !x.trim().is_empty())
        .map(Layer::from_str)
        .collect()
}

const SKIN: [u8; 3] = [150, 98, 62];
const BONE: [u8; 3] = [232, 224, 200];
const MUSCLE: [u8; 3] = [184, 62, 56];
const TISSUE: [u8; 3] = [226, 190, 120];
const MARKER: [u8; 3] = [20, 110, 230];
const FEATURE: [u8; 3] = [250, 220, 40];
/// Colour of highlighted markers ([`highlight_markers`]).
const HIGHLIGHT: [u8; 3] = [255, 214, 10];
/// Radius of highlighted markers, output pixels (plain markers are 6).
const HIGHLIGHT_RADIUS_PX: f64 = 8.0;

/// A distinct colour for zone `i` (golden-angle hues).
pub fn zone_color(i: usize) -> [u8; 3] {
    let h = (i as f64 * 137.508) % 360.0;
    let (s, v) = (0.55, 0.9);
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let m = v - c;
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    [
        ((r + m) * 255.0) as u8,
        ((g + m) * 255.0) as u8,
        ((b + m) * 255.0) as u8,
    ]
}

/// The scene of `model` with `layers`. When the skin is drawn together with inner layers it
/// is drawn translucent so the components show through.
pub fn scene(model: &Canonical, layers: &[Layer]) -> Scene {
    let mut s = Scene::default();
    let has = |l: Layer| layers.contains(&l);
    let inner = has(Layer::Bones) || has(Layer::Muscles) || has(Layer::Tissue);
    let skin = &model.skin.mesh;
    let uniform = |m: crate::geometry::TriMesh, color, shading, opacity| SceneMesh {
        positions: m.positions,
        triangles: m.triangles,
        colors: MeshColors::Uniform(color),
        shading,
        opacity,
    };
    if has(Layer::Bones) {
        for m in model.bone_meshes_world() {
            s.meshes.push(uniform(m, BONE, Shading::Smooth, 1.0));
        }
    }
    if has(Layer::Muscles) {
        for m in model.muscle_meshes_world() {
            s.meshes.push(uniform(m, MUSCLE, Shading::Flat, 1.0));
        }
    }
    if has(Layer::Tissue) {
        let opacity = if has(Layer::Bones) || has(Layer::Muscles) {
            0.45
        } else {
            1.0
        };
        for m in model.tissue_meshes_world() {
            s.meshes.push(uniform(m, TISSUE, Shading::Smooth, opacity));
        }
    }
    if has(Layer::Zones) {
        s.meshes.push(SceneMesh {
            positions: skin.positions.clone(),
            triangles: skin.triangles.clone(),
            colors: MeshColors::PerVertex(
                model
                    .skin
                    .zone
                    .iter()
                    .map(|z| zone_color(*z as usize))
                    .collect(),
            ),
            shading: Shading::Smooth,
            opacity: 1.0,
        });
    } else if has(Layer::Skin) {
        s.meshes.push(SceneMesh {
            positions: skin.positions.clone(),
            triangles: skin.triangles.clone(),
            colors: MeshColors::Uniform(SKIN),
            shading: Shading::Smooth,
            opacity: if inner { 0.3 } else { 1.0 },
        });
    }
    if has(Layer::Features) {
        for f in &model.features {
            if let Some(p) = skin.positions.get(f.vertex as usize) {
                s.points.push(ScenePoint {
                    position: *p,
                    color: FEATURE,
                    radius_px: 3.5,
                    on_top: false,
                });
            }
        }
    }
    if has(Layer::Markers) {
        for m in &model.markers {
            s.points.push(ScenePoint {
                position: m.position,
                color: MARKER,
                radius_px: 6.0,
                on_top: false,
            });
        }
    }
    if has(Layer::Segments) {
        for seg in &model.segments {
            let a = seg.world_from_segment.translation;
            let b = seg.world_from_segment.transform_point3(seg.tip);
            s.polylines.push(ScenePolyline {
                points: vec![a, b],
                color: [30, 30, 30],
                width_px: 2.5,
                on_top: true,
            });
            s.points.push(ScenePoint {
                position: a,
                color: [240, 240, 240],
                radius_px: 3.0,
                on_top: true,
            });
        }
    }
    s
}

/// The markers of `model` with the given ids, in the order given.
///
/// # Errors
/// The first id the model has no marker for, named with the closest protocol id when
/// one is close (`` `l_tuber_coxe` is not a marker id of protocols/markers.csv (did you
/// mean `l_tuber_coxae`?) ``).
pub fn find_markers<'a>(model: &'a Canonical, ids: &[&str]) -> Result<Vec<&'a Marker>, String> {
    ids.iter()
        .map(|id| {
            model.markers.iter().find(|m| m.id == *id).ok_or_else(|| {
                // A marker sheet checks ids against the protocol and names the closest.
                match crate::input::MarkerSet::new().set(id, None) {
                    Err(e) => e.to_string(),
                    Ok(()) => format!("the model has no marker `{id}`"),
                }
            })
        })
        .collect()
}

/// Adds `markers` to `scene` highlighted: larger than the markers layer's dots, in a
/// bright yellow, drawn over everything (so pick a view that faces them) and each
/// labelled with its id.
pub fn highlight_markers(scene: &mut Scene, markers: &[&Marker]) {
    for m in markers {
        scene.points.push(ScenePoint {
            position: m.position,
            color: HIGHLIGHT,
            radius_px: HIGHLIGHT_RADIUS_PX,
            on_top: true,
        });
        scene.labels.push(SceneLabel {
            anchor: m.position,
            text: m.id.clone(),
            clear_px: HIGHLIGHT_RADIUS_PX,
        });
    }
}
