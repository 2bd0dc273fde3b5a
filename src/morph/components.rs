//! Bones, muscles and tissue on the placed hierarchy (§3.3, §3.4): conformational scale
//! values from measured dimensions, net of the scale the hierarchy already applied (the
//! paper's barrel example, b_s = (b_lc b_wt) / (b_lt b_wc)), scale bones along an axis;
//! muscle slices are scaled the same way, interpolated along the muscle; tissue likewise.
//! Everything fixed to a bone (muscle attachments, anchors, tissue centres) follows it.

use super::hierarchy::Placement;
use super::rules::{matches, muscle_weight};
use crate::model::{Anchor, Canonical, Marker, MuscleSlice};
use glam::{DAffine3, DMat3, DVec3};

/// One conformational scale value as applied.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AppliedScale {
    /// The rule's name.
    pub name: String,
    /// The measured dimension's ratio to the canonical's.
    pub ratio: f64,
    /// The ratio net of the overall scale (1 = in proportion with the canonical).
    pub net: f64,
}

/// Scale by `k` along the unit vector `u`.
fn along(u: DVec3, k: f64) -> DMat3 {
    let u = u.normalize_or_zero();
    DMat3::IDENTITY + DMat3::from_cols(u * u.x, u * u.y, u * u.z) * (k - 1.0)
}

/// Measures a dimension between two markers: (target, canonical), metres.
pub type DimensionMeasure<'a> = dyn Fn(&[String; 2]) -> Option<(f64, f64)> + 'a;

/// Each rule's measured ratio, given a dimension measure for the target and the canonical.
pub fn rule_scales(
    model: &Canonical,
    overall: f64,
    measure: &DimensionMeasure,
) -> Vec<AppliedScale> {
    model
        .morph
        .scale
        .iter()
        .filter_map(|r| {
            let (t, c) = measure(&r.markers)?;
            let ratio = (t / c.max(1e-9)).clamp(0.2 * overall, 5.0 * overall);
            Some(AppliedScale {
                name: r.name.clone(),
                ratio,
                net: ratio / overall,
            })
        })
        .collect()
}

/// Builds the morphed model on `placement` with the conformational `applied` scales.
pub fn morphed_model(
    model: &Canonical,
    placement: &Placement,
    applied: &[AppliedScale],
) -> Canonical {
    let rules = &model.morph.scale;
    let rule = |name: &str| rules.iter().find(|r| r.name == name);
    let mut scales = placement.scales.clone();
    // Bones: the scale along each rule's axis, expressed in the segment's rest frame.
    for a in applied {
        let Some(r) = rule(&a.name) else { continue };
        let axis = DVec3::from_array(r.axis);
        for (i, s) in model.segments.iter().enumerate() {
            if r.segments.iter().any(|p| matches(p, &s.name)) {
                // Net of the scale the hierarchy already applied along this axis (the
                // paper's b_s = (b_lc b_wt) / (b_lt b_wc), with the applied scale known).
                let u = (s.world_from_segment.matrix3.transpose() * axis).normalize_or_zero();
                let applied = (scales[i] * u).length().max(1e-9);
                scales[i] *= along(u, a.ratio / applied);
            }
        }
    }
    // The skin is morphed by the next stage (§4); until then the morphed model has none.
    let mut out = model.without_skin();
    for (i, s) in out.segments.iter_mut().enumerate() {
        s.world_from_segment = placement.frames[i];
        s.parent_from_segment = match s.parent {
            Some(p) => placement.frames[p].inverse() * placement.frames[i],
            None => placement.frames[i],
        };
        s.tip = scales[i] * s.tip;
    }
    for b in &mut out.bones {
        let m = scales[b.segment];
        for p in &mut b.mesh.positions {
            *p = m * *p;
        }
    }
    let o = placement.overall;
    // Each muscle's slice scale, slice by slice: what its anchors' offsets scale by.
    let mut slice_scale: Vec<Vec<f64>> = vec![Vec::new(); out.muscles.len()];
    for (mi, mu) in out.muscles.iter_mut().enumerate() {
        for a in &mut mu.attachments {
            a.local = scales[a.segment] * a.local;
        }
        let n = mu.slices.len();
        let name = model.muscles[mi].name.clone();
        for (k, sl) in mu.slices.iter_mut().enumerate() {
            let f = if n > 1 {
                k as f64 / (n - 1) as f64
            } else {
                0.0
            };
            let mut g = o;
            for a in applied {
                if let Some(r) = rule(&a.name) {
                    let w = r
                        .muscles
                        .iter()
                        .map(|e| muscle_weight(e, &name, f))
                        .fold(0.0, f64::max);
                    g *= 1.0 + (a.net - 1.0) * w;
                }
            }
            slice_scale[mi].push(g);
            *sl = MuscleSlice {
                half_thickness: sl.half_thickness * g,
                half_width: sl.half_width * g,
            };
        }
        mu.rest_volume = 0.0;
        let shape = mu.shape(
            &out.segments
                .iter()
                .map(|s| s.world_from_segment)
                .collect::<Vec<_>>(),
        );
        mu.rest_volume = shape.volume();
    }
    for t in &mut out.tissues {
        let seg = &model.segments[t.segment];
        t.center = scales[t.segment] * t.center;
        let mut radii = t.radii * o;
        for a in applied {
            let Some(r) = rule(&a.name) else { continue };
            if !r.tissues.iter().any(|p| matches(p, &t.name)) {
                continue;
            }
            // The ellipsoid's axes in the world at rest; each radius scales by how much of
            // the rule's axis it carries.
            let axes = seg.world_from_segment.matrix3 * DMat3::from_quat(t.rotation);
            let axis = DVec3::from_array(r.axis).normalize_or_zero();
            for k in 0..3 {
                let c = axes.col(k).dot(axis).powi(2);
                radii[k] *= 1.0 + (a.net - 1.0) * c;
            }
        }
        t.radii = radii;
    }
    let frames: Vec<DAffine3> = out.segments.iter().map(|s| s.world_from_segment).collect();
    let shapes = out.muscle_shapes(&frames);
    // A bone anchor is fixed in its segment's (scaled) frame; a muscle anchor's parameters
    // are relative to the slices, but its offset and residual are lengths: they scale with
    // the slices under them.
    let scale_at = |m: usize, s: f64| {
        let g = &slice_scale[m];
        if g.is_empty() {
            return o;
        }
        let k = (s.max(0.0).floor() as usize).min(g.len() - 1);
        let t = (s - k as f64).clamp(0.0, 1.0);
        g[k] * (1.0 - t) + g[(k + 1).min(g.len() - 1)] * t
    };
    // A tissue anchor is relative to its ellipsoid's radii: it follows them as it is.
    let follow = |a: &Anchor| match *a {
        Anchor::Tissue { .. } => *a,
        Anchor::Bone { segment, local } => Anchor::Bone {
            segment,
            local: scales[segment] * local,
        },
        Anchor::Muscle {
            muscle,
            s,
            angle,
            offset,
            residual,
        } => Anchor::Muscle {
            muscle,
            s,
            angle,
            offset: offset * scale_at(muscle, s),
            residual: residual * scale_at(muscle, s),
        },
    };
    for f in &mut out.features {
        f.anchor = follow(&f.anchor);
    }
    out.markers = out
        .markers
        .iter()
        .map(|m| {
            let anchor = follow(&m.anchor);
            Marker {
                position: anchor.position(&frames, &shapes, &out.tissues),
                anchor,
                ..m.clone()
            }
        })
        .collect();
    out
}
