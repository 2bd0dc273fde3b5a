//! The capture UI in a real terminal under tmux: a whole emulated digitization with one
//! point nudged 8 cm (CHECK at once), a SIGKILL in the middle and a resume that loses
//! nothing, and the tape flow with a typo that the report flags.

use crate::util::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A private tmux server running one command in a W×H terminal.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn start(name: &str, dir: &Path, cmd: &str) -> Option<Tmux> {
        if Command::new("tmux").arg("-V").output().is_err() {
            missing_tool(&format!("tmux is not installed; {name} needs it"));
            return None;
        }
        let socket = format!("canter-test-{name}-{}", std::process::id());
        let t = Tmux { socket };
        let ok = Command::new("tmux")
            .args([
                "-L",
                &t.socket,
                "new-session",
                "-d",
                "-x",
                "100",
                "-y",
                "30",
            ])
            .arg("-c")
            .arg(dir)
            .arg(format!("exec {cmd}"))
            .status()
            .expect("tmux")
            .success();
        assert!(ok, "tmux new-session failed");
        Some(t)
    }

    fn keys(&self, keys: &[&str]) {
        let ok = Command::new("tmux")
            .args(["-L", &self.socket, "send-keys"])
            .args(keys)
            .status()
            .expect("tmux")
            .success();
        assert!(ok, "send-keys {keys:?}");
    }

    fn screen(&self) -> String {
        let o = Command::new("tmux")
            .args(["-L", &self.socket, "capture-pane", "-p"])
            .output()
            .expect("tmux");
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Waits until the screen shows `text`.
    fn wait_for(&self, text: &str, timeout: Duration) -> String {
        let t = Instant::now();
        loop {
            let s = self.screen();
            if s.contains(text) {
                return s;
            }
            assert!(
                t.elapsed() < timeout,
                "waited {timeout:?} for {text:?}; the screen:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Waits until the command has exited (its tmux session is gone).
    fn wait_exit(&self, timeout: Duration) {
        let t = Instant::now();
        while Command::new("tmux")
            .args(["-L", &self.socket, "has-session"])
            .output()
            .is_ok_and(|o| o.status.success())
        {
            assert!(
                t.elapsed() < timeout,
                "canter did not quit; screen:\n{}",
                self.screen()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn pid(&self) -> i32 {
        let o = Command::new("tmux")
            .args(["-L", &self.socket, "list-panes", "-F", "#{pane_pid}"])
            .output()
            .expect("tmux");
        String::from_utf8_lossy(&o.stdout)
            .trim()
            .parse()
            .expect("pid")
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .status();
    }
}

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_canter"))
}

/// `canter capture --session SESSION SOURCE` under tmux in `dir`.
fn capture_in_tmux(name: &str, dir: &Path, session: &Path, source: &str) -> Option<Tmux> {
    let cmd = format!(
        "{} capture --session {} {source} --canonical {}",
        bin().display(),
        session.display(),
        root().join("canonical/horse.glb").display()
    );
    Tmux::start(name, dir, &cmd)
}

fn journal_count(dir: &Path, event: &str) -> usize {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter(|l| l.contains(&format!("\"event\":\"{event}\"")))
        .count()
}

/// Presses Enter and waits until the journal holds `n` captures.
fn capture(t: &Tmux, dir: &Path, n: usize) {
    t.keys(&["Enter"]);
    let start = Instant::now();
    let mut pressed = 1;
    while journal_count(dir, "capture") < n {
        // A press the host did not see (like an operator's): press again, once the host
        // has had time for the first even on a loaded two-core machine (an early second
        // press would capture the next marker too).
        if start.elapsed() > Duration::from_secs(5 * pressed) {
            t.keys(&["Enter"]);
            pressed += 1;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "capture {n} never came; screen:\n{}",
            t.screen()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn an_emulated_digitization_checks_a_nudged_point_survives_sigkill_and_resumes() {
    let tmp = tempdir();
    let d = tmp.path();
    let session = d.join("s");
    let Some(t) = capture_in_tmux("emulate", d, &session, "--emulate") else {
        return;
    };
    t.wait_for("0/89", Duration::from_secs(20));
    t.wait_for("tip", Duration::from_secs(20));
    let ids: Vec<String> = canter::protocol::markers()
        .iter()
        .map(|m| m.id.clone())
        .collect();
    let nudged = 29;
    for (k, id) in ids.iter().enumerate().take(45) {
        if k == nudged {
            for _ in 0..8 {
                t.keys(&["X"]);
            }
            std::thread::sleep(Duration::from_millis(300));
        }
        capture(&t, &session, k + 1);
        if k == nudged {
            // CHECK with its id, at once.
            let s = t.wait_for(&format!("CHECK {id}"), Duration::from_millis(1500));
            assert!(s.contains("from where the others put it (limit"), "{s}");
        }
    }
    t.wait_for("45/89", Duration::from_secs(5));
    // The cable pulled (D, emulated arm only): capture pauses with a clear message and
    // resumes by itself when the arm is back.
    t.keys(&["D"]);
    t.wait_for("DISCONNECTED", Duration::from_secs(5));
    t.wait_for("arm back", Duration::from_secs(10));
    assert_eq!(journal_count(&session, "capture"), 45);
    // SIGKILL in the middle: nothing shown as taken is lost.
    let pid = t.pid();
    let ok = Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok);
    drop(t);
    assert_eq!(journal_count(&session, "capture"), 45);
    assert_eq!(journal_count(&session, "check"), 1);
    // Resume with the session directory alone: one touch of a marker already taken
    // confirms the arm has not moved, and the next marker is the one after the last.
    let t = capture_in_tmux("resume", d, &session, "").expect("tmux");
    t.wait_for("45/89", Duration::from_secs(20));
    t.wait_for("RESUMED on base 1", Duration::from_secs(20));
    t.wait_for("tip", Duration::from_secs(20));
    t.keys(&["Enter"]);
    let s = t.wait_for("confirmed", Duration::from_secs(10));
    assert!(s.contains(&ids[45]), "resumed on the wrong marker:\n{s}");
    assert_eq!(
        journal_count(&session, "capture"),
        45,
        "a confirming touch takes nothing"
    );
    for n in 46..=89 {
        capture(&t, &session, n);
    }
    t.wait_for("89/89", Duration::from_secs(5));
    t.wait_for("wrote markers", Duration::from_secs(60));
    for f in [
        "markers.csv",
        "report.json",
        "report.txt",
        "morphed.glb",
        "serial.log",
        "serial-2.log",
    ] {
        assert!(session.join(f).exists(), "{f}");
    }
    for f in ["skin-side.png", "components-side.png"] {
        assert!(session.join("renders").join(f).exists(), "{f}");
    }
    // The kept nudged marker is flagged by the report, and the others fit.
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(session.join("report.json")).expect("report"))
            .expect("json");
    let flagged: Vec<&str> = r["flagged"]
        .as_array()
        .expect("flagged")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert!(flagged.contains(&ids[nudged].as_str()), "{flagged:?}");
    // The written report measures the components against the skin.
    assert!(
        r["components_outside"]["max_mm"].is_f64(),
        "{}",
        r["components_outside"]
    );
    assert!(flagged.len() <= 2, "{flagged:?}");
    t.keys(&["q"]);
    // Once canter has quit (and closed the arm's session), the resumed run's serial log is
    // a file of its own and replays: the confirming touch and the other 44 points.
    t.wait_exit(Duration::from_secs(15));
    let o = canter(&session, &["replay", "serial-2.log", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(r["points"].as_array().map(|a| a.len()), Some(45));
}

/// The journal's captures of `id`, first base frame, millimetres, in order.
fn captured(dir: &Path, id: &str) -> Vec<[f64; 3]> {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["event"] == "capture" && v["id"] == id)
        .filter_map(|v| {
            let p = v["point_mm"].as_array()?;
            Some([p[0].as_f64()?, p[1].as_f64()?, p[2].as_f64()?])
        })
        .collect()
}

#[test]
fn a_re_based_session_killed_and_resumed_asks_for_its_base_and_keeps_its_points() {
    let tmp = tempdir();
    let d = tmp.path();
    let session = d.join("s");
    let Some(t) = capture_in_tmux("rebase", d, &session, "--emulate") else {
        return;
    };
    t.wait_for("tip", Duration::from_secs(20));
    let ids: Vec<String> = canter::protocol::markers()
        .iter()
        .map(|m| m.id.clone())
        .collect();
    for n in 1..=8 {
        capture(&t, &session, n);
    }
    // Re-base: the emulated stand moves, three markers already taken are touched again.
    t.keys(&["l"]);
    t.wait_for("RE-BASING", Duration::from_secs(5));
    let start = Instant::now();
    while journal_count(&session, "rebase_point") < 3 {
        let before = journal_count(&session, "rebase_point");
        t.keys(&["Enter"]);
        let pressed = Instant::now();
        while journal_count(&session, "rebase_point") == before
            && pressed.elapsed() < Duration::from_secs(5)
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(
            start.elapsed() < Duration::from_secs(40),
            "re-touches never came:\n{}",
            t.screen()
        );
    }
    t.wait_for("l to accept", Duration::from_secs(5));
    t.keys(&["l"]);
    t.wait_for("re-based", Duration::from_secs(5));
    assert_eq!(journal_count(&session, "rebase"), 1);
    for n in 9..=11 {
        capture(&t, &session, n);
    }
    let last = ids[10].clone();
    let before = captured(&session, &last);
    assert_eq!(before.len(), 1);
    let pid = t.pid();
    assert!(
        Command::new("kill")
            .args(["-9", &pid.to_string()])
            .status()
            .expect("kill")
            .success()
    );
    drop(t);
    // Resumed, the emulated arm starts again at its first base: the touch that should
    // confirm the base says it moved.
    let t = capture_in_tmux("rebase-resume", d, &session, "").expect("tmux");
    t.wait_for("RESUMED on base 2", Duration::from_secs(20));
    t.wait_for("tip", Duration::from_secs(20));
    t.keys(&["Enter"]);
    t.wait_for("BASE MOVED", Duration::from_secs(10));
    // Put back on its marks (B), the arm confirms the base, and the last marker taken
    // before the kill, taken again, is where it was.
    t.keys(&["B"]);
    t.wait_for("put back where it last stood", Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(300));
    t.keys(&["Enter"]);
    t.wait_for("confirmed", Duration::from_secs(10));
    assert_eq!(
        journal_count(&session, "capture"),
        11,
        "nothing acknowledged lost"
    );
    t.keys(&["BSpace"]);
    t.wait_for(&format!("retake {last}"), Duration::from_secs(5));
    capture(&t, &session, 12);
    let again = captured(&session, &last);
    assert_eq!(again.len(), 2);
    let d_mm = (0..3)
        .map(|k| (again[1][k] - before[0][k]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d_mm < 1.0, "{d_mm} mm from where it was before the kill");
    let resumed = t.pid();
    t.keys(&["q"]);
    t.wait_for("q again", Duration::from_secs(5));
    t.keys(&["q"]);
    t.wait_exit(Duration::from_secs(15));
    // No scratch folder is left: the resumed run's is removed as it quits, the killed
    // run's when the next capture starts.
    for p in [pid, resumed] {
        let left = std::env::temp_dir().join(format!("canter-capture-{p}"));
        assert!(!left.exists(), "{} left behind", left.display());
    }
}

#[test]
fn the_guide_lists_every_key_of_the_screen() {
    let guide = std::fs::read_to_string(root().join("docs/capture-guide.md")).expect("guide");
    let table = canter::tui::keys::markdown();
    assert!(
        guide.contains(&table),
        "docs/capture-guide.md's key table differs from the screen's; it should read:\n{table}"
    );
}

#[test]
fn the_tape_flow_takes_units_skips_and_flags_a_typo() {
    let tmp = tempdir();
    let d = tmp.path();
    let o = canter(
        d,
        &["synth", "--preset", "riding", "--seed", "2", "--out", "t"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let sheet = std::fs::read_to_string(d.join("t/tape.csv")).expect("tape");
    let values: Vec<(String, f64)> = sheet
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.first()?.to_string(), f.get(1)?.parse().ok()?))
        })
        .collect();
    let session = d.join("s");
    let Some(t) = capture_in_tmux("tape", d, &session, "--tape") else {
        return;
    };
    t.wait_for("0/30", Duration::from_secs(20));
    let mut entered = 0;
    for (k, (id, cm)) in values.iter().enumerate() {
        let text = match id.as_str() {
            // A typo: 38 for a 68 cm head.
            "head_length" => "38 cm".to_string(),
            // In inches, as a tape may read.
            "withers_height" => format!("{:.2} in", cm / 2.54),
            _ => format!("{cm:.1} cm"),
        };
        if id == "neck_circumference" {
            t.keys(&["s"]);
        } else {
            t.keys(&["-l", &text]);
            t.keys(&["Enter"]);
            entered += 1;
        }
        let start = Instant::now();
        while journal_count(&session, "measurement") + journal_count(&session, "skip") < k + 1 {
            assert!(
                start.elapsed() < Duration::from_secs(5),
                "{id} not taken; screen:\n{}",
                t.screen()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    assert_eq!(journal_count(&session, "measurement"), entered);
    t.wait_for("wrote tape.csv", Duration::from_secs(60));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(session.join("report.json")).expect("report"))
            .expect("json");
    let flagged: Vec<&str> = r["flagged"]
        .as_array()
        .expect("flagged")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert_eq!(flagged, ["head_length"], "{}", r["measurements"]);
    // The screen shows it flagged too.
    t.wait_for("head_length", Duration::from_secs(5));
    t.keys(&["q"]);
}

#[test]
fn capture_without_a_terminal_says_so_instead_of_panicking() {
    let tmp = tempdir();
    let o = canter(tmp.path(), &["capture", "--session", "s", "--typed"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("needs a terminal"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    // A session directory without a journal and no source: what to give.
    let o = canter(tmp.path(), &["capture", "--session", "empty"]);
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn points_typed_by_the_arms_own_software_into_a_file_are_captured() {
    let tmp = tempdir();
    let d = tmp.path();
    let o = canter(
        d,
        &[
            "synth", "--preset", "pony", "--seed", "4", "--scale", "0.111", "--out", "t",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // MicroScribe Utility Software lines, `x,y,z` in millimetres, one per pedal press.
    let csv = std::fs::read_to_string(d.join("t/markers.csv")).expect("markers");
    let lines: String = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            format!("{},{},{}\n", f[1], f[2], f[3])
        })
        .collect();
    std::fs::write(d.join("points.txt"), lines).expect("write");
    let session = d.join("s");
    let Some(t) = capture_in_tmux("ascii", d, &session, "--ascii points.txt --unit mm") else {
        return;
    };
    t.wait_for("89/89", Duration::from_secs(30));
    t.wait_for("wrote markers", Duration::from_secs(60));
    assert_eq!(journal_count(&session, "capture"), 89);
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(session.join("report.json")).expect("report"))
            .expect("json");
    assert!(
        r["rms_marker_error_pct"].as_f64().expect("rms") < 2.0,
        "{}",
        r["rms_marker_error_pct"]
    );
    t.keys(&["q"]);
}

#[test]
fn a_recorded_session_replays_into_a_model_at_its_own_pace() {
    let tmp = tempdir();
    let d = tmp.path();
    let session = d.join("s");
    let log = root().join("protocols/sessions/draft-1to9.log");
    let source = format!("--replay {} --speed 20", log.display());
    let Some(t) = capture_in_tmux("replay", d, &session, &source) else {
        return;
    };
    t.wait_for("89/89", Duration::from_secs(30));
    t.wait_for("wrote markers", Duration::from_secs(60));
    assert_eq!(journal_count(&session, "capture"), 89);
    assert_eq!(journal_count(&session, "check"), 0);
    t.keys(&["q"]);
}

#[test]
fn one_capture_per_session_an_absurd_point_is_refused_and_a_spoilt_journal_resumes() {
    let tmp = tempdir();
    let d = tmp.path();
    let session = d.join("s");
    let Some(t) = capture_in_tmux("lock", d, &session, "--typed") else {
        return;
    };
    t.wait_for("0/89", Duration::from_secs(20));
    t.keys(&["-l", "512 88 -140 mm"]);
    t.keys(&["Enter"]);
    t.wait_for("1/89", Duration::from_secs(10));
    t.keys(&["-l", "1e308 1 1 mm"]);
    t.keys(&["Enter"]);
    t.wait_for("not taken", Duration::from_secs(10));
    assert_eq!(journal_count(&session, "capture"), 1);

    // A second capture of the same session, while the first runs: refused, naming it.
    let second = Tmux::start(
        "lock2",
        d,
        &format!(
            "sh -c '{} capture --session {} --canonical {}; sleep 30'",
            bin().display(),
            session.display(),
            root().join("canonical/horse.glb").display()
        ),
    )
    .expect("tmux");
    let s = second.wait_for("another canter capture", Duration::from_secs(20));
    assert!(s.contains(&format!("pid {}", t.pid())), "{s}");
    drop(second);
    t.keys(&["q"]);
    t.wait_for("q again", Duration::from_secs(5));
    t.keys(&["q"]);
    t.wait_exit(Duration::from_secs(10));
    drop(t);

    // A line spoilt by hand (or by a disk) in the middle, and a capture after it.
    let journal = session.join("journal.jsonl");
    let mut text = std::fs::read_to_string(&journal).expect("journal");
    text.push_str("{\"event\":\"capture\",\"id\":\"nosuch\"\n");
    text.push_str(
        "{\"event\":\"capture\",\"id\":\"poll\",\"point_mm\":[1,2,3],\"raw_mm\":[1,2,3],\"base\":0}\n",
    );
    std::fs::write(&journal, &text).expect("write");
    let t = capture_in_tmux("lock3", d, &session, "").expect("tmux");
    let s = t.wait_for("aside", Duration::from_secs(20));
    assert!(s.contains("1/89"), "{s}");
    let side = std::fs::read_to_string(session.join("journal.set-aside-1.jsonl")).expect("side");
    assert!(
        side.starts_with("{\"event\":\"capture\",\"id\":\"nosuch\""),
        "{side}"
    );
    assert!(side.contains("\"poll\""), "{side}");
    assert_eq!(journal_count(&session, "capture"), 1);
    t.keys(&["q"]);
}
