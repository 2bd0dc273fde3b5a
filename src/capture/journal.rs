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
    /// A line is not a journal entry (a truncated last line is tolerated: see
    /// [`Journal::open`]).
    #[error("{path}:{line}: not a journal entry: {message}")]
    Corrupt {
        /// The journal file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The parser's complaint.
        message: String,
    },
}

/// An open journal.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
}

/// The journal file in a session directory.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join("journal.jsonl")
}

impl Journal {
    /// Opens (creating) the journal of session directory `dir` and reads its entries. A
    /// last line cut short by a crash mid-write is dropped (and trimmed from the file);
    /// any other bad line is an error.
    pub fn open(dir: &Path) -> Result<(Journal, Vec<Entry>), JournalError> {
        let path = path_in(dir);
        let io = |source| JournalError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let text = match crate::bounded::read_text(&path, crate::bounded::JOURNAL) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(io(e)),
        };
        let mut entries = Vec::new();
        let mut good_len = 0usize;
        let lines: Vec<&str> = text.split_inclusive('\n').collect();
        for (k, raw) in lines.iter().enumerate() {
            let line = raw.trim_end_matches(['\n', '\r']);
            if line.trim().is_empty() {
                good_len += raw.len();
                continue;
            }
            match serde_json::from_str::<Entry>(line) {
                Ok(e) => {
                    entries.push(e);
                    good_len += raw.len();
                }
                Err(_) if k + 1 == lines.len() && !raw.ends_with('\n') => break,
                Err(e) => {
                    return Err(JournalError::Corrupt {
                        path: path.clone(),
                        line: k + 1,
                        message: e.to_string(),
                    });
                }
            }
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io)?;
        if good_len < text.len() {
            file.set_len(good_len as u64).map_err(io)?;
        }
        Ok((Journal { path, file }, entries))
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
        assert_eq!(e, vec![a.clone(), b.clone()]);
        j.append(&Entry::Skip {
            id: "nasion".into(),
        })
        .unwrap();
        let (_, e) = Journal::open(dir.path()).unwrap();
        assert_eq!(e.len(), 3);
        // A bad line in the middle is an error that names it.
        std::fs::write(
            &p,
            "{\"event\":\"finish\"}\ngarbage\n{\"event\":\"finish\"}\n",
        )
        .unwrap();
        match Journal::open(dir.path()) {
            Err(JournalError::Corrupt { line: 2, .. }) => {}
            other => panic!("{other:?}"),
        }
    }
}
