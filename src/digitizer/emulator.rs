//! The device side of the HCI protocol, for tests, practice and demos: a [`Device`] state
//! machine (auto-baud, session, motion mode; microscribe-hci.md §1.4–§2.4) with the real 3DX
//! calibration by default, inverse kinematics that puts the stylus tip on a target
//! ([`solve_tip`]), and two ways to run it: [`FakeArm`], an in-memory [`Transport`], and
//! [`Emulator`], which serves a real pseudo-terminal from a thread with a scripted pedal and
//! injected faults (garbage, dropped bytes, slow replies, disconnects, a stale session).

use super::DeviceInfo;
use super::hci::{DataRequest, Packet, ReportMotion, reference::PACKET_3DX};
use super::kinematics::{Arm, MM_PER_INCH, Tip};
use super::serial::{Transport, TransportError};
use glam::{DMat3, DVec3};
use std::collections::VecDeque;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Joint counts of the real 3DX resting in its holder (§2.2 packet, §3.3 test vector).
pub fn home_counts() -> [u16; 6] {
    let p = Packet::decode(&PACKET_3DX)
        .map(|p| p.counts)
        .unwrap_or_default();
    std::array::from_fn(|i| p.get(i).copied().unwrap_or(0))
}

/// Protocol state of the emulated arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Power-on / after END: waiting for `IMMC` and `BEGIN` (§1.4).
    AutoBaud,
    /// In a session: every byte is a command (§2.1).
    Session,
    /// Streaming packets by itself (§2.3).
    Motion,
}

/// Motion mode: the request, when the last packet went out (ms), and what it held.
type MotionState = (ReportMotion, f64, Option<(u8, [u16; 6])>);

/// The emulated arm's protocol logic: bytes in, reply bytes out. No IO, no clock (time is
/// passed in for the timer and motion mode).
#[derive(Debug, Clone)]
pub struct Device {
    info: DeviceInfo,
    mode: Mode,
    window: Vec<u8>,
    pending: Vec<u8>,
    counts: [u16; 6],
    buttons: u8,
    now_ms: f64,
    motion: Option<MotionState>,
    violations: Vec<String>,
}

impl Device {
    /// An arm at home with calibration `info`, powered on (auto-baud), or with a session left
    /// open by a previous program when `stale_session` (§6 pitfall 5).
    pub fn new(info: DeviceInfo, stale_session: bool) -> Self {
        Self {
            info,
            mode: if stale_session {
                Mode::Session
            } else {
                Mode::AutoBaud
            },
            window: Vec::new(),
            pending: Vec::new(),
            counts: home_counts(),
            buttons: 0,
            now_ms: 0.0,
            motion: None,
            violations: Vec::new(),
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Sets the joint counts (as the encoders would read them).
    pub fn set_counts(&mut self, counts: [u16; 6]) {
        self.counts = counts;
    }

    /// Sets the buttons byte (bit 0 right/single pedal, bit 1 left, §4).
    pub fn set_buttons(&mut self, buttons: u8) {
        self.buttons = buttons & 0x7F;
    }

    /// Tells the device the time, for the 14-bit timer and motion pacing.
    pub fn set_time_ms(&mut self, ms: f64) {
        self.now_ms = ms;
    }

    /// Things a well-behaved host must never do, seen so far: password-protected commands,
    /// HOME (what `BEGIN` does inside a session, §6 pitfall 6).
    pub fn violations(&self) -> &[String] {
        &self.violations
    }

    fn packet(&self, req: DataRequest) -> Vec<u8> {
        let timer = req
            .timer
            .then(|| ((self.now_ms / 1.111) as u64 & 0x3FFF) as u16);
        let joints = usize::from(req.joints);
        let counts = (0..joints)
            .map(|i| self.counts.get(i).copied().unwrap_or(0))
            .collect();
        let analog = vec![0; usize::from(req.analog)];
        Packet {
            header: req.header(),
            buttons: self.buttons,
            timer,
            analog,
            counts,
        }
        .encode()
    }

    /// Feeds bytes from the host; appends the arm's replies to `out`.
    pub fn receive(&mut self, bytes: &[u8], out: &mut Vec<u8>) {
        for &b in bytes {
            match self.mode {
                Mode::AutoBaud => self.autobaud_byte(b, out),
                Mode::Session | Mode::Motion => self.session_byte(b, out),
            }
        }
    }

    fn autobaud_byte(&mut self, b: u8, out: &mut Vec<u8>) {
        self.window.push(b);
        if self.window.len() > 5 {
            self.window.remove(0);
        }
        if self.window.ends_with(b"IMMC") {
            out.extend_from_slice(b"IMMC");
        } else if self.window.ends_with(b"BEGIN") {
            out.extend_from_slice(self.info.product_id.as_bytes());
            out.push(0);
            self.window.clear();
            self.mode = Mode::Session;
        }
    }

    /// Argument bytes that follow a command byte (§2.3, §2.4).
    fn args_needed(cmd: u8) -> usize {
        match cmd | 0x80 {
            0xC4 | 0xD2 => 1,
            0xCF => 24,
            _ => 0,
        }
    }

    fn session_byte(&mut self, b: u8, out: &mut Vec<u8>) {
        if self.pending.is_empty() && self.mode == Mode::Motion {
            self.mode = Mode::Session;
            self.motion = None;
        }
        self.pending.push(b);
        let cmd = self.pending[0];
        if self.pending.len() <= Self::args_needed(cmd) {
            return;
        }
        let args = std::mem::take(&mut self.pending);
        if cmd & 0x40 == 0 {
            if let Ok(req) = DataRequest::from_byte(cmd & 0x7F) {
                out.extend(self.packet(req));
            }
            return;
        }
        let echo = cmd | 0x80;
        let string = |out: &mut Vec<u8>, s: &str| {
            out.push(echo);
            out.extend_from_slice(s.as_bytes());
            out.push(0);
        };
        match echo {
            0xC0 => {
                out.push(echo);
                out.extend(self.info.params.to_block());
            }
            0xC1 => {
                out.push(echo);
                out.extend([0u8; 12]);
            }
            0xC2 => {
                self.violations
                    .push("HOME (0xC2, 'B') received in session".into());
                out.push(echo);
            }
            0xC3 | 0xC7 | 0xD0 | 0xD1 => {
                self.violations
                    .push(format!("password-protected command 0x{echo:02X} received"));
                out.push(echo);
            }
            0xC4 | 0xC5 => {
                out.push(echo);
                if echo == 0xC5 {
                    self.mode = Mode::AutoBaud;
                    self.window.clear();
                }
            }
            0xC6 => {
                out.push(echo);
                out.extend(self.info.maxes.to_bytes());
            }
            0xC8 => string(out, &self.info.product_name),
            0xC9 => string(out, &self.info.product_id),
            0xCA => string(out, &self.info.model),
            0xCB => string(out, &self.info.serial),
            0xCC => string(out, &self.info.comment),
            0xCD => string(out, &self.info.format),
            0xCE => string(out, &self.info.version),
            0xCF => {
                out.push(echo);
                let mut a = [0u8; 24];
                a.copy_from_slice(&args[1..25]);
                if let Ok(m) = ReportMotion::from_args(&a) {
                    self.motion = Some((m, f64::NEG_INFINITY, None));
                    self.mode = Mode::Motion;
                }
            }
            0xD2 => out.extend([echo, args[1]]),
            0xD3 if self.info.has_beta() => {
                out.push(echo);
                out.extend(self.info.params.to_ext_block());
            }
            // Without "Beta" the arm ignores 0xD3 (§6 pitfall 7); other codes are unknown.
            _ => {}
        }
    }

    /// In motion mode, appends a packet when one is due (§2.3): buttons in the mask changed,
    /// a joint moved by its threshold, or (all thresholds zero) every `min_delay` ticks.
    pub fn tick(&mut self, out: &mut Vec<u8>) {
        let Some((m, last_ms, last)) = self.motion else {
            return;
        };
        if self.mode != Mode::Motion
            || self.now_ms - last_ms < f64::from(m.min_delay.max(1)) * 1.111
        {
            return;
        }
        let periodic = m.button_mask == 0 && m.encoder.iter().all(|&t| t == 0);
        let changed = match last {
            None => true,
            Some((b, c)) => {
                (b ^ self.buttons) & m.button_mask != 0
                    || c.iter()
                        .zip(self.counts)
                        .zip(m.encoder)
                        .any(|((&a, b), t)| t > 0 && a.abs_diff(b) >= t)
            }
        };
        if periodic || changed {
            out.extend(self.packet(m.report));
            self.motion = Some((m, self.now_ms, Some((self.buttons, self.counts))));
        }
    }
}

/// A target the arm cannot reach from where its base is: the closest the tip gets.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("target {target_mm:?} mm is out of reach by {distance_mm:.1} mm: move the arm's base")]
pub struct OutOfReach {
    /// The target, base frame, mm.
    pub target_mm: [f64; 3],
    /// Distance from the closest reachable tip position, mm.
    pub distance_mm: f64,
}

/// Where [`solve_tip`] put the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipSolution {
    /// Joint counts (wound where `wind` was asked).
    pub counts: [u16; 6],
    /// Distance from the tip (as the counts give it) to the target, mm.
    pub error_mm: f64,
}

/// Inverse kinematics: joint counts that put the point tip on `target_mm` (base frame), by
/// damped least squares over joints 0–4 from several starts, then rounding to encoder counts
/// and a ±1-count polish. Counts of joints with fewer than 16384 counts/rev are wound by whole
/// turns when `wind` (the encoders do that, §2.2), to exercise the host's modulo.
pub fn solve_tip(
    arm: &Arm,
    target_mm: DVec3,
    seed: [u16; 6],
    wind: bool,
) -> Result<TipSolution, OutOfReach> {
    let target = target_mm / MM_PER_INCH;
    let fk = |th: &[f64; 6]| arm.forward(th, Tip::Point).tip_in();
    let mut best: Option<([f64; 6], f64)> = None;
    let base = arm.joint_angles(&seed);
    let yaw = target.y.atan2(target.x);
    let mut seeds = vec![base, arm.joint_angles(&home_counts())];
    for (k, elbow) in [0.8f64, 1.6, 2.4, -0.8, -1.6].iter().enumerate() {
        let mut s = base;
        s[0] = yaw
            + if k % 2 == 0 {
                0.0
            } else {
                std::f64::consts::PI
            };
        s[1] = 1.0 + 0.4 * k as f64;
        s[2] = *elbow;
        seeds.push(s);
    }
    for s in seeds {
        let mut th = s;
        let mut lambda = 0.1;
        let mut err = (target - fk(&th)).length();
        for _ in 0..200 {
            if err < 1e-7 {
                break;
            }
            let e = target - fk(&th);
            let mut cols = [DVec3::ZERO; 5];
            for (j, col) in cols.iter_mut().enumerate() {
                let mut t2 = th;
                t2[j] += 1e-6;
                *col = (fk(&t2) - fk(&th)) / 1e-6;
            }
            let jjt = cols.iter().fold(DMat3::ZERO, |acc, c| {
                acc + DMat3::from_cols(*c * c.x, *c * c.y, *c * c.z)
            }) + DMat3::IDENTITY * (lambda * lambda);
            let y = jjt.inverse() * e;
            let mut cand = th;
            for (j, col) in cols.iter().enumerate() {
                cand[j] += col.dot(y);
            }
            let cand_err = (target - fk(&cand)).length();
            if cand_err < err {
                th = cand;
                err = cand_err;
                lambda = (lambda * 0.5).max(1e-4);
            } else {
                lambda *= 4.0;
                if lambda > 1e3 {
                    break;
                }
            }
        }
        if best.is_none_or(|(_, b)| err < b) {
            best = Some((th, err));
        }
    }
    let (theta, err_in) = best.unwrap_or((base, f64::INFINITY));
    if err_in * MM_PER_INCH > 0.05 {
        return Err(OutOfReach {
            target_mm: target_mm.to_array(),
            distance_mm: err_in * MM_PER_INCH,
        });
    }
    let cpr = arm.counts_per_rev;
    let mut counts: [u16; 6] = std::array::from_fn(|i| {
        if cpr[i] <= 1 {
            seed[i]
        } else {
            let c = (theta[i].rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU
                * f64::from(cpr[i]))
            .round() as u32
                % cpr[i];
            c as u16
        }
    });
    let err_of = |c: &[u16; 6]| (arm.pose_from_counts(c, Tip::Point).tip_mm() - target_mm).length();
    let mut err = err_of(&counts);
    for _ in 0..4 {
        let mut improved = false;
        for j in 0..5 {
            for step in [1i32, -1] {
                let mut c = counts;
                c[j] = ((i64::from(c[j]) + i64::from(step)).rem_euclid(i64::from(cpr[j]))) as u16;
                let e = err_of(&c);
                if e < err {
                    counts = c;
                    err = e;
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    if wind {
        for j in 0..5 {
            let turns = 16384 / cpr[j].max(1);
            if turns > 1 {
                counts[j] += (cpr[j] * (1 + j as u32 % (turns - 1))) as u16;
            }
        }
    }
    Ok(TipSolution {
        counts,
        error_mm: err,
    })
}

/// A fault to inject on the wire ([`Emulator::inject`], [`FakeArm::inject`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// These bytes go out before the next reply (line noise).
    Garbage(Vec<u8>),
    /// Of the next reply, `count` bytes starting at `skip` are lost.
    Drop {
        /// Bytes kept before the gap.
        skip: usize,
        /// Bytes lost.
        count: usize,
    },
    /// The next reply is sent this late.
    Slow(Duration),
    /// The cable is pulled: the port vanishes for `down_for`, then comes back (same path).
    /// The arm stays powered, so its session stays open.
    Disconnect {
        /// How long the port is gone.
        down_for: Duration,
    },
}

/// Continuous line noise: random garbage before one reply in `garbage_every`, one byte lost
/// from one reply in `drop_every` (0 = never). Deterministic from `seed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineNoise {
    /// Garbage before every n-th reply.
    pub garbage_every: u32,
    /// A lost byte in every n-th reply.
    pub drop_every: u32,
    /// Random seed.
    pub seed: u64,
}

/// How an emulator starts.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// Identity and calibration (default: the real 3DX, [`DeviceInfo::reference_3dx`]).
    pub device: DeviceInfo,
    /// Start with a session left open by a crashed program (§6 pitfall 5).
    pub stale_session: bool,
    /// Wind counts by whole turns (§2.2).
    pub wind_counts: bool,
    /// Pace the pty like a real serial line at this baud (10 bit times per byte, request
    /// and reply); `None` = as fast as the pty goes.
    pub pace_baud: Option<u32>,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            device: DeviceInfo::reference_3dx(),
            stale_session: false,
            wind_counts: true,
            pace_baud: None,
        }
    }
}

/// State shared between an emulator's serving side and its controls.
#[derive(Debug)]
struct Shared {
    device: Mutex<Device>,
    faults: Mutex<VecDeque<Fault>>,
    noise: Mutex<Option<(LineNoise, u64, u64)>>,
    wind: bool,
    pace_baud: Option<u32>,
    replies: Mutex<u64>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Shared {
    fn new(config: &EmulatorConfig) -> Self {
        Self {
            device: Mutex::new(Device::new(config.device.clone(), config.stale_session)),
            faults: Mutex::new(VecDeque::new()),
            noise: Mutex::new(None),
            wind: config.wind_counts,
            pace_baud: config.pace_baud,
            replies: Mutex::new(0),
        }
    }

    /// Applies queued faults and line noise to a reply; returns the delay and the bytes.
    fn shape(&self, mut reply: Vec<u8>) -> (Duration, Vec<u8>) {
        let mut delay = Duration::ZERO;
        let mut prefix = Vec::new();
        let n = {
            let mut r = lock(&self.replies);
            *r += 1;
            *r
        };
        {
            let mut faults = lock(&self.faults);
            while let Some(f) = faults.front() {
                match f {
                    Fault::Garbage(g) => prefix.extend_from_slice(g),
                    Fault::Drop { skip, count } => {
                        let s = (*skip).min(reply.len());
                        let e = (s + count).min(reply.len());
                        reply.drain(s..e);
                    }
                    Fault::Slow(d) => delay += *d,
                    Fault::Disconnect { .. } => break,
                }
                faults.pop_front();
            }
        }
        if let Some((noise, state, _)) = lock(&self.noise).as_mut() {
            let mut rand = || {
                *state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (*state >> 33) as u32
            };
            if noise.garbage_every > 0 && n % u64::from(noise.garbage_every) == 0 {
                for _ in 0..1 + rand() % 4 {
                    prefix.push(rand() as u8);
                }
            }
            if noise.drop_every > 0 && n % u64::from(noise.drop_every) == 0 && !reply.is_empty() {
                let at = rand() as usize % reply.len();
                reply.remove(at);
            }
        }
        prefix.extend(reply);
        (delay, prefix)
    }

    fn take_disconnect(&self) -> Option<Duration> {
        let mut faults = lock(&self.faults);
        if let Some(Fault::Disconnect { down_for }) = faults.front() {
            let d = *down_for;
            faults.pop_front();
            return Some(d);
        }
        None
    }
}

/// The operator's side of an emulated arm: move the tip, press pedals, inject faults.
/// Cloneable; shared by an [`Emulator`] or a [`FakeArm`] and whoever drives it.
#[derive(Debug, Clone)]
pub struct ArmControl {
    shared: Arc<Shared>,
}

impl ArmControl {
    /// Moves the stylus tip to `target_mm` (base frame) by inverse kinematics, from the
    /// current pose. Returns the residual in mm, or how far out of reach the target is.
    pub fn move_tip_to(&self, target_mm: DVec3) -> Result<f64, OutOfReach> {
        let mut dev = lock(&self.shared.device);
        let arm = dev.info.arm();
        let sol = solve_tip(&arm, target_mm, dev.counts, self.shared.wind)?;
        dev.counts = sol.counts;
        Ok(sol.error_mm)
    }

    /// Sets the joint counts directly.
    pub fn set_counts(&self, counts: [u16; 6]) {
        lock(&self.shared.device).set_counts(counts);
    }

    /// The current joint counts.
    pub fn counts(&self) -> [u16; 6] {
        lock(&self.shared.device).counts
    }

    /// Presses pedals (bit 0 right/single, bit 1 left) until [`ArmControl::release`].
    pub fn press(&self, buttons: u8) {
        lock(&self.shared.device).set_buttons(buttons);
    }

    /// Releases every pedal.
    pub fn release(&self) {
        lock(&self.shared.device).set_buttons(0);
    }

    /// Queues a fault; it applies to the next reply (or, for a disconnect, at once).
    pub fn inject(&self, fault: Fault) {
        lock(&self.shared.faults).push_back(fault);
    }

    /// Turns continuous line noise on or off.
    pub fn set_noise(&self, noise: Option<LineNoise>) {
        *lock(&self.shared.noise) = noise.map(|n| (n, n.seed, 0));
    }

    /// What a host did that it never should (see [`Device::violations`]).
    pub fn violations(&self) -> Vec<String> {
        lock(&self.shared.device).violations().to_vec()
    }

    /// Replies sent so far.
    pub fn replies(&self) -> u64 {
        *lock(&self.shared.replies)
    }

    /// The protocol mode right now.
    pub fn mode(&self) -> Mode {
        lock(&self.shared.device).mode()
    }

    /// Runs an operator script on a new thread (e.g. walk the tip over every marker, pressing
    /// the pedal at each). The handle yields the first out-of-reach target, if any.
    pub fn run_script(&self, steps: Vec<Step>) -> JoinHandle<Result<(), OutOfReach>> {
        let me = self.clone();
        std::thread::spawn(move || {
            for step in steps {
                match step {
                    Step::MoveTo(p) => {
                        me.move_tip_to(p)?;
                    }
                    Step::Press { buttons, hold } => {
                        me.press(buttons);
                        std::thread::sleep(hold);
                        me.release();
                    }
                    Step::Wait(d) => std::thread::sleep(d),
                    Step::Inject(f) => me.inject(f),
                }
            }
            Ok(())
        })
    }
}

/// One step of an operator script ([`ArmControl::run_script`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Move the tip to a point (base frame, mm).
    MoveTo(DVec3),
    /// Press pedals for a while, then release.
    Press {
        /// Button bits.
        buttons: u8,
        /// How long they are held.
        hold: Duration,
    },
    /// Do nothing for a while.
    Wait(Duration),
    /// Inject a fault.
    Inject(Fault),
}

/// An emulated arm serving a pseudo-terminal from a background thread. Hosts open
/// [`Emulator::path`], a symlink to the pty's slave that survives simulated disconnects
/// (the pty is closed and a new one linked, like a USB adapter coming back).
pub struct Emulator {
    control: ArmControl,
    link: PathBuf,
    pts: Arc<Mutex<PathBuf>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Emulator {
    /// Starts serving; the stable path is `dir/name`. Returns once the pty exists.
    pub fn spawn(config: EmulatorConfig, dir: &Path, name: &str) -> std::io::Result<Self> {
        let shared = Arc::new(Shared::new(&config));
        let link = dir.join(name);
        let stop = Arc::new(AtomicBool::new(false));
        let pts = Arc::new(Mutex::new(PathBuf::new()));
        let first = open_pty(&link)?;
        *lock(&pts) = first.1.clone();
        let thread = {
            let (shared, link, stop, pts) =
                (shared.clone(), link.clone(), stop.clone(), pts.clone());
            std::thread::spawn(move || serve(shared, link, stop, pts, first.0))
        };
        Ok(Self {
            control: ArmControl { shared },
            link,
            pts,
            stop,
            thread: Some(thread),
        })
    }

    /// The path hosts open (a symlink to the current pty slave).
    pub fn path(&self) -> &Path {
        &self.link
    }

    /// The pty slave device currently behind [`Emulator::path`].
    pub fn pts_path(&self) -> PathBuf {
        lock(&self.pts).clone()
    }

    /// The operator controls.
    pub fn control(&self) -> &ArmControl {
        &self.control
    }

    /// Stops serving and removes the link.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.link);
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Opens a pty pair, points `link` at its slave and returns the master and the slave path.
fn open_pty(link: &Path) -> std::io::Result<(serialport::TTYPort, PathBuf)> {
    use serialport::SerialPort;
    let (master, slave) = serialport::TTYPort::pair().map_err(std::io::Error::other)?;
    let pts = PathBuf::from(slave.name().unwrap_or_default());
    // The host opens the slave by path; this end must not hold it (nor its exclusive lock).
    drop(slave);
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(&pts, link)?;
    Ok((master, pts))
}

fn serve(
    shared: Arc<Shared>,
    link: PathBuf,
    stop: Arc<AtomicBool>,
    pts: Arc<Mutex<PathBuf>>,
    mut master: serialport::TTYPort,
) {
    use serialport::SerialPort;
    let start = Instant::now();
    let mut buf = [0u8; 512];
    let _ = master.set_timeout(Duration::from_millis(1));
    while !stop.load(Ordering::SeqCst) {
        if let Some(down) = shared.take_disconnect() {
            drop(master);
            let _ = std::fs::remove_file(&link);
            std::thread::sleep(down);
            match open_pty(&link) {
                Ok((m, p)) => {
                    master = m;
                    let _ = master.set_timeout(Duration::from_millis(1));
                    *lock(&pts) = p;
                }
                Err(_) => return,
            }
            continue;
        }
        let input = match master.read(&mut buf) {
            Ok(n) => &buf[..n],
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => &buf[..0],
            // EIO: nobody has the slave open yet (or any more); wait for a host.
            Err(_) => {
                std::thread::sleep(Duration::from_millis(2));
                &buf[..0]
            }
        };
        let mut out = Vec::new();
        {
            let mut dev = lock(&shared.device);
            dev.set_time_ms(start.elapsed().as_secs_f64() * 1000.0);
            dev.receive(input, &mut out);
            dev.tick(&mut out);
        }
        if out.is_empty() {
            continue;
        }
        let wire = shared.pace_baud.map_or(Duration::ZERO, |baud| {
            Duration::from_secs_f64(
                (input.len() + out.len()) as f64 * 10.0 / f64::from(baud.max(1)),
            )
        });
        let (delay, bytes) = shared.shape(out);
        if !(delay + wire).is_zero() {
            std::thread::sleep(delay + wire);
        }
        let _ = master.write_all(&bytes);
    }
}

/// An in-memory arm implementing [`Transport`] directly: no pty, no thread, a simulated
/// clock (pauses and timeouts advance it). For unit tests of host logic.
pub struct FakeArm {
    control: ArmControl,
    rx: VecDeque<u8>,
    clock: Duration,
    down_until: Option<Duration>,
}

impl FakeArm {
    /// A fake arm built from `config`.
    pub fn new(config: EmulatorConfig) -> Self {
        Self {
            control: ArmControl {
                shared: Arc::new(Shared::new(&config)),
            },
            rx: VecDeque::new(),
            clock: Duration::ZERO,
            down_until: None,
        }
    }

    /// The operator controls (shared, cloneable).
    pub fn control(&self) -> &ArmControl {
        &self.control
    }

    fn check_link(&mut self) -> Result<(), TransportError> {
        if let Some(d) = self.control.shared.take_disconnect() {
            self.down_until = Some(self.clock + d);
            self.rx.clear();
        }
        if self.down_until.is_some() {
            return Err(TransportError::Disconnected {
                port: self.name(),
                reason: "unplugged".into(),
            });
        }
        Ok(())
    }
}

impl Transport for FakeArm {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.check_link()?;
        self.clock += Duration::from_micros(100);
        let mut out = Vec::new();
        {
            let mut dev = lock(&self.control.shared.device);
            dev.set_time_ms(self.clock.as_secs_f64() * 1000.0);
            dev.receive(bytes, &mut out);
        }
        if !out.is_empty() {
            let (delay, bytes) = self.control.shared.shape(out);
            self.clock += delay;
            self.rx.extend(bytes);
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        self.check_link()?;
        let mut streamed = Vec::new();
        {
            let mut dev = lock(&self.control.shared.device);
            dev.set_time_ms(self.clock.as_secs_f64() * 1000.0);
            dev.tick(&mut streamed);
        }
        self.rx.extend(streamed);
        if self.rx.is_empty() {
            self.clock += timeout;
            return Err(TransportError::Timeout);
        }
        let n = buf.len().min(self.rx.len());
        for (slot, b) in buf.iter_mut().zip(self.rx.drain(..n)) {
            *slot = b;
        }
        Ok(n)
    }

    fn flush_input(&mut self) -> Result<(), TransportError> {
        self.rx.clear();
        Ok(())
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        match self.down_until {
            Some(t) if self.clock < t => Err(TransportError::Open {
                port: self.name(),
                reason: "no such device".into(),
            }),
            _ => {
                self.down_until = None;
                Ok(())
            }
        }
    }

    fn pause(&mut self, d: Duration) {
        self.clock += d;
    }

    fn now(&self) -> Duration {
        self.clock
    }

    fn name(&self) -> String {
        "fake-arm".into()
    }
}

/// A named target point for the emulated operator (a marker of a horse).
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// Marker id.
    pub id: String,
    /// Position in millimetres, in the file's frame.
    pub mm: DVec3,
}

/// A bad targets CSV, naming the line and field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, field {field}: {found:?}: expected {expected}")]
pub struct TargetsError {
    /// 1-based line number.
    pub line: usize,
    /// Field name.
    pub field: &'static str,
    /// What was there.
    pub found: String,
    /// What is needed.
    pub expected: &'static str,
}

/// Parses a targets CSV: header `id,x,y,z,unit` (unit mm, cm, m or in per row), the
/// project's markers CSV format. Blank lines and `#` comments are skipped.
pub fn parse_targets(text: &str) -> Result<Vec<Target>, TargetsError> {
    let mut out = Vec::new();
    let mut header_seen = false;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let row = raw.trim();
        if row.is_empty() || row.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = row.split(',').map(str::trim).collect();
        if !header_seen {
            if cols != ["id", "x", "y", "z", "unit"] {
                return Err(TargetsError {
                    line,
                    field: "header",
                    found: row.into(),
                    expected: "id,x,y,z,unit",
                });
            }
            header_seen = true;
            continue;
        }
        if cols.len() != 5 {
            return Err(TargetsError {
                line,
                field: "row",
                found: row.into(),
                expected: "5 comma-separated fields",
            });
        }
        let num = |k: usize, field: &'static str| {
            cols[k]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or(TargetsError {
                    line,
                    field,
                    found: cols[k].into(),
                    expected: "a number",
                })
        };
        let unit: super::LengthUnit = cols[4].parse().map_err(|_| TargetsError {
            line,
            field: "unit",
            found: cols[4].into(),
            expected: "mm, cm, m or in",
        })?;
        if cols[0].is_empty() {
            return Err(TargetsError {
                line,
                field: "id",
                found: String::new(),
                expected: "a marker id",
            });
        }
        let v = DVec3::new(num(1, "x")?, num(2, "y")?, num(3, "z")?) * unit.mm_per_unit();
        out.push(Target {
            id: cols[0].to_string(),
            mm: v,
        });
    }
    if !header_seen {
        return Err(TargetsError {
            line: 1,
            field: "header",
            found: String::new(),
            expected: "id,x,y,z,unit",
        });
    }
    Ok(out)
}

/// How a model in the world frame (design.md: +Y up, +Z toward the head, +X to the horse's
/// left) sits in front of the arm (base frame: Z up). The model is scaled, its widths scaled
/// again (draft proportions), centred on `at_mm` with its ground on the table (z = at.z) and
/// its left side facing the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Uniform scale (1/9 for the paper's scale model).
    pub scale: f64,
    /// Extra scale of widths (world X).
    pub width_scale: f64,
    /// Where the model's centre (ground level) goes, base frame, mm.
    pub at_mm: DVec3,
}

impl Placement {
    /// Maps world-frame targets into the arm's base frame.
    pub fn place(&self, targets: &[Target]) -> Vec<Target> {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for t in targets {
            lo = lo.min(t.mm);
            hi = hi.max(t.mm);
        }
        let c = (lo + hi) / 2.0;
        targets
            .iter()
            .map(|t| {
                let w = t.mm - c;
                let s = self.scale;
                let mm = self.at_mm
                    + DVec3::new(
                        -w.x * s * self.width_scale,
                        w.z * s,
                        (t.mm.y - lo.y.min(0.0)) * s,
                    );
                Target {
                    id: t.id.clone(),
                    mm,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::digitizer::serial::{Host, HostOptions};

    #[test]
    fn ik_reaches_a_point_and_reports_out_of_reach() {
        let arm = DeviceInfo::reference_3dx().arm();
        let target = DVec3::new(300.0, 40.0, 120.0);
        let sol = solve_tip(&arm, target, home_counts(), true).unwrap();
        assert!(sol.error_mm < 0.5, "{}", sol.error_mm);
        let tip = arm.pose_from_counts(&sol.counts, Tip::Point).tip_mm();
        assert!((tip - target).length() < 0.5);
        let far = solve_tip(&arm, DVec3::new(2000.0, 0.0, 0.0), home_counts(), false).unwrap_err();
        assert!(far.distance_mm > 1000.0, "{far}");
    }

    #[test]
    fn fake_arm_signs_on_from_a_stale_session_and_captures() {
        let fake = FakeArm::new(EmulatorConfig {
            stale_session: true,
            ..Default::default()
        });
        let ctl = fake.control().clone();
        let mut host = Host::new(fake, HostOptions::default());
        let dev = host.connect().unwrap().clone();
        assert_eq!(dev, DeviceInfo::reference_3dx());
        host.poll().unwrap();
        ctl.press(1);
        assert!(host.poll().unwrap().captured.is_some());
        assert!(host.poll().unwrap().captured.is_none());
        ctl.release();
        ctl.inject(Fault::Disconnect {
            down_for: Duration::from_millis(300),
        });
        host.poll().unwrap();
        assert_eq!(host.stats().reconnects, 1);
        assert_eq!(host.points().len(), 1);
        assert!(ctl.violations().is_empty(), "{:?}", ctl.violations());
    }

    #[test]
    fn motion_mode_streams_on_pedal_clicks_and_ends_on_a_command() {
        use crate::digitizer::hci::{DataRequest, ReportMotion};
        let fake = FakeArm::new(EmulatorConfig::default());
        let ctl = fake.control().clone();
        let mut host = Host::new(fake, HostOptions::default());
        host.connect().unwrap();
        host.start_motion(&ReportMotion::on_change(DataRequest::JOINTS, 5, 0))
            .unwrap();
        assert_eq!(ctl.mode(), Mode::Motion);
        let ms = Duration::from_millis;
        assert!(
            host.next_motion_sample(ms(20)).unwrap().is_some(),
            "first packet"
        );
        assert!(
            host.next_motion_sample(ms(20)).unwrap().is_none(),
            "nothing changed: silence"
        );
        ctl.press(1);
        let s = host.next_motion_sample(ms(20)).unwrap().unwrap();
        assert!(s.captured.is_some());
        host.stop_motion().unwrap();
        assert_eq!(ctl.mode(), Mode::Session);
        assert_eq!(host.poll().unwrap().packet.buttons, 1);
    }

    /// A request type that would send SET_PARAMS (0xC7, password-protected).
    struct SetParams;

    impl crate::digitizer::hci::Request for SetParams {
        type Response = ();
        fn command(&self) -> u8 {
            0xC7
        }
        fn reply_len(&self, _: &[u8]) -> Result<Option<usize>, crate::digitizer::hci::HciError> {
            Ok(Some(1))
        }
        fn decode(&self, _: &[u8]) -> Result<(), crate::digitizer::hci::HciError> {
            Ok(())
        }
    }

    #[test]
    fn password_protected_commands_are_never_sent() {
        let fake = FakeArm::new(EmulatorConfig::default());
        let ctl = fake.control().clone();
        let mut host = Host::new(fake, HostOptions::default());
        host.connect().unwrap();
        let replies = ctl.replies();
        let err = host
            .request(&SetParams, Duration::from_millis(100))
            .unwrap_err();
        assert!(err.to_string().contains("0xC7"), "{err}");
        assert_eq!(ctl.replies(), replies, "nothing reached the arm");
        assert!(ctl.violations().is_empty());
    }

    #[test]
    fn device_refuses_nothing_but_records_violations() {
        let mut d = Device::new(DeviceInfo::reference_3dx(), true);
        let mut out = Vec::new();
        d.receive(b"BEGIN", &mut out);
        assert_eq!(d.violations().len(), 1, "B = HOME inside a session");
        assert_eq!(d.mode(), Mode::AutoBaud, "E = END");
    }
}
