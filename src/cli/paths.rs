//! Default locations of the bundled canonical horse, and writing files safely.

use anyhow::Context;
use std::path::{Path, PathBuf};

/// `rel` under the current directory if it exists there, else under the source tree the
/// binary was built from (so `cargo run` works from any directory of a checkout).
pub fn bundled(rel: &str) -> PathBuf {
    let here = PathBuf::from(rel);
    if here.exists() {
        return here;
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    if built.exists() { built } else { here }
}

/// The canonical model to load: `given`, else the bundled canonical/horse.glb.
pub fn canonical_model(given: Option<&Path>) -> PathBuf {
    given.map_or_else(|| bundled("canonical/horse.glb"), Path::to_path_buf)
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename,
/// so a failure never leaves a half-written file or destroys the previous one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| {
        let _ = std::fs::remove_file(&tmp);
        format!("cannot replace {}", path.display())
    })
}

/// Reads a canter model file.
pub fn load_model(path: &Path) -> anyhow::Result<crate::model::Canonical> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    crate::glb::read(&bytes).with_context(|| format!("cannot load {}", path.display()))
}
