//! Errors in a creature spec, each naming the file, line and field, with how to fix it.

use std::path::PathBuf;

/// Where in the spec something went wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpecLocation {
    /// The spec file.
    pub file: PathBuf,
    /// 1-based line, 0 when unknown.
    pub line: usize,
    /// The field (TOML key) concerned.
    pub field: String,
}

impl std::fmt::Display for SpecLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.line > 0 {
            write!(
                f,
                "{}:{}: field `{}`",
                self.file.display(),
                self.line,
                self.field
            )
        } else {
            write!(f, "{}: field `{}`", self.file.display(), self.field)
        }
    }
}

/// A spec that cannot be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SpecError {
    /// A spec file could not be read. Check the `--spec` directory.
    #[error("cannot read {}: {source}", file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// The IO error.
        source: std::io::Error,
    },
    /// Not valid TOML, or a value of the wrong type (e.g. a malformed number).
    #[error("{at}: {}", crate::clip::message(message))]
    Syntax {
        /// Where.
        at: SpecLocation,
        /// What the parser expected.
        message: String,
    },
    /// Two parts share a name. Rename one of them.
    #[error(
        "{at}: duplicate name `{}` (first defined on line {first_line})",
        crate::clip::line(name)
    )]
    Duplicate {
        /// Where the second definition is.
        at: SpecLocation,
        /// The name.
        name: String,
        /// Line of the first definition.
        first_line: usize,
    },
    /// A reference to a segment, muscle or zone that the spec does not define.
    #[error(
        "{at}: `{}` is not a defined {kind}{}",
        crate::clip::line(name),
        crate::clip::message(hint)
    )]
    Unknown {
        /// Where the reference is.
        at: SpecLocation,
        /// What kind of thing was referred to.
        kind: &'static str,
        /// The name used.
        name: String,
        /// A suggestion, e.g. the closest defined name.
        hint: String,
    },
    /// A marker id that is not in the marker protocol (protocols/markers.csv).
    #[error(
        "{at}: marker id `{}` is not in the marker protocol{}",
        crate::clip::line(id),
        crate::clip::message(hint)
    )]
    UnknownMarker {
        /// Where.
        at: SpecLocation,
        /// The id.
        id: String,
        /// The closest protocol id.
        hint: String,
    },
    /// The protocol has markers that the spec does not place.
    #[error("{file}: the spec places no marker for {missing:?}; add a [[marker]] for each", file = file.display())]
    MissingMarkers {
        /// The markers file.
        file: PathBuf,
        /// Protocol ids without a marker.
        missing: Vec<String>,
    },
    /// A spec whose build would exceed the memory budget (too fine a grid, parts far apart).
    #[error("{message}")]
    TooLarge {
        /// What would be needed, the budget, and what to change.
        message: String,
    },
    /// A value that parses but cannot be used (zero length, negative radius, ...).
    #[error("{at}: {}", crate::clip::message(message))]
    Invalid {
        /// Where.
        at: SpecLocation,
        /// What is wrong and what is expected.
        message: String,
    },
}
