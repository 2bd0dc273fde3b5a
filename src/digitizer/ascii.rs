//! Point streams that arrive as text: lines typed by the MicroScribe Utility Software (MUS,
//! microscribe-hci.md §5.1: 2–9 numbers separated by commas, spaces or tabs, ending in CR
//! or LF) and Polhemus FASTRAK ASCII records (§5.3: `0`, station, error code, then fixed-width
//! items). Both readers are streaming (`push` bytes, `next` items); errors name the line, the
//! byte offset and what was expected, and a bad line never stops the stream.

use super::LengthUnit;
use serde::{Deserialize, Serialize};

/// Longest line kept; longer ones are reported and skipped (garbage without newlines must
/// not grow memory).
pub const MAX_LINE: usize = 512;

/// What was wrong with one line of text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AsciiError {
    /// A field is not a number (or a FASTRAK field is malformed).
    #[error("line {line}, byte {offset}: {found:?}: expected {expected}")]
    BadField {
        /// 1-based line number.
        line: usize,
        /// Stream byte offset of the field.
        offset: u64,
        /// The field's text.
        found: String,
        /// What the format needs there.
        expected: String,
    },
    /// A MUS line with too few or too many numbers.
    #[error("line {line}, byte {offset}: {got} number(s): expected 2 to 9")]
    WrongCount {
        /// 1-based line number.
        line: usize,
        /// Stream byte offset of the line.
        offset: u64,
        /// Numbers found.
        got: usize,
    },
    /// A line longer than [`MAX_LINE`] bytes; the rest of it is skipped.
    #[error(
        "line {line}, byte {offset}: longer than {MAX_LINE} bytes: expected a line ending (CR or LF)"
    )]
    TooLong {
        /// 1-based line number.
        line: usize,
        /// Stream byte offset of the line.
        offset: u64,
    },
    /// A byte that is not printable ASCII.
    #[error("line {line}, byte {offset}: byte 0x{byte:02X}: expected printable ASCII")]
    NotText {
        /// 1-based line number.
        line: usize,
        /// Stream byte offset of the byte.
        offset: u64,
        /// The byte.
        byte: u8,
    },
}

/// A complete line of text with its position.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Line {
    /// 1-based line number.
    pub number: usize,
    /// Stream byte offset of its first byte.
    pub offset: u64,
    /// Its bytes, without the terminator.
    pub bytes: Vec<u8>,
}

/// Splits a byte stream into lines on CR, LF or CRLF, the same however the bytes are chunked.
#[derive(Debug, Clone, Default)]
pub struct LineSplitter {
    cur: Vec<u8>,
    start: u64,
    pos: u64,
    line: usize,
    after_cr: bool,
    too_long: bool,
    ready: std::collections::VecDeque<Result<Line, AsciiError>>,
}

impl LineSplitter {
    /// An empty splitter.
    pub fn new() -> Self {
        Self {
            line: 1,
            ..Self::default()
        }
    }

    /// Appends bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.pos += 1;
            if b == b'\n' && std::mem::take(&mut self.after_cr) {
                self.start = self.pos;
                continue;
            }
            if b == b'\r' || b == b'\n' {
                self.after_cr = b == b'\r';
                if !self.too_long {
                    let bytes = std::mem::take(&mut self.cur);
                    self.ready.push_back(Ok(Line {
                        number: self.line,
                        offset: self.start,
                        bytes,
                    }));
                }
                self.cur.clear();
                self.too_long = false;
                self.line += 1;
                self.start = self.pos;
                continue;
            }
            self.after_cr = false;
            if self.too_long {
                continue;
            }
            if self.cur.len() == MAX_LINE {
                self.too_long = true;
                self.cur.clear();
                self.ready.push_back(Err(AsciiError::TooLong {
                    line: self.line,
                    offset: self.start,
                }));
                continue;
            }
            self.cur.push(b);
        }
    }

    /// Ends the stream: a last line without a terminator is returned too.
    pub fn finish(&mut self) {
        if !self.cur.is_empty() && !self.too_long {
            let bytes = std::mem::take(&mut self.cur);
            self.ready.push_back(Ok(Line {
                number: self.line,
                offset: self.start,
                bytes,
            }));
        }
    }

    /// The next complete line, or `None` if more bytes are needed.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Result<Line, AsciiError>> {
        self.ready.pop_front()
    }
}

/// Rejects lines holding non-printable bytes (tabs allowed).
fn check_text(line: &Line) -> Result<&str, AsciiError> {
    if let Some(i) = line
        .bytes
        .iter()
        .position(|&b| !(b == b'\t' || (0x20..0x7F).contains(&b)))
    {
        return Err(AsciiError::NotText {
            line: line.number,
            offset: line.offset + i as u64,
            byte: line.bytes[i],
        });
    }
    // Only printable ASCII is left, so this cannot fail.
    std::str::from_utf8(&line.bytes).map_err(|_| AsciiError::NotText {
        line: line.number,
        offset: line.offset,
        byte: 0,
    })
}

/// One point typed by MUS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AsciiPoint {
    /// 1-based line number.
    pub line: usize,
    /// Tip in millimetres (z = 0 for an XY-only line).
    pub tip_mm: [f64; 3],
    /// Values after x, y, z, as typed (orientation angles, IJK).
    pub extra: Vec<f64>,
    /// The stylus approach vector IJK, when the line has 9 values (§5.1).
    pub ijk: Option<[f64; 3]>,
}

/// Reads MUS lines (§5.1) in the unit the user states.
#[derive(Debug, Clone)]
pub struct MusReader {
    lines: LineSplitter,
    unit: LengthUnit,
}

impl MusReader {
    /// A reader whose coordinates are in `unit`.
    pub fn new(unit: LengthUnit) -> Self {
        Self {
            lines: LineSplitter::new(),
            unit,
        }
    }

    /// Appends bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.lines.push(bytes);
    }

    /// Ends the stream (a last unterminated line counts).
    pub fn finish(&mut self) {
        self.lines.finish();
    }

    /// The next point or error; `None` when more bytes are needed. Blank lines are skipped.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Result<AsciiPoint, AsciiError>> {
        loop {
            let line = match self.lines.next()? {
                Ok(l) => l,
                Err(e) => return Some(Err(e)),
            };
            match self.parse(&line) {
                Ok(Some(p)) => return Some(Ok(p)),
                Ok(None) => continue,
                Err(e) => return Some(Err(e)),
            }
        }
    }

    fn parse(&self, line: &Line) -> Result<Option<AsciiPoint>, AsciiError> {
        let text = check_text(line)?;
        let mut values = Vec::new();
        let mut at = 0usize;
        for field in text.split([',', ' ', '\t']) {
            let start = at;
            at += field.len() + 1;
            if field.is_empty() {
                continue;
            }
            match field.parse::<f64>() {
                Ok(v) if v.is_finite() => values.push(v),
                _ => {
                    return Err(AsciiError::BadField {
                        line: line.number,
                        offset: line.offset + start as u64,
                        found: field.to_string(),
                        expected: "a decimal number (fields separated by commas, spaces or tabs)"
                            .into(),
                    });
                }
            }
        }
        if values.is_empty() {
            return Ok(None);
        }
        if !(2..=9).contains(&values.len()) {
            return Err(AsciiError::WrongCount {
                line: line.number,
                offset: line.offset,
                got: values.len(),
            });
        }
        let mm = |v: f64| self.unit.to_mm(v);
        let tip_mm = [
            mm(values[0]),
            mm(values[1]),
            values.get(2).map_or(0.0, |&z| mm(z)),
        ];
        let extra = values.get(3..).map(<[f64]>::to_vec).unwrap_or_default();
        let ijk = (values.len() == 9).then(|| [values[6], values[7], values[8]]);
        Ok(Some(AsciiPoint {
            line: line.number,
            tip_mm,
            extra,
            ijk,
        }))
    }
}

/// One FASTRAK ASCII record (§5.3).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FastrakRecord {
    /// 1-based line number.
    pub line: usize,
    /// Station number character ('1'–'4').
    pub station: char,
    /// The system error code, `None` when it is a blank.
    pub error_code: Option<char>,
    /// Item 2: position in millimetres.
    pub position_mm: Option<[f64; 3]>,
    /// Item 4: azimuth, elevation, roll in degrees.
    pub angles_deg: Option<[f64; 3]>,
    /// Items 5, 6, 7: direction cosines, in the order listed.
    pub cosines: Vec<[f64; 3]>,
    /// Item 11: quaternion.
    pub quaternion: Option<[f64; 4]>,
    /// Item 16: stylus switch.
    pub switch: Option<bool>,
}

/// Reads FASTRAK records with a given output list (the `O` command's items, §5.3).
#[derive(Debug, Clone)]
pub struct FastrakReader {
    lines: LineSplitter,
    items: Vec<u8>,
    unit: LengthUnit,
}

impl FastrakReader {
    /// FASTRAK's default list `2,4,1` (position, angles, CR LF) in inches (FTK p. 38).
    pub fn new() -> Self {
        Self::with_items(vec![2, 4, 1], LengthUnit::In)
    }

    /// A reader for output list `items` (codes 0, 1, 2, 4, 5, 6, 7, 11, 16) with positions in
    /// `unit`. Unknown codes are refused.
    pub fn try_with_items(items: Vec<u8>, unit: LengthUnit) -> Result<Self, String> {
        if let Some(bad) = items
            .iter()
            .find(|i| ![0, 1, 2, 4, 5, 6, 7, 11, 16].contains(*i))
        {
            return Err(format!(
                "FASTRAK item {bad} not supported: expected 0, 1, 2, 4, 5, 6, 7, 11 or 16"
            ));
        }
        Ok(Self::with_items(items, unit))
    }

    fn with_items(items: Vec<u8>, unit: LengthUnit) -> Self {
        Self {
            lines: LineSplitter::new(),
            items,
            unit,
        }
    }

    /// Appends bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.lines.push(bytes);
    }

    /// Ends the stream.
    pub fn finish(&mut self) {
        self.lines.finish();
    }

    /// The next record or error; `None` when more bytes are needed. Blank lines are skipped.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Result<FastrakRecord, AsciiError>> {
        loop {
            let line = match self.lines.next()? {
                Ok(l) => l,
                Err(e) => return Some(Err(e)),
            };
            if line.bytes.iter().all(|b| b.is_ascii_whitespace()) {
                continue;
            }
            return Some(self.parse(&line));
        }
    }

    fn parse(&self, line: &Line) -> Result<FastrakRecord, AsciiError> {
        let text = check_text(line)?.as_bytes();
        let bad = |at: usize, len: usize, expected: String| AsciiError::BadField {
            line: line.number,
            offset: line.offset + at as u64,
            found: String::from_utf8_lossy(&text[at.min(text.len())..(at + len).min(text.len())])
                .into_owned(),
            expected,
        };
        if text.len() < 3 || text[0] != b'0' {
            return Err(bad(
                0,
                3,
                "a record header: '0', station, error code".into(),
            ));
        }
        let mut rec = FastrakRecord {
            line: line.number,
            station: char::from(text[1]),
            error_code: (text[2] != b' ').then(|| char::from(text[2])),
            ..FastrakRecord::default()
        };
        let mut at = 3;
        let field = |at: &mut usize, what: &str| -> Result<f64, AsciiError> {
            let f = text
                .get(*at..*at + 7)
                .ok_or_else(|| bad(*at, 7, format!("a 7-character field ({what})")))?;
            let s = std::str::from_utf8(f).unwrap_or("").trim();
            let v = s.parse::<f64>().ok().filter(|v| v.is_finite());
            let v = v.ok_or_else(|| bad(*at, 7, format!("a number like 'Sxxx.xx' ({what})")))?;
            *at += 7;
            Ok(v)
        };
        for &item in &self.items {
            match item {
                0 => at += 1,
                1 => break,
                2 => {
                    let p = [
                        field(&mut at, "x")?,
                        field(&mut at, "y")?,
                        field(&mut at, "z")?,
                    ];
                    rec.position_mm = Some(p.map(|v| self.unit.to_mm(v)));
                }
                4 => {
                    rec.angles_deg = Some([
                        field(&mut at, "azimuth")?,
                        field(&mut at, "elevation")?,
                        field(&mut at, "roll")?,
                    ]);
                }
                5..=7 => {
                    let c = [
                        field(&mut at, "cosine")?,
                        field(&mut at, "cosine")?,
                        field(&mut at, "cosine")?,
                    ];
                    rec.cosines.push(c);
                }
                11 => {
                    let mut q = [0.0; 4];
                    for v in &mut q {
                        *v = field(&mut at, "quaternion")?;
                    }
                    rec.quaternion = Some(q);
                }
                _ => {
                    let s = text.get(at).copied();
                    rec.switch = match s {
                        Some(b'0') => Some(false),
                        Some(b'1') => Some(true),
                        _ => return Err(bad(at, 1, "the stylus switch, '0' or '1'".into())),
                    };
                    at += 1;
                }
            }
        }
        Ok(rec)
    }
}

impl Default for FastrakReader {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mus_all(input: &[u8]) -> Vec<Result<AsciiPoint, AsciiError>> {
        let mut r = MusReader::new(LengthUnit::Mm);
        r.push(input);
        r.finish();
        std::iter::from_fn(|| r.next()).collect()
    }

    #[test]
    fn mus_formats_from_the_reference() {
        let text = "1.25,2.5,3.75\r\n4.0000 5.0000 6.0000 \n\t\t7.0\t8.0\t9.0\t\r10,11\n1 2 3 4 5 6 0 0 1\n";
        let got: Vec<AsciiPoint> = mus_all(text.as_bytes())
            .into_iter()
            .map(Result::unwrap)
            .collect();
        assert_eq!(got.len(), 5);
        assert_eq!(got[0].tip_mm, [1.25, 2.5, 3.75]);
        assert_eq!(got[2].tip_mm, [7.0, 8.0, 9.0]);
        assert_eq!(got[3].tip_mm, [10.0, 11.0, 0.0]);
        assert_eq!(got[4].ijk, Some([0.0, 0.0, 1.0]));
        assert_eq!(
            got.iter().map(|p| p.line).collect::<Vec<_>>(),
            [1, 2, 3, 4, 5]
        );
    }

    #[test]
    fn mus_errors_name_line_and_offset_and_go_on() {
        let got = mus_all(b"1,2,3\nx1,2,3\n1\n\x01\x02\n4,5,6");
        assert!(got[0].is_ok());
        assert_eq!(
            got[1],
            Err(AsciiError::BadField {
                line: 2,
                offset: 6,
                found: "x1".into(),
                expected: "a decimal number (fields separated by commas, spaces or tabs)".into()
            })
        );
        assert_eq!(
            got[2],
            Err(AsciiError::WrongCount {
                line: 3,
                offset: 13,
                got: 1
            })
        );
        assert_eq!(
            got[3],
            Err(AsciiError::NotText {
                line: 4,
                offset: 15,
                byte: 1
            })
        );
        assert_eq!(got[4].as_ref().unwrap().tip_mm, [4.0, 5.0, 6.0]);
    }

    #[test]
    fn inches_are_converted() {
        let mut r = MusReader::new(LengthUnit::In);
        r.push(b"1,2,3\n");
        let tip = r.next().unwrap().unwrap().tip_mm;
        for (g, w) in tip.iter().zip([25.4, 50.8, 76.2]) {
            assert!((g - w).abs() < 1e-9);
        }
    }

    #[test]
    fn fastrak_default_record() {
        let mut r = FastrakReader::new();
        r.push(b"01   12.34 -45.67-123.45  90.00   0.00 180.00\r\n");
        r.push(b"02E   1.00   2.00\r\n");
        let rec = r.next().unwrap().unwrap();
        assert_eq!(rec.station, '1');
        assert_eq!(rec.error_code, None);
        let p = rec.position_mm.unwrap();
        assert!((p[0] - 12.34 * 25.4).abs() < 1e-9 && (p[2] + 123.45 * 25.4).abs() < 1e-9);
        assert_eq!(rec.angles_deg, Some([90.0, 0.0, 180.0]));
        match r.next().unwrap() {
            Err(AsciiError::BadField {
                line: 2, offset, ..
            }) => assert_eq!(offset, 47 + 17),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn overlong_lines_are_reported_once() {
        let mut input = vec![b'1'; 2000];
        input.extend(b"\n1,2,3\n");
        let got = mus_all(&input);
        assert!(matches!(
            got[0],
            Err(AsciiError::TooLong { line: 1, offset: 0 })
        ));
        assert_eq!(got[1].as_ref().unwrap().line, 2);
        assert_eq!(got.len(), 2);
    }
}
