//! `canter capture`: the terminal UI that walks the operator through the marker (or tape)
//! protocol, takes each point from the arm (or the keyboard), checks it against the
//! others at once, morphs in the background, and journals everything.

use super::paths;
use crate::capture::journal::{Entry, Journal};
use crate::capture::machine::{Capture, Command, Event, SourceKind};
use crate::capture::session::{Mode, Session};
use crate::capture::source::{self, Source, SourceEvent};
use crate::capture::worker::Worker;
use crate::model::Canonical;
use crate::tui::keys::Key;
use anyhow::Context;
use glam::DVec3;
use ratatui::crossterm::event::{self, Event as TermEvent, KeyCode, KeyEventKind, KeyModifiers};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::Duration;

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

    fn kind(&self) -> SourceKind {
        match self {
            SourceSpec::Port { .. } => SourceKind::Arm,
            SourceSpec::Ascii { .. } => SourceKind::Text,
            SourceSpec::Emulate { .. } => SourceKind::Emulated,
            SourceSpec::Replay { .. } => SourceKind::Replay,
            SourceSpec::Typed => SourceKind::Typed,
            SourceSpec::Tape => SourceKind::Tape,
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
    let canonical = Arc::new(paths::canonical_model(a.canonical.as_deref()).load_model()?);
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
    let note = match &resumed.refused {
        Some((line, why)) => {
            let side = journal.set_aside(&lines[resumed.used..])?;
            Some((
                format!(
                    "journal line {line} set aside ({why}), with {} later line(s), in {}",
                    lines.len() - resumed.used - 1,
                    side.file_name().map_or(side.display().to_string(), |n| n
                        .to_string_lossy()
                        .into_owned())
                ),
                true,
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
    let session = resumed.session;
    let scratch = Scratch::new()?;
    let source = start_source(&spec, &a.session, &canonical, &session, &scratch.0)?;
    let worker = Worker::spawn(canonical.clone());
    let (mut capture, first) = Capture::new(canonical, session, spec.kind(), spec.label(), note);
    capture.set_no_color(std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()));
    let mut shell = Shell {
        dir: a.session.clone(),
        journal,
        source,
        worker,
        writing: None,
    };
    shell.run(first);
    let mut terminal = ratatui::try_init().context("cannot open the terminal")?;
    let result = shell.event_loop(&mut capture, &mut terminal);
    ratatui::restore();
    // Outputs being written are finished, not cut off by the exit.
    if let Some(rx) = shell.writing.take() {
        writeln!(out, "finishing the outputs being written…")?;
        if let Ok(r) = rx.recv() {
            shell.handle(&mut capture, Event::Written(r))?;
        }
    }
    drop(shell.source.take());
    drop(scratch);
    result?;
    let s = capture.session();
    writeln!(
        out,
        "session {}: {} of {} taken; journal {}",
        a.session.display(),
        s.taken_count(),
        s.ids.len(),
        shell.journal.path().display()
    )?;
    if s.finished {
        writeln!(out, "wrote the model and report to {}", a.session.display())?;
    } else {
        writeln!(
            out,
            "resume with: canter capture --session {}",
            a.session.display()
        )?;
    }
    Ok(())
}

/// A folder in the temporary directory for the emulated arm's pseudo-terminal link,
/// removed when the capture ends.
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> anyhow::Result<Scratch> {
        let tmp = std::env::temp_dir();
        // Folders of captures that were killed (their process is gone) go too.
        if std::path::Path::new("/proc/self").exists()
            && let Ok(entries) = std::fs::read_dir(&tmp)
        {
            for e in entries.flatten() {
                let name = e.file_name();
                let pid = name
                    .to_str()
                    .and_then(|n| n.strip_prefix("canter-capture-"))
                    .and_then(|p| p.parse::<u32>().ok());
                if let Some(pid) = pid
                    && !alive(pid)
                {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let dir = tmp.join(format!("canter-capture-{}", std::process::id()));
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot make {}", dir.display()))?;
        Ok(Scratch(dir))
    }
}

/// Whether process `pid` runs (Linux's /proc; a zombie, killed but not yet reaped, does
/// not).
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// What the capture machine is wired to: the journal, the source, the morph worker and
/// the thread writing the outputs.
struct Shell {
    dir: PathBuf,
    journal: Journal,
    source: Option<Source>,
    worker: Worker,
    writing: Option<Receiver<Result<(), String>>>,
}

impl Shell {
    /// Carries out the machine's `commands`.
    fn run(&mut self, commands: Vec<Command>) {
        for c in commands {
            match c {
                Command::Source(c) => {
                    if let Some(s) = &self.source {
                        s.send(c);
                    }
                }
                Command::Morph(job) => self.worker.submit(job),
                Command::Write(files) => {
                    let (tx, rx) = std::sync::mpsc::channel();
                    let dir = self.dir.clone();
                    std::thread::spawn(move || {
                        let _ = tx.send(write_outputs(&dir, &files).map_err(|e| format!("{e:#}")));
                    });
                    self.writing = Some(rx);
                }
            }
        }
    }

    fn handle(&mut self, capture: &mut Capture, ev: Event) -> anyhow::Result<()> {
        let commands = capture.handle(ev, &mut self.journal)?;
        self.run(commands);
        Ok(())
    }

    fn event_loop(
        &mut self,
        capture: &mut Capture,
        terminal: &mut ratatui::DefaultTerminal,
    ) -> anyhow::Result<()> {
        while !capture.quit() {
            let view = capture.view();
            terminal.draw(|f| crate::tui::draw(f, &view))?;
            if event::poll(Duration::from_millis(20))?
                && let TermEvent::Key(k) = event::read()?
                && k.kind != KeyEventKind::Release
                && let Some(key) = key_of(k.code, k.modifiers)
            {
                self.handle(capture, Event::Key(key))?;
            }
            let events: Vec<SourceEvent> = match &self.source {
                Some(s) => s.events.try_iter().collect(),
                None => Vec::new(),
            };
            for e in events {
                self.handle(capture, Event::Source(e))?;
            }
            for o in self.worker.finished() {
                self.handle(capture, Event::Morphed(Box::new(o)))?;
            }
            if let Some(rx) = &self.writing
                && let Ok(r) = rx.try_recv()
            {
                self.writing = None;
                self.handle(capture, Event::Written(r))?;
            }
        }
        Ok(())
    }
}

/// Writes a session's output files into `dir` as one set: all of them or none.
fn write_outputs(
    dir: &std::path::Path,
    files: &crate::capture::outputs::SessionOutputs,
) -> anyhow::Result<()> {
    let set: Vec<(PathBuf, &[u8])> = files
        .files
        .iter()
        .map(|(p, b)| (dir.join(p), b.as_slice()))
        .collect();
    for (p, _) in &set {
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot make {}", parent.display()))?;
        }
    }
    let refs: Vec<(&std::path::Path, &[u8])> = set.iter().map(|(p, b)| (p.as_path(), *b)).collect();
    paths::write_set(&refs)
}

/// The capture screen's key for a terminal key.
fn key_of(code: KeyCode, mods: KeyModifiers) -> Option<Key> {
    Some(match code {
        KeyCode::Char('c') if mods.contains(KeyModifiers::CONTROL) => Key::CtrlC,
        KeyCode::Char(c) => Key::Char(c),
        KeyCode::Enter => Key::Enter,
        KeyCode::Backspace => Key::Backspace,
        KeyCode::Esc => Key::Esc,
        KeyCode::Up => Key::Up,
        KeyCode::Down => Key::Down,
        _ => return None,
    })
}

/// The source of `spec` for `session` in `dir` (serial logs there), the emulated arm's
/// link in `scratch`.
fn start_source(
    spec: &SourceSpec,
    dir: &std::path::Path,
    canonical: &Canonical,
    session: &Session,
    scratch: &std::path::Path,
) -> anyhow::Result<Option<Source>> {
    // One log per run (serial.log, serial-2.log, ...): each replays on its own, and a
    // resumed session never rewrites what an earlier run recorded.
    let log = (1..)
        .map(|k| match k {
            1 => dir.join("serial.log"),
            k => dir.join(format!("serial-{k}.log")),
        })
        .find(|p| !p.exists())
        .unwrap_or_else(|| dir.join("serial.log"));
    Ok(match spec {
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
                        canonical,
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
                        + DVec3::new(rng.normal(), rng.normal(), rng.normal()) / scale.max(1e-3),
                })
                .collect();
            Some(source::emulated(
                targets,
                *scale,
                scratch.to_path_buf(),
                log,
            ))
        }
        SourceSpec::Replay { log: file, speed } => {
            let text = crate::bounded::read_text(file, crate::bounded::SESSION_LOG)
                .with_context(|| format!("cannot read {}", file.display()))?;
            let log = crate::digitizer::session_log::SessionLog::parse(&text)
                .with_context(|| format!("{} is not a session log", file.display()))?;
            let r = crate::digitizer::session_log::replay(log, &file.display().to_string())
                .with_context(|| format!("cannot replay {}", file.display()))?;
            // Points already in the journal were taken: play the rest.
            let skip = session.taken_count();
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
