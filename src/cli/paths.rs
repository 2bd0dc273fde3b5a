//! Where the canonical horse and its spec come from, and writing files safely.

use anyhow::Context;
use std::path::{Path, PathBuf};

/// Where a command's canonical model (or spec) comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// A file (or spec directory) on disk: given, or canonical/horse.glb in the current
    /// directory (a checkout, where it may be newer than the binary).
    File(PathBuf),
    /// The one built into the binary ([`crate::bundled`]).
    BuiltIn,
}

impl Source {
    /// How to name it to the user.
    pub fn describe(&self) -> String {
        match self {
            Source::File(p) => p.display().to_string(),
            Source::BuiltIn => "the built-in horse".into(),
        }
    }

    /// The model, loaded.
    pub fn load_model(&self) -> anyhow::Result<crate::model::Canonical> {
        match self {
            Source::File(p) => load_model(p),
            Source::BuiltIn => {
                crate::bundled::canonical().context("cannot load the built-in canonical horse")
            }
        }
    }

    /// The spec, loaded.
    pub fn load_spec(&self) -> anyhow::Result<crate::spec::Spec> {
        Ok(match self {
            Source::File(p) => crate::spec::Spec::load(p)?,
            Source::BuiltIn => crate::bundled::spec()?,
        })
    }
}

fn here_or_built_in(given: Option<&Path>, rel: &str) -> Source {
    match given {
        Some(p) => Source::File(p.to_path_buf()),
        None if Path::new(rel).exists() => Source::File(PathBuf::from(rel)),
        None => Source::BuiltIn,
    }
}

/// The canonical model to load: `given`, else canonical/horse.glb here, else the built-in.
pub fn canonical_model(given: Option<&Path>) -> Source {
    here_or_built_in(given, "canonical/horse.glb")
}

/// The spec to load: `given`, else canonical/horse/ here, else the built-in.
pub fn canonical_spec(given: Option<&Path>) -> Source {
    here_or_built_in(given, "canonical/horse")
}

/// Writes one output file whole or not at all ([`crate::output::write_file`]), telling the
/// user on standard error when a link was followed. `-` is refused: this command's output
/// is a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_set(&[(path, bytes)])
}

/// Writes a command's files as one set ([`crate::output::OutputSet`]): all of them, or on
/// a failure none, the previous ones left as they were.
pub fn write_set(files: &[(&Path, &[u8])]) -> anyhow::Result<()> {
    let mut set = crate::output::OutputSet::new();
    for (path, bytes) in files {
        refuse_stdout(path)?;
        set.stage(path, bytes)?;
    }
    for note in set.commit()?.notes {
        eprintln!("note: {note}");
    }
    Ok(())
}

/// An error for `-` where a command writes files, not a stream.
pub fn refuse_stdout(path: &Path) -> anyhow::Result<()> {
    anyhow::ensure!(
        !path.starts_with("-"),
        "`-` (standard output) cannot take this command's output: give a file or folder name"
    );
    Ok(())
}

/// Reads a canter model file.
pub fn load_model(path: &Path) -> anyhow::Result<crate::model::Canonical> {
    let bytes = crate::bounded::read(path, crate::bounded::MODEL)
        .with_context(|| format!("cannot read {}", path.display()))?;
    crate::glb::read(&bytes).with_context(|| format!("cannot load {}", path.display()))
}
