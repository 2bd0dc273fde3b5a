//! Input sheets for the morph stage: the digitized marker sheet (`id,x,y,z,unit`, one row
//! per marker of protocols/markers.csv) and the tape sheet (`id,value,unit`, any subset of
//! protocols/tape.csv). Both parse from text into metres ([`MarkerSet`], [`TapeSheet`]);
//! only the thin [`load_markers`] and [`load_tape`] touch the file system.
//!
//! Every error names the file, the 1-based line and CSV column, the field, and what was
//! expected ([`InputError`]); parsing never panics. The formats, the units and the
//! plausible ranges are described for users in docs/input-formats.md.

mod markers;
pub mod proportions;
mod tape;
mod units;

pub use markers::{MARKER_REACH_M, MarkerSet, load_markers, parse_markers};
pub use tape::{PLAUSIBLE_RANGES, PlausibleRange, TapeSheet, hands_within, load_tape, parse_tape};
pub use units::{HAND_M, Unit, UnitSet, UnknownUnit, hands_to_metres, is_hands};

use csv::StringRecord;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Which of the two sheets a row or an id belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SheetKind {
    /// The marker sheet, ids from protocols/markers.csv.
    Markers,
    /// The tape sheet, ids from protocols/tape.csv.
    Tape,
}

impl SheetKind {
    /// What one id names: `marker` or `measurement`.
    pub fn what(self) -> &'static str {
        match self {
            SheetKind::Markers => "marker",
            SheetKind::Tape => "measurement",
        }
    }

    /// The protocol file that defines the ids.
    pub fn protocol_file(self) -> &'static str {
        match self {
            SheetKind::Markers => "protocols/markers.csv",
            SheetKind::Tape => "protocols/tape.csv",
        }
    }

    /// The sheet's columns, in the order canter writes them.
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            SheetKind::Markers => &["id", "x", "y", "z", "unit"],
            SheetKind::Tape => &["id", "value", "unit"],
        }
    }

    /// The protocol's ids, in protocol order.
    fn ids(self) -> &'static [&'static str] {
        static MARKERS: OnceLock<Vec<&'static str>> = OnceLock::new();
        static TAPE: OnceLock<Vec<&'static str>> = OnceLock::new();
        match self {
            SheetKind::Markers => MARKERS.get_or_init(|| {
                crate::protocol::markers()
                    .iter()
                    .map(|m| m.id.as_str())
                    .collect()
            }),
            SheetKind::Tape => TAPE.get_or_init(|| {
                crate::protocol::tape()
                    .iter()
                    .map(|t| t.id.as_str())
                    .collect()
            }),
        }
    }

    /// The position of `id` in the protocol, or an error naming the closest id.
    fn index(self, id: &str) -> Result<usize, InputError> {
        let ids = self.ids();
        ids.iter()
            .position(|k| *k == id)
            .ok_or_else(|| InputError::NotInProtocol {
                sheet: self,
                id: id.to_string(),
                hint: closest_id(id, ids),
            })
    }

    fn header(self) -> String {
        self.columns().join(",")
    }
}

/// One optional value per protocol id, in protocol order: the store behind [`MarkerSet`]
/// and [`TapeSheet`].
#[derive(Clone, Debug, PartialEq)]
struct Entries<T> {
    kind: SheetKind,
    values: Vec<Option<T>>,
}

impl<T: Copy> Entries<T> {
    fn new(kind: SheetKind) -> Self {
        Entries {
            kind,
            values: vec![None; kind.ids().len()],
        }
    }

    fn get(&self, id: &str) -> Option<T> {
        let i = self.kind.index(id).ok()?;
        self.values.get(i).copied().flatten()
    }

    /// Sets `id`; `finite` says whether the value is usable (no infinity or NaN).
    fn set(
        &mut self,
        id: &str,
        v: Option<T>,
        finite: impl Fn(&T) -> bool,
    ) -> Result<(), InputError> {
        let i = self.kind.index(id)?;
        if v.as_ref().is_some_and(|v| !finite(v)) {
            return Err(InputError::NotFinite { id: id.to_string() });
        }
        self.put(i, v);
        Ok(())
    }

    /// Sets the value at protocol position `i` (from a parsed row).
    fn put(&mut self, i: usize, v: Option<T>) {
        if let Some(slot) = self.values.get_mut(i) {
            *slot = v;
        }
    }

    fn taken(&self) -> usize {
        self.values.iter().flatten().count()
    }

    fn missing(&self) -> Vec<&'static str> {
        self.iter()
            .filter(|(_, v)| v.is_none())
            .map(|(id, _)| id)
            .collect()
    }

    fn iter(&self) -> impl Iterator<Item = (&'static str, Option<T>)> + '_ {
        self.kind
            .ids()
            .iter()
            .copied()
            .zip(self.values.iter().copied())
    }
}

impl<T: Copy + serde::Serialize> serde::Serialize for Entries<T> {
    /// An object of id to value or null, in protocol order.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(self.values.len()))?;
        for (id, v) in self.iter() {
            map.serialize_entry(id, &v)?;
        }
        map.end()
    }
}

/// Where in a sheet something is wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputLocation {
    /// The sheet's file, as the user named it.
    pub file: PathBuf,
    /// 1-based line (of the row's start, for a quoted field spanning lines).
    pub line: usize,
    /// 1-based CSV column of the offending field (1 = the first column, `id`).
    pub column: usize,
    /// The column's name (`id`, `x`, `value`, `unit`, ...), or `header`.
    pub field: &'static str,
}

impl std::fmt::Display for InputLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}:{}:{}: field `{}`",
            self.file.display(),
            self.line,
            self.column,
            self.field
        )
    }
}

/// A marker or tape sheet that cannot be used, or a marker set that is not enough.
///
/// Each variant's documentation says how to fix it. The messages are meant for the operator
/// and begin with the location (`markers.csv:12:5: field `unit`: ...`).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    /// The file could not be read. Check the path and its permissions.
    #[error("cannot read {}: {source}", file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// The IO error.
        source: std::io::Error,
    },
    /// The file is not UTF-8 text. Save the sheet as "CSV UTF-8".
    #[error("{at}: not UTF-8 text; save the sheet as UTF-8 CSV")]
    Encoding {
        /// Where the first invalid byte is.
        at: InputLocation,
    },
    /// The header row is missing or wrong. The first row that is not a comment names the
    /// columns: `id,x,y,z,unit` (markers) or `id,value,unit` (tape), in any order.
    #[error("{at}: {message}")]
    Header {
        /// Where.
        at: InputLocation,
        /// What is wrong and the header expected.
        message: String,
    },
    /// The CSV itself cannot be read (for example an unterminated quote).
    #[error("{at}: {message}")]
    Syntax {
        /// Where.
        at: InputLocation,
        /// The tokenizer's complaint.
        message: String,
    },
    /// A row's id is empty or not in the protocol. Use an id of the protocol file (see
    /// `canter markers` or `canter measurements`).
    #[error("{at}: {}", unknown_id_message(*sheet, &crate::clip::line(id), hint))]
    UnknownId {
        /// Where.
        at: InputLocation,
        /// Which protocol.
        sheet: SheetKind,
        /// The id given (may be empty).
        id: String,
        /// ` (did you mean `...`?)` with the closest protocol id, or empty.
        hint: String,
    },
    /// Two rows give the same id. Keep one row per id.
    #[error("{at}: `{id}` is given twice (first on line {first_line}); keep one row per id")]
    DuplicateId {
        /// Where the second row is.
        at: InputLocation,
        /// The id.
        id: String,
        /// Line of the first row with this id.
        first_line: usize,
    },
    /// The unit is missing or not one of mm, cm, m, in. Every row with a value names its
    /// unit.
    #[error("{at}: {}", unit_message(&crate::clip::line(found)))]
    Unit {
        /// Where.
        at: InputLocation,
        /// What was typed (empty when the unit is missing).
        found: String,
    },
    /// A value is not a number, or not a finite one. Type a plain decimal number with a
    /// decimal point, such as `152.5`.
    #[error("{at}: `{}` is not a {}number{hint}", crate::clip::line(text), if *parsed { "finite " } else { "" })]
    NotANumber {
        /// Where.
        at: InputLocation,
        /// What was typed.
        text: String,
        /// It parses, but as infinity or NaN.
        parsed: bool,
        /// A suggestion (decimal comma), or empty.
        hint: String,
    },
    /// A marker row gives some of x, y, z but not all. Give all three, or none for a marker
    /// not taken.
    #[error(
        "{at}: empty while other coordinates are given; give x, y and z, or leave all three empty for a marker not taken"
    )]
    Incomplete {
        /// Where the first empty coordinate is.
        at: InputLocation,
    },
    /// A row has more fields than the header. Remove the extra field, or quote a field that
    /// contains a comma.
    #[error(
        "{at}: unexpected extra field `{}`; the columns are {columns}",
        crate::clip::line(text)
    )]
    ExtraField {
        /// Where the extra field is.
        at: InputLocation,
        /// Its text.
        text: String,
        /// The expected columns.
        columns: String,
    },
    /// Two entries no horse has together (a knee above the elbow, a girth under twice the
    /// chest's width): one of the two rows is wrong.
    #[error("{at}: the sheet contradicts itself: {message} (the other row: line {other_line})")]
    Contradiction {
        /// The later of the two rows.
        at: InputLocation,
        /// The line of the other.
        other_line: usize,
        /// What is wrong, naming both with their values.
        message: String,
    },
    /// A height typed in hands that is not one (`14.4 hh`), or hands given for a
    /// measurement that is not a height.
    #[error("{at}: {message}")]
    Hands {
        /// Where.
        at: InputLocation,
        /// What is wrong, and what hands mean.
        message: String,
    },
    /// A value outside the range plausible for a horse. Check the unit (the message suggests
    /// one that would fit) and the reading.
    #[error("{at}: {}", range_message(&crate::clip::line(text), *unit, *min, *max, *id, *suggest))]
    OutOfRange {
        /// Where.
        at: InputLocation,
        /// The value as typed.
        text: String,
        /// The unit it was typed in.
        unit: Unit,
        /// Lower plausible bound, metres.
        min: f64,
        /// Upper plausible bound, metres.
        max: f64,
        /// The measurement whose range it is; `None` for a marker coordinate.
        id: Option<&'static str>,
        /// The units to suggest, when the rest of the sheet was looked at (a tape sheet:
        /// only those in which the value also fits the other entries' proportions);
        /// `None`: every unit in which the value is within the range.
        suggest: Option<UnitSet>,
    },
    /// The marker set lacks markers that a stage needs. Digitize the markers listed.
    #[error(
        "fewer markers than the morph needs: {} of the {required} it needs not taken: {}",
        missing.len(),
        missing.join(", ")
    )]
    MissingMarkers {
        /// The required ids that were not taken, in the order asked for.
        missing: Vec<String>,
        /// How many markers were required.
        required: usize,
    },
    /// An id given in code (to `set`, `get` or `require`) is not in the protocol.
    #[error("`{id}` is not a {} id of {}{hint}", sheet.what(), sheet.protocol_file())]
    NotInProtocol {
        /// Which protocol.
        sheet: SheetKind,
        /// The id.
        id: String,
        /// The closest protocol id, or empty.
        hint: String,
    },
    /// A value given in code is infinite or NaN.
    #[error("{id}: the value is not finite")]
    NotFinite {
        /// The id.
        id: String,
    },
}

impl InputError {
    /// Where in a sheet the error is, when it is about one place in one.
    pub fn location(&self) -> Option<&InputLocation> {
        match self {
            InputError::Encoding { at }
            | InputError::Header { at, .. }
            | InputError::Syntax { at, .. }
            | InputError::UnknownId { at, .. }
            | InputError::DuplicateId { at, .. }
            | InputError::Unit { at, .. }
            | InputError::NotANumber { at, .. }
            | InputError::Incomplete { at }
            | InputError::ExtraField { at, .. }
            | InputError::Hands { at, .. }
            | InputError::Contradiction { at, .. }
            | InputError::OutOfRange { at, .. } => Some(at),
            InputError::Read { .. }
            | InputError::MissingMarkers { .. }
            | InputError::NotInProtocol { .. }
            | InputError::NotFinite { .. } => None,
        }
    }
}

fn unknown_id_message(sheet: SheetKind, id: &str, hint: &str) -> String {
    if id.is_empty() {
        format!(
            "no id; the first column names a {} of {}",
            sheet.what(),
            sheet.protocol_file()
        )
    } else {
        format!(
            "`{id}` is not a {} id of {}{hint}",
            sheet.what(),
            sheet.protocol_file()
        )
    }
}

fn unit_message(found: &str) -> String {
    if found.is_empty() {
        "no unit; expected mm, cm, m or in".to_string()
    } else {
        UnknownUnit(found.to_string()).to_string()
    }
}

/// `192 m is outside 0.8-2.8 m for heart_girth; did you mean cm?`, with the range also in
/// the typed unit when that is not metres.
fn range_message(
    text: &str,
    unit: Unit,
    min: f64,
    max: f64,
    id: Option<&str>,
    suggest: Option<UnitSet>,
) -> String {
    let subject = match id {
        Some(id) => format!("for {id}"),
        None => "for a marker coordinate (any digitizer frame)".to_string(),
    };
    // Suggest the units that would have made the value plausible.
    let fits: Vec<&str> = match suggest {
        Some(units) => units.iter().map(Unit::name).collect(),
        None => units_within(text, unit, (min, max))
            .into_iter()
            .map(Unit::name)
            .collect(),
    };
    let hint = match fits.split_last() {
        None => String::new(),
        Some((last, [])) => format!("; did you mean {last}?"),
        Some((last, rest)) => format!("; did you mean {} or {last}?", rest.join(", ")),
    };
    let span = |lo: f64, hi: f64| {
        let sep = if lo < 0.0 { " to " } else { "-" };
        format!("{}{sep}{}", number(lo), number(hi))
    };
    if unit == Unit::M {
        format!("{text} m is outside {} m {subject}{hint}", span(min, max))
    } else {
        format!(
            "{text} {unit} is outside {} {unit} ({} m) {subject}{hint}",
            span(unit.from_metres(min), unit.from_metres(max)),
            span(min, max)
        )
    }
}

/// The units other than `unit` in which `text` is within `min..=max` metres.
fn units_within(text: &str, unit: Unit, (min, max): (f64, f64)) -> Vec<Unit> {
    Unit::ALL
        .into_iter()
        .filter(|u| {
            *u != unit
                && text
                    .parse::<f64>()
                    .is_ok_and(|v| (min..=max).contains(&u.to_metres(v)))
        })
        .collect()
}

/// A number for a message: four significant digits, no trailing zeros.
fn number(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// ` (did you mean `withers`?)` for the protocol id closest to `id`, or nothing when none
/// is close.
fn closest_id(id: &str, ids: &[&str]) -> String {
    let want = id.trim().to_ascii_lowercase().replace(['-', ' '], "_");
    if want.is_empty() {
        return String::new();
    }
    let best = ids
        .iter()
        .map(|k| (edit_distance(&want, k), *k))
        .min_by_key(|(d, _)| *d);
    let close = best.filter(|(d, _)| *d <= 2.max(want.chars().count() / 3));
    // Failing that, a protocol id that contains what was typed (`girth` -> `heart_girth`).
    let contained = || {
        ids.iter()
            .find(|k| want.chars().count() >= 4 && (k.contains(&want) || want.contains(*k)))
            .copied()
    };
    match close.map(|(_, k)| k).or_else(contained) {
        Some(k) => format!(" (did you mean `{k}`?)"),
        None => String::new(),
    }
}

/// Levenshtein distance between two strings, in characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let swap = if ca == *cb { 0 } else { 1 };
            cur[j + 1] = (prev[j] + swap).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// Reads a sheet's text, naming the file (and the line of the first invalid byte when it is
/// not UTF-8).
fn read_text(path: &Path) -> Result<String, InputError> {
    let bytes =
        crate::bounded::read(path, crate::bounded::SHEET).map_err(|source| InputError::Read {
            file: path.to_path_buf(),
            source,
        })?;
    String::from_utf8(bytes).map_err(|e| {
        let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = 1 + good.iter().filter(|b| **b == b'\n').count();
        let start = good.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
        let column = 1 + good[start..].iter().filter(|b| **b == b',').count();
        InputError::Encoding {
            at: InputLocation {
                file: path.to_path_buf(),
                line,
                column,
                field: "text",
            },
        }
    })
}

/// One data row of a sheet, its id already checked against the protocol and for
/// duplicates.
struct Row<'a> {
    file: &'a Path,
    line: usize,
    /// The id's position in the protocol.
    index: usize,
    /// The id.
    id: &'static str,
    record: &'a StringRecord,
    /// For each of the sheet's columns, its 0-based position in the record.
    positions: &'a [usize],
    sheet: SheetKind,
}

impl Row<'_> {
    /// The trimmed text of the sheet's column `k` (empty when the row is short).
    fn text(&self, k: usize) -> &str {
        self.record.get(self.positions[k]).unwrap_or("")
    }

    /// The location of the sheet's column `k` in this row.
    fn at(&self, k: usize) -> InputLocation {
        InputLocation {
            file: self.file.to_path_buf(),
            line: self.line,
            column: self.positions[k] + 1,
            field: self.sheet.columns()[k],
        }
    }

    /// The number in column `k`, or `None` when it is empty.
    fn number(&self, k: usize) -> Result<Option<f64>, InputError> {
        let text = self.text(k);
        if text.is_empty() {
            return Ok(None);
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            parsed => {
                let hint = if text.contains(',') && text.replace(',', ".").parse::<f64>().is_ok() {
                    "; use a decimal point"
                } else {
                    ""
                };
                Err(InputError::NotANumber {
                    at: self.at(k),
                    text: text.to_string(),
                    parsed: parsed.is_ok(),
                    hint: hint.to_string(),
                })
            }
        }
    }

    /// The unit in column `k`, which must be given.
    fn unit(&self, k: usize) -> Result<Unit, InputError> {
        let text = self.text(k);
        text.parse().map_err(|_| InputError::Unit {
            at: self.at(k),
            found: text.to_string(),
        })
    }

    /// Checks the unit in column `k` when one is typed (a row without values need not name
    /// one, but a typo there is still a typo).
    fn optional_unit(&self, k: usize) -> Result<(), InputError> {
        if self.text(k).is_empty() {
            Ok(())
        } else {
            self.unit(k).map(|_| ())
        }
    }

    /// `value` (typed in `unit` in column `k`) in metres, if within `min..=max` metres;
    /// otherwise an error naming the range and any unit that would have fitted.
    fn metres_within(
        &self,
        k: usize,
        value: f64,
        unit: Unit,
        (min, max): (f64, f64),
        id: Option<&'static str>,
    ) -> Result<f64, InputError> {
        let m = unit.to_metres(value);
        if (min..=max).contains(&m) {
            return Ok(m);
        }
        Err(InputError::OutOfRange {
            at: self.at(k),
            text: self.text(k).to_string(),
            unit,
            min,
            max,
            id,
            suggest: None,
        })
    }
}

/// Tokenizes `text` as a sheet of `kind`, checks the header and each row's id, and hands
/// every data row to `each`, stopping at the first error (in file order).
fn read_sheet(
    text: &str,
    file: &Path,
    kind: SheetKind,
    mut each: impl FnMut(&Row<'_>) -> Result<(), InputError>,
) -> Result<(), InputError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    // Comments are blanked here rather than by the csv crate, byte for byte, so that byte
    // offsets stay true (the crate's own line count skips comments and blank lines) and a
    // quote inside a comment cannot open a field.
    let blanked: String = text
        .split_inclusive('\n')
        .map(|l| {
            if l.trim_start().starts_with('#') {
                let body = l.trim_end_matches(['\r', '\n']);
                " ".repeat(body.len()) + &l[body.len()..]
            } else {
                l.to_string()
            }
        })
        .collect();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(blanked.as_bytes());
    let line_starts: Vec<usize> = std::iter::once(0)
        .chain(text.match_indices('\n').map(|(i, _)| i + 1))
        .collect();
    // A record's position is where the reader stood when it began, which can be before the
    // blank lines it skipped; its first byte is the first that is not a line end.
    let line_of = |p: Option<&csv::Position>| {
        let from = p.map_or(0, |p| p.byte() as usize);
        let skipped = blanked.get(from..).map_or(0, |rest| {
            rest.len() - rest.trim_start_matches(['\r', '\n']).len()
        });
        line_starts.partition_point(|s| *s <= from + skipped)
    };
    let at = |line: usize, column: usize, field: &'static str| InputLocation {
        file: file.to_path_buf(),
        line,
        column,
        field,
    };
    let ids = kind.ids();
    let mut first_line = vec![0usize; ids.len()];
    let mut positions: Option<Vec<usize>> = None;
    let mut record = StringRecord::new();
    loop {
        let more = reader.read_record(&mut record).map_err(|e| {
            let line = line_of(e.position());
            InputError::Syntax {
                at: at(line, 1, "row"),
                message: e.to_string(),
            }
        })?;
        if !more {
            break;
        }
        let line = line_of(record.position());
        // Blank rows (comments, and `,,,` from a spreadsheet) are skipped.
        if record.iter().all(str::is_empty) {
            continue;
        }
        let Some(positions) = &positions else {
            positions = Some(header_positions(&record, kind, |c, f| at(line, c, f))?);
            continue;
        };
        if let Some((i, extra)) = record
            .iter()
            .enumerate()
            .find(|(i, f)| !f.is_empty() && !positions.contains(i))
        {
            return Err(InputError::ExtraField {
                at: at(line, i + 1, "extra"),
                text: extra.to_string(),
                columns: kind.header(),
            });
        }
        let id = record.get(positions[0]).unwrap_or("");
        let id_at = || at(line, positions[0] + 1, "id");
        let Some(index) = ids.iter().position(|k| *k == id) else {
            return Err(InputError::UnknownId {
                at: id_at(),
                sheet: kind,
                id: id.to_string(),
                hint: closest_id(id, ids),
            });
        };
        if first_line[index] > 0 {
            return Err(InputError::DuplicateId {
                at: id_at(),
                id: id.to_string(),
                first_line: first_line[index],
            });
        }
        first_line[index] = line;
        each(&Row {
            file,
            line,
            index,
            id: ids[index],
            record: &record,
            positions,
            sheet: kind,
        })?;
    }
    if positions.is_none() {
        return Err(InputError::Header {
            at: at(1, 1, "header"),
            message: format!("no header; expected {}", kind.header()),
        });
    }
    Ok(())
}

/// For each of the sheet's columns, where the header puts it. Columns may come in any order;
/// names are matched ignoring case.
fn header_positions(
    header: &StringRecord,
    kind: SheetKind,
    at: impl Fn(usize, &'static str) -> InputLocation,
) -> Result<Vec<usize>, InputError> {
    let columns = kind.columns();
    let other = match kind {
        SheetKind::Markers => SheetKind::Tape,
        SheetKind::Tape => SheetKind::Markers,
    };
    let looks_like = if header
        .iter()
        .map(str::to_ascii_lowercase)
        .eq(other.columns().iter().map(|c| c.to_string()))
    {
        format!(" (this looks like a {} sheet)", other.what())
    } else {
        String::new()
    };
    let mut positions: Vec<Option<usize>> = vec![None; columns.len()];
    for (i, name) in header.iter().enumerate() {
        if name.is_empty() {
            continue;
        }
        let Some(k) = columns.iter().position(|c| c.eq_ignore_ascii_case(name)) else {
            return Err(InputError::Header {
                at: at(i + 1, "header"),
                message: format!(
                    "unexpected column `{}`; expected the header {}{looks_like}",
                    crate::clip::line(name),
                    kind.header()
                ),
            });
        };
        if positions[k].is_some() {
            return Err(InputError::Header {
                at: at(i + 1, "header"),
                message: format!("column `{}` appears twice", columns[k]),
            });
        }
        positions[k] = Some(i);
    }
    positions
        .iter()
        .zip(columns)
        .map(|(p, c)| {
            p.ok_or_else(|| InputError::Header {
                at: at(header.len() + 1, "header"),
                message: format!(
                    "no column `{c}`; expected the header {}{looks_like}",
                    kind.header()
                ),
            })
        })
        .collect()
}

/// Helpers shared by the sheets' unit tests.
#[cfg(test)]
mod testutil {
    use super::InputError;

    /// The error's location as (line, column, field), and its whole message.
    pub fn fails<T: std::fmt::Debug>(r: Result<T, InputError>) -> ((usize, usize, String), String) {
        let e = r.unwrap_err();
        let at = e.location().expect("a located error").clone();
        ((at.line, at.column, at.field.to_string()), e.to_string())
    }

    /// horse-anatomy.md §2.6's three breed sets (Shetland pony, riding horse, Percheron),
    /// metres.
    pub const BREED_SETS: [&[(&str, f64)]; 3] = [
        &[
            ("withers_height", 1.02),
            ("croup_height", 1.03),
            ("body_length", 1.10),
            ("heart_girth", 1.35),
            ("fore_cannon_circumference", 0.14),
            ("chest_width", 0.30),
            ("hip_width", 0.36),
            ("head_length", 0.42),
            ("neck_length", 0.50),
        ],
        &[
            ("withers_height", 1.63),
            ("croup_height", 1.64),
            ("body_length", 1.65),
            ("heart_girth", 1.92),
            ("fore_cannon_circumference", 0.205),
            ("chest_width", 0.42),
            ("hip_width", 0.54),
            ("head_length", 0.60),
            ("neck_length", 0.85),
            ("croup_length", 0.52),
            ("head_width", 0.204),
        ],
        &[
            ("withers_height", 1.65),
            ("croup_height", 1.65),
            ("body_length", 1.72),
            ("heart_girth", 2.12),
            ("fore_cannon_circumference", 0.245),
            ("chest_width", 0.55),
            ("hip_width", 0.64),
            ("head_length", 0.64),
            ("neck_length", 0.80),
        ],
    ];

    /// A location as [`fails`] returns it.
    pub fn loc(line: usize, column: usize, field: &str) -> (usize, usize, String) {
        (line, column, field.to_string())
    }

    /// Checks that two id-ordered listings take the same ids, with values `close`.
    pub fn same<T: Copy + std::fmt::Debug>(
        a: impl Iterator<Item = (&'static str, Option<T>)>,
        b: impl Iterator<Item = (&'static str, Option<T>)>,
        close: impl Fn(T, T) -> bool,
    ) -> Result<(), String> {
        for ((id, a), (id_b, b)) in a.zip(b) {
            let ok = id == id_b
                && match (a, b) {
                    (Some(a), Some(b)) => close(a, b),
                    (None, None) => true,
                    _ => false,
                };
            if !ok {
                return Err(format!("{id}: {a:?} vs {id_b}: {b:?}"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_ids_catch_typos_case_and_missing_prefixes() {
        let ids = SheetKind::Markers.ids();
        assert_eq!(closest_id("Withers", ids), " (did you mean `withers`?)");
        assert_eq!(
            closest_id("l_tuber_coxe", ids),
            " (did you mean `l_tuber_coxae`?)"
        );
        assert_eq!(
            closest_id("tuber_coxae", ids),
            " (did you mean `l_tuber_coxae`?)"
        );
        assert_eq!(closest_id("zzzzzzzz", ids), "");
        let tape = SheetKind::Tape.ids();
        assert_eq!(closest_id("girth", tape), " (did you mean `heart_girth`?)");
        assert_eq!(
            closest_id("withers", tape),
            " (did you mean `withers_height`?)"
        );
    }

    #[test]
    fn numbers_in_messages_keep_four_significant_digits() {
        assert_eq!(number(0.8), "0.8");
        assert_eq!(number(80.000_000_000_01), "80");
        assert_eq!(number(2.8 / 0.0254), "110.2");
        assert_eq!(number(-1000.0), "-1000");
        assert_eq!(number(0.04), "0.04");
        assert_eq!(number(0.0), "0");
    }

    #[test]
    fn edit_distance_counts_single_edits() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("abc", "abc"), 0);
    }

    #[test]
    fn lines_count_blank_lines_comments_with_quotes_and_quoted_line_breaks() {
        let text = "# sheet \"A\", pony\n\nid,value,unit\n\n\n\"neck_\nlength\",1,m\n  \n# \"\nwithers_height,x,cm\n";
        let e = parse_tape(text, Path::new("t.csv")).unwrap_err();
        // The quoted id spans lines 6 and 7; it is reported where it starts.
        assert_eq!(e.location().map(|a| a.line), Some(6), "{e}");
        let text =
            "id,value,unit\n\n\n\"head_length\",\"0.6\",m\n  \n# \"\n\r\nwithers_height,x,cm\n";
        let e = parse_tape(text, Path::new("t.csv")).unwrap_err();
        assert_eq!(
            e.location().map(|a| (a.line, a.column)),
            Some((8, 2)),
            "{e}"
        );
    }

    #[test]
    fn a_file_that_is_not_utf8_is_named_with_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tape.csv");
        std::fs::write(&path, b"id,value,unit\nheart_girth,1\xe9,cm\n").unwrap();
        let e = load_tape(&path).unwrap_err();
        let at = e.location().unwrap();
        assert_eq!((at.line, at.column), (2, 2));
        assert!(
            e.to_string()
                .ends_with("not UTF-8 text; save the sheet as UTF-8 CSV")
        );
        let e = load_tape(&dir.path().join("nope.csv")).unwrap_err();
        assert!(matches!(e, InputError::Read { .. }), "{e}");
        assert!(e.to_string().starts_with("cannot read "), "{e}");
    }
}

#[cfg(test)]
mod no_panic {
    use super::*;
    use proptest::prelude::*;

    /// Text that looks like a sheet: the real headers, ids, numbers, units, quotes,
    /// comments and line ends in any mixture, so that the parsers' deeper paths are reached.
    fn sheetish() -> impl Strategy<Value = String> {
        let token = prop_oneof![
            Just("id,x,y,z,unit\n".to_string()),
            Just("id,value,unit\n".to_string()),
            Just(",".to_string()),
            Just("\n".to_string()),
            Just("\r\n".to_string()),
            Just("\"".to_string()),
            Just("#".to_string()),
            Just(" ".to_string()),
            proptest::sample::select(SheetKind::Markers.ids().to_vec()).prop_map(str::to_string),
            proptest::sample::select(SheetKind::Tape.ids().to_vec()).prop_map(str::to_string),
            proptest::sample::select(vec!["mm", "cm", "m", "in", "km", "", "M"])
                .prop_map(str::to_string),
            any::<f64>().prop_map(|v| v.to_string()),
            (-3000.0f64..3000.0).prop_map(|v| v.to_string()),
            "[a-z0-9_.,\"#\\- ]{0,8}",
        ];
        proptest::collection::vec(token, 0..60).prop_map(|t| t.concat())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn any_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let text = String::from_utf8_lossy(&bytes);
            let _ = parse_markers(&text, Path::new("m.csv")).map_err(|e| e.to_string());
            let _ = parse_tape(&text, Path::new("t.csv")).map_err(|e| e.to_string());
        }

        #[test]
        fn any_text_never_panics(text in "\\PC*") {
            let _ = parse_markers(&text, Path::new("m.csv")).map_err(|e| e.to_string());
            let _ = parse_tape(&text, Path::new("t.csv")).map_err(|e| e.to_string());
        }

        #[test]
        fn sheet_like_text_never_panics_and_errors_are_located(text in sheetish()) {
            for r in [
                parse_markers(&text, Path::new("m.csv")).map(|_| ()),
                parse_tape(&text, Path::new("t.csv")).map(|_| ()),
            ] {
                if let Err(e) = r {
                    let at = e.location();
                    prop_assert!(at.is_some_and(|a| a.line >= 1 && a.column >= 1), "{e}");
                    prop_assert!(!e.to_string().is_empty());
                }
            }
        }
    }
}
