//! Host and emulator over a real pseudo-terminal (serialport on both ends).

use canter::digitizer::DeviceInfo;
use canter::digitizer::emulator::{Emulator, EmulatorConfig, Fault, Step};
use canter::digitizer::serial::{Host, HostOptions, SerialTransport};
use glam::DVec3;
use std::time::{Duration, Instant};

fn start(config: EmulatorConfig) -> (tempfile::TempDir, Emulator) {
    let dir = tempfile::tempdir().unwrap();
    let emu = Emulator::spawn(config, dir.path(), "arm").unwrap();
    (dir, emu)
}

fn host(emu: &Emulator) -> Host<SerialTransport> {
    let t = SerialTransport::open(emu.path().to_str().unwrap(), 115200).unwrap();
    Host::new(t, HostOptions::default())
}

/// Polls until `cond` holds or `limit` passes.
fn poll_until(
    h: &mut Host<SerialTransport>,
    limit: Duration,
    mut cond: impl FnMut(&Host<SerialTransport>) -> bool,
) {
    let start = Instant::now();
    while !cond(h) {
        assert!(
            start.elapsed() < limit,
            "condition not met within {limit:?}: {:?}",
            h.stats()
        );
        h.poll().unwrap();
    }
}

#[test]
fn probe_reads_identity_and_home_tip() {
    let (_dir, emu) = start(EmulatorConfig::default());
    let mut h = host(&emu);
    let dev = h.connect().unwrap().clone();
    assert_eq!(dev, DeviceInfo::reference_3dx());
    let s = h.poll().unwrap();
    let tip = s.pose.tip_mm();
    assert!(
        (tip - DVec3::new(54.20, -51.84, 212.20)).length() < 0.02,
        "{tip}"
    );
    h.close().unwrap();
    assert!(emu.control().violations().is_empty());
}

#[test]
fn pedal_press_with_bounce_captures_exactly_one_point() {
    let (_dir, emu) = start(EmulatorConfig::default());
    let mut h = host(&emu);
    h.connect().unwrap();
    let ctl = emu.control().clone();
    let target = DVec3::new(320.0, 30.0, 100.0);
    ctl.move_tip_to(target).unwrap();
    for _ in 0..5 {
        h.poll().unwrap();
    }
    let presser = std::thread::spawn(move || {
        ctl.press(1);
        std::thread::sleep(Duration::from_millis(30));
        ctl.release();
        std::thread::sleep(Duration::from_millis(3));
        ctl.press(1);
        std::thread::sleep(Duration::from_millis(150));
        ctl.release();
    });
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(300) {
        h.poll().unwrap();
    }
    presser.join().unwrap();
    assert_eq!(h.points().len(), 1);
    let p = DVec3::from_array(h.points()[0].tip_mm);
    assert!((p - target).length() < 0.5, "{p}");
}

#[test]
fn disconnect_and_reconnect_loses_nothing() {
    let (_dir, emu) = start(EmulatorConfig::default());
    let mut h = host(&emu);
    h.connect().unwrap();
    h.poll().unwrap();
    let ctl = emu.control().clone();
    let targets: Vec<DVec3> = (0..6)
        .map(|i| DVec3::new(280.0 + 10.0 * f64::from(i), -20.0, 90.0))
        .collect();
    let capture = |h: &mut Host<SerialTransport>, p: DVec3| {
        ctl.move_tip_to(p).unwrap();
        let n = h.points().len();
        ctl.press(2);
        poll_until(h, Duration::from_secs(5), |h| h.points().len() > n);
        ctl.release();
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(40) {
            h.poll().unwrap();
        }
    };
    for p in &targets[..3] {
        capture(&mut h, *p);
    }
    let before = h.points().to_vec();
    emu.control().inject(Fault::Disconnect {
        down_for: Duration::from_millis(400),
    });
    std::thread::sleep(Duration::from_millis(50));
    for p in &targets[3..] {
        capture(&mut h, *p);
    }
    assert_eq!(h.stats().reconnects, 1);
    assert_eq!(h.points().len(), 6);
    assert_eq!(&h.points()[..3], &before[..]);
    for (pt, t) in h.points().iter().zip(&targets) {
        assert!((DVec3::from_array(pt.tip_mm) - *t).length() < 0.5);
    }
    assert!(emu.control().violations().is_empty());
}

#[test]
fn a_scripted_operator_captures_each_target_once() {
    let (_dir, emu) = start(EmulatorConfig::default());
    let mut h = host(&emu);
    h.connect().unwrap();
    h.poll().unwrap();
    let targets = [
        DVec3::new(250.0, 60.0, 40.0),
        DVec3::new(330.0, -80.0, 150.0),
        DVec3::new(300.0, 0.0, 10.0),
    ];
    let ms = Duration::from_millis;
    let mut steps = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        steps.push(Step::MoveTo(*t));
        steps.push(Step::Wait(ms(20)));
        steps.push(Step::Press {
            buttons: 1 + (i as u8 % 2),
            hold: ms(60),
        });
        steps.push(Step::Wait(ms(40)));
    }
    steps.push(Step::Inject(Fault::Garbage(vec![0x01, 0x83, 0x7F])));
    let script = emu.control().run_script(steps);
    while !script.is_finished() {
        h.poll().unwrap();
    }
    script.join().unwrap().unwrap();
    h.poll().unwrap();
    assert_eq!(h.points().len(), 3);
    for (p, t) in h.points().iter().zip(&targets) {
        assert!((DVec3::from_array(p.tip_mm) - *t).length() < 0.5);
    }
}

#[test]
fn another_product_is_refused_clearly() {
    let mut device = DeviceInfo::reference_3dx();
    device.product_id = "PROB".into();
    let (_dir, emu) = start(EmulatorConfig {
        device,
        ..EmulatorConfig::default()
    });
    let err = host(&emu).connect().unwrap_err();
    let text = format!(
        "{err}: {}",
        std::error::Error::source(&err)
            .map(|s| s.to_string())
            .unwrap_or_default()
    );
    assert!(text.contains("PROB") && text.contains("MSCR"), "{text}");
}

#[test]
fn an_unknown_parameter_format_is_refused_clearly() {
    let mut device = DeviceInfo::reference_3dx();
    device.format = "Format DH9.9".into();
    let (_dir, emu) = start(EmulatorConfig {
        device,
        ..EmulatorConfig::default()
    });
    let err = host(&emu).connect().unwrap_err();
    let source = std::error::Error::source(&err)
        .map(|s| s.to_string())
        .unwrap_or_default();
    assert!(source.contains("Format DH9.9"), "{err}: {source}");
}
