//! The bad-input table: inputs a careless or hostile user gives the release binary, each run
//! with a time limit. Every case must end in its expected outcome: a clear error that names
//! where and what (short, no panic), or success where the input is fine; never a hang.

use crate::util::{copy_spec, root, tempdir};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What a case must end in.
enum Want {
    /// Exit status 1 and every string in stderr.
    Error(&'static [&'static str]),
    /// Exit status 0 and every string in stdout or stderr.
    Ok(&'static [&'static str]),
    /// Exit status 2 (a command-line usage error) and every string in stderr.
    Usage(&'static [&'static str]),
}

/// How a case prepares its folder.
enum Setup {
    Nothing,
    /// Copies the spec to `spec/` and replaces the first `old` with `new` in `file`.
    SpecEdit(&'static str, &'static str, &'static str),
    Custom(fn(&Path)),
}

impl Setup {
    fn apply(&self, dir: &Path) {
        match self {
            Setup::Nothing => {}
            Setup::SpecEdit(file, old, new) => spec_with(dir, file, old, new),
            Setup::Custom(f) => f(dir),
        }
    }
}

/// One row of the table: a name, how to prepare the folder, the arguments, the outcome.
struct Case {
    name: &'static str,
    setup: Setup,
    args: &'static [&'static str],
    want: Want,
}

/// Longest a case may run (the slowest, a whole morph, takes about 1 s).
const LIMIT: Duration = Duration::from_secs(60);

/// Longest error output: a message quotes at most a line of the bad input.
const MAX_STDERR: usize = 2000;

/// The binary under test: this build, or another named by `CANTER_BIN` (to count how an
/// older build fares on the same table).
fn bin() -> std::path::PathBuf {
    std::env::var_os("CANTER_BIN")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| env!("CARGO_BIN_EXE_canter").into())
}

fn run(dir: &Path, args: &[&str]) -> (Option<i32>, String, String, Duration) {
    let started = Instant::now();
    let mut child = Command::new(bin())
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run canter");
    // One reader per pipe: a child that fills one while the other is read must not stall.
    let drain = |pipe: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut bytes);
            }
            bytes
        })
    };
    use std::io::Read;
    let out = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s.code();
        }
        if started.elapsed() > LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (o, e) = (out.join().expect("stdout"), err.join().expect("stderr"));
    (
        status,
        String::from_utf8_lossy(&o).into_owned(),
        String::from_utf8_lossy(&e).into_owned(),
        started.elapsed(),
    )
}

/// Copies the spec to `spec/` and applies `edit` (old, new) to one of its files.
fn spec_with(dir: &Path, file: &str, old: &str, new: &str) {
    let spec = copy_spec(dir);
    let text = std::fs::read_to_string(spec.join(file)).expect("spec file");
    assert!(text.contains(old), "{file} has no `{old}`");
    std::fs::write(spec.join(file), text.replacen(old, new, 1)).expect("write");
}

fn pony_sheet(dir: &Path) {
    std::fs::copy(
        root().join("protocols/examples/pony-tape.csv"),
        dir.join("pony.csv"),
    )
    .expect("copy");
}

/// The canonical horse as `h.glb`.
fn horse(dir: &Path) {
    std::fs::copy(root().join("canonical/horse.glb"), dir.join("h.glb")).expect("copy");
}

/// The canonical horse as `h.glb` after `spoil`, with the pony's sheet beside it.
fn spoilt_horse(dir: &Path, spoil: fn(&mut canter::model::Canonical)) {
    let mut m = crate::util::canonical().clone();
    spoil(&mut m);
    std::fs::write(dir.join("h.glb"), canter::glb::write(&m).expect("encode")).expect("write");
    pony_sheet(dir);
}

/// The canonical's 89 markers in a digitizer frame (turned, moved, millimetres), each
/// passed through `f` first, as `m.csv`.
fn marker_sheet(dir: &Path, f: fn(glam::DVec3) -> glam::DVec3) {
    let q = glam::DQuat::from_euler(glam::EulerRot::YXZ, 0.6, 0.1, -0.05);
    let mut text = String::from("id,x,y,z,unit\n");
    for m in &crate::util::canonical().markers {
        let p = (q * f(m.position) + glam::DVec3::new(0.2, 0.4, -1.0)) * 1000.0;
        text.push_str(&format!("{},{:.2},{:.2},{:.2},mm\n", m.id, p.x, p.y, p.z));
    }
    std::fs::write(dir.join("m.csv"), text).expect("write");
}

const BUILD: &[&str] = &[
    "canonical",
    "build",
    "--spec",
    "spec",
    "--out",
    "x.glb",
    "-q",
];

fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "spec: slices = 2^64-1",
            setup: Setup::SpecEdit(
                "muscles.toml",
                "slices = 5",
                "slices = 18446744073709551615",
            ),
            args: BUILD,
            want: Want::Error(&["muscles.toml:", "field `slices`", "out of range"]),
        },
        Case {
            name: "spec: slices = 1e9",
            setup: Setup::SpecEdit("muscles.toml", "slices = 5", "slices = 1000000000"),
            args: BUILD,
            want: Want::Error(&["field `slices`", "from 3 to 64"]),
        },
        Case {
            name: "spec: cell = 0",
            setup: Setup::SpecEdit("creature.toml", "cell = 0.018", "cell = 0.0"),
            args: BUILD,
            want: Want::Error(&["creature.toml:15: field `cell`"]),
        },
        Case {
            name: "spec: cell = nan",
            setup: Setup::SpecEdit("creature.toml", "cell = 0.018", "cell = nan"),
            args: BUILD,
            want: Want::Error(&["field `cell`", "nan"]),
        },
        Case {
            name: "spec: cell = 0.0001",
            setup: Setup::SpecEdit("creature.toml", "cell = 0.018", "cell = 0.0001"),
            args: BUILD,
            want: Want::Error(&["field `cell`"]),
        },
        Case {
            name: "spec: cell = 0.005 (over the grid budget)",
            setup: Setup::SpecEdit("creature.toml", "cell = 0.018", "cell = 0.005"),
            args: BUILD,
            want: Want::Error(&["grid points", "raise `cell`"]),
        },
        Case {
            name: "spec: blend = inf",
            setup: Setup::SpecEdit("creature.toml", "blend = 0.03", "blend = inf"),
            args: BUILD,
            want: Want::Error(&["field `blend`"]),
        },
        Case {
            name: "spec: relax_passes = 4e9",
            setup: Setup::SpecEdit(
                "creature.toml",
                "relax_passes = 6",
                "relax_passes = 4000000000",
            ),
            args: BUILD,
            want: Want::Error(&["field `relax_passes`"]),
        },
        Case {
            name: "spec: a tissue radius of 300 m",
            setup: Setup::SpecEdit(
                "tissue.toml",
                "radii = [0.3, 0.34, 0.56]",
                "radii = [0.3, 300, 0.56]",
            ),
            args: BUILD,
            want: Want::Error(&["tissue.toml:8: field `radii`"]),
        },
        Case {
            name: "spec: a joint 1e9 m away",
            setup: Setup::Custom(|d| {
                let spec = copy_spec(d);
                let text = std::fs::read_to_string(spec.join("skeleton.toml")).expect("read");
                let at = text.find("joint = [").expect("a joint") + "joint = ".len();
                let end = at + text[at..].find(']').expect("a bracket") + 1;
                let text = format!("{}[1e9, 0.0, 0.0]{}", &text[..at], &text[end..]);
                std::fs::write(spec.join("skeleton.toml"), text).expect("write");
            }),
            args: BUILD,
            want: Want::Error(&["skeleton.toml:", "field `joint`", "1e9"]),
        },
        Case {
            name: "markers from /dev/zero",
            setup: Setup::Nothing,
            args: &["morph", "--markers", "/dev/zero", "--out", "o"],
            want: Want::Error(&["/dev/zero", "larger than 1 MB"]),
        },
        Case {
            name: "tape from /dev/zero",
            setup: Setup::Nothing,
            args: &["morph", "--tape", "/dev/zero", "--out", "o"],
            want: Want::Error(&["larger than 1 MB"]),
        },
        Case {
            name: "canonical info /dev/zero",
            setup: Setup::Nothing,
            args: &["canonical", "info", "/dev/zero"],
            want: Want::Error(&["larger than 256 MB"]),
        },
        Case {
            name: "replay /dev/zero",
            setup: Setup::Nothing,
            args: &["replay", "/dev/zero"],
            want: Want::Error(&["larger than 256 MB"]),
        },
        Case {
            name: "digitizer ascii: every line bad",
            setup: Setup::Custom(|d| {
                std::fs::write(d.join("p.txt"), "hello\nfoo bar\nx y z\n").expect("write")
            }),
            args: &["digitizer", "ascii", "p.txt", "--unit", "mm"],
            want: Want::Error(&["no point in p.txt: all 3 line(s) bad"]),
        },
        Case {
            name: "a marker sheet with a 900 kB field",
            setup: Setup::Custom(|d| {
                let text = format!("id,x,y,z,unit\nwithers,{},1,2,mm\n", "9".repeat(900_000));
                std::fs::write(d.join("m.csv"), text).expect("write")
            }),
            args: &["morph", "--markers", "m.csv", "--out", "o"],
            want: Want::Error(&["m.csv:2:2", "characters)"]),
        },
        Case {
            name: "a tape sheet whose id is 900 kB",
            setup: Setup::Custom(|d| {
                let text = format!("id,value,unit\n{},1,m\n", "g".repeat(900_000));
                std::fs::write(d.join("t.csv"), text).expect("write")
            }),
            args: &["morph", "--tape", "t.csv", "--out", "o"],
            want: Want::Error(&["t.csv:2:1", "characters)"]),
        },
        Case {
            // Through a link of its own, so that a build which replaces devices (as older
            // ones did) replaces the link and not the machine's /dev/full.
            name: "export onto a device",
            setup: Setup::Custom(|d| {
                horse(d);
                std::os::unix::fs::symlink("/dev/full", d.join("dev")).expect("link");
            }),
            args: &["export", "h.glb", "--format", "obj", "--out", "dev"],
            want: Want::Error(&["/dev/full is a device, not a file"]),
        },
        Case {
            name: "export onto a FIFO",
            setup: Setup::Custom(|d| {
                horse(d);
                let ok = Command::new("mkfifo").arg(d.join("f")).status();
                assert!(ok.is_ok_and(|s| s.success()), "mkfifo");
            }),
            args: &["export", "h.glb", "--format", "obj", "--out", "f"],
            want: Want::Error(&["f is a FIFO, not a file"]),
        },
        Case {
            name: "export through a link",
            setup: Setup::Custom(|d| {
                horse(d);
                std::fs::write(d.join("real.csv"), "old").expect("write");
                std::os::unix::fs::symlink("real.csv", d.join("l.csv")).expect("link");
            }),
            args: &["export", "h.glb", "--format", "csv", "--out", "l.csv"],
            want: Want::Ok(&["l.csv is a link: wrote the file it points to"]),
        },
        Case {
            name: "export to standard output",
            setup: Setup::Custom(horse),
            args: &["export", "h.glb", "--format", "obj", "--out", "-"],
            want: Want::Ok(&["wrote standard output", "\nv "]),
        },
        Case {
            name: "a morph to standard output",
            setup: Setup::Custom(pony_sheet),
            args: &["morph", "--tape", "pony.csv", "--out", "-"],
            want: Want::Error(&["standard output"]),
        },
        Case {
            name: "a morph over a folder where report.json is",
            setup: Setup::Custom(|d| {
                pony_sheet(d);
                std::fs::create_dir_all(d.join("o/report.json")).expect("mkdir");
            }),
            args: &["morph", "--tape", "pony.csv", "--out", "o"],
            want: Want::Error(&["o/report.json is a folder, not a file"]),
        },
        Case {
            name: "a GLB with a NaN skin vertex",
            setup: Setup::Custom(|d| spoilt_horse(d, |m| m.skin.mesh.positions[10].x = f64::NAN)),
            args: &["canonical", "info", "h.glb"],
            want: Want::Error(&["cannot load h.glb", "skin vertex 10"]),
        },
        Case {
            name: "a GLB with a vertex 53 m out",
            setup: Setup::Custom(|d| spoilt_horse(d, |m| m.skin.mesh.positions[0].y = 53.0)),
            args: &["export", "h.glb", "--format", "obj", "--out", "h.obj"],
            want: Want::Error(&["skin vertex 0", "within 20 m"]),
        },
        Case {
            name: "a GLB whose segment parents form a cycle",
            setup: Setup::Custom(|d| spoilt_horse(d, |m| m.segments[0].parent = Some(3))),
            args: &[
                "morph",
                "--tape",
                "pony.csv",
                "--canonical",
                "h.glb",
                "--out",
                "o",
            ],
            want: Want::Error(&["segment 0", "parents come before their children"]),
        },
        Case {
            name: "an edited report.json",
            setup: Setup::Custom(|d| {
                std::fs::create_dir_all(d.join("o")).expect("mkdir");
                let r = serde_json::json!({ "rms_marker_error_pct": -1e300 });
                std::fs::write(d.join("o/report.json"), r.to_string()).expect("write");
            }),
            args: &["report", "o"],
            want: Want::Error(&["field `rms_marker_error_pct`", "-1e300"]),
        },
        Case {
            name: "89 collinear markers",
            setup: Setup::Custom(|d| marker_sheet(d, |p| glam::DVec3::splat(p.z))),
            args: &["morph", "--markers", "m.csv", "--out", "o"],
            want: Want::Error(&["the markers are on a line"]),
        },
        Case {
            name: "89 coplanar markers",
            setup: Setup::Custom(|d| marker_sheet(d, |p| glam::DVec3::new(p.x, p.y, 0.0))),
            args: &["morph", "--markers", "m.csv", "--out", "o"],
            want: Want::Error(&["the markers are on a plane"]),
        },
        Case {
            name: "a mirrored marker set",
            setup: Setup::Custom(|d| marker_sheet(d, |p| glam::DVec3::new(-p.x, p.y, p.z))),
            args: &["morph", "--markers", "m.csv", "--out", "o"],
            want: Want::Error(&["a mirror image of a horse", "--mirror", "--swap-sides"]),
        },
        Case {
            name: "a mirrored marker set, morphed with --mirror",
            setup: Setup::Custom(|d| marker_sheet(d, |p| glam::DVec3::new(-p.x, p.y, p.z))),
            args: &["morph", "--markers", "m.csv", "--mirror", "--out", "o"],
            want: Want::Ok(&["wrote o/morphed.glb"]),
        },
        Case {
            name: "every l_/r_ pair swapped",
            setup: Setup::Custom(|d| {
                marker_sheet(d, |p| p);
                let text = std::fs::read_to_string(d.join("m.csv")).expect("read");
                let swapped: String = text
                    .lines()
                    .map(|l| match l.get(..2) {
                        Some("l_") => format!("r_{}\n", &l[2..]),
                        Some("r_") => format!("l_{}\n", &l[2..]),
                        _ => format!("{l}\n"),
                    })
                    .collect();
                std::fs::write(d.join("m.csv"), swapped).expect("write");
            }),
            args: &["morph", "--markers", "m.csv", "--out", "o"],
            want: Want::Error(&["a mirror image of a horse"]),
        },
        Case {
            name: "a render of 100000 pixels",
            setup: Setup::Custom(horse),
            args: &["render", "h.glb", "--width", "100000", "--out", "x.png"],
            want: Want::Error(&["--width 100000: give 16 to 8192 pixels"]),
        },
        Case {
            name: "an emulated arm dwelling forever",
            setup: Setup::Nothing,
            args: &["digitizer", "emulate", "--pty", "--dwell", "inf"],
            want: Want::Usage(&["--dwell", "outside 0.2 to 3600 s"]),
        },
        Case {
            name: "a synthetic horse a billion times its size",
            setup: Setup::Nothing,
            args: &["synth", "--preset", "pony", "--scale", "1e9", "--out", "s"],
            want: Want::Error(&["--scale 1000000000"]),
        },
        Case {
            name: "a tape value of 1e308",
            setup: Setup::Custom(|d| {
                std::fs::write(d.join("t.csv"), "id,value,unit\nheart_girth,1e308,cm\n")
                    .expect("write")
            }),
            args: &["morph", "--tape", "t.csv", "--out", "o"],
            want: Want::Error(&["t.csv:2:2", "heart_girth"]),
        },
        Case {
            name: "a marker coordinate of nan",
            setup: Setup::Custom(|d| {
                std::fs::write(d.join("m.csv"), "id,x,y,z,unit\nwithers,nan,1,2,mm\n")
                    .expect("write")
            }),
            args: &["morph", "--markers", "m.csv", "--out", "o"],
            want: Want::Error(&["m.csv:2:2", "not a finite number"]),
        },
        Case {
            name: "a GLB cut in half",
            setup: Setup::Custom(|d| {
                let b = std::fs::read(root().join("canonical/horse.glb")).expect("read");
                std::fs::write(d.join("h.glb"), &b[..b.len() / 2]).expect("write");
            }),
            args: &["canonical", "info", "h.glb"],
            want: Want::Error(&["cannot load h.glb"]),
        },
        Case {
            name: "a PNG given as the model",
            setup: Setup::Custom(|d| {
                std::fs::copy(root().join("docs/images/skin-side.png"), d.join("h.glb"))
                    .expect("copy");
            }),
            args: &["export", "h.glb", "--format", "obj", "--out", "h.obj"],
            want: Want::Error(&["cannot load h.glb", "not a valid GLB"]),
        },
        Case {
            name: "a session log of garbage",
            setup: Setup::Custom(|d| {
                std::fs::write(d.join("s.log"), "hello\n\x01\x02 nothing\n").expect("write")
            }),
            args: &["replay", "s.log"],
            want: Want::Error(&["s.log"]),
        },
        Case {
            name: "spec: a parent named with 200000 characters",
            setup: Setup::Custom(|d| {
                let name = format!("parent = \"{}\"", "q".repeat(200_000));
                spec_with(d, "skeleton.toml", "parent = \"l1\"", &name)
            }),
            args: BUILD,
            want: Want::Error(&["skeleton.toml:24: field `parent`", "(200000 characters)"]),
        },
        Case {
            name: "a tape morph from a folder with no checkout (the built-in horse)",
            setup: Setup::Custom(pony_sheet),
            args: &["morph", "--tape", "pony.csv", "--out", "o"],
            want: Want::Ok(&["wrote o/morphed.glb"]),
        },
        Case {
            name: "canonical info from a folder with no checkout",
            setup: Setup::Nothing,
            args: &["canonical", "info"],
            want: Want::Ok(&["canonical horse"]),
        },
    ]
}

/// How a case ended, against what it should have.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    AsExpected,
    Hang,
    Panic,
    /// Exit 0 where an error was due.
    SilentlyWrong,
    /// An error, but not the one due (or too long).
    UnclearError,
    /// Failed where it should have worked.
    Refused,
}

fn judge(want: &Want, status: Option<i32>, out: &str, err: &str) -> (Outcome, String) {
    match (want, status) {
        (_, None) => (Outcome::Hang, "hung: killed".into()),
        _ if err.contains("panicked") => (Outcome::Panic, format!("panicked: {err}")),
        (Want::Error(needles), Some(1)) | (Want::Usage(needles), Some(2)) => {
            let missing: Vec<_> = needles.iter().filter(|n| !err.contains(*n)).collect();
            if !missing.is_empty() {
                (
                    Outcome::UnclearError,
                    format!("error lacks {missing:?}: {err}"),
                )
            } else if err.len() > MAX_STDERR {
                (
                    Outcome::UnclearError,
                    format!("error of {} bytes", err.len()),
                )
            } else {
                (Outcome::AsExpected, String::new())
            }
        }
        (Want::Error(_) | Want::Usage(_), Some(0)) => {
            (Outcome::SilentlyWrong, format!("exit 0: {out}"))
        }
        (Want::Ok(needles), Some(0)) => {
            let both = format!("{out}{err}");
            let missing: Vec<_> = needles.iter().filter(|n| !both.contains(*n)).collect();
            if missing.is_empty() {
                (Outcome::AsExpected, String::new())
            } else {
                (
                    Outcome::Refused,
                    format!("output lacks {missing:?}: {both}"),
                )
            }
        }
        (Want::Ok(_), Some(code)) => (Outcome::Refused, format!("exit status {code}: {err}")),
        (Want::Error(_) | Want::Usage(_), Some(code)) => {
            (Outcome::UnclearError, format!("exit status {code}: {err}"))
        }
    }
}

#[test]
fn every_bad_input_ends_in_its_expected_outcome() {
    let mut failures = Vec::new();
    let mut tally = std::collections::BTreeMap::new();
    let cases = cases();
    for case in &cases {
        let dir = tempdir();
        case.setup.apply(dir.path());
        let (status, out, err, took) = run(dir.path(), case.args);
        let (outcome, why) = judge(&case.want, status, &out, &err);
        *tally.entry(outcome).or_insert(0) += 1;
        if outcome != Outcome::AsExpected {
            failures.push(format!("{}: {outcome:?} after {took:?}: {why}", case.name));
        }
    }
    eprintln!("bad-input table, {} cases: {tally:?}", cases.len());
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_morph_that_cannot_finish_leaves_the_previous_set_and_no_temporary_file() {
    let tmp = tempdir();
    let d = tmp.path();
    pony_sheet(d);
    let (status, _, err, _) = run(d, &["morph", "--tape", "pony.csv", "--out", "o"]);
    assert_eq!(status, Some(0), "{err}");
    let before: Vec<Vec<u8>> = ["morphed.glb", "report.json"]
        .iter()
        .map(|f| std::fs::read(d.join("o").join(f)).expect("read"))
        .collect();
    let listing = names(&d.join("o"));
    // A different sheet, into a folder where a file cannot grow past 1 MB (the model is
    // bigger): as a full disk does, the write fails part way.
    let sheet = std::fs::read_to_string(d.join("pony.csv")).expect("read");
    std::fs::write(
        d.join("pony.csv"),
        sheet.replace("heart_girth,135", "heart_girth,140"),
    )
    .expect("write");
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f 2048; exec {} morph --tape pony.csv --out o",
            env!("CARGO_BIN_EXE_canter")
        ))
        .current_dir(d)
        .output()
        .expect("sh");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("the previous files are unchanged"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(names(&d.join("o")), listing, "temporary files left");
    for (f, b) in ["morphed.glb", "report.json"].iter().zip(&before) {
        assert_eq!(
            &std::fs::read(d.join("o").join(f)).expect("read"),
            b,
            "{f} changed"
        );
    }
}

/// The first `key = number` (or `key = [number, …]`) line of each field of each spec file:
/// (file, 1-based line, the line's text).
fn spec_number_lines() -> Vec<(String, usize, String, String)> {
    let mut seen: Vec<(String, usize, String, String)> = Vec::new();
    let dir = root().join("canonical/horse");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("spec dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    files.sort();
    for f in files {
        let text = std::fs::read_to_string(dir.join(&f)).expect("read");
        for (k, line) in text.lines().enumerate() {
            let Some((key, value)) = line.split_once(" = ") else {
                continue;
            };
            let key = key.trim();
            let number = value.trim_start_matches('[').trim();
            let is_key =
                !key.is_empty() && key.bytes().all(|b| b.is_ascii_lowercase() || b == b'_');
            let is_number = number.starts_with(|c: char| c.is_ascii_digit() || c == '-');
            if is_key && is_number && !seen.iter().any(|(g, _, h, _)| *g == f && h == key) {
                seen.push((f.clone(), k + 1, key.to_string(), line.to_string()));
            }
        }
    }
    seen
}

#[test]
fn every_spec_number_out_of_range_is_refused_naming_its_file_line_and_field() {
    let fields = spec_number_lines();
    assert!(fields.len() >= 25, "{} fields", fields.len());
    let mut failures = Vec::new();
    let mut n = 0;
    for (file, line, key, text) in &fields {
        for bad in ["nan", "inf", "-1e300", "1e300"] {
            n += 1;
            let tmp = tempdir();
            let d = tmp.path();
            // The value, or an array's first element, replaced.
            let (head, value) = text.split_once(" = ").expect("a field");
            let new = match value.strip_prefix('[') {
                Some(rest) => {
                    let tail = rest.split_once(',').map_or("]", |(_, t)| t);
                    format!("{head} = [{bad},{tail}")
                }
                None => format!("{head} = {bad}"),
            };
            spec_with(d, file, text, &new);
            let (status, out, err, _) = run(d, BUILD);
            let want = format!("{file}:{line}: field `{key}`");
            let (outcome, why) = judge(&Want::Error(&[]), status, &out, &err);
            if outcome != Outcome::AsExpected || !err.contains(&want) {
                failures.push(format!("{file} {key} = {bad}: {outcome:?} {why} {err}"));
            }
        }
    }
    eprintln!(
        "spec numbers: {n} cases ({} fields × 4 values)",
        fields.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {n} failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
