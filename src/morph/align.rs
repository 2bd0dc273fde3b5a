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

/// Fills the missing markers: from a similarity fitted to the nearest measured markers
/// when four are within [`LOCAL_REACH`], else from the mirror image of the twin (across the
/// median plane of the canonical, carried by the global similarity), else from the
/// nearest measured markers however far. Returns the full set and the ids estimated.
pub fn estimate(canonical: &[DVec3], target: &Markers) -> Option<(Vec<DVec3>, Vec<String>)> {
    let ids = crate::protocol::markers();
    let taken: Vec<usize> = (0..ids.len()).filter(|&i| target[i].is_some()).collect();
    let src: Vec<DVec3> = taken.iter().map(|&i| canonical[i]).collect();
    let dst: Vec<DVec3> = taken.iter().filter_map(|&i| target[i]).collect();
    let global = fit(&src, &dst, true)?;
    let mut out = Vec::with_capacity(ids.len());
    let mut estimated = Vec::new();
    for (i, info) in ids.iter().enumerate() {
        if let Some(p) = target[i] {
            out.push(p);
            continue;
        }
        estimated.push(info.id.clone());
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
            .map(|p| {
                let inv =
                    |q: DVec3| global.rotation.inverse() * (q - global.translation) / global.scale;
                let c = inv(p);
                global.apply(DVec3::new(-c.x, c.y, c.z))
            });
        let p = from_twin.unwrap_or_else(|| local.unwrap_or(global).apply(canonical[i]));
        out.push(p);
    }
    Some((out, estimated))
}

/// The rigid motion from the digitizer frame to the world frame, given a complete marker
/// set and the canonical's markers.
pub fn world_frame(canonical: &[DVec3], target: &[DVec3]) -> Option<Similarity> {
    // A first orientation from all markers.
    let rough = fit(target, canonical, false)?;
    let t: Vec<DVec3> = target.iter().map(|p| rough.apply(*p)).collect();
    let get = |id: &str| index(id).map(|i| t[i]);
    // Ground normal: the cross product of the hoof quadrilateral's diagonals.
    let (lf, rf, lh, rh) = (
        get(HOOVES[0])?,
        get(HOOVES[1])?,
        get(HOOVES[2])?,
        get(HOOVES[3])?,
    );
    let mut up = (lf - rh).cross(rf - lh).normalize_or(DVec3::Y);
    if up.y < 0.0 {
        up = -up;
    }
    let level = DQuat::from_rotation_arc(up, DVec3::Y);
    let fore = level * ((lf + rf) * 0.5);
    let hind = level * ((lh + rh) * 0.5);
    let mut ahead = fore - hind;
    ahead.y = 0.0;
    let heading = DQuat::from_rotation_arc(ahead.normalize_or(DVec3::Z), DVec3::Z);
    let rot = heading * level * rough.rotation;
    let aligned: Vec<DVec3> = target.iter().map(|p| rot * *p).collect();
    // Ground at the hooves' height above the canonical's ground (scaled), midline at x = 0,
    // and the body's centroid where the canonical's is (scaled).
    let scale = fit(canonical, &aligned, true).map_or(1.0, |s| s.scale);
    let mean = |v: &[DVec3], idx: &[usize]| {
        idx.iter().map(|&i| v[i]).sum::<DVec3>() / idx.len().max(1) as f64
    };
    let hoof_idx: Vec<usize> = HOOVES[..4].iter().filter_map(|h| index(h)).collect();
    let all: Vec<usize> = (0..target.len()).collect();
    let ground_t = mean(&aligned, &hoof_idx).y;
    let ground_c = mean(canonical, &hoof_idx).y * scale;
    let pairs: Vec<(usize, usize)> = crate::protocol::markers()
        .iter()
        .enumerate()
        .filter_map(|(i, m)| {
            m.id.strip_prefix("l_")
                .and_then(|r| index(&format!("r_{r}")))
                .map(|j| (i, j))
        })
        .collect();
    let mid_x = pairs
        .iter()
        .map(|&(i, j)| (aligned[i].x + aligned[j].x) * 0.5)
        .sum::<f64>()
        / pairs.len().max(1) as f64;
    let cz = mean(&aligned, &all).z - mean(canonical, &all).z * scale;
    Some(Similarity {
        rotation: rot,
        scale: 1.0,
        translation: DVec3::new(-mid_x, ground_c - ground_t, -cz),
    })
}
