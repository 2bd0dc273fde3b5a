//! Recorded serial sessions: the log format of protocols/session-log.md (one line per read,
//! write or event: timestamp, direction, hex bytes), a [`Recorder`] transport that writes it,
//! a parser, a [`ReplayTransport`] that plays it back, and [`replay`], which runs a log
//! through the same [`Host`] and decoder as a live arm.

use super::serial::{Event, Host, HostError, HostOptions, Transport, TransportError};
use super::{DeviceInfo, kinematics::Tip};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::time::Duration;

/// First line of every log.
pub const MAGIC: &str = "# canter session log v1";

/// Errors reading a log, naming the line and what was expected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// A line did not parse.
    #[error("line {line}: {found:?}: expected {expected}")]
    Syntax {
        /// 1-based line number.
        line: usize,
        /// The offending text.
        found: String,
        /// What the format requires there.
        expected: &'static str,
    },
    /// The first line is not [`MAGIC`].
    #[error("line 1: expected {MAGIC:?}; this is not a canter session log")]
    NotALog,
    /// Replaying failed: the host behaved differently or the log is cut short.
    #[error("replay failed")]
    Replay(#[from] HostError),
    /// The log records captures the replay did not reproduce (or the reverse).
    #[error("log records {recorded} captures but replay produced {replayed}")]
    CaptureCount {
        /// Capture events in the log.
        recorded: usize,
        /// Points the host captured on replay.
        replayed: usize,
    },
}

/// What one log line carries.
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// Host → device bytes (`>`).
    Tx(Vec<u8>),
    /// Device → host bytes (`<`).
    Rx(Vec<u8>),
    /// An event (`!`).
    Event(Event),
}

/// One timestamped line.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// 1-based line number in the file.
    pub line: usize,
    /// Microseconds since the session started.
    pub t_us: u64,
    /// The content.
    pub entry: Entry,
}

/// A parsed log: `# key: value` headers and the entries in order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionLog {
    /// Header lines (`# key: value`), in order.
    pub headers: Vec<(String, String)>,
    /// Entries in order.
    pub lines: Vec<LogLine>,
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Printable rendering for the `|...|` column; non-printables become '.'.
fn ascii(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|&b| {
            if (0x20..0x7F).contains(&b) && b != b'|' {
                char::from(b)
            } else {
                '.'
            }
        })
        .collect()
}

fn format_time(t_us: u64) -> String {
    format!("{:>4}.{:06}", t_us / 1_000_000, t_us % 1_000_000)
}

fn format_event(e: &Event) -> String {
    match e {
        Event::Flush => "flush".into(),
        Event::Timeout => "timeout".into(),
        Event::Disconnect(why) => format!("disconnect {why}"),
        Event::Reconnect => "reconnect".into(),
        Event::ReconnectFailed(why) => format!("reconnect-failed {why}"),
        Event::Capture {
            index,
            marker,
            target_mm,
        } => {
            let mut s = format!("capture {index}");
            if let Some(m) = marker {
                s += &format!(" {m}");
                if let Some([x, y, z]) = target_mm {
                    s += &format!(" {x:.3} {y:.3} {z:.3}");
                }
            }
            s
        }
        Event::Note(text) => format!("note {text}"),
    }
}

/// Formats one line without its newline.
pub fn format_line(t_us: u64, entry: &Entry) -> String {
    let t = format_time(t_us);
    match entry {
        Entry::Tx(b) => format!("{t} > {}  |{}|", hex(b), ascii(b)),
        Entry::Rx(b) => format!("{t} < {}  |{}|", hex(b), ascii(b)),
        Entry::Event(e) => format!("{t} ! {}", format_event(e)),
    }
}

impl SessionLog {
    /// Parses a log; every error names its line.
    pub fn parse(text: &str) -> Result<Self, LogError> {
        let mut log = SessionLog::default();
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, first)) if first.trim_end() == MAGIC => {}
            _ => return Err(LogError::NotALog),
        }
        for (i, raw) in lines {
            let line = i + 1;
            let text = raw.trim();
            if text.is_empty() {
                continue;
            }
            if let Some(comment) = text.strip_prefix('#') {
                if let Some((k, v)) = comment.split_once(':') {
                    log.headers
                        .push((k.trim().to_string(), v.trim().to_string()));
                }
                continue;
            }
            let syntax = |expected| LogError::Syntax {
                line,
                found: raw.to_string(),
                expected,
            };
            let (time, rest) = text
                .split_once(' ')
                .ok_or(syntax("'<seconds> <dir> <data>'"))?;
            let t_us =
                parse_time(time).ok_or(syntax("a time like 12.345678 (seconds, 6 decimals)"))?;
            let rest = rest.trim_start();
            let (dir, body) = rest.split_at(rest.find(' ').unwrap_or(rest.len()));
            let body = body.trim();
            let entry = match dir {
                ">" | "<" => {
                    let hex_part = body.split('|').next().unwrap_or("");
                    let bytes = hex_part
                        .split_whitespace()
                        .map(|h| u8::from_str_radix(h, 16).ok().filter(|_| h.len() == 2))
                        .collect::<Option<Vec<u8>>>()
                        .filter(|b| !b.is_empty())
                        .ok_or(syntax("bytes as two-digit hex separated by spaces"))?;
                    if dir == ">" { Entry::Tx(bytes) } else { Entry::Rx(bytes) }
                }
                "!" => Entry::Event(parse_event(body).ok_or(syntax(
                    "an event: flush, timeout, disconnect, reconnect, reconnect-failed, capture N [marker [x y z]], note",
                ))?),
                _ => return Err(syntax("direction '>' (host to arm), '<' (arm to host) or '!' (event)")),
            };
            log.lines.push(LogLine { line, t_us, entry });
        }
        Ok(log)
    }

    /// The header value for `key`.
    pub fn header(&self, key: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// The capture events in order.
    pub fn captures(&self) -> Vec<(usize, Option<String>, Option<[f64; 3]>)> {
        self.lines
            .iter()
            .filter_map(|l| match &l.entry {
                Entry::Event(Event::Capture {
                    index,
                    marker,
                    target_mm,
                }) => Some((*index, marker.clone(), *target_mm)),
                _ => None,
            })
            .collect()
    }
}

fn parse_time(s: &str) -> Option<u64> {
    let (secs, frac) = s.split_once('.')?;
    if frac.len() != 6 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    secs.parse::<u64>()
        .ok()?
        .checked_mul(1_000_000)?
        .checked_add(frac.parse::<u64>().ok()?)
}

fn parse_event(body: &str) -> Option<Event> {
    let (word, rest) = body.split_at(body.find(' ').unwrap_or(body.len()));
    let rest = rest.trim();
    Some(match word {
        "flush" => Event::Flush,
        "timeout" => Event::Timeout,
        "disconnect" => Event::Disconnect(rest.to_string()),
        "reconnect" => Event::Reconnect,
        "reconnect-failed" => Event::ReconnectFailed(rest.to_string()),
        "note" => Event::Note(rest.to_string()),
        "capture" => {
            let mut parts = rest.split_whitespace();
            let index = parts.next()?.parse().ok()?;
            let marker = parts.next().map(str::to_string);
            let nums: Vec<f64> = parts.map(|p| p.parse().ok()).collect::<Option<_>>()?;
            let target_mm = match nums.as_slice() {
                [] => None,
                [x, y, z] => Some([*x, *y, *z]),
                _ => return None,
            };
            Event::Capture {
                index,
                marker,
                target_mm,
            }
        }
        _ => return None,
    })
}

/// A transport decorator that logs every read, write and event of `inner` to `out`.
/// Its clock is the time of the last logged line, rounded to the log's microseconds, so a
/// replay sees the same times as the live host did.
pub struct Recorder<T: Transport, W: Write> {
    inner: T,
    out: W,
    start: Duration,
    last_us: u64,
    write_error: Option<std::io::Error>,
}

impl<T: Transport, W: Write> Recorder<T, W> {
    /// Starts a log on `out` with `# key: value` headers.
    pub fn new(inner: T, mut out: W, headers: &[(&str, String)]) -> std::io::Result<Self> {
        writeln!(out, "{MAGIC}")?;
        for (k, v) in headers {
            writeln!(out, "# {k}: {v}")?;
        }
        let start = inner.now();
        Ok(Self {
            inner,
            out,
            start,
            last_us: 0,
            write_error: None,
        })
    }

    fn log(&mut self, entry: &Entry) {
        let us = self.inner.now().saturating_sub(self.start).as_micros() as u64;
        self.last_us = us.max(self.last_us);
        if self.write_error.is_none() {
            let line = format_line(self.last_us, entry);
            if let Err(e) = writeln!(self.out, "{line}") {
                self.write_error = Some(e);
            }
        }
    }

    /// Flushes the log and returns the inner transport and writer; reports a failed write.
    pub fn finish(mut self) -> std::io::Result<(T, W)> {
        if let Some(e) = self.write_error.take() {
            return Err(e);
        }
        self.out.flush()?;
        Ok((self.inner, self.out))
    }

    /// The wrapped transport.
    pub fn inner_mut(&mut self) -> &mut T {
        &mut self.inner
    }
}

impl<T: Transport, W: Write> Transport for Recorder<T, W> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let r = self.inner.write_all(bytes);
        match &r {
            Ok(()) => self.log(&Entry::Tx(bytes.to_vec())),
            Err(TransportError::Disconnected { reason, .. }) => {
                self.log(&Entry::Event(Event::Disconnect(reason.clone())))
            }
            Err(_) => {}
        }
        r
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let r = self.inner.read(buf, timeout);
        match &r {
            Ok(n) => self.log(&Entry::Rx(buf[..*n].to_vec())),
            Err(TransportError::Disconnected { reason, .. }) => {
                self.log(&Entry::Event(Event::Disconnect(reason.clone())))
            }
            Err(_) => {}
        }
        r
    }

    fn flush_input(&mut self) -> Result<(), TransportError> {
        let r = self.inner.flush_input();
        if let Err(TransportError::Disconnected { reason, .. }) = &r {
            self.log(&Entry::Event(Event::Disconnect(reason.clone())));
        }
        r
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        self.inner.reconnect()
    }

    fn pause(&mut self, d: Duration) {
        self.inner.pause(d)
    }

    fn now(&self) -> Duration {
        Duration::from_micros(self.last_us)
    }

    fn event(&mut self, event: &Event) {
        if !matches!(event, Event::Timeout) {
            self.log(&Entry::Event(event.clone()));
        }
    }

    fn name(&self) -> String {
        self.inner.name()
    }
}

/// Plays a log back as a transport: reads return the recorded `<` chunks one per call,
/// writes must match the recorded `>` bytes, and disconnects and reconnects happen where
/// they were recorded. Its clock is the time of the last line consumed.
pub struct ReplayTransport {
    log: SessionLog,
    next: usize,
    /// Bytes of the current `>` line already matched.
    tx_pos: usize,
    now_us: u64,
    name: String,
}

impl ReplayTransport {
    /// A transport over a parsed log; `name` appears in messages (the file name).
    pub fn new(log: SessionLog, name: &str) -> Self {
        Self {
            log,
            next: 0,
            tx_pos: 0,
            now_us: 0,
            name: name.to_string(),
        }
    }

    fn skip_info(&mut self) {
        while let Some(l) = self.log.lines.get(self.next) {
            match &l.entry {
                Entry::Event(Event::Timeout | Event::Capture { .. } | Event::Note(_)) => {
                    self.now_us = l.t_us;
                    self.next += 1;
                }
                _ => break,
            }
        }
    }

    fn take_disconnect(&mut self) -> Option<TransportError> {
        self.skip_info();
        let l = self.log.lines.get(self.next)?;
        if let Entry::Event(Event::Disconnect(reason)) = &l.entry {
            let err = TransportError::Disconnected {
                port: self.name.clone(),
                reason: reason.clone(),
            };
            self.now_us = l.t_us;
            self.next += 1;
            return Some(err);
        }
        None
    }

    /// True when every recorded line has been served.
    pub fn at_end(&self) -> bool {
        self.next >= self.log.lines.len()
    }

    /// True while the log holds more of the session: the next thing the host sends is not
    /// the final END_SESSION.
    pub fn session_continues(&self) -> bool {
        let mut i = self.next;
        while let Some(l) = self.log.lines.get(i) {
            match &l.entry {
                Entry::Tx(b) => return !(b.as_slice() == [0xC5] && self.tx_pos == 0),
                Entry::Event(Event::Disconnect(_)) => return true,
                _ => i += 1,
            }
        }
        false
    }
}

impl Transport for ReplayTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if self.tx_pos == 0
            && let Some(e) = self.take_disconnect()
        {
            return Err(e);
        }
        let mut rest = bytes;
        while !rest.is_empty() {
            self.skip_info();
            let Some(l) = self.log.lines.get(self.next) else {
                return Err(TransportError::EndOfLog);
            };
            let Entry::Tx(rec) = &l.entry else {
                return Err(TransportError::ReplayMismatch {
                    line: l.line,
                    expected: format_line(l.t_us, &l.entry),
                    got: hex(bytes),
                });
            };
            let avail = &rec[self.tx_pos..];
            let n = avail.len().min(rest.len());
            if avail[..n] != rest[..n] {
                return Err(TransportError::ReplayMismatch {
                    line: l.line,
                    expected: hex(rec),
                    got: hex(bytes),
                });
            }
            self.now_us = l.t_us;
            rest = &rest[n..];
            self.tx_pos += n;
            if self.tx_pos == rec.len() {
                self.tx_pos = 0;
                self.next += 1;
            }
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], _timeout: Duration) -> Result<usize, TransportError> {
        if let Some(e) = self.take_disconnect() {
            return Err(e);
        }
        let Some(l) = self.log.lines.get_mut(self.next) else {
            return Err(TransportError::EndOfLog);
        };
        let Entry::Rx(bytes) = &mut l.entry else {
            return Err(TransportError::Timeout);
        };
        let n = bytes.len().min(buf.len());
        buf[..n].copy_from_slice(&bytes[..n]);
        bytes.drain(..n);
        self.now_us = l.t_us;
        if bytes.is_empty() {
            self.next += 1;
        }
        Ok(n)
    }

    fn flush_input(&mut self) -> Result<(), TransportError> {
        self.skip_info();
        if let Some(LogLine {
            entry: Entry::Event(Event::Flush),
            t_us,
            ..
        }) = self.log.lines.get(self.next)
        {
            self.now_us = *t_us;
            self.next += 1;
        }
        // A disconnect logged here failed the flush, or the write right after it; the host
        // handles both the same way (the error ends the operation and it reconnects).
        match self.take_disconnect() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        self.skip_info();
        let Some(l) = self.log.lines.get(self.next) else {
            return Err(TransportError::EndOfLog);
        };
        self.now_us = l.t_us;
        match &l.entry {
            Entry::Event(Event::ReconnectFailed(why)) => {
                let why = why.clone();
                self.next += 1;
                Err(TransportError::Open {
                    port: self.name.clone(),
                    reason: why,
                })
            }
            Entry::Event(Event::Reconnect) => {
                self.next += 1;
                Ok(())
            }
            _ => Ok(()),
        }
    }

    fn pause(&mut self, _d: Duration) {}

    fn now(&self) -> Duration {
        Duration::from_micros(self.now_us)
    }

    fn event(&mut self, _event: &Event) {}

    fn name(&self) -> String {
        self.name.clone()
    }
}

/// One replayed point, as `canter replay --json` prints it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayPoint {
    /// Capture index.
    pub index: usize,
    /// Seconds since the session started.
    pub t_s: f64,
    /// Tip, base frame, millimetres.
    pub tip_mm: [f64; 3],
    /// Marker id recorded with the capture, if any.
    pub marker: Option<String>,
}

/// The result of a replay: `{"device": …, "points": […]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// What the arm reported at sign-on.
    pub device: DeviceInfo,
    /// Points captured, in order.
    pub points: Vec<ReplayPoint>,
}

/// Runs a log through a [`Host`] (sign-on, identity, polling, reconnects) exactly as live,
/// and returns the points it captures, labelled with the markers the log recorded. The tip
/// is the one named in the log's `tip` header (point unless it says ball).
pub fn replay(log: SessionLog, name: &str) -> Result<Replay, LogError> {
    let captures = log.captures();
    let tip = match log.header("tip") {
        Some("ball") => Tip::Ball,
        _ => Tip::Point,
    };
    let opts = HostOptions {
        tip,
        reconnect_for: None,
        ..HostOptions::default()
    };
    let mut host = Host::new(ReplayTransport::new(log, name), opts);
    let device = host.connect()?.clone();
    let mut cut_short = false;
    while host.transport().session_continues() {
        if let Err(e) = host.poll() {
            // A log cut off mid-exchange (the program was killed): keep what it holds.
            if host.transport().at_end() {
                cut_short = true;
                break;
            }
            return Err(e.into());
        }
    }
    let points: Vec<ReplayPoint> = host
        .points()
        .iter()
        .map(|p| ReplayPoint {
            index: p.index,
            t_s: p.t_s,
            tip_mm: p.tip_mm,
            marker: captures.get(p.index).and_then(|c| c.1.clone()),
        })
        .collect();
    if points.len() != captures.len() {
        return Err(LogError::CaptureCount {
            recorded: captures.len(),
            replayed: points.len(),
        });
    }
    if !cut_short {
        host.close()?;
    }
    Ok(Replay { device, points })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the `parsers` fuzz target: a time of 20 digits overflowed its microseconds.
    #[test]
    fn a_time_past_u64_microseconds_is_a_bad_line_not_an_overflow() {
        assert_eq!(parse_time("18446744073709.551615"), Some(u64::MAX));
        assert_eq!(parse_time("18446744073710.000000"), None);
        assert_eq!(parse_time("00000000000175997313204357402.311669"), None);
    }

    #[test]
    fn lines_round_trip() {
        let entries = [
            Entry::Tx(vec![0xC5, b'I', b'M', b'M', b'C']),
            Entry::Rx(b"MSCR\0".to_vec()),
            Entry::Event(Event::Capture {
                index: 3,
                marker: Some("withers".into()),
                target_mm: Some([1.0, -2.5, 3.25]),
            }),
            Entry::Event(Event::Disconnect("Broken pipe".into())),
            Entry::Event(Event::Flush),
        ];
        let mut text = format!("{MAGIC}\n# port: /dev/null\n");
        for (i, e) in entries.iter().enumerate() {
            text += &format_line(1_000_000 * i as u64 + 7, e);
            text.push('\n');
        }
        let log = SessionLog::parse(&text).unwrap();
        assert_eq!(log.header("port"), Some("/dev/null"));
        let got: Vec<Entry> = log.lines.iter().map(|l| l.entry.clone()).collect();
        assert_eq!(got, entries);
        assert_eq!(log.lines[2].t_us, 2_000_007);
    }

    #[test]
    fn a_log_cut_off_by_a_crash_replays_the_points_it_holds() {
        let text = include_str!("../../protocols/sessions/draft-1to9.log");
        let lines: Vec<&str> = text.lines().collect();
        let cut = lines[..lines.len() / 2].join("\n") + "\n";
        let full = replay(SessionLog::parse(text).unwrap(), "full").unwrap();
        let half = replay(SessionLog::parse(&cut).unwrap(), "cut").unwrap();
        assert!(!half.points.is_empty() && half.points.len() < full.points.len());
        assert_eq!(half.points[..], full.points[..half.points.len()]);
    }

    #[test]
    fn errors_name_the_line() {
        let text = format!("{MAGIC}\n   0.000001 > C5\n   0.000002 ? 00\n");
        match SessionLog::parse(&text) {
            Err(LogError::Syntax { line: 3, .. }) => {}
            other => panic!("{other:?}"),
        }
        let text = format!("{MAGIC}\n   0.000001 > C5 XYZ\n");
        assert!(matches!(
            SessionLog::parse(&text),
            Err(LogError::Syntax { line: 2, .. })
        ));
        assert!(matches!(SessionLog::parse("hello"), Err(LogError::NotALog)));
    }
}
