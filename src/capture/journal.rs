//! The session journal: an append-only file of JSON lines, one event each, flushed to disk
//! (fsync) before the screen shows the event as done. A session is the fold of its
//! journal, so `canter capture --session DIR` after a crash or a SIGKILL resumes exactly
//! where it stopped.

use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// One journaled event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Entry {
    /// The session began: what it walks and from which source.
    Start {
        /// `markers` or `tape`.
        mode: String,
        /// The source, as the command line gave it.
        source: String,
    },
    /// A marker captured: the point in the first base's frame, millimetres, and as the
    /// arm reported it from base `base`.
    Capture {
        /// Marker id.
        id: String,
        /// Millimetres, first base frame.
        point_mm: [f64; 3],
        /// Millimetres, as read from the arm at base `base`.
        raw_mm: [f64; 3],
        /// Base position index (0 = first).
        base: usize,
    },
    /// A tape measurement entered.
    Measurement {
        /// Measurement id.
        id: String,
        /// Metres.
        value_m: f64,
        /// As typed.
        text: String,
    },
    /// An entry skipped.
    Skip {
        /// Its id.
        id: String,
    },
    /// An entry cleared to be taken again.
    Retake {
        /// Its id.
        id: String,
    },
    /// During re-basing: an already-captured marker touched again from the new base.
    RebasePoint {
        /// Marker id.
        id: String,
        /// Millimetres, as read from the arm at the new base.
        raw_mm: [f64; 3],
    },
    /// Re-basing accepted: later points are mapped by this rigid transform (row-major 3×4,
    /// new base to first base, millimetres) fitted with this r.m.s.
    Rebase {
        /// New base index.
        base: usize,
        /// Rotation and translation, rows of [R | t].
        transform: [[f64; 4]; 3],
        /// Fit r.m.s., millimetres.
        rms_mm: f64,
        /// The markers it was fitted on.
        markers: Vec<String>,
    },
    /// Re-basing begun (the arm is about to move): `next` is the marker to take once the
    /// new base is fitted, and the one a cancel returns to.
    RebaseStart {
        /// Marker id.
        next: String,
    },
    /// During re-basing: a re-touch dropped from the fit (a bad touch, or a marker whose
    /// first capture was wrong).
    RebaseDrop {
        /// Marker id.
        id: String,
    },
    /// Re-basing abandoned.
    RebaseCancelled,
    /// A capture was far from where the others put it (shown as `CHECK`).
    Check {
        /// Marker id.
        id: String,
        /// Distance from the prediction, millimetres.
        distance_mm: f64,
        /// The limit it exceeded, millimetres.
        limit_mm: f64,
    },
    /// A capture that failed its check kept as it is: the operator has looked and it is
    /// where it should be, so it predicts its neighbours again.
    Keep {
        /// Marker id.
        id: String,
    },
    /// The session's outputs were written.
    Finish,
}

/// Why the journal cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JournalError {
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The journal file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
    /// Another `canter capture` holds the session open.
    #[error(
        "{dir} is open in another canter capture{}; finish or quit that one first (a session is taken by one capture at a time)",
        match pid { Some(p) => format!(" (pid {p})"), None => String::new() }
    )]
    Busy {
        /// The session directory.
        dir: PathBuf,
        /// The holder's process id, as it wrote it.
        pid: Option<u32>,
    },
}

/// Where a session's entries go before they count: the journal on disk, or a list in
/// memory for a session that is driven without one (tests, examples).
pub trait Record {
    /// Makes `entry` durable; the session applies it only after this returns `Ok`.
    fn append(&mut self, entry: &Entry) -> Result<(), JournalError>;
}

impl Record for Journal {
    fn append(&mut self, entry: &Entry) -> Result<(), JournalError> {
        Journal::append(self, entry)
    }
}

impl Record for Vec<Entry> {
    fn append(&mut self, entry: &Entry) -> Result<(), JournalError> {
        self.push(entry.clone());
        Ok(())
    }
}

/// One line of a journal as read back: where it starts, its text, and its entry or why it
/// is not one.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    /// 1-based line number.
    pub number: usize,
    /// Byte offset of the line in the file.
    pub offset: usize,
    /// The line as written, end of line included.
    pub raw: String,
    /// The entry, or the parser's complaint.
    pub entry: Result<Entry, String>,
}

/// Reads a journal's text into lines. Blank lines are left out; a last line cut short by a
/// crash mid-write (no end of line, not an entry) is left out too, and so is everything
/// after it. Never fails: a line that is not an entry says why in [`Line::entry`].
pub fn parse(text: &str) -> Vec<Line> {
    let mut lines = Vec::new();
    let mut offset = 0;
    let total = text.split_inclusive('\n').count();
    for (k, raw) in text.split_inclusive('\n').enumerate() {
        let at = offset;
        offset += raw.len();
        let line = raw.trim_end_matches(['\n', '\r']);
        if line.trim().is_empty() {
            continue;
        }
        let entry = serde_json::from_str::<Entry>(line).map_err(|e| e.to_string());
        if entry.is_err() && k + 1 == total && !raw.ends_with('\n') {
            break;
        }
        lines.push(Line {
            number: k + 1,
            offset: at,
            raw: raw.to_string(),
            entry,
        });
    }
    lines
}

/// The end of the journal's usable text: after the last line [`parse`] kept.
fn kept_len(lines: &[Line]) -> usize {
    lines.last().map_or(0, |l| l.offset + l.raw.len())
}

/// An open journal, locked for the life of the value: one capture per session.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
}

/// The journal file in a session directory.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join("journal.jsonl")
}

/// The file in which the holder of a session's lock writes its process id.
fn pid_path(dir: &Path) -> PathBuf {
    dir.join("capture.pid")
}

impl Journal {
    /// Opens (creating) the journal of session directory `dir`, takes its lock, and reads
    /// its lines (see [`parse`]). A torn last line is trimmed from the file. The lock is
    /// the operating system's (released when the process ends, kill -9 included), so a
    /// lock left by a crash is taken over; `capture.pid` names the holder.
    ///
    /// # Errors
    /// [`JournalError::Busy`] while another process holds the session, else
    /// [`JournalError::Io`].
    pub fn open(dir: &Path) -> Result<(Journal, Vec<Line>), JournalError> {
        let path = path_in(dir);
        let io = |source| JournalError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let pid = std::fs::read_to_string(pid_path(dir))
                    .ok()
                    .and_then(|t| t.trim().parse().ok());
                return Err(JournalError::Busy {
                    dir: dir.to_path_buf(),
                    pid,
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        std::fs::write(pid_path(dir), format!("{}\n", std::process::id())).map_err(io)?;
        let bytes = crate::bounded::read_from(&mut file, crate::bounded::JOURNAL).map_err(io)?;
        let text = crate::bounded::utf8(bytes).map_err(io)?;
        let lines = parse(&text);
        if kept_len(&lines) < text.len() {
            file.set_len(kept_len(&lines) as u64).map_err(io)?;
        }
        Ok((Journal { path, file }, lines))
    }

    /// Moves `tail` (the last lines read, from the first one resume could not use) out of
    /// the journal into a side file beside it, `journal.set-aside-N.jsonl`, and returns that
    /// file's path. Nothing is lost: the side file is on disk before the journal is cut.
    ///
    /// # Errors
    /// [`JournalError::Io`] when either file cannot be written; the journal is then untouched.
    pub fn set_aside(&mut self, tail: &[Line]) -> Result<PathBuf, JournalError> {
        let Some(first) = tail.first() else {
            return Ok(self.path.clone());
        };
        let dir = self.path.parent().unwrap_or(Path::new("."));
        let side = (1..)
            .map(|n| dir.join(format!("journal.set-aside-{n}.jsonl")))
            .find(|p| !p.exists())
            .unwrap_or_else(|| dir.join("journal.set-aside.jsonl"));
        let io = |source| JournalError::Io {
            path: side.clone(),
            source,
        };
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&side)
            .map_err(io)?;
        for l in tail {
            f.write_all(l.raw.as_bytes()).map_err(io)?;
        }
        f.sync_all().map_err(io)?;
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.set_len(first.offset as u64).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        Ok(side)
    }

    /// Appends `entry` and flushes it to disk before returning.
    pub fn append(&mut self, entry: &Entry) -> Result<(), JournalError> {
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        let mut line = serde_json::to_string(entry).map_err(|e| JournalError::Io {
            path: self.path.clone(),
            source: std::io::Error::other(e),
        })?;
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        Ok(())
    }

    /// The journal file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(lines: &[Line]) -> Vec<Entry> {
        lines.iter().map(|l| l.entry.clone().unwrap()).collect()
    }

    #[test]
    fn entries_survive_reopening_and_a_torn_last_line_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let (mut j, e) = Journal::open(dir.path()).unwrap();
        assert!(e.is_empty());
        let a = Entry::Start {
            mode: "markers".into(),
            source: "typed".into(),
        };
        let b = Entry::Capture {
            id: "muzzle".into(),
            point_mm: [1.0, 2.0, 3.0],
            raw_mm: [1.0, 2.0, 3.0],
            base: 0,
        };
        j.append(&a).unwrap();
        j.append(&b).unwrap();
        drop(j);
        // A crash in the middle of the next write.
        let p = path_in(dir.path());
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"event\":\"skip\",\"id\":\"nas").unwrap();
        drop(f);
        let (mut j, e) = Journal::open(dir.path()).unwrap();
        assert_eq!(entries(&e), vec![a.clone(), b.clone()]);
        j.append(&Entry::Skip {
            id: "nasion".into(),
        })
        .unwrap();
        drop(j);
        let (_, e) = Journal::open(dir.path()).unwrap();
        assert_eq!(e.len(), 3);
    }

    #[test]
    fn a_bad_line_in_the_middle_is_kept_with_its_complaint_and_can_be_set_aside() {
        let dir = tempfile::tempdir().unwrap();
        let p = path_in(dir.path());
        let text = "{\"event\":\"finish\"}\ngarbage\n{\"event\":\"finish\"}\n";
        std::fs::write(&p, text).unwrap();
        let (mut j, lines) = Journal::open(dir.path()).unwrap();
        assert_eq!(lines.len(), 3);
        assert_eq!((lines[1].number, lines[1].offset), (2, 19));
        assert!(lines[1].entry.is_err());
        let side = j.set_aside(&lines[1..]).unwrap();
        assert_eq!(side, dir.path().join("journal.set-aside-1.jsonl"));
        assert_eq!(
            std::fs::read_to_string(&side).unwrap(),
            "garbage\n{\"event\":\"finish\"}\n"
        );
        j.append(&Entry::Finish).unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "{\"event\":\"finish\"}\n{\"event\":\"finish\"}\n"
        );
    }

    #[test]
    fn a_second_open_of_a_session_is_refused_naming_the_holder() {
        let dir = tempfile::tempdir().unwrap();
        let (j, _) = Journal::open(dir.path()).unwrap();
        match Journal::open(dir.path()) {
            Err(JournalError::Busy { pid: Some(p), .. }) => assert_eq!(p, std::process::id()),
            other => panic!("{other:?}"),
        }
        drop(j);
        assert!(Journal::open(dir.path()).is_ok());
    }

    proptest::proptest! {
        #[test]
        fn parse_never_panics_and_offsets_point_at_their_lines(text in "(\\PC{0,30}\n?){0,8}") {
            for l in parse(&text) {
                proptest::prop_assert_eq!(&text[l.offset..l.offset + l.raw.len()], l.raw.as_str());
            }
        }
    }
}
