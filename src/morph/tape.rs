//! The paper's first method of §3.2: from tape and stick measurements of a live animal.
//! The measurements move the canonical's markers (heights to the ground set the limbs'
//! vertical profile, lengths and widths stretch the parts between their landmarks), and the
//! markers so estimated go through the same hierarchy transform as digitized ones.

use crate::model::Canonical;
use crate::protocol;
use glam::DVec3;

/// Measurements by protocol id (metres); `None` where not taken.
pub type Tape = [Option<f64>];

fn value(tape: &Tape, id: &str) -> Option<f64> {
    protocol::tape()
        .iter()
        .position(|t| t.id == id)
        .and_then(|i| tape.get(i).copied().flatten())
}

/// Piecewise-linear monotone map through `(from, to)` knots, slope 1 beyond the last.
fn profile(knots: &mut Vec<(f64, f64)>) -> impl Fn(f64) -> f64 + '_ {
    knots.sort_by(|a, b| a.0.total_cmp(&b.0));
    knots.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-6);
    move |y: f64| {
        let mut prev = (0.0, 0.0);
        for &(a, b) in knots.iter() {
            if y <= a {
                let f = if a > prev.0 {
                    (y - prev.0) / (a - prev.0)
                } else {
                    0.0
                };
                return prev.1 + (b - prev.1) * f;
            }
            prev = (a, b);
        }
        prev.1 + (y - prev.0)
    }
}

/// The markers a target with these measurements would have (world frame), and how the
/// overall scale was set. `None` when no size measurement (withers height, croup height or
/// body length) is given.
pub fn estimate_markers(canonical: &Canonical, tape: &Tape) -> Option<Vec<DVec3>> {
    // Only the heart girth of the canonical is used among the girths.
    let canon = crate::measure::linear(canonical);
    let c = |id: &str| value(&canon, id);
    let t = |id: &str| value(tape, id);
    let ratio = |id: &str| Some(t(id)? / c(id)?);
    let scale = ratio("withers_height")
        .or_else(|| ratio("croup_height"))
        .or_else(|| ratio("body_length"))?;
    let ids = protocol::markers();
    let idx = |id: &str| ids.iter().position(|m| m.id == id);
    let mut m: Vec<DVec3> = canonical
        .markers
        .iter()
        .map(|k| k.position * scale)
        .collect();
    let get = |m: &[DVec3], id: &str| idx(id).map(|i| m[i]);

    // 1. Vertical profile of the fore and hind halves from heights to the ground.
    let fore = [
        "knee_height",
        "elbow_height",
        "shoulder_point_height",
        "withers_height",
    ];
    let hind = ["hock_height", "stifle_height", "hip_height", "croup_height"];
    let knots = |names: &[&str]| -> Vec<(f64, f64)> {
        names
            .iter()
            .filter_map(|n| Some((c(n)? * scale, t(n)?)))
            .collect()
    };
    let (mut kf, mut kh) = (knots(&fore), knots(&hind));
    let (zf, zh) = (get(&m, "l_fore_toe")?.z, get(&m, "l_hind_toe")?.z);
    {
        let (gf, gh) = (profile(&mut kf), profile(&mut kh));
        for p in &mut m {
            let w = ((p.z - zh) / (zf - zh)).clamp(0.0, 1.0);
            p.y = gh(p.y) * (1.0 - w) + gf(p.y) * w;
        }
    }
    // 2. Chest depth: the sternum hangs that far below the withers.
    if let (Some(d), Some(w), Some(xi)) = (t("chest_depth"), get(&m, "withers"), idx("xiphoid")) {
        let old = m[xi].y;
        m[xi].y = w.y - d;
        for id in ["l_barrel_widest", "r_barrel_widest", "manubrium"] {
            if let Some(i) = idx(id) {
                let f = (w.y - m[i].y) / (w.y - old).max(1e-6);
                m[i].y = w.y - f * d;
            }
        }
    }
    // 3. Body length: stretch along the body about the middle of its landmarks.
    if let (Some(bl), Some(a), Some(b)) = (
        t("body_length"),
        get(&m, "l_point_of_shoulder"),
        get(&m, "l_tuber_ischii"),
    ) {
        let k = bl / a.distance(b).max(1e-6);
        let mid = (a.z + b.z) * 0.5;
        for p in &mut m {
            p.z = mid + (p.z - mid) * k;
        }
    }
    // 3b. Lengths between landmarks no height or width places along the body: each moves
    // one landmark forward or back, its height and width kept. The croup length moves each
    // tuber coxae (the point of buttock stays, body length holds it), the shoulder length
    // the withers from the point of shoulder, the back length the tuber sacrale from the
    // withers, in that order.
    let along = |m: &mut [DVec3], id: &str, moving: &str, fixed: &str| {
        let (Some(len), Some(a), Some(b)) = (t(id), idx(moving), idx(fixed)) else {
            return;
        };
        let d = m[a] - m[b];
        let across = len * len - d.x * d.x - d.y * d.y;
        if across > 0.0 {
            m[a].z = m[b].z + across.sqrt() * d.z.signum();
        }
    };
    for side in ["l_", "r_"] {
        along(
            &mut m,
            "croup_length",
            &format!("{side}tuber_coxae"),
            &format!("{side}tuber_ischii"),
        );
    }
    along(&mut m, "shoulder_length", "withers", "l_point_of_shoulder");
    along(&mut m, "back_length", "tuber_sacrale", "withers");
    // 4. Head and neck.
    if let (Some(hl), Some(poll)) = (t("head_length"), get(&m, "poll")) {
        let k = hl / poll.distance(get(&m, "muzzle")?).max(1e-6);
        for (i, p) in m.iter_mut().enumerate() {
            if crate::protocol::on_head(&ids[i].id) {
                *p = poll + (*p - poll) * k;
            }
        }
    }
    if let (Some(nl), Some(poll), Some(w)) = (t("neck_length"), get(&m, "poll"), get(&m, "withers"))
    {
        let d = poll - w;
        let shift = d.normalize_or_zero() * (nl - d.length());
        for (i, p) in m.iter_mut().enumerate() {
            let id = ids[i].id.as_str();
            if crate::protocol::on_head(id) || id == "poll" {
                *p += shift;
            } else if ["atlas_wing", "c3", "c6"].iter().any(|n| id.ends_with(n)) {
                // The neck between lengthens with it, each vertebra's markers by their
                // share of the way from the withers, so the neck does not bend.
                let t = ((*p - w).dot(d) / d.length_squared().max(1e-12)).clamp(0.0, 1.0);
                *p += shift * t;
            }
        }
    }
    // 5. Limb segments, proximal to distal, both sides alike.
    let chains: [&[(&str, &str, &str)]; 2] = [
        &[
            ("arm_length", "point_of_shoulder", "olecranon"),
            ("forearm_length", "elbow", "accessory_carpal"),
            ("fore_cannon_length", "accessory_carpal", "fore_fetlock"),
            ("fore_pastern_length", "fore_fetlock", "fore_coronet"),
        ],
        &[
            ("thigh_length", "greater_trochanter", "stifle"),
            ("gaskin_length", "stifle", "point_of_hock"),
            ("hind_cannon_length", "point_of_hock", "hind_fetlock"),
        ],
    ];
    for chain in chains {
        let limb: Vec<&str> = if chain[0].1 == "point_of_shoulder" {
            FORE.to_vec()
        } else {
            HIND.to_vec()
        };
        for &(id, a, b) in chain {
            let Some(len) = t(id) else { continue };
            for side in ["l_", "r_"] {
                let (Some(ia), Some(ib)) = (idx(&format!("{side}{a}")), idx(&format!("{side}{b}")))
                else {
                    continue;
                };
                let d = m[ib] - m[ia];
                let delta = d.normalize_or_zero() * (len - d.length());
                // Everything at or below b on this limb moves with it.
                let below = limb.iter().position(|x| *x == b).unwrap_or(limb.len());
                for x in &limb[below..] {
                    if let Some(k) = idx(&format!("{side}{x}")) {
                        m[k] += delta;
                    }
                }
            }
        }
    }
    // 7. Widths, last: the steps above move markers sideways (the head grows about the
    // poll), these set the measured widths: front (chest width) and back (hip and croup width), blended along the body.
    let width_factor = |m: &[DVec3], id: &str, l: &str, r: &str| -> Option<f64> {
        Some(t(id)? / get(m, l)?.distance(get(m, r)?).max(1e-6))
    };
    let front = width_factor(
        &m,
        "chest_width",
        "l_point_of_shoulder",
        "r_point_of_shoulder",
    );
    let back = width_factor(&m, "hip_width", "l_tuber_coxae", "r_tuber_coxae").or_else(|| {
        width_factor(
            &m,
            "croup_width",
            "l_greater_trochanter",
            "r_greater_trochanter",
        )
    });
    let girth = t("heart_girth")
        .zip(crate::measure::girth(canonical, "heart_girth"))
        .map(|(a, b)| a / (b * scale));
    let (zs, zc) = (
        get(&m, "l_point_of_shoulder")?.z,
        get(&m, "l_tuber_coxae")?.z,
    );
    let head_z = get(&m, "poll")?.z;
    let hw = width_factor(&m, "head_width", "l_supraorbital", "r_supraorbital");
    let default_w = girth.or(front).or(back).unwrap_or(1.0);
    let (fw, bw) = (front.unwrap_or(default_w), back.unwrap_or(default_w));
    for (i, p) in m.iter_mut().enumerate() {
        let id = ids[i].id.as_str();
        let f = if p.z > head_z - 0.05 * scale {
            hw.unwrap_or(1.0)
        } else {
            let w = ((p.z - zc) / (zs - zc)).clamp(0.0, 1.0);
            let mut f = bw * (1.0 - w) + fw * w;
            if id.contains("barrel") || id.contains("last_rib") {
                f = girth.unwrap_or(f);
            }
            f
        };
        p.x *= f;
    }
    Some(m)
}

/// The forelimb's markers from the shoulder down (without side prefix).
const FORE: [&str; 11] = [
    "point_of_shoulder",
    "deltoid_tuberosity",
    "elbow",
    "olecranon",
    "distal_radius",
    "accessory_carpal",
    "fore_splint_head",
    "fore_fetlock",
    "fore_pastern",
    "fore_coronet",
    "fore_toe",
];

/// The hindlimb's markers from the hip down.
const HIND: [&str; 12] = [
    "greater_trochanter",
    "third_trochanter",
    "patella",
    "stifle",
    "lateral_tibial_condyle",
    "lateral_malleolus",
    "point_of_hock",
    "hind_splint_head",
    "hind_fetlock",
    "hind_pastern",
    "hind_coronet",
    "hind_toe",
];
