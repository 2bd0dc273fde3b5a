//! The CLI run functions against an emulator on a pty, writing into a `Vec<u8>`.

use canter::cli::digitizer::{
    AsciiArgs, AsciiFormat, DigitizerCommand, ProbeArgs, ProbeJson, ReplayArgs, TipArg,
    run_digitizer, run_replay,
};
use canter::digitizer::emulator::{Emulator, EmulatorConfig};
use canter::digitizer::hci::reference;
use canter::digitizer::session_log::SessionLog;

fn probe(emu: &Emulator, tip: TipArg, record: Option<std::path::PathBuf>) -> ProbeJson {
    let args = ProbeArgs {
        port: emu.path().to_string_lossy().into_owned(),
        baud: 115200,
        tip,
        record,
        json: true,
    };
    let mut out = Vec::new();
    run_digitizer(&DigitizerCommand::Probe(args), &mut out).unwrap();
    serde_json::from_slice(&out).unwrap()
}

#[test]
fn probe_json_against_the_emulator() {
    let dir = tempfile::tempdir().unwrap();
    let emu = Emulator::spawn(EmulatorConfig::default(), dir.path(), "arm").unwrap();
    let log = dir.path().join("probe.log");
    let j = probe(&emu, TipArg::Point, Some(log.clone()));
    assert_eq!(j.product_name, reference::PRODUCT_NAME);
    assert_eq!(j.product_id, "MSCR");
    assert_eq!((j.model.as_str(), j.serial.as_str()), ("DX", "40937"));
    assert_eq!(j.comment, "Standard+Beta");
    assert_eq!(j.format, "Format DH0.5");
    assert_eq!(j.version, "HCI 2.0");
    assert_eq!(j.counts_per_rev, [16384, 16384, 8192, 4096, 4096, 1]);
    let want = [54.20, -51.84, 212.20];
    for (got, want) in j.tip_mm.iter().zip(want) {
        assert!((got - want).abs() < 0.02, "{:?}", j.tip_mm);
    }
    assert!(j.stylus_dir[2] > 0.999);
    assert_eq!(j.buttons, 0);
    let ball = probe(&emu, TipArg::Ball, None);
    let shorter = (0..3)
        .map(|i| (ball.tip_mm[i] - j.tip_mm[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!((shorter - 0.242 * 25.4).abs() < 1e-6);
    let text = std::fs::read_to_string(&log).unwrap();
    let parsed = SessionLog::parse(&text).unwrap();
    assert_eq!(parsed.header("command"), Some("canter digitizer probe"));
    let mut out = Vec::new();
    run_replay(&ReplayArgs { log, json: true }, &mut out).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["device"]["serial"], "40937");
    assert_eq!(v["points"].as_array().unwrap().len(), 0);
}

#[test]
fn probe_refuses_a_missing_port_with_its_name() {
    let args = ProbeArgs {
        port: "/nonexistent/tty".into(),
        baud: 9600,
        tip: TipArg::Point,
        record: None,
        json: false,
    };
    let err = run_digitizer(&DigitizerCommand::Probe(args), &mut Vec::new()).unwrap_err();
    assert!(format!("{err:#}").contains("/nonexistent/tty"), "{err:#}");
}

#[test]
fn replay_json_fields() {
    let log = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("protocols/sessions/draft-1to9-stale-session.log");
    let mut out = Vec::new();
    run_replay(&ReplayArgs { log, json: true }, &mut out).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 89);
    let p = &points[27];
    assert_eq!(p["index"], 27);
    assert_eq!(p["marker"], "withers");
    assert!(p["t_s"].as_f64().unwrap() > 0.0);
    assert_eq!(p["tip_mm"].as_array().unwrap().len(), 3);
}

#[test]
fn ascii_from_a_file_reports_points_and_bad_lines() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("points.txt");
    std::fs::write(&path, "1.0,2.0,3.0\r\nnot a point\n4\t5\t6\n").unwrap();
    let args = AsciiArgs {
        source: path.to_string_lossy().into_owned(),
        unit: canter::digitizer::LengthUnit::Cm,
        format: AsciiFormat::Mus,
        baud: 115200,
        idle_s: 1.0,
        json: true,
    };
    let mut out = Vec::new();
    run_digitizer(&DigitizerCommand::Ascii(args), &mut out).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["points"].as_array().unwrap().len(), 2);
    assert_eq!(v["points"][1]["tip_mm"][2], 60.0);
    let errors = v["errors"].as_array().unwrap();
    assert_eq!(errors.len(), 1);
    let e = errors[0].as_str().unwrap();
    assert!(
        e.contains("points.txt") && e.contains("line 2") && e.contains("byte 13"),
        "{e}"
    );
}
