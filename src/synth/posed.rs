//! A synthetic target in a posture. Its components are the warped truth's with the
//! segments turned ([`Posture`]); its skin is built anew from those posed components by the
//! canonical builder's own implicit surface ([`crate::canonical::skin_surface`]), not by the
//! morph's interpolants, so a morph compared with it is checked by an independent method.
//! The new skin has its own topology: compare by surface distance.

use super::Proportions;
use super::posture::Posture;
use crate::geometry::implicit::{Ground, Sole};
use crate::geometry::{Bvh, TriMesh};
use crate::model::{Canonical, SkinMesh};
use crate::spec::{Resolved, SkinParams};
use glam::{DAffine3, DMat3, DVec3};
use rayon::prelude::*;

/// The spec's bones and tissue carried onto the target: the warp `prop` (pointwise for
/// centres, its local stretch for radii), then each segment's rigid turn `posed[i] ·
/// rest[i]⁻¹`. Tissue comes from the posed `truth` itself.
fn posed_resolved(
    r: &Resolved,
    truth: &Canonical,
    prop: &Proportions,
    posed: &[DAffine3],
) -> Resolved {
    let rest = truth.rest_transforms();
    let turn: Vec<DAffine3> = posed
        .iter()
        .zip(&rest)
        .map(|(p, w)| *p * w.inverse())
        .collect();
    let mut out = r.clone();
    for (i, s) in out.segments.iter_mut().enumerate() {
        let Some(b) = s.bone.as_mut() else { continue };
        let t = turn[i];
        b.inflate = b.inflate.map(|x| x * prop.size);
        for tube in &mut b.tubes {
            let mid = tube.sections[tube.sections.len() / 2].center;
            tube.side = (t.matrix3 * (prop.jacobian(mid) * tube.side)).normalize_or(tube.side);
            for sec in &mut tube.sections {
                let g = prop.jacobian(sec.center).determinant().abs().cbrt();
                sec.center = t.transform_point3(prop.warp(sec.center));
                sec.ru *= g;
                sec.rv *= g;
            }
        }
        for blob in &mut b.blobs {
            let jac = prop.jacobian(blob.center);
            for k in 0..3 {
                blob.radii[k] *= (jac * blob.axes.col(k)).length();
            }
            blob.center = t.transform_point3(prop.warp(blob.center));
            blob.axes = t.matrix3 * blob.axes;
        }
    }
    for (def, tissue) in out.tissues.iter_mut().zip(&truth.tissues) {
        let w = posed[tissue.segment];
        def.blob.center = w.transform_point3(tissue.center);
        def.blob.axes = w.matrix3 * DMat3::from_quat(tissue.rotation);
        def.blob.radii = tissue.radii;
    }
    out
}

/// The nearest vertex of `mesh` to `p`.
fn nearest(mesh: &TriMesh, bvh: &Bvh, p: DVec3) -> u32 {
    crate::canonical::nearest_vertex(mesh, bvh, p)
}

/// Each hoof's sole, where the warped truth's skin ends below it standing square (`rest`),
/// carried with its hoof to `world`. A hoof tipped mid-stride keeps its toe, which the
/// level ground y = 0 cut off (and moved the toe's marker up the hoof), and a warp that
/// set the hooves lower keeps their soles: the hoof bones stood 17.6 mm out of the
/// truth's skin in both. The sole clips within twice the hoof bone's radius of its centre.
fn soles(truth: &Canonical, rest: &[DAffine3], world: &[DAffine3]) -> Ground {
    let soles = truth
        .bones
        .iter()
        .filter(|b| b.name.ends_with("_p3") && !b.mesh.positions.is_empty())
        .filter_map(|b| {
            let (at, to) = (rest.get(b.segment)?, world.get(b.segment)?);
            let points: Vec<DVec3> = b
                .mesh
                .positions
                .iter()
                .map(|p| at.transform_point3(*p))
                .collect();
            let centre = points.iter().copied().sum::<DVec3>() / points.len() as f64;
            let radius = points
                .iter()
                .map(|p| p.distance(centre))
                .fold(0.0, f64::max);
            // The warped truth's sole: its skin's lowest point near the hoof (the warp
            // moves the canonical's level ground with the hoof).
            let reach = 2.0 * radius;
            let sole = (truth.skin.mesh.positions.iter())
                .filter(|p| p.distance_squared(centre) < reach * reach)
                .map(|p| p.y)
                .fold(f64::INFINITY, f64::min);
            let sole = if sole.is_finite() { sole } else { 0.0 };
            let carry = *to * at.inverse();
            Some(Sole {
                point: carry.transform_point3(DVec3::new(centre.x, sole, centre.z)),
                normal: carry.transform_vector3(DVec3::Y).normalize_or(DVec3::Y),
                centre: carry.transform_point3(centre),
                reach,
            })
        })
        .collect();
    Ground::Soles(soles)
}

/// The skin's thickness, blend radii and grid are lengths of the body: on a target `size`
/// times the canonical's they scale with it, as the warped canonical's skin does.
fn scaled(params: &SkinParams, size: f64) -> SkinParams {
    let mut p = params.clone();
    p.cell *= size;
    p.blend *= size;
    p.bone_inflate *= size;
    p.muscle_inflate *= size;
    p.tissue_inflate *= size;
    for b in p.zone_blend.values_mut() {
        *b *= size;
    }
    p
}

/// `truth` (a warped canonical standing square, built from `r` with the skin `params`)
/// in `posture`, its skin made anew from the posed components on a grid of `cell` metres
/// at the canonical's size (the skin's lengths scale with the target's `prop.size`).
/// The hooves stay on the ground (the lowest hoof where it was).
pub fn posed_truth(
    truth: &Canonical,
    r: &Resolved,
    params: &SkinParams,
    prop: &Proportions,
    posture: &Posture,
    cell: f64,
) -> Result<Canonical, crate::spec::SpecError> {
    let size = prop.size.max(1e-6);
    let params = scaled(
        &SkinParams {
            cell,
            ..params.clone()
        },
        size,
    );
    let mut pose = posture.pose(truth);
    let rest = truth.rest_transforms();
    let lift = truth.lowest_hoof(&pose.world(truth)) - truth.lowest_hoof(&rest);
    if lift.is_finite() {
        pose.body = DAffine3::from_translation(DVec3::new(0.0, -lift, 0.0)) * pose.body;
    }
    let world = pose.world(truth);
    let shapes = truth.muscle_shapes(&world);
    let resolved = posed_resolved(r, truth, prop, &world);
    let mesh = crate::canonical::skin_surface(
        &resolved,
        &shapes,
        &params,
        params.cell,
        soles(truth, &rest, &world),
        &|_, _| {},
    )?;
    let bvh = Bvh::new(&mesh);

    // Markers are placed on the new skin below.
    let mut out = truth.clone();
    out.set_segment_frames(&world);
    // Each new vertex takes the zone of the nearest posed feature point.
    let feature_at: Vec<DVec3> = truth
        .features
        .par_iter()
        .map(|f| f.anchor.position(&world, &shapes, &truth.tissues))
        .collect();
    let feature_zone: Vec<u16> = truth
        .features
        .iter()
        .map(|f| truth.skin.zone.get(f.vertex as usize).copied().unwrap_or(0))
        .collect();
    let zone: Vec<u16> = mesh
        .positions
        .par_iter()
        .map(|v| {
            feature_at
                .iter()
                .enumerate()
                .min_by(|a, b| {
                    a.1.distance_squared(*v)
                        .total_cmp(&b.1.distance_squared(*v))
                })
                .map_or(0, |(k, _)| feature_zone[k])
        })
        .collect();
    for (f, p) in out.features.iter_mut().zip(&feature_at) {
        f.vertex = nearest(&mesh, &bvh, *p);
    }
    // A marker sits on the skin over its landmark: at the surface point nearest the
    // landmark's posed position. Snapped to the nearest vertex of the new mesh instead, it
    // took up to 7.5 mm of error (half an edge) on a target standing square, against the
    // 1 mm of noise asked.
    for m in &mut out.markers {
        let at = m.anchor.position(&world, &shapes, &truth.tissues);
        m.vertex = nearest(&mesh, &bvh, at);
        m.position = bvh
            .closest_point(at, f64::INFINITY)
            .map_or(mesh.positions[m.vertex as usize], |c| c.point);
        m.anchor = m
            .anchor
            .reattached(m.position, &world, &shapes, &truth.tissues);
    }
    out.skin = SkinMesh { mesh, zone };
    Ok(out)
}
