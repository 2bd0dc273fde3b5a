//! Builds the canonical creature (§2) from its spec, inside out: segment frames, bones in
//! their frames, muscles, tissue, then the skin as a smooth implicit union of all of them,
//! then the feature vertices (rays from bones and muscles to the skin), the marker
//! vertices and the geodesic zones.

mod features;
mod skin;
mod zones;

use crate::geometry::{TriMesh, shapes};
use crate::model::{
    Anchor, Attachment, Bone, Canonical, Marker, Muscle, MuscleSlice, Segment, SkinMesh, Tissue,
    Zone,
};
use crate::spec::{BoneGeom, Resolved, SegmentDef, Spec, SpecError};
use glam::{DAffine3, DMat3, DQuat, DVec3};

/// The steps of a build, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Expanding and checking the spec.
    Spec,
    /// Segments, bones, muscles, tissue.
    Components,
    /// Sampling and polygonizing the skin.
    Skin,
    /// Relaxing the skin mesh.
    Relax,
    /// Feature and marker vertices.
    Features,
    /// Geodesic zones.
    Zones,
}

impl Stage {
    /// A short label for progress bars.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Spec => "spec",
            Stage::Components => "components",
            Stage::Skin => "skin",
            Stage::Relax => "relax",
            Stage::Features => "features",
            Stage::Zones => "zones",
        }
    }
}

/// Segment frame: joint at the origin, z toward the tip, x the flexion axis (§2).
pub fn segment_frame(joint: DVec3, tip: DVec3, axis: DVec3) -> DAffine3 {
    let z = (tip - joint).normalize_or(DVec3::Z);
    let mut x = axis - z * axis.dot(z);
    if x.length_squared() < 1e-10 {
        x = z.any_orthonormal_vector();
    }
    let x = x.normalize();
    let y = z.cross(x);
    DAffine3::from_mat3_translation(DMat3::from_cols(x, y, z), joint)
}

/// The closed mesh of a bone's geometry, world coordinates.
pub fn bone_mesh(g: &BoneGeom) -> TriMesh {
    let mut m = TriMesh::default();
    for t in &g.tubes {
        m.append(&shapes::sweep(&t.sections, t.side, 12));
    }
    for b in &g.blobs {
        m.append(&shapes::ellipsoid_oriented(
            b.center, b.axes, b.radii, 16, 8,
        ));
    }
    m
}

/// Builds the canonical model. `progress(stage, fraction)` is called as work proceeds.
pub fn build(spec: &Spec, progress: &(dyn Fn(Stage, f64) + Sync)) -> Result<Canonical, SpecError> {
    progress(Stage::Spec, 0.0);
    let r = spec.resolve()?;
    progress(Stage::Spec, 1.0);
    progress(Stage::Components, 0.0);
    let segments = segments(&r);
    let world: Vec<DAffine3> = segments.iter().map(|s| s.world_from_segment).collect();
    let bones: Vec<Bone> = r
        .segments
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let g = s.bone.as_ref()?;
            let local = world[i].inverse();
            Some(Bone {
                name: s.name.clone(),
                segment: i,
                mesh: bone_mesh(g).transformed(&glam::DMat4::from(local)),
            })
        })
        .collect();
    let muscles: Vec<Muscle> = r.muscles.iter().map(|m| muscle(m, &world)).collect();
    let tissues: Vec<Tissue> = r
        .tissues
        .iter()
        .map(|t| {
            let w = world[t.segment];
            let axes = w.matrix3.transpose() * t.blob.axes;
            Tissue {
                name: t.name.clone(),
                segment: t.segment,
                center: w.inverse().transform_point3(t.blob.center),
                rotation: DQuat::from_mat3(&axes),
                radii: t.blob.radii,
            }
        })
        .collect();
    progress(Stage::Components, 1.0);

    let params = &spec.creature.skin;
    let shapes: Vec<_> = muscles.iter().map(|m| m.shape(&world)).collect();
    let mesh = skin_surface(
        &r,
        &shapes,
        params,
        params.cell,
        crate::geometry::implicit::Ground::Level(0.0),
        progress,
    )?;
    let mut model = Canonical {
        name: spec.creature.name.clone(),
        segments,
        bones,
        muscles,
        tissues,
        skin: SkinMesh {
            mesh,
            zone: Vec::new(),
        },
        features: Vec::new(),
        markers: Vec::new(),
        zones: Vec::new(),
        morph: r.morph.clone(),
    };
    // Where the implicit surface runs thinner than a component (a hoof wall, a cannon's
    // front), the skin is pushed out over it before anything is anchored to the skin.
    crate::model::containment::cover_skin(&mut model);
    let mesh = &model.skin.mesh;

    progress(Stage::Features, 0.0);
    let skin_bvh = crate::geometry::Bvh::new(mesh);
    let comps = features::Components {
        resolved: &r,
        bones: &model.bones,
        world: &world,
        muscles: &shapes,
        tissues: &model.tissues,
    };
    let features = features::find(&comps, mesh, &skin_bvh, &spec.creature.features);
    let markers = markers(&r, &model.bones, &world, &shapes, mesh, &skin_bvh);
    progress(Stage::Features, 1.0);

    progress(Stage::Zones, 0.0);
    let (zone, neighbours) = zones::assign(&r, &world, &model.bones, &model.tissues, mesh);
    let zones = r
        .zones
        .iter()
        .zip(neighbours)
        .map(|(name, neighbours)| Zone {
            name: name.clone(),
            neighbours,
        })
        .collect();
    progress(Stage::Zones, 1.0);

    model.skin.zone = zone;
    model.features = features;
    model.markers = markers;
    model.zones = zones;
    Ok(model)
}

/// The skin as the builder makes it: the smooth implicit union of the bones the skin wraps,
/// the muscle `shapes` and the tissue of `r` (all in world coordinates, in whatever pose
/// `r` holds them), clipped by `ground`, polygonized on a grid of `cell` metres and
/// relaxed. Synthetic posed targets get their skin this way too, independently of the
/// morph's interpolants.
pub fn skin_surface(
    r: &Resolved,
    shapes: &[crate::model::MuscleShape],
    params: &crate::spec::SkinParams,
    cell: f64,
    ground: crate::geometry::implicit::Ground,
    progress: &(dyn Fn(Stage, f64) + Sync),
) -> Result<TriMesh, SpecError> {
    let field = skin::field(r, shapes, params, cell, ground)?;
    let mut mesh =
        crate::geometry::implicit::polygonize(&field, cell, &|f| progress(Stage::Skin, f));
    mesh.keep_largest_component();
    progress(Stage::Relax, 0.0);
    crate::geometry::implicit::relax(&mut mesh, &field, params.relax_passes, cell);
    progress(Stage::Relax, 1.0);
    Ok(mesh)
}

fn segments(r: &Resolved) -> Vec<Segment> {
    let world: Vec<DAffine3> = r
        .segments
        .iter()
        .map(|s| segment_frame(s.joint, s.tip, s.axis))
        .collect();
    r.segments
        .iter()
        .enumerate()
        .map(|(i, s): (usize, &SegmentDef)| {
            let w = world[i];
            Segment {
                name: s.name.clone(),
                parent: s.parent,
                side: s.side,
                zone: s.zone,
                world_from_segment: w,
                parent_from_segment: match s.parent {
                    Some(p) => world[p].inverse() * w,
                    None => w,
                },
                tip: w.inverse().transform_point3(s.tip),
                axis: w.inverse().transform_vector3(s.axis).normalize_or(DVec3::X),
            }
        })
        .collect()
}

fn muscle(m: &crate::spec::MuscleDef, world: &[DAffine3]) -> Muscle {
    let attachments: Vec<Attachment> = m
        .points
        .iter()
        .map(|(seg, p, _)| Attachment {
            segment: *seg,
            local: world[*seg].inverse().transform_point3(*p),
        })
        .collect();
    let first = m.points[0].0;
    let last = m.points[m.points.len() - 1].0;
    let mut mu = Muscle {
        name: m.name.clone(),
        attachments,
        attached_slices: m.points.iter().map(|p| p.2).collect(),
        slices: m
            .radii
            .iter()
            .map(|(t, w)| MuscleSlice {
                half_thickness: *t,
                half_width: *w,
            })
            .collect(),
        origin_outward: world[first].inverse().transform_vector3(m.outward.0),
        insertion_outward: world[last].inverse().transform_vector3(m.outward.1),
        rest_volume: 0.0,
    };
    mu.rest_volume = mu.shape(world).volume();
    mu
}

fn markers(
    r: &Resolved,
    bones: &[Bone],
    world: &[DAffine3],
    shapes: &[crate::model::MuscleShape],
    skin: &TriMesh,
    skin_bvh: &crate::geometry::Bvh,
) -> Vec<Marker> {
    let comps = features::ComponentSurfaces::new(bones, world, shapes);
    r.markers
        .iter()
        .map(|m| {
            let vertex = nearest_vertex(skin, skin_bvh, m.at);
            let position = skin.positions[vertex as usize];
            let named =
                m.on.and_then(|s| Some(Anchor::on_bone(s, world.get(s)?, position)));
            let anchor = named
                .or_else(|| comps.anchor(position, world, shapes, MARKER_BONE_SLACK))
                .unwrap_or(Anchor::Bone {
                    segment: 0,
                    local: world[0].inverse().transform_point3(position),
                });
            Marker {
                id: m.id.clone(),
                vertex,
                position,
                anchor,
            }
        })
        .collect()
}

/// A marker anchors to a bone rather than a muscle whose surface is at most this much
/// (metres) nearer: markers are bony landmarks, and bones carry them more steadily.
pub const MARKER_BONE_SLACK: f64 = 0.06;

/// The skin vertex nearest to `p` (through the closest surface point's triangle).
pub fn nearest_vertex(skin: &TriMesh, bvh: &crate::geometry::Bvh, p: DVec3) -> u32 {
    match bvh.closest_point(p, f64::INFINITY) {
        Some(c) => {
            let t = skin.triangles[c.triangle as usize];
            *t.iter()
                .min_by(|a, b| {
                    skin.positions[**a as usize]
                        .distance_squared(p)
                        .total_cmp(&skin.positions[**b as usize].distance_squared(p))
                })
                .unwrap_or(&t[0])
        }
        None => 0,
    }
}
