//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the `canter` binary with `args` in `dir`.
pub fn canter(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_canter"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run canter")
}

/// Stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh temporary directory.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

/// Synthesises a pony (`seed`) in `dir/target` and morphs the bundled canonical to its
/// markers in `dir/m`; returns the morphed model's path.
pub fn morphed_pony(dir: &Path, seed: u32) -> PathBuf {
    let seed = seed.to_string();
    let o = canter(
        dir,
        &[
            "synth", "--preset", "pony", "--seed", &seed, "--out", "target",
        ],
    );
    assert!(o.status.success(), "synth: {}", stderr(&o));
    let o = canter(
        dir,
        &["morph", "--markers", "target/markers.csv", "--out", "m"],
    );
    assert!(o.status.success(), "morph: {}", stderr(&o));
    dir.join("m/morphed.glb")
}

/// A morphed pony walked by `canter animate` with its defaults, made once for the whole
/// test binary: the viewers' tests (Blender, three.js) only read it, and a walk costs
/// half a minute.
pub struct WalkedPony {
    /// The morphed model.
    pub morphed: PathBuf,
    /// Its walk, `animate --json`'s defaults (2 strides at 30 fps).
    pub walk: PathBuf,
    /// What `animate --json` printed.
    pub summary: serde_json::Value,
}

/// The shared [`WalkedPony`] (seed 2), in the integration tests' own scratch folder.
pub fn walked_pony() -> &'static WalkedPony {
    static W: std::sync::OnceLock<WalkedPony> = std::sync::OnceLock::new();
    W.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("walked-pony");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("mkdir");
        let morphed = morphed_pony(&dir, 2);
        let o = canter(
            &dir,
            &[
                "animate",
                morphed.to_str().expect("utf8"),
                "--out",
                "walk.glb",
                "--json",
            ],
        );
        assert!(o.status.success(), "animate: {}", stderr(&o));
        WalkedPony {
            morphed,
            walk: dir.join("walk.glb"),
            summary: serde_json::from_str(&stdout(&o)).expect("animate --json"),
        }
    })
}

/// Copies the horse spec into `dir/spec` and returns that path.
pub fn copy_spec(dir: &Path) -> PathBuf {
    let to = dir.join("spec");
    std::fs::create_dir_all(&to).expect("mkdir");
    for f in canter::spec::FILES {
        std::fs::copy(root().join("canonical/horse").join(f), to.join(f)).expect("copy");
    }
    to
}

/// The committed canonical model, read once for the whole test binary.
pub fn canonical() -> &'static canter::model::Canonical {
    static C: std::sync::OnceLock<canter::model::Canonical> = std::sync::OnceLock::new();
    C.get_or_init(|| {
        let bytes = std::fs::read(root().join("canonical/horse.glb")).expect("artifact");
        canter::glb::read(&bytes).expect("load")
    })
}

/// The canonical's skin interpolants with the paper's options, factorised once.
pub fn rbf() -> &'static canter::morph::skin::SkinRbf {
    use canter::morph::skin::{SkinOptions, SkinRbf};
    static R: std::sync::OnceLock<SkinRbf> = std::sync::OnceLock::new();
    R.get_or_init(|| SkinRbf::new(canonical(), SkinOptions::paper(canonical())).expect("rbf"))
}

/// Reports a tool a test needs and does not find: visibly skipped on a developer's machine,
/// a failure under CI (`CI=true`), where .ci/run installs every tool.
pub fn missing_tool(why: &str) {
    assert!(
        std::env::var("CI").map_or(true, |v| v != "true"),
        "{why} (under CI=true a missing tool is a failure: .ci/run installs it)"
    );
    eprintln!("SKIPPED: {why}");
}

/// `dir/node_modules/<name>` of the npm package `spec` (`name@version`), installing it into
/// `dir` when it is not there yet.
pub fn npm_package(dir: &Path, spec: &str) -> PathBuf {
    let name = spec.rsplit_once('@').map_or(spec, |(n, _)| n);
    let package = dir.join("node_modules").join(name);
    if !package.join("package.json").exists() {
        std::fs::create_dir_all(dir).expect("mkdir");
        let o = Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--prefix"])
            .arg(dir)
            .arg(spec)
            .output()
            .unwrap_or_else(|e| {
                panic!("npm is needed to install {spec} (apt-get install npm): {e}")
            });
        assert!(
            o.status.success(),
            "npm install {spec} failed: {}",
            stderr(&o)
        );
    }
    package
}
