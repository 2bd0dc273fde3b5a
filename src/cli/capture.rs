//! `canter capture`: the terminal UI that walks the operator through the marker (or tape)
//! protocol, takes each point from the arm (or the keyboard), checks it against the
//! others at once, morphs in the background, and journals everything.

use super::paths;
use crate::capture::journal::{Entry, Journal};
use crate::capture::predict;
use crate::capture::session::{Mode, Rebasing, Session};
use crate::capture::source::{self, Source, SourceCommand, SourceEvent};
use crate::capture::worker::{Job, Worker};
use crate::model::Canonical;
use crate::report::Input;
use crate::tui::view::{
    CaptureView, DiagramPoint, DiagramSide, Mode as ViewMode, PointKind, ReportPanel, Row,
    RowState, SourcePanel,
};
use anyhow::Context;
use glam::DVec3;
use ratatui::crossterm::event::{self, Event as TermEvent, KeyCode, KeyEventKind, KeyModifiers};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// `canter capture`.
#[derive(clap::Args, Debug, Clone)]
#[command(group(clap::ArgGroup::new("source").args(["port", "ascii", "emulate", "replay", "typed", "tape"])))]
pub struct CaptureArgs {
    /// Session directory: the journal, serial.log and the outputs. Given alone, resumes it.
    #[arg(long, default_value = "capture-session")]
    pub session: PathBuf,
    /// A real arm on this serial port.
    #[arg(long)]
    pub port: Option<String>,
    /// Baud rate of the arm.
    #[arg(long, default_value_t = 115200)]
    pub baud: u32,
    /// Points typed as text by the arm's own software into a file, a named pipe or `-`
    /// (standard input), one per capture.
    #[arg(long)]
    pub ascii: Option<String>,
    /// Unit of the `--ascii` coordinates (mm, cm, m, in).
    #[arg(long = "unit", default_value = "mm")]
    pub unit_text: String,
    /// Line format of `--ascii`: mus (MicroScribe Utility Software) or fastrak.
    #[arg(long, value_enum, default_value_t = super::digitizer::AsciiFormat::Mus)]
    pub format: super::digitizer::AsciiFormat,
    /// The emulated arm on a pseudo-terminal, its stylus on a synthetic horse.
    #[arg(long)]
    pub emulate: bool,
    /// The horse the emulated arm touches: a `canter synth` directory (its truth.glb);
    /// default a synthetic draft horse.
    #[arg(long)]
    pub emulate_target: Option<PathBuf>,
    /// Scale of the emulated horse: 0.111 for the paper's 1:9 model, 1 for a live animal
    /// (beyond one arm position: re-basing).
    #[arg(long, default_value_t = 1.0 / 9.0, value_parser = super::args::within(0.02, 5.0, ""))]
    pub emulate_scale: f64,
    /// A recorded serial session (serial.log or protocols/sessions/*.log), played back.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// How much faster than recorded to play `--replay`.
    #[arg(long, default_value_t = 1.0, value_parser = super::args::within(0.01, 1000.0, "x"))]
    pub speed: f64,
    /// Coordinates typed per marker: `x y z [unit]` (default mm).
    #[arg(long)]
    pub typed: bool,
    /// The tape protocol: each measurement typed with its unit (`102 cm`, `40.5 in`).
    #[arg(long)]
    pub tape: bool,
    /// The canonical model (default: canonical/horse.glb here, else the
    /// built-in horse).
    #[arg(long)]
    pub canonical: Option<PathBuf>,
}

/// The source of a session, as journaled so that a resume needs only `--session`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum SourceSpec {
    Port {
        port: String,
        baud: u32,
    },
    Ascii {
        path: String,
        unit: String,
        fastrak: bool,
    },
    Emulate {
        target: Option<PathBuf>,
        scale: f64,
    },
    Replay {
        log: PathBuf,
        speed: f64,
    },
    Typed,
    Tape,
}

impl SourceSpec {
    fn from_args(a: &CaptureArgs) -> Option<SourceSpec> {
        if let Some(p) = &a.port {
            Some(SourceSpec::Port {
                port: p.clone(),
                baud: a.baud,
            })
        } else if let Some(p) = &a.ascii {
            Some(SourceSpec::Ascii {
                path: p.clone(),
                unit: a.unit_text.clone(),
                fastrak: a.format == super::digitizer::AsciiFormat::Fastrak,
            })
        } else if a.emulate {
            Some(SourceSpec::Emulate {
                target: a.emulate_target.clone(),
                scale: a.emulate_scale,
            })
        } else if let Some(l) = &a.replay {
            Some(SourceSpec::Replay {
                log: l.clone(),
                speed: a.speed,
            })
        } else if a.typed {
            Some(SourceSpec::Typed)
        } else if a.tape {
            Some(SourceSpec::Tape)
        } else {
            None
        }
    }

    fn mode(&self) -> Mode {
        if *self == SourceSpec::Tape {
            Mode::Tape
        } else {
            Mode::Markers
        }
    }

    fn label(&self) -> String {
        match self {
            SourceSpec::Port { port, .. } => format!("arm on {port}"),
            SourceSpec::Ascii { path, .. } => format!("text points from {path}"),
            SourceSpec::Emulate { scale, .. } => format!("emulated arm, horse at scale {scale:.3}"),
            SourceSpec::Replay { log, .. } => format!("replay of {}", log.display()),
            SourceSpec::Typed => "typed coordinates".into(),
            SourceSpec::Tape => "tape measurements".into(),
        }
    }
}

/// The capture loop's state.
struct App {
    dir: PathBuf,
    canonical_path: Option<PathBuf>,
    canonical: Arc<Canonical>,
    session: Session,
    journal: Journal,
    spec: SourceSpec,
    source: Option<Source>,
    worker: Worker,
    submitted: u64,
    report: ReportPanel,
    flagged: Vec<String>,
    /// The latest morph's marker vertices at the canonical's size (world frame): the side
    /// view draws the horse in the posture the morph found.
    posed: Option<Vec<DVec3>>,
    busy_since: Option<Instant>,
    status: String,
    warning: bool,
    input: String,
    tip: Option<DVec3>,
    pedal: bool,
    disconnected: Option<String>,
    device: String,
    last_distance_cm: Option<f64>,
    /// Markers whose capture failed its check (left out of the others' predictions).
    suspects: Vec<String>,
    /// The emulated stylus rests on the current marker (always true for other sources).
    reached: bool,
    /// While re-basing: the marker to take next, which the new base must reach.
    rebase_next: usize,
    writing: Option<std::sync::mpsc::Receiver<Result<(), String>>>,
    help: bool,
    quit: bool,
    no_color: bool,
}

/// Runs `canter capture`.
pub fn run(a: &CaptureArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    {
        use std::io::IsTerminal;
        anyhow::ensure!(
            std::io::stdout().is_terminal()
                && (std::io::stdin().is_terminal() || a.ascii.as_deref() == Some("-")),
            "canter capture is an interactive screen and needs a terminal; for files use `canter morph`"
        );
    }
    let canonical_path = a.canonical.clone();
    let canonical = Arc::new(paths::canonical_model(canonical_path.as_deref()).load_model()?);
    let (mut journal, lines) = Journal::open(&a.session)?;
    let journaled = lines.first().and_then(|l| match l.entry.as_ref().ok()? {
        Entry::Start { source, .. } => serde_json::from_str::<SourceSpec>(source).ok(),
        _ => None,
    });
    let given = SourceSpec::from_args(a);
    let spec = match (&journaled, &given) {
        (Some(j), Some(g)) if j != g => anyhow::bail!(
            "{} is a session of {}; resume it with `canter capture --session {}` alone, or start a new one in another directory",
            a.session.display(),
            j.label(),
            a.session.display()
        ),
        (Some(j), _) => j.clone(),
        (None, Some(g)) => g.clone(),
        (None, None) => anyhow::bail!(
            "{} holds no session to resume: give a source (--port, --emulate, --replay, --typed or --tape)",
            a.session.display()
        ),
    };
    let mode = spec.mode();
    let resumed = Session::resume(mode, &lines);
    let set_aside = match &resumed.refused {
        Some((line, why)) => {
            let side = journal.set_aside(&lines[resumed.used..])?;
            Some(format!(
                "journal line {line} set aside ({why}), with {} later line(s), in {}",
                lines.len() - resumed.used - 1,
                side.file_name().map_or(side.display().to_string(), |n| n
                    .to_string_lossy()
                    .into_owned())
            ))
        }
        None => None,
    };
    if journaled.is_none() {
        journal.append(&Entry::Start {
            mode: mode.name().into(),
            source: serde_json::to_string(&spec)?,
        })?;
    }
    let entries: Vec<&Entry> = lines[..resumed.used]
        .iter()
        .filter_map(|l| l.entry.as_ref().ok())
        .collect();
    let session = resumed.session;
    let resumed = session.taken_count();
    let worker = Worker::spawn(canonical.clone());
    let mut app = App {
        dir: a.session.clone(),
        canonical_path,
        canonical,
        session,
        journal,
        spec: spec.clone(),
        source: None,
        worker,
        submitted: 0,
        report: ReportPanel::default(),
        flagged: Vec::new(),
        posed: None,
        busy_since: None,
        warning: set_aside.is_some(),
        status: match set_aside {
            Some(note) => note,
            None if resumed > 0 => format!("resumed {}: {resumed} taken", a.session.display()),
            None => "ready".into(),
        },
        input: String::new(),
        tip: None,
        pedal: false,
        disconnected: None,
        device: spec.label(),
        last_distance_cm: None,
        suspects: entries.iter().fold(Vec::new(), |mut v, e| {
            match e {
                Entry::Check { id, .. } => v.push(id.clone()),
                Entry::Retake { id } => v.retain(|s| s != id),
                _ => {}
            }
            v
        }),
        writing: None,
        reached: !matches!(spec, SourceSpec::Emulate { .. }),
        rebase_next: 0,
        help: false,
        quit: false,
        no_color: std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()),
    };
    app.source = app.start_source()?;
    app.aim();
    app.submit();
    let mut terminal = ratatui::try_init().context("cannot open the terminal")?;
    let result = app.event_loop(&mut terminal);
    ratatui::restore();
    result?;
    writeln!(
        out,
        "session {}: {} of {} taken; journal {}",
        app.dir.display(),
        app.session.taken_count(),
        app.session.ids.len(),
        app.journal.path().display()
    )?;
    if app.session.finished {
        writeln!(out, "wrote the model and report to {}", app.dir.display())?;
    } else {
        writeln!(
            out,
            "resume with: canter capture --session {}",
            app.dir.display()
        )?;
    }
    Ok(())
}

impl App {
    fn start_source(&self) -> anyhow::Result<Option<Source>> {
        // One log per run (serial.log, serial-2.log, ...): each replays on its own, and a
        // resumed session never rewrites what an earlier run recorded.
        let log = (1..)
            .map(|k| match k {
                1 => self.dir.join("serial.log"),
                k => self.dir.join(format!("serial-{k}.log")),
            })
            .find(|p| !p.exists())
            .unwrap_or_else(|| self.dir.join("serial.log"));
        Ok(match &self.spec {
            SourceSpec::Port { port, baud } => Some(source::port(port, *baud, log)),
            SourceSpec::Ascii {
                path,
                unit,
                fastrak,
            } => {
                let unit = super::digitizer::parse_unit(unit).map_err(anyhow::Error::msg)?;
                let format = if *fastrak {
                    source::TextFormat::Fastrak
                } else {
                    source::TextFormat::Mus
                };
                Some(source::ascii(path.clone(), unit, format))
            }
            SourceSpec::Emulate { target, scale } => {
                let truth = match target {
                    Some(d) => paths::load_model(&d.join("truth.glb"))?,
                    None => {
                        crate::synth::synth(
                            &self.canonical,
                            &crate::synth::SynthOptions {
                                preset: crate::synth::Preset::Draft,
                                seed: 1,
                                noise: 0.0,
                                scale: 1.0,
                            },
                        )
                        .truth
                    }
                };
                // 1 mm of noise at the animal's scale, as a careful operator leaves it.
                let mut rng = crate::synth::Rng::new(7);
                let targets = truth
                    .markers
                    .iter()
                    .map(|m| crate::digitizer::emulator::Target {
                        id: m.id.clone(),
                        mm: m.position * 1e3
                            + DVec3::new(rng.normal(), rng.normal(), rng.normal())
                                / scale.max(1e-3),
                    })
                    .collect();
                let dir =
                    std::env::temp_dir().join(format!("canter-capture-{}", std::process::id()));
                std::fs::create_dir_all(&dir)?;
                Some(source::emulated(targets, *scale, dir, log))
            }
            SourceSpec::Replay { log: file, speed } => {
                let text = crate::bounded::read_text(file, crate::bounded::SESSION_LOG)
                    .with_context(|| format!("cannot read {}", file.display()))?;
                let log = crate::digitizer::session_log::SessionLog::parse(&text)
                    .with_context(|| format!("{} is not a session log", file.display()))?;
                let r = crate::digitizer::session_log::replay(log, &file.display().to_string())
                    .with_context(|| format!("cannot replay {}", file.display()))?;
                // Points already in the journal were taken: play the rest.
                let skip = self.session.taken_count();
                let pts = r
                    .points
                    .iter()
                    .skip(skip)
                    .map(|p| (p.t_s, DVec3::from_array(p.tip_mm)))
                    .collect();
                Some(source::replay(pts, *speed))
            }
            SourceSpec::Typed | SourceSpec::Tape => None,
        })
    }

    fn event_loop(&mut self, terminal: &mut ratatui::DefaultTerminal) -> anyhow::Result<()> {
        while !self.quit {
            let view = self.view();
            terminal.draw(|f| crate::tui::draw(f, &view))?;
            if event::poll(Duration::from_millis(20))? {
                match event::read()? {
                    TermEvent::Key(k) if k.kind != KeyEventKind::Release => {
                        self.key(k.code, k.modifiers)?
                    }
                    _ => {}
                }
            }
            self.source_events()?;
            self.results();
            self.outputs_written()?;
        }
        Ok(())
    }

    fn key(&mut self, code: KeyCode, mods: KeyModifiers) -> anyhow::Result<()> {
        let typing = matches!(self.spec, SourceSpec::Typed | SourceSpec::Tape);
        if self.help && code != KeyCode::Char('q') {
            self.help = false;
            return Ok(());
        }
        match code {
            KeyCode::Char('c') if mods.contains(KeyModifiers::CONTROL) => self.quit = true,
            KeyCode::Char('q') if self.input.is_empty() => self.quit = true,
            KeyCode::Char('?') if self.input.is_empty() => self.help = true,
            KeyCode::Char('s') if self.input.is_empty() => {
                if let Some(id) = self.session.ids.get(self.session.current).cloned() {
                    self.record(Entry::Skip { id: id.clone() })?;
                    self.say(format!("skipped {id}"), false);
                    self.after_change();
                }
            }
            KeyCode::Char('l') if self.input.is_empty() && self.session.mode == Mode::Markers => {
                self.rebase_key()?
            }
            KeyCode::Char('w') if self.input.is_empty() => self.finish()?,
            KeyCode::Esc if self.session.rebase.is_some() => {
                self.record(Entry::RebaseCancelled)?;
                self.say("re-basing cancelled".into(), false);
            }
            KeyCode::Char('D') if matches!(self.spec, SourceSpec::Emulate { .. }) => {
                if let Some(s) = &self.source {
                    s.send(SourceCommand::Unplug(Duration::from_millis(1500)));
                }
            }
            KeyCode::Char(c @ ('x' | 'X' | 'y' | 'Y' | 'z' | 'Z'))
                if matches!(self.spec, SourceSpec::Emulate { .. }) =>
            {
                let d = if c.is_uppercase() { 10.0 } else { -10.0 };
                let v = match c.to_ascii_lowercase() {
                    'x' => DVec3::X,
                    'y' => DVec3::Y,
                    _ => DVec3::Z,
                } * d;
                if let Some(s) = &self.source {
                    s.send(SourceCommand::Nudge(v));
                }
                self.say(
                    format!(
                        "tip nudged {:+.0} cm along {}",
                        d / 10.0,
                        c.to_ascii_lowercase()
                    ),
                    false,
                );
            }
            KeyCode::Char(c) if typing => self.input.push(c),
            KeyCode::Backspace if !self.input.is_empty() => {
                self.input.pop();
            }
            KeyCode::Backspace => self.retake_previous()?,
            KeyCode::Up => self.select(-1),
            KeyCode::Down => self.select(1),
            KeyCode::Enter | KeyCode::Char(' ') => self.capture_key()?,
            _ => {}
        }
        Ok(())
    }

    fn say(&mut self, s: String, warning: bool) {
        self.status = s;
        self.warning = warning;
    }

    /// Checks `e` ([`Session::check`]), journals it (flushed to disk), then applies it;
    /// `false` (and the reason on the status line) when the check refuses it.
    fn record(&mut self, e: Entry) -> anyhow::Result<bool> {
        if let Err(why) = self.session.check(&e) {
            self.say(format!("not taken: {why}"), true);
            return Ok(false);
        }
        self.journal.append(&e)?;
        self.session.apply(&e);
        Ok(true)
    }

    fn select(&mut self, d: isize) {
        let n = self.session.ids.len() as isize;
        self.session.current = ((self.session.current as isize + d).rem_euclid(n)) as usize;
        self.aim();
    }

    fn aim(&mut self) {
        if let (Some(s), Some(id)) = (&self.source, self.session.ids.get(self.session.current)) {
            s.send(SourceCommand::Aim(id.clone()));
            if matches!(self.spec, SourceSpec::Emulate { .. }) {
                self.reached = false;
            }
        }
    }

    fn after_change(&mut self) {
        self.aim();
        self.submit();
        if self.session.complete()
            && !self.session.finished
            && let Err(e) = self.finish()
        {
            self.say(format!("cannot write the outputs: {e:#}"), true);
        }
    }

    fn retake_previous(&mut self) -> anyhow::Result<()> {
        let s = &self.session;
        let n = s.ids.len();
        let prev = (1..=n)
            .map(|k| (s.current + n - k) % n)
            .find(|&i| s.taken(i) || s.skipped[i]);
        if let Some(i) = prev {
            let id = s.ids[i].clone();
            self.record(Entry::Retake { id: id.clone() })?;
            self.suspects.retain(|s| s != &id);
            self.say(format!("retake {id}"), false);
            self.aim();
            self.submit();
        }
        Ok(())
    }

    fn rebase_key(&mut self) -> anyhow::Result<()> {
        if self.session.rebase.is_none() {
            if self.session.taken_count() < 3 {
                self.say(
                    "re-basing needs at least three captured markers".into(),
                    true,
                );
                return Ok(());
            }
            // The arm moves toward the marker to take next.
            if let Some(s) = &self.source {
                s.send(SourceCommand::MoveBase);
            }
            self.rebase_next = self.session.current;
            self.session.rebase = Some(Rebasing::default());
            if let Some(i) = self.rebase_candidate() {
                self.session.current = i;
            }
            self.aim();
            self.say(
                "RE-BASING: move the arm, then touch three markers already captured (↑↓ to choose); l to accept, Esc to cancel".into(),
                false,
            );
            return Ok(());
        }
        match self.session.accept_rebase() {
            Some(e) => {
                let rms = match &e {
                    Entry::Rebase { rms_mm, .. } => *rms_mm,
                    _ => 0.0,
                };
                self.record(e)?;
                self.say(
                    format!(
                        "re-based: fit r.m.s. {rms:.1} mm; later points map into the first frame"
                    ),
                    rms > 5.0,
                );
                self.aim();
            }
            None => self.say(
                "re-basing needs three markers touched from the new base".into(),
                true,
            ),
        }
        Ok(())
    }

    /// While re-basing: the captured marker nearest (on the canonical) to the marker to
    /// take next, not yet touched from the new base.
    fn rebase_candidate(&self) -> Option<usize> {
        let s = &self.session;
        let touched: Vec<usize> = s
            .rebase
            .as_ref()
            .map(|r| r.points.iter().map(|(i, _)| *i).collect())
            .unwrap_or_default();
        let goal = self.canonical.markers.get(self.rebase_next)?.position;
        (0..s.ids.len())
            .filter(|&i| s.taken(i) && !touched.contains(&i))
            .min_by(|&a, &b| {
                let d = |i: usize| self.canonical.markers[i].position.distance(goal);
                d(a).total_cmp(&d(b))
            })
    }

    fn capture_key(&mut self) -> anyhow::Result<()> {
        match &self.spec {
            SourceSpec::Emulate { .. } => {
                if let Some(s) = &self.source {
                    s.send(SourceCommand::Press);
                }
            }
            SourceSpec::Port { .. } => match self.tip {
                Some(t) if self.disconnected.is_none() => self.take(t)?,
                _ => self.say("no tip reading from the arm yet".into(), true),
            },
            SourceSpec::Replay { .. } | SourceSpec::Ascii { .. } => {}
            SourceSpec::Typed => {
                let text = std::mem::take(&mut self.input);
                match parse_point(&text) {
                    Ok(p) => self.take(p)?,
                    Err(e) => {
                        self.say(e, true);
                        self.input = text;
                    }
                }
            }
            SourceSpec::Tape => {
                let text = std::mem::take(&mut self.input);
                let id = self.session.ids[self.session.current].clone();
                match parse_measurement(&id, &text) {
                    Ok(v) => {
                        if !self.record(Entry::Measurement {
                            id: id.clone(),
                            value_m: v,
                            text: text.clone(),
                        })? {
                            return Ok(());
                        }
                        self.say(format!("{id} = {:.1} cm", v * 100.0), false);
                        self.after_change();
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
    fn take(&mut self, raw: DVec3) -> anyhow::Result<()> {
        if !self.reached {
            let id = self.session.ids[self.session.current].clone();
            self.say(
                format!(
                    "{id} is not under the stylus (out of reach?): not taken; press l to re-base"
                ),
                true,
            );
            return Ok(());
        }
        let Some(e) = self.session.capture(raw) else {
            self.say(
                "while re-basing, touch a marker already captured".into(),
                true,
            );
            return Ok(());
        };
        let id = self.session.ids[self.session.current].clone();
        let i = self.session.current;
        let rebasing = matches!(e, Entry::RebasePoint { .. });
        if !self.record(e)? {
            return Ok(());
        }
        if rebasing {
            let msg = match self.session.rebase_fit() {
                Some((_, rms)) => format!(
                    "re-basing: {} touched, fit r.m.s. {rms:.1} mm; l to accept",
                    self.session.rebase.as_ref().map_or(0, |r| r.points.len())
                ),
                None => format!(
                    "re-basing: {id} touched; touch {} more",
                    3usize
                        .saturating_sub(self.session.rebase.as_ref().map_or(0, |r| r.points.len()))
                ),
            };
            // On to the next captured marker nearest the new base.
            if let Some(j) = self.rebase_candidate() {
                self.session.current = j;
            }
            self.aim();
            self.say(msg, false);
            return Ok(());
        }
        let pts: Vec<Option<DVec3>> = self.session.points.clone();
        let suspects: Vec<usize> = self
            .suspects
            .iter()
            .filter_map(|id| self.session.index(id))
            .filter(|&k| k != i)
            .collect();
        let check = pts[i].and_then(|p| predict::check(&self.canonical, &pts, &suspects, i, p));
        self.suspects.retain(|s| s != &id);
        self.last_distance_cm = check.map(|c| c.distance / 10.0);
        if let Some(c) = check.filter(|c| c.failed()) {
            self.suspects.push(id.clone());
            self.record(Entry::Check {
                id: id.clone(),
                distance_mm: c.distance,
                limit_mm: c.limit,
            })?;
        }
        match check {
            Some(c) if c.failed() => self.say(
                format!(
                    "CHECK {id}: {:.1} cm from where the fit expects it (Backspace to retake)",
                    c.distance / 10.0
                ),
                true,
            ),
            _ => self.say(format!("took {id}"), false),
        }
        self.after_change();
        Ok(())
    }

    fn source_events(&mut self) -> anyhow::Result<()> {
        let events: Vec<SourceEvent> = match &self.source {
            Some(s) => s.events.try_iter().collect(),
            None => return Ok(()),
        };
        for ev in events {
            match ev {
                SourceEvent::Connected(d) => {
                    self.device = d;
                    self.aim();
                }
                SourceEvent::Tip(p, pedal) => {
                    self.tip = Some(p);
                    self.pedal = pedal;
                }
                SourceEvent::Point(p) => {
                    if self.disconnected.is_none() {
                        self.take(p)?;
                    }
                }
                SourceEvent::Disconnected(why) => {
                    self.say(
                        format!("ARM DISCONNECTED ({why}): capture paused until it is back"),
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
                        if let Some(s) = &self.source {
                            s.send(SourceCommand::MoveBase);
                        }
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
        }
        Ok(())
    }

    fn submit(&mut self) {
        self.submitted += 1;
        let input = match self.session.mode {
            Mode::Markers => Input::Markers(self.session.markers_m()),
            Mode::Tape => Input::Tape(self.session.values.clone()),
        };
        self.worker.submit(Job {
            generation: self.submitted,
            input,
        });
        self.busy_since = Some(Instant::now());
    }

    fn results(&mut self) {
        let Some(o) = self.worker.latest() else {
            return;
        };
        if o.generation == self.submitted {
            self.busy_since = None;
        }
        self.report.last_ms = Some(o.ms);
        match o.result {
            Ok(run) => {
                let r = &run.report;
                self.report.rms_mm = Some(r.rms_marker_error_m * 1e3);
                self.report.rms_pct = Some(r.rms_marker_error_pct);
                self.report.estimated = r.estimated.len();
                self.flagged = r.flagged.clone();
                let k = 1.0 / run.morph.scale.max(1e-6);
                self.posed =
                    (run.morph.model.markers.len() == self.canonical.markers.len()).then(|| {
                        run.morph
                            .model
                            .markers
                            .iter()
                            .map(|m| m.position * k)
                            .collect()
                    });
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
            Err(_) => {
                self.report = ReportPanel {
                    last_ms: Some(o.ms),
                    ..ReportPanel::default()
                };
                self.flagged.clear();
            }
        }
    }

    /// Starts writing the outputs in the background ([`write_outputs`]); the loop journals
    /// `finish` once they are on disk.
    fn finish(&mut self) -> anyhow::Result<()> {
        if self.writing.is_some() {
            return Ok(());
        }
        self.say("writing the model and report…".into(), false);
        let (tx, rx) = std::sync::mpsc::channel();
        let (dir, session) = (self.dir.clone(), self.session.clone());
        let canonical = self.canonical_path.clone();
        std::thread::spawn(move || {
            let _ = tx.send(
                write_outputs(&dir, &session, canonical.as_deref()).map_err(|e| format!("{e:#}")),
            );
        });
        self.writing = Some(rx);
        Ok(())
    }

    fn outputs_written(&mut self) -> anyhow::Result<()> {
        let Some(rx) = &self.writing else {
            return Ok(());
        };
        let Ok(result) = rx.try_recv() else {
            return Ok(());
        };
        self.writing = None;
        match result {
            Ok(()) => {
                if !self.session.finished {
                    self.record(Entry::Finish)?;
                }
                self.say(
                    format!(
                        "wrote markers, morphed.glb, report.json, report.txt and renders/ to {}",
                        self.dir.display()
                    ),
                    false,
                );
            }
            Err(e) => self.say(format!("cannot write the outputs: {e}"), true),
        }
        Ok(())
    }

    fn view(&self) -> CaptureView {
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
                flagged: self.flagged.contains(id),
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
                .map(|m| {
                    (
                        m.landmark.clone(),
                        if m.role.is_empty() {
                            m.side.clone()
                        } else {
                            m.role.clone()
                        },
                    )
                })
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
                    (i, m, p)
                })
                .map(|(i, m, p)| DiagramPoint {
                    z: p.z,
                    y: p.y,
                    far: side.far(&m.id),
                    kind: if i == s.current {
                        PointKind::Current
                    } else if self.flagged.contains(&m.id) {
                        PointKind::Flagged
                    } else if s.taken(i) {
                        PointKind::Taken
                    } else {
                        PointKind::Todo
                    },
                })
                .collect(),
            Mode::Tape => Vec::new(),
        };
        let tip = self.tip.map(|t| s.bases[s.base()].apply(t).to_array());
        let mut report = self.report.clone();
        report.busy = self.busy_since.map(|_| {
            format!(
                "morphing {} {}",
                s.taken_count(),
                match s.mode {
                    Mode::Markers => "markers",
                    Mode::Tape => "measurements",
                }
            )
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
            diagram_side: side,
            source: SourcePanel {
                name: self.device.clone(),
                tip_mm: tip,
                pedal: self.pedal,
                input: matches!(self.spec, SourceSpec::Typed | SourceSpec::Tape)
                    .then(|| self.input.clone()),
                disconnected: self.disconnected.clone(),
            },
            last_distance_cm: self.last_distance_cm,
            status: self.status.clone(),
            status_is_warning: self.warning,
            report,
            rebase: s
                .rebase
                .as_ref()
                .map(|r| (r.points.len(), s.rebase_fit().map(|f| f.1))),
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
            help: self.help,
            no_color: self.no_color,
        }
    }
}

/// Writes DIR/markers.csv (or tape.csv), the morphed model, the report and renders, each to
/// a temporary file renamed into place.
fn write_outputs(
    dir: &std::path::Path,
    session: &Session,
    canonical: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let mut input = match session.mode {
        Mode::Markers => {
            let mut set = crate::input::MarkerSet::new();
            for (id, p) in session.ids.iter().zip(&session.points) {
                set.set(id, p.map(|p| p * 1e-3))?;
            }
            let f = dir.join("markers.csv");
            paths::write_atomic(&f, set.to_csv(crate::input::Unit::Mm).as_bytes())?;
            super::morph::MorphArgs::new(Some(f), None, dir.to_path_buf())
        }
        Mode::Tape => {
            let mut sheet = crate::input::TapeSheet::new();
            for (id, v) in session.ids.iter().zip(&session.values) {
                sheet.set(id, *v)?;
            }
            let f = dir.join("tape.csv");
            paths::write_atomic(&f, sheet.to_csv(crate::input::Unit::Cm).as_bytes())?;
            super::morph::MorphArgs::new(None, Some(f), dir.to_path_buf())
        }
    };
    input.canonical = canonical.map(std::path::Path::to_path_buf);
    let mut sink = Vec::new();
    super::morph::run_morph(&input, &mut sink)?;
    let model = paths::load_model(&dir.join("morphed.glb"))?;
    let renders = dir.join("renders");
    std::fs::create_dir_all(&renders)?;
    use crate::render::{RenderOptions, View};
    use crate::scene::Layer;
    for (name, view, layers) in [
        ("skin-side", View::Side, vec![Layer::Skin, Layer::Markers]),
        ("skin-three-quarter", View::ThreeQuarter, vec![Layer::Skin]),
        (
            "components-side",
            View::Side,
            vec![Layer::Bones, Layer::Muscles, Layer::Tissue],
        ),
    ] {
        let opts = RenderOptions {
            view,
            caption: Some(format!("{}: {name}", dir.display())),
            ..Default::default()
        };
        let png = crate::render::render(&crate::scene::scene(&model, &layers), &opts).to_png()?;
        paths::write_atomic(&renders.join(format!("{name}.png")), &png)?;
    }
    Ok(())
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
                .map_err(|e| format!("unit `{}`: {e}", parts[3]))?,
        ),
        _ => {
            return Err(format!(
                "type `x y z [unit]`, e.g. `512.3 88.0 -140.2 mm`; got `{text}`"
            ));
        }
    };
    let mut v = [0.0; 3];
    for (k, s) in nums.iter().enumerate() {
        let x: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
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
    let split = t
        .find(|c: char| c.is_alphabetic())
        .ok_or_else(|| format!("give the unit too: `{t} cm`, `{t} in` …"))?;
    let (num, unit) = t.split_at(split);
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{}` is not a number", num.trim()))?;
    if crate::input::is_hands(unit) {
        let range = crate::input::TapeSheet::plausible_range(id).unwrap_or((0.0, f64::MAX));
        return crate::input::hands_within(id, v, range);
    }
    let unit: crate::input::Unit = unit
        .trim()
        .parse()
        .map_err(|e| format!("unit `{}`: {e}", unit.trim()))?;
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
}
