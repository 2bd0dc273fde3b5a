//! The capture screen as a state machine: events in (a key, a source's report, a finished
//! morph, the outputs written), commands out (to the source, to the morph worker, to write
//! the outputs). It holds no terminal and no threads; what it changes in the session it
//! journals first ([`Record`]) and applies after, so a resumed session is the same state
//! by construction. `canter capture` wires it to crossterm, the source and the worker; the
//! tests drive it with scripted events and draw it with ratatui's `TestBackend`.

use super::journal::{Entry, JournalError, Record};
use super::outputs::SessionOutputs;
use super::predict;
use super::session::{Mode, Session};
use super::source::{SourceCommand, SourceEvent};
use super::worker::{Job, Outcome};
use crate::model::Canonical;
use crate::report::Input;
use crate::tui::keys::{Action, Key, KeyContext};
use crate::tui::view::{
    CaptureView, DiagramPoint, DiagramSide, EndState, Mode as ViewMode, PointKind, ReportPanel,
    Row, RowState, SourcePanel,
};
use glam::DVec3;
use std::sync::Arc;
use std::time::Duration;

/// The longest typed entry: a point with its unit, or a measurement, fits many times over.
const INPUT_MAX: usize = 120;

/// What kind of source feeds the session: it decides which keys work and whether a
/// resumed base is confirmed by a touch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceKind {
    /// A real arm on a serial port.
    Arm,
    /// The emulated arm.
    Emulated,
    /// A recorded session played back.
    Replay,
    /// Points typed by the arm's own software into a file or pipe.
    Text,
    /// Coordinates typed on the keyboard.
    Typed,
    /// Tape measurements typed on the keyboard.
    Tape,
}

impl SourceKind {
    fn typing(self) -> bool {
        matches!(self, SourceKind::Typed | SourceKind::Tape)
    }

    /// An arm whose base may have moved while the session was closed.
    fn has_base(self) -> bool {
        matches!(self, SourceKind::Arm | SourceKind::Emulated)
    }
}

/// What happens to the capture screen.
pub enum Event {
    /// A key (or the pedal's Enter) from the operator.
    Key(Key),
    /// A report from the source.
    Source(SourceEvent),
    /// A background morph finished.
    Morphed(Box<Outcome>),
    /// The outputs asked for by [`Command::Write`] are on disk, or why not.
    Written(Result<(), String>),
}

/// What the capture screen asks of the world around it.
#[derive(Debug)]
pub enum Command {
    /// Tell the source.
    Source(SourceCommand),
    /// Morph in the background.
    Morph(Job),
    /// Write these files into the session directory, as one set.
    Write(Box<SessionOutputs>),
}

/// The capture screen's state: the journaled session and what is only on screen.
pub struct Capture {
    canonical: Arc<Canonical>,
    session: Session,
    kind: SourceKind,
    device: String,
    tip: Option<DVec3>,
    pedal: bool,
    disconnected: Option<String>,
    /// The emulated stylus rests on the current marker (always true for other sources).
    reached: bool,
    input: String,
    status: String,
    warning: bool,
    report: ReportPanel,
    flagged: Vec<String>,
    /// The latest morph's marker vertices and skin outline at the canonical's size: the
    /// side view draws the horse in the posture the morph found.
    posed: Option<Vec<DVec3>>,
    outline: Vec<(f64, f64)>,
    submitted: u64,
    busy: bool,
    last_distance_mm: Option<f64>,
    /// Offsets (captured − predicted, mm) of the CHECKs in a row so far.
    offsets: Vec<DVec3>,
    /// A resumed base waiting for the touch of this taken marker.
    confirm: Option<usize>,
    /// The session as it was when the outputs being written were asked for.
    writing: Option<Session>,
    help: bool,
    quitting: bool,
    quit: bool,
    no_color: bool,
}

impl Capture {
    /// The screen over `session` (fresh or resumed) fed by a source of `kind` named
    /// `device`, with `note` on the status line (a warning when the flag is set); and the
    /// commands to start with (aim the source, morph what is there).
    pub fn new(
        canonical: Arc<Canonical>,
        session: Session,
        kind: SourceKind,
        device: String,
        note: Option<(String, bool)>,
    ) -> (Capture, Vec<Command>) {
        let taken = session.taken_count();
        let outline = crate::tui::view::side_outline(&canonical.skin.mesh.positions, 1.0);
        let mut c = Capture {
            canonical,
            session,
            kind,
            device,
            tip: None,
            pedal: false,
            disconnected: None,
            reached: kind != SourceKind::Emulated,
            input: String::new(),
            status: "ready".into(),
            warning: false,
            report: ReportPanel::default(),
            flagged: Vec::new(),
            posed: None,
            outline,
            submitted: 0,
            busy: false,
            last_distance_mm: None,
            offsets: Vec::new(),
            confirm: None,
            writing: None,
            help: false,
            quitting: false,
            quit: false,
            no_color: false,
        };
        let mut out = Vec::new();
        if c.kind.has_base()
            && c.session.mode == Mode::Markers
            && taken > 0
            && c.session.rebase.is_none()
        {
            // The arm may have moved while the session was closed: one touch of a marker
            // already taken tells.
            if let Some(i) = c.nearest_taken(c.session.current, &[]) {
                c.confirm = Some(i);
                c.session.current = i;
                let base = c.session.base();
                c.say(
                    format!(
                        "RESUMED on base {} ({}): touch {} again to confirm the arm has not moved; l to re-base, Esc to trust it",
                        base + 1,
                        if base == 0 {
                            "the first".to_string()
                        } else {
                            format!("re-based {base} time(s)")
                        },
                        c.session.ids[i]
                    ),
                    false,
                );
            }
        } else if taken > 0 {
            c.say(format!("resumed: {taken} taken"), false);
        }
        if let Some((text, warning)) = note {
            // Before the resume's prompt, not instead of it.
            let prompt = std::mem::take(&mut c.status);
            c.say(format!("{text} · {prompt}"), warning);
        }
        c.aim(&mut out);
        c.submit(&mut out, None);
        (c, out)
    }

    /// Draw without colour (NO_COLOR).
    pub fn set_no_color(&mut self, no_color: bool) {
        self.no_color = no_color;
    }

    /// The session as journaled so far.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The operator has quit.
    pub fn quit(&self) -> bool {
        self.quit
    }

    /// The status line.
    pub fn status(&self) -> &str {
        &self.status
    }

    /// What the keys do now.
    pub fn key_context(&self) -> KeyContext {
        KeyContext {
            tape: self.session.mode == Mode::Tape,
            emulated: self.kind == SourceKind::Emulated,
            typing: self.kind.typing(),
            input: !self.input.is_empty(),
            rebasing: self.session.rebase.is_some(),
            confirming: self.confirm.is_some(),
            check: self.outstanding_check().is_some(),
            done: self.session.complete(),
            quitting: self.quitting,
            help: self.help,
        }
    }

    /// Applies `ev`, journaling what it changes in the session to `journal` first; the
    /// commands for the world around. A journal that cannot be written stops the screen
    /// (nothing unjournaled is ever shown as done).
    pub fn handle(
        &mut self,
        ev: Event,
        journal: &mut dyn Record,
    ) -> Result<Vec<Command>, JournalError> {
        let mut out = Vec::new();
        match ev {
            Event::Key(k) => self.key(k, journal, &mut out)?,
            Event::Source(e) => self.source_event(e, journal, &mut out)?,
            Event::Morphed(o) => self.morphed(*o, &mut out),
            Event::Written(r) => self.written(r, journal, &mut out)?,
        }
        Ok(out)
    }

    fn say(&mut self, s: String, warning: bool) {
        self.status = s;
        self.warning = warning;
    }

    /// Checks `e` ([`Session::check`]), journals it, then applies it; `false` (and the
    /// reason on the status line) when the check refuses it.
    fn record(&mut self, e: Entry, journal: &mut dyn Record) -> Result<bool, JournalError> {
        if let Err(why) = self.session.check(&e) {
            self.say(format!("not taken: {why}"), true);
            return Ok(false);
        }
        journal.append(&e)?;
        self.session.apply(&e);
        Ok(true)
    }

    fn current_id(&self) -> String {
        self.session
            .ids
            .get(self.session.current)
            .cloned()
            .unwrap_or_default()
    }

    fn key(
        &mut self,
        k: Key,
        journal: &mut dyn Record,
        out: &mut Vec<Command>,
    ) -> Result<(), JournalError> {
        let ctx = self.key_context();
        let action = crate::tui::keys::action(k, &ctx);
        if self.help {
            match action {
                Some(Action::Quit | Action::Interrupt) => {}
                _ => {
                    self.help = false;
                    return Ok(());
                }
            }
        }
        if self.quitting {
            self.quitting = false;
            if matches!(action, Some(Action::Quit | Action::Interrupt)) {
                self.quit = true;
            } else {
                self.say("not quitting: go on".into(), false);
            }
            return Ok(());
        }
        let Some(action) = action else {
            match k {
                Key::Char(c) if self.kind.typing() => {
                    if self.input.chars().count() < INPUT_MAX {
                        self.input.push(c);
                    } else {
                        self.say(format!("at most {INPUT_MAX} characters"), true);
                    }
                }
                Key::Backspace if !self.input.is_empty() => {
                    self.input.pop();
                }
                _ => {}
            }
            return Ok(());
        };
        match action {
            Action::Interrupt => self.quit = true,
            Action::Quit => {
                if self.session.finished || self.session.taken_count() == 0 {
                    self.quit = true;
                } else {
                    let s = &self.session;
                    let left = (0..s.ids.len())
                        .filter(|&i| !s.taken(i) && !s.skipped[i])
                        .count();
                    let skipped = s.skipped.iter().filter(|k| **k).count();
                    let mut counts = format!("{} of {} taken", s.taken_count(), s.ids.len());
                    if skipped > 0 {
                        counts.push_str(&format!(", {skipped} skipped"));
                    }
                    if left > 0 {
                        counts.push_str(&format!(", {left} left"));
                    }
                    self.quitting = true;
                    self.say(
                        format!(
                            "quit with {counts}, outputs not written? q again to quit (everything is journaled: `canter capture --session DIR` resumes), any other key to stay"
                        ),
                        true,
                    );
                }
            }
            Action::Help => self.help = true,
            Action::Skip => {
                let id = self.current_id();
                if self.record(Entry::Skip { id: id.clone() }, journal)? {
                    self.say(format!("skipped {id}"), false);
                    self.after_change(out);
                }
            }
            Action::Rebase => self.rebase_key(journal, out)?,
            Action::Cancel => {
                if self.session.rebase.is_some() {
                    if self.record(Entry::RebaseCancelled, journal)? {
                        let id = self.current_id();
                        self.say(format!("re-basing cancelled: back to {id}"), false);
                        self.aim(out);
                    }
                } else if self.confirm.take().is_some() {
                    self.session.current =
                        self.session.next_todo(self.session.current).unwrap_or(0);
                    self.say(
                        format!("trusting base {} without a touch", self.session.base() + 1),
                        true,
                    );
                    self.aim(out);
                }
            }
            Action::Keep => {
                if let Some(i) = self.outstanding_check() {
                    let id = self.session.ids[i].clone();
                    if self.record(Entry::Keep { id: id.clone() }, journal)? {
                        self.say(format!("kept {id} as taken"), false);
                        self.offsets.clear();
                        self.submit(out, None);
                    }
                } else {
                    self.say("no CHECK to keep".into(), false);
                }
            }
            Action::Write => self.finish(out),
            Action::Select => self.select(if k == Key::Up { -1 } else { 1 }, out),
            Action::Retake => self.retake(journal, out)?,
            Action::Capture => self.capture_key(journal, out)?,
            Action::Unplug => out.push(Command::Source(SourceCommand::Unplug(
                Duration::from_millis(1500),
            ))),
            Action::Nudge => {
                if let Key::Char(c) = k {
                    let d = if c.is_uppercase() { 10.0 } else { -10.0 };
                    let v = match c.to_ascii_lowercase() {
                        'x' => DVec3::X,
                        'y' => DVec3::Y,
                        _ => DVec3::Z,
                    } * d;
                    out.push(Command::Source(SourceCommand::Nudge(v)));
                    self.say(
                        format!(
                            "tip nudged {:+.0} cm along {}",
                            d / 10.0,
                            c.to_ascii_lowercase()
                        ),
                        false,
                    );
                }
            }
            Action::RestoreBase => {
                out.push(Command::Source(SourceCommand::RestoreBase));
                self.say(
                    format!(
                        "emulated stand put back where it last stood (the session is on base {})",
                        self.session.base() + 1
                    ),
                    false,
                );
            }
        }
        Ok(())
    }

    fn select(&mut self, d: isize, out: &mut Vec<Command>) {
        let n = self.session.ids.len() as isize;
        self.session.current = ((self.session.current as isize + d).rem_euclid(n)) as usize;
        self.aim(out);
    }

    fn aim(&mut self, out: &mut Vec<Command>) {
        if self.kind.has_base()
            && let Some(id) = self.session.ids.get(self.session.current)
        {
            out.push(Command::Source(SourceCommand::Aim(id.clone())));
            if self.kind == SourceKind::Emulated {
                self.reached = false;
            }
        }
    }

    fn after_change(&mut self, out: &mut Vec<Command>) {
        self.aim(out);
        self.submit(out, None);
        if self.session.complete() && !self.session.finished {
            self.finish(out);
        }
    }

    /// The outstanding CHECK the screen shows: the latest, else the first.
    fn outstanding_check(&self) -> Option<usize> {
        let s = &self.session;
        s.last_check
            .filter(|&i| s.checks.get(i).is_some_and(Option::is_some))
            .or_else(|| s.suspects().first().copied())
    }

    fn retake(
        &mut self,
        journal: &mut dyn Record,
        out: &mut Vec<Command>,
    ) -> Result<(), JournalError> {
        if let Some(r) = &self.session.rebase {
            // While re-basing, Backspace drops the selected marker's touch from the fit.
            let i = self.session.current;
            if r.points.iter().any(|(k, _)| *k == i) {
                let id = self.session.ids[i].clone();
                if self.record(Entry::RebaseDrop { id: id.clone() }, journal)? {
                    self.say(
                        format!("dropped {id}'s touch from the re-base: touch another marker"),
                        false,
                    );
                }
            } else {
                self.say(
                    "while re-basing, Backspace drops the selected marker's touch; this one is not touched"
                        .into(),
                    false,
                );
            }
            return Ok(());
        }
        let s = &self.session;
        let n = s.ids.len();
        let target = self.outstanding_check().or_else(|| {
            (1..=n)
                .map(|k| (s.current + n - k) % n)
                .find(|&i| s.taken(i) || s.skipped[i])
        });
        if let Some(i) = target {
            let id = s.ids[i].clone();
            if self.record(Entry::Retake { id: id.clone() }, journal)? {
                self.offsets.clear();
                self.say(format!("retake {id}"), false);
                self.aim(out);
                self.submit(out, None);
            }
        }
        Ok(())
    }

    /// The captured marker nearest (on the canonical) to marker `goal`, other than those in
    /// `not` and those under a CHECK (a point that may be wrong cannot tie a base).
    fn nearest_taken(&self, goal: usize, not: &[usize]) -> Option<usize> {
        let s = &self.session;
        let g = self.canonical.markers.get(goal)?.position;
        let suspects = s.suspects();
        (0..s.ids.len())
            .filter(|&i| {
                s.taken(i)
                    && !not.contains(&i)
                    && !suspects.contains(&i)
                    && i < self.canonical.markers.len()
            })
            .min_by(|&a, &b| {
                let d = |i: usize| self.canonical.markers[i].position.distance(g);
                d(a).total_cmp(&d(b))
            })
    }

    /// The captured markers' scale against the canonical's: millimetres per canonical
    /// metre (1000 for a live animal, about 111 for a 1:9 model).
    fn mm_per_canonical_m(&self) -> Option<f64> {
        let s = &self.session;
        let taken: Vec<usize> = (0..s.ids.len().min(self.canonical.markers.len()))
            .filter(|&i| s.taken(i))
            .collect();
        if taken.len() < 3 {
            return None;
        }
        let src: Vec<DVec3> = taken
            .iter()
            .map(|&i| self.canonical.markers[i].position)
            .collect();
        let dst: Vec<DVec3> = taken.iter().filter_map(|&i| s.points[i]).collect();
        Some(crate::morph::fit::fit(&src, &dst, true)?.scale)
    }

    /// `fraction` of the animal's body length at the size captured, millimetres, at least
    /// `floor`; `fallback` before three markers give the size.
    fn body_fraction_mm(&self, fraction: f64, floor: f64, fallback: f64) -> f64 {
        let bl = self.canonical.body_length();
        self.mm_per_canonical_m()
            .map_or(fallback, |k| (fraction * bl * k).max(floor))
    }

    /// Above this a re-touched marker's disagreement warns: 0.5 % of the animal's body
    /// length at the size captured, at least 0.5 mm (about a careful touch).
    pub fn rebase_limit_mm(&self) -> f64 {
        self.body_fraction_mm(0.005, 0.5, 2.0)
    }

    /// A resumed base is confirmed when the touched marker is within 1 % of body length of
    /// where it was taken (at least 1 mm).
    fn confirm_limit_mm(&self) -> f64 {
        self.body_fraction_mm(0.01, 1.0, 5.0)
    }

    fn rebase_key(
        &mut self,
        journal: &mut dyn Record,
        out: &mut Vec<Command>,
    ) -> Result<(), JournalError> {
        if self.session.rebase.is_none() {
            if self.session.taken_count() < super::session::REBASE_MIN {
                self.say(
                    "re-basing needs at least three captured markers".into(),
                    true,
                );
                return Ok(());
            }
            let next = match self.confirm.take() {
                Some(_) => self.session.next_todo(self.session.current).unwrap_or(0),
                None => self.session.current,
            };
            let entry = Entry::RebaseStart {
                next: self.session.ids[next].clone(),
            };
            if !self.record(entry, journal)? {
                return Ok(());
            }
            // The arm moves toward the marker to take next.
            out.push(Command::Source(SourceCommand::MoveBase));
            if let Some(i) = self.nearest_taken(next, &[]) {
                self.session.current = i;
            }
            self.aim(out);
            self.say(
                "RE-BASING: move the arm, then touch three markers already captured (↑↓ to choose); l to accept, Esc to cancel".into(),
                false,
            );
            return Ok(());
        }
        match (self.session.accept_rebase(), self.session.rebase_fit()) {
            (Some(e), Some(f)) => {
                let limit = self.rebase_limit_mm();
                let worst = self.session.ids[f.worst.0].clone();
                if self.record(e, journal)? {
                    let bad = f.worst.1 > limit || f.rms_mm > limit;
                    self.say(
                        if bad {
                            format!(
                                "re-based although {worst} disagrees by {} (limit {}): later points may be off by as much",
                                mm(f.worst.1),
                                mm(limit)
                            )
                        } else {
                            format!(
                                "re-based: fit r.m.s. {}, worst {worst} {} (limit {}); later points map into the first frame",
                                mm(f.rms_mm),
                                mm(f.worst.1),
                                mm(limit)
                            )
                        },
                        bad,
                    );
                    self.aim(out);
                }
            }
            _ => self.say(
                "re-basing needs three markers touched from the new base".into(),
                true,
            ),
        }
        Ok(())
    }

    fn capture_key(
        &mut self,
        journal: &mut dyn Record,
        out: &mut Vec<Command>,
    ) -> Result<(), JournalError> {
        if let Some(why) = &self.disconnected
            && self.kind.has_base()
        {
            self.say(
                format!("ARM DISCONNECTED ({why}): nothing taken, nothing queued; capture when it is back"),
                true,
            );
            return Ok(());
        }
        match self.kind {
            SourceKind::Emulated => out.push(Command::Source(SourceCommand::Press)),
            SourceKind::Arm => match self.tip {
                Some(t) => self.take(t, journal, out)?,
                None => self.say("no tip reading from the arm yet".into(), true),
            },
            SourceKind::Replay | SourceKind::Text => self.say(
                "points come from the source: nothing to capture by hand".into(),
                false,
            ),
            SourceKind::Typed => {
                let text = std::mem::take(&mut self.input);
                match parse_point(&text) {
                    Ok(p) => self.take(p, journal, out)?,
                    Err(e) => {
                        self.say(e, true);
                        self.input = text;
                    }
                }
            }
            SourceKind::Tape => {
                let text = std::mem::take(&mut self.input);
                let id = self.current_id();
                match parse_measurement(&id, &text) {
                    Ok(v) => {
                        let e = Entry::Measurement {
                            id: id.clone(),
                            value_m: v,
                            text: text.clone(),
                        };
                        if self.record(e, journal)? {
                            self.say(
                                format!("{id} = {} cm", crate::input::Unit::Cm.format_metres(v)),
                                false,
                            );
                            self.after_change(out);
                        }
                    }
                    Err(e) => {
                        self.say(e, true);
                        self.input = text;
                    }
                }
            }
        }
        Ok(())
    }

    /// A point from the arm or the keyboard, millimetres at the current base.
    fn take(
        &mut self,
        raw: DVec3,
        journal: &mut dyn Record,
        out: &mut Vec<Command>,
    ) -> Result<(), JournalError> {
        if !self.reached {
            let id = self.current_id();
            self.say(
                format!(
                    "{id} is not under the stylus (out of reach?): not taken; press l to re-base"
                ),
                true,
            );
            return Ok(());
        }
        if let Some(i) = self.confirm {
            self.confirm_touch(i, raw, out);
            return Ok(());
        }
        let Some(e) = self.session.capture(raw) else {
            self.say(
                "while re-basing, touch a marker already captured".into(),
                true,
            );
            return Ok(());
        };
        let id = self.current_id();
        let i = self.session.current;
        let rebasing = matches!(e, Entry::RebasePoint { .. });
        if !self.record(e, journal)? {
            return Ok(());
        }
        if rebasing {
            self.rebase_touched(&id, out);
            return Ok(());
        }
        let pts = self.session.points.clone();
        let suspects: Vec<usize> = self
            .session
            .suspects()
            .into_iter()
            .filter(|&k| k != i)
            .collect();
        let check = pts[i].and_then(|p| predict::check(&self.canonical, &pts, &suspects, i, p));
        self.last_distance_mm = check.map(|c| c.distance);
        match check.filter(|c| c.failed()) {
            Some(c) => {
                self.record(
                    Entry::Check {
                        id: id.clone(),
                        distance_mm: c.distance,
                        limit_mm: c.limit,
                    },
                    journal,
                )?;
                if let Some(p) = pts[i] {
                    self.offsets.push(p - c.predicted);
                }
                let (d, l) = versus(c.distance, c.limit);
                let mut msg = format!(
                    "CHECK {id}: {d} from where the others put it (limit {l}): Backspace to retake, k to keep"
                );
                if let Some(off) = self.same_offset() {
                    msg = format!(
                        "{} CHECKs in a row off by the same {}: has the arm's base moved? l to re-base ({msg})",
                        self.offsets.len(),
                        mm(off)
                    );
                }
                self.say(msg, true);
            }
            None => {
                self.offsets.clear();
                self.say(format!("took {id}"), false);
            }
        }
        self.after_change(out);
        Ok(())
    }

    /// When the last three CHECKs in a row are off in about the same direction by about
    /// the same distance (within a third of it), that distance: the arm's base, not the
    /// operator, has moved.
    fn same_offset(&self) -> Option<f64> {
        let n = self.offsets.len();
        if n < 3 {
            return None;
        }
        let last = &self.offsets[n - 3..];
        let mean = last.iter().sum::<DVec3>() / 3.0;
        let spread = last.iter().map(|o| o.distance(mean)).fold(0.0, f64::max);
        (spread < mean.length() / 3.0).then_some(mean.length())
    }

    fn rebase_touched(&mut self, id: &str, out: &mut Vec<Command>) {
        let touched: Vec<usize> = self
            .session
            .rebase
            .as_ref()
            .map(|r| r.points.iter().map(|(i, _)| *i).collect())
            .unwrap_or_default();
        let next = self.session.rebase.as_ref().map_or(0, |r| r.next);
        match self.session.rebase_fit() {
            Some(f) => {
                let limit = self.rebase_limit_mm();
                let (worst, by) = f.worst;
                if by > limit || f.rms_mm > limit {
                    // Back to the worst one, so the next touch replaces it.
                    self.session.current = worst;
                    let (d, l) = versus(by, limit);
                    self.say(
                        format!(
                            "RE-BASE FIT POOR: {} disagrees by {d} (limit {l}), r.m.s. {}: touch {} again, or another marker (↑↓), or l to accept anyway",
                            self.session.ids[worst],
                            mm(f.rms_mm),
                            self.session.ids[worst]
                        ),
                        true,
                    );
                } else {
                    if let Some(j) = self.nearest_taken(next, &touched) {
                        self.session.current = j;
                    }
                    self.say(
                        format!(
                            "re-basing: {} touched, worst {} {} (limit {}): l to accept, or touch more",
                            touched.len(),
                            self.session.ids[worst],
                            mm(by),
                            mm(limit)
                        ),
                        false,
                    );
                }
            }
            None => {
                if let Some(j) = self.nearest_taken(next, &touched) {
                    self.session.current = j;
                }
                self.say(
                    format!(
                        "re-basing: {id} touched; touch {} more",
                        super::session::REBASE_MIN.saturating_sub(touched.len())
                    ),
                    false,
                );
            }
        }
        self.aim(out);
    }

    fn confirm_touch(&mut self, i: usize, raw: DVec3, out: &mut Vec<Command>) {
        let s = &self.session;
        let Some(was) = s.points.get(i).copied().flatten() else {
            self.confirm = None;
            return;
        };
        let now = s.bases[s.base()].apply(raw);
        let d = now.distance(was);
        let limit = self.confirm_limit_mm();
        let id = s.ids[i].clone();
        let base = s.base();
        let (dd, l) = versus(d, limit);
        if d <= limit {
            self.confirm = None;
            self.session.current = self.session.next_todo(i).unwrap_or(i);
            self.say(
                format!("base {} confirmed: {id} within {dd} (limit {l})", base + 1),
                false,
            );
            self.aim(out);
        } else {
            self.say(
                format!(
                    "BASE MOVED: {id} is {dd} from where it was taken (limit {l}): l to re-base (touch three markers taken), Esc to trust it anyway, or touch it again"
                ),
                true,
            );
        }
    }

    fn source_event(
        &mut self,
        ev: SourceEvent,
        journal: &mut dyn Record,
        out: &mut Vec<Command>,
    ) -> Result<(), JournalError> {
        match ev {
            SourceEvent::Connected(d) => {
                self.device = d;
                self.aim(out);
            }
            SourceEvent::Tip(p, pedal) => {
                self.tip = Some(p);
                self.pedal = pedal;
            }
            SourceEvent::Point(p) => {
                if self.disconnected.is_none() {
                    self.take(p, journal, out)?;
                } else {
                    self.say(
                        "a point arrived while the arm was disconnected: dropped".into(),
                        true,
                    );
                }
            }
            SourceEvent::Disconnected(why) => {
                self.say(
                    format!("ARM DISCONNECTED ({why}): capture paused until it is back; keys pressed meanwhile are not queued"),
                    true,
                );
                self.disconnected = Some(why);
            }
            SourceEvent::Reconnected => {
                self.disconnected = None;
                self.say("arm back: capture resumed".into(), false);
            }
            SourceEvent::Reached(id) => {
                if self.session.ids.get(self.session.current) == Some(&id) {
                    self.reached = true;
                }
            }
            SourceEvent::OutOfReach(id) => {
                if self.session.taken_count() == 0 {
                    // Nothing captured from this base yet: simply move it.
                    out.push(Command::Source(SourceCommand::MoveBase));
                } else {
                    self.say(
                        format!("{id} is out of the arm's reach: press l to re-base"),
                        true,
                    );
                }
            }
            SourceEvent::Failed(e) => {
                self.say(format!("source failed: {e}"), true);
                self.disconnected = Some(e);
            }
            SourceEvent::Ended => self.say("the source has no more points".into(), false),
            SourceEvent::Warning(w) => self.say(w, true),
        }
        Ok(())
    }

    fn input(&self) -> Input {
        match self.session.mode {
            Mode::Markers => Input::Markers(self.session.markers_m()),
            Mode::Tape => Input::Tape(self.session.values.clone()),
        }
    }

    fn submit(&mut self, out: &mut Vec<Command>, outputs: Option<Box<Session>>) {
        self.submitted += 1;
        out.push(Command::Morph(Job {
            generation: self.submitted,
            input: self.input(),
            outputs,
        }));
        self.busy = true;
    }

    /// Asks the worker for the outputs of the session as it is now.
    fn finish(&mut self, out: &mut Vec<Command>) {
        if self.writing.is_some() {
            // Written when they are in: if the session changed meanwhile, again then.
            return;
        }
        self.writing = Some(self.session.clone());
        // A warning (the last point's CHECK) stays: the end banner says it is writing.
        if !self.warning {
            self.say("writing the model, report and renders…".into(), false);
        }
        let s = Box::new(self.session.clone());
        self.submit(out, Some(s));
    }

    fn morphed(&mut self, o: Outcome, out: &mut Vec<Command>) {
        if o.generation >= self.submitted {
            self.busy = false;
        }
        self.report.last_ms = Some(o.ms);
        match &o.result {
            Ok(run) => {
                let r = &run.report;
                self.report.rms_mm = Some(r.rms_marker_error_m * 1e3);
                self.report.rms_pct = Some(r.rms_marker_error_pct);
                self.report.estimated = r.estimated.len();
                self.report.no_fit = None;
                self.flagged = r.flagged.clone();
                let k = 1.0 / run.morph.scale.max(1e-6);
                if run.morph.model.markers.len() == self.canonical.markers.len() {
                    self.posed = Some(
                        run.morph
                            .model
                            .markers
                            .iter()
                            .map(|m| m.position * k)
                            .collect(),
                    );
                    self.outline =
                        crate::tui::view::side_outline(&run.morph.model.skin.mesh.positions, k);
                }
                self.report.flagged = r
                    .markers
                    .iter()
                    .filter(|m| m.flagged)
                    .map(|m| (m.id.clone(), m.reason.clone().unwrap_or_default()))
                    .chain(
                        r.measurements
                            .iter()
                            .filter(|m| m.flagged)
                            .map(|m| (m.id.clone(), m.reason.clone().unwrap_or_default())),
                    )
                    .collect();
            }
            Err(why) => {
                self.report = ReportPanel {
                    last_ms: Some(o.ms),
                    no_fit: Some(why.advice()),
                    ..ReportPanel::default()
                };
                self.flagged.clear();
            }
        }
        if let Some(files) = o.outputs {
            match files {
                Ok(files) => out.push(Command::Write(Box::new(files))),
                Err(why) => {
                    self.writing = None;
                    self.say(format!("cannot write the outputs: {why}"), true);
                }
            }
        }
    }

    fn written(
        &mut self,
        r: Result<(), String>,
        journal: &mut dyn Record,
        out: &mut Vec<Command>,
    ) -> Result<(), JournalError> {
        let asked = self.writing.take();
        match r {
            Ok(()) => {
                let s = &self.session;
                let same = asked.is_some_and(|a| {
                    a.points == s.points && a.values == s.values && a.skipped == s.skipped
                });
                if !same {
                    // A point changed while they were written: they are stale already.
                    self.say(
                        "the session changed while the outputs were written: writing again".into(),
                        false,
                    );
                    self.finish(out);
                    return Ok(());
                }
                if !self.session.finished {
                    self.record(Entry::Finish, journal)?;
                }
                self.say(
                    format!(
                        "wrote {}, morphed.glb, rest.glb, report.json, report.txt and renders/",
                        match self.session.mode {
                            Mode::Markers => "markers.csv",
                            Mode::Tape => "tape.csv",
                        }
                    ),
                    false,
                );
            }
            Err(e) => self.say(format!("cannot write the outputs: {e}"), true),
        }
        Ok(())
    }

    /// The screen as data.
    pub fn view(&self) -> CaptureView {
        let s = &self.session;
        let markers = crate::protocol::markers();
        let tape = crate::protocol::tape();
        let rows = s
            .ids
            .iter()
            .enumerate()
            .map(|(i, id)| Row {
                id: id.clone(),
                state: if s.taken(i) {
                    RowState::Taken
                } else if s.skipped[i] {
                    RowState::Skipped
                } else {
                    RowState::Todo
                },
                flagged: self.flagged.contains(id) || s.checks.get(i).is_some_and(Option::is_some),
                value: s
                    .values
                    .get(i)
                    .copied()
                    .flatten()
                    .map(|v| format!("{} cm", crate::input::Unit::Cm.format_metres(v))),
            })
            .collect();
        let (description, role) = match s.mode {
            Mode::Markers => markers
                .get(s.current)
                .map(|m| (m.landmark.clone(), side_words(&m.side)))
                .unwrap_or_default(),
            Mode::Tape => tape
                .get(s.current)
                .map(|t| {
                    (
                        t.definition.clone(),
                        format!("{} ({})", t.instrument, t.kind),
                    )
                })
                .unwrap_or_default(),
        };
        let side = self
            .canonical
            .markers
            .get(s.current)
            .map_or(DiagramSide::Left, |m| DiagramSide::of(&m.id));
        let diagram = match s.mode {
            Mode::Markers => self
                .canonical
                .markers
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    let p = self
                        .posed
                        .as_ref()
                        .and_then(|v| v.get(i))
                        .copied()
                        .unwrap_or(m.position);
                    DiagramPoint {
                        z: p.z,
                        y: p.y,
                        far: side.far(&m.id),
                        kind: if i == s.current {
                            PointKind::Current
                        } else if self.flagged.contains(&m.id)
                            || s.checks.get(i).is_some_and(Option::is_some)
                        {
                            PointKind::Flagged
                        } else if s.taken(i) {
                            PointKind::Taken
                        } else {
                            PointKind::Todo
                        },
                    }
                })
                .collect(),
            Mode::Tape => Vec::new(),
        };
        let tip = self.tip.map(|t| s.bases[s.base()].apply(t).to_array());
        let mut report = self.report.clone();
        report.busy = self.busy.then(|| {
            format!(
                "morphing {} {}",
                s.taken_count(),
                match s.mode {
                    Mode::Markers => "markers",
                    Mode::Tape => "measurements",
                }
            )
        });
        let check = self.outstanding_check().and_then(|i| {
            let c = s.checks[i]?;
            // The status line says it already, at length.
            if self.status.starts_with(&format!("CHECK {}:", s.ids[i])) {
                return None;
            }
            let (d, l) = versus(c.distance_mm, c.limit_mm);
            Some(format!(
                "CHECK {}: {d} off (limit {l}) · Backspace retake · k keep",
                s.ids[i]
            ))
        });
        let end = s.complete().then(|| EndState {
            taken: s.taken_count(),
            total: s.ids.len(),
            skipped: (0..s.ids.len())
                .filter(|&i| s.skipped[i])
                .map(|i| s.ids[i].clone())
                .collect(),
            written: s.finished,
        });
        CaptureView {
            mode: match s.mode {
                Mode::Markers => ViewMode::Markers,
                Mode::Tape => ViewMode::Tape,
            },
            rows,
            current: s.current,
            description,
            role,
            diagram,
            outline: match s.mode {
                Mode::Markers => self.outline.clone(),
                Mode::Tape => Vec::new(),
            },
            diagram_side: side,
            side_word: match s.mode {
                Mode::Markers => markers
                    .get(s.current)
                    .map(|m| m.side.to_uppercase())
                    .unwrap_or_default(),
                Mode::Tape => String::new(),
            },
            source: SourcePanel {
                name: self.device.clone(),
                tip_mm: tip,
                pedal: self.pedal,
                input: self.kind.typing().then(|| self.input.clone()),
                disconnected: self.disconnected.clone(),
            },
            last_distance_cm: self.last_distance_mm.map(|d| d / 10.0),
            status: self.status.clone(),
            status_is_warning: self.warning,
            report,
            rebase: s
                .rebase
                .as_ref()
                .map(|r| (r.points.len(), s.rebase_fit().map(|f| f.rms_mm))),
            check,
            end,
            weight_kg: match s.mode {
                Mode::Tape => {
                    let value = |id: &str| {
                        let k = s.ids.iter().position(|i| i == id)?;
                        s.values.get(k).copied().flatten()
                    };
                    value("heart_girth")
                        .zip(value("body_length"))
                        .map(|(g, l)| crate::weight::formula_kg(g, l))
                }
                Mode::Markers => None,
            },
            keys: self.key_context(),
            help: self.help,
            no_color: self.no_color,
        }
    }
}

/// The side a marker is on, as the operator stands: "LEFT side: stand at the horse's left".
fn side_words(side: &str) -> String {
    match side {
        "left" => "LEFT side: stand at the horse's left".into(),
        "right" => "RIGHT side: stand at the horse's right".into(),
        _ => "MIDLINE: on the centre line of the body".into(),
    }
}

/// A length for the operator: millimetres with one decimal below 10 cm, else centimetres.
pub fn mm(v: f64) -> String {
    if v.abs() < 100.0 {
        format!("{v:.1} mm")
    } else {
        format!("{:.1} cm", v / 10.0)
    }
}

/// A distance beside its limit, each with as many decimals (up to three) as it takes for
/// the two to read differently: 8.50 mm against a limit of 8.45 mm does not read "8.5 mm
/// (limit 8.5 mm)".
pub fn versus(d: f64, limit: f64) -> (String, String) {
    let (k, unit) = if limit.abs().max(d.abs()) < 100.0 {
        (1.0, "mm")
    } else {
        (0.1, "cm")
    };
    let mut out = (String::new(), String::new());
    for dec in 1..=3 {
        out = (
            format!("{:.dec$} {unit}", d * k),
            format!("{:.dec$} {unit}", limit * k),
        );
        if out.0 != out.1 {
            break;
        }
    }
    out
}

/// A typed point: `x y z [unit]` (commas allowed; default millimetres).
pub fn parse_point(text: &str) -> Result<DVec3, String> {
    let parts: Vec<&str> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .collect();
    let (nums, unit) = match parts.len() {
        3 => (&parts[..3], crate::input::Unit::Mm),
        4 => (
            &parts[..3],
            parts[3]
                .parse::<crate::input::Unit>()
                .map_err(|e| format!("unit `{}`: {e}", crate::clip::line(parts[3])))?,
        ),
        _ => {
            return Err(format!(
                "type `x y z [unit]`, e.g. `512.3 88.0 -140.2 mm`; got `{}`",
                crate::clip::line(text)
            ));
        }
    };
    let mut v = [0.0; 3];
    for (k, s) in nums.iter().enumerate() {
        let x: f64 = s
            .parse()
            .map_err(|_| format!("`{}` is not a number", crate::clip::line(s)))?;
        if !x.is_finite() {
            return Err(format!("`{s}` is not a finite number"));
        }
        v[k] = unit.to_metres(x) * 1e3;
    }
    Ok(DVec3::from_array(v))
}

/// A typed measurement of `id`: `value unit` (`102 cm`, `40.5 in`), metres, checked
/// against the measurement's plausible range.
pub fn parse_measurement(id: &str, text: &str) -> Result<f64, String> {
    let t = text.trim();
    if t.is_empty() {
        return Err(format!(
            "type the {id} with its unit, e.g. `102 cm`, `40.5 in` or `14.2 hh`, then Enter"
        ));
    }
    let split = t.find(|c: char| c.is_alphabetic()).ok_or_else(|| {
        format!(
            "give the unit too: `{} cm`, `{} in` …",
            crate::clip::line(t),
            crate::clip::line(t)
        )
    })?;
    let (num, unit) = t.split_at(split);
    let v: f64 = num.trim().parse().map_err(|_| {
        format!(
            "`{}` is not a value with a unit: type e.g. `102 cm`",
            crate::clip::line(t)
        )
    })?;
    if crate::input::is_hands(unit) {
        let range = crate::input::TapeSheet::plausible_range(id).unwrap_or((0.0, f64::MAX));
        return crate::input::hands_within(id, v, range);
    }
    let unit: crate::input::Unit = unit
        .trim()
        .parse()
        .map_err(|e| format!("unit `{}`: {e}", crate::clip::line(unit.trim())))?;
    let m = unit.to_metres(v);
    if !m.is_finite() || m <= 0.0 {
        return Err(format!("{id} must be a positive length"));
    }
    if let Some((lo, hi)) = crate::input::TapeSheet::plausible_range(id)
        && !(lo..=hi).contains(&m)
    {
        return Err(format!(
            "{id} = {:.1} cm is outside {:.0}-{:.0} cm, plausible for a horse: check the unit",
            m * 100.0,
            lo * 100.0,
            hi * 100.0
        ));
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::journal;
    use crate::capture::worker::NoFit;
    use crate::tui::keys::KEYS;
    use glam::DQuat;
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use std::sync::OnceLock;

    fn canonical() -> Arc<Canonical> {
        static C: OnceLock<Arc<Canonical>> = OnceLock::new();
        C.get_or_init(|| Arc::new(crate::bundled::canonical().expect("bundled horse")))
            .clone()
    }

    /// Where the arm reads marker `i` of a 1:9 model of the canonical, millimetres in the
    /// first base's frame (the model turned and set in front of the arm).
    fn truth(i: usize) -> DVec3 {
        let q = DQuat::from_rotation_z(0.4) * DQuat::from_rotation_x(-1.2);
        q * (canonical().markers[i].position * 1e3 / 9.0) + DVec3::new(300.0, -50.0, 20.0)
    }

    /// The screen and its journal, driven by scripted events.
    struct Bench {
        c: Capture,
        journal: Vec<Entry>,
        /// Commands the machine gave, in order.
        commands: Vec<Command>,
        /// The arm's base: readings are `base⁻¹(first-frame point)`.
        base: DVec3,
        /// The session after each event, with the journal's length then.
        states: Vec<(usize, Session)>,
    }

    impl Bench {
        fn new(kind: SourceKind, mode: Mode) -> Bench {
            Self::from(Session::new(mode), kind, Vec::new())
        }

        fn from(session: Session, kind: SourceKind, journal: Vec<Entry>) -> Bench {
            let (c, commands) = Capture::new(canonical(), session, kind, "arm".into(), None);
            Bench {
                c,
                journal,
                commands,
                base: DVec3::ZERO,
                states: Vec::new(),
            }
        }

        fn send(&mut self, ev: Event) {
            let more = self.c.handle(ev, &mut self.journal).expect("journal");
            self.commands.extend(more);
            self.states
                .push((self.journal.len(), self.c.session().clone()));
        }

        fn key(&mut self, k: Key) {
            self.send(Event::Key(k));
        }

        fn keys(&mut self, text: &str) {
            for ch in text.chars() {
                self.key(Key::Char(ch));
            }
        }

        fn current(&self) -> usize {
            self.c.session().current
        }

        /// The arm on the current marker, `off` mm from it, and the pedal.
        fn touch(&mut self, off: DVec3) {
            let raw = truth(self.current()) + off - self.base;
            self.send(Event::Source(SourceEvent::Tip(raw, true)));
            self.key(Key::Enter);
        }

        fn take(&mut self, n: usize) {
            for _ in 0..n {
                self.touch(DVec3::ZERO);
            }
        }

        fn last(&self) -> &Entry {
            self.journal.last().expect("an entry")
        }

        fn screen(&self) -> String {
            let mut t = Terminal::new(TestBackend::new(100, 30)).expect("terminal");
            let v = self.c.view();
            t.draw(|f| crate::tui::draw(f, &v)).expect("draw");
            let b = t.backend().buffer().clone();
            (0..b.area.height)
                .map(|y| {
                    (0..b.area.width)
                        .map(|x| b[(x, y)].symbol().to_string())
                        .collect::<String>()
                        .trim_end()
                        .to_string()
                        + "\n"
                })
                .collect()
        }
    }

    #[test]
    fn every_key_of_the_table_does_what_the_help_says() {
        let mut done: Vec<Action> = Vec::new();
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        // Enter, Space and the pedal capture the current marker.
        b.take(1);
        assert!(matches!(b.last(), Entry::Capture { id, .. } if id == &b.c.session().ids[0]));
        b.send(Event::Source(SourceEvent::Tip(truth(1), true)));
        b.key(Key::Char(' '));
        assert_eq!(b.c.session().taken_count(), 2);
        done.push(Action::Capture);
        // Backspace retakes the previous one.
        b.key(Key::Backspace);
        assert!(matches!(b.last(), Entry::Retake { id } if id == &b.c.session().ids[1]));
        assert_eq!(b.current(), 1);
        b.take(1);
        done.push(Action::Retake);
        // Up and Down select.
        let at = b.current();
        b.key(Key::Up);
        assert_eq!(b.current(), at - 1);
        b.key(Key::Down);
        assert_eq!(b.current(), at);
        done.push(Action::Select);
        // s skips.
        b.key(Key::Char('s'));
        assert!(matches!(b.last(), Entry::Skip { .. }));
        assert!(b.c.session().skipped[at]);
        done.push(Action::Skip);
        // l re-bases (needs three taken), Esc cancels it back to the marker it was on.
        b.take(2);
        let next = b.current();
        b.key(Key::Char('l'));
        assert!(
            matches!(b.last(), Entry::RebaseStart { next: n } if n == &b.c.session().ids[next])
        );
        assert!(
            b.commands
                .iter()
                .any(|c| matches!(c, Command::Source(SourceCommand::MoveBase)))
        );
        assert!(b.c.session().taken(b.current()), "a taken marker to touch");
        b.key(Key::Esc);
        assert!(matches!(b.last(), Entry::RebaseCancelled));
        assert_eq!(
            b.current(),
            next,
            "cancel returns to the next pending marker"
        );
        done.push(Action::Rebase);
        done.push(Action::Cancel);
        // k keeps a point under a CHECK.
        b.take(8);
        b.touch(DVec3::new(40.0, 0.0, 0.0));
        let checked = b.c.session().last_check.expect("a CHECK");
        assert!(b.c.session().checks[checked].is_some());
        b.key(Key::Char('k'));
        assert!(matches!(b.last(), Entry::Keep { .. }));
        assert!(b.c.session().checks[checked].is_none());
        done.push(Action::Keep);
        // w writes: a morph that makes the outputs.
        b.key(Key::Char('w'));
        assert!(matches!(
            b.commands.last(),
            Some(Command::Morph(Job {
                outputs: Some(_),
                ..
            }))
        ));
        done.push(Action::Write);
        // ? opens the help, any key closes it.
        b.key(Key::Char('?'));
        assert!(b.c.view().help);
        b.key(Key::Char('x'));
        assert!(!b.c.view().help);
        done.push(Action::Help);
        // q asks first on an unfinished session; another key stays, q q quits.
        b.key(Key::Char('q'));
        assert!(!b.c.quit() && b.c.status().contains("q again"));
        b.key(Key::Char('x'));
        assert!(!b.c.quit());
        b.key(Key::Char('q'));
        b.key(Key::Char('q'));
        assert!(b.c.quit());
        done.push(Action::Quit);
        // Ctrl-C quits at once.
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(3);
        b.key(Key::CtrlC);
        assert!(b.c.quit());
        done.push(Action::Interrupt);
        // The emulated arm's practice keys go to the arm.
        let mut e = Bench::new(SourceKind::Emulated, Mode::Markers);
        e.key(Key::Char('X'));
        e.key(Key::Char('D'));
        e.key(Key::Char('B'));
        let sent: Vec<&SourceCommand> = e
            .commands
            .iter()
            .filter_map(|c| match c {
                Command::Source(s) => Some(s),
                _ => None,
            })
            .collect();
        assert!(sent.contains(&&SourceCommand::Nudge(DVec3::new(10.0, 0.0, 0.0))));
        assert!(sent.iter().any(|c| matches!(c, SourceCommand::Unplug(_))));
        assert!(sent.contains(&&SourceCommand::RestoreBase));
        done.extend([Action::Nudge, Action::Unplug, Action::RestoreBase]);
        for k in KEYS {
            assert!(done.contains(&k.action), "{:?} is not tested", k.action);
        }
    }

    #[test]
    fn a_re_base_with_one_point_5_mm_off_is_warned_about_and_names_it() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(20);
        b.key(Key::Char('l'));
        // The stand moves 40 cm; the second re-touch is 5 mm off.
        b.base = DVec3::new(400.0, 30.0, -20.0);
        b.touch(DVec3::ZERO);
        let bad = b.c.session().ids[b.current()].clone();
        b.touch(DVec3::new(2.9, -3.1, 2.8).normalize() * 5.0);
        b.touch(DVec3::ZERO);
        let s = b.c.status().to_string();
        assert!(s.contains("FIT POOR") && s.contains(&bad), "{s}");
        assert_eq!(
            b.c.session().ids[b.current()],
            bad,
            "the bad one is next to touch"
        );
        insta::assert_snapshot!("rebase_warning", b.screen());
        // Touched again, right: the fit is good and accepted.
        b.touch(DVec3::ZERO);
        assert!(b.c.status().contains("l to accept"), "{}", b.c.status());
        b.key(Key::Char('l'));
        let Entry::Rebase { rms_mm, .. } = b.last() else {
            panic!("{:?}", b.last())
        };
        assert!(*rms_mm < 1e-6, "{rms_mm}");
        // Points from the new base land in the first frame.
        let i = b.current();
        b.take(1);
        let p = b.c.session().points[i].expect("taken");
        assert!(p.distance(truth(i)) < 1e-6);
    }

    #[test]
    fn a_check_shows_its_limit_and_stays_until_retaken_and_a_moved_base_is_suggested() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(20);
        let i = b.current();
        b.touch(DVec3::new(0.0, 25.0, 0.0));
        let Entry::Check {
            distance_mm,
            limit_mm,
            ..
        } = *b.last()
        else {
            panic!("{:?}", b.last())
        };
        let (d, l) = versus(distance_mm, limit_mm);
        assert!(
            b.c.status()
                .contains(&format!("{d} from where the others put it (limit {l})"))
        );
        b.take(1);
        let check =
            b.c.view()
                .check
                .expect("still shown after the next capture");
        assert!(
            check.contains(&b.c.session().ids[i]) && check.contains(&l),
            "{check}"
        );
        // Backspace retakes the point under the CHECK, not the last one taken.
        b.key(Key::Backspace);
        assert_eq!(b.current(), i);
        b.take(1);
        assert!(b.c.view().check.is_none());
        // The base slips 12 mm: three CHECKs in a row off by the same.
        b.base = DVec3::new(-12.0, 8.0, -5.0);
        b.take(3);
        assert!(
            b.c.status().contains("has the arm's base moved"),
            "{}",
            b.c.status()
        );
    }

    #[test]
    fn readings_distinguish_limits_that_round_alike() {
        assert_eq!(versus(8.52, 8.51), ("8.52 mm".into(), "8.51 mm".into()));
        assert_eq!(versus(8.5, 8.45), ("8.5 mm".into(), "8.4 mm".into()));
        assert_eq!(versus(12.0, 7.1), ("12.0 mm".into(), "7.1 mm".into()));
        assert_eq!(versus(150.0, 90.0), ("15.0 cm".into(), "9.0 cm".into()));
    }

    #[test]
    fn input_while_disconnected_is_dropped_not_queued() {
        let mut b = Bench::new(SourceKind::Emulated, Mode::Markers);
        b.send(Event::Source(SourceEvent::Disconnected("no reply".into())));
        let before = b.commands.len();
        b.key(Key::Enter);
        assert!(
            !b.commands[before..]
                .iter()
                .any(|c| matches!(c, Command::Source(SourceCommand::Press))),
            "no pedal press sent while the arm is away"
        );
        assert!(b.c.status().contains("nothing queued"));
        b.send(Event::Source(SourceEvent::Point(truth(0))));
        assert_eq!(b.c.session().taken_count(), 0);
        b.send(Event::Source(SourceEvent::Reconnected));
        b.key(Key::Enter);
        assert!(matches!(
            b.commands.last(),
            Some(Command::Source(SourceCommand::Press))
        ));
    }

    /// The journal as written and read back.
    fn reread(entries: &[Entry]) -> Session {
        let text: String = entries
            .iter()
            .map(|e| serde_json::to_string(e).expect("json") + "\n")
            .collect();
        let r = Session::resume(Mode::Markers, &journal::parse(&text));
        assert_eq!(r.refused, None);
        r.session
    }

    #[test]
    fn a_resumed_re_based_session_asks_for_a_touch_and_knows_a_moved_base() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(10);
        b.key(Key::Char('l'));
        b.base = DVec3::new(350.0, 0.0, 0.0);
        b.take(3);
        b.key(Key::Char('l'));
        b.take(5);
        let before = b.c.session().clone();
        // The arm is put back where the active base was: the touch confirms it.
        let mut r = Bench::from(reread(&b.journal), SourceKind::Arm, b.journal.clone());
        for (a, b) in r.c.session().points.iter().zip(&before.points) {
            match (a, b) {
                (Some(a), Some(b)) => assert!(a.distance(*b) < 1e-9, "{a} {b}"),
                (None, None) => {}
                _ => panic!("nothing acknowledged lost: {a:?} {b:?}"),
            }
        }
        assert_eq!(r.c.session().bases.len(), 2);
        assert!(
            r.c.status().contains("RESUMED on base 2"),
            "{}",
            r.c.status()
        );
        insta::assert_snapshot!("resumed", r.screen());
        r.base = b.base;
        let n = r.journal.len();
        r.touch(DVec3::new(0.2, 0.0, 0.0));
        assert_eq!(r.journal.len(), n, "a confirming touch takes nothing");
        assert!(r.c.status().contains("confirmed"), "{}", r.c.status());
        let i = r.current();
        r.take(1);
        let p = r.c.session().points[i].expect("taken");
        assert!(p.distance(truth(i)) < 1e-6, "same base, same point");
        // An arm that restarted at its first base is told apart.
        let mut m = Bench::from(reread(&b.journal), SourceKind::Arm, b.journal.clone());
        m.touch(DVec3::ZERO);
        assert!(m.c.status().contains("BASE MOVED"), "{}", m.c.status());
        m.key(Key::Char('l'));
        assert!(matches!(m.last(), Entry::RebaseStart { .. }));
    }

    #[test]
    fn a_journal_cut_after_any_entry_resumes_to_the_state_the_screen_showed() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(12);
        b.touch(DVec3::new(0.0, 40.0, 0.0));
        b.key(Key::Char('k'));
        b.key(Key::Char('s'));
        b.key(Key::Char('l'));
        b.base = DVec3::new(250.0, 10.0, 0.0);
        b.take(2);
        b.key(Key::Esc);
        b.key(Key::Char('l'));
        b.take(3);
        b.key(Key::Char('l'));
        b.take(4);
        b.key(Key::Backspace);
        b.take(1);
        assert!(b.journal.iter().any(|e| matches!(e, Entry::Rebase { .. })));
        // A kill lands between two journal lines: whatever was on screen then is what a
        // resume of the lines so far gives (the cursor aside, which is not journaled).
        for (n, shown) in &b.states {
            let r = reread(&b.journal[..*n]);
            assert_eq!(r.points.len(), shown.points.len());
            for (a, c) in r.points.iter().zip(&shown.points) {
                assert_eq!(a.is_some(), c.is_some(), "after {n} lines");
                if let (Some(a), Some(c)) = (a, c) {
                    assert!(a.distance(*c) < 1e-9, "after {n} lines");
                }
            }
            assert_eq!(r.skipped, shown.skipped, "after {n} lines");
            assert_eq!(r.checks, shown.checks, "after {n} lines");
            assert_eq!(r.bases.len(), shown.bases.len(), "after {n} lines");
            assert_eq!(
                r.rebase.as_ref().map(|x| (x.points.len(), x.next)),
                shown.rebase.as_ref().map(|x| (x.points.len(), x.next)),
                "after {n} lines"
            );
        }
    }

    #[test]
    fn the_end_lists_what_was_skipped_and_quits_without_asking_once_written() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(20);
        let skipped = b.c.session().ids[b.current()].clone();
        b.key(Key::Char('s'));
        while !b.c.session().complete() {
            b.take(1);
        }
        assert!(matches!(
            b.commands.last(),
            Some(Command::Morph(Job {
                outputs: Some(_),
                ..
            }))
        ));
        b.send(Event::Written(Ok(())));
        assert!(matches!(b.last(), Entry::Finish));
        let end = b.c.view().end.expect("the end state");
        assert_eq!((end.taken, end.total), (88, 89));
        assert_eq!(end.skipped, vec![skipped]);
        insta::assert_snapshot!("end", b.screen());
        b.key(Key::Char('q'));
        assert!(b.c.quit());
    }

    #[test]
    fn a_check_on_the_last_marker_is_not_hidden_by_the_writing() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(88);
        b.touch(DVec3::new(0.0, 30.0, 0.0));
        assert!(b.c.session().complete());
        assert!(b.c.status().starts_with("CHECK"), "{}", b.c.status());
        assert!(b.c.view().end.is_some_and(|e| !e.written));
    }

    #[test]
    fn a_point_changed_after_the_outputs_makes_them_stale_and_they_are_written_again() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        while !b.c.session().complete() {
            b.take(1);
        }
        b.send(Event::Written(Ok(())));
        assert!(b.c.session().finished);
        let n = b.commands.len();
        b.touch(DVec3::new(0.0, 40.0, 0.0));
        assert!(
            !b.c.session().finished,
            "the written outputs no longer match"
        );
        assert!(
            b.commands[n..].iter().any(|c| matches!(
                c,
                Command::Morph(Job {
                    outputs: Some(_),
                    ..
                })
            )),
            "written again"
        );
        assert!(!b.c.view().end.expect("end").written);
        b.key(Key::Char('q'));
        assert!(!b.c.quit(), "q asks while they are stale");
        // Resumed, a finished session with an arm asks for its touch too.
        let r = Bench::from(reread(&b.journal), SourceKind::Arm, b.journal.clone());
        assert!(r.c.status().contains("RESUMED"), "{}", r.c.status());
    }

    #[test]
    fn outputs_written_for_an_older_session_are_not_taken_as_finished() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        while !b.c.session().complete() {
            b.take(1);
        }
        // The outputs are on their way; meanwhile a point is retaken, 1 mm over.
        b.key(Key::Backspace);
        b.touch(DVec3::new(1.0, 0.0, 0.0));
        let n = b.commands.len();
        b.send(Event::Written(Ok(())));
        assert!(!b.c.session().finished, "those files hold the old point");
        assert!(!b.journal.iter().any(|e| matches!(e, Entry::Finish)));
        assert!(
            b.commands[n..].iter().any(|c| matches!(
                c,
                Command::Morph(Job {
                    outputs: Some(_),
                    ..
                })
            )),
            "asked again for the session as it is"
        );
        b.send(Event::Written(Ok(())));
        assert!(b.c.session().finished);
    }

    #[test]
    fn typed_input_is_bounded() {
        let mut b = Bench::new(SourceKind::Typed, Mode::Markers);
        b.keys(&"1".repeat(500));
        assert_eq!(b.c.view().source.input.map(|s| s.len()), Some(INPUT_MAX));
        assert!(b.c.view().status_is_warning);
    }

    #[test]
    fn backspace_while_re_basing_drops_the_selected_touch() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(12);
        b.key(Key::Char('l'));
        b.base = DVec3::new(200.0, 0.0, 0.0);
        b.take(1);
        let touched = b.c.session().rebase.as_ref().expect("re-basing").points[0].0;
        b.c.session.current = touched;
        b.key(Key::Backspace);
        assert!(matches!(b.last(), Entry::RebaseDrop { .. }));
        assert!(
            b.c.session()
                .rebase
                .as_ref()
                .expect("re-basing")
                .points
                .is_empty()
        );
        assert!(b.c.session().taken(touched), "the first capture stays");
    }

    #[test]
    fn the_right_side_view_for_a_right_side_marker() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        let first_right =
            b.c.session()
                .ids
                .iter()
                .position(|id| id.starts_with("r_"))
                .expect("a right marker");
        while b.current() < first_right {
            b.take(1);
        }
        let v = b.c.view();
        assert_eq!(v.diagram_side, DiagramSide::Right);
        assert_eq!(v.side_word, "RIGHT");
        assert!(v.role.contains("stand at the horse's right"), "{}", v.role);
        insta::assert_snapshot!("right_side_view", b.screen());
    }

    #[test]
    fn the_report_says_what_a_fit_still_needs_from_the_real_morph() {
        let mut b = Bench::new(SourceKind::Arm, Mode::Markers);
        b.take(5);
        let worker = crate::capture::worker::Worker::spawn(canonical());
        let job = b
            .commands
            .iter()
            .rev()
            .find_map(|c| match c {
                Command::Morph(j) => Some(j.clone()),
                _ => None,
            })
            .expect("a morph");
        let generation = job.generation;
        worker.submit(job);
        let o = worker.wait_for(generation).expect("an outcome");
        assert!(
            matches!(&o.result, Err(NoFit::TooFewMarkers { taken: 5, .. })),
            "{:?}",
            o.result.as_ref().err()
        );
        b.send(Event::Morphed(Box::new(o)));
        let why = b.c.view().report.no_fit.expect("a reason");
        assert!(
            why.contains("7 more marker(s)") && why.contains("tail_base"),
            "{why}"
        );
    }

    #[test]
    fn typed_points_and_measurements_parse_with_their_units() {
        assert_eq!(parse_point("1 2 3").unwrap(), DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(
            parse_point("1, 2, 3 cm").unwrap(),
            DVec3::new(10.0, 20.0, 30.0)
        );
        assert!(parse_point("1 2").is_err());
        assert!(parse_point("1 2 x").unwrap_err().contains("`x`"));
        assert!(parse_point("1 2 3 furlong").is_err());
        assert!((parse_measurement("withers_height", "102 cm").unwrap() - 1.02).abs() < 1e-12);
        assert!((parse_measurement("withers_height", "40.5in").unwrap() - 1.0287).abs() < 1e-9);
        let hh = parse_measurement("withers_height", "14.2 hh").unwrap();
        assert!((hh - 58.0 * 0.0254).abs() < 1e-12);
        assert!(
            parse_measurement("withers_height", "14.4 hh")
                .unwrap_err()
                .contains("0 to 3")
        );
        assert!(
            parse_measurement("heart_girth", "14.2 hh")
                .unwrap_err()
                .contains("heights")
        );
        assert!(
            parse_measurement("withers_height", "102")
                .unwrap_err()
                .contains("unit")
        );
        assert!(
            parse_measurement("withers_height", "102 mm")
                .unwrap_err()
                .contains("plausible")
        );
    }

    #[test]
    fn a_tape_session_types_values_and_letters_stay_in_the_value() {
        let mut b = Bench::new(SourceKind::Tape, Mode::Tape);
        let id = b.c.session().ids[0].clone();
        b.keys("11 hh");
        assert_eq!(
            b.c.session().taken_count(),
            0,
            "s and h typed, not acted on"
        );
        b.key(Key::Enter);
        assert!(
            matches!(b.last(), Entry::Measurement { id: i, .. } if *i == id),
            "{}",
            b.c.status()
        );
        b.keys("abc");
        b.key(Key::Enter);
        assert!(b.c.view().status_is_warning);
        assert!(
            b.c.status().contains("`abc` is not a value"),
            "{}",
            b.c.status()
        );
        assert_eq!(
            b.c.view().source.input.as_deref(),
            Some("abc"),
            "kept to correct"
        );
    }
}
