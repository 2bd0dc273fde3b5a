//! The length units an operator may type in a marker or tape sheet (design.md: mm, cm, m or
//! inches), and their conversion to metres, which is all canter uses inside.

use std::fmt;
use std::str::FromStr;

/// A length unit named in a sheet's `unit` column.
///
/// # Example
/// ```
/// use canter::input::Unit;
/// let u: Unit = "cm".parse().unwrap();
/// assert_eq!(u, Unit::Cm);
/// assert_eq!(u.to_metres(192.0), 1.92);
/// assert_eq!(Unit::In.metres(), 0.0254);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// International inches (exactly 25.4 mm).
    In,
}

impl Unit {
    /// Every unit, in the order error messages list them.
    pub const ALL: [Unit; 4] = [Unit::Mm, Unit::Cm, Unit::M, Unit::In];

    /// Metres in one of this unit.
    pub fn metres(self) -> f64 {
        match self {
            Unit::Mm => 0.001,
            Unit::Cm => 0.01,
            Unit::M => 1.0,
            Unit::In => 0.0254,
        }
    }

    /// The name as typed in a sheet: `mm`, `cm`, `m` or `in`.
    pub fn name(self) -> &'static str {
        match self {
            Unit::Mm => "mm",
            Unit::Cm => "cm",
            Unit::M => "m",
            Unit::In => "in",
        }
    }

    /// Converts `v` in this unit to metres.
    pub fn to_metres(self, v: f64) -> f64 {
        // Divide by the exact inverse for the metric units so that, e.g., 192 cm is exactly
        // 1.92 m rather than 1.9200000000000002 m.
        match self {
            Unit::Mm => v / 1000.0,
            Unit::Cm => v / 100.0,
            Unit::M => v,
            Unit::In => v * 0.0254,
        }
    }

    /// Converts `m` metres to this unit.
    pub fn from_metres(self, m: f64) -> f64 {
        match self {
            Unit::Mm => m * 1000.0,
            Unit::Cm => m * 100.0,
            Unit::M => m,
            Unit::In => m / 0.0254,
        }
    }
}

impl Unit {
    /// `m` metres in this unit as the shortest decimal that reads back to exactly `m`
    /// ([`Unit::to_metres`]): 1.1 m is `110` cm, not `110.00000000000001`. Every value
    /// typed in this unit has one; a computed value that has none (1/3 m in cm) is written
    /// as the unit's nearest float, which reads back within a bit or two.
    pub fn format_metres(self, m: f64) -> String {
        let v = self.from_metres(m);
        if !v.is_finite() {
            return format!("{v}");
        }
        let back = |s: &str| s.parse::<f64>().is_ok_and(|x| self.to_metres(x) == m);
        for digits in 0..=17 {
            let s = format!("{v:.digits$}");
            if back(&s) {
                return s;
            }
        }
        // The conversion rounds: a neighbouring float of the unit may be the one that
        // reads back (1/3 m is no decimal of cm divided by 100, but a float next to it is).
        let (mut up, mut down) = (v, v);
        for _ in 0..8 {
            (up, down) = (up.next_up(), down.next_down());
            for w in [up, down] {
                let s = format!("{w}");
                if back(&s) {
                    return s;
                }
            }
        }
        format!("{v}")
    }
}

/// A set of [`Unit`]s, one bit each (small enough to travel inside an error).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UnitSet(u8);

impl UnitSet {
    /// The units in the set, in [`Unit::ALL`] order.
    pub fn iter(self) -> impl Iterator<Item = Unit> {
        Unit::ALL
            .into_iter()
            .enumerate()
            .filter(move |(i, _)| self.0 & (1 << i) != 0)
            .map(|(_, u)| u)
    }
}

impl FromIterator<Unit> for UnitSet {
    fn from_iter<I: IntoIterator<Item = Unit>>(units: I) -> Self {
        UnitSet(units.into_iter().fold(0, |bits, u| {
            bits | Unit::ALL.iter().position(|a| *a == u).map_or(0, |i| 1 << i)
        }))
    }
}

/// Metres in one hand (4 inches), the unit of horses' heights in Britain, Ireland, the
/// USA and Australia.
pub const HAND_M: f64 = 0.1016;

/// Whether `unit` names hands (`hh`, any case).
pub fn is_hands(unit: &str) -> bool {
    unit.trim().eq_ignore_ascii_case("hh")
}

/// A height typed in hands, in metres: `14.2` hh is 14 hands 2 inches (the digit after
/// the point counts inches, 0 to 3), 1.4732 m.
///
/// # Errors
/// A value that is not positive, or whose digits after the point are not one inch count
/// of 0 to 3 (`14.4`, `14.25`), with what hands mean.
pub fn hands_to_metres(v: f64) -> Result<f64, String> {
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("{v} hh is not a height"));
    }
    let hands = v.floor();
    let tenths = (v - hands) * 10.0;
    let inches = tenths.round();
    if (tenths - inches).abs() > 1e-6 || inches > 3.0 {
        return Err(format!(
            "{v} hh: the digit after the point counts inches, 0 to 3 (14.2 hh is 14 hands 2 inches; a hand is 4 in)"
        ));
    }
    Ok(hands * HAND_M + inches * 0.0254)
}

impl fmt::Display for Unit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A unit name that is not one of mm, cm, m or in.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a unit; expected mm, cm, m or in{hint}", hint = unit_hint(.0))]
pub struct UnknownUnit(pub String);

impl FromStr for Unit {
    type Err = UnknownUnit;

    /// Parses `mm`, `cm`, `m` or `in`, ignoring case and surrounding blanks. Spelled-out
    /// names (`inches`, `metres`) are refused with a hint: a sheet states its units in one
    /// short form so that every tool reading it agrees.
    fn from_str(s: &str) -> Result<Self, UnknownUnit> {
        let t = s.trim();
        Unit::ALL
            .into_iter()
            .find(|u| u.name().eq_ignore_ascii_case(t))
            .ok_or_else(|| UnknownUnit(t.to_string()))
    }
}

/// A suggestion for a unit typed in a long or unusual form (` (did you mean `in`?)`), or
/// nothing.
pub(crate) fn unit_hint(typed: &str) -> String {
    let t = typed.trim().to_ascii_lowercase();
    let t = t.trim_end_matches('.');
    let meant = match t {
        "inch" | "inches" | "\"" | "''" | "ins" => "in",
        "hands" | "hand" | "h" | "hh" => {
            return " (did you mean `hh`, hands? for heights on a tape sheet only)".to_string();
        }
        "metre" | "metres" | "meter" | "meters" | "mtr" | "mt" => "m",
        "centimetre" | "centimetres" | "centimeter" | "centimeters" | "cms" => "cm",
        "millimetre" | "millimetres" | "millimeter" | "millimeters" | "mms" => "mm",
        _ => return String::new(),
    };
    format!(" (did you mean `{meant}`?)")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_to_their_unit_in_any_case() {
        for u in Unit::ALL {
            assert_eq!(u.name().parse::<Unit>(), Ok(u));
            assert_eq!(u.name().to_uppercase().parse::<Unit>(), Ok(u));
            assert_eq!(format!(" {u} ").parse::<Unit>(), Ok(u));
        }
    }

    #[test]
    fn conversions_are_exact_where_the_decimal_is() {
        assert_eq!(Unit::Mm.to_metres(1920.0), 1.92);
        assert_eq!(Unit::Cm.to_metres(192.0), 1.92);
        assert_eq!(Unit::M.to_metres(1.92), 1.92);
        assert_eq!(Unit::In.to_metres(100.0), 2.54);
        assert_eq!(Unit::Cm.from_metres(1.92), 192.0);
        for u in Unit::ALL {
            let back = u.to_metres(u.from_metres(1.234_567));
            assert!((back - 1.234_567).abs() < 1e-15, "{u}");
            assert!((u.to_metres(1.0) - u.metres()).abs() < 1e-18, "{u}");
        }
    }

    #[test]
    fn written_values_are_the_shortest_decimal_that_reads_back() {
        assert_eq!(Unit::Cm.format_metres(1.1), "110");
        assert_eq!(Unit::Cm.format_metres(1.025), "102.5");
        assert_eq!(Unit::Mm.format_metres(0.3), "300");
        assert_eq!(Unit::In.format_metres(1.0287), "40.5");
        // What an operator typed reads back exactly, in every unit.
        for typed in ["110", "102.5", "14.25", "0.3", "1234.5678"] {
            let x: f64 = typed.parse().unwrap();
            for u in Unit::ALL {
                let m = u.to_metres(x);
                let s = u.format_metres(m);
                assert_eq!(u.to_metres(s.parse().unwrap()), m, "{u} {typed} -> {s}");
            }
        }
        // Any other value reads back to the last bit or two (1/3 m is no float of cm
        // divided by 100).
        for m in [1.0 / 3.0, 2.0f64.sqrt(), 1e-7, 0.1016 * 14.5] {
            for u in Unit::ALL {
                let s = u.format_metres(m);
                let back = u.to_metres(s.parse().unwrap());
                assert!((back - m).abs() <= 4.0 * f64::EPSILON * m, "{u} {s}");
            }
        }
    }

    #[test]
    fn hands_count_inches_after_the_point() {
        assert!((hands_to_metres(14.2).unwrap() - 58.0 * 0.0254).abs() < 1e-12);
        assert!((hands_to_metres(16.0).unwrap() - 1.6256).abs() < 1e-12);
        assert!((hands_to_metres(10.3).unwrap() - 43.0 * 0.0254).abs() < 1e-12);
        assert!(hands_to_metres(14.4).unwrap_err().contains("0 to 3"));
        assert!(hands_to_metres(14.25).is_err());
        assert!(hands_to_metres(-1.0).is_err());
        assert!(is_hands(" HH ") && !is_hands("h"));
    }

    #[test]
    fn unknown_units_list_the_valid_ones_and_hint_long_forms() {
        let e = "km".parse::<Unit>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "`km` is not a unit; expected mm, cm, m or in"
        );
        let e = "inches".parse::<Unit>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "`inches` is not a unit; expected mm, cm, m or in (did you mean `in`?)"
        );
        assert_eq!(unit_hint("Metres"), " (did you mean `m`?)");
        assert!("".parse::<Unit>().is_err());
    }
}
