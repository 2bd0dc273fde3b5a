//! `canter ports`, `canter digitizer probe|emulate|ascii|record-demo` and `canter replay`:
//! clap argument structs and `run` functions that write to a caller's `out` (no printing
//! deeper than `main`). Errors carry context naming the port or file.

use crate::digitizer::emulator::{
    self, Emulator, EmulatorConfig, Fault, LineNoise, Placement, Target,
};
use crate::digitizer::kinematics::Tip;
use crate::digitizer::serial::{BAUD_RATES, Host, HostOptions, SerialTransport, Transport};
use crate::digitizer::session_log::{self, Recorder, SessionLog};
use crate::digitizer::{LengthUnit, ascii};
use anyhow::{Context, Result, bail};
use glam::DVec3;
use serde::Serialize;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// `canter ports`: list serial ports.
#[derive(Debug, Clone, clap::Args)]
pub struct PortsArgs {
    /// Print JSON: [{"name", "kind"}].
    #[arg(long)]
    pub json: bool,
}

/// `canter replay LOG`: run a recorded session through the decoder.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The session log (protocols/session-log.md).
    pub log: PathBuf,
    /// Print {"device": {...}, "points": [{"index","t_s","tip_mm","marker"}]}.
    #[arg(long)]
    pub json: bool,
}

/// Which tip is fitted (`--tip`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TipArg {
    /// The standard point tip.
    Point,
    /// The standard ball tip (0.242 in shorter, microscribe-hci.md §3.3).
    Ball,
}

impl From<TipArg> for Tip {
    fn from(t: TipArg) -> Tip {
        match t {
            TipArg::Point => Tip::Point,
            TipArg::Ball => Tip::Ball,
        }
    }
}

/// `canter digitizer probe`: connect, read everything, print identity and the current tip.
#[derive(Debug, Clone, clap::Args)]
pub struct ProbeArgs {
    /// Serial port path (any path: /dev/ttyUSB0, /dev/pts/3, COM7).
    #[arg(long)]
    pub port: String,
    /// Baud rate: 9600, 14400, 19200, 28800, 38400, 57600 or 115200 (the arm auto-detects).
    #[arg(long, default_value_t = 115200, value_parser = parse_baud)]
    pub baud: u32,
    /// Tip fitted on the stylus.
    #[arg(long, value_enum, default_value_t = TipArg::Point)]
    pub tip: TipArg,
    /// Record the session to this log file.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `canter digitizer emulate --pty`: serve an emulated 3DX on a pseudo-terminal.
#[derive(Debug, Clone, clap::Args)]
pub struct EmulateArgs {
    /// Serve a pseudo-terminal (the only mode).
    #[arg(long, required = true)]
    pub pty: bool,
    /// Targets CSV (id,x,y,z,unit, world frame): the emulated operator puts the tip on each in
    /// turn and presses the pedal.
    #[arg(long)]
    pub targets: Option<PathBuf>,
    /// Scale applied to the targets.
    #[arg(long, default_value_t = 1.0 / 9.0, value_parser = super::args::within(0.02, 5.0, ""))]
    pub scale: f64,
    /// Seconds spent at each target.
    #[arg(long, default_value_t = 2.0, value_parser = super::args::within(0.2, 3600.0, " s"))]
    pub dwell: f64,
    /// Start with a session left open (microscribe-hci.md §6 pitfall 5).
    #[arg(long)]
    pub stale_session: bool,
    /// Directory for the stable symlink to the pty (default: a new temporary directory).
    #[arg(long)]
    pub link_dir: Option<PathBuf>,
}

/// Input format of `canter digitizer ascii`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AsciiFormat {
    /// MicroScribe Utility Software lines (microscribe-hci.md §5.1).
    Mus,
    /// Polhemus FASTRAK records, output list 2,4,1 (§5.3).
    Fastrak,
}

/// `canter digitizer ascii SOURCE`: read points typed as text from a file, stdin or a port.
#[derive(Debug, Clone, clap::Args)]
pub struct AsciiArgs {
    /// A file, `-` for stdin, or a serial port (a path under /dev/ or COMn).
    pub source: String,
    /// Unit of the coordinates (mm, cm, m, in).
    #[arg(long, value_parser = parse_unit)]
    pub unit: LengthUnit,
    /// Line format.
    #[arg(long, value_enum, default_value_t = AsciiFormat::Mus)]
    pub format: AsciiFormat,
    /// Baud rate when SOURCE is a serial port.
    #[arg(long, default_value_t = 115200, value_parser = parse_baud)]
    pub baud: u32,
    /// Stop reading a serial port after this many seconds of silence.
    #[arg(long, default_value_t = 5.0, value_parser = super::args::within(0.1, 86400.0, " s"))]
    pub idle_s: f64,
    /// Print JSON: {"points": [...], "errors": [...]}.
    #[arg(long)]
    pub json: bool,
}

/// `canter digitizer record-demo` (hidden): regenerate the committed sessions by driving the
/// emulator through the real host over a pty.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordDemoArgs {
    /// Targets CSV (id,x,y,z,unit; world frame).
    #[arg(long)]
    pub targets: PathBuf,
    /// Model scale (0.111 = 1:9).
    #[arg(long, default_value_t = 1.0 / 9.0, value_parser = super::args::within(0.02, 5.0, ""))]
    pub scale: f64,
    /// Extra width scale for draft proportions.
    #[arg(long, default_value_t = 1.15, value_parser = super::args::within(0.5, 2.0, ""))]
    pub width_scale: f64,
    /// Output directory (protocols/sessions).
    #[arg(long)]
    pub out: PathBuf,
}

/// The `canter digitizer …` subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum DigitizerCommand {
    /// Connect to an arm and print its identity, calibration and current tip.
    Probe(ProbeArgs),
    /// Serve an emulated MicroScribe 3DX on a pseudo-terminal until killed.
    Emulate(EmulateArgs),
    /// Read points from MUS or FASTRAK ASCII text.
    Ascii(AsciiArgs),
    /// Regenerate protocols/sessions/*.log through the emulator.
    #[command(hide = true)]
    RecordDemo(RecordDemoArgs),
}

fn parse_baud(s: &str) -> Result<u32, String> {
    let b: u32 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if BAUD_RATES.contains(&b) {
        Ok(b)
    } else {
        Err(format!("{b}: expected one of {BAUD_RATES:?}"))
    }
}

pub(crate) fn parse_unit(s: &str) -> Result<LengthUnit, String> {
    s.parse()
}

/// Runs a `canter digitizer` subcommand.
pub fn run_digitizer(cmd: &DigitizerCommand, out: &mut dyn Write) -> Result<()> {
    match cmd {
        DigitizerCommand::Probe(a) => run_probe(a, out),
        DigitizerCommand::Emulate(a) => run_emulate(a, out),
        DigitizerCommand::Ascii(a) => run_ascii(a, out),
        DigitizerCommand::RecordDemo(a) => run_record_demo(a, out),
    }
}

#[derive(Serialize)]
struct PortJson {
    name: String,
    kind: String,
}

/// `canter ports`.
pub fn run_ports(args: &PortsArgs, out: &mut dyn Write) -> Result<()> {
    let ports = serialport::available_ports().context("listing serial ports")?;
    let list: Vec<PortJson> = ports
        .into_iter()
        .map(|p| PortJson {
            name: p.port_name,
            kind: match p.port_type {
                serialport::SerialPortType::UsbPort(u) => format!(
                    "usb {:04x}:{:04x} {}",
                    u.vid,
                    u.pid,
                    u.product.unwrap_or_default()
                ),
                serialport::SerialPortType::PciPort => "pci".into(),
                serialport::SerialPortType::BluetoothPort => "bluetooth".into(),
                serialport::SerialPortType::Unknown => "unknown".into(),
            },
        })
        .collect();
    if args.json {
        serde_json::to_writer_pretty(&mut *out, &list)?;
        writeln!(out)?;
    } else if list.is_empty() {
        writeln!(
            out,
            "no serial ports found (any path still works with --port)"
        )?;
    } else {
        for p in &list {
            writeln!(out, "{}\t{}", p.name, p.kind)?;
        }
    }
    Ok(())
}

/// The `--json` output of `canter digitizer probe` (field names are a published format).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct ProbeJson {
    /// GET_PROD_NAME.
    pub product_name: String,
    /// GET_PROD_ID ("MSCR").
    pub product_id: String,
    /// GET_MODEL_NAME.
    pub model: String,
    /// GET_SERNUM.
    pub serial: String,
    /// GET_COMMENT.
    pub comment: String,
    /// GET_PRM_FORMAT.
    pub format: String,
    /// GET_VERSION.
    pub version: String,
    /// Counts per revolution per joint (1 = joint absent).
    pub counts_per_rev: [u32; 6],
    /// Current tip, base frame, millimetres (point tip unless `--tip ball`).
    pub tip_mm: [f64; 3],
    /// Stylus axis, unit vector.
    pub stylus_dir: [f64; 3],
    /// Buttons byte.
    pub buttons: u8,
}

/// `canter digitizer probe`.
pub fn run_probe(args: &ProbeArgs, out: &mut dyn Write) -> Result<()> {
    let serial = SerialTransport::open(&args.port, args.baud)
        .with_context(|| format!("opening {}", args.port))?;
    let transport: Box<dyn Transport> = match &args.record {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let headers = [
                ("port", args.port.clone()),
                ("baud", args.baud.to_string()),
                ("tip", format!("{:?}", args.tip).to_lowercase()),
                ("command", "canter digitizer probe".to_string()),
            ];
            Box::new(Recorder::new(
                serial,
                std::io::BufWriter::new(file),
                &headers,
            )?)
        }
        None => Box::new(serial),
    };
    let opts = HostOptions {
        tip: args.tip.into(),
        reconnect_for: Some(Duration::from_secs(3)),
        ..HostOptions::default()
    };
    let mut host = Host::new(transport, opts);
    let dev = host
        .connect()
        .with_context(|| format!("signing on to {}", args.port))?
        .clone();
    let sample = host
        .poll()
        .with_context(|| format!("polling {}", args.port))?;
    host.close()
        .with_context(|| format!("closing {}", args.port))?;
    let tip = sample.pose.tip_mm().to_array();
    let dir = sample.pose.stylus_dir().to_array();
    if args.json {
        let j = ProbeJson {
            product_name: dev.product_name.clone(),
            product_id: dev.product_id.clone(),
            model: dev.model.clone(),
            serial: dev.serial.clone(),
            comment: dev.comment.clone(),
            format: dev.format.clone(),
            version: dev.version.clone(),
            counts_per_rev: dev.maxes.counts_per_rev(),
            tip_mm: tip,
            stylus_dir: dir,
            buttons: sample.packet.buttons,
        };
        serde_json::to_writer_pretty(&mut *out, &j)?;
        writeln!(out)?;
        return Ok(());
    }
    writeln!(out, "port         {} at {} baud", args.port, args.baud)?;
    writeln!(
        out,
        "product      {} ({}), model {}, serial {}",
        dev.product_name, dev.product_id, dev.model, dev.serial
    )?;
    writeln!(out, "comment      {}", dev.comment)?;
    writeln!(out, "format       {}", dev.format)?;
    writeln!(out, "version      {}", dev.version)?;
    let cpr = dev.maxes.counts_per_rev().map(|c| c.to_string()).join(" ");
    writeln!(out, "counts/rev   {cpr}")?;
    writeln!(
        out,
        "DH (modified Craig; alpha in degrees, a and d in inches):"
    )?;
    let (al, a, d) = (dev.params.alpha_rad(), dev.params.a_in(), dev.params.d_in());
    for i in 0..6 {
        writeln!(
            out,
            "  {i}  alpha {:>9.4}  a {:>7.3}  d {:>7.3}",
            al[i].to_degrees(),
            a[i],
            d[i]
        )?;
    }
    writeln!(
        out,
        "beta (joint 2) {:.4} deg",
        dev.params.beta_rad().to_degrees()
    )?;
    let tip_name = format!("{:?}", args.tip).to_lowercase();
    writeln!(
        out,
        "tip ({tip_name}) {:.2} {:.2} {:.2} mm",
        tip[0], tip[1], tip[2]
    )?;
    writeln!(
        out,
        "stylus dir   {:.4} {:.4} {:.4}",
        dir[0], dir[1], dir[2]
    )?;
    writeln!(out, "buttons      0x{:02X}", sample.packet.buttons)?;
    Ok(())
}

fn read_targets(path: &Path) -> Result<Vec<Target>> {
    let text = crate::bounded::read_text(path, crate::bounded::POINTS)
        .with_context(|| format!("reading {}", path.display()))?;
    emulator::parse_targets(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Where targets sit in front of the arm: model centre 300 mm out along +X, on the table.
fn default_placement(scale: f64, width_scale: f64) -> Placement {
    Placement {
        scale,
        width_scale,
        at_mm: DVec3::new(300.0, 0.0, 0.0),
    }
}

/// `canter digitizer emulate --pty`: prints the path, then serves until killed.
pub fn run_emulate(args: &EmulateArgs, out: &mut dyn Write) -> Result<()> {
    let targets = match &args.targets {
        Some(p) => default_placement(args.scale, 1.0).place(&read_targets(p)?),
        None => Vec::new(),
    };
    let dir = match &args.link_dir {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("canter-emulator-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let config = EmulatorConfig {
        stale_session: args.stale_session,
        ..EmulatorConfig::default()
    };
    let emu = Emulator::spawn(config, &dir, "microscribe").context("opening a pseudo-terminal")?;
    writeln!(out, "{}", emu.path().display())?;
    writeln!(
        out,
        "# pty {}; emulated MicroScribe 3DX serial 40937; Ctrl-C to stop",
        emu.pts_path().display()
    )?;
    out.flush()?;
    let ctl = emu.control().clone();
    let dwell = Duration::from_secs_f64(args.dwell.max(0.2));
    for t in &targets {
        match ctl.move_tip_to(t.mm) {
            Ok(_) => {
                writeln!(
                    out,
                    "# at {} ({:.1} {:.1} {:.1} mm); pedal pressed",
                    t.id, t.mm.x, t.mm.y, t.mm.z
                )?;
                std::thread::sleep(dwell / 2);
                ctl.press(1);
                std::thread::sleep(Duration::from_millis(150));
                ctl.release();
                std::thread::sleep(dwell / 2);
            }
            Err(e) => writeln!(out, "# {}: {e}", t.id)?,
        }
        out.flush()?;
    }
    loop {
        std::thread::sleep(Duration::from_secs(3600));
    }
}

#[derive(Serialize)]
struct AsciiJson {
    points: Vec<serde_json::Value>,
    errors: Vec<String>,
}

/// `canter digitizer ascii`.
pub fn run_ascii(args: &AsciiArgs, out: &mut dyn Write) -> Result<()> {
    let mut mus = ascii::MusReader::new(args.unit);
    let mut ftk = ascii::FastrakReader::try_with_items(vec![2, 4, 1], args.unit)
        .map_err(anyhow::Error::msg)?;
    let mut points = Vec::new();
    let mut errors = Vec::new();
    let mut drain = |mus: &mut ascii::MusReader, ftk: &mut ascii::FastrakReader| match args.format {
        AsciiFormat::Mus => {
            while let Some(r) = mus.next() {
                match r {
                    Ok(p) => points.push(serde_json::to_value(p).unwrap_or_default()),
                    Err(e) => errors.push(format!("{}: {e}", args.source)),
                }
            }
        }
        AsciiFormat::Fastrak => {
            while let Some(r) = ftk.next() {
                match r {
                    Ok(p) => points.push(serde_json::to_value(p).unwrap_or_default()),
                    Err(e) => errors.push(format!("{}: {e}", args.source)),
                }
            }
        }
    };
    let is_port =
        args.source.starts_with("/dev/") || args.source.to_ascii_uppercase().starts_with("COM");
    if is_port {
        let mut port = SerialTransport::open(&args.source, args.baud)
            .with_context(|| format!("opening {}", args.source))?;
        let mut buf = [0u8; 512];
        let mut last = Instant::now();
        while last.elapsed().as_secs_f64() < args.idle_s {
            match port.read(&mut buf, Duration::from_millis(100)) {
                Ok(n) => {
                    last = Instant::now();
                    mus.push(&buf[..n]);
                    ftk.push(&buf[..n]);
                    drain(&mut mus, &mut ftk);
                }
                Err(crate::digitizer::serial::TransportError::Timeout) => {}
                Err(e) => return Err(e).with_context(|| format!("reading {}", args.source)),
            }
        }
    } else {
        let input: Box<dyn Read> = if args.source == "-" {
            Box::new(std::io::stdin())
        } else {
            Box::new(
                std::fs::File::open(&args.source)
                    .with_context(|| format!("opening {}", args.source))?,
            )
        };
        let mut input = input.take(crate::bounded::POINTS + 1);
        let mut read = 0u64;
        let mut buf = [0u8; 8192];
        loop {
            anyhow::ensure!(
                read <= crate::bounded::POINTS,
                "{}: larger than {} (the most canter reads of typed points): is it the right file?",
                crate::clip::line(&args.source),
                crate::bounded::size(crate::bounded::POINTS)
            );
            let n = input
                .read(&mut buf)
                .with_context(|| format!("reading {}", args.source))?;
            if n == 0 {
                break;
            }
            read += n as u64;
            mus.push(&buf[..n]);
            ftk.push(&buf[..n]);
            drain(&mut mus, &mut ftk);
        }
    }
    mus.finish();
    ftk.finish();
    drain(&mut mus, &mut ftk);
    let all_bad = points.is_empty() && !errors.is_empty();
    let bad = errors.len();
    if args.json {
        serde_json::to_writer_pretty(&mut *out, &AsciiJson { points, errors })?;
        writeln!(out)?;
    } else {
        for p in &points {
            writeln!(out, "{p}")?;
        }
        for e in &errors {
            writeln!(out, "# error: {e}")?;
        }
        writeln!(
            out,
            "# {} point(s), {} bad line(s)",
            points.len(),
            errors.len()
        )?;
    }
    if all_bad {
        anyhow::bail!(
            "no point in {}: all {bad} line(s) bad (is --format {} right?)",
            crate::clip::line(&args.source),
            match args.format {
                AsciiFormat::Mus => "mus",
                AsciiFormat::Fastrak => "fastrak",
            }
        );
    }
    Ok(())
}

/// `canter replay LOG`.
pub fn run_replay(args: &ReplayArgs, out: &mut dyn Write) -> Result<()> {
    let name = args.log.display().to_string();
    let text = crate::bounded::read_text(&args.log, crate::bounded::SESSION_LOG)
        .with_context(|| format!("reading {name}"))?;
    let log = SessionLog::parse(&text).with_context(|| format!("parsing {name}"))?;
    let replay = session_log::replay(log, &name).with_context(|| format!("replaying {name}"))?;
    if args.json {
        serde_json::to_writer_pretty(&mut *out, &replay)?;
        writeln!(out)?;
        return Ok(());
    }
    let d = &replay.device;
    writeln!(
        out,
        "device  {} {} serial {} ({}, {})",
        d.product_name, d.model, d.serial, d.version, d.comment
    )?;
    for p in &replay.points {
        let [x, y, z] = p.tip_mm;
        let marker = p.marker.as_deref().unwrap_or("-");
        writeln!(
            out,
            "{:>3} {:>9.3}s {:>9.2} {:>9.2} {:>9.2} mm  {marker}",
            p.index, p.t_s, x, y, z
        )?;
    }
    writeln!(out, "{} point(s)", replay.points.len())?;
    Ok(())
}

/// What goes wrong in one recorded demo session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Demo {
    Clean,
    NoisyReconnect,
    Stale,
}

/// `canter digitizer record-demo`: writes the three committed sessions and checks each by
/// replaying it.
pub fn run_record_demo(args: &RecordDemoArgs, out: &mut dyn Write) -> Result<()> {
    let world = read_targets(&args.targets)?;
    let targets = default_placement(args.scale, args.width_scale).place(&world);
    let arm = crate::digitizer::DeviceInfo::reference_3dx().arm();
    let mut unreachable = Vec::new();
    for t in &targets {
        if let Err(e) = emulator::solve_tip(&arm, t.mm, emulator::home_counts(), false) {
            unreachable.push(format!("{}: {e}", t.id));
        }
    }
    if !unreachable.is_empty() {
        bail!(
            "targets out of the arm's reach:\n{}",
            unreachable.join("\n")
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let source = args
        .targets
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    for (demo, file) in [
        (Demo::Clean, "draft-1to9.log"),
        (Demo::NoisyReconnect, "draft-1to9-noise-reconnect.log"),
        (Demo::Stale, "draft-1to9-stale-session.log"),
    ] {
        let path = args.out.join(file);
        let started = Instant::now();
        record_one(demo, &targets, &path, &source, args)?;
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let replay = session_log::replay(SessionLog::parse(&text)?, file)
            .with_context(|| format!("replaying {file}"))?;
        let worst = replay
            .points
            .iter()
            .zip(&targets)
            .map(|(p, t)| (DVec3::from_array(p.tip_mm) - t.mm).length())
            .fold(0.0, f64::max);
        writeln!(
            out,
            "{file}: {} points, worst tip error {worst:.3} mm, {} lines, {:.1} s",
            replay.points.len(),
            text.lines().count(),
            started.elapsed().as_secs_f64()
        )?;
        if replay.points.len() != targets.len() {
            bail!(
                "{file}: replay gave {} points, expected {}",
                replay.points.len(),
                targets.len()
            );
        }
    }
    Ok(())
}

fn record_one(
    demo: Demo,
    targets: &[Target],
    path: &Path,
    source: &str,
    args: &RecordDemoArgs,
) -> Result<()> {
    let dir = tempfile_dir()?;
    let config = EmulatorConfig {
        stale_session: demo == Demo::Stale,
        ..EmulatorConfig::default()
    };
    let emu = Emulator::spawn(config, &dir, "arm").context("starting the emulator")?;
    let port = emu.path().to_string_lossy().into_owned();
    let serial = SerialTransport::open(&port, 115200).with_context(|| format!("opening {port}"))?;
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let what = match demo {
        Demo::Clean => "complete 89-point digitization of a 1:9 draft-horse model",
        Demo::NoisyReconnect => "the same with line noise and a cable pulled after point 45",
        Demo::Stale => "the same, starting with a session left open by a crashed program",
    };
    let headers = [
        ("session", what.to_string()),
        (
            "device",
            "emulated MicroScribe 3DX (reference calibration, serial 40937) on a pty".to_string(),
        ),
        ("baud", "115200".to_string()),
        ("tip", "point".to_string()),
        (
            "targets",
            format!(
                "{source}, scale {:.4}, widths x{:.2}, centred 300 mm along +X",
                args.scale, args.width_scale
            ),
        ),
        (
            "generator",
            "canter digitizer record-demo (see protocols/session-log.md)".to_string(),
        ),
    ];
    let recorder = Recorder::new(serial, std::io::BufWriter::new(file), &headers)?;
    let mut host = Host::new(recorder, HostOptions::default());
    host.connect()
        .with_context(|| format!("signing on to {port}"))?;
    let captured = Arc::new(AtomicUsize::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let operator = {
        let (ctl, captured, done) = (emu.control().clone(), captured.clone(), done.clone());
        let targets: Vec<Target> = targets.to_vec();
        std::thread::spawn(move || -> Result<()> {
            let ms = Duration::from_millis;
            std::thread::sleep(ms(50));
            for (k, t) in targets.iter().enumerate() {
                ctl.move_tip_to(t.mm)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", t.id))?;
                std::thread::sleep(ms(30));
                let pedal = if k % 2 == 0 { 1 } else { 2 };
                ctl.press(pedal);
                let first = Instant::now();
                let mut pressed = first;
                while captured.load(Ordering::SeqCst) <= k {
                    if first.elapsed() > Duration::from_secs(20) {
                        bail!("host did not capture {} within 20 s", t.id);
                    }
                    // Like an operator whose click did not register: let go, press again.
                    if pressed.elapsed() > ms(400) {
                        ctl.release();
                        std::thread::sleep(ms(60));
                        ctl.press(pedal);
                        pressed = Instant::now();
                    }
                    std::thread::sleep(ms(2));
                }
                std::thread::sleep(ms(50).saturating_sub(pressed.elapsed()));
                ctl.release();
                std::thread::sleep(ms(40));
                if demo == Demo::NoisyReconnect && k == 9 {
                    ctl.set_noise(Some(LineNoise {
                        garbage_every: 7,
                        drop_every: 97,
                        seed: 9,
                    }));
                }
                if demo == Demo::NoisyReconnect && k == 44 {
                    ctl.inject(Fault::Slow(ms(150)));
                    ctl.inject(Fault::Disconnect { down_for: ms(700) });
                }
            }
            done.store(true, Ordering::SeqCst);
            Ok(())
        })
    };
    let period = Duration::from_millis(10);
    let deadline = Instant::now() + Duration::from_secs(120);
    while !(done.load(Ordering::SeqCst) && host.points().len() >= targets.len()) {
        if operator.is_finished() && !done.load(Ordering::SeqCst) {
            break;
        }
        if Instant::now() > deadline {
            bail!("recording {} took longer than 120 s", path.display());
        }
        let n = host.points().len();
        if let Some(t) = targets.get(n) {
            host.label_next(&t.id, Some(t.mm.to_array()));
        }
        let tick = Instant::now();
        host.poll().with_context(|| format!("polling {port}"))?;
        captured.store(host.points().len(), Ordering::SeqCst);
        std::thread::sleep(period.saturating_sub(tick.elapsed()));
    }
    operator
        .join()
        .map_err(|_| anyhow::anyhow!("operator thread panicked"))??;
    let violations = emu.control().violations();
    let recorder = host.close().with_context(|| format!("closing {port}"))?;
    recorder
        .finish()
        .with_context(|| format!("writing {}", path.display()))?;
    emu.stop();
    let _ = std::fs::remove_dir_all(&dir);
    if !violations.is_empty() {
        bail!("host misbehaved: {violations:?}");
    }
    Ok(())
}

fn tempfile_dir() -> Result<PathBuf> {
    // A fixed directory keeps the port name in the logs the same from run to run.
    let dir = std::env::temp_dir().join("canter-record-demo");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}
