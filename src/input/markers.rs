//! The marker sheet: one row `id,x,y,z,unit` per marker of protocols/markers.csv, in any
//! digitizer frame. Parses into a [`MarkerSet`] of 89 optional points in metres (a missing
//! row or empty x, y, z is a marker not taken) and writes one back.

use super::{Entries, InputError, SheetKind, Unit, read_sheet, read_text};
use glam::DVec3;
use std::path::Path;

/// How far from the digitizer's origin a marker may be, metres. The frame is arbitrary
/// (any rigid placement of the arm), so only a gross slip is caught: a unit typed wrong by
/// a factor of ten or more on a horse-sized object.
pub const MARKER_REACH_M: f64 = 10.0;

/// The markers of one capture: for each of the 89 protocol markers, in protocol order, its
/// point in the digitizer frame (metres), or `None` when it was not taken.
///
/// Serializes (JSON) as an object in protocol order: `{"muzzle": [x, y, z], "nasion":
/// null, ...}`, metres.
///
/// # Example
/// ```
/// use canter::input::{MarkerSet, Unit};
/// use glam::DVec3;
/// let mut m = MarkerSet::new();
/// m.set("withers", Some(DVec3::new(0.0, 1.6, 0.4))).unwrap();
/// assert_eq!(m.taken(), 1);
/// assert!(m.set("wither", None).is_err());
/// let again = canter::input::parse_markers(&m.to_csv(Unit::Mm), "m.csv".as_ref()).unwrap();
/// assert!((again.get("withers").unwrap() - DVec3::new(0.0, 1.6, 0.4)).length() < 1e-12);
/// ```
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(transparent)]
pub struct MarkerSet {
    points: Entries<DVec3>,
}

impl Default for MarkerSet {
    fn default() -> Self {
        Self::new()
    }
}

impl MarkerSet {
    /// A set with every marker missing.
    pub fn new() -> Self {
        MarkerSet {
            points: Entries::new(SheetKind::Markers),
        }
    }

    /// The point of marker `id` (metres, digitizer frame); `None` when not taken or when
    /// `id` is not a protocol id.
    pub fn get(&self, id: &str) -> Option<DVec3> {
        self.points.get(id)
    }

    /// Sets (or, with `None`, clears) marker `id`.
    ///
    /// # Errors
    /// [`InputError::NotInProtocol`] for an id not in protocols/markers.csv;
    /// [`InputError::NotFinite`] for a point with an infinite or NaN coordinate.
    pub fn set(&mut self, id: &str, p: Option<DVec3>) -> Result<(), InputError> {
        self.points.set(id, p, |p| p.is_finite())
    }

    /// How many markers were taken.
    pub fn taken(&self) -> usize {
        self.points.taken()
    }

    /// The ids of the markers not taken, in protocol order.
    pub fn missing(&self) -> Vec<&'static str> {
        self.points.missing()
    }

    /// Every protocol marker with its point, in protocol order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, Option<DVec3>)> + '_ {
        self.points.iter()
    }

    /// Checks that every marker in `ids` was taken.
    ///
    /// # Errors
    /// [`InputError::MissingMarkers`] listing, in the order of `ids`, each one not taken
    /// ("fewer markers than the morph needs"); [`InputError::NotInProtocol`] when `ids`
    /// names a marker the protocol does not have.
    pub fn require(&self, ids: &[&str]) -> Result<(), InputError> {
        let mut missing = Vec::new();
        for id in ids {
            SheetKind::Markers.index(id)?;
            if self.get(id).is_none() {
                missing.push(id.to_string());
            }
        }
        if missing.is_empty() {
            Ok(())
        } else {
            Err(InputError::MissingMarkers {
                missing,
                required: ids.len(),
            })
        }
    }

    /// The set as a marker sheet in `unit`: the header and one row per protocol marker,
    /// x, y and z empty for a marker not taken; each coordinate the shortest decimal that
    /// [`parse_markers`] reads back to exactly the same metres.
    pub fn to_csv(&self, unit: Unit) -> String {
        let mut s = String::from("id,x,y,z,unit\n");
        for (id, p) in self.iter() {
            match p {
                Some(p) => {
                    let [x, y, z] = p.to_array().map(|c| unit.format_metres(c));
                    s.push_str(&format!("{id},{x},{y},{z},{unit}\n"));
                }
                None => s.push_str(&format!("{id},,,,{unit}\n")),
            }
        }
        s
    }
}

/// Parses a marker sheet (`id,x,y,z,unit`; see docs/input-formats.md). `file` is used only
/// to name the sheet in errors.
///
/// Lines whose first non-blank character is `#` are comments; blank lines are skipped;
/// fields may be quoted; the columns may come in any order; LF or CRLF line ends.
///
/// # Units and frames
/// Each row names its unit (mm, cm, m, in); the set holds metres. The frame is the
/// digitizer's, unchanged.
///
/// # Errors
/// The first problem in file order, naming the line, the column and the field: a bad
/// header, an unknown or duplicate id, a coordinate that is not a finite number, some but
/// not all of x, y, z, a missing or unknown unit, or a coordinate farther than
/// [`MARKER_REACH_M`] from the origin (with a hint when another unit would fit).
///
/// # Example
/// ```
/// let text = "id,x,y,z,unit\n# left side first\nwithers,10,1620,395,mm\npoll,,,,\n";
/// let m = canter::input::parse_markers(text, "markers.csv".as_ref()).unwrap();
/// assert_eq!(m.taken(), 1);
/// assert_eq!(m.get("withers"), Some(glam::DVec3::new(0.01, 1.62, 0.395)));
/// let e = canter::input::parse_markers("id,x,y,z,unit\nwithers,1,2,3,km\n", "markers.csv".as_ref());
/// assert_eq!(
///     e.unwrap_err().to_string(),
///     "markers.csv:2:5: field `unit`: `km` is not a unit; expected mm, cm, m or in"
/// );
/// ```
pub fn parse_markers(text: &str, file: &Path) -> Result<MarkerSet, InputError> {
    let mut set = MarkerSet::new();
    read_sheet(text, file, SheetKind::Markers, |row| {
        let xyz = [row.number(1)?, row.number(2)?, row.number(3)?];
        match xyz.iter().position(Option::is_none) {
            Some(_) if xyz.iter().all(Option::is_none) => row.optional_unit(4),
            Some(k) => Err(InputError::Incomplete { at: row.at(k + 1) }),
            None => {
                let unit = row.unit(4)?;
                let mut p = [0.0; 3];
                for (k, (v, c)) in xyz.iter().flatten().zip(&mut p).enumerate() {
                    *c = row.metres_within(
                        k + 1,
                        *v,
                        unit,
                        (-MARKER_REACH_M, MARKER_REACH_M),
                        None,
                    )?;
                }
                set.points.put(row.index, Some(DVec3::from_array(p)));
                Ok(())
            }
        }
    })?;
    Ok(set)
}

/// Reads and parses the marker sheet at `path` (see [`parse_markers`]).
///
/// # Errors
/// [`InputError::Read`] when the file cannot be read, [`InputError::Encoding`] when it is
/// not UTF-8, else as [`parse_markers`].
pub fn load_markers(path: &Path) -> Result<MarkerSet, InputError> {
    parse_markers(&read_text(path)?, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::testutil::{self, loc, same};
    use proptest::prelude::*;

    fn parse(text: &str) -> Result<MarkerSet, InputError> {
        parse_markers(text, Path::new("markers.csv"))
    }

    fn fails(text: &str) -> ((usize, usize, String), String) {
        testutil::fails(parse(text))
    }

    const HEADER: &str = "id,x,y,z,unit\n";

    #[test]
    fn rows_convert_to_metres_per_row_unit() {
        let m = parse(
            "id,x,y,z,unit\nmuzzle,1000,2000,-500,mm\nnasion,10,20,30,cm\npoll,1,2,3,m\nwithers,10,20,30,in\n",
        )
        .unwrap();
        assert_eq!(m.get("muzzle"), Some(DVec3::new(1.0, 2.0, -0.5)));
        assert_eq!(m.get("nasion"), Some(DVec3::new(0.1, 0.2, 0.3)));
        assert_eq!(m.get("poll"), Some(DVec3::new(1.0, 2.0, 3.0)));
        let w = m.get("withers").unwrap();
        assert!((w - DVec3::new(0.254, 0.508, 0.762)).abs().max_element() < 1e-15);
        assert_eq!(m.taken(), 4);
    }

    #[test]
    fn a_missing_row_and_an_empty_row_both_mean_not_taken() {
        let m =
            parse("id,x,y,z,unit\nmuzzle,1,2,3,cm\nnasion,,,,\npoll,,,,mm\nl_nostril\n").unwrap();
        assert_eq!(m.taken(), 1);
        for id in ["nasion", "poll", "l_nostril", "withers"] {
            assert_eq!(m.get(id), None, "{id}");
        }
        assert_eq!(m.missing().len(), 88);
        assert_eq!(m.missing()[0], "nasion");
        assert_eq!(parse(HEADER).unwrap(), MarkerSet::new());
    }

    #[test]
    fn comments_blank_lines_crlf_quotes_bom_and_column_order_are_accepted() {
        let text = "\u{feff}# digitized 2026-12-14, arm at the stall door\r\n\r\n\
                    \"unit\",\"id\",z,y,x\r\n  # indented comment\r\n,,,,\r\n\
                    \"mm\",\"withers\",\"3\",2,1\r\n\r\n";
        let m = parse(text).unwrap();
        assert_eq!(m.get("withers"), Some(DVec3::new(0.001, 0.002, 0.003)));
        assert_eq!(m.taken(), 1);
        // Line numbers count comments, blank lines and CRLF line ends.
        let text = "# a comment\r\n\r\nid,x,y,z,unit\r\n# another\r\nwithers,1,2,3,km\r\n";
        assert_eq!(fails(text).0, loc(5, 5, "unit"));
    }

    #[test]
    fn unknown_and_empty_ids_are_named_with_the_closest_protocol_id() {
        let (at, msg) = fails("id,x,y,z,unit\n# c\nwither,1,2,3,mm\n");
        assert_eq!(at, loc(3, 1, "id"));
        assert_eq!(
            msg,
            "markers.csv:3:1: field `id`: `wither` is not a marker id of protocols/markers.csv (did you mean `withers`?)"
        );
        let (at, msg) = fails("id,x,y,z,unit\n,1,2,3,mm\n");
        assert_eq!(at, loc(2, 1, "id"));
        assert!(
            msg.ends_with("no id; the first column names a marker of protocols/markers.csv"),
            "{msg}"
        );
        // The id column need not come first.
        assert_eq!(fails("x,y,z,unit,id\n1,2,3,mm,knee\n").0, loc(2, 5, "id"));
    }

    #[test]
    fn a_duplicate_id_names_the_first_line() {
        let (at, msg) = fails("id,x,y,z,unit\nwithers,1,2,3,mm\npoll,1,2,3,mm\nwithers,,,,\n");
        assert_eq!(at, loc(4, 1, "id"));
        assert!(
            msg.ends_with("`withers` is given twice (first on line 2); keep one row per id"),
            "{msg}"
        );
    }

    #[test]
    fn a_missing_or_unknown_unit_lists_the_valid_units() {
        let (at, msg) = fails("id,x,y,z,unit\nwithers,1,2,3,\n");
        assert_eq!(at, loc(2, 5, "unit"));
        assert!(msg.ends_with("no unit; expected mm, cm, m or in"), "{msg}");
        let (at, msg) = fails("id,x,y,z,unit\nwithers,1,2,3\n");
        assert_eq!(at, loc(2, 5, "unit"));
        assert!(msg.ends_with("no unit; expected mm, cm, m or in"), "{msg}");
        let (_, msg) = fails("id,x,y,z,unit\nwithers,1,2,3,km\n");
        assert_eq!(
            msg,
            "markers.csv:2:5: field `unit`: `km` is not a unit; expected mm, cm, m or in"
        );
        // A unit typed on a row not taken is still checked.
        let (at, msg) = fails("id,x,y,z,unit\nwithers,,,,inches\n");
        assert_eq!(at, loc(2, 5, "unit"));
        assert!(msg.ends_with("(did you mean `in`?)"), "{msg}");
    }

    #[test]
    fn coordinates_must_be_finite_numbers() {
        let (at, msg) = fails("id,x,y,z,unit\nwithers,1,abc,3,mm\n");
        assert_eq!(at, loc(2, 3, "y"));
        assert!(msg.ends_with("`abc` is not a number"), "{msg}");
        let (at, msg) = fails("id,x,y,z,unit\nwithers,1,2,inf,mm\n");
        assert_eq!(at, loc(2, 4, "z"));
        assert!(msg.ends_with("`inf` is not a finite number"), "{msg}");
        let (at, msg) = fails("id,x,y,z,unit\nwithers,\"1,5\",2,3,mm\n");
        assert_eq!(at, loc(2, 2, "x"));
        assert!(
            msg.ends_with("`1,5` is not a number; use a decimal point"),
            "{msg}"
        );
        assert_eq!(
            fails("id,x,y,z,unit\nwithers,NaN,2,3,mm\n").0,
            loc(2, 2, "x")
        );
    }

    #[test]
    fn some_but_not_all_coordinates_is_an_error_at_the_first_empty_one() {
        let (at, msg) = fails("id,x,y,z,unit\nwithers,1,,3,mm\n");
        assert_eq!(at, loc(2, 3, "y"));
        assert!(
            msg.contains("field `y`: empty while other coordinates are given"),
            "{msg}"
        );
        assert_eq!(fails("id,x,y,z,unit\nwithers,,,3,mm\n").0, loc(2, 2, "x"));
    }

    #[test]
    fn a_coordinate_beyond_ten_metres_is_implausible_and_a_fitting_unit_is_suggested() {
        let (at, msg) = fails("id,x,y,z,unit\nwithers,12,1620,395,m\n");
        assert_eq!(at, loc(2, 2, "x"));
        assert!(
            msg.ends_with("12 m is outside -10 to 10 m for a marker coordinate (any digitizer frame); did you mean mm, cm or in?"),
            "{msg}"
        );
        let (at, msg) = fails("id,x,y,z,unit\nwithers,0.1,1620,395,m\n");
        assert_eq!(at, loc(2, 3, "y"));
        assert!(msg.ends_with("; did you mean mm?"), "{msg}");
        let (_, msg) = fails("id,x,y,z,unit\nwithers,1,2,-12000,cm\n");
        assert!(
            msg.ends_with("-12000 cm is outside -1000 to 1000 cm (-10 to 10 m) for a marker coordinate (any digitizer frame)"),
            "{msg}"
        );
    }

    #[test]
    fn extra_fields_and_bad_headers_are_located() {
        let (at, msg) = fails("id,x,y,z,unit\nwithers,1,2,3,mm,oops\n");
        assert_eq!(at, loc(2, 6, "extra"));
        assert!(
            msg.ends_with("unexpected extra field `oops`; the columns are id,x,y,z,unit"),
            "{msg}"
        );
        // Trailing empty fields (spreadsheet exports) are fine.
        assert_eq!(
            parse("id,x,y,z,unit,,\nwithers,1,2,3,mm,,\n")
                .unwrap()
                .taken(),
            1
        );

        let (at, msg) = fails("# only a comment\n");
        assert_eq!(at, loc(1, 1, "header"));
        assert!(msg.ends_with("no header; expected id,x,y,z,unit"), "{msg}");
        let (at, msg) = fails("id,x,y,unit\nwithers,1,2,mm\n");
        assert_eq!(at, loc(1, 5, "header"));
        assert!(
            msg.ends_with("no column `z`; expected the header id,x,y,z,unit"),
            "{msg}"
        );
        let (at, msg) = fails("# c\nid,x,y,z,units\n");
        assert_eq!(at, loc(2, 5, "header"));
        assert!(
            msg.ends_with("unexpected column `units`; expected the header id,x,y,z,unit"),
            "{msg}"
        );
        let (at, msg) = fails("id,x,x,z,unit\n");
        assert_eq!(at, loc(1, 3, "header"));
        assert!(msg.ends_with("column `x` appears twice"), "{msg}");
        let (_, msg) = fails("id,value,unit\nheart_girth,192,cm\n");
        assert!(
            msg.ends_with("(this looks like a measurement sheet)"),
            "{msg}"
        );
    }

    /// Found by the `sheets` fuzz target: a quoted header field spanning many lines was
    /// quoted whole in the error.
    #[test]
    fn a_huge_quoted_header_field_is_quoted_to_a_line() {
        let text = format!("id,\"x{}\",y,z,unit\n", "\nwithers,1,2,3,mm".repeat(200));
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.len() < 300, "{} bytes: {msg}", msg.len());
        assert!(
            msg.contains("unexpected column `x… (3401 characters)`"),
            "{msg}"
        );
    }
    #[test]
    fn require_names_exactly_the_missing_markers() {
        let m = parse("id,x,y,z,unit\nwithers,1,2,3,mm\npoll,1,2,3,mm\n").unwrap();
        assert!(m.require(&["poll", "withers"]).is_ok());
        let e = m
            .require(&["withers", "l_tuber_coxae", "poll", "muzzle"])
            .unwrap_err();
        match &e {
            InputError::MissingMarkers { missing, required } => {
                assert_eq!(missing, &["l_tuber_coxae", "muzzle"]);
                assert_eq!(*required, 4);
            }
            other => panic!("{other}"),
        }
        assert_eq!(
            e.to_string(),
            "fewer markers than the morph needs: 2 of the 4 it needs not taken: l_tuber_coxae, muzzle"
        );
        let e = m.require(&["withers", "hip"]).unwrap_err();
        assert!(matches!(e, InputError::NotInProtocol { .. }), "{e}");
    }

    #[test]
    fn set_get_and_iter_follow_the_protocol() {
        let mut m = MarkerSet::new();
        assert_eq!(m.taken(), 0);
        assert_eq!(m.iter().count(), 89);
        m.set("l_tuber_coxae", Some(DVec3::X)).unwrap();
        assert_eq!(m.iter().nth(34), Some(("l_tuber_coxae", Some(DVec3::X))));
        m.set("l_tuber_coxae", None).unwrap();
        assert_eq!(m, MarkerSet::new());
        let e = m.set("l_tuber_coxe", Some(DVec3::X)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "`l_tuber_coxe` is not a marker id of protocols/markers.csv (did you mean `l_tuber_coxae`?)"
        );
        let e = m
            .set("poll", Some(DVec3::new(0.0, f64::NAN, 0.0)))
            .unwrap_err();
        assert!(matches!(e, InputError::NotFinite { .. }), "{e}");
        assert_eq!(m.get("no_such_marker"), None);
    }

    #[test]
    fn json_is_an_object_of_ids_in_protocol_order() {
        let mut m = MarkerSet::new();
        m.set("nasion", Some(DVec3::new(0.5, 1.0, 2.0))).unwrap();
        let j = serde_json::to_string(&m).unwrap();
        assert!(
            j.starts_with(r#"{"muzzle":null,"nasion":[0.5,1.0,2.0],"poll":null,"#),
            "{j}"
        );
        let v: serde_json::Value = serde_json::from_str(&j).unwrap();
        assert_eq!(v.as_object().unwrap().len(), 89);
    }

    #[test]
    fn the_canonical_models_marker_sheet_parses() {
        // `canter canonical markers` writes this form (six decimals, one unit).
        let text = "id,x,y,z,unit\nmuzzle,0.000000,1.180000,1.020000,m\npoll,0.000000,1.530000,0.620000,m\n";
        let m = parse(text).unwrap();
        assert_eq!(m.get("poll"), Some(DVec3::new(0.0, 1.53, 0.62)));
    }

    fn marker_sets() -> impl Strategy<Value = MarkerSet> {
        let point = prop_oneof![
            1 => Just(None),
            3 => (-9.9f64..9.9, -9.9f64..9.9, -9.9f64..9.9)
                .prop_map(|(x, y, z)| Some(DVec3::new(x, y, z))),
        ];
        proptest::collection::vec(point, 89).prop_map(|points| {
            let mut m = MarkerSet::new();
            for ((id, _), p) in MarkerSet::new().iter().zip(points) {
                m.set(id, p).unwrap();
            }
            m
        })
    }

    proptest! {
        #[test]
        fn marker_sets_round_trip_through_csv_in_every_unit(
            m in marker_sets(),
            unit in proptest::sample::select(Unit::ALL.to_vec()),
        ) {
            let back = parse(&m.to_csv(unit)).unwrap();
            let close = |a: DVec3, b: DVec3| {
                (a - b).abs().max_element() <= 1e-9 * a.abs().max_element()
            };
            prop_assert_eq!(same(m.iter(), back.iter(), close), Ok(()));
        }
    }
}
