//! From a digitizer's arbitrary frame to the world frame (§3.2): missing markers are
//! estimated (from the other side where the pair exists, else from the canonical
//! proportions around them), then the ground plane comes from the hooves and +Z points from
//! the hind feet to the fore feet.

use super::fit::{Similarity, fit};
use glam::{DQuat, DVec3};

/// Marker positions in protocol order; `None` where not taken.
pub type Markers = [Option<DVec3>];

/// The four hoof markers that define the ground, and the toes that define "forward".
const HOOVES: [&str; 8] = [
    "l_fore_toe",
    "r_fore_toe",
    "l_hind_toe",
    "r_hind_toe",
    "l_fore_coronet",
    "r_fore_coronet",
    "l_hind_coronet",
    "r_hind_coronet",
];

/// Index of a marker id in the protocol.
pub fn index(id: &str) -> Option<usize> {
    crate::protocol::markers().iter().position(|m| m.id == id)
}

/// The id of the other side's twin (`l_x` ↔ `r_x`), if it has one.
pub fn twin(id: &str) -> Option<String> {
    id.strip_prefix("l_")
        .map(|r| format!("r_{r}"))
        .or_else(|| id.strip_prefix("r_").map(|l| format!("l_{l}")))
}

/// How near (canonical metres) four measured markers must be for a missing marker to be
/// estimated from them rather than from its twin.
const LOCAL_REACH: f64 = 0.3;

/// A marker set with its missing markers filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimation {
    /// Every marker, protocol order: measured ones as they were, missing ones estimated.
    pub markers: Vec<DVec3>,
    /// Ids of the estimated markers.
    pub estimated: Vec<String>,
    /// Protocol indices of the estimates taken from the twin mirrored whole (too few
    /// measured neighbours nearby) while a measured marker of their own side is near:
    /// they know nothing of how this side is held, so the component morph places them
    /// again from its own posed components. With nothing of its side measured nearby (one
    /// side digitized), the mirrored twin stands.
    pub rough: Vec<usize>,
}

/// Fills the missing markers: from the measured twin carried onto the marker's own side's
/// neighbours ([`from_twin_among_neighbours`]: the twin's conformation, this side's
/// posture), else from a similarity fitted to the nearest measured markers
/// when four are within [`LOCAL_REACH`], else, roughly, from the mirror image of the twin
/// (across the median plane of the canonical, carried by the global similarity), else from
/// the nearest measured markers however far.
pub fn estimate(canonical: &[DVec3], target: &Markers) -> Option<Estimation> {
    let ids = crate::protocol::markers();
    let taken: Vec<usize> = (0..ids.len()).filter(|&i| target[i].is_some()).collect();
    let src: Vec<DVec3> = taken.iter().map(|&i| canonical[i]).collect();
    let dst: Vec<DVec3> = taken.iter().filter_map(|&i| target[i]).collect();
    let global = fit(&src, &dst, true)?;
    // The median plane from the trunk alone: a swung leg does not tilt it.
    let on_trunk: Vec<usize> = trunk_indices()
        .into_iter()
        .filter(|&k| target[k].is_some())
        .collect();
    let trunk = (on_trunk.len() >= 4)
        .then(|| {
            let s: Vec<DVec3> = on_trunk.iter().map(|&k| canonical[k]).collect();
            let d: Vec<DVec3> = on_trunk.iter().filter_map(|&k| target[k]).collect();
            fit(&s, &d, true)
        })
        .flatten()
        .unwrap_or(global);
    let mut out = Vec::with_capacity(ids.len());
    let mut estimated = Vec::new();
    let mut rough = Vec::new();
    for (i, info) in ids.iter().enumerate() {
        if let Some(p) = target[i] {
            out.push(p);
            continue;
        }
        estimated.push(info.id.clone());
        // The twin's place among its own neighbours (conformation, mirrored) carried onto
        // this side's neighbours (posture): a leg that stands otherwise than its pair.
        if let Some(p) = from_twin_among_neighbours(canonical, target, ids, i, &trunk) {
            out.push(p);
            continue;
        }
        // The six nearest measured markers, and their similarity fit.
        let mut near: Vec<usize> = taken.clone();
        near.sort_by(|&a, &b| {
            canonical[a]
                .distance(canonical[i])
                .total_cmp(&canonical[b].distance(canonical[i]))
        });
        near.truncate(6);
        let s: Vec<DVec3> = near.iter().map(|&k| canonical[k]).collect();
        let d: Vec<DVec3> = near.iter().filter_map(|&k| target[k]).collect();
        let local = fit(&s, &d, true);
        // Nearby markers first: the local fit carries the limb's own posture and size (the
        // twin, mirrored, would not: a leg can stand ahead of its pair).
        let close = near.len() >= 4 && canonical[near[3]].distance(canonical[i]) < LOCAL_REACH;
        if close && let Some(f) = local {
            out.push(f.apply(canonical[i]));
            continue;
        }
        // The twin's position, mirrored in the canonical frame.
        let from_twin = twin(&info.id)
            .and_then(|t| index(&t))
            .and_then(|j| target[j])
            .map(|p| mirror(&global, p));
        // Rough only where this side holds itself otherwise: a measured marker of its own
        // side nearby. With none (one side digitized), the twin mirrored is the best there is.
        let own_side_near = taken.iter().any(|&k| {
            ids[k].id.get(..2) == info.id.get(..2)
                && canonical[k].distance(canonical[i]) < OWN_SIDE_REACH
        });
        if from_twin.is_some() && own_side_near {
            rough.push(i);
        }
        let p = from_twin.unwrap_or_else(|| local.unwrap_or(global).apply(canonical[i]));
        out.push(p);
    }
    Some(Estimation {
        markers: out,
        estimated,
        rough,
    })
}

/// The mirror image of `q` across the canonical's median plane as `frame` (canonical to
/// target) carries it.
fn mirror(frame: &Similarity, q: DVec3) -> DVec3 {
    let c = frame.rotation.inverse() * (q - frame.translation) / frame.scale;
    frame.apply(DVec3::new(-c.x, c.y, c.z))
}

/// How near (canonical metres) a measured marker of its own side makes a mirrored twin
/// rough ([`Estimation::rough`]): its side's posture is measured somewhere close by.
const OWN_SIDE_REACH: f64 = 0.6;

/// Neighbours whose mirror images carry a missing marker's twin onto its side.
const TWIN_NEIGHBOURS: usize = 5;

/// Missing marker `i` from its measured twin: the similarity that takes the mirror images
/// (across the median plane as `frame` carries it) of the twins of `i`'s nearest measured
/// neighbours (on its own side, and midline ones) onto those neighbours, applied to the
/// twin's mirror image. The twin gives the conformation, the neighbours the posture.
/// `None` for a midline marker, a missing twin, or fewer than three such neighbours within
/// [`LOCAL_REACH`].
fn from_twin_among_neighbours(
    canonical: &[DVec3],
    target: &Markers,
    ids: &[crate::protocol::MarkerInfo],
    i: usize,
    frame: &Similarity,
) -> Option<DVec3> {
    let mirrored = |q: DVec3| mirror(frame, q);
    let other_side = |k: usize| index(&twin(&ids[k].id)?);
    let j = other_side(i)?;
    let twin_at = target[j]?;
    // Own-side or midline neighbours, measured, whose mirror partner is measured too.
    let mut near: Vec<(usize, usize)> = (0..ids.len())
        .filter(|&k| k != i && k != j && target[k].is_some())
        .filter_map(|k| match other_side(k) {
            Some(t) if ids[k].id.get(..2) == ids[i].id.get(..2) => Some((k, t)),
            None => Some((k, k)),
            Some(_) => None,
        })
        .filter(|&(_, t)| target[t].is_some())
        .filter(|&(k, _)| canonical[k].distance(canonical[i]) < LOCAL_REACH)
        .collect();
    near.sort_by(|a, b| {
        canonical[a.0]
            .distance(canonical[i])
            .total_cmp(&canonical[b.0].distance(canonical[i]))
    });
    near.truncate(TWIN_NEIGHBOURS);
    if near.len() < 3 {
        return None;
    }
    let src: Vec<DVec3> = near
        .iter()
        .filter_map(|&(_, t)| target[t])
        .map(mirrored)
        .collect();
    let dst: Vec<DVec3> = near.iter().filter_map(|&(k, _)| target[k]).collect();
    let twin_here = mirrored(twin_at);
    match line_of(&src).zip(line_of(&dst)) {
        // Neighbours along a line (down a leg) say how the line turned, not how it spun
        // about itself: turn by the shortest arc, the spin kept from the trunk's frame.
        Some(((c0, a0, r0), (c1, a1, r1))) => {
            // Each axis points from the nearest neighbour to the farthest, so a turn of
            // more than a right angle (a flexed knee) keeps its sense.
            let along = |a: DVec3, p: &[DVec3]| match (p.first(), p.last()) {
                (Some(n), Some(f)) if a.dot(*f - *n) < 0.0 => -a,
                _ => a,
            };
            let (a0, a1) = (along(a0, &src), along(a1, &dst));
            let turn = DQuat::from_rotation_arc(a0, a1);
            Some(c1 + turn * (twin_here - c0) * (r1 / r0.max(1e-9)))
        }
        None => Some(fit(&src, &dst, true)?.apply(twin_here)),
    }
}

/// Neighbours thinner than this across (second spread over the first) lie along a line.
const THIN: f64 = 0.5;

/// The centroid, principal direction and r.m.s. spread of `p` when they lie along a line
/// ([`THIN`]), else `None`.
fn line_of(p: &[DVec3]) -> Option<(DVec3, DVec3, f64)> {
    let n = p.len().max(1) as f64;
    let c = p.iter().sum::<DVec3>() / n;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for q in p {
        let d = *q - c;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        m += v * v.transpose();
    }
    let e = nalgebra::SymmetricEigen::new(m / n);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let (l0, l1) = (e.eigenvalues[order[0]], e.eigenvalues[order[1]]);
    if l0.is_nan() || l0 <= 0.0 || l1.max(0.0).sqrt() > THIN * l0.sqrt() {
        return None;
    }
    let a = e.eigenvectors.column(order[0]);
    Some((c, DVec3::new(a[0], a[1], a[2]).normalize(), l0.sqrt()))
}

/// Markers on the trunk (spine, ribs, sternum, pelvis): they keep their places however
/// the horse holds its head, neck, tail and legs, so the digitizer frame is found from
/// them, never from a turned head or a stepped leg.
pub const TRUNK: [&str; 15] = [
    "withers",
    "t13",
    "t18",
    "l3",
    "tuber_sacrale",
    "manubrium",
    "xiphoid",
    "l_barrel_widest",
    "r_barrel_widest",
    "l_last_rib",
    "r_last_rib",
    "l_tuber_coxae",
    "r_tuber_coxae",
    "l_tuber_ischii",
    "r_tuber_ischii",
];

/// Protocol indices of the [`TRUNK`] markers.
pub fn trunk_indices() -> Vec<usize> {
    TRUNK.iter().filter_map(|id| index(id)).collect()
}

/// A hoof counts as planted when its toe is at most this fraction of the body's size
/// (the canonical markers' spread) above the lowest toe.
const PLANTED: f64 = 0.04;

/// The ground's normal in `t` (a marker set roughly aligned to the canonical `c`): the
/// plane of the planted toes (three or four of them), else `None` (two or more hooves
/// off the ground: the trunk's own up is kept).
fn ground_normal(c: &[DVec3], t: &[DVec3], size: f64) -> Option<(DVec3, Vec<usize>)> {
    let toes: Vec<usize> = HOOVES[..4].iter().filter_map(|h| index(h)).collect();
    // Height above the canonical's toe height (a toe tipped on the ground is still down).
    let rise: Vec<f64> = toes.iter().map(|&i| t[i].y - c[i].y).collect();
    let low = rise.iter().copied().fold(f64::INFINITY, f64::min);
    let planted: Vec<usize> = toes
        .iter()
        .zip(&rise)
        .filter(|(_, r)| **r - low <= PLANTED * size)
        .map(|(i, _)| *i)
        .collect();
    let up = match planted[..] {
        [a, b, d, e] => (t[a] - t[e]).cross(t[b] - t[d]),
        [a, b, d] => (t[b] - t[a]).cross(t[d] - t[a]),
        _ => return None,
    };
    let up = up.normalize_or_zero();
    if up == DVec3::ZERO {
        return None;
    }
    Some((if up.y < 0.0 { -up } else { up }, planted))
}

/// The rigid motion from the digitizer frame to the world frame, given a complete marker
/// set and the canonical's markers: oriented on the trunk, levelled on the planted hooves,
/// the midline at x = 0 and the trunk's centre where the canonical's is.
pub fn world_frame(canonical: &[DVec3], target: &[DVec3]) -> Option<Similarity> {
    let trunk = trunk_indices();
    let pick = |v: &[DVec3], idx: &[usize]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
    // The trunk's orientation; all markers only if the trunk's are degenerate.
    let rough = fit(&pick(target, &trunk), &pick(canonical, &trunk), false)
        .or_else(|| fit(target, canonical, false))?;
    let t: Vec<DVec3> = target.iter().map(|p| rough.apply(*p)).collect();
    let scale = fit(&pick(canonical, &trunk), &pick(&t, &trunk), true)
        .or_else(|| fit(canonical, &t, true))
        .map_or(1.0, |s| s.scale);
    let spread = {
        let c = canonical.iter().sum::<DVec3>() / canonical.len().max(1) as f64;
        (canonical.iter().map(|p| p.distance_squared(c)).sum::<f64>()
            / canonical.len().max(1) as f64)
            .sqrt()
    };
    let scaled: Vec<DVec3> = canonical.iter().map(|p| *p * scale).collect();
    let (level, planted) = match ground_normal(&scaled, &t, spread * scale) {
        Some((up, planted)) => (DQuat::from_rotation_arc(up, DVec3::Y), planted),
        None => (DQuat::IDENTITY, Vec::new()),
    };
    let rot = level * rough.rotation;
    let aligned: Vec<DVec3> = target.iter().map(|p| rot * *p).collect();
    // Ground at the planted hooves' height above the canonical's ground (scaled; without
    // planted hooves, at the trunk's height), midline at x = 0, and the trunk's centroid
    // where the canonical's is (scaled).
    let mean = |v: &[DVec3], idx: &[usize]| {
        idx.iter().map(|&i| v[i]).sum::<DVec3>() / idx.len().max(1) as f64
    };
    let ground = if planted.is_empty() { &trunk } else { &planted };
    let ground_t = mean(&aligned, ground).y;
    let ground_c = mean(canonical, ground).y * scale;
    let pairs: Vec<(usize, usize)> = TRUNK
        .iter()
        .filter_map(|id| {
            let r = id.strip_prefix("l_")?;
            Some((index(id)?, index(&format!("r_{r}"))?))
        })
        .collect();
    let mid_x = pairs
        .iter()
        .map(|&(i, j)| (aligned[i].x + aligned[j].x) * 0.5)
        .sum::<f64>()
        / pairs.len().max(1) as f64;
    let cz = mean(&aligned, &trunk).z - mean(canonical, &trunk).z * scale;
    Some(Similarity {
        rotation: rot,
        scale: 1.0,
        translation: DVec3::new(-mid_x, ground_c - ground_t, -cz),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The canonical's markers, and the same with the markers `below` turned by `degrees`
    /// about the left-right axis through marker `pivot`, then put in the digitizer frame
    /// `frame`.
    fn turned_about(
        pivot: &str,
        below: &[&str],
        degrees: f64,
        frame: impl Fn(DVec3) -> DVec3,
    ) -> (Vec<DVec3>, Vec<DVec3>) {
        let c = crate::glb::test_canonical();
        let canon: Vec<DVec3> = c.markers.iter().map(|m| m.position).collect();
        let at = canon[index(pivot).unwrap()];
        let turn = DQuat::from_axis_angle(DVec3::X, degrees.to_radians());
        let posed = canon
            .iter()
            .zip(crate::protocol::markers())
            .map(|(p, m)| {
                frame(if below.contains(&m.id.as_str()) {
                    at + turn * (*p - at)
                } else {
                    *p
                })
            })
            .collect();
        (canon, posed)
    }

    /// The canonical's markers with the left fore swung 25° forward about the elbow, in a
    /// digitizer frame (turned and moved).
    fn swung_left_fore() -> (Vec<DVec3>, Vec<DVec3>) {
        let below = [
            "l_olecranon",
            "l_distal_radius",
            "l_accessory_carpal",
            "l_fore_splint_head",
            "l_fore_fetlock",
            "l_fore_pastern",
            "l_fore_coronet",
            "l_fore_toe",
        ];
        turned_about("l_elbow", &below, -25.0, |p| {
            DQuat::from_rotation_y(0.7) * p + DVec3::new(2.0, 0.1, -1.0)
        })
    }

    #[test]
    fn a_missing_toe_of_a_knee_flexed_past_a_right_angle_follows_its_own_leg() {
        let below = [
            "l_fore_splint_head",
            "l_fore_fetlock",
            "l_fore_pastern",
            "l_fore_coronet",
            "l_fore_toe",
        ];
        let (canon, posed) = turned_about("l_distal_radius", &below, 100.0, |p| p);
        let i = index("l_fore_toe").unwrap();
        let mut target: Vec<Option<DVec3>> = posed.iter().map(|p| Some(*p)).collect();
        target[i] = None;
        let e = estimate(&canon, &target).unwrap();
        let off = e.markers[i].distance(posed[i]);
        // The line down the cannon turned by more than a right angle: taken the other way
        // round, it put the toe 30 cm off, above the fetlock.
        assert!(off < 0.02, "toe estimated {:.1} cm off", off * 100.0);
        assert!(e.rough.is_empty());
    }

    #[test]
    fn a_missing_marker_of_a_swung_leg_follows_its_own_leg_not_its_twin() {
        let (canon, posed) = swung_left_fore();
        for id in ["l_fore_splint_head", "l_fore_toe", "l_accessory_carpal"] {
            let i = index(id).unwrap();
            let mut target: Vec<Option<DVec3>> = posed.iter().map(|p| Some(*p)).collect();
            target[i] = None;
            let e = estimate(&canon, &target).unwrap();
            assert_eq!(e.estimated, [id]);
            let off = e.markers[i].distance(posed[i]);
            // The twin mirrored, as before, stands where the unswung leg would (19.5 cm
            // off for the splint head); the toe keeps the canonical's own asymmetry.
            assert!(off < 0.02, "{id} estimated {:.1} cm off", off * 100.0);
        }
    }
}
