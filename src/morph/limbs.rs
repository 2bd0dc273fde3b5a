//! The limbs' and the neck's posture from their markers (§3.2, §7): after the hierarchy is
//! placed, each limb (scapula or femur down to the hoof) and the neck (C7 to the head) is
//! turned joint by joint, its conformation kept, until its measured markers fit. A limb
//! joint's rule mixes markers of the segments on both sides of it (the fetlock's uses the
//! splint head and the toe), so on a leg swung forward or a hock flexed its similarity fit
//! averages two turns; a least-squares fit of every joint's turn to every marker of the
//! limb does not.
//!
//! Damped Gauss-Newton (Levenberg-Marquardt) on a rotation vector per segment relative to
//! the canonical's joint angle. The shoulder, the hip and the scapula on the thorax turn
//! freely; the joints below are hinges (elbow, carpus, fetlock, pastern, coffin; stifle,
//! hock): they flex freely about their axis, while a turn off it is held near the
//! canonical's, so the few markers of a short segment cannot twist it. The pastern joint,
//! whose range is the least, holds its flexion near the canonical's ([`PASTERN`]), so its
//! two markers do not fold it against the coffin joint. The neck's links
//! keep the bend the hierarchy placed (from its end joints' markers) as their prior.

use crate::model::{Anchor, Canonical};
use glam::{DAffine3, DQuat, DVec3};

/// The roots of the fit problems: the fore pair, the hind pair, and the neck (C7 down to
/// the skull); each problem is its roots and everything below them. A pair is fitted as
/// one, so that its two sides can share their conformation ([`SYMMETRY`]).
const ROOTS: [&[&str]; 3] = [
    &["l_scapula", "r_scapula"],
    &["l_femur", "r_femur"],
    &["c7"],
];

/// Weight of the prior on a free turn (toward the canonical's angle) and on a hinge's
/// flexion (toward the placed hierarchy's), metres of marker residual per radian.
const PRIOR: f64 = 0.01;

/// Weight of the prior on a hinge's turn off its axis (1° costs as much as 3.5 mm).
const HINGE: f64 = 0.2;

/// Weight of the prior on the pastern joint's flexion (P2 on P1) toward the canonical's
/// angle. It is the hinge of least range, about 11-13° over a stride against 43-76° for
/// the coffin, fetlock and carpus (horse-anatomy §1.4, §5.2), and the two markers of the
/// short pastern cannot tell its flexion from the coffin's.
const PASTERN: f64 = 0.02;

/// Where a marker's residual starts to count linearly (canonical metres, scaled with the
/// animal): beyond 3 cm, more than a clean posed set's worst fit (the elbow's 2 cm), it is
/// more likely misplaced than the limb turned.
const ROBUST: f64 = 0.03;

/// Weight of the prior that ties a distal carpal or tarsal joint's flexion to its share of
/// the proximal one's ([`FOLLOWS`]), metres of marker residual per radian. The carpus
/// carries one marker (the accessory carpal, 3.5 cm behind its axis), so with the weak
/// hinge prior a few millimetres of conformation misfit there zig-zagged it 8° one way
/// and the cannon 11° the other on a horse standing square.
const COUPLED: f64 = 0.05;

/// Weight of the prior that holds each cervical joint's turn near its parent's, metres of
/// marker residual per radian of difference (5° apart cost as much as 9 mm of misfit).
/// The neck's markers are left-right pairs (atlas wings, C3, C6), which cannot see a
/// flexion about the line between them, so without it the links between zig-zagged 4-6°
/// each way on a target whose neck did not move; a neck bends, lowers and turns over
/// several joints in one sense (horse-anatomy §1.4). Every joint from C7 on T1 to C1 on
/// C2 is held to its neighbours'; the skull's turn on the atlas (the poll) is not.
const NECK_SMOOTH: f64 = 0.1;

/// The middle carpal joint's flexion as a share of the antebrachiocarpal's: most of the
/// knee's flexion is in those two, about two thirds in the first (horse-anatomy §1.2).
/// The walk (`anim::gait`) and the knee-flexed target posture split the knee this way.
pub const MIDDLE_CARPAL_SHARE: f64 = 0.5;

/// Segments (either side) whose flexion on their parent follows a share of the parent's
/// flexion on its own parent: the fore cannon on the carpus ([`MIDDLE_CARPAL_SHARE`]),
/// the hind cannon on the tarsus (the intertarsal and tarsometatarsal joints are
/// low-motion; the tarsocrural takes almost all of the hock's flexion, §1.3).
const FOLLOWS: [(&str, f64); 2] = [("fore_cannon", MIDDLE_CARPAL_SHARE), ("hind_cannon", 0.0)];

/// The limb segments whose joint turns freely.
const FREE: [&str; 6] = [
    "l_scapula",
    "r_scapula",
    "l_humerus",
    "r_humerus",
    "l_femur",
    "r_femur",
];

/// Weight of the prior on a limb segment's length (its log-stretch toward the placed
/// hierarchy's), metres of marker residual per unit: a 10 % longer cannon costs as much as
/// 5 mm of misfit. The hierarchy measures a segment's length between joint centres that
/// its rules' similarity fits place; across a flexed joint those average two turns, and
/// on a hind flexed at a walk they put the cannon 9 % and the pastern 14 % long, which
/// the turns alone can only take up by bending the joints wrong.
const LENGTH: f64 = 0.05;

/// Weight of the prior that a segment and its twin on the other side have one length,
/// metres of marker residual per unit of log-length difference (5 % costs as much as
/// 1 cm of misfit): the two sides of a horse share a conformation, never a posture, so a
/// leg that stands square measures the bones of the one that steps.
const SYMMETRY: f64 = 0.2;

/// Gauss-Newton steps; the fit converges in three to six.
const STEPS: usize = 12;

/// How a joint's turn is held when its markers say little.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Joint {
    /// Shoulder, hip, scapula: weakly toward the canonical's angle.
    Free,
    /// Below them: the flexion (about the frame's x, its flexion axis by
    /// `canonical::segment_frame`) weakly toward the placed angle, the rest firmly toward
    /// the canonical's.
    Hinge,
    /// The pastern joint (P2 on P1): a hinge whose flexion is held toward the canonical's
    /// angle ([`PASTERN`]).
    Pastern,
    /// The neck and head: weakly toward the placed bend.
    Neck,
    /// A hinge whose flexion is held toward `share` times its parent's ([`COUPLED`]).
    Follows { share: f64 },
}

impl Joint {
    /// The prior's weights along the segment's frame axes, and where it holds each turn
    /// component given the placed turn `placed`.
    fn prior(self, placed: DVec3) -> (DVec3, DVec3) {
        match self {
            Joint::Free => (DVec3::splat(PRIOR), DVec3::ZERO),
            Joint::Hinge => (
                DVec3::new(PRIOR, HINGE, HINGE),
                DVec3::new(placed.x, 0.0, 0.0),
            ),
            Joint::Pastern => (DVec3::new(PASTERN, HINGE, HINGE), DVec3::ZERO),
            Joint::Neck => (DVec3::splat(PRIOR), placed),
            Joint::Follows { .. } => (DVec3::new(COUPLED, HINGE, HINGE), DVec3::ZERO),
        }
    }
}

/// One limb's fit problem: its segments (parents first), and each measured marker on it
/// as (segment, position in that segment's frame, target).
struct Limb {
    segments: Vec<usize>,
    markers: Vec<(usize, DVec3, DVec3)>,
    /// Per segment: the canonical's rotation relative to the parent.
    rest: Vec<DQuat>,
    /// Per segment: how its joint is held.
    kinds: Vec<Joint>,
    /// Per segment: the prior's weights along the frame axes, and the turn it holds to.
    prior: Vec<(DVec3, DVec3)>,
    /// Per segment: the index (in `segments`) of its parent within the limb.
    parent: Vec<Option<usize>>,
    /// A marker residual beyond this (metres) counts linearly, not squared (Huber), so one
    /// misplaced marker cannot bend the limb to itself.
    robust: f64,
    /// Whether each segment's length is fitted too ([`LENGTH`]): then `theta` holds, after
    /// the turns, one log-stretch per segment along its long axis (its frame's z).
    lengths: bool,
    /// With `lengths`: each segment and its twin (indices in `segments`), and the log of
    /// their placed lengths' ratio, which [`SYMMETRY`] holds toward 0 with the stretches.
    twins: Vec<(usize, usize, f64)>,
    /// Each neck vertebra and its parent vertebra (indices in `segments`), whose turns
    /// [`NECK_SMOOTH`] holds together.
    smooth: Vec<(usize, usize)>,
}

impl Limb {
    /// For segment `k` whose flexion prior holds it toward a share of its parent's: the
    /// parent's index in `segments` and the share.
    fn follows(&self, k: usize) -> Option<(usize, f64)> {
        match self.kinds[k] {
            Joint::Follows { share } => Some((self.parent[k]?, share)),
            _ => None,
        }
    }

    /// The limb's segments (indices in `segments`) that turn marker `m`'s segment: its own
    /// and its ancestors within the limb.
    fn turning(&self, m: usize) -> impl Iterator<Item = usize> + '_ {
        std::iter::successors(self.own(m), |&k| self.parent[k])
    }

    /// The index in `segments` of marker `m`'s segment.
    fn own(&self, m: usize) -> Option<usize> {
        self.markers
            .get(m)
            .and_then(|&(s, ..)| self.segments.iter().position(|&x| x == s))
    }

    /// Segment `k`'s stretch along its long axis under `theta` (1 when lengths are not
    /// fitted).
    fn stretch(&self, theta: &[f64], k: usize) -> f64 {
        if self.lengths {
            theta[3 * self.segments.len() + k].exp()
        } else {
            1.0
        }
    }

    /// The number of parameters: three turn components per segment, and a length each
    /// when lengths are fitted.
    fn parameters(&self) -> usize {
        self.segments.len() * if self.lengths { 4 } else { 3 }
    }
}

/// `v` stretched by `f` along z, a segment frame's long axis.
fn along_z(v: DVec3, f: f64) -> DVec3 {
    DVec3::new(v.x, v.y, v.z * f)
}

/// The segment that carries marker anchor `a` rigidly: its bone's segment, the segment of
/// a muscle's attachment nearest the point `p`, or a tissue's segment.
pub(crate) fn carrier(model: &Canonical, a: &Anchor, p: DVec3) -> Option<usize> {
    match *a {
        Anchor::Bone { segment, .. } => Some(segment),
        Anchor::Tissue { tissue, .. } => model.tissues.get(tissue).map(|t| t.segment),
        Anchor::Muscle { muscle, .. } => model.muscles.get(muscle).and_then(|m| {
            m.attachments
                .iter()
                .map(|at| {
                    let w = model.segments[at.segment].world_from_segment;
                    (at.segment, w.transform_point3(at.local).distance(p))
                })
                .min_by(|x, y| x.1.total_cmp(&y.1))
                .map(|(s, _)| s)
        }),
    }
}

/// World frames of the limb's segments with turns `theta` (a rotation vector per
/// segment, in its own frame, on top of the model's rest frames), each child's joint moved
/// along its parent's long axis by the parent's stretch.
fn frames(model: &Canonical, limb: &Limb, theta: &[f64], out: &mut [DAffine3]) {
    for (k, &s) in limb.segments.iter().enumerate() {
        let seg = &model.segments[s];
        let v = DVec3::new(theta[3 * k], theta[3 * k + 1], theta[3 * k + 2]);
        let relative = limb.rest[k] * DQuat::from_scaled_axis(v);
        let parent = match seg.parent {
            Some(p) => out[p],
            None => DAffine3::IDENTITY,
        };
        let stretch = limb.parent[k].map_or(1.0, |j| limb.stretch(theta, j));
        let joint = along_z(seg.parent_from_segment.translation, stretch);
        out[s] = parent * DAffine3::from_rotation_translation(relative, joint);
    }
}

fn residuals(model: &Canonical, limb: &Limb, theta: &[f64], world: &mut [DAffine3]) -> Vec<f64> {
    frames(model, limb, theta, world);
    let mut r = Vec::with_capacity(limb.markers.len() * 3 + theta.len());
    for (m, &(s, local, target)) in limb.markers.iter().enumerate() {
        let f = limb.own(m).map_or(1.0, |k| limb.stretch(theta, k));
        let d = world[s].transform_point3(along_z(local, f)) - target;
        r.extend([d.x, d.y, d.z]);
    }
    for (k, (w, to)) in limb.prior.iter().enumerate() {
        let mut d = DVec3::new(theta[3 * k], theta[3 * k + 1], theta[3 * k + 2]) - *to;
        if let Some((j, share)) = limb.follows(k) {
            d.x -= share * theta[3 * j];
        }
        let d = d * *w;
        r.extend([d.x, d.y, d.z]);
    }
    if limb.lengths {
        let n = limb.segments.len();
        r.extend(theta[3 * n..].iter().map(|l| l * LENGTH));
        r.extend(
            limb.twins
                .iter()
                .map(|&(a, b, d)| SYMMETRY * (d + theta[3 * n + a] - theta[3 * n + b])),
        );
    }
    for &(k, p) in &limb.smooth {
        r.extend((0..3).map(|c| NECK_SMOOTH * (theta[3 * k + c] - theta[3 * p + c])));
    }
    r
}

/// The right Jacobian of the rotation vector's exponential: exp(v + δ) = exp(v)·exp(J(v)·δ)
/// to first order in δ.
fn right_jacobian(v: DVec3) -> glam::DMat3 {
    let t2 = v.length_squared();
    let (a, b) = if t2 < 1e-8 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let k = glam::DMat3::from_cols(
        DVec3::new(0.0, v.z, -v.y),
        DVec3::new(-v.z, 0.0, v.x),
        DVec3::new(v.y, -v.x, 0.0),
    );
    glam::DMat3::IDENTITY - k * a + k * k * b
}

/// The residuals' derivatives by each turn component (`rows` residuals by one column per
/// parameter), with `world` the frames at `theta`: a turn δ of segment k moves a marker it
/// carries, at y in k's frame, by L_k·((J(v_k)·δ) × y); a log-stretch of k moves it by
/// k's axis times the z, in k's frame, of the marker (on k) or of the joint below k that
/// carries it.
fn jacobian(
    model: &Canonical,
    limb: &Limb,
    theta: &[f64],
    world: &[DAffine3],
    rows: usize,
) -> nalgebra::DMatrix<f64> {
    let n = limb.segments.len();
    let mut jac = nalgebra::DMatrix::<f64>::zeros(rows, limb.parameters());
    let turns: Vec<glam::DMat3> = (0..n)
        .map(|k| right_jacobian(DVec3::new(theta[3 * k], theta[3 * k + 1], theta[3 * k + 2])))
        .collect();
    let inverse: Vec<DAffine3> = limb.segments.iter().map(|&s| world[s].inverse()).collect();
    for (m, &(s, local, _)) in limb.markers.iter().enumerate() {
        let own = limb.own(m).map_or(1.0, |k| limb.stretch(theta, k));
        let p = world[s].transform_point3(along_z(local, own));
        let mut below: Option<usize> = None;
        for k in limb.turning(m) {
            let axes = world[limb.segments[k]].matrix3;
            let y = inverse[k].transform_point3(p);
            for c in 0..3 {
                let d = axes * turns[k].col(c).cross(y);
                for (row, v) in [d.x, d.y, d.z].into_iter().enumerate() {
                    jac[(3 * m + row, 3 * k + c)] = v;
                }
            }
            if limb.lengths {
                let z = match below {
                    None => local.z,
                    Some(b) => {
                        model.segments[limb.segments[b]]
                            .parent_from_segment
                            .translation
                            .z
                    }
                };
                let d = axes.col(2) * (z * limb.stretch(theta, k));
                for (row, v) in [d.x, d.y, d.z].into_iter().enumerate() {
                    jac[(3 * m + row, 3 * n + k)] = v;
                }
            }
            below = Some(k);
        }
    }
    let prior = 3 * limb.markers.len();
    for (k, (w, _)) in limb.prior.iter().enumerate() {
        for c in 0..3 {
            jac[(prior + 3 * k + c, 3 * k + c)] = w[c];
        }
        if let Some((j, share)) = limb.follows(k) {
            jac[(prior + 3 * k, 3 * j)] = -share * w.x;
        }
    }
    if limb.lengths {
        for k in 0..n {
            jac[(prior + 3 * n + k, 3 * n + k)] = LENGTH;
        }
        for (t, &(a, b, _)) in limb.twins.iter().enumerate() {
            jac[(prior + 4 * n + t, 3 * n + a)] = SYMMETRY;
            jac[(prior + 4 * n + t, 3 * n + b)] = -SYMMETRY;
        }
    }
    let smooth = prior
        + 3 * n
        + if limb.lengths {
            n + limb.twins.len()
        } else {
            0
        };
    for (t, &(k, p)) in limb.smooth.iter().enumerate() {
        for c in 0..3 {
            jac[(smooth + 3 * t + c, 3 * k + c)] = NECK_SMOOTH;
            jac[(smooth + 3 * t + c, 3 * p + c)] = -NECK_SMOOTH;
        }
    }
    jac
}

/// The Gauss-Newton normal equations JᵀJ·δ = −Jᵀr, formed once per step and solved for
/// each damping tried.
struct Normal {
    jtj: nalgebra::DMatrix<f64>,
    jtr: nalgebra::DVector<f64>,
}

impl Normal {
    fn of(j: &nalgebra::DMatrix<f64>, r: &[f64]) -> Normal {
        let r = nalgebra::DVector::from_column_slice(r);
        Normal {
            jtj: j.tr_mul(j),
            jtr: -j.tr_mul(&r),
        }
    }

    /// Solves (JᵀJ + μ·diag(JᵀJ)) δ = −Jᵀr.
    fn step(&self, mu: f64) -> Option<Vec<f64>> {
        let mut a = self.jtj.clone();
        for p in 0..a.nrows() {
            a[(p, p)] += mu * (a[(p, p)] + 1e-12);
        }
        let x = a.cholesky()?.solve(&self.jtr);
        Some(x.iter().copied().collect())
    }
}

/// Huber's cost of the `measured` markers of `model` against `target` (world frame,
/// protocol order): squared up to [`ROBUST`] (scaled with the animal), linear beyond.
pub(crate) fn marker_cost(
    model: &Canonical,
    canonical: &Canonical,
    target: &[DVec3],
    measured: &[bool],
) -> f64 {
    let robust = robust(model, canonical);
    model
        .markers
        .iter()
        .zip(target)
        .zip(measured)
        .filter(|(_, m)| **m)
        .map(|((k, t), _)| huber(k.position.distance(*t), robust))
        .sum()
}

/// [`ROBUST`] scaled with the animal: `model`'s body length over `canonical`'s.
fn robust(model: &Canonical, canonical: &Canonical) -> f64 {
    let size = model.body_length() / canonical.body_length();
    ROBUST
        * if size.is_finite() && size > 0.0 {
            size
        } else {
            1.0
        }
}

/// Huber's cost of a residual `x`: `x²` up to `robust`, linear beyond.
fn huber(x: f64, robust: f64) -> f64 {
    if x <= robust {
        x * x
    } else {
        robust * (2.0 * x - robust)
    }
}

/// Fits one limb from the turns `theta` (the placed hierarchy's); returns the turns.
fn fit(model: &Canonical, limb: &Limb, mut theta: Vec<f64>) -> Vec<f64> {
    let mut world = model.rest_transforms();
    let markers = 3 * limb.markers.len();
    let distance = |d: &[f64]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    // Huber's cost: a marker's residual counts in full up to `robust`, beyond it linearly.
    let cost = |r: &[f64]| {
        let (m, prior) = r.split_at(markers);
        let fit: f64 = m
            .chunks(3)
            .map(distance)
            .map(|x| huber(x, limb.robust))
            .sum();
        fit + prior.iter().map(|x| x * x).sum::<f64>()
    };
    let mut r = residuals(model, limb, &theta, &mut world);
    let mut c = cost(&r);
    let mut mu = 1e-3;
    for _ in 0..STEPS {
        frames(model, limb, &theta, &mut world);
        // Iteratively reweighted: a marker beyond `robust` weighs robust / residual.
        let mut jac = jacobian(model, limb, &theta, &world, r.len());
        let mut weighted = r.clone();
        for (m, x) in r[..markers].chunks(3).map(distance).enumerate() {
            if x > limb.robust {
                let w = (limb.robust / x).sqrt();
                for (row, v) in weighted.iter_mut().enumerate().skip(3 * m).take(3) {
                    *v *= w;
                    jac.row_mut(row).scale_mut(w);
                }
            }
        }
        let normal = Normal::of(&jac, &weighted);
        let mut improved = false;
        for _ in 0..6 {
            let Some(d) = normal.step(mu) else { break };
            let t: Vec<f64> = theta.iter().zip(&d).map(|(a, b)| a + b).collect();
            let rt = residuals(model, limb, &t, &mut world);
            let ct = cost(&rt);
            if ct < c {
                theta = t;
                r = rt;
                improved = c - ct > 1e-12 * c.max(1e-30);
                c = ct;
                mu = (mu * 0.3).max(1e-9);
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    theta
}

/// The fit problem of the limbs below segments `roots`, and its turns as placed: `None`
/// when fewer than three measured markers ride on them.
fn limb_problem(
    model: &Canonical,
    canonical: &Canonical,
    roots: &[&str],
    target: &[DVec3],
    measured: &[bool],
    lengths: bool,
) -> Option<(Limb, Vec<f64>)> {
    let n = model.segments.len();
    let rot =
        |m: &Canonical, i: usize| DQuat::from_mat3(&m.segments[i].parent_from_segment.matrix3);
    let mut inside = vec![false; n];
    for root in roots {
        inside[model.segment(root)?] = true;
    }
    // Parents first, as the model stores them.
    let mut segments = Vec::new();
    for i in 0..n {
        if model.segments[i].parent.is_some_and(|p| inside[p]) {
            inside[i] = true;
        }
        if inside[i] {
            segments.push(i);
        }
    }
    let markers: Vec<(usize, DVec3, DVec3)> = model
        .markers
        .iter()
        .enumerate()
        .filter(|(i, _)| measured.get(*i).copied().unwrap_or(false))
        .filter_map(|(i, m)| {
            let s = carrier(model, &m.anchor, m.position)?;
            let t = target.get(i)?;
            inside[s].then(|| {
                let local = model.segments[s]
                    .world_from_segment
                    .inverse()
                    .transform_point3(m.position);
                (s, local, *t)
            })
        })
        .collect();
    if markers.len() < 3 {
        return None;
    }
    // Each joint's turn from the canonical's angle, in the segment's frame, as placed.
    let rest: Vec<DQuat> = segments.iter().map(|&s| rot(canonical, s)).collect();
    let placed: Vec<DVec3> = segments
        .iter()
        .zip(&rest)
        .map(|(&s, c)| (c.inverse() * rot(model, s)).normalize().to_scaled_axis())
        .collect();
    let parent: Vec<Option<usize>> = segments
        .iter()
        .map(|&s| {
            let p = model.segments[s].parent?;
            segments.iter().position(|&x| x == p)
        })
        .collect();
    let neck = roots.contains(&"c7");
    let kinds: Vec<Joint> = segments
        .iter()
        .map(|&s| {
            let name = model.segments[s].name.as_str();
            let follows = FOLLOWS.iter().find(|(n, _)| name.ends_with(n));
            if neck {
                Joint::Neck
            } else if FREE.contains(&name) {
                Joint::Free
            } else if let Some(&(_, share)) = follows {
                Joint::Follows { share }
            } else if name.ends_with("_p2") {
                Joint::Pastern
            } else {
                Joint::Hinge
            }
        })
        .collect();
    let prior = kinds
        .iter()
        .zip(&placed)
        .map(|(k, p)| k.prior(*p))
        .collect();
    // The neck's links are short and their markers few: only the limbs' lengths are fitted.
    let lengths = lengths && !neck;
    let length = |s: usize| model.segments[s].tip.length().max(1e-9).ln();
    let twins = if lengths {
        segments
            .iter()
            .enumerate()
            .filter_map(|(a, &s)| {
                let name = &model.segments[s].name;
                let t =
                    model.segment(&super::align::twin(name).filter(|_| name.starts_with("l_"))?)?;
                let b = segments.iter().position(|&x| x == t)?;
                Some((a, b, length(s) - length(t)))
            })
            .collect()
    } else {
        Vec::new()
    };
    let vertebra = |k: usize| {
        let name = model.segments[segments[k]].name.as_bytes();
        name.len() == 2 && name[0] == b'c' && name[1].is_ascii_digit()
    };
    let smooth = if neck {
        (0..segments.len())
            .filter_map(|k| Some((k, parent[k]?)))
            .filter(|&(k, p)| vertebra(k) && vertebra(p))
            .collect()
    } else {
        Vec::new()
    };
    let mut theta: Vec<f64> = placed.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
    if lengths {
        theta.resize(4 * segments.len(), 0.0);
    }
    let limb = Limb {
        segments,
        markers,
        rest,
        kinds,
        prior,
        parent,
        robust: robust(model, canonical),
        lengths,
        twins,
        smooth,
    };
    Some((limb, theta))
}

/// Turns every limb of `model` (a placed, morphed model) to fit the `target` markers
/// (world frame, protocol order) that are `measured`, keeping every segment's length and
/// shape; the segments below a limb follow it, and the model's marker positions are
/// re-evaluated. A limb with fewer than three measured markers is left as placed.
pub fn fit_limbs(
    model: &mut Canonical,
    canonical: &Canonical,
    target: &[DVec3],
    measured: &[bool],
) {
    let n = model.segments.len();
    if canonical.segments.len() != n {
        return;
    }
    let mut relative: Vec<Option<DQuat>> = vec![None; n];
    for (limb, theta) in fitted(model, canonical, target, measured, false) {
        for (k, &s) in limb.segments.iter().enumerate() {
            let v = DVec3::new(theta[3 * k], theta[3 * k + 1], theta[3 * k + 2]);
            relative[s] = Some(limb.rest[k] * DQuat::from_scaled_axis(v));
        }
    }
    if relative.iter().all(Option::is_none) {
        return;
    }
    // The turned frames, parents first, everything else following its parent.
    let mut world: Vec<DAffine3> = Vec::with_capacity(n);
    for (i, s) in model.segments.iter().enumerate() {
        let local = match relative[i] {
            Some(q) => DAffine3::from_rotation_translation(q, s.parent_from_segment.translation),
            None => s.parent_from_segment,
        };
        let w = match s.parent {
            Some(p) => world[p] * local,
            None => local,
        };
        world.push(w);
    }
    model.set_frames(&world);
}

/// The stretch along its long axis that each limb segment of `model` asks for when its
/// length is fitted with the turns ([`LENGTH`], [`SYMMETRY`]), per segment (1 where not
/// fitted); `model` is left as it is (the caller rebuilds the components at those
/// lengths, [`super::hierarchy::Placement::stretched`]).
pub fn limb_stretches(
    model: &Canonical,
    canonical: &Canonical,
    target: &[DVec3],
    measured: &[bool],
) -> Vec<f64> {
    let mut stretch = vec![1.0; model.segments.len()];
    if canonical.segments.len() != model.segments.len() {
        return stretch;
    }
    for (limb, theta) in fitted(model, canonical, target, measured, true) {
        for (k, &s) in limb.segments.iter().enumerate() {
            stretch[s] = limb.stretch(&theta, k);
        }
    }
    stretch
}

/// Every fit problem of `model`, solved; with `lengths`, only those whose lengths are
/// fitted (the limbs, not the neck), their lengths with their turns.
fn fitted(
    model: &Canonical,
    canonical: &Canonical,
    target: &[DVec3],
    measured: &[bool],
    lengths: bool,
) -> Vec<(Limb, Vec<f64>)> {
    ROOTS
        .iter()
        .filter_map(|root| limb_problem(model, canonical, root, target, measured, lengths))
        .filter(|(limb, _)| limb.lengths == lengths)
        .map(|(limb, theta)| {
            let theta = fit(model, &limb, theta);
            (limb, theta)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::pose::{Pose, baked};
    use crate::morph::posture::{angle_deg, joint_turns};

    /// `c` in `pose`, and its markers where their anchors carry them.
    fn posed_markers(c: &Canonical, pose: &Pose) -> (Canonical, Vec<DVec3>) {
        let turned = baked(c, &pose.world(c), c.skin.mesh.positions.clone());
        let frames = turned.rest_transforms();
        let shapes = turned.muscle_shapes(&frames);
        let target = turned
            .markers
            .iter()
            .map(|m| m.anchor.position(&frames, &shapes, &turned.tissues))
            .collect();
        (turned, target)
    }

    #[test]
    fn the_jacobian_is_the_residuals_derivative() {
        let c = crate::glb::test_canonical();
        let target: Vec<DVec3> = c.markers.iter().map(|m| m.position).collect();
        let measured = vec![true; target.len()];
        for root in ROOTS {
            let (limb, theta) = limb_problem(c, c, root, &target, &measured, true).unwrap();
            // Turns well away from zero, where the exponential's Jacobian is not the identity.
            let theta: Vec<f64> = theta
                .iter()
                .enumerate()
                .map(|(k, t)| t + 0.4 * ((k as f64) * 1.7).sin())
                .collect();
            let mut world = c.rest_transforms();
            let r = residuals(c, &limb, &theta, &mut world);
            let jac = jacobian(c, &limb, &theta, &world, r.len());
            let h = 1e-6;
            for (p, column) in jac.column_iter().enumerate() {
                let mut t = theta.clone();
                t[p] += h;
                let rp = residuals(c, &limb, &t, &mut world);
                for (k, (a, b)) in rp.iter().zip(&r).enumerate() {
                    let fd = (a - b) / h;
                    assert!(
                        (fd - column[k]).abs() < 1e-4,
                        "{root:?}: d r{k} / d theta{p}: {} analytic, {fd} by differences",
                        column[k]
                    );
                }
            }
        }
    }

    #[test]
    fn a_neck_shorter_than_the_canonicals_bends_its_links_in_one_sense() {
        // The canonical standing with a neck and head 1 % shorter: every marker on them
        // drawn toward C7's joint. The links keep the canonical's lengths, so the chain
        // must bend to meet its markers; they only measure the vertebrae's positions, and
        // without NECK_SMOOTH it folded like an accordion, 5.6° one way at C5 and 5.5° the
        // other at C4.
        let c = crate::glb::test_canonical();
        let base = c.segments[c.segment("c7").unwrap()]
            .world_from_segment
            .translation;
        let neck: Vec<usize> = ["c6", "c5", "c4", "c3", "c2", "c1", "skull", "mandible"]
            .iter()
            .filter_map(|n| c.segment(n))
            .collect();
        let target: Vec<DVec3> = c
            .markers
            .iter()
            .map(|m| match carrier(c, &m.anchor, m.position) {
                Some(s) if neck.contains(&s) => base + (m.position - base) * 0.99,
                _ => m.position,
            })
            .collect();
        let mut model = c.clone();
        fit_limbs(&mut model, c, &target, &vec![true; target.len()]);
        let turns = joint_turns(&model, c);
        let flex: Vec<(&str, f64)> = ["c6", "c5", "c4", "c3", "c2", "c1"]
            .into_iter()
            .map(|n| {
                let q = turns[c.segment(n).unwrap()];
                (n, q.to_scaled_axis().x.to_degrees())
            })
            .collect();
        for w in flex.windows(2) {
            let ((a, fa), (b, fb)) = (w[0], w[1]);
            assert!(
                fa * fb >= 0.0 || fa.abs().min(fb.abs()) < 1.0,
                "{a} {fa:.1}° and {b} {fb:.1}°: the neck zig-zags"
            );
        }
    }

    #[test]
    fn one_misplaced_marker_does_not_bend_its_leg_to_itself() {
        let c = crate::glb::test_canonical();
        let mut target: Vec<DVec3> = c.markers.iter().map(|m| m.position).collect();
        let moved = c
            .markers
            .iter()
            .position(|m| m.id == "r_fore_pastern")
            .unwrap();
        target[moved] += DVec3::new(0.0, 0.0, -0.08);
        let mut model = c.clone();
        fit_limbs(&mut model, c, &target, &vec![true; target.len()]);
        let (worst, id) = model
            .markers
            .iter()
            .zip(&target)
            .enumerate()
            .filter(|(i, _)| *i != moved)
            .map(|(_, (m, t))| (m.position.distance(*t), &m.id))
            .fold(
                (0.0, &c.markers[0].id),
                |a, b| if b.0 > a.0 { b } else { a },
            );
        // 2.0 cm with every residual squared.
        assert!(worst < 0.017, "{id} pulled {:.1} cm away", worst * 100.0);
    }

    #[test]
    fn a_flexed_knee_and_hock_are_found_from_the_markers() {
        let c = crate::glb::test_canonical();
        let mut pose = Pose::rest(c);
        // The knee flexed 51°, two thirds at the antebrachiocarpal joint and a third at
        // the middle carpal, as a horse flexes it (`COUPLED`: flexed at the first alone,
        // it is found 6.6° off).
        pose.flex(c, c.segment("l_carpus").unwrap(), -0.6);
        pose.flex(c, c.segment("l_fore_cannon").unwrap(), -0.3);
        pose.flex(c, c.segment("r_tarsus").unwrap(), -0.4);
        pose.flex(c, c.segment("r_humerus").unwrap(), 0.3);
        let (turned, target) = posed_markers(c, &pose);
        let mut model = c.clone();
        fit_limbs(&mut model, c, &target, &vec![true; target.len()]);
        let (got, want) = (joint_turns(&model, c), joint_turns(&turned, c));
        for name in [
            "l_carpus",
            "l_fore_cannon",
            "r_tarsus",
            "r_humerus",
            "l_humerus",
            "r_fore_p1",
        ] {
            let i = c.segment(name).unwrap();
            let e = angle_deg(got[i].inverse() * want[i]);
            assert!(e < 2.0, "{name}: {e:.2}° off");
        }
        let rms = (model
            .markers
            .iter()
            .zip(&target)
            .map(|(m, t)| m.position.distance_squared(*t))
            .sum::<f64>()
            / target.len() as f64)
            .sqrt();
        assert!(rms < 2e-3, "markers {rms} m r.m.s. after the fit");
    }

    #[test]
    fn a_flexed_hind_placed_too_long_is_measured_at_its_own_length() {
        use crate::morph::components::morphed_model;
        use crate::morph::hierarchy::Placement;
        let c = crate::glb::test_canonical();
        let n = c.segments.len();
        let mut pose = Pose::rest(c);
        pose.flex(c, c.segment("l_hind_p1").unwrap(), 0.7);
        pose.flex(c, c.segment("l_hind_p3").unwrap(), 0.4);
        let (_, target) = posed_markers(c, &pose);
        // The hinds placed as the hierarchy places a hind flexed at a walk, the cannon 9 %
        // and the pastern 14 % long, and the right cannon as long (a conformation misread
        // on both sides).
        let rest = Placement {
            frames: c.segments.iter().map(|s| s.world_from_segment).collect(),
            scales: vec![glam::DMat3::IDENTITY; n],
            overall: 1.0,
        };
        let mut long = vec![1.0; n];
        long[c.segment("l_hind_cannon").unwrap()] = 1.09;
        long[c.segment("l_hind_p1").unwrap()] = 1.14;
        long[c.segment("r_hind_cannon").unwrap()] = 1.09;
        let model = morphed_model(c, &rest.stretched(c, &long), &[]);
        let got = limb_stretches(&model, c, &target, &vec![true; target.len()]);
        for (name, want) in [
            ("l_hind_cannon", 1.0 / 1.09),
            ("l_hind_p1", 1.0 / 1.14),
            ("r_hind_cannon", 1.0 / 1.09),
            ("r_hind_p1", 1.0),
            ("l_radius", 1.0),
        ] {
            let f = got[c.segment(name).unwrap()];
            assert!(
                (f / want - 1.0).abs() < 0.02,
                "{name}: stretched {f:.3}, should be {want:.3}"
            );
        }
    }
}
