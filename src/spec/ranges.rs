//! The range every number of a spec must lie in, checked on the TOML text before anything is
//! built, so one edited value gets an error naming its file, line and field instead of a
//! panic, an allocation abort or an hour-long build (docs/canonical.md lists the ranges).

use super::{SpecError, SpecLocation};
use std::path::Path;
use toml::de::{DeTable, DeValue};

/// One documented range: a field of a file, its inclusive bounds, and what it is in.
struct Range {
    file: &'static str,
    field: &'static str,
    lo: f64,
    hi: f64,
    unit: &'static str,
}

const fn r(file: &'static str, field: &'static str, lo: f64, hi: f64, unit: &'static str) -> Range {
    Range {
        file,
        field,
        lo,
        hi,
        unit,
    }
}

/// Positions anywhere in a creature's world: a horse fits in a 10 m box about its origin.
pub const MAX_COORDINATE_M: f64 = 10.0;

/// Sizes (radii, widths, thicknesses): no part of a creature is larger than this.
pub const MAX_SIZE_M: f64 = 3.0;

/// Fields with a range of their own; `*` matches a field in any file. Positions are held
/// to [`MAX_COORDINATE_M`], any other number to [`OTHER`].
const RANGES: &[Range] = &[
    r("creature.toml", "cell", 0.004, 0.1, "m"),
    r("creature.toml", "blend", 0.0, 0.2, "m"),
    r("creature.toml", "zone_blend", 0.0, 0.2, "m"),
    r("creature.toml", "relax_passes", 0.0, 100.0, "passes"),
    r("creature.toml", "bone_inflate", 0.0, 0.1, "m"),
    r("creature.toml", "muscle_inflate", 0.0, 0.1, "m"),
    r("creature.toml", "tissue_inflate", 0.0, 0.1, "m"),
    r("creature.toml", "bone_depth", 0.0, 0.5, "m"),
    r("creature.toml", "muscle_depth", 0.0, 0.5, "m"),
    r("creature.toml", "tissue_depth", 0.0, 0.5, "m"),
    r("creature.toml", "min_cos", 0.0, 1.0, ""),
    r("creature.toml", "spacing", 0.001, 0.5, "m"),
    r("muscles.toml", "slices", 3.0, 64.0, "slices"),
    r("muscles.toml", "slice", 0.0, 64.0, ""),
    r("muscles.toml", "thickness", 0.0, MAX_SIZE_M, "m"),
    r("muscles.toml", "width", 0.0, MAX_SIZE_M, "m"),
    r("*", "radii", 0.0, MAX_SIZE_M, "m"),
    r("*", "radius", 0.0, MAX_SIZE_M, "m"),
    r("*", "ends", 0.0, MAX_SIZE_M, "m"),
    r("*", "shaft", 0.0, MAX_SIZE_M, "m"),
    r("*", "half_width", 0.0, MAX_SIZE_M, "m"),
    r("*", "inflate", 0.0, 0.1, "m"),
    r("*", "rotate", -360.0, 360.0, "degrees"),
    r("*", "spine_tilt", -360.0, 360.0, "degrees"),
];

/// Fields that hold a point of the creature's world, metres.
const POSITIONS: &[&str] = &["at", "center", "joint", "tip", "path", "points"];

/// Bound of any number no range names (curve keys, indices, factors): generous, but it
/// keeps every count and loop of the build finite.
const OTHER: f64 = 1000.0;

/// Checks every number in `text` (the spec file `file` of `dir`) against its range.
pub fn check(dir: &Path, file: &str, text: &str) -> Result<(), SpecError> {
    // Syntax errors are reported by the typed parse, with its own messages.
    let Ok(table) = DeTable::parse(text) else {
        return Ok(());
    };
    let mut ctx = Walk {
        dir,
        file,
        text,
        error: None,
    };
    ctx.table(table.get_ref(), "");
    ctx.error.map_or(Ok(()), Err)
}

struct Walk<'a> {
    dir: &'a Path,
    file: &'a str,
    text: &'a str,
    error: Option<SpecError>,
}

impl Walk<'_> {
    fn table(&mut self, t: &DeTable<'_>, parent: &str) {
        for (k, v) in t.iter() {
            // Entries of an inline table of numbers (zone_blend) share the table's range.
            let key: &str = k.get_ref();
            let field = if self.range(key).is_none() && self.range(parent).is_some() {
                parent
            } else {
                key
            };
            let field = field.to_string();
            self.value(v.get_ref(), v.span(), &field, 0);
            if self.error.is_some() {
                return;
            }
        }
    }

    fn range(&self, field: &str) -> Option<&'static Range> {
        RANGES
            .iter()
            .find(|r| r.field == field && (r.file == self.file || r.file == "*"))
    }

    /// Checks `v` of `field`, `depth` arrays deep. A pair inside an array is a curve key
    /// `[parameter, value]`: its parameter is not a value of the field.
    fn value(&mut self, v: &DeValue<'_>, span: std::ops::Range<usize>, field: &str, depth: usize) {
        let n = match v {
            DeValue::Table(t) => return self.table(t, field),
            DeValue::Array(a) => {
                let key_pair = depth > 0 && a.len() == 2 && !POSITIONS.contains(&field);
                for (i, e) in a.iter().enumerate() {
                    let f = if key_pair && i == 0 { "" } else { field };
                    self.value(e.get_ref(), e.span(), f, depth + 1);
                    if self.error.is_some() {
                        return;
                    }
                }
                return;
            }
            DeValue::Float(f) => f
                .as_str()
                .replace('_', "")
                .parse::<f64>()
                .unwrap_or(f64::NAN),
            DeValue::Integer(i) => i128::from_str_radix(&i.as_str().replace('_', ""), i.radix())
                .map_or(f64::INFINITY, |i| i as f64),
            _ => return,
        };
        let (lo, hi, unit) = match self.range(field) {
            Some(r) => (r.lo, r.hi, r.unit),
            None if POSITIONS.contains(&field) => (-MAX_COORDINATE_M, MAX_COORDINATE_M, "m"),
            None => (-OTHER, OTHER, ""),
        };
        if n.is_finite() && n >= lo && n <= hi {
            return;
        }
        let line = self.text[..span.start.min(self.text.len())]
            .matches('\n')
            .count()
            + 1;
        let shown = &self.text[span.start.min(self.text.len())..span.end.min(self.text.len())];
        let shown: String = shown.chars().take(40).collect();
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        self.error = Some(SpecError::Invalid {
            at: SpecLocation {
                file: self.dir.join(self.file),
                line,
                field: field.to_string(),
            },
            message: format!(
                "{shown} is out of range: `{field}` must be a number from {lo} to {hi}{unit}"
            ),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(file: &str, text: &str) -> String {
        check(Path::new("spec"), file, text)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    #[test]
    fn values_the_build_cannot_survive_are_named_with_their_line() {
        let skin = "[skin]\nblend = 0.03\n";
        for (text, line) in [
            (format!("{skin}cell = 0.0\n"), 3),
            (format!("{skin}cell = nan\n"), 3),
            (format!("{skin}cell = 0.0001\n"), 3),
            ("[skin]\nblend = inf\n".to_string(), 2),
            (format!("{skin}relax_passes = 4000000000\n"), 3),
            (format!("{skin}zone_blend = {{ fore_lower = 5.0 }}\n"), 3),
        ] {
            let e = err("creature.toml", &text);
            assert!(e.contains(&format!("creature.toml:{line}:")), "{text}: {e}");
            assert!(e.contains("out of range"), "{e}");
        }
        let e = err(
            "muscles.toml",
            "[[muscle]]\nslices = 18446744073709551615\n",
        );
        assert!(e.contains("muscles.toml:2: field `slices`"), "{e}");
        let e = err("tissue.toml", "[[tissue]]\nradii = [0.3, 300.0, 0.2]\n");
        assert!(
            e.contains("tissue.toml:2: field `radii`") && e.contains("300.0"),
            "{e}"
        );
        let e = err("skeleton.toml", "[[segment]]\njoint = [0.0, 1e9, 0.0]\n");
        assert!(e.contains("field `joint`"), "{e}");
    }

    #[test]
    fn the_bundled_spec_is_inside_every_range() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("canonical/horse");
        for f in super::super::FILES {
            let text = std::fs::read_to_string(dir.join(f)).expect("bundled spec");
            assert!(
                check(&dir, f, &text).is_ok(),
                "{f}: {:?}",
                check(&dir, f, &text)
            );
        }
    }
}
