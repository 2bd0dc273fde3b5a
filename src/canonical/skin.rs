//! The skin's implicit function: every bone (that the skin wraps), muscle and tissue
//! ellipsoid as a primitive, inflated by the skin's thickness over it.

use crate::geometry::implicit::{Primitive, SkinField};
use crate::geometry::shapes::{Section, section_frames};
use crate::model::MuscleShape;
use crate::spec::{Resolved, SkinParams};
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
) -> (Vec<Primitive>, Vec<u32>) {
    let mut prims = Vec::new();
    let mut groups = Vec::new();
    let close = |prims: &Vec<Primitive>, groups: &mut Vec<u32>| {
        let g = groups.last().map_or(0, |g| g + 1);
        groups.resize(prims.len(), g);
    };
    for s in &r.segments {
        let Some(b) = &s.bone else { continue };
        if !b.skin {
            continue;
        }
        for t in &b.tubes {
            let centers: Vec<DVec3> = t.sections.iter().map(|s| s.center).collect();
            let frames = section_frames(&centers, t.side);
            tube_pieces(&t.sections, &frames, p.bone_inflate, &mut prims);
        }
        for e in &b.blobs {
            prims.push(Primitive::Ellipsoid {
                center: e.center,
                axes: e.axes,
                radii: e.radii + DVec3::splat(p.bone_inflate),
            });
        }
        close(&prims, &mut groups);
    }
    for m in muscles {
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
        close(&prims, &mut groups);
    }
    for t in &r.tissues {
        prims.push(Primitive::Ellipsoid {
            center: t.blob.center,
            axes: t.blob.axes,
            radii: t.blob.radii + DVec3::splat(p.tissue_inflate),
        });
        close(&prims, &mut groups);
    }
    (prims, groups)
}

/// The skin field, clipped at the ground y = 0.
pub fn field(r: &Resolved, muscles: &[MuscleShape], p: &SkinParams) -> SkinField {
    let (prims, groups) = primitives(r, muscles, p);
    SkinField::new(prims, groups, p.blend, 0.0)
}
