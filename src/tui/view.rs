//! What the capture screen shows, as plain data: the capture loop fills a [`CaptureView`]
//! from the session, and [`super::draw`] turns it into widgets. Keeping the two apart lets
//! the screens be tested with ratatui's `TestBackend` from hand-made views.

/// Which protocol is being walked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The 89 marker points, from an arm or typed.
    Markers,
    /// The 30 tape measurements.
    Tape,
}

/// One protocol entry as the screen lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Protocol id.
    pub id: String,
    /// Taken, skipped, or still to do.
    pub state: RowState,
    /// Flagged by the report (drawn in red).
    pub flagged: bool,
    /// The value entered, as shown (`110 cm`; tape entries only).
    pub value: Option<String>,
}

/// Where an entry stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowState {
    /// Not taken yet.
    Todo,
    /// Taken.
    Taken,
    /// Skipped by the operator.
    Skipped,
}

/// A point of the side-view diagram: canonical side-view coordinates (z along the body,
/// y up, metres) so the diagram does not depend on the digitizer frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiagramPoint {
    /// Along the body (+ toward the head), metres.
    pub z: f64,
    /// Height, metres.
    pub y: f64,
    /// How to draw it.
    pub kind: PointKind,
    /// On the far side of the horse from the viewer (a left-side point seen from the
    /// right): drawn faint, so the near side's points are not hidden behind it.
    pub far: bool,
}

/// Which side of the horse the side-view diagram is seen from: the side of the current
/// marker, so that a right-side landmark is shown on the right side.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DiagramSide {
    /// From the left, head on the left (midline and left-side markers).
    #[default]
    Left,
    /// From the right, head on the right (right-side markers).
    Right,
}

impl DiagramSide {
    /// The side a marker id is seen from: `r_…` from the right, every other from the left.
    pub fn of(id: &str) -> DiagramSide {
        if id.starts_with("r_") {
            DiagramSide::Right
        } else {
            DiagramSide::Left
        }
    }

    /// Whether marker `id` is on the far side of the horse seen from this side.
    pub fn far(self, id: &str) -> bool {
        match self {
            DiagramSide::Left => id.starts_with("r_"),
            DiagramSide::Right => id.starts_with("l_"),
        }
    }
}

/// The kinds of diagram point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointKind {
    /// A protocol landmark not yet taken (faint).
    Todo,
    /// A captured point.
    Taken,
    /// A captured point the report flags (red).
    Flagged,
    /// The current marker (highlighted).
    Current,
}

/// The report panel's content.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReportPanel {
    /// R.m.s. marker residual, millimetres, and as % of body length.
    pub rms_mm: Option<f64>,
    /// The same, % of body length.
    pub rms_pct: Option<f64>,
    /// Flagged ids with their reasons.
    pub flagged: Vec<(String, String)>,
    /// Ids estimated rather than measured.
    pub estimated: usize,
    /// A morph is running in the background: its label (e.g. "morphing 42 markers").
    pub busy: Option<String>,
    /// When the last morph finished, milliseconds it took.
    pub last_ms: Option<f64>,
    /// Why there is no fit yet, and what it still needs.
    pub no_fit: Option<String>,
}

/// Every entry is taken or skipped: what the session ends with.
#[derive(Clone, Debug, PartialEq)]
pub struct EndState {
    /// Entries taken.
    pub taken: usize,
    /// Entries in the protocol.
    pub total: usize,
    /// Ids skipped.
    pub skipped: Vec<String>,
    /// The outputs are written.
    pub written: bool,
}

/// The live state of the source: the arm's tip and pedal, or the typed entry.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SourcePanel {
    /// Short name of the source: "MicroScribe 3DX on /dev/ttyUSB0", "emulated arm", "typed".
    pub name: String,
    /// Live tip, millimetres in the first base frame, when an arm is connected.
    pub tip_mm: Option<[f64; 3]>,
    /// Pedal held.
    pub pedal: bool,
    /// The text being typed (typed and tape sources).
    pub input: Option<String>,
    /// The arm is disconnected: what happened (capture is paused).
    pub disconnected: Option<String>,
}

/// Everything the capture screen draws.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureView {
    /// Markers or tape.
    pub mode: Mode,
    /// The protocol, in capture order, with where each entry stands.
    pub rows: Vec<Row>,
    /// Index of the current entry in `rows`.
    pub current: usize,
    /// The current entry's landmark or definition.
    pub description: String,
    /// The current entry's role or instrument ("bony landmark", "tape", ...).
    pub role: String,
    /// The side-view diagram's points (markers mode; empty for tape).
    pub diagram: Vec<DiagramPoint>,
    /// The horse's filled side outline under the diagram's points (same coordinates).
    pub outline: Vec<(f64, f64)>,
    /// The side the diagram is seen from.
    pub diagram_side: DiagramSide,
    /// The current marker's side in large type over the diagram: `LEFT`, `RIGHT` or
    /// `MIDLINE` (empty for tape).
    pub side_word: String,
    /// The source's live state.
    pub source: SourcePanel,
    /// How far the last capture was from where the fit of the others expects it, cm.
    pub last_distance_cm: Option<f64>,
    /// The status line: "CHECK l_tuber_ischii: 8.1 cm from where the fit expects it",
    /// prompts, errors.
    pub status: String,
    /// Whether the status line is a warning (drawn in red or reverse video).
    pub status_is_warning: bool,
    /// The report panel.
    pub report: ReportPanel,
    /// Re-basing in progress: markers re-taken from the new base so far, and the fit's
    /// r.m.s. (mm) once three are in.
    pub rebase: Option<(usize, Option<f64>)>,
    /// The outstanding CHECK, with its distance and limit, until it is retaken or kept.
    pub check: Option<String>,
    /// The end of the session, once every entry is taken or skipped.
    pub end: Option<EndState>,
    /// Tape: the weight by the girth and length formula once both are entered, kg
    /// ([`crate::weight::formula_kg`]).
    pub weight_kg: Option<f64>,
    /// What the keys do now (the hint bar and the help are made from it).
    pub keys: crate::tui::keys::KeyContext,
    /// The help overlay is open.
    pub help: bool,
    /// Draw without colour (NO_COLOR).
    pub no_color: bool,
}

/// The side view's filled outline: the skin's vertices (world frame, scaled by `k` to the
/// canonical's size) binned into 2 cm cells of the side plane (z along the body, y up), the
/// centres of the cells any vertex falls in.
pub fn side_outline(positions: &[glam::DVec3], k: f64) -> Vec<(f64, f64)> {
    const CELL: f64 = 0.02;
    let mut cells: Vec<(i32, i32)> = positions
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| {
            let q = *p * k;
            (
                (q.z / CELL).floor().clamp(-1e6, 1e6) as i32,
                (q.y / CELL).floor().clamp(-1e6, 1e6) as i32,
            )
        })
        .collect();
    cells.sort_unstable();
    cells.dedup();
    cells
        .into_iter()
        .map(|(z, y)| ((f64::from(z) + 0.5) * CELL, (f64::from(y) + 0.5) * CELL))
        .collect()
}

impl CaptureView {
    /// Entries taken.
    pub fn taken(&self) -> usize {
        self.rows
            .iter()
            .filter(|r| r.state == RowState::Taken)
            .count()
    }
}
