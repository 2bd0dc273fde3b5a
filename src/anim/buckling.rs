//! How the skin deforms at a strongly flexed joint (§5.2, the paper's Figure 7e): the
//! skin carried by the feature points and the zone interpolation, against the classic
//! alternative of attaching every skin vertex rigidly to its nearest component. The
//! measure is the surface itself around the joint: how much the angle between
//! neighbouring triangles changes, how many edges fold into creases, and how many
//! triangles collapse.

use crate::model::Canonical;
use glam::{DAffine3, DVec3};
use std::collections::HashMap;

/// The skin triangles around a joint.
#[derive(Clone, Debug, PartialEq)]
pub struct JointRegion {
    /// The joint, rest pose.
    pub centre: DVec3,
    /// Triangles whose three corners lie within the radius.
    pub triangles: Vec<usize>,
    /// Their vertices.
    pub vertices: Vec<u32>,
}

/// Skin triangles of `model` within `radius` metres of `segment`'s joint, rest pose
/// (`None` for a segment the model does not have).
pub fn region(model: &Canonical, segment: usize, radius: f64) -> Option<JointRegion> {
    let centre = model.segments.get(segment)?.world_from_segment.translation;
    let p = &model.skin.mesh.positions;
    let near = |v: u32| p[v as usize].distance(centre) <= radius;
    let triangles: Vec<usize> = (0..model.skin.mesh.triangles.len())
        .filter(|&t| model.skin.mesh.triangles[t].iter().all(|&v| near(v)))
        .collect();
    let mut vertices: Vec<u32> = triangles
        .iter()
        .flat_map(|&t| model.skin.mesh.triangles[t])
        .collect();
    vertices.sort_unstable();
    vertices.dedup();
    Some(JointRegion {
        centre,
        triangles,
        vertices,
    })
}

/// Rigid attachment: for each vertex of `region`, the segment of its nearest bone or
/// tissue surface point (rest pose), as rigid skinning would bind it.
pub fn nearest_segments(model: &Canonical, region: &JointRegion) -> Vec<usize> {
    let reach = region
        .vertices
        .iter()
        .map(|&v| model.skin.mesh.positions[v as usize].distance(region.centre))
        .fold(0.0, f64::max)
        + 0.3;
    let mut candidates: Vec<(DVec3, usize)> = Vec::new();
    for (b, mesh) in model.bones.iter().zip(model.bone_meshes_world()) {
        candidates.extend(mesh.positions.iter().map(|p| (*p, b.segment)));
    }
    for (t, mesh) in model.tissues.iter().zip(model.tissue_meshes_world()) {
        candidates.extend(mesh.positions.iter().map(|p| (*p, t.segment)));
    }
    candidates.retain(|(p, _)| p.distance(region.centre) <= reach);
    region
        .vertices
        .iter()
        .map(|&v| {
            let q = model.skin.mesh.positions[v as usize];
            candidates
                .iter()
                .min_by(|a, b| a.0.distance_squared(q).total_cmp(&b.0.distance_squared(q)))
                .map_or(0, |c| c.1)
        })
        .collect()
}

/// The region's vertices moved rigidly with `segments` (from [`nearest_segments`]) to the
/// pose `world` (one transform per segment); every other vertex of `skin` is kept.
/// `None` when the lengths do not fit `model`.
pub fn rigid_skin(
    model: &Canonical,
    region: &JointRegion,
    segments: &[usize],
    world: &[DAffine3],
    skin: &[DVec3],
) -> Option<Vec<DVec3>> {
    let rest = &model.skin.mesh.positions;
    if world.len() != model.segments.len() || skin.len() != rest.len() {
        return None;
    }
    let mut out = skin.to_vec();
    for (&v, &s) in region.vertices.iter().zip(segments) {
        let m = *world.get(s)? * model.segments.get(s)?.world_from_segment.inverse();
        *out.get_mut(v as usize)? = m.transform_point3(*rest.get(v as usize)?);
    }
    Some(out)
}

/// How a region's surface came through a pose.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SurfaceChange {
    /// Edges between two triangles of the region.
    pub edges: usize,
    /// Median change of the angle between the two triangles' normals, degrees.
    pub dihedral_median_deg: f64,
    /// Its 99th percentile, degrees.
    pub dihedral_p99_deg: f64,
    /// Edges folded into a crease: normals more than 60° apart, not so at rest.
    pub creases: usize,
    /// Triangles whose area fell below a quarter of their rest area.
    pub collapsed: usize,
}

/// [`SurfaceChange`] of `region` (of `model`) from the rest skin of `model` to `posed`
/// (`None` when `posed` is not a skin of `model`).
pub fn surface_change(
    model: &Canonical,
    region: &JointRegion,
    posed: &[DVec3],
) -> Option<SurfaceChange> {
    let tris = &model.skin.mesh.triangles;
    let rest = &model.skin.mesh.positions;
    if posed.len() != rest.len() || region.triangles.iter().any(|&t| t >= tris.len()) {
        return None;
    }
    let normal = |p: &[DVec3], t: usize| {
        let [a, b, c] = tris[t].map(|i| p[i as usize]);
        (b - a).cross(c - a)
    };
    let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for &t in &region.triangles {
        for e in 0..3 {
            let (a, b) = (tris[t][e], tris[t][(e + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push(t);
        }
    }
    let angle = |p: &[DVec3], f0: usize, f1: usize| {
        normal(p, f0)
            .normalize_or_zero()
            .dot(normal(p, f1).normalize_or_zero())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    };
    let (mut changes, mut creases) = (Vec::new(), 0);
    for f in edges.values() {
        let [f0, f1] = f[..] else { continue };
        let (before, after) = (angle(rest, f0, f1), angle(posed, f0, f1));
        changes.push((after - before).abs());
        if after > 60.0 && before <= 60.0 {
            creases += 1;
        }
    }
    changes.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        changes
            .get(((changes.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let collapsed = region
        .triangles
        .iter()
        .filter(|&&t| {
            let (n0, n1) = (normal(rest, t), normal(posed, t));
            n1.length() < 0.25 * n0.length()
        })
        .count();
    Some(SurfaceChange {
        edges: changes.len(),
        dihedral_median_deg: pct(0.5),
        dihedral_p99_deg: pct(0.99),
        creases,
        collapsed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::Pose;

    #[test]
    fn interpolation_folds_a_flexed_knee_less_than_rigid_attachment() {
        let m = crate::glb::test_canonical();
        let weights = crate::anim::weights::test_weights();
        let knee = m.segment("l_carpus").unwrap();
        let mut pose = Pose::rest(m);
        pose.turn(m, knee, DVec3::X, 60f64.to_radians());
        pose.turn(
            m,
            m.segment("l_fore_cannon").unwrap(),
            DVec3::X,
            30f64.to_radians(),
        );
        let world = pose.world(m);
        let shapes = m.muscle_shapes(&world);
        let smooth = weights.deform(m, &world, &shapes);
        let r = region(m, knee, 0.15).unwrap();
        assert!(r.triangles.len() > 500, "{} triangles", r.triangles.len());
        let rigid = rigid_skin(m, &r, &nearest_segments(m, &r), &world, &smooth).unwrap();
        let (a, b) = (
            surface_change(m, &r, &smooth).unwrap(),
            surface_change(m, &r, &rigid).unwrap(),
        );
        assert!(
            a.dihedral_p99_deg < b.dihedral_p99_deg,
            "{a:?} vs rigid {b:?}"
        );
        assert!(a.creases < b.creases, "{a:?} vs rigid {b:?}");
    }
}
