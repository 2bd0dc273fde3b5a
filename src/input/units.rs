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
