//! Placing the segment hierarchy on the target (§3.2, from 3D markers). Joint centres with
//! a rule are carried by their markers; chains between two of them (vertebrae) are rotated
//! onto the measured end-to-end segment with the rest of the translation spread along them;
//! the remaining segments follow their parents. Each segment then turns to point at its
//! morphed child, and its bone is stretched to the new length.

use super::fit::{Similarity, fit};
use crate::model::{Canonical, Segment, Side};
use glam::{DAffine3, DMat3, DQuat, DVec3};

/// Weight of the similarity prior in the joint rules' affine fits, relative to the spread of
/// their markers: four well-spread markers decide, three or nearly coplanar ones do not make
/// the fit ill-posed.
const AFFINE_PRIOR: f64 = 0.05;

/// The stretch along the segment's local `axis` that an affine fit of its markers shows,
/// within a factor 0.7 to 1.4 of their similarity's scale `s`.
fn axis_scale(affine: Option<&DMat3>, rest: &DAffine3, axis: DVec3, s: f64) -> f64 {
    affine.map_or(s, |m| {
        (*m * (rest.matrix3 * axis))
            .length()
            .clamp(0.7 * s, 1.4 * s)
    })
}

/// The placed hierarchy: a rigid frame and a local bone scale per segment.
#[derive(Clone, Debug)]
pub struct Placement {
    /// World transform of each segment (rotation and translation only).
    pub frames: Vec<DAffine3>,
    /// Linear map applied to everything fixed in the segment's frame (bone mesh, muscle
    /// attachments, tissue centres, anchors): the hierarchy's stretch, then the
    /// conformational scales.
    pub scales: Vec<DMat3>,
    /// The overall scale of the target relative to the canonical.
    pub overall: f64,
}

impl Placement {
    /// The placement with each segment `i` stretched by `stretch[i]` along its long axis
    /// (its frame's z): its bone and everything fixed in its frame, and the joints of its
    /// children, which carry the segments below along; every segment keeps its turn. The
    /// limb fit measures these stretches ([`super::limbs::fit_limbs`]).
    pub fn stretched(&self, model: &Canonical, stretch: &[f64]) -> Placement {
        let n = self.frames.len().min(model.segments.len());
        let factor = |i: usize| {
            stretch
                .get(i)
                .copied()
                .filter(|f| f.is_finite() && *f > 0.0)
        };
        let mut frames = self.frames.clone();
        let mut scales = self.scales.clone();
        for i in 0..n {
            if let Some(f) = factor(i) {
                scales[i] = DMat3::from_diagonal(DVec3::new(1.0, 1.0, f)) * scales[i];
            }
            let Some(p) = model.segments[i].parent.filter(|&p| p < i) else {
                continue;
            };
            let mut local = self.frames[p].inverse() * self.frames[i];
            local.translation.z *= factor(p).unwrap_or(1.0);
            frames[i] = frames[p] * local;
        }
        Placement {
            frames,
            scales,
            overall: self.overall,
        }
    }
}

/// The entry of a per-segment table of morph.toml for `seg` (by full or unprefixed name).
fn entry<'a, T>(table: &'a std::collections::BTreeMap<String, T>, seg: &Segment) -> Option<&'a T> {
    let bare = seg
        .name
        .strip_prefix("l_")
        .or_else(|| seg.name.strip_prefix("r_"))
        .unwrap_or(&seg.name);
    table.get(&seg.name).or_else(|| table.get(bare))
}

/// The protocol index of marker `id` as seen from `seg`'s side: a right segment's rules are
/// written with left ids and use the `r_` twins.
fn side_marker(seg: &Segment, id: &str) -> Option<usize> {
    let id = match seg.side {
        Side::Right if id.starts_with("l_") => super::align::twin(id)?,
        _ => id.to_string(),
    };
    super::align::index(&id)
}

/// The marker indices of each segment's joint rule (right side uses the `r_` twins).
pub fn rule_markers(model: &Canonical) -> Vec<Option<Vec<usize>>> {
    model
        .segments
        .iter()
        .map(|s| {
            entry(&model.morph.joints, s)?
                .iter()
                .map(|id| side_marker(s, id))
                .collect()
        })
        .collect()
}

/// The child whose joint is the segment's far end, if any; a segment's only child
/// continues its line even when its joint is off the tip (the skull on the atlas, whose
/// occipital joint sits above the atlas' axis).
fn primary_child(model: &Canonical, i: usize) -> Option<usize> {
    let s = &model.segments[i];
    let tip = s.world_from_segment.transform_point3(s.tip);
    let len = s.tip.length().max(1e-9);
    let children: Vec<(usize, f64)> = model
        .segments
        .iter()
        .enumerate()
        .filter(|(_, c)| c.parent == Some(i))
        .map(|(j, c)| (j, c.world_from_segment.translation.distance(tip)))
        .collect();
    if let [(only, d)] = children[..]
        && d < len
    {
        return Some(only);
    }
    children
        .into_iter()
        .filter(|(_, d)| *d < 0.05 * len)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(j, _)| j)
}

/// The target's width relative to the canonical's, net of the overall scale: the mean
/// ratio of the hip and shoulder widths (1 when they are missing).
fn body_width(canonical: &[DVec3], target: &[DVec3], overall: f64) -> f64 {
    let pairs = [
        ("l_tuber_coxae", "r_tuber_coxae"),
        ("l_point_of_shoulder", "r_point_of_shoulder"),
    ];
    let ratios: Vec<f64> = pairs
        .iter()
        .filter_map(|(a, b)| {
            let (a, b) = (super::align::index(a)?, super::align::index(b)?);
            let c = canonical.get(a)?.distance(*canonical.get(b)?);
            let t = target.get(a)?.distance(*target.get(b)?);
            (c > 1e-9).then(|| t / c / overall.max(1e-9))
        })
        .collect();
    if ratios.is_empty() {
        1.0
    } else {
        (ratios.iter().sum::<f64>() / ratios.len() as f64).clamp(0.7, 1.5)
    }
}

/// Places the hierarchy on `target` (complete, world frame), given the canonical markers.
pub fn place(model: &Canonical, canonical: &[DVec3], target: &[DVec3]) -> Placement {
    let n = model.segments.len();
    let overall = fit(canonical, target, true).map_or(1.0, |s| s.scale);
    let rules = rule_markers(model);
    let width = body_width(canonical, target, overall);
    let joint_c: Vec<DVec3> = model
        .segments
        .iter()
        .map(|s| s.world_from_segment.translation)
        .collect();
    let mut joint: Vec<Option<DVec3>> = vec![None; n];
    let mut rule_fit: Vec<Option<Similarity>> = vec![None; n];
    let mut affine: Vec<Option<DMat3>> = vec![None; n];
    // 1. Joints with rules.
    for i in 0..n {
        if let Some(idx) = &rules[i] {
            let s: Vec<DVec3> = idx.iter().map(|&k| canonical[k]).collect();
            let d: Vec<DVec3> = idx.iter().map(|&k| target[k]).collect();
            if let Some(f) = fit(&s, &d, true) {
                // A limb's markers are on its lateral skin: a wider limb puts them further
                // from the joint, so its lateral offset scales with the body's width.
                let extra = if model.segments[i].side != Side::Midline {
                    let c = s.iter().sum::<DVec3>() / s.len() as f64;
                    let off = f.rotation * (joint_c[i] - c) * f.scale;
                    DVec3::X * (off.x * (width - 1.0))
                } else {
                    DVec3::ZERO
                };
                joint[i] = Some(f.apply(joint_c[i]) + extra);
                affine[i] = Some(super::fit::affine_fit(&s, &d, &f, AFFINE_PRIOR).0);
                rule_fit[i] = Some(f);
            }
        }
    }
    let primary: Vec<Option<usize>> = (0..n).map(|i| primary_child(model, i)).collect();
    let tips: Vec<Option<usize>> = model
        .segments
        .iter()
        .map(|s| side_marker(s, entry(&model.morph.tips, s)?))
        .collect();
    // The turn of each chain link, interpolated along its chain.
    let mut link_turn: Vec<Option<DQuat>> = vec![None; n];
    // 2. Chains between a ruled ancestor and a ruled descendant (§3.2).
    for d in 0..n {
        if joint[d].is_none() || rules[d].is_none() {
            continue;
        }
        // Walk up through parents whose primary child is the previous segment: a chain is
        // the main line of a column, never a side branch (the scapula hangs from T4, the
        // sternum from T8; neither bends the thoracic chain). Its ruled top end may branch
        // off, though: the sacrum hangs from L6, whose main line is the lumbar chain.
        let mut path = vec![d];
        let mut a = model.segments[d].parent;
        let mut below = d;
        while let Some(p) = a {
            if rule_fit[p].is_some() {
                break;
            }
            if primary[p] != Some(below) {
                a = None;
                break;
            }
            path.push(p);
            below = p;
            a = model.segments[p].parent;
        }
        let Some(a) = a else { continue };
        if path.len() < 2 {
            continue;
        }
        path.push(a);
        path.reverse(); // a, u1, ..., d
        let (p0, pn) = (joint_c[a], joint_c[d]);
        let (Some(q0), Some(qn)) = (joint[a], joint[d]) else {
            continue;
        };
        let mut arc = vec![0.0];
        for w in path.windows(2) {
            let l = arc[arc.len() - 1] + joint_c[w[0]].distance(joint_c[w[1]]);
            arc.push(l);
        }
        let total = arc[arc.len() - 1].max(1e-9);
        // The chain bends along its length: each link turns by the rotation of its end
        // segments' markers, interpolated along the arc (a head turned at the poll turns
        // the neck's top links most, a lowered neck its base), at the animal's size.
        let (ra, rd) = match (rule_fit[a], rule_fit[d]) {
            (Some(fa), Some(fd)) => (fa.rotation, fd.rotation),
            _ => (DQuat::IDENTITY, DQuat::IDENTITY),
        };
        // Each link's turn, at the middle of its arc.
        let turns: Vec<DQuat> = (0..path.len() - 1)
            .map(|k| ra.slerp(rd, 0.5 * (arc[k] + arc[k + 1]) / total))
            .collect();
        let mut bent = vec![q0];
        for (k, w) in path.windows(2).enumerate() {
            bent.push(bent[k] + turns[k] * ((joint_c[w[1]] - joint_c[w[0]]) * overall));
        }
        // Rotated onto the measured end-to-end segment; what is left of the end's
        // translation is spread along the chain.
        let end = bent[bent.len() - 1];
        let rot = DQuat::from_rotation_arc(
            (end - q0).normalize_or((pn - p0).normalize_or(DVec3::Z)),
            (qn - q0).normalize_or(DVec3::Z),
        );
        let placed: Vec<DVec3> = bent.iter().map(|p| q0 + rot * (*p - q0)).collect();
        let residual = qn - placed[placed.len() - 1];
        for (k, &seg) in path.iter().enumerate().skip(1).take(path.len() - 2) {
            joint[seg] = Some(placed[k] + residual * (arc[k] / total));
            link_turn[seg] = Some(rot * turns[k]);
        }
    }
    // 3. Frames and stretches, parents first (segments are stored parents first).
    let mut frames = vec![DAffine3::IDENTITY; n];
    let mut scales = vec![DMat3::IDENTITY; n];
    let mut delta = vec![DQuat::IDENTITY; n];
    for i in 0..n {
        let seg = &model.segments[i];
        let rest = seg.world_from_segment;
        let rest_rot = DQuat::from_mat3(&rest.matrix3);
        let parent_delta = seg
            .parent
            .map_or(rule_fit[i].map_or(DQuat::IDENTITY, |f| f.rotation), |p| {
                delta[p]
            });
        let j = match (joint[i], seg.parent) {
            (Some(j), _) => j,
            (None, Some(p)) => {
                frames[p].transform_point3(scales[p] * seg.parent_from_segment.translation)
            }
            (None, None) => rest.translation * overall,
        };
        // What the segment points at: its child's joint, or the marker at its tip.
        let aim = primary[i]
            .and_then(|c| joint[c].map(|jc| (joint_c[c], jc)))
            .or_else(|| tips[i].map(|k| (canonical[k], target[k])));
        // The turn aiming starts from. A chain link: its interpolated turn. A midline
        // segment with markers of its own (the skull): their turn, which carries the roll
        // about its long axis that aiming alone cannot see. Anything else, limb segments
        // included (their few lateral markers give a noisy roll, and they flex in the
        // plane that aiming sees): the parent's.
        let base = match (rule_fit[i], link_turn[i]) {
            (_, Some(t)) => t,
            (Some(f), None)
                if aim.is_some() && seg.parent.is_some() && seg.side == Side::Midline =>
            {
                f.rotation
            }
            _ => parent_delta,
        };
        let (d, stretch) = match aim {
            Some((cc, jc)) => {
                let dc = cc - joint_c[i];
                let dt = jc - j;
                let turn = DQuat::from_rotation_arc(
                    (base * dc).normalize_or(DVec3::Z),
                    dt.normalize_or(DVec3::Z),
                );
                let stretch =
                    (dt.length() / dc.length().max(1e-9)).clamp(0.3 * overall, 3.0 * overall);
                (turn * base, stretch)
            }
            None => match rule_fit[i] {
                // Nothing to aim at: the rule's markers give the turn, and their affine fit
                // the stretch along the segment (a pelvis grows in length less than in
                // width on a broad, short animal).
                Some(f) => (
                    f.rotation,
                    axis_scale(affine[i].as_ref(), &rest, DVec3::Z, f.scale),
                ),
                None => (parent_delta, overall),
            },
        };
        // Across the segment: the local size of its rule's markers, else the overall scale
        // (conformational scales refine both below).
        let across = rule_fit[i].map_or(overall, |f| f.scale);
        delta[i] = d;
        frames[i] = DAffine3::from_rotation_translation(d * rest_rot, j);
        scales[i] = DMat3::from_diagonal(DVec3::new(across, across, stretch));
    }
    Placement {
        frames,
        scales,
        overall,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::pose::Pose;
    use crate::morph::posture::turn_errors;

    /// The canonical with segment `name` flexed by `rad`, and its markers on its components.
    fn flexed(c: &Canonical, name: &str, rad: f64) -> (Canonical, Vec<DVec3>) {
        let mut pose = Pose::rest(c);
        pose.flex(c, c.segment(name).unwrap(), rad);
        let mut turned = c.clone();
        turned.set_frames(&pose.world(c));
        let target = turned.markers.iter().map(|m| m.position).collect();
        (turned, target)
    }

    #[test]
    fn a_croup_turned_at_the_lumbosacral_joint_bends_the_sacrum_not_the_tail_root() {
        let c = crate::glb::test_canonical();
        let (truth, target) = flexed(c, "s1", 0.2);
        let canon: Vec<DVec3> = c.markers.iter().map(|m| m.position).collect();
        let model = super::super::components::morphed_model(c, &place(c, &canon, &target), &[]);
        let err = turn_errors(&model, &truth, c);
        let cd1 = c.segment("cd1").unwrap();
        assert!(
            err[cd1] < 3.0,
            "the tail root's turn is {:.1}° off",
            err[cd1]
        );
    }
}
