//! The layered creature model of §2: a segment hierarchy, bones in their segments' frames,
//! muscles as generalized cylinders of octagonal slices, tissue ellipsoids, and a skin whose
//! feature and marker vertices are anchored to bones and muscles.
//!
//! These are plain data types shared by every stage (builder, morph, animation, export).

mod anchor;
pub mod containment;
mod muscle;
mod validate;

pub use anchor::Anchor;
pub use muscle::{Attachment, Muscle, MuscleShape, MuscleSlice};
pub use validate::{MODEL_REACH_M, validate};

use crate::geometry::{MeshTopology, TriMesh};
use glam::{DAffine3, DVec3};
use serde::{Deserialize, Serialize};

/// Which side of the body a part is on; paired parts have `l_`/`r_` name prefixes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// On the median plane.
    Midline,
    /// The horse's left (+X).
    Left,
    /// The horse's right (-X).
    Right,
}

/// One rigid segment of the hierarchy (§2). Its frame has the joint at the origin, local z
/// along the segment toward its far end, and local x the joint's flexion axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Unique name, e.g. `t12`, `l_femur`.
    pub name: String,
    /// Index of the parent segment; `None` for the root (a lumbar vertebra, as in §3.2).
    pub parent: Option<usize>,
    /// Body side.
    pub side: Side,
    /// Index of the geodesic zone the segment's skin belongs to.
    pub zone: usize,
    /// Rest (standing) pose: segment frame to world.
    pub world_from_segment: DAffine3,
    /// Rest pose relative to the parent's frame (equal to `world_from_segment` at the root).
    pub parent_from_segment: DAffine3,
    /// The segment's far end in its own frame (on local +z).
    pub tip: DVec3,
    /// Joint (flexion) axis in the segment's frame.
    pub axis: DVec3,
}

/// A bone: a closed triangle mesh in its segment's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Bone {
    /// Name, the same as its segment's.
    pub name: String,
    /// Index of the segment that carries it.
    pub segment: usize,
    /// The mesh in the segment's frame, metres.
    pub mesh: TriMesh,
}

/// A tissue ellipsoid (§2) parented to a segment: bulk that is neither bone nor muscle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tissue {
    /// Unique name, e.g. `belly`, `l_ear`.
    pub name: String,
    /// Index of the segment that carries it.
    pub segment: usize,
    /// Centre in the segment's frame.
    pub center: DVec3,
    /// Orientation in the segment's frame: the ellipsoid's axes as a rotation.
    pub rotation: glam::DQuat,
    /// Radii along the ellipsoid's own axes, metres.
    pub radii: DVec3,
}

impl Tissue {
    /// The ellipsoid as a closed mesh in world coordinates, its segment at
    /// `world_from_segment`, with `around` vertices per ring and `rings` bands.
    pub fn mesh(&self, world_from_segment: &DAffine3, around: usize, rings: usize) -> TriMesh {
        let axes = world_from_segment.matrix3 * glam::DMat3::from_quat(self.rotation);
        let center = world_from_segment.transform_point3(self.center);
        crate::geometry::shapes::ellipsoid_oriented(center, axes, self.radii, around, rings)
    }
}

/// Vertices around and bands of [`Canonical::soft_tissue_meshes_at`]. The walk cuts the
/// tissue by planes (`containment::tissue_under`), so its faces lie in the cut body at any
/// fineness; 48 × 24 made the demo pony's walk 0.76 MB larger.
pub const SOFT_TISSUE_MESH: (usize, usize) = (32, 16);

/// A skin vertex that follows an underlying component (§2 feature vertices).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    /// Index into the skin's vertices.
    pub vertex: u32,
    /// Where it is attached.
    pub anchor: Anchor,
}

/// A marker vertex (§2): a skin vertex at a named landmark of the capture protocol,
/// anchored to the closest point of the nearest bone or muscle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Protocol id, e.g. `l_tuber_coxae`.
    pub id: String,
    /// Index into the skin's vertices.
    pub vertex: u32,
    /// Rest position, world, metres (the skin vertex's position).
    pub position: DVec3,
    /// The closest point on the nearest bone or muscle, and how it is attached.
    pub anchor: Anchor,
}

/// A geodesic zone (§4): a body part whose skin is interpolated from its own and its
/// neighbours' feature points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Zone {
    /// Name, e.g. `head`, `l_fore_lower`.
    pub name: String,
    /// Indices of the zones that share a skin edge with this one.
    pub neighbours: Vec<usize>,
}

/// The skin: one closed, 2-manifold triangle mesh in world coordinates, rest pose, with
/// each vertex's zone.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SkinMesh {
    /// The surface.
    pub mesh: TriMesh,
    /// Zone index of each vertex.
    pub zone: Vec<u16>,
}

/// The canonical creature: every layer of §2.
#[derive(Clone, Debug, PartialEq)]
pub struct Canonical {
    /// The creature's name from the spec, e.g. `horse`.
    pub name: String,
    /// The hierarchy, parents before children.
    pub segments: Vec<Segment>,
    /// Bones, one per segment that has one.
    pub bones: Vec<Bone>,
    /// Muscles, left and right.
    pub muscles: Vec<Muscle>,
    /// Tissue ellipsoids.
    pub tissues: Vec<Tissue>,
    /// The skin.
    pub skin: SkinMesh,
    /// Feature vertices.
    pub features: Vec<Feature>,
    /// Marker vertices, in protocol order.
    pub markers: Vec<Marker>,
    /// Geodesic zones.
    pub zones: Vec<Zone>,
    /// How measurements deform this model (from the spec's morph.toml).
    pub morph: crate::morph::MorphRules,
}

/// The counts and checks printed by `canter canonical info`, computed from the model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CanonicalInfo {
    /// Creature name.
    pub name: String,
    /// Segments in the hierarchy.
    pub segments: usize,
    /// Bones.
    pub bones: usize,
    /// Muscles (both sides).
    pub muscles: usize,
    /// Tissue ellipsoids.
    pub tissues: usize,
    /// Skin vertices.
    pub skin_vertices: usize,
    /// Skin triangles.
    pub skin_triangles: usize,
    /// Feature vertices.
    pub feature_vertices: usize,
    /// Marker vertices.
    pub marker_vertices: usize,
    /// Geodesic zones.
    pub zones: usize,
    /// Every skin edge has exactly two triangles.
    pub watertight: bool,
    /// The skin is 2-manifold at every edge and vertex.
    pub manifold: bool,
    /// Connected pieces of the skin.
    pub skin_components: usize,
    /// Height of the `withers` marker above the ground, metres.
    pub withers_height_m: f64,
    /// Point of shoulder to point of buttock, left side (the tape protocol's body length).
    pub body_length_m: f64,
    /// Closed volume of the skin, cubic metres.
    pub skin_volume_m3: f64,
    /// How far the components reach outside the skin (measured on request: it takes a
    /// third of a second; [`Canonical::info_with_containment`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub components_outside: Option<containment::ComponentsOutside>,
}

impl Canonical {
    /// Index of the segment called `name`.
    pub fn segment(&self, name: &str) -> Option<usize> {
        self.segments.iter().position(|s| s.name == name)
    }

    /// The marker with protocol id `id`.
    pub fn marker(&self, id: &str) -> Option<&Marker> {
        self.markers.iter().find(|m| m.id == id)
    }

    /// A copy of every layer but the skin (left empty): what the component morph works
    /// on, without copying the 85,000 vertices it does not read.
    pub fn without_skin(&self) -> Canonical {
        let Canonical {
            name,
            segments,
            bones,
            muscles,
            tissues,
            skin: _,
            features,
            markers,
            zones,
            morph,
        } = self;
        Canonical {
            name: name.clone(),
            segments: segments.clone(),
            bones: bones.clone(),
            muscles: muscles.clone(),
            tissues: tissues.clone(),
            skin: SkinMesh::default(),
            features: features.clone(),
            markers: markers.clone(),
            zones: zones.clone(),
            morph: morph.clone(),
        }
    }

    /// Rest world transforms of every segment, indexed like `segments`.
    pub fn rest_transforms(&self) -> Vec<DAffine3> {
        self.segments.iter().map(|s| s.world_from_segment).collect()
    }

    /// Skin vertex flags: true for feature vertices.
    pub fn feature_flags(&self) -> Vec<bool> {
        let mut f = vec![false; self.skin.mesh.positions.len()];
        for x in &self.features {
            if let Some(slot) = f.get_mut(x.vertex as usize) {
                *slot = true;
            }
        }
        f
    }

    /// Withers height: the `withers` marker's height above the ground plane y = 0.
    pub fn withers_height(&self) -> f64 {
        self.marker("withers")
            .map(|m| m.position.y)
            .unwrap_or(f64::NAN)
    }

    /// Body length as the tape protocol defines it: left point of shoulder to left point of
    /// buttock, straight line.
    pub fn body_length(&self) -> f64 {
        match (
            self.marker("l_point_of_shoulder"),
            self.marker("l_tuber_ischii"),
        ) {
            (Some(a), Some(b)) => a.position.distance(b.position),
            _ => f64::NAN,
        }
    }

    /// The skin's topology.
    pub fn skin_topology(&self) -> MeshTopology {
        self.skin.mesh.topology()
    }

    /// Counts and checks, computed from the model.
    pub fn info(&self) -> CanonicalInfo {
        let topo = self.skin_topology();
        CanonicalInfo {
            name: self.name.clone(),
            segments: self.segments.len(),
            bones: self.bones.len(),
            muscles: self.muscles.len(),
            tissues: self.tissues.len(),
            skin_vertices: self.skin.mesh.positions.len(),
            skin_triangles: self.skin.mesh.triangles.len(),
            feature_vertices: self.features.len(),
            marker_vertices: self.markers.len(),
            zones: self.zones.len(),
            watertight: topo.watertight,
            manifold: topo.manifold,
            skin_components: topo.components,
            withers_height_m: self.withers_height(),
            body_length_m: self.body_length(),
            skin_volume_m3: self.skin.mesh.volume(),
            components_outside: None,
        }
    }

    /// [`Canonical::info`] with the components measured against the skin.
    pub fn info_with_containment(&self) -> CanonicalInfo {
        CanonicalInfo {
            components_outside: Some(containment::components_outside(self)),
            ..self.info()
        }
    }

    /// Bone meshes in world coordinates (rest pose), one per bone.
    pub fn bone_meshes_world(&self) -> Vec<TriMesh> {
        self.bone_meshes_at(&self.rest_transforms())
    }

    /// Bone meshes with the segments at `world` (one transform per segment).
    pub fn bone_meshes_at(&self, world: &[DAffine3]) -> Vec<TriMesh> {
        self.bones
            .iter()
            .map(|b| {
                let w = world
                    .get(b.segment)
                    .unwrap_or(&self.segments[b.segment].world_from_segment);
                b.mesh.transformed(&glam::DMat4::from(*w))
            })
            .collect()
    }

    /// Moves the segments to `world` (one transform per segment, parents first) and every
    /// marker with its anchor: bones, muscles and tissue ride on their segments, so the
    /// model then stands in that pose. The skin is left as it is.
    pub fn set_frames(&mut self, world: &[DAffine3]) {
        self.set_segment_frames(world);
        let world = self.rest_transforms();
        let shapes = self.muscle_shapes(&world);
        for k in &mut self.markers {
            k.position = k.anchor.position(&world, &shapes, &self.tissues);
        }
    }

    /// Moves the segments to `world` (one transform per segment, parents first), markers
    /// left where they are: for a caller that places them itself (on a posed skin).
    pub fn set_segment_frames(&mut self, world: &[DAffine3]) {
        for (i, s) in self.segments.iter_mut().enumerate() {
            let Some(w) = world.get(i) else { continue };
            s.world_from_segment = *w;
            s.parent_from_segment = match s.parent.and_then(|p| world.get(p)) {
                Some(p) => p.inverse() * *w,
                None => *w,
            };
        }
    }

    /// The lowest point of the hoof bones (segments ending in `_p3`) with the segments at
    /// `world`: the height of the ground the model stands on.
    pub fn lowest_hoof(&self, world: &[DAffine3]) -> f64 {
        self.bones
            .iter()
            .filter(|b| b.name.ends_with("_p3"))
            .flat_map(|b| {
                b.mesh.positions.iter().map(|p| {
                    world
                        .get(b.segment)
                        .map_or(f64::INFINITY, |w| w.transform_point3(*p).y)
                })
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Every muscle's shape with the segments at `world` (one transform per segment):
    /// re-shaped from its attachments, volume kept.
    pub fn muscle_shapes(&self, world: &[DAffine3]) -> Vec<MuscleShape> {
        self.muscles.iter().map(|m| m.shape(world)).collect()
    }

    /// Muscle surfaces (octagonal generalized cylinders) in world coordinates, rest pose.
    pub fn muscle_meshes_world(&self) -> Vec<TriMesh> {
        let rest = self.rest_transforms();
        self.muscle_shapes(&rest)
            .iter()
            .map(MuscleShape::mesh)
            .collect()
    }

    /// Tissue ellipsoid meshes in world coordinates, rest pose.
    pub fn tissue_meshes_world(&self) -> Vec<TriMesh> {
        self.tissue_meshes_at(&self.rest_transforms())
    }

    /// Tissue ellipsoid meshes with the segments at `world` (one transform per segment).
    pub fn tissue_meshes_at(&self, world: &[DAffine3]) -> Vec<TriMesh> {
        self.tissue_meshes_with(world, (24, 12))
    }

    /// Tissue ellipsoid meshes fine enough to show where they give way to the skin (an
    /// animation's tissue, about 4.5 cm between vertices around the belly) with the
    /// segments at `world`.
    pub fn soft_tissue_meshes_at(&self, world: &[DAffine3]) -> Vec<TriMesh> {
        self.tissue_meshes_with(world, SOFT_TISSUE_MESH)
    }

    /// Tissue ellipsoid meshes of `(around, rings)` with the segments at `world`.
    fn tissue_meshes_with(
        &self,
        world: &[DAffine3],
        (around, rings): (usize, usize),
    ) -> Vec<TriMesh> {
        self.tissues
            .iter()
            .map(|t| {
                let w = world
                    .get(t.segment)
                    .unwrap_or(&self.segments[t.segment].world_from_segment);
                t.mesh(w, around, rings)
            })
            .collect()
    }
}
