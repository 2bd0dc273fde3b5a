//! A horse's weight, two ways: the model's volume times the body's density, and the girth
//! and length formula owners and vets use with a weight tape. Heart girth is the number
//! the second rests on, squared: a 7 % girth error is a 14 % weight error, which is why
//! the tape morph fits the skin to the girth entered ([`crate::morph::sheet_fit`]).

use crate::geometry::TriMesh;
use serde::{Deserialize, Serialize};

/// Whole-body density of a horse, kg/m³: 0.95 g/cm³ from three frozen Thoroughbreds cut
/// into 20 segments (reference/horse-anatomy.md §2.4, \[S\]; the trunk 0.90, every other
/// segment above 1.0).
pub const DENSITY_KG_M3: f64 = 950.0;

/// The divisor of the girth and length formula with both in centimetres: weight (kg) =
/// girth² × length / 11 880 (Carroll and Huntington 1988; horse-anatomy.md §3, "Weight
/// from tape", \[S\]). Its authors and later evaluations (Górniak et al. 2020, 299 horses of
/// five breeds) put it within about 5-10 % on riding horses; it underestimates drafts.
pub const FORMULA_DIVISOR_CM3_PER_KG: f64 = 11_880.0;

/// The shortest body (point of shoulder to point of buttock, metres) weighed: the body
/// length's plausible minimum for a live horse ([`crate::input::PLAUSIBLE_RANGES`]); a
/// shorter one is a scale model, whose weight at a horse's density says nothing.
pub const MIN_BODY_LENGTH_M: f64 = 0.6;

/// The two weight estimates of one horse.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightEstimate {
    /// The skin's enclosed volume, m³.
    pub volume_m3: f64,
    /// That volume times [`DENSITY_KG_M3`], kg.
    pub from_volume_kg: f64,
    /// The heart girth and body length the formula took, metres (entered where the sheet
    /// has them, else measured on the skin).
    pub girth_m: f64,
    /// See `girth_m`.
    pub length_m: f64,
    /// girth² × length / 11 880 (centimetres), kg.
    pub from_formula_kg: f64,
    /// (volume estimate − formula estimate) / formula estimate, percent.
    pub difference_pct: f64,
}

/// The weight of the horse whose skin is `skin` from its volume, and from `girth_m` and
/// `length_m` by the formula. `None` for a skin that encloses nothing (or is wound inside
/// out), a girth that is not positive, or a body shorter than [`MIN_BODY_LENGTH_M`].
pub fn estimate(skin: &TriMesh, girth_m: f64, length_m: f64) -> Option<WeightEstimate> {
    let volume = skin.volume();
    if !(volume.is_finite() && volume > 0.0 && girth_m > 0.0 && length_m >= MIN_BODY_LENGTH_M) {
        return None;
    }
    let from_volume = volume * DENSITY_KG_M3;
    let from_formula = formula_kg(girth_m, length_m);
    Some(WeightEstimate {
        volume_m3: volume,
        from_volume_kg: from_volume,
        girth_m,
        length_m,
        from_formula_kg: from_formula,
        difference_pct: 100.0 * (from_volume - from_formula) / from_formula,
    })
}

/// The girth and length formula: metres in, kilograms out.
pub fn formula_kg(girth_m: f64, length_m: f64) -> f64 {
    let (g, l) = (girth_m * 100.0, length_m * 100.0);
    g * g * l / FORMULA_DIVISOR_CM3_PER_KG
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_formula_gives_the_reference_ponys_and_riding_horses_weights() {
        // horse-anatomy.md §2.6: 135² × 110 / 11880 ≈ 169 kg; 192² × 165 / 11880 = 512 kg.
        assert!((formula_kg(1.35, 1.10) - 168.75).abs() < 0.01);
        assert!((formula_kg(1.92, 1.65) - 512.0).abs() < 0.01);
    }

    #[test]
    fn a_ball_weighs_its_volume_times_the_density() {
        let r = 0.62;
        let ball =
            crate::geometry::shapes::ellipsoid(glam::DVec3::ZERO, glam::DVec3::splat(r), 96, 48);
        let w = estimate(&ball, 1.0, 1.0).expect("closed");
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        assert!(
            (w.volume_m3 / exact - 1.0).abs() < 0.005,
            "{} vs {exact}",
            w.volume_m3
        );
        assert!((w.from_volume_kg - w.volume_m3 * DENSITY_KG_M3).abs() < 1e-9);
        assert!(estimate(&ball, 0.0, 1.0).is_none());
        // A 1:9 scale model's body is not weighed.
        assert!(estimate(&ball, 1.0, 0.186).is_none());
        assert!(estimate(&TriMesh::default(), 1.0, 1.0).is_none());
    }
}
