//! The canonical model as glTF 2.0 binary (GLB), written with `gltf::json` and read back.
//!
//! Layout: a node `canter:<name>` holds the node `skin` (mesh `skin` in world coordinates,
//! with custom vertex attributes `_ZONE` and `_FEATURE`), the segment hierarchy as nodes
//! `segment:<name>` (joint at the node origin, the bone mesh in the node's frame, tissue
//! ellipsoids as child nodes `tissue:<name>` scaling a unit sphere, and one node
//! `muscle:<name>` per muscle on its origin's segment, mesh in that frame) and a node
//! `markers` with one node `marker:<id>` per marker at its position. The model's structure
//! (segments, muscles, tissue, anchors of feature and marker vertices, zones) is stored in
//! the root `extras` under `canter`, so [`read`] restores the model exactly as it was
//! written (geometry at f32 precision).
//!
//! With an animation ([`Clip`]) the skin is skinned to the segment nodes (a glTF skin whose
//! joints are the segments; the `skin` node then sits at the scene's root, as skinned meshes
//! must) and each frame is a sparse morph target holding what the blend misses; a muscle
//! that spans a joint has such targets for how it leaves its origin's segment. Targets are
//! quantized (KHR_mesh_quantization).

use crate::geometry::TriMesh;
use crate::geometry::skinning::{Binding, Residual};
use crate::model::{Bone, Canonical, Feature, Marker, Muscle, Segment, SkinMesh, Tissue, Zone};
use glam::{DVec3, Vec3};
use gltf::json;
use gltf::json::validation::{Checked, USize64};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Version of the `extras.canter` layout; bumped when it changes incompatibly.
pub const FORMAT: u32 = 3;

/// Errors reading or writing a model file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GlbError {
    /// Not a GLB file, or not valid glTF JSON inside.
    #[error("not a valid GLB file: {0}")]
    Gltf(#[from] gltf::Error),
    /// A GLB without canter's model in its root `extras` (e.g. exported by another tool).
    #[error(
        "the file holds no canter model (root extras.canter is missing); build one with `canter canonical build`"
    )]
    NotCanter,
    /// The model structure could not be decoded.
    #[error("the canter model in the file is malformed: {0}")]
    Meta(#[from] serde_json::Error),
    /// A format version this build does not know.
    #[error(
        "canter model format {found} is not supported (this build reads {FORMAT}); write it again with this build (canter canonical build, morph or synth)"
    )]
    Version {
        /// The version found.
        found: u32,
    },
    /// A referenced accessor or buffer range is missing or the wrong shape.
    #[error("malformed model data: {0}")]
    Data(String),
    /// The file was written with some layers left out, which canter cannot read back.
    #[error(
        "this file holds only the layers {0} (written with --layers): canter reads back only \
         files with every layer; write the model again without --layers"
    )]
    Layers(String),
}

/// Which layers a file carries besides the skin (and the segment nodes, its joints).
/// canter reads back only files with every layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layers {
    /// One mesh per bone, under a `bones` node (on its segment's copy there).
    pub bones: bool,
    /// One mesh per muscle, under a `muscles` node (on the copy of the segment of the
    /// attachment it rides).
    pub muscles: bool,
    /// The tissue ellipsoids, under a `tissue` node (on their segments' copies).
    pub tissue: bool,
    /// One empty node per marker, under a `markers` node.
    pub markers: bool,
}

impl Default for Layers {
    fn default() -> Self {
        Layers::ALL
    }
}

impl Layers {
    /// Every layer: what canter writes unless told otherwise, and the only files it reads.
    pub const ALL: Layers = Layers {
        bones: true,
        muscles: true,
        tissue: true,
        markers: true,
    };

    /// The layer names a `--layers` list takes.
    pub const NAMES: [&'static str; 5] = ["skin", "bones", "muscles", "tissue", "markers"];

    /// Parses `all` or a comma-separated list of [`Layers::NAMES`] (the skin is always
    /// written, named or not).
    pub fn parse(list: &str) -> Result<Layers, String> {
        if list.trim() == "all" {
            return Ok(Layers::ALL);
        }
        let mut l = Layers {
            bones: false,
            muscles: false,
            tissue: false,
            markers: false,
        };
        for name in list.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            match name {
                "skin" => {}
                "bones" => l.bones = true,
                "muscles" => l.muscles = true,
                "tissue" => l.tissue = true,
                "markers" => l.markers = true,
                other => {
                    return Err(format!(
                        "unknown layer `{other}`: the file's layers are all or a list of {}",
                        Layers::NAMES.join(", ")
                    ));
                }
            }
        }
        Ok(l)
    }

    /// The names of the layers carried, the skin first.
    pub fn names(&self) -> Vec<&'static str> {
        let on = [true, self.bones, self.muscles, self.tissue, self.markers];
        Layers::NAMES
            .iter()
            .zip(on)
            .filter(|(_, on)| *on)
            .map(|(n, _)| *n)
            .collect()
    }
}

#[derive(Serialize, Deserialize)]
struct BoneRef {
    name: String,
    segment: usize,
    mesh: usize,
}

#[derive(Serialize, Deserialize)]
struct Meta {
    format: u32,
    name: String,
    segments: Vec<Segment>,
    bones: Vec<BoneRef>,
    muscles: Vec<Muscle>,
    tissues: Vec<Tissue>,
    features: Vec<Feature>,
    markers: Vec<Marker>,
    zones: Vec<Zone>,
    #[serde(default)]
    morph: crate::morph::MorphRules,
    skin_mesh: Option<usize>,
    /// The layers written, when not all of them (`--layers`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    layers: Vec<String>,
}

#[derive(Serialize)]
struct Extras<'a> {
    canter: &'a Meta,
}

#[derive(Deserialize)]
struct ExtrasIn<T> {
    canter: Option<T>,
}

/// Just the version, read before the rest so that a file of another layout gets a version
/// error rather than a decoding error about some field.
#[derive(Deserialize)]
struct Version {
    format: u32,
}

struct Writer {
    root: json::Root,
    bin: Vec<u8>,
    /// Whether an accessor needs KHR_mesh_quantization.
    quantized: bool,
}

/// A residual morph target leaves out vertices that the skinning places within this
/// distance, metres: invisible at a horse's scale, and what keeps a walk's file small.
pub const POSITION_TOLERANCE: f64 = 2e-3;

/// ...and whose normal the skinning turns to within this (length of the difference of unit
/// normals, about 8.6°).
pub const NORMAL_TOLERANCE: f64 = 0.15;

/// ...and keeps every vertex whose left-out displacement would draw the surface more than
/// this far to the wrong side, metres: the skin inward, a component outward. The walk's
/// skin stands 1 mm over the components, so a left-out 2 mm would show them through it.
pub const SIDE_TOLERANCE: f64 = 2.5e-4;

/// Which way a mesh must not be drawn by a left-out displacement: the skin not inside
/// where it is computed (at the vertices near a component), a component not outside.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Keep<'a> {
    /// The skin: none of these vertices (increasing) drawn inward.
    Outside(&'a [u32]),
    /// A component under the skin: no vertex drawn outward.
    Inside,
}

impl Keep<'_> {
    /// Whether leaving out displacement `d` at vertex `v`, whose normal is `n`, draws it
    /// to the side it must not be on.
    fn crosses(self, v: usize, d: DVec3, n: DVec3) -> bool {
        let along = d.dot(n);
        match self {
            Keep::Outside(close) => {
                along > SIDE_TOLERANCE && close.binary_search(&(v as u32)).is_ok()
            }
            Keep::Inside => along < -SIDE_TOLERANCE,
        }
    }

    /// The vertices a residual target keeps ([`over`], and those [`Keep::crosses`] picks):
    /// position displacements `dp`, normal displacements `dn` from the rest `normals`.
    fn moved(self, dp: &[DVec3], dn: &[DVec3], normals: &[DVec3]) -> Vec<u32> {
        over_or(dp, POSITION_TOLERANCE, |v| {
            let rest = normals.get(v).copied().unwrap_or_default();
            let n = (rest + dn.get(v).copied().unwrap_or_default()).normalize_or_zero();
            self.crosses(v, dp[v], n)
        })
    }
}

/// The vertices whose displacement in `d` exceeds `tolerance`, increasing; at least the
/// largest one (a sparse accessor has one entry or more, and the gltf crate wants every
/// accessor to have data).
fn over(d: &[DVec3], tolerance: f64) -> Vec<u32> {
    over_or(d, tolerance, |_| false)
}

/// [`over`], also keeping the vertices `keep` picks.
fn over_or(d: &[DVec3], tolerance: f64, keep: impl Fn(usize) -> bool) -> Vec<u32> {
    let kept: Vec<u32> = (0..d.len() as u32)
        .filter(|&v| d[v as usize].length() > tolerance || keep(v as usize))
        .collect();
    if !kept.is_empty() || d.is_empty() {
        return kept;
    }
    let largest = (0..d.len())
        .max_by(|&a, &b| d[a].length_squared().total_cmp(&d[b].length_squared()))
        .unwrap_or(0);
    vec![largest as u32]
}

/// Muscle `mi`'s mesh (world, rest) in segment `carrier`'s rest frame, and per target how
/// it leaves that frame ([`on_segment`]).
fn muscle_on(
    mesh: &TriMesh,
    mi: usize,
    carrier: usize,
    rest_world: &[glam::DAffine3],
    globals: &[Vec<glam::DAffine3>],
    clip: Option<&Clip>,
) -> (TriMesh, Vec<Residual>) {
    let posed: Vec<&[DVec3]> = clip
        .map(|c| {
            c.muscles
                .iter()
                .filter_map(|f| f.get(mi).map(|p| &p[..]))
                .collect()
        })
        .unwrap_or_default();
    on_segment(mesh, carrier, rest_world, globals, &posed)
}

/// `mesh` (world, rest) in segment `carrier`'s rest frame, and per target (`posed`, its
/// positions in the top node's frame, with the segments at `globals`) how it leaves that
/// frame: what a morph target on a mesh riding the segment's node must hold.
fn on_segment(
    mesh: &TriMesh,
    carrier: usize,
    rest_world: &[glam::DAffine3],
    globals: &[Vec<glam::DAffine3>],
    posed: &[&[DVec3]],
) -> (TriMesh, Vec<Residual>) {
    let to_local = rest_world
        .get(carrier)
        .copied()
        .unwrap_or_default()
        .inverse();
    let local = TriMesh::new(
        mesh.positions
            .iter()
            .map(|p| to_local.transform_point3(*p))
            .collect(),
        mesh.triangles.clone(),
    );
    let local_normals = local.vertex_normals();
    let residuals = posed
        .iter()
        .zip(globals)
        .filter_map(|(posed, g)| {
            let back = g.get(carrier)?.inverse();
            let posed = TriMesh::new(
                posed.iter().map(|p| back.transform_point3(*p)).collect(),
                mesh.triangles.clone(),
            );
            let dp = posed
                .positions
                .iter()
                .zip(&local.positions)
                .map(|(a, b)| *a - *b)
                .collect();
            let dn = posed
                .vertex_normals()
                .iter()
                .zip(&local_normals)
                .map(|(a, b)| *a - *b)
                .collect();
            Some(Residual {
                positions: dp,
                normals: dn,
            })
        })
        .collect();
    (local, residuals)
}

/// Vertices a set of residual targets on a component keeps over all targets (those it
/// would leave out of the skin's side, or whose normal turns): none means the component
/// rides its node as it is.
fn kept_by(residuals: &[Residual], normals: &[DVec3]) -> usize {
    residuals
        .iter()
        .map(|r| {
            let moved = Keep::Inside.moved(&r.positions, &r.normals, normals);
            let turned = r.normals.iter().filter(|d| d.length() > NORMAL_TOLERANCE);
            // `moved` holds one vertex even when nothing moves.
            let moved = moved
                .iter()
                .filter(|&&v| r.positions[v as usize].length() > SIDE_TOLERANCE)
                .count();
            moved + turned.count()
        })
        .sum()
}

/// `binding` with its weights as the file stores them.
fn as_stored(binding: &Binding) -> Binding {
    let (joints, weights) = binding
        .joints
        .iter()
        .zip(&binding.weights)
        .map(|(j, w)| {
            let (j, b) = weight_bytes(j, w);
            (j, b.map(|x| x as f32 / 255.0))
        })
        .unzip();
    Binding { joints, weights }
}

/// One vertex's joints and weights as glTF stores them: weights as bytes summing to 255
/// exactly (the largest takes the rounding), unused slots (weight 0) on joint 0.
fn weight_bytes(joints: &[u16; 4], weights: &[f32; 4]) -> ([u16; 4], [u8; 4]) {
    let total: f32 = weights.iter().map(|w| w.max(0.0)).sum();
    let mut b = [0u8; 4];
    for k in 0..4 {
        b[k] = if total > 0.0 {
            (weights[k].max(0.0) / total * 255.0).round() as u8
        } else {
            0
        };
    }
    let big = (0..4)
        .max_by(|&a, &c| weights[a].total_cmp(&weights[c]))
        .unwrap_or(0);
    let rest: u32 = (0..4).filter(|&k| k != big).map(|k| b[k] as u32).sum();
    b[big] = 255u32.saturating_sub(rest).min(255) as u8;
    let mut j = *joints;
    for k in 0..4 {
        if b[k] == 0 {
            j[k] = 0;
        }
    }
    (j, b)
}

fn v32(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl Writer {
    fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            target: target.map(Checked::Valid),
            name: None,
            extensions: None,
            extras: Default::default(),
        })
    }

    fn accessor(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        target: json::buffer::Target,
        bounds: Option<([f32; 3], [f32; 3])>,
    ) -> json::Index<json::Accessor> {
        let bounds = bounds.map(|b| (serde_json::json!(b.0), serde_json::json!(b.1)));
        self.accessor_in(bytes, count, component, type_, Some(target), bounds)
    }

    fn accessor_in(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        target: Option<json::buffer::Target>,
        bounds: Option<(serde_json::Value, serde_json::Value)>,
    ) -> json::Index<json::Accessor> {
        let view = self.view(bytes, target);
        self.root.push(accessor_json(
            Some(view),
            count,
            (component, type_),
            false,
            None,
            bounds,
        ))
    }

    fn vec3s(&mut self, v: &[[f32; 3]], with_bounds: bool) -> json::Index<json::Accessor> {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        let mut bytes = Vec::with_capacity(v.len() * 12);
        for p in v {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
                bytes.extend_from_slice(&p[k].to_le_bytes());
            }
        }
        use json::accessor::{ComponentType, Type};
        self.accessor(
            &bytes,
            v.len(),
            ComponentType::F32,
            Type::Vec3,
            json::buffer::Target::ArrayBuffer,
            with_bounds.then_some((lo, hi)),
        )
    }

    fn floats(&mut self, v: &[f32]) -> json::Index<json::Accessor> {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        use json::accessor::{ComponentType, Type};
        self.accessor(
            &bytes,
            v.len(),
            ComponentType::F32,
            Type::Scalar,
            json::buffer::Target::ArrayBuffer,
            None,
        )
    }

    fn indices(&mut self, tris: &[[u32; 3]]) -> json::Index<json::Accessor> {
        let bytes: Vec<u8> = tris
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect();
        use json::accessor::{ComponentType, Type};
        self.accessor(
            &bytes,
            tris.len() * 3,
            ComponentType::U32,
            Type::Scalar,
            json::buffer::Target::ElementArrayBuffer,
            None,
        )
    }

    fn material(
        &mut self,
        name: &str,
        rgba: [f32; 4],
        roughness: f32,
    ) -> json::Index<json::Material> {
        self.root.push(json::Material {
            name: Some(name.to_string()),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor(rgba),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(roughness),
                ..Default::default()
            },
            ..Default::default()
        })
    }

    /// A sparse accessor of `count` elements, zero but for `indices` (increasing), whose
    /// values are `values` (already encoded as `component`).
    #[allow(clippy::too_many_arguments)]
    fn sparse(
        &mut self,
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        normalized: bool,
        indices: &[u32],
        values: &[u8],
        bounds: Option<(serde_json::Value, serde_json::Value)>,
    ) -> json::Index<json::Accessor> {
        use json::accessor::{ComponentType, sparse};
        let sparse = (!indices.is_empty()).then(|| {
            let index_bytes: Vec<u8> = indices.iter().flat_map(|i| i.to_le_bytes()).collect();
            let iv = self.view(&index_bytes, None);
            let vv = self.view(values, None);
            sparse::Sparse {
                count: USize64(indices.len() as u64),
                indices: sparse::Indices {
                    buffer_view: iv,
                    byte_offset: USize64(0),
                    component_type: Checked::Valid(json::accessor::IndexComponentType(
                        ComponentType::U32,
                    )),
                    extensions: None,
                    extras: Default::default(),
                },
                values: sparse::Values {
                    buffer_view: vv,
                    byte_offset: USize64(0),
                    extensions: None,
                    extras: Default::default(),
                },
                extensions: None,
                extras: Default::default(),
            }
        });
        self.root.push(accessor_json(
            None,
            count,
            (component, type_),
            normalized,
            sparse,
            bounds,
        ))
    }

    /// One morph target from residual displacements: the vertices whose position moves by
    /// more than [`POSITION_TOLERANCE`] or whose normal turns by more than
    /// [`NORMAL_TOLERANCE`], positions as normalised shorts (30 µm steps within ±1 m; floats
    /// beyond) and normals as normalised bytes (KHR_mesh_quantization), stored sparse.
    /// A vertex that leaving out would draw to the wrong side of its normal `normals`
    /// (`keep`, [`SIDE_TOLERANCE`]) is kept however little it moves.
    fn residual_target(
        &mut self,
        dp: &[DVec3],
        dn: &[DVec3],
        normals: &[DVec3],
        keep: Keep,
    ) -> json::mesh::MorphTarget {
        use json::accessor::{ComponentType, Type};
        let count = dp.len();
        let kept = keep.moved(dp, dn, normals);
        let reach = kept
            .iter()
            .map(|&v| dp[v as usize].abs().max_element())
            .fold(0.0, f64::max);
        let positions = if reach < 1.0 {
            let q: Vec<[i16; 3]> = kept
                .iter()
                .map(|&v| {
                    dp[v as usize]
                        .to_array()
                        .map(|x| (x * 32767.0).round() as i16)
                })
                .collect();
            let mut lo = [0i16; 3];
            let mut hi = [0i16; 3];
            for p in &q {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            if kept.len() == count {
                lo = q
                    .iter()
                    .fold([i16::MAX; 3], |a, p| [0, 1, 2].map(|k| a[k].min(p[k])));
                hi = q
                    .iter()
                    .fold([i16::MIN; 3], |a, p| [0, 1, 2].map(|k| a[k].max(p[k])));
            }
            self.quantized = true;
            let bytes: Vec<u8> = q.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            self.sparse(
                count,
                ComponentType::I16,
                Type::Vec3,
                true,
                &kept,
                &bytes,
                Some((serde_json::json!(lo), serde_json::json!(hi))),
            )
        } else {
            let f: Vec<[f32; 3]> = kept.iter().map(|&v| v32(dp[v as usize])).collect();
            let mut lo = [0f32; 3];
            let mut hi = [0f32; 3];
            for p in &f {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            let bytes: Vec<u8> = f.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            self.sparse(
                count,
                ComponentType::F32,
                Type::Vec3,
                false,
                &kept,
                &bytes,
                Some((serde_json::json!(lo), serde_json::json!(hi))),
            )
        };
        let turned = over(dn, NORMAL_TOLERANCE);
        let bytes: Vec<u8> = turned
            .iter()
            .flat_map(|&v| {
                dn[v as usize]
                    .to_array()
                    .map(|x| (x.clamp(-1.0, 1.0) * 127.0).round() as i8 as u8)
            })
            .collect();
        if !turned.is_empty() {
            self.quantized = true;
        }
        let normals = self.sparse(
            count,
            ComponentType::I8,
            Type::Vec3,
            true,
            &turned,
            &bytes,
            None,
        );
        json::mesh::MorphTarget {
            positions: Some(positions),
            normals: Some(normals),
            tangents: None,
        }
    }

    /// Unit normals as normalised bytes, 4 bytes a vertex (KHR_mesh_quantization).
    fn normals_i8(&mut self, n: &[DVec3]) -> json::Index<json::Accessor> {
        use json::accessor::{ComponentType, Type};
        let bytes: Vec<u8> = n
            .iter()
            .flat_map(|v| {
                let [x, y, z] = v
                    .to_array()
                    .map(|c| (c.clamp(-1.0, 1.0) * 127.0).round() as i8 as u8);
                [x, y, z, 0]
            })
            .collect();
        self.quantized = true;
        let view = self.view(&bytes, Some(json::buffer::Target::ArrayBuffer));
        if let Some(v) = self.root.buffer_views.get_mut(view.value()) {
            v.byte_stride = Some(json::buffer::Stride(4));
        }
        self.root.push(accessor_json(
            Some(view),
            n.len(),
            (ComponentType::I8, Type::Vec3),
            true,
            None,
            None,
        ))
    }

    /// `JOINTS_0` (unsigned bytes, or shorts past 256 segments) and `WEIGHTS_0` (normalised
    /// unsigned bytes summing to 255) of `binding`.
    fn joints_weights(
        &mut self,
        binding: &Binding,
    ) -> (json::Index<json::Accessor>, json::Index<json::Accessor>) {
        use json::accessor::{ComponentType, Type};
        let wide = binding.joints.iter().flatten().any(|&j| j > u8::MAX as u16);
        let mut jb = Vec::with_capacity(binding.joints.len() * if wide { 8 } else { 4 });
        let mut wb = Vec::with_capacity(binding.weights.len() * 4);
        for (j, w) in binding.joints.iter().zip(&binding.weights) {
            let (j, w) = weight_bytes(j, w);
            for x in j {
                if wide {
                    jb.extend_from_slice(&x.to_le_bytes());
                } else {
                    jb.push(x as u8);
                }
            }
            wb.extend_from_slice(&w);
        }
        let n = binding.joints.len();
        let joints = self.accessor_in(
            &jb,
            n,
            if wide {
                ComponentType::U16
            } else {
                ComponentType::U8
            },
            Type::Vec4,
            Some(json::buffer::Target::ArrayBuffer),
            None,
        );
        let weights = self.accessor_in(
            &wb,
            n,
            ComponentType::U8,
            Type::Vec4,
            Some(json::buffer::Target::ArrayBuffer),
            None,
        );
        if let Some(a) = self.root.accessors.get_mut(weights.value()) {
            a.normalized = true;
        }
        (joints, weights)
    }

    fn mesh(
        &mut self,
        name: &str,
        mesh: &TriMesh,
        material: json::Index<json::Material>,
        extra: Vec<(&str, json::Index<json::Accessor>)>,
    ) -> json::Index<json::Mesh> {
        self.mesh_with_targets(name, mesh, material, extra, None, &[], None)
    }

    /// A mesh with one morph target per entry of `residuals` (position and normal
    /// displacements from the rest mesh, before any skinning), and `skinned` joints and
    /// weights if given. Targets that move nothing are still written (they keep the frame
    /// numbering), as accessors of zeros. `close`, per target, lists the vertices of a
    /// skin that must not be drawn inward ([`Keep::Outside`]); without it the mesh is a
    /// component, not to be drawn outward.
    #[allow(clippy::too_many_arguments)]
    fn mesh_with_targets(
        &mut self,
        name: &str,
        mesh: &TriMesh,
        material: json::Index<json::Material>,
        extra: Vec<(&str, json::Index<json::Accessor>)>,
        skinned: Option<&Binding>,
        residuals: &[Residual],
        close: Option<&[Vec<u32>]>,
    ) -> json::Index<json::Mesh> {
        let rest_normals = mesh.vertex_normals();
        let morph: Vec<json::mesh::MorphTarget> = residuals
            .iter()
            .enumerate()
            .map(|(t, r)| {
                let keep = match close {
                    Some(c) => Keep::Outside(c.get(t).map_or(&[], |v| &v[..])),
                    None => Keep::Inside,
                };
                self.residual_target(&r.positions, &r.normals, &rest_normals, keep)
            })
            .collect();
        let weights = (!morph.is_empty()).then(|| vec![0.0; morph.len()]);
        // Target names by the convention Blender and three.js read (mesh extras).
        let names = if morph.is_empty() {
            None
        } else {
            let names: Vec<String> = (0..morph.len()).map(|i| format!("frame {i}")).collect();
            serde_json::value::to_raw_value(&serde_json::json!({ "targetNames": names })).ok()
        };
        let targets = (!morph.is_empty()).then_some(morph);
        let pos: Vec<[f32; 3]> = mesh.positions.iter().map(|p| v32(*p)).collect();
        let nrm: Vec<[f32; 3]> = rest_normals.iter().map(|n| v32(*n)).collect();
        let mut attributes = BTreeMap::new();
        attributes.insert(
            Checked::Valid(json::mesh::Semantic::Positions),
            self.vec3s(&pos, true),
        );
        let normals = if skinned.is_some() {
            self.normals_i8(&rest_normals)
        } else {
            self.vec3s(&nrm, false)
        };
        attributes.insert(Checked::Valid(json::mesh::Semantic::Normals), normals);
        if let Some(b) = skinned {
            let (j, w) = self.joints_weights(b);
            attributes.insert(Checked::Valid(json::mesh::Semantic::Joints(0)), j);
            attributes.insert(Checked::Valid(json::mesh::Semantic::Weights(0)), w);
        }
        for (k, a) in extra {
            attributes.insert(
                Checked::Valid(json::mesh::Semantic::Extras(
                    k.trim_start_matches('_').to_string(),
                )),
                a,
            );
        }
        let indices = Some(self.indices(&mesh.triangles));
        self.root.push(json::Mesh {
            name: Some(name.to_string()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                indices,
                material: Some(material),
                mode: Checked::Valid(json::mesh::Mode::Triangles),
                targets,
                extensions: None,
                extras: Default::default(),
            }],
            weights,
            extensions: None,
            extras: names,
        })
    }
}

/// An accessor of `count` elements of `kind` (component and element type) in `view` (none:
/// zeros, or what `sparse` sets), `normalized` integers or not, with `bounds` (min, max).
fn accessor_json(
    view: Option<json::Index<json::buffer::View>>,
    count: usize,
    kind: (json::accessor::ComponentType, json::accessor::Type),
    normalized: bool,
    sparse: Option<json::accessor::sparse::Sparse>,
    bounds: Option<(serde_json::Value, serde_json::Value)>,
) -> json::Accessor {
    let (min, max) = bounds.unzip();
    json::Accessor {
        buffer_view: view,
        byte_offset: None,
        count: USize64(count as u64),
        component_type: Checked::Valid(json::accessor::GenericComponentType(kind.0)),
        type_: Checked::Valid(kind.1),
        min,
        max,
        normalized,
        sparse,
        name: None,
        extensions: None,
        extras: Default::default(),
    }
}

fn node(name: String) -> json::Node {
    json::Node {
        name: Some(name),
        ..Default::default()
    }
}

fn trs(node: &mut json::Node, t: DVec3, r: glam::DQuat, s: Option<DVec3>) {
    node.translation = Some(v32(t));
    let q = r.normalize();
    node.rotation = Some(json::scene::UnitQuaternion([
        q.x as f32, q.y as f32, q.z as f32, q.w as f32,
    ]));
    node.scale = s.map(v32);
}

/// An animation stored with a model, in the layout stock viewers play: node TRS keys
/// for the segments (rigid bones and tissue follow), a translation key on the model's
/// top node for the body's travel, and morph targets for what deforms (the skin and the
/// muscles), one target per distinct frame with weights keyed one-hot.
#[derive(Clone, Debug, Default)]
pub struct Clip {
    /// Animation name.
    pub name: String,
    /// Key times, seconds, increasing.
    pub times: Vec<f32>,
    /// Per key: translation of the model's top node.
    pub travel: Vec<DVec3>,
    /// Per key: each segment's transform relative to its parent node (the root's relative
    /// to the top node). Rigid.
    pub segments: Vec<Vec<glam::DAffine3>>,
    /// Per key: the morph target it shows.
    pub target_of_key: Vec<usize>,
    /// Per target: skin vertex positions in the top node's frame.
    pub skin: Vec<Vec<DVec3>>,
    /// Per target: the skin vertices (increasing) so near a component that the file keeps
    /// their displacement however small where leaving it out would draw them inward.
    pub skin_close: Vec<Vec<u32>>,
    /// Per target, per muscle: the muscle mesh's vertex positions, top node's frame.
    pub muscles: Vec<Vec<Vec<DVec3>>>,
    /// Per target, per tissue: the ellipsoid's mesh ([`Canonical::soft_tissue_meshes_at`]) as it
    /// gives way to the skin, top node's frame; empty: every tissue rides its segment.
    pub tissues: Vec<Vec<Vec<DVec3>>>,
    /// Per key: each marker's position in the top node's frame.
    pub markers: Vec<Vec<DVec3>>,
    /// How the skin follows the segments in the file (glTF skinning); each target stores
    /// what this blend misses. Empty: the skin rides the root segment.
    pub skin_binding: Binding,
}

impl Clip {
    /// Per target: every segment's transform in the top node's frame, at the first key
    /// that shows the target (the model's rest where no key does).
    pub fn target_globals(&self, model: &Canonical) -> Vec<Vec<glam::DAffine3>> {
        (0..self.skin.len())
            .map(|t| {
                let key = self.target_of_key.iter().position(|&x| x == t);
                match key.and_then(|k| self.segments.get(k)) {
                    Some(rel) if rel.len() == model.segments.len() => {
                        let mut g: Vec<glam::DAffine3> = Vec::with_capacity(rel.len());
                        for (s, r) in model.segments.iter().zip(rel) {
                            let parent = s.parent.and_then(|p| g.get(p)).copied();
                            g.push(parent.map_or(*r, |p| p * *r));
                        }
                        g
                    }
                    _ => model.rest_transforms(),
                }
            })
            .collect()
    }

    /// Each segment's rest-to-pose motion for every set of `globals` (from
    /// [`Clip::target_globals`]).
    pub fn motions(model: &Canonical, globals: &[Vec<glam::DAffine3>]) -> Vec<Vec<glam::DAffine3>> {
        let rest = model.rest_transforms();
        globals
            .iter()
            .map(|g| g.iter().zip(&rest).map(|(a, r)| *a * r.inverse()).collect())
            .collect()
    }
}

/// Encodes `model` as GLB bytes. Deterministic: the same model gives the same bytes.
pub fn write(model: &Canonical) -> Result<Vec<u8>, GlbError> {
    write_with(model, None)
}

/// Encodes `model` with `clip` (if any) as GLB bytes; [`read`] reads the model back in
/// its rest pose.
pub fn write_with(model: &Canonical, clip: Option<&Clip>) -> Result<Vec<u8>, GlbError> {
    write_layers(model, clip, Layers::ALL)
}

/// A layer of components under its own node in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Group {
    Bones,
    Muscles,
    Tissue,
}

impl Group {
    /// The group node's name, which its segment copies (`bones@l_femur`) start with.
    fn name(self) -> &'static str {
        match self {
            Group::Bones => "bones",
            Group::Muscles => "muscles",
            Group::Tissue => "tissue",
        }
    }
}

/// `carried` with every ancestor of a carried segment of `model` marked too.
fn with_ancestors(model: &Canonical, carried: &[bool]) -> Vec<bool> {
    let mut needed = carried.to_vec();
    for (i, &c) in carried.iter().enumerate() {
        let mut at = if c { model.segments[i].parent } else { None };
        while let Some(p) = at {
            if needed[p] {
                break;
            }
            needed[p] = true;
            at = model.segments[p].parent;
        }
    }
    needed
}

/// [`write_with`] carrying only `layers` besides the skin: a lighter file for a viewer
/// that should show the horse alone. [`read`] refuses such a file.
pub fn write_layers(
    model: &Canonical,
    clip: Option<&Clip>,
    layers: Layers,
) -> Result<Vec<u8>, GlbError> {
    if let Some(c) = clip {
        check_clip(model, c)?;
    }
    let mut w = Writer {
        root: json::Root::default(),
        bin: Vec::new(),
        quantized: false,
    };
    w.root.asset.generator = Some(format!("canter {}", env!("CARGO_PKG_VERSION")));
    let skin_m = w.material("skin", [0.45, 0.27, 0.15, 1.0], 0.7);
    let bone_m = w.material("bone", [0.9, 0.87, 0.78, 1.0], 0.6);
    let muscle_m = w.material("muscle", [0.7, 0.2, 0.18, 1.0], 0.5);
    let tissue_m = w.material("tissue", [0.88, 0.74, 0.47, 1.0], 0.8);

    // Per target of the clip: every segment in the top node's frame, and its motion from
    // rest.
    let rest_world = model.rest_transforms();
    let globals = clip.map(|c| c.target_globals(model)).unwrap_or_default();
    let motions = Clip::motions(model, &globals);

    // Skin: with a clip it is skinned to the segments, and each frame's morph target
    // holds what the blend misses.
    let zone: Vec<f32> = model.skin.zone.iter().map(|z| *z as f32).collect();
    let feature: Vec<f32> = model
        .feature_flags()
        .iter()
        .map(|f| if *f { 1.0 } else { 0.0 })
        .collect();
    let root_segment = model.segments.iter().position(|s| s.parent.is_none());
    // The residuals are taken against the weights as the file stores them (bytes).
    let skin_binding = clip.map(|c| {
        let n = model.skin.mesh.positions.len();
        if c.skin_binding.joints.len() == n {
            as_stored(&c.skin_binding)
        } else {
            Binding::rigid(root_segment.unwrap_or(0) as u16, n)
        }
    });
    // A model whose skin is not morphed yet has none: glTF has no empty meshes.
    let skin_mesh = (!model.skin.mesh.triangles.is_empty()).then(|| {
        let rest = &model.skin.mesh.positions;
        let rest_normals = model.skin.mesh.vertex_normals();
        let residuals: Vec<Residual> = match (clip, &skin_binding) {
            (Some(c), Some(b)) => c
                .skin
                .par_iter()
                .zip(&motions)
                .map(|(posed, m)| {
                    let posed_normals =
                        TriMesh::new(posed.clone(), model.skin.mesh.triangles.clone())
                            .vertex_normals();
                    b.residuals(rest, posed, &rest_normals, &posed_normals, m)
                })
                .collect(),
            _ => Vec::new(),
        };
        let za = w.floats(&zone);
        let fa = w.floats(&feature);
        w.mesh_with_targets(
            "skin",
            &model.skin.mesh,
            skin_m,
            vec![("_ZONE", za), ("_FEATURE", fa)],
            skin_binding.as_ref(),
            &residuals,
            clip.map(|c| &c.skin_close[..]),
        )
    });
    let skin_node = skin_mesh.map(|m| json::Node {
        mesh: Some(m),
        ..node("skin".into())
    });

    // Bones, then segments (nodes pushed in segment order so indices are predictable).
    let mut bone_refs = Vec::new();
    let mut bone_mesh_of = vec![None; model.segments.len()];
    for b in model.bones.iter().filter(|_| layers.bones) {
        let m = w.mesh(&format!("bone:{}", b.name), &b.mesh, bone_m, vec![]);
        bone_mesh_of[b.segment] = Some(m);
        bone_refs.push(BoneRef {
            name: b.name.clone(),
            segment: b.segment,
            mesh: m.value(),
        });
    }
    let sphere = crate::geometry::shapes::ellipsoid(DVec3::ZERO, DVec3::ONE, 24, 12);
    let unit = layers
        .tissue
        .then(|| w.mesh("tissue:unit_sphere", &sphere, tissue_m, vec![]));

    let mut nodes: Vec<json::Node> = Vec::new();
    let mut children: Vec<Vec<u32>> = vec![Vec::new(); model.segments.len()];
    let first_segment_node = 1u32; // node 0 is the model root
    for (i, s) in model.segments.iter().enumerate() {
        let mut n = node(format!("segment:{}", s.name));
        let (_, r, t) = s.parent_from_segment.to_scale_rotation_translation();
        trs(&mut n, t, r, None);
        nodes.push(n);
        if let Some(p) = s.parent {
            children[p].push(first_segment_node + i as u32);
        }
    }
    let mut extra_nodes: Vec<json::Node> = Vec::new();
    let base_extra = first_segment_node + model.segments.len() as u32;
    // Nodes whose mesh changes shape over the clip (one morph target per frame).
    let mut shaped = Vec::new();
    // Component nodes and the segment whose copy in their layer's group carries them.
    let mut hung: Vec<(Group, usize, u32)> = Vec::new();
    let tissue_meshes = match clip {
        Some(c) if unit.is_some() && !c.tissues.is_empty() => {
            model.soft_tissue_meshes_at(&rest_world)
        }
        _ => Vec::new(),
    };
    for (ti, t) in model.tissues.iter().enumerate().filter(|_| unit.is_some()) {
        let mut n = node(format!("tissue:{}", t.name));
        let at = base_extra + extra_nodes.len() as u32;
        // A tissue that gives way to the skin somewhere in the clip carries its own mesh
        // in its segment's frame, with a target per frame; the others scale the sphere.
        let given = tissue_meshes.get(ti).and_then(|mesh| {
            let posed: Vec<&[DVec3]> = clip?
                .tissues
                .iter()
                .filter_map(|f| f.get(ti).map(|p| &p[..]))
                .collect();
            let (local, residuals) = on_segment(mesh, t.segment, &rest_world, &globals, &posed);
            (kept_by(&residuals, &local.vertex_normals()) > 0).then_some((local, residuals))
        });
        match given {
            Some((local, residuals)) => {
                n.mesh = Some(w.mesh_with_targets(
                    &format!("tissue:{}", t.name),
                    &local,
                    tissue_m,
                    vec![],
                    None,
                    &residuals,
                    None,
                ));
                shaped.push(at);
            }
            None => {
                trs(&mut n, t.center, t.rotation, Some(t.radii));
                n.mesh = unit;
            }
        }
        hung.push((Group::Tissue, t.segment, at));
        extra_nodes.push(n);
    }
    // Each muscle rides the node of one of its attachments' segments (its mesh in that
    // frame): the one that leaves the fewest vertices to its morph targets, which hold how
    // a muscle spanning a joint leaves that segment in each frame.
    let muscle_meshes = if layers.muscles {
        model.muscle_meshes_world()
    } else {
        Vec::new()
    };
    for (mi, (m, mesh)) in model.muscles.iter().zip(muscle_meshes).enumerate() {
        let mut carriers: Vec<usize> = m.attachments.iter().map(|a| a.segment).collect();
        carriers.dedup();
        let mut best: Option<(usize, usize, TriMesh, Vec<Residual>)> = None;
        for &carrier in &carriers {
            let (local, residuals) = muscle_on(&mesh, mi, carrier, &rest_world, &globals, clip);
            let left = kept_by(&residuals, &local.vertex_normals());
            if best.as_ref().is_none_or(|b| left < b.1) {
                best = Some((carrier, left, local, residuals));
            }
        }
        let Some((carrier, left, local, residuals)) = best else {
            continue;
        };
        let moves = left > 0;
        let residuals = if moves { residuals } else { Vec::new() };
        let mesh_i = w.mesh_with_targets(
            &format!("muscle:{}", m.name),
            &local,
            muscle_m,
            vec![],
            None,
            &residuals,
            None,
        );
        let mut n = node(format!("muscle:{}", m.name));
        n.mesh = Some(mesh_i);
        let at = base_extra + extra_nodes.len() as u32;
        if moves {
            shaped.push(at);
        }
        hung.push((Group::Muscles, carrier, at));
        extra_nodes.push(n);
    }
    // Each layer of components under a node of its own, on copies of the segments that
    // carry it (and of their ancestors), animated as the segments are: a viewer shows or
    // hides a layer by one node, and the segments themselves stay the skin's joints.
    let mut copies: Vec<(usize, u32)> = Vec::new();
    let mut groups: Vec<u32> = Vec::new();
    for layer in [Group::Bones, Group::Muscles, Group::Tissue] {
        let mut carried = vec![false; model.segments.len()];
        for (l, seg, _) in &hung {
            if *l == layer
                && let Some(c) = carried.get_mut(*seg)
            {
                *c = true;
            }
        }
        if layer == Group::Bones {
            for (c, m) in carried.iter_mut().zip(&bone_mesh_of) {
                *c = m.is_some();
            }
        }
        let needed = with_ancestors(model, &carried);
        if !needed.contains(&true) {
            continue;
        }
        let mut copy_of: Vec<Option<u32>> = vec![None; model.segments.len()];
        let mut kids: Vec<Vec<u32>> = vec![Vec::new(); model.segments.len()];
        let mut tops = Vec::new();
        let first = base_extra + extra_nodes.len() as u32;
        let order: Vec<usize> = (0..model.segments.len()).filter(|&i| needed[i]).collect();
        for (k, &i) in order.iter().enumerate() {
            copy_of[i] = Some(first + k as u32);
        }
        for &i in &order {
            let s = &model.segments[i];
            let at = copy_of[i].unwrap_or(0);
            match s.parent.and_then(|p| copy_of[p].map(|c| (p, c))) {
                Some((p, _)) => kids[p].push(at),
                None => tops.push(at),
            }
            copies.push((i, at));
        }
        for (l, seg, at) in &hung {
            if *l == layer {
                kids[*seg].push(*at);
            }
        }
        for &i in &order {
            let s = &model.segments[i];
            let mut n = node(format!("{}@{}", layer.name(), s.name));
            let (_, r, t) = s.parent_from_segment.to_scale_rotation_translation();
            trs(&mut n, t, r, None);
            if layer == Group::Bones {
                n.mesh = bone_mesh_of[i];
            }
            if !kids[i].is_empty() {
                n.children = Some(kids[i].iter().map(|c| json::Index::new(*c)).collect());
            }
            extra_nodes.push(n);
        }
        let mut group = node(layer.name().into());
        group.children = Some(tops.into_iter().map(json::Index::new).collect());
        groups.push(base_extra + extra_nodes.len() as u32);
        extra_nodes.push(group);
    }
    let mut marker_nodes = Vec::new();
    for m in model.markers.iter().filter(|_| layers.markers) {
        let mut n = node(format!("marker:{}", m.id));
        n.translation = Some(v32(m.position));
        marker_nodes.push(base_extra + extra_nodes.len() as u32);
        extra_nodes.push(n);
    }
    let skin_idx = skin_node.map(|n| {
        extra_nodes.push(n);
        base_extra + extra_nodes.len() as u32 - 1
    });
    let marker_node_ids = marker_nodes.clone();
    let markers_idx = layers.markers.then(|| {
        let mut group = node("markers".into());
        group.children = Some(marker_nodes.into_iter().map(json::Index::new).collect());
        extra_nodes.push(group);
        base_extra + extra_nodes.len() as u32 - 1
    });

    for (n, c) in nodes.iter_mut().zip(&children) {
        if !c.is_empty() {
            n.children = Some(c.iter().map(|i| json::Index::new(*i)).collect());
        }
    }
    let roots: Vec<u32> = model
        .segments
        .iter()
        .enumerate()
        .filter(|(_, s)| s.parent.is_none())
        .map(|(i, _)| first_segment_node + i as u32)
        .collect();
    // A skinned skin sits at the scene's root with no transform of its own (its joints
    // place it); otherwise it is the top node's child.
    let skinned = skin_binding.is_some() && skin_idx.is_some();
    let mut top = node(format!("canter:{}", model.name));
    let mut top_children: Vec<u32> = Vec::new();
    if !skinned {
        top_children.extend(skin_idx);
    }
    top_children.extend(roots);
    top_children.extend(groups);
    top_children.extend(markers_idx);
    top.children = Some(top_children.into_iter().map(json::Index::new).collect());
    w.root.nodes.push(top);
    w.root.nodes.extend(nodes);
    w.root.nodes.extend(extra_nodes);
    let mut scene_nodes = vec![json::Index::new(0)];
    if skinned && let Some(i) = skin_idx {
        let inverse_binds: Vec<u8> = rest_world
            .iter()
            .flat_map(|r| glam::DMat4::from(r.inverse()).to_cols_array())
            .flat_map(|x| (x as f32).to_le_bytes())
            .collect();
        use json::accessor::{ComponentType, Type};
        let ibm = w.accessor_in(
            &inverse_binds,
            rest_world.len(),
            ComponentType::F32,
            Type::Mat4,
            None,
            None,
        );
        let skin = w.root.push(json::Skin {
            extensions: None,
            extras: Default::default(),
            inverse_bind_matrices: Some(ibm),
            joints: (0..model.segments.len() as u32)
                .map(|s| json::Index::new(first_segment_node + s))
                .collect(),
            name: Some("segments".into()),
            skeleton: Some(json::Index::new(0)),
        });
        if let Some(n) = w.root.nodes.get_mut(i as usize) {
            n.skin = Some(skin);
        }
        scene_nodes.push(json::Index::new(i));
    }
    let scene = w.root.push(json::Scene {
        name: Some(model.name.clone()),
        nodes: scene_nodes,
        extensions: None,
        extras: Default::default(),
    });
    w.root.scene = Some(scene);
    if let Some(c) = clip {
        let nodes = AnimatedNodes {
            top: 0,
            first_segment: first_segment_node,
            copies,
            skin: skin_idx,
            shaped,
            markers: marker_node_ids,
        };
        animate(&mut w, c, &nodes)?;
    }
    if w.quantized {
        let ext = "KHR_mesh_quantization".to_string();
        w.root.extensions_used.push(ext.clone());
        w.root.extensions_required.push(ext);
    }

    let meta = Meta {
        format: FORMAT,
        name: model.name.clone(),
        segments: model.segments.clone(),
        bones: bone_refs,
        muscles: model.muscles.clone(),
        tissues: model.tissues.clone(),
        features: model.features.clone(),
        markers: model.markers.clone(),
        zones: model.zones.clone(),
        morph: model.morph.clone(),
        skin_mesh: skin_mesh.map(|m| m.value()),
        layers: if layers == Layers::ALL {
            Vec::new()
        } else {
            layers.names().iter().map(|n| n.to_string()).collect()
        },
    };
    let extras = serde_json::value::to_raw_value(&Extras { canter: &meta })?;
    w.root.extras = Some(extras);

    while !w.bin.len().is_multiple_of(4) {
        w.bin.push(0);
    }
    w.root.push(json::Buffer {
        byte_length: USize64(w.bin.len() as u64),
        uri: None,
        name: None,
        extensions: None,
        extras: Default::default(),
    });
    let json_text = json::serialize::to_string(&w.root).map_err(GlbError::Meta)?;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: std::borrow::Cow::Owned(json_text.into_bytes()),
        bin: Some(std::borrow::Cow::Owned(w.bin)),
    };
    glb.to_vec().map_err(GlbError::Gltf)
}

/// Checks that `clip` fits `model` (every count glTF needs to agree), so a bad clip is an
/// error rather than an invalid file.
fn check_clip(model: &Canonical, clip: &Clip) -> Result<(), GlbError> {
    let bad = |what: String| Err(GlbError::Data(format!("animation `{}`: {what}", clip.name)));
    let keys = clip.times.len();
    if keys == 0 {
        return bad("no keys".into());
    }
    if clip.times.iter().any(|t| !t.is_finite()) || clip.times.windows(2).any(|w| w[1] <= w[0]) {
        return bad("key times must be finite and increasing".into());
    }
    for (what, n) in [
        ("travel keys", clip.travel.len()),
        ("segment keys", clip.segments.len()),
        ("target keys", clip.target_of_key.len()),
        ("marker keys", clip.markers.len()),
    ] {
        if n != keys {
            return bad(format!("{n} {what} for {keys} key times"));
        }
    }
    if let Some(k) = clip
        .segments
        .iter()
        .position(|s| s.len() != model.segments.len())
    {
        return bad(format!(
            "key {k} has {} segments, the model {}",
            clip.segments[k].len(),
            model.segments.len()
        ));
    }
    if let Some(k) = clip
        .markers
        .iter()
        .position(|m| m.len() != model.markers.len())
    {
        return bad(format!(
            "key {k} has {} markers, the model {}",
            clip.markers[k].len(),
            model.markers.len()
        ));
    }
    let targets = clip.skin.len();
    if let Some(k) = clip.target_of_key.iter().position(|&t| t >= targets) {
        return bad(format!(
            "key {k} shows target {} of {targets}",
            clip.target_of_key[k]
        ));
    }
    let vertices = model.skin.mesh.positions.len();
    if let Some(t) = clip.skin.iter().position(|s| s.len() != vertices) {
        return bad(format!(
            "skin target {t} has {} vertices, the skin {vertices}",
            clip.skin[t].len()
        ));
    }
    let b = &clip.skin_binding;
    if !b.joints.is_empty() {
        if b.joints.len() != vertices || b.weights.len() != vertices {
            return bad(format!(
                "the skin's binding has {} vertices, the skin {vertices}",
                b.joints.len()
            ));
        }
        let segments = model.segments.len();
        if let Some(v) = (0..vertices).find(|&v| {
            b.joints[v].iter().any(|&j| j as usize >= segments)
                || b.weights[v].iter().any(|w| !w.is_finite() || *w < 0.0)
                || b.weights[v].iter().sum::<f32>() <= 0.0
        }) {
            return bad(format!(
                "the skin's binding of vertex {v} names a segment past {segments} or has bad weights"
            ));
        }
    }
    let muscles = model.muscle_meshes_world();
    let tissues = model.soft_tissue_meshes_at(&model.rest_transforms());
    for (kind, frames, meshes) in [
        ("muscle", &clip.muscles, &muscles),
        ("tissue", &clip.tissues, &tissues),
    ] {
        if frames.is_empty() {
            continue;
        }
        if frames.len() != targets {
            return bad(format!(
                "{} {kind} targets for {targets} skin targets",
                frames.len()
            ));
        }
        let rest = meshes.iter().map(|m| m.positions.len());
        if let Some(t) = frames
            .iter()
            .position(|frame| frame.iter().map(Vec::len).ne(rest.clone()))
        {
            return bad(format!(
                "{kind} target {t} does not match the {kind} meshes"
            ));
        }
    }
    Ok(())
}

/// Node indices an animation drives.
struct AnimatedNodes {
    top: u32,
    first_segment: u32,
    /// Copies of segments in the layers' groups: (segment, node), animated alike.
    copies: Vec<(usize, u32)>,
    skin: Option<u32>,
    /// Muscles and tissue whose meshes have a target per frame.
    shaped: Vec<u32>,
    markers: Vec<u32>,
}

/// Adds `clip` as one glTF animation: LINEAR samplers on shared key times.
fn animate(w: &mut Writer, clip: &Clip, nodes: &AnimatedNodes) -> Result<(), GlbError> {
    use json::accessor::{ComponentType, Type};
    use json::animation::{Channel, Interpolation, Property, Sampler, Target};
    // The counts were checked against the model by `check_clip`.
    let keys = clip.times.len();
    let bad = |what: &str| Err(GlbError::Data(format!("animation: {what} do not match")));
    let lo = clip.times.first().copied().unwrap_or(0.0);
    let hi = clip.times.last().copied().unwrap_or(0.0);
    let time_bytes: Vec<u8> = clip.times.iter().flat_map(|t| t.to_le_bytes()).collect();
    let input = w.accessor_in(
        &time_bytes,
        keys,
        ComponentType::F32,
        Type::Scalar,
        None,
        Some((serde_json::json!([lo]), serde_json::json!([hi]))),
    );
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    // One output accessor per property animated; each node it drives gets a sampler on
    // it (a channel per sampler keeps every reader happy).
    let mut channel_to = |w: &mut Writer,
                          targets: &[u32],
                          path: Property,
                          values: Vec<f32>,
                          type_: Type,
                          count: usize| {
        let bytes: Vec<u8> = values.iter().flat_map(|x| x.to_le_bytes()).collect();
        let output = w.accessor_in(&bytes, count, ComponentType::F32, type_, None, None);
        for &node in targets {
            samplers.push(Sampler {
                input,
                interpolation: Checked::Valid(Interpolation::Linear),
                output,
                extensions: None,
                extras: Default::default(),
            });
            channels.push(Channel {
                sampler: json::Index::new(samplers.len() as u32 - 1),
                target: Target {
                    node: json::Index::new(node),
                    path: Checked::Valid(path),
                    extensions: None,
                    extras: Default::default(),
                },
                extensions: None,
                extras: Default::default(),
            });
        }
    };
    let flat3 = |v: &mut dyn Iterator<Item = DVec3>| -> Vec<f32> { v.flat_map(v32).collect() };
    channel_to(
        w,
        &[nodes.top],
        Property::Translation,
        flat3(&mut clip.travel.iter().copied()),
        Type::Vec3,
        keys,
    );
    let segments = clip.segments.first().map_or(0, |s| s.len());
    for i in 0..segments {
        let mut t = Vec::with_capacity(keys * 3);
        let mut r = Vec::with_capacity(keys * 4);
        let mut prev: Option<glam::DQuat> = None;
        for key in &clip.segments {
            let Some(a) = key.get(i) else {
                return bad("segments");
            };
            let (_, q, p) = a.to_scale_rotation_translation();
            // Keep consecutive quaternions in one hemisphere so LINEAR keys take the
            // short way round.
            let q = match prev {
                Some(p) if p.dot(q) < 0.0 => -q,
                _ => q,
            };
            prev = Some(q);
            t.extend(v32(p));
            r.extend([q.x as f32, q.y as f32, q.z as f32, q.w as f32]);
        }
        let mut targets = vec![nodes.first_segment + i as u32];
        targets.extend(
            nodes
                .copies
                .iter()
                .filter(|(s, _)| *s == i)
                .map(|(_, n)| *n),
        );
        channel_to(w, &targets, Property::Translation, t, Type::Vec3, keys);
        channel_to(w, &targets, Property::Rotation, r, Type::Vec4, keys);
    }
    for (m, &node) in nodes.markers.iter().enumerate() {
        let mut v = Vec::with_capacity(keys * 3);
        for key in &clip.markers {
            let Some(p) = key.get(m) else {
                return bad("markers");
            };
            v.extend(v32(*p));
        }
        channel_to(w, &[node], Property::Translation, v, Type::Vec3, keys);
    }
    let one_hot = |n: usize| -> Vec<f32> {
        let mut v = vec![0.0f32; keys * n];
        for (k, &t) in clip.target_of_key.iter().enumerate() {
            if t < n {
                v[k * n + t] = 1.0;
            }
        }
        v
    };
    let mut morphing: Vec<(u32, usize)> = Vec::new();
    if let Some(s) = nodes.skin {
        morphing.push((s, clip.skin.len()));
    }
    for &m in &nodes.shaped {
        morphing.push((m, clip.skin.len()));
    }
    for (node, n) in morphing {
        if n > 0 {
            channel_to(
                w,
                &[node],
                Property::MorphTargetWeights,
                one_hot(n),
                Type::Scalar,
                keys * n,
            );
        }
    }
    w.root.push(json::Animation {
        name: Some(clip.name.clone()),
        channels,
        samplers,
        extensions: None,
        extras: Default::default(),
    });
    Ok(())
}

fn read_accessor(
    doc: &gltf::Document,
    blob: &[u8],
    index: usize,
    width: usize,
) -> Result<Vec<u8>, GlbError> {
    let a = doc
        .accessors()
        .nth(index)
        .ok_or_else(|| GlbError::Data(format!("accessor {index} missing")))?;
    let view = a
        .view()
        .ok_or_else(|| GlbError::Data(format!("accessor {index} has no buffer view")))?;
    let start = view.offset() + a.offset();
    let len = a.count() * width;
    blob.get(start..start + len)
        .map(|b| b.to_vec())
        .ok_or_else(|| GlbError::Data(format!("accessor {index} runs past the end of the buffer")))
}

fn read_mesh(
    doc: &gltf::Document,
    blob: &[u8],
    index: usize,
) -> Result<(TriMesh, BTreeMap<String, Vec<f32>>), GlbError> {
    let mesh = doc
        .meshes()
        .nth(index)
        .ok_or_else(|| GlbError::Data(format!("mesh {index} missing")))?;
    let prim = mesh
        .primitives()
        .next()
        .ok_or_else(|| GlbError::Data(format!("mesh {index} has no primitive")))?;
    // The gltf crate's readers assume the accessor types the specification allows (and
    // panic on others); a damaged file is refused here first.
    use gltf::accessor::{DataType, Dimensions};
    let position_ok = prim
        .get(&gltf::Semantic::Positions)
        .is_none_or(|a| a.data_type() == DataType::F32 && a.dimensions() == Dimensions::Vec3);
    let indices_ok = prim.indices().is_none_or(|a| {
        matches!(a.data_type(), DataType::U8 | DataType::U16 | DataType::U32)
            && a.dimensions() == Dimensions::Scalar
    });
    if !position_ok || !indices_ok {
        return Err(GlbError::Data(format!(
            "mesh {index} has positions or indices of a type glTF does not allow"
        )));
    }
    let reader = prim.reader(|_| Some(blob));
    let positions: Vec<DVec3> = reader
        .read_positions()
        .ok_or_else(|| GlbError::Data(format!("mesh {index} has no positions")))?
        .map(|p| Vec3::from_array(p).as_dvec3())
        .collect();
    let flat: Vec<u32> = reader
        .read_indices()
        .ok_or_else(|| GlbError::Data(format!("mesh {index} has no indices")))?
        .into_u32()
        .collect();
    if !flat.len().is_multiple_of(3) || flat.iter().any(|&i| i as usize >= positions.len()) {
        return Err(GlbError::Data(format!("mesh {index} has bad indices")));
    }
    let triangles = flat.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mut extra = BTreeMap::new();
    for (sem, acc) in prim.attributes() {
        if let gltf::Semantic::Extras(name) = sem {
            let bytes = read_accessor(doc, blob, acc.index(), 4)?;
            let v: Vec<f32> = bytes
                .chunks(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            extra.insert(format!("_{name}"), v);
        }
    }
    Ok((TriMesh::new(positions, triangles), extra))
}

/// Every accessor a mesh primitive names exists: the gltf crate's validation indexes the
/// POSITION accessor before checking it (and panics on a file that names one past the end).
fn accessors_in_range(json: &gltf::json::Root) -> Result<(), GlbError> {
    let n = json.accessors.len();
    for (m, mesh) in json.meshes.iter().enumerate() {
        for p in &mesh.primitives {
            let named = p
                .attributes
                .values()
                .map(|a| a.value())
                .chain(p.indices.map(|a| a.value()));
            if let Some(a) = named.into_iter().find(|&a| a >= n) {
                return Err(GlbError::Data(format!(
                    "mesh {m} names accessor {a} of {n}"
                )));
            }
        }
    }
    Ok(())
}

/// Decodes a model written by [`write`].
pub fn read(bytes: &[u8]) -> Result<Canonical, GlbError> {
    // A binary header whose length is under its own 12 bytes makes the gltf crate subtract
    // past zero; refused here first.
    if let Some(len) = bytes.get(8..12)
        && bytes.starts_with(b"glTF")
    {
        let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]) as usize;
        if !(12..=bytes.len()).contains(&len) {
            return Err(GlbError::Data(format!(
                "the GLB header gives a length of {len} bytes for a file of {}",
                bytes.len()
            )));
        }
    }
    let raw = gltf::Gltf::from_slice_without_validation(bytes)?;
    let mut json = raw.document.into_json();
    // The quantized accessors are the walk's morph targets, which this reader skips: the
    // gltf crate, which refuses the extension, never reads them.
    json.extensions_required
        .retain(|e| e != "KHR_mesh_quantization");
    accessors_in_range(&json)?;
    let document = gltf::Document::from_json(json)?;
    let blob = raw.blob.as_deref().unwrap_or(&[]);
    let doc = &document;
    let raw = doc.as_json().extras.as_ref().ok_or(GlbError::NotCanter)?;
    let version = serde_json::from_str::<ExtrasIn<Version>>(raw.get())?
        .canter
        .ok_or(GlbError::NotCanter)?;
    if version.format != FORMAT {
        return Err(GlbError::Version {
            found: version.format,
        });
    }
    let meta = serde_json::from_str::<ExtrasIn<Meta>>(raw.get())?
        .canter
        .ok_or(GlbError::NotCanter)?;
    if !meta.layers.is_empty() {
        return Err(GlbError::Layers(meta.layers.join(", ")));
    }
    let (mesh, zone) = match meta.skin_mesh {
        Some(index) => {
            let (mesh, extra) = read_mesh(doc, blob, index)?;
            let zone: Vec<u16> = extra
                .get("_ZONE")
                .ok_or_else(|| GlbError::Data("skin has no _ZONE attribute".into()))?
                .iter()
                .map(|z| *z as u16)
                .collect();
            if zone.len() != mesh.positions.len() {
                return Err(GlbError::Data(
                    "skin _ZONE count differs from the vertex count".into(),
                ));
            }
            (mesh, zone)
        }
        None => (TriMesh::default(), Vec::new()),
    };
    let mut bones = Vec::with_capacity(meta.bones.len());
    for b in &meta.bones {
        let (m, _) = read_mesh(doc, blob, b.mesh)?;
        bones.push(Bone {
            name: b.name.clone(),
            segment: b.segment,
            mesh: m,
        });
    }
    let model = Canonical {
        name: meta.name,
        segments: meta.segments,
        bones,
        muscles: meta.muscles,
        tissues: meta.tissues,
        skin: SkinMesh { mesh, zone },
        features: meta.features,
        markers: meta.markers,
        zones: meta.zones,
        morph: meta.morph,
    };
    check(&model)?;
    Ok(model)
}

/// The model's numbers and indices checked ([`crate::model::validate`]), so that a damaged
/// or edited file fails here rather than panicking or exporting `NaN` later.
fn check(m: &Canonical) -> Result<(), GlbError> {
    crate::model::validate(m).map_err(GlbError::Data)
}

/// The bundled canonical, read once for all unit tests.
#[cfg(test)]
pub(crate) fn test_canonical() -> &'static Canonical {
    static MODEL: std::sync::OnceLock<Canonical> = std::sync::OnceLock::new();
    MODEL.get_or_init(|| read(crate::bundled::CANONICAL_GLB).expect("model"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The canonical written, its JSON changed by `edit`, packed again as a GLB.
    fn repacked(edit: impl FnOnce(&mut gltf::json::Root)) -> Vec<u8> {
        let bytes = write(test_canonical()).unwrap();
        let mut g = gltf::Gltf::from_slice(&bytes).unwrap();
        let blob = g.blob.take().unwrap();
        let mut json = g.document.into_json();
        edit(&mut json);
        gltf::binary::Glb {
            header: gltf::binary::Header {
                magic: *b"glTF",
                version: 2,
                length: 0,
            },
            json: std::borrow::Cow::Owned(gltf::json::serialize::to_vec(&json).unwrap()),
            bin: Some(std::borrow::Cow::Owned(blob)),
        }
        .to_vec()
        .unwrap()
    }

    /// Found by the `glb` fuzz target: a header length under 12 bytes overflowed the
    /// gltf crate's subtraction.
    #[test]
    fn a_header_length_shorter_than_the_header_is_an_error() {
        let mut glb = write(test_canonical()).unwrap();
        glb[8..12].copy_from_slice(&11u32.to_le_bytes());
        let e = read(&glb).unwrap_err();
        assert!(e.to_string().contains("length of 11 bytes"), "{e}");
    }

    /// Found by the `glb` fuzz target: a POSITION accessor past the end of the table
    /// panicked inside the gltf crate's own validation.
    #[test]
    fn a_position_accessor_past_the_table_is_an_error() {
        let glb = repacked(|json| {
            let n = json.accessors.len() as u32;
            for v in json.meshes[0].primitives[0].attributes.values_mut() {
                *v = gltf::json::Index::new(n);
            }
        });
        let e = read(&glb).unwrap_err();
        assert!(e.to_string().contains("names accessor"), "{e}");
    }

    /// Found by the `glb` fuzz target: an index accessor of floats reached the gltf
    /// crate's `unreachable!`.
    #[test]
    fn an_index_accessor_of_floats_is_an_error() {
        let glb = repacked(|json| {
            let skin = json.meshes[0].primitives[0].indices.unwrap().value();
            json.accessors[skin].component_type =
                gltf::json::validation::Checked::Valid(gltf::json::accessor::GenericComponentType(
                    gltf::json::accessor::ComponentType::F32,
                ));
        });
        let e = read(&glb).unwrap_err();
        assert!(e.to_string().contains("a type glTF does not allow"), "{e}");
    }

    /// Every segment at rest relative to its parent: a clip's key that stands still.
    fn still(model: &Canonical) -> Vec<glam::DAffine3> {
        model
            .segments
            .iter()
            .map(|s| s.parent_from_segment)
            .collect()
    }

    #[test]
    fn a_clip_that_does_not_fit_the_model_is_an_error_not_a_broken_file() {
        let model = test_canonical();
        let rest = still(model);
        let markers: Vec<DVec3> = model.markers.iter().map(|m| m.position).collect();
        let good = Clip {
            name: "still".into(),
            times: vec![0.0, 0.5],
            travel: vec![DVec3::ZERO; 2],
            segments: vec![rest.clone(); 2],
            target_of_key: vec![0, 0],
            skin: vec![model.skin.mesh.positions.clone()],
            skin_close: Vec::new(),
            muscles: Vec::new(),
            tissues: Vec::new(),
            markers: vec![markers; 2],
            skin_binding: Binding::default(),
        };
        assert!(write_with(model, Some(&good)).is_ok());
        let mut soft = good.clone();
        soft.tissues = vec![Vec::new(); 2];
        let err = write_with(model, Some(&soft)).expect_err("two tissue targets for one");
        assert!(err.to_string().contains("tissue targets"), "{err}");
        soft.tissues = vec![vec![Vec::new(); model.tissues.len()]];
        let err = write_with(model, Some(&soft)).expect_err("empty tissue meshes");
        assert!(err.to_string().contains("tissue target 0"), "{err}");
        let mut short = good.clone();
        short.segments[1].pop();
        let err = write_with(model, Some(&short)).expect_err("a segment short");
        assert!(err.to_string().contains("segments"), "{err}");
        let mut beyond = good.clone();
        beyond.target_of_key[1] = 3;
        assert!(write_with(model, Some(&beyond)).is_err());
        let mut unbound = good.clone();
        unbound.skin_binding = Binding::rigid(model.segments.len() as u16, 3);
        let err = write_with(model, Some(&unbound)).expect_err("a short binding");
        assert!(err.to_string().contains("binding"), "{err}");
        unbound.skin_binding =
            Binding::rigid(model.segments.len() as u16, model.skin.mesh.positions.len());
        let err = write_with(model, Some(&unbound)).expect_err("a segment past the end");
        assert!(err.to_string().contains("names a segment"), "{err}");
        let mut backwards = good;
        backwards.times = vec![0.5, 0.5];
        assert!(write_with(model, Some(&backwards)).is_err());
    }

    #[test]
    fn a_tissue_that_gives_way_carries_its_own_targets_and_the_others_scale_the_sphere() {
        let model = test_canonical();
        let rest = still(model);
        let mut tissues: Vec<Vec<DVec3>> = model
            .soft_tissue_meshes_at(&model.rest_transforms())
            .into_iter()
            .map(|m| m.positions)
            .collect();
        // The belly drawn 1 cm in toward its centre where it is lowest.
        let belly = model.tissues.iter().position(|t| t.name == "belly");
        let belly = belly.expect("the canonical has a belly");
        let low = tissues[belly].iter().map(|p| p.y).fold(f64::MAX, f64::min);
        for p in tissues[belly].iter_mut().filter(|p| p.y < low + 0.05) {
            p.y += 0.01;
        }
        let clip = Clip {
            name: "still".into(),
            times: vec![0.0, 0.5],
            travel: vec![DVec3::ZERO; 2],
            segments: vec![rest; 2],
            target_of_key: vec![0, 0],
            skin: vec![model.skin.mesh.positions.clone()],
            tissues: vec![tissues],
            markers: vec![model.markers.iter().map(|m| m.position).collect(); 2],
            ..Clip::default()
        };
        let bytes = write_with(model, Some(&clip)).expect("written");
        let doc = gltf::Gltf::from_slice_without_validation(&bytes).expect("a glTF");
        let targets = |name: &str| {
            let node = doc.nodes().find(|n| n.name() == Some(name)).expect(name);
            let mesh = node.mesh().expect("a mesh");
            let p = mesh.primitives().next().expect("a primitive");
            (mesh.name().map(str::to_string), p.morph_targets().count())
        };
        assert_eq!(
            targets("tissue:belly"),
            (Some("tissue:belly".to_string()), 1)
        );
        assert_eq!(
            targets("tissue:barrel"),
            (Some("tissue:unit_sphere".to_string()), 0)
        );
        let weights = doc
            .animations()
            .flat_map(|a| a.channels().collect::<Vec<_>>())
            .filter(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights)
            .filter_map(|c| c.target().node().name().map(str::to_string))
            .collect::<Vec<_>>();
        assert!(weights.contains(&"tissue:belly".to_string()), "{weights:?}");
        // Read back, the model keeps its ellipsoids.
        let back = read(&bytes).expect("read back");
        assert_eq!(back.tissues[belly].radii, model.tissues[belly].radii);
    }

    #[test]
    fn each_layer_hangs_under_a_node_of_its_own_on_copies_keyed_as_the_segments() {
        let model = test_canonical();
        let rest = still(model);
        let mut bent = rest.clone();
        let knee = model.segment("l_fore_cannon").expect("a fore cannon");
        bent[knee] *= glam::DAffine3::from_rotation_x(0.4);
        let clip = Clip {
            name: "bend".into(),
            times: vec![0.0, 0.5],
            travel: vec![DVec3::ZERO; 2],
            segments: vec![rest, bent],
            target_of_key: vec![0, 0],
            skin: vec![model.skin.mesh.positions.clone()],
            markers: vec![model.markers.iter().map(|m| m.position).collect(); 2],
            ..Clip::default()
        };
        let bytes = write_with(model, Some(&clip)).expect("written");
        let doc = gltf::Gltf::from_slice_without_validation(&bytes).expect("a glTF");
        let nodes: Vec<gltf::Node> = doc.nodes().collect();
        let name = |i: usize| nodes[i].name().unwrap_or("").to_string();
        let mut parent = vec![None; nodes.len()];
        for n in &nodes {
            for c in n.children() {
                parent[c.index()] = Some(n.index());
            }
        }
        let group_of = |mut i: usize| {
            while let Some(p) = parent[i] {
                if ["bones", "muscles", "tissue", "markers"].contains(&name(p).as_str()) {
                    return name(p);
                }
                i = p;
            }
            String::new()
        };
        // The layers' nodes are the top node's children, beside the segments' root.
        let top: Vec<String> = nodes[0].children().map(|c| name(c.index())).collect();
        for g in ["bones", "muscles", "tissue", "markers"] {
            assert!(top.contains(&g.to_string()), "{top:?}");
        }
        // Every component in its layer's group; no segment carries a mesh.
        let mut seen = [0usize; 3];
        for n in &nodes {
            let Some(mesh) = n.mesh() else { continue };
            let mesh = mesh.name().unwrap_or("");
            let want = match mesh.split(':').next() {
                Some("bone") => 0,
                Some("muscle") => 1,
                Some("tissue") => 2,
                _ => continue,
            };
            seen[want] += 1;
            let group = ["bones", "muscles", "tissue"][want];
            assert_eq!(group_of(n.index()), group, "{mesh} on {}", name(n.index()));
            assert!(!name(n.index()).starts_with("segment:"), "{mesh}");
        }
        assert_eq!(
            seen,
            [model.bones.len(), model.muscles.len(), model.tissues.len()]
        );
        // A segment's copies stand where it stands and take its keys, from its accessors.
        let keys = |node: usize| {
            let mut k: Vec<(String, usize)> = doc
                .animations()
                .flat_map(|a| a.channels().collect::<Vec<_>>())
                .filter(|c| c.target().node().index() == node)
                .map(|c| {
                    let path = format!("{:?}", c.target().property());
                    (path, c.sampler().output().index())
                })
                .collect();
            k.sort();
            k
        };
        let segment = |s: &str| nodes.iter().position(|n| n.name() == Some(s)).expect(s);
        let mut copies = 0;
        for n in &nodes {
            let Some((_, seg)) = n.name().and_then(|x| x.split_once('@')) else {
                continue;
            };
            let of = segment(&format!("segment:{seg}"));
            assert_eq!(
                n.transform().decomposed(),
                nodes[of].transform().decomposed()
            );
            assert_eq!(keys(n.index()), keys(of), "{}", name(n.index()));
            assert_eq!(keys(of).len(), 2, "{seg}");
            copies += 1;
        }
        let cannon = format!("bones@{}", model.segments[knee].name);
        assert!(nodes.iter().any(|n| n.name() == Some(cannon.as_str())));
        assert!(copies > model.bones.len(), "{copies}");
    }

    #[test]
    fn stored_weights_sum_to_255_and_unused_slots_name_joint_0() {
        let (j, b) = weight_bytes(&[7, 3, 9, 2], &[0.333, 0.333, 0.334, 0.0]);
        assert_eq!(b.iter().map(|x| *x as u32).sum::<u32>(), 255);
        assert_eq!(j, [7, 3, 9, 0]);
        let (j, b) = weight_bytes(&[5, 6, 0, 0], &[0.999, 0.001, 0.0, 0.0]);
        assert_eq!(b, [255, 0, 0, 0]);
        assert_eq!(j, [5, 0, 0, 0]);
        let stored = as_stored(&Binding {
            joints: vec![[1, 2, 0, 0]],
            weights: vec![[0.25, 0.75, 0.0, 0.0]],
        });
        assert!((stored.weights[0].iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_sparse_target_keeps_what_moves_and_never_nothing() {
        let d = vec![DVec3::ZERO, DVec3::new(0.0, 0.01, 0.0), DVec3::splat(1e-4)];
        assert_eq!(over(&d, POSITION_TOLERANCE), [1]);
        let still = vec![DVec3::ZERO, DVec3::splat(1e-5), DVec3::ZERO];
        assert_eq!(over(&still, POSITION_TOLERANCE), [1]);
        assert!(over(&[], POSITION_TOLERANCE).is_empty());
    }

    #[test]
    fn a_sparse_target_keeps_small_moves_that_would_draw_a_surface_to_its_wrong_side() {
        // Three vertices each 1 mm out along +y (their normal), one 1 mm in, one sideways.
        let up = DVec3::Y * 1e-3;
        let dp = vec![up, up, up, -up, DVec3::X * 1e-3];
        let dn = vec![DVec3::ZERO; 5];
        let normals = vec![DVec3::Y; 5];
        // The skin leaves out the outward moves only where a component is near (0 and 2).
        assert_eq!(Keep::Outside(&[0, 2, 3]).moved(&dp, &dn, &normals), [0, 2]);
        // A component keeps every inward move (left out, it would stand out of place).
        assert_eq!(Keep::Inside.moved(&dp, &dn, &normals), [3]);
        // Beyond the tolerance everything is kept either way.
        let far: Vec<DVec3> = dp.iter().map(|d| *d * 3.0).collect();
        assert_eq!(Keep::Inside.moved(&far, &dn, &normals).len(), 5);
    }

    /// Regression: a model file of an older layout failed with "unknown field" instead of
    /// saying which format it is.
    #[test]
    fn another_format_is_refused_by_its_version() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb");
        let mut bytes = std::fs::read(path).expect("artifact");
        let key = format!("\"format\":{FORMAT}");
        let at = bytes
            .windows(key.len())
            .position(|w| w == key.as_bytes())
            .expect("format key");
        let last = at + key.len() - 1;
        bytes[last] = if bytes[last] == b'1' { b'7' } else { b'1' };
        match read(&bytes) {
            Err(GlbError::Version { found }) => assert_ne!(found, FORMAT),
            other => panic!("expected a version error, got {other:?}"),
        }
    }

    #[test]
    fn a_layer_list_parses_and_names_what_it_keeps() {
        assert_eq!(Layers::parse("all"), Ok(Layers::ALL));
        assert_eq!(
            Layers::parse("skin,bones,muscles,tissue,markers"),
            Ok(Layers::ALL)
        );
        let skin = Layers::parse("skin").expect("skin");
        assert_eq!(skin.names(), ["skin"]);
        assert_eq!(Layers::parse(""), Ok(skin));
        let bones = Layers::parse(" bones , skin").expect("bones");
        assert_eq!(bones.names(), ["skin", "bones"]);
        let e = Layers::parse("skin,bone").expect_err("a typo");
        assert!(e.contains("`bone`") && e.contains("tissue"), "{e}");
    }

    #[test]
    fn a_file_of_the_skin_alone_has_no_component_and_is_not_read_back() {
        let m = test_canonical();
        let all = write(m).expect("all");
        let skin = write_layers(m, None, Layers::parse("skin").expect("skin")).expect("skin");
        assert!(skin.len() < all.len());
        let doc = gltf::Gltf::from_slice(&skin).expect("gltf").document;
        let names: Vec<&str> = doc.nodes().filter_map(|n| n.name()).collect();
        assert!(names.contains(&"skin"));
        assert!(names.iter().any(|n| n.starts_with("segment:")));
        for prefix in ["muscle:", "tissue:", "marker:", "markers"] {
            assert!(!names.iter().any(|n| n.starts_with(prefix)), "{prefix}");
        }
        assert_eq!(doc.meshes().count(), 1, "the skin's mesh alone");
        match read(&skin) {
            Err(GlbError::Layers(kept)) => assert_eq!(kept, "skin"),
            other => panic!("expected a layers error, got {:?}", other.map(|_| ())),
        }
        // Every layer is the default and reads back.
        read(&all).expect("every layer");
    }
}
