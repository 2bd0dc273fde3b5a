//! The morph rules of a creature (canonical/horse/morph.toml): which markers carry each
//! joint centre (§3.2) and which measurements scale which bones, muscles and tissue along
//! which axis (§3.3, §3.4). They live in the spec, not in code, and travel in the GLB.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// morph.toml.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MorphRules {
    /// Joint-centre rules: segment name (paired segments unprefixed) to the markers whose
    /// frame carries its joint (at least three; left ids for a paired segment, the right
    /// side uses the `r_` twins). The canonical offset of the joint from those markers is
    /// carried over by their least-squares similarity, so "the shoulder centre about 5 cm
    /// medial to the point of shoulder" scales with the animal.
    #[serde(default)]
    pub joints: BTreeMap<String, Vec<String>>,
    /// Segments that end at a marker (the skull at the muzzle, the hooves at the toes): the
    /// segment turns toward and stretches to that marker, as others do to their child.
    #[serde(default)]
    pub tips: BTreeMap<String, String>,
    /// Conformational scale rules.
    #[serde(default)]
    pub scale: Vec<ScaleRule>,
}

/// One conformational scale value (§3.3): a measured dimension, its ratio to the
/// canonical's net of the scale the hierarchy already applied, and the parts and axis it
/// scales.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScaleRule {
    /// Name, for reports.
    pub name: String,
    /// The two markers whose distance is the dimension (marker input).
    pub markers: [String; 2],
    /// The direction scaled, world frame of the rest pose (e.g. [1, 0, 0] for width).
    pub axis: [f64; 3],
    /// Segments whose bones are scaled: names, or prefixes ending in `*` (`rib*`).
    #[serde(default)]
    pub segments: Vec<String>,
    /// Tissue ellipsoids scaled (names or prefixes with `*`; `l_`/`r_` are matched too).
    #[serde(default)]
    pub tissues: Vec<String>,
    /// Muscles whose slices are scaled, as `name` (every slice) or `name@from..to` (the
    /// slices between those fractions of the muscle fully, fading linearly over 0.2 outside).
    #[serde(default)]
    pub muscles: Vec<String>,
}

/// Whether `name` matches `pattern` (exact, or a prefix when the pattern ends in `*`),
/// ignoring an `l_`/`r_` side prefix on the name.
pub fn matches(pattern: &str, name: &str) -> bool {
    let bare = name
        .strip_prefix("l_")
        .or_else(|| name.strip_prefix("r_"))
        .unwrap_or(name);
    let hit = |n: &str| match pattern.strip_suffix('*') {
        Some(prefix) => n.starts_with(prefix),
        None => n == pattern,
    };
    hit(name) || hit(bare)
}

/// The weight of a `name@from..to` muscle entry at slice fraction `f` (1 for a bare name).
pub fn muscle_weight(entry: &str, muscle: &str, f: f64) -> f64 {
    let (name, range) = match entry.split_once('@') {
        Some((n, r)) => (n, Some(r)),
        None => (entry, None),
    };
    if !matches(name, muscle) {
        return 0.0;
    }
    let Some(range) = range else { return 1.0 };
    let Some((a, b)) = range.split_once("..") else {
        return 1.0;
    };
    let (a, b) = (
        a.trim().parse::<f64>().unwrap_or(0.0),
        b.trim().parse::<f64>().unwrap_or(1.0),
    );
    const FADE: f64 = 0.2;
    if f < a {
        (1.0 - (a - f) / FADE).max(0.0)
    } else if f > b {
        (1.0 - (f - b) / FADE).max(0.0)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_and_ranges() {
        assert!(matches("rib*", "l_rib12"));
        assert!(matches("barrel", "barrel"));
        assert!(matches("jowl", "r_jowl"));
        assert!(!matches("rib", "l_rib12"));
        assert_eq!(muscle_weight("splenius", "l_splenius", 0.3), 1.0);
        assert_eq!(muscle_weight("splenius@0..0.5", "l_splenius", 0.3), 1.0);
        assert!((muscle_weight("splenius@0..0.5", "l_splenius", 0.6) - 0.5).abs() < 1e-12);
        assert_eq!(muscle_weight("splenius@0..0.5", "l_splenius", 0.9), 0.0);
        assert_eq!(muscle_weight("gluteus_medius", "l_splenius", 0.1), 0.0);
    }
}
