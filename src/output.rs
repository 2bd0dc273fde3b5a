//! Writing a command's outputs as one set: every file is written beside its target first,
//! then all are swapped in, so a failure (a full disk, a file that cannot be replaced)
//! leaves the previous set as it was and no temporary file behind. Only regular files are
//! replaced; a symbolic link is followed and the note says so.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an output set could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OutputError {
    /// The target exists and is not a regular file (a folder, a device, a FIFO, a socket).
    #[error(
        "{path} is {kind}, not a file: canter replaces only regular files; choose another name"
    )]
    NotAFile {
        /// The target.
        path: PathBuf,
        /// What it is.
        kind: &'static str,
    },
    /// Writing, syncing or renaming failed; nothing of the set was kept.
    #[error("cannot {action} {path}: {source}; the previous files are unchanged")]
    Io {
        /// What was being done: `create`, `write`, `replace`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}

/// One file staged: where it goes and the temporary file that holds it.
#[derive(Debug)]
struct Staged {
    target: PathBuf,
    temp: PathBuf,
}

/// A set of files to be written together ([`OutputSet::stage`] each, then
/// [`OutputSet::commit`]). Dropped uncommitted, it removes what it staged.
#[derive(Debug, Default)]
pub struct OutputSet {
    staged: Vec<Staged>,
    notes: Vec<String>,
}

/// What a committed set wrote.
#[derive(Debug, Default)]
pub struct Written {
    /// The files, as their targets were named.
    pub files: Vec<PathBuf>,
    /// Things the user should know: a link followed.
    pub notes: Vec<String>,
}

fn kind_of(t: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if t.is_dir() {
        "a folder"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// The file that writing `target` replaces: `target`, or what its link points to.
fn resolve(target: &Path, notes: &mut Vec<String>) -> Result<PathBuf, OutputError> {
    let mut path = target.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&path) {
            Err(_) => return Ok(path),
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&path).map_err(|source| OutputError::Io {
                    action: "read the link",
                    path: path.clone(),
                    source,
                })?;
                path = match path.parent() {
                    Some(dir) => dir.join(to),
                    None => to,
                };
            }
            Ok(m) if m.is_file() => break,
            Ok(m) => {
                return Err(OutputError::NotAFile {
                    path,
                    kind: kind_of(m.file_type()),
                });
            }
        }
    }
    if path != target {
        notes.push(format!(
            "{} is a link: wrote the file it points to, {}",
            target.display(),
            path.display()
        ));
    }
    Ok(path)
}

/// `.NAME.TAG-PID` beside `path`.
fn beside(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{tag}-{}", std::process::id()))
}

impl OutputSet {
    /// An empty set.
    pub fn new() -> OutputSet {
        OutputSet::default()
    }

    /// Writes `bytes` to a temporary file beside `target` and syncs it; `target` itself is
    /// not touched until [`OutputSet::commit`]. Creates the target's folder.
    ///
    /// # Errors
    /// [`OutputError::NotAFile`] when `target` is not a regular file (after links),
    /// [`OutputError::Io`] when writing fails (the temporary file is removed).
    pub fn stage(&mut self, target: &Path, bytes: &[u8]) -> Result<(), OutputError> {
        let target = resolve(target, &mut self.notes)?;
        if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
                action: "create",
                path: dir.to_path_buf(),
                source,
            })?;
        }
        let temp = beside(&target, &format!("tmp{}", self.staged.len()));
        let written = std::fs::File::create(&temp).and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        });
        if let Err(source) = written {
            let _ = std::fs::remove_file(&temp);
            return Err(OutputError::Io {
                action: "write",
                path: target,
                source,
            });
        }
        self.staged.push(Staged { target, temp });
        Ok(())
    }

    /// Swaps every staged file in. On a failure the files already swapped are put back
    /// (the previous ones restored, new ones removed) and every temporary file removed.
    ///
    /// # Errors
    /// [`OutputError::Io`] naming the file that could not be replaced.
    pub fn commit(mut self) -> Result<Written, OutputError> {
        let staged = std::mem::take(&mut self.staged);
        // (target, its previous file moved aside, if any) for each file swapped in so far.
        let mut done: Vec<(&Path, Option<PathBuf>)> = Vec::new();
        let mut failure = None;
        for s in &staged {
            let backup = s.target.exists().then(|| beside(&s.target, "old"));
            if let Some(b) = &backup
                && let Err(source) = std::fs::rename(&s.target, b)
            {
                failure = Some((s.target.clone(), source));
                break;
            }
            if let Err(source) = std::fs::rename(&s.temp, &s.target) {
                if let Some(b) = &backup {
                    let _ = std::fs::rename(b, &s.target);
                }
                failure = Some((s.target.clone(), source));
                break;
            }
            done.push((&s.target, backup));
        }
        if let Some((path, source)) = failure {
            for (target, backup) in done.into_iter().rev() {
                match backup {
                    Some(b) => {
                        let _ = std::fs::rename(b, target);
                    }
                    None => {
                        let _ = std::fs::remove_file(target);
                    }
                }
            }
            for s in &staged {
                let _ = std::fs::remove_file(&s.temp);
            }
            return Err(OutputError::Io {
                action: "replace",
                path,
                source,
            });
        }
        for (_, backup) in done {
            if let Some(b) = backup {
                let _ = std::fs::remove_file(b);
            }
        }
        Ok(Written {
            files: staged.into_iter().map(|s| s.target).collect(),
            notes: std::mem::take(&mut self.notes),
        })
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        for s in &self.staged {
            let _ = std::fs::remove_file(&s.temp);
        }
    }
}

/// Writes one file as a set of one (see [`OutputSet`]).
///
/// # Errors
/// As [`OutputSet::stage`] and [`OutputSet::commit`].
pub fn write_file(target: &Path, bytes: &[u8]) -> Result<Written, OutputError> {
    let mut set = OutputSet::new();
    set.stage(target, bytes)?;
    set.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_set_replaces_all_or_nothing() {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("a.txt"), d.path().join("b.txt"));
        let mut s = OutputSet::new();
        s.stage(&a, b"a1").unwrap();
        s.stage(&b, b"b1").unwrap();
        s.commit().unwrap();
        assert_eq!(names(d.path()), ["a.txt", "b.txt"]);
        // The second target turns into a folder: refused before anything is replaced.
        std::fs::remove_file(&b).unwrap();
        std::fs::create_dir(&b).unwrap();
        let mut s = OutputSet::new();
        s.stage(&a, b"a2").unwrap();
        let e = s.stage(&b, b"b2").unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
        drop(s);
        assert_eq!(std::fs::read(&a).unwrap(), b"a1");
        assert_eq!(names(d.path()), ["a.txt", "b.txt"]);
    }

    #[test]
    fn a_failed_swap_puts_back_what_it_replaced() {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("a.txt"), d.path().join("sub/b.txt"));
        write_file(&a, b"a1").unwrap();
        let mut s = OutputSet::new();
        s.stage(&a, b"a2").unwrap();
        s.stage(&b, b"b2").unwrap();
        // The second's folder goes away between staging and the swap.
        std::fs::remove_dir_all(d.path().join("sub")).unwrap();
        let e = s.commit().unwrap_err();
        assert!(e.to_string().contains("b.txt"), "{e}");
        assert_eq!(std::fs::read(&a).unwrap(), b"a1");
        assert_eq!(names(d.path()), ["a.txt"]);
    }

    #[test]
    fn devices_are_refused_and_links_followed() {
        let e = write_file(Path::new("/dev/null"), b"x").unwrap_err();
        assert!(e.to_string().contains("is a device"), "{e}");
        let d = tempfile::tempdir().unwrap();
        let real = d.path().join("real.txt");
        std::fs::write(&real, b"old").unwrap();
        let link = d.path().join("link.txt");
        std::os::unix::fs::symlink("real.txt", &link).unwrap();
        let w = write_file(&link, b"new").unwrap();
        assert!(w.notes[0].contains("is a link"), "{:?}", w.notes);
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }
}
