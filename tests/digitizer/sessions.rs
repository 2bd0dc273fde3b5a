//! Every committed session in protocols/sessions/ replays through the decoder and gives
//! the points its capture events recorded.

use canter::digitizer::DeviceInfo;
use canter::digitizer::session_log::{SessionLog, replay};
use std::path::PathBuf;

fn sessions() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("protocols/sessions");
    let mut logs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "log"))
        .collect();
    logs.sort();
    logs
}

#[test]
fn the_three_issue_sessions_are_committed() {
    let names: Vec<String> = sessions()
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for want in [
        "draft-1to9.log",
        "draft-1to9-noise-reconnect.log",
        "draft-1to9-stale-session.log",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "{want} missing from {names:?}"
        );
    }
}

#[test]
fn every_committed_session_replays() {
    for path in sessions() {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(&path).unwrap();
        let log = SessionLog::parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let recorded = log.captures();
        let r = replay(log, &name).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert_eq!(r.device, DeviceInfo::reference_3dx(), "{name}");
        assert_eq!(r.points.len(), recorded.len(), "{name}");
        for (p, (index, marker, target)) in r.points.iter().zip(&recorded) {
            assert_eq!(p.index, *index);
            assert_eq!(&p.marker, marker);
            if let Some(t) = target {
                let d = (0..3)
                    .map(|i| (p.tip_mm[i] - t[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(
                    d < 0.5,
                    "{name}: point {index} is {d:.3} mm from its target"
                );
            }
        }
    }
}

#[test]
fn draft_sessions_hold_89_points_in_protocol_order() {
    let protocol: Vec<String> = canter::protocol::markers()
        .iter()
        .map(|m| m.id.clone())
        .collect();
    assert_eq!(protocol.len(), 89);
    for path in sessions()
        .iter()
        .filter(|p| p.to_string_lossy().contains("draft-1to9"))
    {
        let text = std::fs::read_to_string(path).unwrap();
        let r = replay(SessionLog::parse(&text).unwrap(), "draft").unwrap();
        let markers: Vec<String> = r.points.iter().map(|p| p.marker.clone().unwrap()).collect();
        assert_eq!(markers, protocol, "{}", path.display());
    }
}

#[test]
fn the_noisy_session_really_has_noise_and_a_reconnect() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("protocols/sessions");
    let text = std::fs::read_to_string(dir.join("draft-1to9-noise-reconnect.log")).unwrap();
    assert!(text.contains("! disconnect"));
    assert!(text.contains("! reconnect\n") || text.contains("! reconnect\r\n"));
    let stale = std::fs::read_to_string(dir.join("draft-1to9-stale-session.log")).unwrap();
    let first_rx = stale.lines().find(|l| l.contains(" < ")).unwrap();
    assert!(
        first_rx.contains("< C5 49 4D 4D 43"),
        "stale session starts by closing the old one: {first_rx}"
    );
}

#[test]
fn a_tampered_log_fails_to_replay() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("protocols/sessions");
    let text = std::fs::read_to_string(dir.join("draft-1to9.log")).unwrap();
    let tampered = text.replacen("> C8  |.|", "> C9  |.|", 1);
    assert!(replay(SessionLog::parse(&tampered).unwrap(), "tampered").is_err());
}
