//! The skin's implicit function: every bone (that the skin wraps), muscle and tissue
//! ellipsoid as a primitive, inflated by the skin's thickness over it.

use crate::geometry::implicit::{Ground, Primitive, SkinField};
use crate::geometry::shapes::{Section, section_frames};
use crate::model::MuscleShape;
use crate::spec::{Resolved, SkinParams, SpecError};
use glam::DVec3;

fn tube_pieces(
    sections: &[Section],
    frames: &[(DVec3, DVec3, DVec3)],
    inflate: f64,
    out: &mut Vec<Primitive>,
) {
    for i in 0..sections.len().saturating_sub(1) {
        let (a, b) = (sections[i], sections[i + 1]);
        let axis = (b.center - a.center).normalize_or_zero();
        if axis == DVec3::ZERO {
            continue;
        }
        let u0 = frames[i].1 + frames[i + 1].1;
        let u = (u0 - axis * u0.dot(axis)).normalize_or(axis.any_orthonormal_vector());
        out.push(Primitive::Tube {
            a: a.center,
            b: b.center,
            round: (i > 0, i + 2 < sections.len()),
            u,
            ra: (a.ru + inflate, a.rv + inflate),
            rb: (b.ru + inflate, b.rv + inflate),
        });
    }
}

/// The primitives of the skin: bones, muscles and tissue, inflated.
pub fn primitives(
    r: &Resolved,
    muscles: &[MuscleShape],
    p: &SkinParams,
) -> (Vec<Primitive>, Vec<u32>, Vec<f64>) {
    let mut prims = Vec::new();
    let mut groups = Vec::new();
    let mut blends = Vec::new();
    let zone_blend = |zone: usize| {
        let name = &r.zones[zone];
        let bare = name
            .strip_prefix("l_")
            .or_else(|| name.strip_prefix("r_"))
            .unwrap_or(name);
        p.zone_blend.get(bare).copied().unwrap_or(p.blend)
    };
    let mut close = |prims: &Vec<Primitive>, groups: &mut Vec<u32>, blend: f64| {
        if groups.len() == prims.len() {
            return;
        }
        let g = blends.len() as u32;
        groups.resize(prims.len(), g);
        blends.push(blend);
    };
    for s in &r.segments {
        let Some(b) = &s.bone else { continue };
        let blend = zone_blend(s.zone);
        if !b.skin {
            continue;
        }
        let inflate = b.inflate.unwrap_or(p.bone_inflate);
        for t in &b.tubes {
            let centers: Vec<DVec3> = t.sections.iter().map(|s| s.center).collect();
            let frames = section_frames(&centers, t.side);
            tube_pieces(&t.sections, &frames, inflate, &mut prims);
        }
        for e in &b.blobs {
            prims.push(Primitive::Ellipsoid {
                center: e.center,
                axes: e.axes,
                radii: e.radii + DVec3::splat(inflate),
            });
        }
        close(&prims, &mut groups, blend);
    }
    for (m, def) in muscles.iter().zip(&r.muscles) {
        let ends = [def.points[0].0, def.points[def.points.len() - 1].0];
        let blend = zone_blend(r.segments[ends[0]].zone).min(zone_blend(r.segments[ends[1]].zone));
        // Muscles fade into their attachments instead of ending in a step.
        let n = m.centers.len();
        let sections: Vec<Section> = m
            .centers
            .iter()
            .zip(&m.radii)
            .enumerate()
            .map(|(i, (c, r))| {
                let k = if i == 0 || i + 1 == n { 0.35 } else { 1.0 };
                Section {
                    center: *c,
                    ru: r.0 * k,
                    rv: r.1 * k,
                }
            })
            .collect();
        tube_pieces(&sections, &m.frames, p.muscle_inflate, &mut prims);
        close(&prims, &mut groups, blend);
    }
    for t in &r.tissues {
        prims.push(Primitive::Ellipsoid {
            center: t.blob.center,
            axes: t.blob.axes,
            radii: t.blob.radii + DVec3::splat(p.tissue_inflate),
        });
        close(&prims, &mut groups, zone_blend(r.segments[t.segment].zone));
    }
    (prims, groups, blends)
}

/// Most grid points the polygonizer may sample (8 bytes each, plus the mesh): about
/// 40 times the bundled horse's, so a finer `cell` works, one that would exhaust memory not.
pub const MAX_GRID_POINTS: f64 = 40e6;

/// Most blocks of the field's spatial index (components spread over tens of metres).
pub const MAX_BLOCKS: f64 = 4e6;

/// The skin field, clipped by `ground`, once its footprint at `cell` is known to fit the
/// budget.
pub fn field(
    r: &Resolved,
    muscles: &[MuscleShape],
    p: &SkinParams,
    cell: f64,
    ground: Ground,
) -> Result<SkinField, SpecError> {
    let (prims, groups, blends) = primitives(r, muscles, p);
    let (blocks, grid) = crate::geometry::implicit::footprint(&prims, &blends, cell);
    if !(blocks <= MAX_BLOCKS && grid <= MAX_GRID_POINTS) {
        return Err(SpecError::TooLarge {
            message: format!(
                "the skin would need {grid:.3e} grid points at cell = {cell} m (at most {MAX_GRID_POINTS:.0e}) and {blocks:.3e} index blocks (at most {MAX_BLOCKS:.0e}): raise `cell` in creature.toml, or bring the components closer together"
            ),
        });
    }
    Ok(SkinField::new(prims, groups, blends, ground))
}
