//! The tape sheet: rows `id,value,unit` for any subset of the 30 measurements of
//! protocols/tape.csv (stick heights, tape lengths and girths, caliper widths). Parses into
//! a [`TapeSheet`] in metres, checking each value against a range plausible for a horse
//! ([`PLAUSIBLE_RANGES`]), and writes one back.

use super::{Entries, InputError, SheetKind, Unit, read_sheet, read_text};
use std::path::Path;

/// The range of one measurement that canter accepts as plausible for a horse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlausibleRange {
    /// The measurement id (protocols/tape.csv).
    pub id: &'static str,
    /// Smallest plausible value, metres.
    pub min: f64,
    /// Largest plausible value, metres.
    pub max: f64,
    /// Where the bounds come from (horse-anatomy.md sections and tags).
    pub basis: &'static str,
}

const fn r(id: &'static str, min: f64, max: f64, basis: &'static str) -> PlausibleRange {
    PlausibleRange {
        id,
        min,
        max,
        basis,
    }
}

/// The plausible range of every tape measurement, in protocol order, metres.
///
/// The bounds span a miniature pony (about 0.7 m at the withers) to a large draft (about
/// 1.95 m), with a margin, so that they catch slips (wrong unit, wrong column, a digit too
/// many) and never a real horse. They are informed defaults, not data: they are derived
/// (\[D\]) from the breed sets and proportion rules of reference/horse-anatomy.md §2.3, §2.5,
/// §2.6 and the definitions of §3, most of whose values are themselves \[R\] or \[D\]. Only the
/// withers-height span rests on sourced breed ranges (\[S\] Shetland 71–107 cm, US Percheron
/// up to 180 cm, allometry 1.95 m at 800 kg). Tighten them when measured data arrive
/// (horse-anatomy.md §7: Brooks et al. 2010).
// One row per measurement: id, min (m), max (m), basis. Kept one to a line to read as a table.
#[rustfmt::skip]
pub const PLAUSIBLE_RANGES: [PlausibleRange; 30] = [
    r("withers_height",             0.6,  2.1, "§2.6 [S] Shetland 0.71-1.07, Percheron to 1.80; §2.3 1.95 at 800 kg"),
    r("croup_height",               0.6,  2.2, "§2.3 [S] scales with withers height (b 0.949); §2.6 [D] 1.0-1.02 WH"),
    r("hip_height",                 0.5,  2.1, "[D] point of hip a little below the croup"),
    r("shoulder_point_height",      0.3,  1.5, "[D] about 0.6-0.65 WH"),
    r("elbow_height",              0.25,  1.4, "[D] about 0.55-0.6 WH; §2.5 elbow ~ stifle height"),
    r("knee_height",               0.15,  0.8, "[D] about 0.3 WH"),
    r("stifle_height",             0.25,  1.4, "§2.5 [S] stifle ~ elbow height"),
    r("hock_height",               0.15,  0.9, "§2.5 [S] hock to ground ~ one head length"),
    r("chest_depth",                0.2,  1.1, "[D] about 0.45-0.5 WH"),
    r("body_length",                0.6,  2.4, "§2.6 [D]/[R] 1.0-1.08 WH; draft 1.69-1.72"),
    r("heart_girth",                0.8,  2.8, "§2.6 [D] pony 1.35, [R] riding 1.92, [S] draft 1.97-2.12"),
    r("chest_width",               0.15,  0.8, "§2.6 [D] pony 0.30, [R] riding 0.42, draft 0.55"),
    r("hip_width",                  0.2, 0.95, "§2.6 [D] pony 0.36, [R] riding 0.54, draft 0.64"),
    r("croup_width",                0.2, 0.95, "[D] trochanters, about the hip width"),
    r("croup_length",              0.15,  0.8, "§2.6 [R] pelvis 0.50-0.54 (riding)"),
    r("back_length",                0.2,  1.3, "§2.5 [S] back ~ 1/3 body length; [D] withers to croup"),
    r("neck_length",                0.3,  1.3, "§2.6 [D] pony 0.50, [R] riding 0.80-0.90, draft 0.80"),
    r("neck_circumference",         0.3,  1.9, "§3 [S] Criollo throat 0.73-0.78; [D] mid-neck"),
    r("head_length",               0.25, 0.85, "§2.6 [D] pony 0.42, [R] riding 0.58-0.62, draft 0.64"),
    r("head_width",                0.07,  0.4, "§3 [S] Darehshori 0.204"),
    r("shoulder_length",            0.2,  0.9, "§2.5 [S] withers to point of shoulder ~ one head"),
    r("arm_length",                 0.1,  0.6, "§2.5 [S] humerus ~ half a head; §2.6 [D] 0.21-0.35"),
    r("forearm_length",            0.12, 0.65, "§2.6 [D] radius 0.235-0.38"),
    r("fore_cannon_length",        0.07, 0.45, "§2.6 [D] MC3 0.15-0.25"),
    r("fore_cannon_circumference", 0.08, 0.35, "§2.6 [D] pony 0.14 (0.096 scaled to 0.7 m), [R] riding 0.20-0.21, [S] draft 0.227-0.244"),
    r("fore_pastern_length",       0.04, 0.25, "§2.6 [R] P1 + P2 about 0.13 (riding)"),
    r("thigh_length",              0.12,  0.8, "§2.6 [D] femur 0.27-0.48"),
    r("gaskin_length",             0.15,  0.9, "§2.5 [S] stifle to hock ~ one head"),
    r("hind_cannon_length",         0.1, 0.55, "§2.6 [D] MT3 0.185-0.30"),
    r("hind_cannon_circumference", 0.08,  0.4, "[D] a little above the fore cannon"),
];

/// The tape measurements of one animal: for each of the 30 protocol measurements, in
/// protocol order, its value in metres, or `None` when it was not taken.
///
/// Serializes (JSON) as an object in protocol order: `{"withers_height": 1.63,
/// "croup_height": null, ...}`, metres.
///
/// # Example
/// ```
/// use canter::input::{TapeSheet, Unit};
/// let mut t = TapeSheet::new();
/// t.set("heart_girth", Some(1.92)).unwrap();
/// assert_eq!(t.taken(), 1);
/// assert_eq!(TapeSheet::plausible_range("heart_girth"), Some((0.8, 2.8)));
/// let again = canter::input::parse_tape(&t.to_csv(Unit::Cm), "tape.csv".as_ref()).unwrap();
/// assert!((again.get("heart_girth").unwrap() - 1.92).abs() < 1e-12);
/// ```
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(transparent)]
pub struct TapeSheet {
    values: Entries<f64>,
}

impl Default for TapeSheet {
    fn default() -> Self {
        Self::new()
    }
}

impl TapeSheet {
    /// A sheet with nothing taken.
    pub fn new() -> Self {
        TapeSheet {
            values: Entries::new(SheetKind::Tape),
        }
    }

    /// The value of measurement `id`, metres; `None` when not taken or when `id` is not a
    /// protocol id.
    pub fn get(&self, id: &str) -> Option<f64> {
        self.values.get(id)
    }

    /// Sets (or, with `None`, clears) measurement `id`, metres. Any finite value is
    /// accepted: the plausible range guards typed input, see [`TapeSheet::plausible_range`].
    ///
    /// # Errors
    /// [`InputError::NotInProtocol`] for an id not in protocols/tape.csv;
    /// [`InputError::NotFinite`] for an infinite or NaN value.
    pub fn set(&mut self, id: &str, v: Option<f64>) -> Result<(), InputError> {
        self.values.set(id, v, |v| v.is_finite())
    }

    /// Every protocol measurement with its value, in protocol order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, Option<f64>)> + '_ {
        self.values.iter()
    }

    /// How many measurements were taken.
    pub fn taken(&self) -> usize {
        self.values.taken()
    }

    /// The ids of the measurements not taken, in protocol order.
    pub fn missing(&self) -> Vec<&'static str> {
        self.values.missing()
    }

    /// The sheet as a tape CSV in `unit`: the header and one row per protocol measurement,
    /// the value empty when not taken. [`parse_tape`] reads it back.
    pub fn to_csv(&self, unit: Unit) -> String {
        let mut s = String::from("id,value,unit\n");
        for (id, v) in self.iter() {
            match v {
                Some(v) => s.push_str(&format!("{id},{},{unit}\n", unit.format_metres(v))),
                None => s.push_str(&format!("{id},,{unit}\n")),
            }
        }
        s
    }

    /// The range (min, max) in metres that a typed value of measurement `id` must lie in,
    /// from [`PLAUSIBLE_RANGES`]; `None` for an id not in the protocol.
    pub fn plausible_range(id: &str) -> Option<(f64, f64)> {
        PLAUSIBLE_RANGES
            .iter()
            .find(|r| r.id == id)
            .map(|r| (r.min, r.max))
    }
}

/// Parses a tape sheet (`id,value,unit`; see docs/input-formats.md). `file` is used only to
/// name the sheet in errors. Any subset of the protocol's measurements may be given; a row
/// with an empty value is one not taken.
///
/// Lines whose first non-blank character is `#` are comments; blank lines are skipped;
/// fields may be quoted; the columns may come in any order; LF or CRLF line ends.
///
/// # Units and frames
/// Each row names its unit (mm, cm, m, in; `hh` for a height in hands, `14.2` being 14
/// hands 2 inches); the sheet holds metres.
///
/// # Errors
/// The first problem in file order, naming the line, the column and the field: a bad
/// header, an unknown or duplicate id, a value that is not a finite number, a missing or
/// unknown unit, or a value outside the measurement's plausible range (with a hint when
/// another unit would fit).
///
/// # Example
/// ```
/// let t = canter::input::parse_tape("id,value,unit\nheart_girth,192,cm\n", "tape.csv".as_ref());
/// assert_eq!(t.unwrap().get("heart_girth"), Some(1.92));
/// let e = canter::input::parse_tape("id,value,unit\nheart_girth,192,m\n", "tape.csv".as_ref());
/// assert_eq!(
///     e.unwrap_err().to_string(),
///     "tape.csv:2:2: field `value`: 192 m is outside 0.8-2.8 m for heart_girth; did you mean cm?"
/// );
/// ```
pub fn parse_tape(text: &str, file: &Path) -> Result<TapeSheet, InputError> {
    let mut sheet = TapeSheet::new();
    // The first value out of its range waits for the rest of the sheet, so that its "did
    // you mean" names only units in which it also fits the other entries.
    let mut held: Option<(InputError, usize, f64)> = None;
    let mut located: Vec<Option<super::InputLocation>> = vec![None; PLAUSIBLE_RANGES.len()];
    let read = read_sheet(text, file, SheetKind::Tape, |row| {
        if let Some(l) = located.get_mut(row.index) {
            *l = Some(row.at(1));
        }
        let hands = super::is_hands(row.text(2));
        let Some(v) = row.number(1)? else {
            return if hands { Ok(()) } else { row.optional_unit(2) };
        };
        let range = PLAUSIBLE_RANGES
            .get(row.index)
            .map_or((f64::MIN, f64::MAX), |r| (r.min, r.max));
        let m = if hands {
            hands_within(row.id, v, range).map_err(|message| InputError::Hands {
                at: row.at(2),
                message,
            })?
        } else {
            match row.metres_within(1, v, row.unit(2)?, range, Some(row.id)) {
                Ok(m) => m,
                Err(e @ InputError::OutOfRange { .. }) if held.is_none() => {
                    held = Some((e, row.index, v));
                    return Ok(());
                }
                Err(e) => return Err(e),
            }
        };
        sheet.values.put(row.index, Some(m));
        Ok(())
    });
    if let Some((mut e, k, v)) = held {
        suggest_within_sheet(&mut e, &sheet, k, v);
        return Err(e);
    }
    read?;
    let values: Vec<Option<f64>> = sheet.iter().map(|(_, v)| v).collect();
    if let Some(c) = super::proportions::contradiction(&values) {
        let info = crate::protocol::tape();
        let at = |id: &str| {
            let k = info.iter().position(|t| t.id == id)?;
            located.get(k).cloned().flatten()
        };
        if let (Some(a), Some(b)) = (at(c.ids[0]), at(c.ids[1])) {
            let (later, other) = if a.line >= b.line { (a, b) } else { (b, a) };
            return Err(InputError::Contradiction {
                at: later,
                other_line: other.line,
                message: c.message,
            });
        }
    }
    Ok(sheet)
}

/// Narrows an out-of-range error's unit suggestions to those in which the value `v` of
/// measurement `k` also fits the proportions of the other entries of `sheet`
/// ([`super::proportions`]).
fn suggest_within_sheet(e: &mut InputError, sheet: &TapeSheet, k: usize, v: f64) {
    let InputError::OutOfRange {
        text,
        unit,
        min,
        max,
        id,
        suggest,
        ..
    } = e
    else {
        return;
    };
    let values: Vec<Option<f64>> = sheet.iter().map(|(_, v)| v).collect();
    let fits = |u: &Unit| {
        let mut trial = values.clone();
        if let Some(x) = trial.get_mut(k) {
            *x = Some(u.to_metres(v));
        }
        super::proportions::contradiction(&trial).is_none()
            && !super::proportions::misfits(&trial)
                .iter()
                .any(|m| Some(m.id) == *id)
    };
    *suggest = Some(
        super::units_within(text, *unit, (*min, *max))
            .into_iter()
            .filter(fits)
            .collect(),
    );
}

/// A height of `id` typed as `v` hands, in metres, within `range` metres; else what is
/// wrong (hands for a measurement that is not a height, a hands value that is not one, or
/// a height a horse does not have).
pub fn hands_within(id: &str, v: f64, (min, max): (f64, f64)) -> Result<f64, String> {
    let is_height = crate::protocol::tape()
        .iter()
        .any(|t| t.id == id && t.kind == "height");
    if !is_height {
        return Err(format!(
            "hands (hh) measure heights; give {id} in cm, mm, m or in"
        ));
    }
    let m = super::hands_to_metres(v)?;
    if !(min..=max).contains(&m) {
        return Err(format!(
            "{v} hh = {:.1} cm is outside {:.0}-{:.0} cm for {id}",
            m * 100.0,
            min * 100.0,
            max * 100.0
        ));
    }
    Ok(m)
}

/// Reads and parses the tape sheet at `path` (see [`parse_tape`]).
///
/// # Errors
/// [`InputError::Read`] when the file cannot be read, [`InputError::Encoding`] when it is
/// not UTF-8, else as [`parse_tape`].
pub fn load_tape(path: &Path) -> Result<TapeSheet, InputError> {
    parse_tape(&read_text(path)?, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::testutil::{self, loc, same};
    use proptest::prelude::*;

    fn parse(text: &str) -> Result<TapeSheet, InputError> {
        parse_tape(text, Path::new("tape.csv"))
    }

    fn fails(text: &str) -> ((usize, usize, String), String) {
        testutil::fails(parse(text))
    }

    #[test]
    fn the_range_table_covers_the_protocol_in_order() {
        let ids: Vec<&str> = crate::protocol::tape()
            .iter()
            .map(|t| t.id.as_str())
            .collect();
        let table: Vec<&str> = PLAUSIBLE_RANGES.iter().map(|r| r.id).collect();
        assert_eq!(ids, table);
        for r in PLAUSIBLE_RANGES {
            assert!(0.0 < r.min && r.min < r.max && r.max < 3.0, "{r:?}");
            assert!(!r.basis.is_empty());
        }
        assert_eq!(
            TapeSheet::plausible_range("withers_height"),
            Some((0.6, 2.1))
        );
        assert_eq!(
            TapeSheet::plausible_range("fore_cannon_circumference"),
            Some((0.08, 0.35))
        );
        assert_eq!(TapeSheet::plausible_range("withers"), None);
    }

    #[test]
    fn heights_in_hands_count_inches_after_the_point() {
        let t = parse("id,value,unit\nwithers_height,14.2,hh\ncroup_height,10,HH\n").unwrap();
        assert!((t.get("withers_height").unwrap() - 58.0 * 0.0254).abs() < 1e-12);
        assert!((t.get("croup_height").unwrap() - 1.016).abs() < 1e-12);
        let (at, e) = fails("id,value,unit\nwithers_height,14.4,hh\n");
        assert_eq!((at.0, at.1), (2, 3), "{e}");
        assert!(
            e.contains("0 to 3") && e.contains("14 hands 2 inches"),
            "{e}"
        );
        let (_, e) = fails("id,value,unit\nheart_girth,19,hh\n");
        assert!(e.contains("hands (hh) measure heights"), "{e}");
        let (_, e) = fails("id,value,unit\nwithers_height,40,hh\n");
        assert!(e.contains("406.4 cm is outside 60-210 cm"), "{e}");
        let (_, e) = fails("id,value,unit\nwithers_height,14.2,hands\n");
        assert!(e.contains("did you mean `hh`"), "{e}");
    }

    #[test]
    fn a_unit_is_suggested_only_when_the_value_then_fits_the_rest_of_the_sheet() {
        // 50 in is 127 cm: a withers height beside a croup of 128 cm, not of 163 cm.
        let (_, e) = fails("id,value,unit\nwithers_height,50,cm\ncroup_height,128,cm\n");
        assert!(e.ends_with("for withers_height; did you mean in?"), "{e}");
        let (_, e) = fails("id,value,unit\nwithers_height,50,cm\ncroup_height,163,cm\n");
        assert!(e.ends_with("for withers_height"), "{e}");
        // The first problem in file order is still the one reported.
        let (at, e) = fails("id,value,unit\nwithers_height,50,cm\nwithers,1,cm\n");
        assert_eq!(at.0, 2, "{e}");
        let (at, _) = fails("id,value,unit\nwither,1,cm\nwithers_height,50,cm\n");
        assert_eq!(at.0, 2);
    }

    #[test]
    fn a_sheet_no_horse_has_names_both_lines() {
        let (at, e) = fails("id,value,unit\nheart_girth,85,cm\n# calipers\nchest_width,45,cm\n");
        assert_eq!((at.0, at.1), (4, 2), "{e}");
        assert!(
            e.contains("heart_girth 85.0 cm is less than twice chest_width 45.0 cm"),
            "{e}"
        );
        assert!(e.ends_with("(the other row: line 2)"), "{e}");
    }

    #[test]
    fn a_sheet_written_back_holds_the_shortest_decimals() {
        let mut t = TapeSheet::new();
        t.set("body_length", Some(1.1)).unwrap();
        t.set("heart_girth", Some(1.35)).unwrap();
        let csv = t.to_csv(Unit::Cm);
        assert!(csv.contains("body_length,110,cm\n"), "{csv}");
        assert!(csv.contains("heart_girth,135,cm\n"), "{csv}");
        assert_eq!(parse(&csv).unwrap(), t);
    }

    #[test]
    fn the_reference_breed_sets_are_plausible() {
        let sets = testutil::BREED_SETS;
        for set in sets {
            for (id, v) in set {
                let (lo, hi) = TapeSheet::plausible_range(id).unwrap();
                assert!((lo..=hi).contains(v), "{id} {v}");
            }
        }
        // A miniature (0.7 m) and a large draft (1.95 m) scaled from the riding horse.
        for (id, v) in sets[1] {
            let (lo, hi) = TapeSheet::plausible_range(id).unwrap();
            assert!(lo <= v * 0.7 / 1.63 && v * 1.95 / 1.63 <= hi, "{id}");
        }
    }

    #[test]
    fn values_convert_to_metres_and_empty_values_are_not_taken() {
        let t = parse(
            "id,value,unit\nwithers_height,1630,mm\nheart_girth,192,cm\nhead_length,0.6,m\n\
             fore_cannon_circumference,8,in\nneck_length,,cm\nchest_width,,\n",
        )
        .unwrap();
        assert_eq!(t.get("withers_height"), Some(1.63));
        assert_eq!(t.get("heart_girth"), Some(1.92));
        assert_eq!(t.get("head_length"), Some(0.6));
        assert!((t.get("fore_cannon_circumference").unwrap() - 0.2032).abs() < 1e-15);
        assert_eq!(t.get("neck_length"), None);
        assert_eq!(t.taken(), 4);
        assert_eq!(t.missing().len(), 26);
    }

    #[test]
    fn comments_crlf_and_quotes_are_accepted() {
        let t = parse(
            "# pony \"Bramble\", 14 Dec\r\nid,value,unit\r\n\r\n\"heart_girth\",\"135\",\"cm\"\r\n",
        )
        .unwrap();
        assert_eq!(t.get("heart_girth"), Some(1.35));
        assert_eq!(
            fails("# c\r\nid,value,unit\r\n\r\nheart_girth,x,cm\r\n").0,
            loc(4, 2, "value")
        );
    }

    #[test]
    fn a_unit_slip_is_caught_with_the_unit_that_fits() {
        let (at, msg) = fails("id,value,unit\nheart_girth,192,m\n");
        assert_eq!(at, loc(2, 2, "value"));
        assert_eq!(
            msg,
            "tape.csv:2:2: field `value`: 192 m is outside 0.8-2.8 m for heart_girth; did you mean cm?"
        );
        let (_, msg) = fails("id,value,unit\nwithers_height,50,cm\n");
        assert!(
            msg.ends_with(
                "50 cm is outside 60-210 cm (0.6-2.1 m) for withers_height; did you mean in?"
            ),
            "{msg}"
        );
        let (_, msg) = fails("id,value,unit\nheart_girth,300,cm\n");
        assert!(
            msg.ends_with("300 cm is outside 80-280 cm (0.8-2.8 m) for heart_girth"),
            "{msg}"
        );
        let (_, msg) = fails("id,value,unit\nhead_length,-60,cm\n");
        assert!(
            msg.ends_with("-60 cm is outside 25-85 cm (0.25-0.85 m) for head_length"),
            "{msg}"
        );
    }

    #[test]
    fn every_error_kind_is_located() {
        let (at, msg) = fails("id,value,unit\nhearth_girth,192,cm\n");
        assert_eq!(at, loc(2, 1, "id"));
        assert!(msg.ends_with("`hearth_girth` is not a measurement id of protocols/tape.csv (did you mean `heart_girth`?)"), "{msg}");
        let (at, msg) = fails("id,value,unit\nheart_girth,192,cm\n\nheart_girth,190,cm\n");
        assert_eq!(at, loc(4, 1, "id"));
        assert!(
            msg.ends_with("(first on line 2); keep one row per id"),
            "{msg}"
        );
        let (at, msg) = fails("id,value,unit\nheart_girth,192\n");
        assert_eq!(at, loc(2, 3, "unit"));
        assert!(msg.ends_with("no unit; expected mm, cm, m or in"), "{msg}");
        let (at, msg) = fails("id,value,unit\nheart_girth,192,ft\n");
        assert_eq!(at, loc(2, 3, "unit"));
        assert!(
            msg.ends_with("`ft` is not a unit; expected mm, cm, m or in"),
            "{msg}"
        );
        let (at, msg) = fails("id,value,unit\nheart_girth,1.9.2,m\n");
        assert_eq!(at, loc(2, 2, "value"));
        assert!(msg.ends_with("`1.9.2` is not a number"), "{msg}");
        let (_, msg) = fails("id,value,unit\nheart_girth,-inf,m\n");
        assert!(msg.ends_with("`-inf` is not a finite number"), "{msg}");
        let (at, _) = fails("id,value,unit\nheart_girth,192,cm,left\n");
        assert_eq!(at, loc(2, 4, "extra"));
        let (at, msg) = fails("id,x,y,z,unit\n");
        assert_eq!(at, loc(1, 2, "header"));
        assert!(msg.ends_with("(this looks like a marker sheet)"), "{msg}");
        let (at, _) = fails("value,unit,id\n192,cm,girth\n");
        assert_eq!(at, loc(2, 3, "id"));
    }

    #[test]
    fn set_json_and_csv_follow_the_protocol() {
        let mut t = TapeSheet::new();
        t.set("withers_height", Some(1.63)).unwrap();
        assert!(t.set("height", Some(1.63)).is_err());
        assert!(matches!(
            t.set("head_length", Some(f64::INFINITY)),
            Err(InputError::NotFinite { .. })
        ));
        let j = serde_json::to_string(&t).unwrap();
        assert!(
            j.starts_with(r#"{"withers_height":1.63,"croup_height":null,"#),
            "{j}"
        );
        let csv = t.to_csv(Unit::Cm);
        assert!(
            csv.starts_with("id,value,unit\nwithers_height,163,cm\ncroup_height,,cm\n"),
            "{csv}"
        );
        assert_eq!(csv.lines().count(), 31);
    }

    /// Sheets a horse could have: every entry at one place in its plausible range (the
    /// ranges run from a miniature to a draft alike), jittered a little, any subset taken.
    /// Entries drawn independently would put a knee above an elbow, which parsing refuses.
    fn sheets() -> impl Strategy<Value = TapeSheet> {
        (
            0.02f64..0.98,
            proptest::collection::vec((any::<bool>(), -0.02f64..0.02), 30),
        )
            .prop_map(|(size, v)| {
                let mut t = TapeSheet::new();
                for ((taken, jitter), r) in v.into_iter().zip(PLAUSIBLE_RANGES) {
                    let f = size + jitter;
                    t.set(r.id, taken.then_some(r.min + f * (r.max - r.min)))
                        .unwrap();
                }
                t
            })
    }

    proptest! {
        #[test]
        fn tape_sheets_round_trip_through_csv_in_every_unit(
            t in sheets(),
            unit in proptest::sample::select(Unit::ALL.to_vec()),
        ) {
            let csv = t.to_csv(unit);
            let back = parse(&csv).map_err(|e| TestCaseError::fail(format!("{e}\n{csv}")))?;
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs();
            prop_assert_eq!(same(t.iter(), back.iter(), close), Ok(()));
        }
    }
}
