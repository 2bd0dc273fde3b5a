//! Where captured points come from, each in a thread that talks to the capture loop over
//! channels: a real arm on a serial port, the project's emulated arm on a pseudo-terminal
//! (driven through the same host code), or a recorded session played back. Every byte to
//! and from an arm is recorded to the session's serial.log, so any session replays.

use crate::digitizer::emulator::{Emulator, EmulatorConfig, Placement, Target};
use crate::digitizer::serial::{
    Event, Host, HostOptions, SerialTransport, Transport, TransportError,
};
use crate::digitizer::session_log::Recorder;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What a source reports.
#[derive(Clone, Debug, PartialEq)]
pub enum SourceEvent {
    /// Signed on: the arm's description.
    Connected(String),
    /// The live tip, millimetres in the arm's current base frame, and the pedal.
    Tip(DVec3, bool),
    /// A point captured by the pedal, millimetres, current base frame.
    Point(DVec3),
    /// The port went away: capture is paused until it is back.
    Disconnected(String),
    /// The port is back.
    Reconnected,
    /// The emulated stylus cannot reach the current marker from this base: re-base.
    OutOfReach(String),
    /// The emulated stylus rests on the marker.
    Reached(String),
    /// The source cannot go on.
    Failed(String),
    /// A replayed session has no more points.
    Ended,
    /// Something the operator should know that does not stop the source.
    Warning(String),
}

/// What the capture loop asks of a source.
#[derive(Clone, Debug, PartialEq)]
pub enum SourceCommand {
    /// (Emulated arm) rest the stylus on this marker of the target horse.
    Aim(String),
    /// (Emulated arm) move the tip by this much, millimetres.
    Nudge(DVec3),
    /// (Emulated arm) press the pedal, as the operator's Enter or Space.
    Press,
    /// (Emulated arm) move the arm's base to reach the current marker.
    MoveBase,
    /// (Emulated arm) pull the cable for this long, to practise a disconnect.
    Unplug(Duration),
    /// (Emulated arm) put the stand back where it last stood in this session (it keeps its
    /// place in the session directory, as a real stand leaves marks on the floor).
    RestoreBase,
    /// Stop.
    Quit,
}

/// A running source.
pub struct Source {
    /// Events from the source.
    pub events: Receiver<SourceEvent>,
    commands: Sender<SourceCommand>,
    handle: Option<JoinHandle<()>>,
}

impl Source {
    /// Sends a command (ignored when the source has ended).
    pub fn send(&self, c: SourceCommand) {
        let _ = self.commands.send(c);
    }
}

impl Drop for Source {
    fn drop(&mut self) {
        let _ = self.commands.send(SourceCommand::Quit);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Passes a transport's disconnects and reconnects on to the capture loop.
struct Notify<T: Transport> {
    inner: T,
    tx: Sender<SourceEvent>,
}

impl<T: Transport> Notify<T> {
    fn watch<R>(&self, r: Result<R, TransportError>) -> Result<R, TransportError> {
        if let Err(e @ TransportError::Disconnected { .. }) = &r {
            let _ = self.tx.send(SourceEvent::Disconnected(e.to_string()));
        }
        r
    }
}

impl<T: Transport> Transport for Notify<T> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let r = self.inner.write_all(bytes);
        self.watch(r)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let r = self.inner.read(buf, timeout);
        self.watch(r)
    }
    fn flush_input(&mut self) -> Result<(), TransportError> {
        self.inner.flush_input()
    }
    fn reconnect(&mut self) -> Result<(), TransportError> {
        self.inner.reconnect()
    }
    fn pause(&mut self, d: Duration) {
        self.inner.pause(d)
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
    fn event(&mut self, event: &Event) {
        if *event == Event::Reconnect {
            let _ = self.tx.send(SourceEvent::Reconnected);
        }
        self.inner.event(event)
    }
    fn name(&self) -> String {
        self.inner.name()
    }
}

// Line-buffered: a SIGKILL loses at most the line being written.
type LoggedHost = Host<Notify<Recorder<SerialTransport, std::io::LineWriter<std::fs::File>>>>;

fn open_host(
    port: &str,
    baud: u32,
    log: &Path,
    tx: &Sender<SourceEvent>,
    what: &str,
) -> anyhow::Result<LoggedHost> {
    use anyhow::Context;
    let serial =
        SerialTransport::open(port, baud).with_context(|| format!("cannot open {port}"))?;
    let file = std::fs::OpenOptions::new()
        .create_new(true)
        .write(true)
        .open(log)
        .with_context(|| format!("cannot open {}", log.display()))?;
    let headers = [
        ("session", what.to_string()),
        ("device", port.to_string()),
        ("baud", baud.to_string()),
        ("generator", "canter capture".to_string()),
    ];
    let recorder = Recorder::new(serial, std::io::LineWriter::new(file), &headers)?;
    let mut host = Host::new(
        Notify {
            inner: recorder,
            tx: tx.clone(),
        },
        HostOptions::default(),
    );
    let info = host
        .connect()
        .with_context(|| format!("cannot sign on to {port}"))?;
    let _ = tx.send(SourceEvent::Connected(format!(
        "{} {} (serial {}) on {port}",
        info.product_name, info.model, info.serial
    )));
    Ok(host)
}

/// Polls `host` until told to quit, reporting the tip and captured points; `step` runs
/// each turn with the commands received (the emulated operator's hands).
fn poll_loop(
    mut host: LoggedHost,
    tx: Sender<SourceEvent>,
    rx: Receiver<SourceCommand>,
    mut step: impl FnMut(&SourceCommand, &Sender<SourceEvent>),
    mut each: impl FnMut(bool),
) {
    let period = Duration::from_millis(10);
    let mut last_tip = Instant::now() - Duration::from_secs(1);
    loop {
        let tick = Instant::now();
        while let Ok(c) = rx.try_recv() {
            if c == SourceCommand::Quit {
                let _ = host.close();
                return;
            }
            step(&c, &tx);
        }
        let before = host.points().len();
        match host.poll() {
            Ok(sample) => {
                let captured = host.points().len() > before;
                each(captured);
                if let Some(p) = sample.captured {
                    let _ = tx.send(SourceEvent::Point(DVec3::from_array(p.tip_mm)));
                }
                if last_tip.elapsed() > Duration::from_millis(50) {
                    let _ = tx.send(SourceEvent::Tip(
                        sample.pose.tip_mm(),
                        sample.packet.buttons != 0,
                    ));
                    last_tip = Instant::now();
                }
            }
            Err(e) => {
                let _ = tx.send(SourceEvent::Failed(format!("{e:#}")));
                return;
            }
        }
        std::thread::sleep(period.saturating_sub(tick.elapsed()));
    }
}

/// A real arm on `port`.
pub fn port(port: &str, baud: u32, log: PathBuf) -> Source {
    let (tx, events) = channel();
    let (commands, rx) = channel();
    let port = port.to_string();
    let handle = std::thread::spawn(move || {
        match open_host(&port, baud, &log, &tx, "capture from a digitizer arm") {
            Ok(host) => poll_loop(host, tx, rx, |_, _| {}, |_| {}),
            Err(e) => {
                let _ = tx.send(SourceEvent::Failed(format!("{e:#}")));
            }
        }
    });
    Source {
        events,
        commands,
        handle: Some(handle),
    }
}

/// The emulated arm on a pseudo-terminal in `dir`, its stylus resting on the markers of
/// `targets` (world frame, millimetres) placed in front of it at `scale`; everything is
/// recorded to `log`.
pub fn emulated(targets: Vec<Target>, scale: f64, dir: PathBuf, log: PathBuf) -> Source {
    let (tx, events) = channel();
    let (commands, rx) = channel();
    let handle = std::thread::spawn(move || {
        let emu = match Emulator::spawn(EmulatorConfig::default(), &dir, "arm") {
            Ok(e) => e,
            Err(e) => {
                let _ = tx.send(SourceEvent::Failed(format!(
                    "cannot start the emulated arm: {e}"
                )));
                return;
            }
        };
        let path = emu.path().to_string_lossy().into_owned();
        let host = match open_host(&path, 115200, &log, &tx, "capture from the emulated arm") {
            Ok(h) => h,
            Err(e) => {
                let _ = tx.send(SourceEvent::Failed(format!("{e:#}")));
                return;
            }
        };
        let placed = Placement {
            scale,
            width_scale: 1.0,
            at_mm: DVec3::new(300.0, 0.0, 0.0),
        }
        .place(&targets);
        let ctl = emu.control().clone();
        // Where the stand was last put, kept beside the session's serial logs.
        let marks = log.parent().map_or_else(
            || PathBuf::from("emulated-base.json"),
            |d| d.join("emulated-base.json"),
        );
        let mut aim: Option<DVec3> = None;
        let mut nudge = DVec3::ZERO;
        // The arm's base, as a translation of the first base (millimetres).
        let mut base = DVec3::ZERO;
        let pressed: std::cell::Cell<Option<Instant>> = std::cell::Cell::new(None);
        let reach = |ctl: &crate::digitizer::emulator::ArmControl,
                     aim: Option<DVec3>,
                     nudge: DVec3,
                     base: DVec3,
                     tx: &Sender<SourceEvent>,
                     id: &str| {
            if let Some(a) = aim {
                let _ = tx.send(match ctl.move_tip_to(a - base + nudge) {
                    Ok(_) => SourceEvent::Reached(id.to_string()),
                    Err(_) => SourceEvent::OutOfReach(id.to_string()),
                });
            }
        };
        let mut current = String::new();
        // Where the stylus was sent for each captured point (the emulated operator's
        // memory of what it touched), and where it is sent now.
        let taken: std::cell::RefCell<Vec<DVec3>> = std::cell::RefCell::new(Vec::new());
        let aim_now: std::cell::Cell<Option<DVec3>> = std::cell::Cell::new(None);
        poll_loop(
            host,
            tx,
            rx,
            |c, tx| match c {
                SourceCommand::Aim(id) => {
                    current = id.clone();
                    aim = placed.iter().find(|t| &t.id == id).map(|t| t.mm);
                    aim_now.set(aim);
                    nudge = DVec3::ZERO;
                    reach(&ctl, aim, nudge, base, tx, &current);
                }
                SourceCommand::Nudge(d) => {
                    nudge += *d;
                    reach(&ctl, aim, nudge, base, tx, &current);
                }
                SourceCommand::Press => {
                    ctl.press(1);
                    pressed.set(Some(Instant::now()));
                }
                SourceCommand::MoveBase => {
                    // Move the stand so that the current marker and the captured ones
                    // nearest to it sit about 30 cm in front of the arm: an operator
                    // leapfrogs so that the markers to re-touch are in reach too.
                    if let Some(a) = aim {
                        let mut near: Vec<DVec3> = taken.borrow().clone();
                        near.sort_by(|p, q| p.distance(a).total_cmp(&q.distance(a)));
                        near.truncate(3);
                        if near.is_empty() {
                            // Nothing taken yet: cover the first markers of the protocol.
                            near = placed.iter().take(6).map(|t| t.mm).collect();
                        }
                        near.push(a);
                        let c = near.iter().sum::<DVec3>() / near.len() as f64;
                        base = c - DVec3::new(300.0, 0.0, 0.0);
                        if let Ok(json) = serde_json::to_string(&base.to_array()) {
                            let _ = std::fs::write(&marks, json);
                        }
                        reach(&ctl, aim, nudge, base, tx, &current);
                    }
                }
                SourceCommand::RestoreBase => {
                    match std::fs::read_to_string(&marks)
                        .ok()
                        .and_then(|t| serde_json::from_str::<[f64; 3]>(&t).ok())
                    {
                        Some(b) => {
                            base = DVec3::from_array(b);
                            reach(&ctl, aim, nudge, base, tx, &current);
                        }
                        None => {
                            let _ = tx.send(SourceEvent::Warning(
                                "the emulated stand has not moved in this session".into(),
                            ));
                        }
                    }
                }
                SourceCommand::Unplug(d) => {
                    ctl.inject(crate::digitizer::emulator::Fault::Disconnect { down_for: *d })
                }
                SourceCommand::Quit => {}
            },
            |captured| {
                if captured && let Some(a) = aim_now.get() {
                    taken.borrow_mut().push(a);
                }
                if let Some(t) = pressed.get()
                    && (captured || t.elapsed() > Duration::from_millis(300))
                {
                    ctl.release();
                    pressed.set(None);
                }
            },
        );
        emu.stop();
    });
    Source {
        events,
        commands,
        handle: Some(handle),
    }
}

/// A recorded session's captured points, played back at their own pace (`speed` times
/// faster).
pub fn replay(points: Vec<(f64, DVec3)>, speed: f64) -> Source {
    let (tx, events) = channel();
    let (commands, rx) = channel::<SourceCommand>();
    let handle = std::thread::spawn(move || {
        let _ = tx.send(SourceEvent::Connected("recorded session".into()));
        let start = Instant::now();
        let t0 = points.first().map_or(0.0, |p| p.0);
        for (t, p) in points {
            let due = Duration::from_secs_f64(((t - t0) / speed.max(1e-3)).max(0.0));
            while start.elapsed() < due {
                if let Ok(SourceCommand::Quit) = rx.try_recv() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = tx.send(SourceEvent::Tip(p, true));
            let _ = tx.send(SourceEvent::Point(p));
        }
        let _ = tx.send(SourceEvent::Ended);
    });
    Source {
        events,
        commands,
        handle: Some(handle),
    }
}

/// Text formats an `--ascii` source reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TextFormat {
    /// MicroScribe Utility Software lines (microscribe-hci.md §5.1).
    Mus,
    /// Polhemus FASTRAK records, output list 2,4,1 (§5.3).
    Fastrak,
}

/// Points typed as text by another program into `path` (a file that grows, a named pipe,
/// or `-` for standard input), one per line, in `unit`.
pub fn ascii(path: String, unit: crate::digitizer::LengthUnit, format: TextFormat) -> Source {
    use crate::digitizer::ascii::{FastrakReader, MusReader};
    use std::io::Read;
    let (tx, events) = channel();
    let (commands, rx) = channel::<SourceCommand>();
    let handle = std::thread::spawn(move || {
        let mut input: Box<dyn Read> = if path == "-" {
            Box::new(std::io::stdin())
        } else {
            match std::fs::File::open(&path) {
                Ok(f) => Box::new(f),
                Err(e) => {
                    let _ = tx.send(SourceEvent::Failed(format!("cannot open {path}: {e}")));
                    return;
                }
            }
        };
        let _ = tx.send(SourceEvent::Connected(format!("text points from {path}")));
        let mut mus = MusReader::new(unit);
        let mut ftk = match FastrakReader::try_with_items(vec![2, 4, 1], unit) {
            Ok(r) => r,
            Err(e) => {
                let _ = tx.send(SourceEvent::Failed(e));
                return;
            }
        };
        let mut buf = [0u8; 4096];
        loop {
            if let Ok(SourceCommand::Quit) = rx.try_recv() {
                return;
            }
            let n = match input.read(&mut buf) {
                Ok(n) => n,
                Err(e) => {
                    let _ = tx.send(SourceEvent::Failed(format!("reading {path}: {e}")));
                    return;
                }
            };
            if n == 0 {
                if path == "-" {
                    mus.finish();
                    ftk.finish();
                } else {
                    // A file another program is still writing: wait for more.
                    std::thread::sleep(Duration::from_millis(100));
                    continue;
                }
            }
            mus.push(&buf[..n]);
            ftk.push(&buf[..n]);
            let mut points = Vec::new();
            match format {
                TextFormat::Mus => {
                    while let Some(r) = mus.next() {
                        points.push(
                            r.map(|p| DVec3::from_array(p.tip_mm))
                                .map_err(|e| e.to_string()),
                        );
                    }
                }
                TextFormat::Fastrak => {
                    while let Some(r) = ftk.next() {
                        points.push(match r {
                            Ok(rec) => rec
                                .position_mm
                                .map(DVec3::from_array)
                                .ok_or_else(|| format!("line {}: no position", rec.line)),
                            Err(e) => Err(e.to_string()),
                        });
                    }
                }
            }
            for p in points {
                let _ = tx.send(match p {
                    Ok(p) => SourceEvent::Point(p),
                    Err(e) => SourceEvent::Warning(format!("{path}: {e} (line skipped)")),
                });
            }
            if n == 0 {
                let _ = tx.send(SourceEvent::Ended);
                return;
            }
        }
    });
    Source {
        events,
        commands,
        handle: Some(handle),
    }
}
