//! Postures for synthetic targets: a live horse turns its head, lowers its neck, rests a
//! hind leg and steps while it is measured, and scale models are sculpted mid-stride.
//! A posture is a list of joint turns on the segment hierarchy, named (`head-left`,
//! `resting-hind`, `walk:0.3`, …), random, or typed as `segment:axis=degrees,…`.

use crate::anim::pose::Pose;
use crate::model::Canonical;
use glam::DVec3;

/// The direction a joint turns about, taken in the segment's rest frame as world axes
/// (the canonical stands along +Z, +Y up, +X to its left).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TurnAxis {
    /// About world X: positive lowers what is ahead (a head down), swings a leg back.
    Flex,
    /// About world Y: positive turns what is ahead to the left (+X).
    Yaw,
    /// About world Z: positive raises the left side.
    Roll,
}

impl TurnAxis {
    /// The world axis.
    pub fn vector(self) -> DVec3 {
        match self {
            TurnAxis::Flex => DVec3::X,
            TurnAxis::Yaw => DVec3::Y,
            TurnAxis::Roll => DVec3::Z,
        }
    }

    fn parse(s: &str) -> Option<TurnAxis> {
        match s {
            "flex" => Some(TurnAxis::Flex),
            "yaw" => Some(TurnAxis::Yaw),
            "roll" => Some(TurnAxis::Roll),
            _ => None,
        }
    }
}

/// One joint turn: `segment` turned about its joint.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct JointTurn {
    /// The segment turned (its subtree follows).
    pub segment: String,
    /// About which axis.
    pub axis: TurnAxis,
    /// How far, degrees.
    pub degrees: f64,
}

/// A posture: joint turns, and for a walk frame the stride phase.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Posture {
    /// Its name as given (`head-left`, `random`, `walk:0.3`, or the typed list).
    pub name: String,
    /// The turns, applied in order.
    pub turns: Vec<JointTurn>,
    /// For a walk frame: the phase of the stride, 0 to 1 (0 = left hind contact).
    pub walk_phase: Option<f64>,
}

/// The named postures [`Posture::named`] knows.
pub const NAMES: [&str; 12] = [
    "head-left",
    "head-right",
    "head-up",
    "head-down",
    "grazing",
    "fore-forward",
    "fore-back",
    "resting-hind",
    "weight-shift",
    "barn",
    "knee-flexed",
    "hock-flexed",
];

/// The largest turn, degrees, that a joint of this segment takes here: beyond it a
/// typed posture is refused (a horse's carpus and fetlocks flex far; its spine does not).
pub fn joint_range(segment: &str) -> f64 {
    let bare = segment
        .strip_prefix("l_")
        .or_else(|| segment.strip_prefix("r_"))
        .unwrap_or(segment);
    match bare {
        "carpus" | "fore_cannon" | "hind_cannon" | "fore_p1" | "hind_p1" | "fore_p2"
        | "hind_p2" | "fore_p3" | "hind_p3" | "radius" | "tibia" | "tarsus" => 100.0,
        "skull" | "mandible" | "humerus" | "femur" | "scapula" | "patella" => 60.0,
        "c1" | "c2" | "c3" | "c4" | "c5" | "c6" | "c7" => 40.0,
        _ => 15.0,
    }
}

fn turn(segment: &str, axis: TurnAxis, degrees: f64) -> JointTurn {
    JointTurn {
        segment: segment.to_string(),
        axis,
        degrees,
    }
}

/// A head turned `deg` degrees to the left (negative: right), spread over the atlas, the
/// axis and the skull as a horse turns it.
fn head_yaw(deg: f64) -> Vec<JointTurn> {
    [
        ("c4", 0.1),
        ("c3", 0.15),
        ("c2", 0.2),
        ("c1", 0.3),
        ("skull", 0.25),
    ]
    .iter()
    .map(|(s, f)| turn(s, TurnAxis::Yaw, deg * f))
    .collect()
}

/// The neck carried `deg` degrees lower (negative: higher) from its base, and the poll
/// flexed by `poll` degrees.
fn neck_carriage(deg: f64, poll: f64) -> Vec<JointTurn> {
    let mut v: Vec<JointTurn> = [("c7", 0.45), ("c6", 0.25), ("c5", 0.15), ("c4", 0.15)]
        .iter()
        .map(|(s, f)| turn(s, TurnAxis::Flex, deg * f))
        .collect();
    v.push(turn("skull", TurnAxis::Flex, poll));
    v
}

/// The left fore swung `deg` degrees forward (negative: back), most of it at the shoulder.
fn fore_swing(side: &str, deg: f64) -> Vec<JointTurn> {
    vec![
        turn(&format!("{side}scapula"), TurnAxis::Flex, -0.25 * deg),
        turn(&format!("{side}humerus"), TurnAxis::Flex, -0.45 * deg),
        turn(&format!("{side}radius"), TurnAxis::Flex, -0.3 * deg),
    ]
}

/// A resting hind: the hip on that side dropped, stifle, hock and fetlock flexed, the toe
/// tipped on the ground.
fn resting_hind(side: &str, k: f64) -> Vec<JointTurn> {
    let drop = if side == "r_" { 1.0 } else { -1.0 };
    vec![
        turn("l6", TurnAxis::Roll, 3.0 * drop * k),
        turn(&format!("{side}femur"), TurnAxis::Flex, -8.0 * k),
        turn(&format!("{side}tibia"), TurnAxis::Flex, 14.0 * k),
        turn(&format!("{side}tarsus"), TurnAxis::Flex, -18.0 * k),
        turn(&format!("{side}hind_p1"), TurnAxis::Flex, 25.0 * k),
        turn(&format!("{side}hind_p3"), TurnAxis::Flex, -10.0 * k),
    ]
}

impl Posture {
    /// The standing posture of the canonical (no turn).
    pub fn standing() -> Posture {
        Posture {
            name: "standing".into(),
            turns: Vec::new(),
            walk_phase: None,
        }
    }

    /// A named posture ([`NAMES`]), `walk:PHASE` (a frame of the walk, phase 0 to 1), or a
    /// typed list `segment:flex|yaw|roll=degrees,…` checked against [`joint_range`].
    pub fn named(name: &str, model: &Canonical) -> Result<Posture, String> {
        let turns = match name {
            "standing" => Vec::new(),
            "head-left" => head_yaw(35.0),
            "head-right" => head_yaw(-35.0),
            "head-up" => neck_carriage(-25.0, -10.0),
            "head-down" => neck_carriage(20.0, 15.0),
            "grazing" => {
                let mut v = neck_carriage(45.0, 20.0);
                v.extend(fore_swing("l_", 12.0));
                v
            }
            "fore-forward" => fore_swing("l_", 30.0),
            "fore-back" => fore_swing("l_", -25.0),
            "resting-hind" => resting_hind("r_", 1.0),
            "weight-shift" => vec![
                turn("l6", TurnAxis::Roll, 2.5),
                turn("l_femur", TurnAxis::Roll, -2.5),
                turn("r_femur", TurnAxis::Roll, -2.5),
                turn("l_scapula", TurnAxis::Roll, -2.5),
                turn("r_scapula", TurnAxis::Roll, -2.5),
            ],
            // The combination of reference issue: head 35° left about the atlas and 15°
            // down, the left fore 25° forward at the elbow, the right hind 20° at the hock.
            "barn" => vec![
                turn("skull", TurnAxis::Yaw, 35.0),
                turn("skull", TurnAxis::Flex, 15.0),
                turn("l_radius", TurnAxis::Flex, -25.0),
                turn("r_tarsus", TurnAxis::Flex, -20.0),
            ],
            // The carpus flexed 90° as a horse flexes it: 60° at the antebrachiocarpal
            // joint, 30° at the middle carpal.
            "knee-flexed" => {
                let share = crate::morph::limbs::MIDDLE_CARPAL_SHARE;
                vec![
                    turn("l_carpus", TurnAxis::Flex, -90.0 / (1.0 + share)),
                    turn(
                        "l_fore_cannon",
                        TurnAxis::Flex,
                        -90.0 * share / (1.0 + share),
                    ),
                ]
            }
            "hock-flexed" => vec![
                turn("r_tibia", TurnAxis::Flex, 20.0),
                turn("r_tarsus", TurnAxis::Flex, -70.0),
            ],
            _ => {
                if let Some(phase) = name.strip_prefix("walk:") {
                    let f: f64 = phase
                        .parse()
                        .map_err(|_| format!("`{name}`: the walk phase must be a number"))?;
                    if !(0.0..=1.0).contains(&f) {
                        return Err(format!("`{name}`: the walk phase must be from 0 to 1"));
                    }
                    crate::anim::walk::Walk::new(model).map_err(|e| format!("`{name}`: {e}"))?;
                    return Ok(Posture {
                        name: name.into(),
                        turns: Vec::new(),
                        walk_phase: Some(f),
                    });
                }
                if name.contains('=') {
                    return Self::typed(name, model);
                }
                return Err(format!(
                    "unknown posture `{name}`; expected one of {}, walk:PHASE, random, or \
                     segment:flex|yaw|roll=degrees,…",
                    NAMES.join(", ")
                ));
            }
        };
        Ok(Posture {
            name: name.into(),
            turns,
            walk_phase: None,
        })
    }

    fn typed(list: &str, model: &Canonical) -> Result<Posture, String> {
        let mut turns = Vec::new();
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (lhs, deg) = item
                .split_once('=')
                .ok_or_else(|| format!("`{item}`: expected segment:axis=degrees"))?;
            let (seg, axis) = lhs
                .split_once(':')
                .ok_or_else(|| format!("`{item}`: expected segment:axis=degrees"))?;
            let axis = TurnAxis::parse(axis)
                .ok_or_else(|| format!("`{item}`: the axis must be flex, yaw or roll"))?;
            if model.segment(seg).is_none() {
                return Err(format!("`{item}`: no segment named `{seg}`"));
            }
            let degrees: f64 = deg
                .parse()
                .ok()
                .filter(|d: &f64| d.is_finite())
                .ok_or_else(|| format!("`{item}`: `{deg}` is not a number of degrees"))?;
            let range = joint_range(seg);
            if degrees.abs() > range {
                return Err(format!(
                    "`{item}`: {degrees}° is beyond the {range}° this joint turns"
                ));
            }
            turns.push(turn(seg, axis, degrees));
        }
        if turns.is_empty() {
            return Err("an empty posture: give segment:axis=degrees".into());
        }
        Ok(Posture {
            name: list.into(),
            turns,
            walk_phase: None,
        })
    }

    /// A random posture: each of the named kinds of change with a random size, some
    /// left out.
    pub fn random(rng: &mut super::Rng) -> Posture {
        let mut turns = Vec::new();
        let chance = |rng: &mut super::Rng| rng.uniform(0.0, 1.0) < 0.6;
        if chance(rng) {
            turns.extend(head_yaw(rng.uniform(-45.0, 45.0)));
        }
        if chance(rng) {
            turns.extend(neck_carriage(
                rng.uniform(-25.0, 25.0),
                rng.uniform(-10.0, 15.0),
            ));
        }
        if chance(rng) {
            let side = if rng.uniform(0.0, 1.0) < 0.5 {
                "l_"
            } else {
                "r_"
            };
            turns.extend(fore_swing(side, rng.uniform(-30.0, 30.0)));
        }
        if chance(rng) {
            let side = if rng.uniform(0.0, 1.0) < 0.5 {
                "l_"
            } else {
                "r_"
            };
            turns.extend(resting_hind(side, rng.uniform(0.3, 1.0)));
        }
        if chance(rng) {
            let k = rng.uniform(-2.5, 2.5);
            turns.push(turn("l6", TurnAxis::Roll, k));
            for s in ["l_femur", "r_femur", "l_scapula", "r_scapula"] {
                turns.push(turn(s, TurnAxis::Roll, -k));
            }
        }
        Posture {
            name: "random".into(),
            turns,
            walk_phase: None,
        }
    }

    /// The pose of `model` this posture gives (segments it names that the model does
    /// not have are skipped).
    pub fn pose(&self, model: &Canonical) -> Pose {
        // `named` checked that a walk frame's model can walk.
        let walk = self
            .walk_phase
            .and_then(|f| Some((f, crate::anim::walk::Walk::new(model).ok()?)));
        let mut pose = match walk {
            Some((f, w)) => w.joint_pose(model, f * w.stride_s),
            None => Pose::rest(model),
        };
        for t in &self.turns {
            if let Some(s) = model.segment(&t.segment) {
                pose.turn(model, s, t.axis.vector(), t.degrees.to_radians());
            }
        }
        pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_named_posture_resolves_and_bad_ones_say_why() {
        let m = crate::glb::test_canonical();
        for n in NAMES {
            let p = Posture::named(n, m).unwrap();
            for t in &p.turns {
                assert!(m.segment(&t.segment).is_some(), "{n}: {}", t.segment);
            }
        }
        assert!(Posture::named("walk:0.4", m).unwrap().walk_phase.is_some());
        let e = Posture::named("cartwheel", m).unwrap_err();
        assert!(e.contains("head-left"), "{e}");
        let e = Posture::named("skull:yaw=95", m).unwrap_err();
        assert!(e.contains("beyond"), "{e}");
        let e = Posture::named("wing:yaw=5", m).unwrap_err();
        assert!(e.contains("no segment"), "{e}");
        assert!(Posture::named("walk:1.5", m).is_err());
        let p = Posture::named("skull:yaw=30, l_radius:flex=-20", m).unwrap();
        assert_eq!(p.turns.len(), 2);
    }

    #[test]
    fn a_head_turned_left_moves_the_muzzle_to_the_left() {
        let m = crate::glb::test_canonical();
        let p = Posture::named("head-left", m).unwrap().pose(m);
        let w = p.world(m);
        let skull = m.segment("skull").unwrap();
        let tip = |f: &glam::DAffine3| f.transform_point3(m.segments[skull].tip);
        let rest = m.rest_transforms();
        assert!(tip(&w[skull]).x > tip(&rest[skull]).x + 0.2);
    }
}
