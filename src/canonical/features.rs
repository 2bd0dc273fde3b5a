//! Feature vertices (§2): rays shot from points on each bone and muscle along its normal;
//! where the skin is close enough to matter and the hit is not grazing, the skin vertex at
//! the hit becomes a feature vertex, anchored to that component. The skin is already dense
//! (about a centimetre between vertices), so the nearest vertex of the hit triangle is
//! taken rather than a new vertex inserted: same anchors, no slivers in the mesh.

use crate::geometry::{Bvh, TriMesh};
use crate::model::{Anchor, Bone, Feature, MuscleShape, Tissue};
use crate::spec::{FeatureParams, Resolved};
use glam::{DAffine3, DVec3};
use std::collections::HashMap;

/// Which component a triangle of [`ComponentSurfaces`] belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Owner {
    /// A bone, by segment index.
    Bone(usize),
    /// A muscle, by index.
    Muscle(usize),
}

/// All bone and muscle surfaces in world coordinates, for closest-point anchoring.
pub struct ComponentSurfaces {
    bvh: Bvh,
    owner: Vec<Owner>,
    bone_bvh: Bvh,
    bone_owner: Vec<Owner>,
}

impl ComponentSurfaces {
    /// Collects the bone meshes (posed by `world`) and muscle surfaces.
    pub fn new(bones: &[Bone], world: &[DAffine3], muscles: &[MuscleShape]) -> Self {
        let mut all = TriMesh::default();
        let mut owner = Vec::new();
        for b in bones {
            let m = b.mesh.transformed(&glam::DMat4::from(world[b.segment]));
            owner.extend(std::iter::repeat_n(
                Owner::Bone(b.segment),
                m.triangles.len(),
            ));
            all.append(&m);
        }
        let bone_bvh = Bvh::new(&all);
        let bone_owner = owner.clone();
        for (i, s) in muscles.iter().enumerate() {
            let m = s.mesh();
            owner.extend(std::iter::repeat_n(Owner::Muscle(i), m.triangles.len()));
            all.append(&m);
        }
        Self {
            bvh: Bvh::new(&all),
            owner,
            bone_bvh,
            bone_owner,
        }
    }

    /// Anchors `p` to the component whose surface is closest to it (§2). A marker is a bony,
    /// palpable landmark, so a bone within `bone_slack` metres of the nearest muscle wins.
    pub fn anchor(
        &self,
        p: DVec3,
        world: &[DAffine3],
        muscles: &[MuscleShape],
        bone_slack: f64,
    ) -> Option<Anchor> {
        let c = self.bvh.closest_point(p, f64::INFINITY)?;
        let owner = match self.owner[c.triangle as usize] {
            Owner::Muscle(m) => self
                .bone_bvh
                .closest_point(p, c.distance + bone_slack)
                .map_or(Owner::Muscle(m), |b| self.bone_owner[b.triangle as usize]),
            bone => bone,
        };
        Some(match owner {
            Owner::Bone(seg) => Anchor::on_bone(seg, &world[seg], p),
            Owner::Muscle(m) => Anchor::on_muscle(m, &muscles[m], p),
        })
    }
}

/// The posed components the skin is attached to.
#[derive(Clone, Copy)]
pub struct Components<'a> {
    /// The resolved spec (for which bones the skin wraps).
    pub resolved: &'a Resolved,
    /// Bones in their segments' frames.
    pub bones: &'a [Bone],
    /// World transform of each segment.
    pub world: &'a [DAffine3],
    /// Muscle shapes in the same pose.
    pub muscles: &'a [MuscleShape],
    /// Tissue ellipsoids.
    pub tissues: &'a [Tissue],
}

/// Finds the feature vertices. Deterministic: candidates are taken in component order and
/// thinned to `spacing` greedily.
pub fn find(c: &Components, skin: &TriMesh, skin_bvh: &Bvh, p: &FeatureParams) -> Vec<Feature> {
    let Components {
        resolved: r,
        bones,
        world,
        muscles,
        tissues,
    } = *c;
    let skin_normals = skin.face_normals();
    let mut candidates: Vec<(u32, Anchor)> = Vec::new();
    let mut shoot = |origin: DVec3, normal: DVec3, depth: f64, anchor: &dyn Fn(DVec3) -> Anchor| {
        if normal == DVec3::ZERO {
            return;
        }
        if let Some(hit) = skin_bvh.cast_ray(origin, normal, 1e-5, depth) {
            let n = skin_normals[hit.triangle as usize];
            if n.dot(normal) < p.min_cos {
                return;
            }
            let t = skin.triangles[hit.triangle as usize];
            let w = [1.0 - hit.u - hit.v, hit.u, hit.v];
            let k = (0..3).max_by(|a, b| w[*a].total_cmp(&w[*b])).unwrap_or(0);
            let v = t[k];
            candidates.push((v, anchor(skin.positions[v as usize])));
        }
    };
    for b in bones {
        let skin_wraps = r.segments[b.segment].bone.as_ref().is_some_and(|g| g.skin);
        if !skin_wraps {
            continue;
        }
        let m = b.mesh.transformed(&glam::DMat4::from(world[b.segment]));
        let normals = m.vertex_normals();
        let w = world[b.segment];
        for (q, n) in m.positions.iter().zip(&normals) {
            shoot(*q, *n, p.bone_depth, &|x| Anchor::on_bone(b.segment, &w, x));
        }
    }
    for (i, s) in muscles.iter().enumerate() {
        let m = s.mesh();
        let normals = m.vertex_normals();
        for (q, n) in m.positions.iter().zip(&normals) {
            shoot(*q, *n, p.muscle_depth, &|x| Anchor::on_muscle(i, s, x));
        }
    }
    for (ti, t) in tissues.iter().enumerate() {
        let w = world[t.segment];
        let m = t.mesh(&w, 24, 12);
        let normals = m.vertex_normals();
        for (q, n) in m.positions.iter().zip(&normals) {
            shoot(*q, *n, p.tissue_depth, &|x| Anchor::on_tissue(ti, t, &w, x));
        }
    }
    // Thin to the spacing with a hash grid.
    let cell = p.spacing.max(1e-4);
    let key = |x: DVec3| {
        let c = (x / cell).floor();
        (c.x as i64, c.y as i64, c.z as i64)
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    let mut taken = vec![false; skin.positions.len()];
    let mut out = Vec::new();
    'next: for (v, anchor) in candidates {
        if taken[v as usize] {
            continue;
        }
        let x = skin.positions[v as usize];
        let (kx, ky, kz) = key(x);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let near = grid.get(&(kx + dx, ky + dy, kz + dz)).is_some_and(|list| {
                        list.iter()
                            .any(|&o| skin.positions[o as usize].distance(x) < p.spacing)
                    });
                    if near {
                        continue 'next;
                    }
                }
            }
        }
        taken[v as usize] = true;
        grid.entry((kx, ky, kz)).or_default().push(v);
        out.push(Feature { vertex: v, anchor });
    }
    out
}
