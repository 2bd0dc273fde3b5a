//! A walk for any model (§5.2 with reference/horse-anatomy.md §5): the limb joints follow
//! the keyframe curves of [`gait`](super::gait) in the lateral-sequence footfall order,
//! the trunk adds pelvic roll, lateral bending, scapular rotation and two head nods per
//! stride, and the body is carried so that the hooves in stance stay where they landed.
//!
//! Carrying the body: with the joint angles fixed by the curves, the body's forward speed
//! is the stance hooves' mean backward speed; its height and pitch are chosen so that
//! every planted hoof can reach the ground, then refined (height, pitch and roll) by what
//! the planted hooves still miss, keeping the trunk's motion to the first three harmonics
//! of the stride (the withers rise twice a stride). Each stance limb then holds its hoof where it
//! landed by turning two joints: a length joint (the fetlock) sets the distance
//! from the upper joint (shoulder or hip) to the hoof, and the upper joint swings the limb
//! onto it. What a limb cannot reach within ±30° of its curve is left as slip and
//! reported ([`foot_slip`]); in swing the corrections return smoothly to the landing.

use super::gait::{JOINTS, Limb, WalkCurves, stride_seconds};
use super::pose::Pose;
use crate::model::Canonical;
use glam::{DAffine3, DVec3};

/// The body's carriage at one phase: position (x, y, z), pitch and roll (radians) about
/// the root joint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Carry {
    x: f64,
    y: f64,
    z: f64,
    /// Turn about −X: raises what is ahead of the pivot.
    pitch: f64,
    /// Turn about +Z: raises the left side.
    roll: f64,
}

impl Carry {
    const ZERO: Carry = Carry {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        pitch: 0.0,
        roll: 0.0,
    };

    fn new(x: f64, y: f64, z: f64, pitch: f64) -> Carry {
        Carry {
            x,
            y,
            z,
            pitch,
            roll: 0.0,
        }
    }

    fn lerp(self, o: Carry, f: f64) -> Carry {
        let l = |a: f64, b: f64| a + (b - a) * f;
        Carry {
            x: l(self.x, o.x),
            y: l(self.y, o.y),
            z: l(self.z, o.z),
            pitch: l(self.pitch, o.pitch),
            roll: l(self.roll, o.roll),
        }
    }
}

/// Degrees to radians.
fn rad(deg: f64) -> f64 {
    deg.to_radians()
}

/// How a model walks: the segments each curve turns, its hooves and its stride.
#[derive(Clone, Debug)]
pub struct Walk {
    curves: WalkCurves,
    /// For each row of [`JOINTS`] and each side (left, right): (segment, share).
    joints: Vec<[Vec<(usize, f64)>; 2]>,
    /// The hoof segment of each limb (in [`Limb::ALL`] order) and its ground point there.
    hooves: [(usize, DVec3); 4],
    /// Upper joint (humerus or femur) and length joint (the fetlock: p1) of each limb: the
    /// stance correction.
    levers: [(usize, usize); 4],
    /// Scapulae (left, right), pelvis, the lumbar segment that bends, the neck base.
    scapulae: [Option<usize>; 2],
    pelvis: Option<usize>,
    loin: Option<usize>,
    neck: Option<usize>,
    /// Distance from the neck base to the poll, metres (sizes the nod).
    neck_length: f64,
    /// The root joint at rest: the body pitches about it.
    pivot: DVec3,
    /// Where each hoof stands across at rest ([`Limb::ALL`] order), metres: its track.
    lanes: [f64; 4],
    /// Stride time, seconds.
    pub stride_s: f64,
}

/// Why a model cannot walk.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WalkError {
    /// A segment the walk turns is not in the model.
    #[error("the model has no segment `{0}`, which the walk needs")]
    MissingSegment(String),
}

/// One frame of a walk.
#[derive(Clone, Debug)]
pub struct WalkFrame {
    /// Time from the first frame, seconds.
    pub time: f64,
    /// The pose, with the body's place in the world.
    pub pose: Pose,
    /// World position of each hoof's ground point ([`Limb::ALL`] order).
    pub hooves: [DVec3; 4],
    /// Which hooves are on the ground.
    pub stance: [bool; 4],
}

/// How far the hooves slide while on the ground, over a whole walk.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FootSlip {
    /// Largest distance (horizontal) of a stance hoof from where it landed, mm.
    pub max_mm: f64,
    /// Mean over stance frames of that distance, mm.
    pub mean_mm: f64,
    /// Largest height of a stance hoof's ground point above or below the ground, mm.
    pub max_lift_mm: f64,
    /// [`FootSlip::max_mm`] of the forelimbs alone, mm.
    pub fore_max_mm: f64,
    /// [`FootSlip::max_mm`] of the hindlimbs alone, mm.
    pub hind_max_mm: f64,
}

impl Walk {
    /// The walk of `model`: its segments looked up, its stride time from its withers
    /// height (§5.1).
    pub fn new(model: &Canonical) -> Result<Walk, WalkError> {
        let find = |name: &str| {
            model
                .segment(name)
                .ok_or_else(|| WalkError::MissingSegment(name.to_string()))
        };
        let mut joints = Vec::new();
        for j in &JOINTS {
            let side = |prefix: &str| -> Result<Vec<(usize, f64)>, WalkError> {
                j.segments
                    .iter()
                    .map(|(name, share)| Ok((find(&format!("{prefix}{name}"))?, *share)))
                    .collect()
            };
            joints.push([side("l_")?, side("r_")?]);
        }
        let mut hooves = [(0usize, DVec3::ZERO); 4];
        let mut levers = [(0usize, 0usize); 4];
        for (k, limb) in Limb::ALL.iter().enumerate() {
            let seg = find(&limb.hoof_segment())?;
            hooves[k] = (seg, ground_point(model, seg));
            let (upper, fetlock) = if limb.fore() {
                ("humerus", "fore_p1")
            } else {
                ("femur", "hind_p1")
            };
            levers[k] = (
                find(&format!("{}{upper}", limb.side()))?,
                find(&format!("{}{fetlock}", limb.side()))?,
            );
        }
        let neck = model.segment("c7");
        let neck_length = match (neck, model.segment("skull")) {
            (Some(a), Some(b)) => model.segments[a]
                .world_from_segment
                .translation
                .distance(model.segments[b].world_from_segment.translation)
                .max(0.1),
            _ => 0.8,
        };
        let mut walk = Walk {
            curves: WalkCurves::new(),
            joints,
            hooves,
            levers,
            scapulae: [model.segment("l_scapula"), model.segment("r_scapula")],
            pelvis: model.segment("pelvis"),
            loin: model.segment("l1"),
            neck,
            neck_length,
            pivot: model
                .segments
                .iter()
                .find(|s| s.parent.is_none())
                .map_or(DVec3::ZERO, |s| s.world_from_segment.translation),
            lanes: [0.0; 4],
            stride_s: stride_seconds(model.withers_height()),
        };
        walk.lanes = walk.hoof_points(&model.rest_transforms()).map(|p| p.x);
        Ok(walk)
    }

    /// Turns `segment` of `pose` (if any) by `angle` about the world axis `axis` as it is
    /// at rest.
    fn turn(model: &Canonical, pose: &mut Pose, segment: Option<usize>, axis: DVec3, angle: f64) {
        if let Some(s) = segment {
            pose.turn(model, s, axis, angle);
        }
    }

    /// The joint angles at stride phase `t` (0 = left hind contact), body at rest.
    pub fn joint_pose(&self, model: &Canonical, t: f64) -> Pose {
        let mut pose = Pose::rest(model);
        for limb in Limb::ALL {
            let phase = limb.phase(t);
            let side = usize::from(limb.side() == "r_");
            for (j, joint) in JOINTS.iter().enumerate() {
                if joint.fore != limb.fore() {
                    continue;
                }
                // Turning about world +X by −δ swings a downward segment forward.
                let delta = joint.forward * rad(self.curves.angle(j, phase) - joint.standing);
                for &(seg, share) in &self.joints[j][side] {
                    Self::turn(model, &mut pose, Some(seg), DVec3::X, -delta * share);
                }
            }
            if limb.fore() {
                // Scapular rotation about its dorsal end, ±10° (§5.2 notes [R]): most
                // forward late in swing (92 % of the limb's stride), most back at 42 %.
                let swing = rad(10.0) * (std::f64::consts::TAU * (phase - 0.92)).cos();
                Self::turn(model, &mut pose, self.scapulae[side], DVec3::X, -swing);
            }
        }
        let tau = std::f64::consts::TAU;
        // Pelvic roll ±6°, the pelvis dropping on the side of the swinging hind limb
        // (left hind in stance over the first half); lateral bending ±3° (§5.1 [R]).
        Self::turn(
            model,
            &mut pose,
            self.pelvis,
            DVec3::Z,
            rad(6.0) * (tau * (t - 0.06)).sin(),
        );
        Self::turn(
            model,
            &mut pose,
            self.loin,
            DVec3::Y,
            rad(3.0) * (tau * t).sin(),
        );
        // Two nods per stride of about 7 cm at the poll (§5.2 notes: 5–10 cm).
        let nod = 0.035 / self.neck_length * (2.0 * tau * (t - 0.1)).sin();
        Self::turn(model, &mut pose, self.neck, DVec3::X, nod);
        pose
    }

    /// Ground point of each hoof with the segments at `world`.
    fn hoof_points(&self, world: &[DAffine3]) -> [DVec3; 4] {
        self.hooves.map(|(s, p)| world[s].transform_point3(p))
    }

    /// How much a hoof counts for carrying the body at limb phase `phase`: 1 in stance, 0
    /// in swing, ramped over 4 % of the stride at contact and lift-off so the body does
    /// not jerk when a foot comes down.
    fn support(limb: Limb, t: f64) -> f64 {
        const RAMP: f64 = 0.04;
        let p = limb.phase(t);
        let d = limb.duty();
        if p >= d {
            0.0
        } else {
            (p / RAMP).min((d - p) / RAMP).clamp(0.0, 1.0).max(1e-3)
        }
    }

    /// Number of samples per stride of the body carriage and the stance corrections.
    const FINE: usize = 240;

    /// The body's place over one stride on the fine grid (index i at phase i / FINE, the
    /// last equal to the first plus one stride) as (x, y, z, pitch): forward from the
    /// stance hooves' mean backward speed; height and pitch (about the root joint) such
    /// that every planted hoof reaches the ground with its length joint in range, with
    /// the upper-joint corrections `fix` when given.
    fn carriage(&self, model: &Canonical, fix: Option<&[[DVec3; 4]]>) -> Vec<Carry> {
        let n = Self::FINE;
        // Hooves with the length joints at −30°, 0 and +30° (the upper-joint corrections
        // of `fix` applied): the middle one carries the body, the spread bounds its height.
        let hooves_with = |b: f64| -> Vec<[DVec3; 4]> {
            (0..=n)
                .map(|i| {
                    let mut pose = self.joint_pose(model, i as f64 / n as f64);
                    for k in 0..4 {
                        let a = fix.and_then(|f| f.get(i)).map_or(0.0, |row| row[k].x);
                        self.lever(model, &mut pose, k, DVec3::new(a, b, 0.0));
                    }
                    self.hoof_points(&pose.world(model))
                })
                .collect()
        };
        let hooves = hooves_with(0.0);
        let (bent, straight) = (hooves_with(-rad(30.0)), hooves_with(rad(30.0)));
        let mut out = vec![Carry::ZERO; n + 1];
        for i in 0..n {
            let t = (i as f64 + 0.5) / n as f64;
            let (mut v, mut w) = (DVec3::ZERO, 0.0);
            for (k, limb) in Limb::ALL.iter().enumerate() {
                let s = Self::support(*limb, t);
                v += (hooves[i][k] - hooves[i + 1][k]) * s;
                w += s;
            }
            let step = if w > 0.0 { v / w } else { DVec3::ZERO };
            let prev = out[i];
            // Forward only: the planted hooves drift across as the pelvis rolls, and the
            // body does not follow them; the limbs hold the hooves across in their
            // tracks instead ([`Walk::sideways`]).
            out[i + 1] = Carry::new(prev.x, 0.0, prev.z + step.z, 0.0);
        }
        for (i, o) in out.iter_mut().enumerate() {
            let t = i as f64 / n as f64;
            let (mut h, mut w) = (0.0, 0.0);
            for (k, limb) in Limb::ALL.iter().enumerate() {
                let s = Self::support(*limb, t);
                h += s * hooves[i][k].y;
                w += s;
            }
            let mean = if w > 0.0 { -h / w } else { 0.0 };
            // Every planted hoof must reach the ground with its length joint in range:
            // search the smallest pitch (the hooves ahead of the pivot rise by θ·d) for
            // which the heights that allow it overlap, and take the middle of that range.
            // With none, the least violating one.
            // Ranked by (violation, |θ|, distance from the mean height).
            let mut best: Option<(f64, f64, f64)> = None;
            let mut pick = (mean, 0.0);
            for step in 0..=32 {
                let theta = rad(-8.0 + 0.5 * step as f64);
                let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
                for (k, limb) in Limb::ALL.iter().enumerate() {
                    if Self::support(*limb, t) > 0.0 {
                        let d = hooves[i][k].z - self.pivot.z;
                        let ys = [bent[i][k].y, hooves[i][k].y, straight[i][k].y];
                        let top = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        let bottom = ys.iter().copied().fold(f64::INFINITY, f64::min);
                        lo = lo.max(-top - theta * d);
                        hi = hi.min(-bottom - theta * d);
                    }
                }
                if !(lo.is_finite() && hi.is_finite()) {
                    continue;
                }
                let violation = (lo - hi).max(0.0);
                let c = 0.5 * (lo + hi);
                let key = (violation, theta.abs(), (c - mean).abs());
                if best.is_none_or(|b| key < b) {
                    best = Some(key);
                    pick = (c, theta);
                }
            }
            o.y = pick.0;
            o.pitch = pick.1;
        }
        out
    }

    /// The body's placement at stride phase `t` (any real) from the fine grid `grid`.
    fn carried(&self, grid: &[Carry], t: f64) -> DAffine3 {
        let n = grid.len() - 1;
        let lap = t.div_euclid(1.0);
        let u = t.rem_euclid(1.0) * n as f64;
        let i = (u.floor() as usize).min(n - 1);
        let p = grid[i].lerp(grid[i + 1], u - i as f64);
        let at = DVec3::new(
            p.x + (grid[n].x - grid[0].x) * lap,
            p.y,
            p.z + (grid[n].z - grid[0].z) * lap,
        );
        // Pitch θ raises a hoof ahead of the pivot by θ·d (a turn about −X); roll ρ raises
        // the left side by ρ·x (a turn about +Z).
        DAffine3::from_translation(at + self.pivot)
            * DAffine3::from_rotation_z(p.roll)
            * DAffine3::from_rotation_x(-p.pitch)
            * DAffine3::from_translation(-self.pivot)
    }

    /// The pose at stride phase `t` with the body carried and the stance corrections.
    fn pose_at(&self, model: &Canonical, grid: &[Carry], fix: &[[DVec3; 4]], t: f64) -> Pose {
        let mut pose = self.joint_pose(model, t);
        pose.body = self.carried(grid, t);
        let n = fix.len() - 1;
        let u = t.rem_euclid(1.0) * n as f64;
        let i = (u.floor() as usize).min(n - 1);
        let f = u - i as f64;
        for (k, (t0, t1)) in fix[i].iter().zip(&fix[i + 1]).enumerate() {
            self.lever(model, &mut pose, k, t0.lerp(*t1, f));
        }
        pose
    }

    /// Turns limb `k`'s upper joint by `a` and its length joint by `b` (radians, about the
    /// lateral axis).
    fn lever(&self, model: &Canonical, pose: &mut Pose, k: usize, turn: DVec3) {
        let (upper, length) = self.levers[k];
        Self::turn(model, pose, Some(upper), DVec3::X, turn.x);
        Self::turn(model, pose, Some(upper), DVec3::Z, turn.z);
        Self::turn(model, pose, Some(length), DVec3::X, turn.y);
    }

    /// The stance corrections on the fine grid: in stance, the upper and length joint
    /// turns that keep the hoof where the curves landed it; in swing, a smooth return to
    /// the turns it lands with. Periodic over the stride.
    fn corrections(&self, model: &Canonical, grid: &[Carry]) -> Vec<[DVec3; 4]> {
        let n = Self::FINE;
        let mut fix = vec![[DVec3::ZERO; 4]; n + 1];
        for (k, limb) in Limb::ALL.iter().enumerate() {
            let hoof = |t: f64| {
                let mut p = self.joint_pose(model, t);
                p.body = self.carried(grid, t);
                let (s, q) = self.hooves[k];
                p.world(model)[s].transform_point3(q)
            };
            // Grid indices of this limb's stance, from touchdown, and its swing.
            let (start, stance_n) = Self::stance_window(*limb);
            // The hoof lands where the curves put it along the way, in its own track
            // across (the trunk's roll would set it down under the body), and stays there.
            let t0 = start as f64 / n as f64;
            let p = hoof(t0);
            let target = DVec3::new(self.lanes[k], 0.0, p.z);
            let solved: Vec<DVec3> = (0..stance_n)
                .map(|j| self.reach(model, grid, k, (start + j) as f64 / n as f64, target))
                .collect();
            let land = solved.first().copied().unwrap_or_default();
            let lift = solved.last().copied().unwrap_or_default();
            let swing_n = n - stance_n;
            for (i, row) in fix.iter_mut().enumerate().take(n) {
                let j = (i + n - start) % n;
                row[k] = if j < stance_n {
                    solved[j]
                } else {
                    let s = (j - stance_n) as f64 / swing_n.max(1) as f64;
                    let s = crate::geometry::smoothstep(0.0, 1.0, s);
                    // The swinging hoof keeps to its own track, across where it stands:
                    // the pelvis dropping on its side would carry it under the body,
                    // through the planted leg.
                    let t = i as f64 / n as f64;
                    let mut base = self.joint_pose(model, t);
                    base.body = self.carried(grid, t);
                    self.sideways(model, &base, k, lift.lerp(land, s), target.x)
                };
            }
            fix[n][k] = fix[0][k];
        }
        fix
    }

    /// The upper and length joint turns (a, b) that put limb `k`'s hoof at `target` at
    /// stride phase `t`, in the sagittal plane: the length joint sets the distance from
    /// the upper joint to the hoof (within ±30°), then the upper joint swings the limb onto
    /// the target. Out of reach, the limb goes as long (or short) as it can and the hoof
    /// falls short: that is the slip reported.
    fn reach(&self, model: &Canonical, grid: &[Carry], k: usize, t: f64, target: DVec3) -> DVec3 {
        let (upper, _) = self.levers[k];
        let mut base = self.joint_pose(model, t);
        base.body = self.carried(grid, t);
        let (s, q) = self.hooves[k];
        let hoof_with = |b: f64| {
            let mut p = base.clone();
            self.lever(model, &mut p, k, DVec3::new(0.0, b, 0.0));
            let w = p.world(model);
            (w[upper].translation, w[s].transform_point3(q))
        };
        let yz = |v: DVec3| glam::DVec2::new(v.y, v.z);
        let (joint, _) = hoof_with(0.0);
        let want = yz(target - joint).length();
        let reach = |b: f64| yz(hoof_with(b).1 - joint).length() - want;
        let (lo, hi) = (-rad(30.0), rad(30.0));
        // The limb is longest near straight: find that angle (golden section), then the
        // root of `reach` on each side of it, and keep the one nearer the curve's angle.
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut x0, mut x1) = (lo, hi);
        for _ in 0..30 {
            let (c, d) = (x1 - g * (x1 - x0), x0 + g * (x1 - x0));
            if reach(c) > reach(d) {
                x1 = d;
            } else {
                x0 = c;
            }
        }
        let longest = 0.5 * (x0 + x1);
        let root = |mut a: f64, mut b: f64| -> Option<f64> {
            let fa = reach(a);
            if fa.signum() == reach(b).signum() {
                return None;
            }
            for _ in 0..30 {
                let m = 0.5 * (a + b);
                if reach(m).signum() == fa.signum() {
                    a = m;
                } else {
                    b = m;
                }
            }
            Some(0.5 * (a + b))
        };
        let b = if reach(longest) <= 0.0 {
            // Out of reach: as long as the limb gets, which changes smoothly.
            longest
        } else {
            match (root(lo, longest), root(longest, hi)) {
                (Some(x), Some(y)) => {
                    if x.abs() < y.abs() {
                        x
                    } else {
                        y
                    }
                }
                (Some(x), None) | (None, Some(x)) => x,
                // Too long even bent to the limit: as short as it gets.
                (None, None) => {
                    if reach(lo) < reach(hi) {
                        lo
                    } else {
                        hi
                    }
                }
            }
        };
        let u = yz(hoof_with(b).1 - joint);
        let v = yz(target - joint);
        // The turn about +X taking u to v: (y, z) rotates as (y cos φ − z sin φ, y sin φ + z cos φ).
        let a = (u.x * v.y - u.y * v.x).atan2(u.x * v.x + u.y * v.y);
        self.sideways(model, &base, k, DVec3::new(a, b, 0.0), target.x)
    }

    /// `turn` with its sideways part (about the body's long axis at the upper joint) set
    /// so that limb `k`'s hoof, in `base` with the turn applied, stands across at `x`: a
    /// turn c moves the hoof across by about c times its depth below the joint.
    fn sideways(&self, model: &Canonical, base: &Pose, k: usize, mut turn: DVec3, x: f64) -> DVec3 {
        let (upper, _) = self.levers[k];
        let (s, q) = self.hooves[k];
        for _ in 0..2 {
            let mut p = base.clone();
            self.lever(model, &mut p, k, turn);
            let w = p.world(model);
            let hoof = w[s].transform_point3(q);
            let depth = (w[upper].translation.y - hoof.y).max(0.1);
            turn.z += (x - hoof.x) / depth;
        }
        turn
    }

    /// `cycles` strides sampled at `fps` frames per second (the last frame closes the
    /// loop: it is the first frame of the next stride). Frame times are whole frames at
    /// `fps`; the stride is rounded to a whole number of frames.
    pub fn frames(&self, model: &Canonical, cycles: u32, fps: f64) -> Vec<WalkFrame> {
        const ROUNDS: usize = 4;
        const HARMONICS: usize = 3;
        let per = self.frames_per_stride(fps);
        // Twice: the upper-joint corrections change the hooves' heights, so the body's
        // height is fitted again with them before the final corrections.
        let first = self.corrections(model, &self.carriage(model, None));
        let mut grid = self.carriage(model, Some(&first));
        let mut fix = self.corrections(model, &grid);
        // Then where planted hooves still miss the ground, move the body by the least-
        // squares height, pitch and roll that would put them on it (pitch and roll kept
        // small when two hooves leave them free), keeping only the first harmonics over
        // the stride so the trunk moves smoothly, and correct the limbs again; a few
        // rounds.
        for _ in 0..ROUNDS {
            let n = Self::FINE;
            let shift: Vec<DVec3> = (0..n)
                .map(|i| {
                    let t = i as f64 / n as f64;
                    let world = self.pose_at(model, &grid, &fix, t).world(model);
                    let hooves = self.hoof_points(&world);
                    let mut a = glam::DMat3::from_diagonal(DVec3::new(0.0, 0.09, 0.09));
                    let mut b = DVec3::ZERO;
                    for (k, limb) in Limb::ALL.iter().enumerate() {
                        if Self::planted(*limb, t) {
                            let h = hooves[k];
                            // Lever arms from the pivot where the body has carried it.
                            let r = DVec3::new(
                                1.0,
                                h.z - (self.pivot.z + grid[i].z),
                                h.x - (self.pivot.x + grid[i].x),
                            );
                            a += glam::DMat3::from_cols(r * r.x, r * r.y, r * r.z);
                            b -= r * h.y;
                        }
                    }
                    if a.determinant().abs() > 1e-12 {
                        a.inverse() * b
                    } else {
                        DVec3::ZERO
                    }
                })
                .collect();
            let mut parts: [Vec<f64>; 3] = [
                shift.iter().map(|v| v.x).collect(),
                shift.iter().map(|v| v.y).collect(),
                shift.iter().map(|v| v.z).collect(),
            ];
            for p in &mut parts {
                low_pass(p, HARMONICS);
            }
            for i in 0..n {
                grid[i].y += parts[0][i];
                grid[i].pitch = (grid[i].pitch + parts[1][i]).clamp(-rad(8.0), rad(8.0));
                grid[i].roll = (grid[i].roll + parts[2][i]).clamp(-rad(8.0), rad(8.0));
            }
            grid[n].y = grid[0].y;
            grid[n].pitch = grid[0].pitch;
            grid[n].roll = grid[0].roll;
            fix = self.corrections(model, &grid);
        }
        // The trunk moves smoothly: keep the first three harmonics of its height, pitch
        // and roll over the stride (the walk's two rises per stride and a little more),
        // then fit the limbs to that.
        {
            let n = Self::FINE;
            let mut y: Vec<f64> = grid[..n].iter().map(|c| c.y).collect();
            let mut pitch: Vec<f64> = grid[..n].iter().map(|c| c.pitch).collect();
            let mut roll: Vec<f64> = grid[..n].iter().map(|c| c.roll).collect();
            for v in [&mut y, &mut pitch, &mut roll] {
                low_pass(v, HARMONICS);
            }
            for i in 0..=n {
                grid[i].y = y[i % n];
                grid[i].pitch = pitch[i % n];
                grid[i].roll = roll[i % n];
            }
            fix = self.corrections(model, &grid);
        }
        let total = per * cycles.max(1) as usize;
        (0..=total)
            .map(|f| {
                let t = f as f64 / per as f64;
                let pose = self.pose_at(model, &grid, &fix, t);
                let world = pose.world(model);
                WalkFrame {
                    time: f as f64 / fps,
                    hooves: self.hoof_points(&world),
                    stance: Limb::ALL.map(|l| Self::planted(l, t)),
                    pose,
                }
            })
            .collect()
    }

    /// Whether `limb`'s hoof is held on the ground at stride phase `t`: its stance on the
    /// fine grid, up to the last grid step before lift-off.
    pub fn planted(limb: Limb, t: f64) -> bool {
        let (start, stance) = Self::stance_window(limb);
        let j = (t * Self::FINE as f64 - start as f64).rem_euclid(Self::FINE as f64);
        j <= stance as f64 - 1.0
    }

    /// `limb`'s stance on the fine grid: the sample of its touchdown and how many samples
    /// it stays down.
    fn stance_window(limb: Limb) -> (usize, usize) {
        let n = Self::FINE as f64;
        (
            (limb.footfall() * n).round() as usize,
            (limb.duty() * n).round() as usize,
        )
    }

    /// Frames in one stride at `fps`.
    pub fn frames_per_stride(&self, fps: f64) -> usize {
        (self.stride_s * fps).round().max(4.0) as usize
    }
}

/// The ground point of the hoof on segment `seg`, in the segment's frame: under the
/// lowest point of its bone at rest (else its tip), on the ground plane.
pub(crate) fn ground_point(model: &Canonical, seg: usize) -> DVec3 {
    let frame = model.segments[seg].world_from_segment;
    let low = model
        .bones
        .iter()
        .filter(|b| b.segment == seg)
        .flat_map(|b| b.mesh.positions.iter())
        .map(|p| frame.transform_point3(*p))
        .min_by(|a, b| a.y.total_cmp(&b.y))
        .unwrap_or_else(|| frame.transform_point3(model.segments[seg].tip));
    frame
        .inverse()
        .transform_point3(DVec3::new(low.x, 0.0, low.z))
}

/// Keeps the mean and the first `k` harmonics of the periodic samples `v` (a truncated
/// Fourier series, computed directly: a few hundred samples).
fn low_pass(v: &mut [f64], k: usize) {
    let n = v.len();
    if n == 0 {
        return;
    }
    let tau = std::f64::consts::TAU;
    let mean = v.iter().sum::<f64>() / n as f64;
    let mut out = vec![mean; n];
    for h in 1..=k.min(n / 2) {
        let (mut a, mut b) = (0.0, 0.0);
        for (i, x) in v.iter().enumerate() {
            let phase = tau * (h * i) as f64 / n as f64;
            a += x * phase.cos();
            b += x * phase.sin();
        }
        let (a, b) = (2.0 * a / n as f64, 2.0 * b / n as f64);
        for (i, o) in out.iter_mut().enumerate() {
            let phase = tau * (h * i) as f64 / n as f64;
            *o += a * phase.cos() + b * phase.sin();
        }
    }
    v.copy_from_slice(&out);
}

/// Foot slip of `frames`: each stance hoof measured from where it landed.
pub fn foot_slip(frames: &[WalkFrame]) -> FootSlip {
    let mut landed: [Option<DVec3>; 4] = [None; 4];
    let (mut max, mut sum, mut n, mut lift) = (0.0f64, 0.0, 0usize, 0.0f64);
    let mut by_limb = [0.0f64; 4];
    for f in frames {
        for (k, slot) in landed.iter_mut().enumerate() {
            if !f.stance[k] {
                *slot = None;
                continue;
            }
            let p = f.hooves[k];
            let start = *slot.get_or_insert(p);
            let d = DVec3::new(p.x - start.x, 0.0, p.z - start.z).length();
            max = max.max(d);
            by_limb[k] = by_limb[k].max(d);
            sum += d;
            n += 1;
            lift = lift.max(p.y.abs());
        }
    }
    FootSlip {
        max_mm: max * 1e3,
        mean_mm: if n > 0 { sum / n as f64 * 1e3 } else { 0.0 },
        max_lift_mm: lift * 1e3,
        fore_max_mm: by_limb[1].max(by_limb[3]) * 1e3,
        hind_max_mm: by_limb[0].max(by_limb[2]) * 1e3,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> &'static Canonical {
        crate::glb::test_canonical()
    }

    #[test]
    fn the_canonical_walks_with_its_hooves_held_and_the_loop_closed() {
        let m = model();
        let walk = Walk::new(m).unwrap();
        assert!((1.1..=1.2).contains(&walk.stride_s), "{}", walk.stride_s);
        let frames = walk.frames(m, 2, 30.0);
        let per = walk.frames_per_stride(30.0);
        assert_eq!(frames.len(), 2 * per + 1);
        let slip = foot_slip(&frames);
        assert!(slip.max_mm < 30.0 && slip.mean_mm < 8.0, "{slip:?}");
        for f in &frames {
            let down = f.stance.iter().filter(|s| **s).count();
            assert!(
                (2..=3).contains(&down),
                "{} feet down at {} s",
                down,
                f.time
            );
        }
        // One stride later the pose repeats, one stride further on.
        let (a, b) = (&frames[0], &frames[per]);
        let stride = b.pose.body.translation - a.pose.body.translation;
        assert!(
            stride.z > 0.5 && stride.x.abs() < 1e-6 && stride.y.abs() < 1e-6,
            "{stride}"
        );
        for (p, q) in a.pose.rotations.iter().zip(&b.pose.rotations) {
            assert!(p.dot(*q).abs() > 1.0 - 1e-9);
        }
        // The swinging forefoot clears the ground.
        let lf = Limb::ALL.iter().position(|l| *l == Limb::LeftFore).unwrap();
        let top = frames.iter().map(|f| f.hooves[lf].y).fold(0.0, f64::max);
        assert!(top > 0.08, "left fore lifts only {top} m");
    }

    #[test]
    fn a_swinging_leg_passes_the_planted_one_without_touching_it() {
        // Bones from the cannon down, per side and pair, in every frame of a stride: a
        // hoof that drifts across its lane (the pelvis dropping on the swinging side) puts
        // one pastern through the other, and the skin over both tears.
        let m = model();
        let walk = Walk::new(m).unwrap();
        let lower = |side: &str, fore: bool| -> Vec<usize> {
            m.bones
                .iter()
                .enumerate()
                .filter(|(_, b)| {
                    b.name.starts_with(side)
                        && b.name.contains(if fore { "fore" } else { "hind" })
                        && ["cannon", "p1", "p2", "p3"]
                            .iter()
                            .any(|n| b.name.contains(n))
                })
                .map(|(i, _)| i)
                .collect()
        };
        let mut closest = f64::INFINITY;
        for f in walk.frames(m, 1, 15.0) {
            let meshes = m.bone_meshes_at(&f.pose.world(m));
            for fore in [true, false] {
                let points = |side| -> Vec<DVec3> {
                    lower(side, fore)
                        .iter()
                        .flat_map(|&i| meshes[i].positions.iter().copied())
                        .collect()
                };
                let (l, r) = (points("l_"), points("r_"));
                assert!(!l.is_empty() && !r.is_empty());
                for p in &l {
                    for q in &r {
                        closest = closest.min(p.distance(*q));
                    }
                }
            }
        }
        assert!(closest > 0.02, "lower legs {:.1} mm apart", closest * 1e3);
    }
}
