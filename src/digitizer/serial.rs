//! The IO half of the host: a [`Transport`] trait, its serialport implementation, and
//! [`Host`], which runs the HCI codec over any transport with the reference's timeouts and
//! recovery (microscribe-hci.md §1.4, §1.7, §6 pitfalls 2, 4, 5, 11), reconnects when the
//! port vanishes, and captures one point per pedal press (§4).
//!
//! `Host` never reads a clock or sleeps by itself: it asks the transport ([`Transport::now`],
//! [`Transport::pause`]), so a replayed session log runs through exactly the same decisions.

use super::hci::{
    self, Begin, DataRequest, EndSession, GetComment, GetExtParams, GetMaxes, GetModelName,
    GetParamFormat, GetParams, GetProductId, GetProductName, GetSerialNumber, GetVersion, HciError,
    Packet, PacketReader, ReportMotion, Request, SignOn, SignOnMatcher,
};
use super::kinematics::{Arm, StylusPose, Tip};
use super::{CapturedPoint, DeviceInfo};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// The seven baud rates the arm auto-detects (§1.3).
pub const BAUD_RATES: [u32; 7] = [9600, 14400, 19200, 28800, 38400, 57600, 115200];

/// Something a transport reports besides bytes; recorded in session logs.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The host discarded its input buffer.
    Flush,
    /// A read reached its deadline (informational).
    Timeout,
    /// The port went away (cable pulled, adapter unplugged).
    Disconnect(String),
    /// Reopening the port succeeded.
    Reconnect,
    /// Reopening the port failed; the host will try again.
    ReconnectFailed(String),
    /// The host captured point `index`, optionally labelled with a marker id and the target
    /// tip (mm, base frame) the operator aimed at.
    Capture {
        /// Capture index.
        index: usize,
        /// Marker id, when the caller named one.
        marker: Option<String>,
        /// Intended tip, when known (emulated sessions).
        target_mm: Option<[f64; 3]>,
    },
    /// Free text.
    Note(String),
}

/// Transport failures. `Timeout` and `Disconnected` are ordinary; the host recovers from them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
    /// Nothing arrived before the deadline.
    #[error("timed out")]
    Timeout,
    /// The port is gone or broken (EIO, hang-up, unplugged). The host reconnects.
    #[error("port {port} disconnected: {reason}")]
    Disconnected {
        /// Port path.
        port: String,
        /// What the OS said.
        reason: String,
    },
    /// The port could not be opened.
    #[error("cannot open {port}: {reason}")]
    Open {
        /// Port path.
        port: String,
        /// What the OS said.
        reason: String,
    },
    /// A replayed log ran out.
    #[error("end of session log")]
    EndOfLog,
    /// A replayed host wrote something other than what the log recorded: the host's
    /// behaviour changed since the log was made.
    #[error("log line {line}: host wrote {got}, log expected {expected}")]
    ReplayMismatch {
        /// 1-based line in the log.
        line: usize,
        /// What the log has, hex.
        expected: String,
        /// What the host wrote, hex.
        got: String,
    },
}

/// A byte pipe to an arm: a serial port, an emulator, a replayed log.
pub trait Transport {
    /// Writes all of `bytes`.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
    /// Reads what is available into `buf`, waiting up to `timeout` for the first byte.
    /// Returns `Err(Timeout)` if nothing came; never `Ok(0)`.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError>;
    /// Discards unread input (§1.7 recovery).
    fn flush_input(&mut self) -> Result<(), TransportError>;
    /// Closes and reopens the port after a [`TransportError::Disconnected`].
    fn reconnect(&mut self) -> Result<(), TransportError>;
    /// Waits (the sign-on and recovery pauses).
    fn pause(&mut self, d: Duration);
    /// Time since the transport started.
    fn now(&self) -> Duration;
    /// Notes an event (recorders write it to the log).
    fn event(&mut self, _event: &Event) {}
    /// The port's name, for messages.
    fn name(&self) -> String;
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        (**self).write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        (**self).read(buf, timeout)
    }
    fn flush_input(&mut self) -> Result<(), TransportError> {
        (**self).flush_input()
    }
    fn reconnect(&mut self) -> Result<(), TransportError> {
        (**self).reconnect()
    }
    fn pause(&mut self, d: Duration) {
        (**self).pause(d)
    }
    fn now(&self) -> Duration {
        (**self).now()
    }
    fn event(&mut self, event: &Event) {
        (**self).event(event)
    }
    fn name(&self) -> String {
        (**self).name()
    }
}

/// A real serial port (or pty) through the serialport crate: 8N1, no flow control (§1.2,
/// §6 pitfall 3), any path, any of [`BAUD_RATES`].
pub struct SerialTransport {
    path: String,
    baud: u32,
    port: Option<Box<dyn serialport::SerialPort>>,
    start: Instant,
}

impl SerialTransport {
    /// Opens `path` at `baud`.
    pub fn open(path: &str, baud: u32) -> Result<Self, TransportError> {
        let mut t = Self {
            path: path.to_string(),
            baud,
            port: None,
            start: Instant::now(),
        };
        t.port = Some(t.open_port()?);
        Ok(t)
    }

    fn open_port(&self) -> Result<Box<dyn serialport::SerialPort>, TransportError> {
        serialport::new(&self.path, self.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(100))
            .open()
            .map_err(|e| TransportError::Open {
                port: self.path.clone(),
                reason: e.to_string(),
            })
    }

    fn port(&mut self) -> Result<&mut Box<dyn serialport::SerialPort>, TransportError> {
        let path = self.path.clone();
        self.port.as_mut().ok_or(TransportError::Disconnected {
            port: path,
            reason: "port closed".into(),
        })
    }

    fn disconnected(&mut self, e: &std::io::Error) -> TransportError {
        self.port = None;
        TransportError::Disconnected {
            port: self.path.clone(),
            reason: e.to_string(),
        }
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let r = self
            .port()?
            .write_all(bytes)
            .and_then(|()| self.port_flush());
        r.map_err(|e| self.disconnected(&e))
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let port = self.port()?;
        if let Err(e) = port.set_timeout(timeout.max(Duration::from_micros(100))) {
            let e = std::io::Error::other(e.to_string());
            return Err(self.disconnected(&e));
        }
        loop {
            match self.port()?.read(buf) {
                Ok(0) => {
                    let e = std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "end of file");
                    return Err(self.disconnected(&e));
                }
                Ok(n) => return Ok(n),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
                    ) =>
                {
                    return Err(TransportError::Timeout);
                }
                Err(e) => return Err(self.disconnected(&e)),
            }
        }
    }

    fn flush_input(&mut self) -> Result<(), TransportError> {
        let r = self.port()?.clear(serialport::ClearBuffer::Input);
        r.map_err(|e| self.disconnected(&std::io::Error::other(e.to_string())))
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        self.port = None;
        self.port = Some(self.open_port()?);
        Ok(())
    }

    fn pause(&mut self, d: Duration) {
        std::thread::sleep(d);
    }

    fn now(&self) -> Duration {
        self.start.elapsed()
    }

    fn name(&self) -> String {
        format!("{} at {} baud", self.path, self.baud)
    }
}

impl SerialTransport {
    fn port_flush(&mut self) -> std::io::Result<()> {
        match self.port.as_mut() {
            Some(p) => p.flush(),
            None => Ok(()),
        }
    }
}

/// Host-side failures, naming the port and the command.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HostError {
    /// No `IMMC` echo within the slow timeout (§1.4 "NO_HCI"). How to fix: check power, the
    /// cable (3 wires, §1.1) and the port path.
    #[error("no HCI device on {port}: no IMMC echo within {waited:?}")]
    NoHci {
        /// Port.
        port: String,
        /// How long the host tried.
        waited: Duration,
    },
    /// `IMMC` was echoed but `BEGIN` got no product id (§1.4 "CANT_BEGIN").
    #[error("device on {port} echoed IMMC but did not answer BEGIN")]
    CantBegin {
        /// Port.
        port: String,
    },
    /// The arm never answered a command after every retry.
    #[error("no reply to command 0x{command:02X} on {port} after {tries} tries")]
    NoReply {
        /// Port.
        port: String,
        /// The command.
        command: u8,
        /// Attempts made.
        tries: u32,
    },
    /// The arm's reply could not be decoded, or the arm is not one canter supports.
    #[error("command 0x{command:02X} on {port}")]
    Hci {
        /// Port.
        port: String,
        /// The command.
        command: u8,
        /// What was wrong.
        #[source]
        source: HciError,
    },
    /// The transport failed in a way the host does not recover from.
    #[error("transport {port}")]
    Transport {
        /// Port.
        port: String,
        /// The failure.
        #[source]
        source: TransportError,
    },
    /// After a reconnect another arm answered (different serial number).
    #[error("device on {port} changed from serial {was} to {now} across a reconnect")]
    DeviceChanged {
        /// Port.
        port: String,
        /// Serial before.
        was: String,
        /// Serial after.
        now: String,
    },
    /// The port stayed away longer than [`HostOptions::reconnect_for`].
    #[error("{port} did not come back within {waited:?}")]
    GaveUp {
        /// Port.
        port: String,
        /// How long the host tried.
        waited: Duration,
    },
    /// A method that needs a session was called before [`Host::connect`].
    #[error("not connected: call connect first")]
    NotConnected,
}

/// Timeouts, retries and capture settings. Defaults are the SDK's (§1.4, §1.7).
#[derive(Debug, Clone, PartialEq)]
pub struct HostOptions {
    /// Deadline for a normal packet (§1.7: 100 ms).
    pub fast_timeout: Duration,
    /// Deadline for sign-on and configuration replies (§1.7: 3 s).
    pub slow_timeout: Duration,
    /// Pause between sign-on attempts (§1.4: 15 ms).
    pub signon_pause: Duration,
    /// Wait before flushing after a timeout (§1.7: 50 ms).
    pub recovery_pause: Duration,
    /// Resends of a request after a timeout before giving up.
    pub retries: u32,
    /// How often to try reopening a vanished port.
    pub reconnect_every: Duration,
    /// Give up reconnecting after this long; `None` = keep trying.
    pub reconnect_for: Option<Duration>,
    /// Tip on the stylus.
    pub tip: Tip,
    /// The pedal must read released this long before the next press counts (software
    /// debounce on top of the SDK's press edge, §4).
    pub debounce: Duration,
    /// The request polled with (0x03, §2.1).
    pub request: DataRequest,
}

impl Default for HostOptions {
    fn default() -> Self {
        Self {
            fast_timeout: Duration::from_millis(100),
            slow_timeout: Duration::from_secs(3),
            signon_pause: Duration::from_millis(15),
            recovery_pause: Duration::from_millis(50),
            retries: 5,
            reconnect_every: Duration::from_millis(100),
            reconnect_for: None,
            tip: Tip::Point,
            debounce: Duration::from_millis(20),
            request: DataRequest::JOINTS,
        }
    }
}

/// Press-edge pedal detection with a software debounce (§4, SDK `GetPoint`): exactly one
/// pedal down is one capture, however long it is held. The detector re-arms on a reading with
/// the pedals released (or both down, as the SDK does) taken at least `debounce` after the
/// last reading with a pedal down, so contact chatter around a press or release cannot make
/// a second point, while a single released reading after a slow poll still re-arms.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PedalEdge {
    debounce: Duration,
    armed: bool,
    last_down: Option<Duration>,
}

impl PedalEdge {
    /// A detector whose pedal must read released `debounce` after it was last down.
    pub fn new(debounce: Duration) -> Self {
        Self {
            debounce,
            ..Self::default()
        }
    }

    /// Feeds one reading of the buttons byte at time `t`; true on a capturing press edge.
    pub fn update(&mut self, buttons: u8, t: Duration) -> bool {
        let pedals = buttons & 0x03;
        if pedals == 1 || pedals == 2 {
            self.last_down = Some(t);
            return std::mem::take(&mut self.armed);
        }
        if self
            .last_down
            .is_none_or(|down| t.saturating_sub(down) >= self.debounce)
        {
            self.armed = true;
        }
        false
    }
}

/// One polled reading.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Transport time when it arrived.
    pub t: Duration,
    /// The packet.
    pub packet: Packet,
    /// The stylus pose it gives.
    pub pose: StylusPose,
    /// The point captured by this reading's pedal edge, if any.
    pub captured: Option<CapturedPoint>,
}

/// Counters for diagnostics and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HostStats {
    /// Packets received.
    pub packets: u64,
    /// Requests resent after a timeout.
    pub resends: u64,
    /// Decoder errors skipped (garbage, truncated packets).
    pub decode_errors: u64,
    /// Successful reconnects.
    pub reconnects: u64,
}

/// The MicroScribe host: signs on, reads identity and calibration, polls, recovers and
/// captures. Generic over the transport like probe-rs's `StLink<D>`.
pub struct Host<T: Transport> {
    transport: T,
    opts: HostOptions,
    device: Option<DeviceInfo>,
    arm: Option<Arm>,
    in_session: bool,
    rx: Vec<u8>,
    reader: PacketReader,
    pedal: PedalEdge,
    points: Vec<CapturedPoint>,
    next_label: Option<(String, Option<[f64; 3]>)>,
    stats: HostStats,
}

impl<T: Transport> Host<T> {
    /// A host over `transport`; nothing is sent until [`Host::connect`].
    pub fn new(transport: T, opts: HostOptions) -> Self {
        Self {
            transport,
            pedal: PedalEdge::new(opts.debounce),
            reader: PacketReader::expecting(opts.request),
            opts,
            device: None,
            arm: None,
            in_session: false,
            rx: Vec::new(),
            points: Vec::new(),
            next_label: None,
            stats: HostStats::default(),
        }
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, mutably (e.g. to inject events in tests).
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// What the arm reported at sign-on.
    pub fn device(&self) -> Option<&DeviceInfo> {
        self.device.as_ref()
    }

    /// Every point captured so far, in order. Survives reconnects.
    pub fn points(&self) -> &[CapturedPoint] {
        &self.points
    }

    /// Diagnostics counters.
    pub fn stats(&self) -> HostStats {
        self.stats
    }

    /// The options in force.
    pub fn options(&self) -> &HostOptions {
        &self.opts
    }

    /// Labels the next captured point (marker id, intended tip) in the session log.
    pub fn label_next(&mut self, marker: &str, target_mm: Option<[f64; 3]>) {
        self.next_label = Some((marker.to_string(), target_mm));
    }

    fn port(&self) -> String {
        self.transport.name()
    }

    fn transport_err(&self, source: TransportError) -> HostError {
        HostError::Transport {
            port: self.port(),
            source,
        }
    }

    /// Signs on (§1.4), then reads the identity strings, GET_MAXES, GET_PARAMS and (when the
    /// comment says "Beta") GET_EXT_PARAMS, in the SDK's order (§2.4). Refuses other
    /// products and unknown parameter formats.
    pub fn connect(&mut self) -> Result<&DeviceInfo, HostError> {
        self.sign_on()?;
        let slow = self.opts.slow_timeout;
        let product_name = self.request(&GetProductName, slow)?;
        let product_id = self.request(&GetProductId, slow)?;
        let model = self.request(&GetModelName, slow)?;
        let serial = self.request(&GetSerialNumber, slow)?;
        let comment = self.request(&GetComment, slow)?;
        let format = self.request(&GetParamFormat, slow)?;
        let version = self.request(&GetVersion, slow)?;
        let maxes = self.request(&GetMaxes, slow)?;
        let mut params = self.request(&GetParams, slow)?;
        let device = DeviceInfo {
            product_name,
            product_id,
            model,
            serial,
            comment,
            format,
            version,
            maxes,
            params,
        };
        if device.has_beta() {
            params.beta = self.request(&GetExtParams, slow)?;
        }
        let device = DeviceInfo { params, ..device };
        self.arm = Some(device.arm());
        Ok(self.device.insert(device))
    }

    /// The auto-baud handshake (§1.4): `C5 IMMC` every 15 ms with one matcher kept across
    /// attempts, flush, then `BEGIN` once and expect `MSCR`.
    fn sign_on(&mut self) -> Result<(), HostError> {
        self.in_session = false;
        let start = self.transport.now();
        let mut matcher = SignOnMatcher::new();
        let mut buf = [0u8; 256];
        loop {
            self.transport
                .write_all(&SignOn.encode())
                .map_err(|e| self.transport_err(e))?;
            self.transport.pause(self.opts.signon_pause);
            loop {
                match self.transport.read(&mut buf, Duration::ZERO) {
                    Ok(n) => {
                        if matcher.push(&buf[..n]) {
                            break;
                        }
                    }
                    Err(TransportError::Timeout) => break,
                    Err(e) => return Err(self.transport_err(e)),
                }
            }
            if matcher.found() {
                break;
            }
            let waited = self.transport.now().saturating_sub(start);
            if waited >= self.opts.slow_timeout {
                return Err(HostError::NoHci {
                    port: self.port(),
                    waited,
                });
            }
        }
        self.flush()?;
        self.begin()
    }

    /// Sends `BEGIN` exactly once; never inside a session (§6 pitfall 6).
    fn begin(&mut self) -> Result<(), HostError> {
        if self.in_session {
            return Err(HostError::Hci {
                port: self.port(),
                command: b'B',
                source: HciError::BeginInSession,
            });
        }
        self.transport
            .write_all(&Begin.encode())
            .map_err(|e| self.transport_err(e))?;
        match self.read_reply(&Begin, self.opts.slow_timeout) {
            Ok(Some(_)) => {
                self.in_session = true;
                Ok(())
            }
            Ok(None) => Err(HostError::CantBegin { port: self.port() }),
            Err(e) => Err(e),
        }
    }

    fn flush(&mut self) -> Result<(), HostError> {
        self.rx.clear();
        self.reader.clear();
        self.transport.event(&Event::Flush);
        self.transport
            .flush_input()
            .map_err(|e| self.transport_err(e))
    }

    /// Reads the reply to `req` within `timeout`; `Ok(None)` on timeout.
    fn read_reply<R: Request>(
        &mut self,
        req: &R,
        timeout: Duration,
    ) -> Result<Option<R::Response>, HostError> {
        let deadline = self.transport.now() + timeout;
        let mut buf = [0u8; 256];
        loop {
            let decoded = match hci::find_reply(req, &self.rx) {
                Ok(Some(span)) if self.rx.len() >= span.skipped + span.len => {
                    let reply = self.rx[span.skipped..span.skipped + span.len].to_vec();
                    self.rx.drain(..span.skipped + span.len);
                    Some((req.decode(&reply), true))
                }
                Ok(_) => None,
                Err(e) => Some((Err(e), false)),
            };
            match decoded {
                Some((Ok(r), _)) => return Ok(Some(r)),
                Some((
                    Err(e @ (HciError::WrongProduct { .. } | HciError::UnknownFormat { .. })),
                    _,
                )) => {
                    return Err(HostError::Hci {
                        port: self.port(),
                        command: req.command(),
                        source: e,
                    });
                }
                Some((Err(_), drained)) => {
                    // A noise byte looked like the echo: drop it and look again (§6 pitfall 4).
                    self.stats.decode_errors += 1;
                    if drained {
                        continue;
                    }
                    let echo = req
                        .echo()
                        .and_then(|e| self.rx.iter().position(|&b| b == e));
                    self.rx
                        .drain(..echo.map_or(1, |i| i + 1).min(self.rx.len()));
                    continue;
                }
                None => {}
            }
            let left = deadline.saturating_sub(self.transport.now());
            if left.is_zero() {
                return Ok(None);
            }
            match self.transport.read(&mut buf, left) {
                Ok(n) => self.rx.extend_from_slice(&buf[..n]),
                Err(TransportError::Timeout) => return Ok(None),
                Err(e) => return Err(self.transport_err(e)),
            }
        }
    }

    /// Sends a configuration request and decodes its reply, resending after a timeout
    /// (wait 50 ms, flush, resend: §1.7, §6 pitfall 4). Password-protected commands are
    /// refused before anything is written.
    pub fn request<R: Request>(
        &mut self,
        req: &R,
        timeout: Duration,
    ) -> Result<R::Response, HostError> {
        let command = req.command() | 0x80;
        if hci::PASSWORD_PROTECTED.contains(&command) {
            return Err(HostError::Hci {
                port: self.port(),
                command,
                source: HciError::Forbidden { command },
            });
        }
        for attempt in 0..=self.opts.retries {
            if attempt > 0 {
                self.stats.resends += 1;
                self.transport.pause(self.opts.recovery_pause);
                self.flush()?;
            }
            self.transport
                .write_all(&req.encode())
                .map_err(|e| self.transport_err(e))?;
            if let Some(r) = self.read_reply(req, timeout)? {
                return Ok(r);
            }
            self.transport.event(&Event::Timeout);
        }
        Err(HostError::NoReply {
            port: self.port(),
            command,
            tries: self.opts.retries + 1,
        })
    }

    /// Polls once (0x03 by default), recovering from timeouts and disconnects, and updates
    /// the pedal: a press edge appends a [`CapturedPoint`].
    pub fn poll(&mut self) -> Result<Sample, HostError> {
        loop {
            match self.poll_once() {
                Err(HostError::Transport {
                    source: TransportError::Disconnected { .. },
                    ..
                }) => self.recover()?,
                other => return other,
            }
        }
    }

    fn poll_once(&mut self) -> Result<Sample, HostError> {
        if self.arm.is_none() {
            return Err(HostError::NotConnected);
        }
        let req = self.opts.request;
        for attempt in 0..=self.opts.retries {
            if attempt > 0 {
                self.stats.resends += 1;
                self.transport.pause(self.opts.recovery_pause);
                self.flush()?;
            }
            self.transport
                .write_all(&req.encode())
                .map_err(|e| self.transport_err(e))?;
            if let Some(packet) = self.read_packet(self.opts.fast_timeout)? {
                return self.sample(packet);
            }
            self.transport.event(&Event::Timeout);
        }
        Err(HostError::NoReply {
            port: self.port(),
            command: req.command(),
            tries: self.opts.retries + 1,
        })
    }

    /// Reads the next data packet within `timeout`, skipping decoder errors (garbage never
    /// stops the stream); `Ok(None)` on timeout.
    fn read_packet(&mut self, timeout: Duration) -> Result<Option<Packet>, HostError> {
        let deadline = self.transport.now() + timeout;
        let mut buf = [0u8; 256];
        loop {
            while let Some(item) = self.reader.next() {
                match item {
                    Ok(p) => {
                        self.stats.packets += 1;
                        return Ok(Some(p));
                    }
                    Err(_) => self.stats.decode_errors += 1,
                }
            }
            let left = deadline.saturating_sub(self.transport.now());
            if left.is_zero() {
                return Ok(None);
            }
            match self.transport.read(&mut buf, left) {
                Ok(n) => self.reader.push(&buf[..n]),
                Err(TransportError::Timeout) => return Ok(None),
                Err(e) => return Err(self.transport_err(e)),
            }
        }
    }

    fn sample(&mut self, packet: Packet) -> Result<Sample, HostError> {
        let t = self.transport.now();
        let arm = self.arm.ok_or(HostError::NotConnected)?;
        let pose = arm.pose_from_counts(&packet.counts, self.opts.tip);
        let mut captured = None;
        if self.pedal.update(packet.buttons, t) {
            let index = self.points.len();
            let point = CapturedPoint {
                index,
                t_s: t.as_secs_f64(),
                tip_mm: pose.tip_mm().to_array(),
                stylus_dir: pose.stylus_dir().to_array(),
                buttons: packet.buttons,
                counts: packet.counts.clone(),
            };
            let (marker, target_mm) = match self.next_label.take() {
                Some((m, t)) => (Some(m), t),
                None => (None, None),
            };
            self.transport.event(&Event::Capture {
                index,
                marker,
                target_mm,
            });
            self.points.push(point.clone());
            captured = Some(point);
        }
        Ok(Sample {
            t,
            packet,
            pose,
            captured,
        })
    }

    /// Reopens a vanished port until it is back, signs on again (the arm may still think the
    /// old session is open: 0xC5 closes it, §6 pitfall 5) and checks it is the same arm.
    fn recover(&mut self) -> Result<(), HostError> {
        let start = self.transport.now();
        loop {
            self.rx.clear();
            self.reader.clear();
            self.in_session = false;
            match self.transport.reconnect() {
                Ok(()) => {
                    self.transport.event(&Event::Reconnect);
                    match self.resume() {
                        Ok(()) => {
                            self.stats.reconnects += 1;
                            return Ok(());
                        }
                        Err(HostError::Transport {
                            source: TransportError::Disconnected { .. },
                            ..
                        })
                        | Err(HostError::NoHci { .. })
                        | Err(HostError::CantBegin { .. }) => {}
                        Err(e) => return Err(e),
                    }
                }
                Err(TransportError::EndOfLog) => {
                    return Err(self.transport_err(TransportError::EndOfLog));
                }
                Err(e) => self.transport.event(&Event::ReconnectFailed(e.to_string())),
            }
            let waited = self.transport.now().saturating_sub(start);
            if self.opts.reconnect_for.is_some_and(|limit| waited >= limit) {
                return Err(HostError::GaveUp {
                    port: self.port(),
                    waited,
                });
            }
            self.transport.pause(self.opts.reconnect_every);
        }
    }

    fn resume(&mut self) -> Result<(), HostError> {
        self.sign_on()?;
        let serial = self.request(&GetSerialNumber, self.opts.slow_timeout)?;
        let was = self
            .device
            .as_ref()
            .map(|d| d.serial.clone())
            .unwrap_or_default();
        if serial != was {
            return Err(HostError::DeviceChanged {
                port: self.port(),
                was,
                now: serial,
            });
        }
        Ok(())
    }

    /// Starts motion mode (0xCF, §2.3): the arm streams packets by itself until the next
    /// command.
    pub fn start_motion(&mut self, motion: &ReportMotion) -> Result<(), HostError> {
        self.reader = PacketReader::expecting(motion.report);
        self.request(motion, self.opts.slow_timeout)?;
        // Packets that arrived right behind the echo belong to the stream.
        let rest = std::mem::take(&mut self.rx);
        self.reader.push(&rest);
        Ok(())
    }

    /// Waits up to `timeout` for the next streamed packet. Silence is not an error in motion
    /// mode (§6 pitfall 11): `Ok(None)`.
    pub fn next_motion_sample(&mut self, timeout: Duration) -> Result<Option<Sample>, HostError> {
        self.read_packet(timeout)?
            .map(|p| self.sample(p))
            .transpose()
    }

    /// Ends motion mode as the SDK does: a buttons-only request, 50 ms, flush (§2.3).
    pub fn stop_motion(&mut self) -> Result<(), HostError> {
        let ping = DataRequest::BUTTONS.encode();
        self.transport
            .write_all(&ping)
            .map_err(|e| self.transport_err(e))?;
        self.transport.pause(self.opts.recovery_pause);
        self.flush()?;
        self.reader = PacketReader::expecting(self.opts.request);
        Ok(())
    }

    /// Ends the session (§1.5: flush, 0xC5, 15 ms) and returns the transport.
    pub fn close(mut self) -> Result<T, HostError> {
        if self.in_session {
            self.flush()?;
            let end = EndSession.encode();
            self.transport
                .write_all(&end)
                .map_err(|e| self.transport_err(e))?;
            self.transport.pause(self.opts.signon_pause);
            self.in_session = false;
        }
        Ok(self.transport)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pedal_press_edge_with_debounce() {
        let ms = Duration::from_millis;
        let mut p = PedalEdge::new(ms(20));
        assert!(!p.update(0, ms(0)));
        assert!(p.update(1, ms(10)));
        assert!(!p.update(1, ms(20)), "held: no second point");
        assert!(!p.update(0, ms(25)));
        assert!(!p.update(1, ms(30)), "bounce within the debounce window");
        assert!(!p.update(0, ms(40)));
        assert!(!p.update(0, ms(51)));
        assert!(p.update(2, ms(62)), "left pedal after a clean release");
        assert!(!p.update(3, ms(95)), "both pedals do not capture");
        assert!(p.update(1, ms(100)));
        assert!(
            !p.update(0, ms(250)),
            "one released reading after a slow poll"
        );
        assert!(p.update(1, ms(260)));
    }

    #[test]
    fn pedal_held_at_start_does_not_capture() {
        let mut p = PedalEdge::new(Duration::from_millis(20));
        assert!(!p.update(1, Duration::ZERO));
        assert!(!p.update(1, Duration::from_millis(50)));
    }
}
