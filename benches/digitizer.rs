//! Digitizer speed over a real pty at 115200 baud (issue 5, "Speed"): polled packets per
//! second (target >= 200/s) and pedal-press-to-captured-point latency (target < 20 ms).
//! Plain std timing, medians over repeated runs. Run: `cargo bench --bench digitizer`.
//!
//! A pty does not pace bytes at the baud rate, so the first pass bounds the host's own cost;
//! the second has the emulator sleep 10 bit times per byte (request and reply, about 1.3 ms
//! for a 0x03 poll at 115200) as a real line would.

use canter::digitizer::emulator::{Emulator, EmulatorConfig};
use canter::digitizer::serial::{Host, HostOptions, SerialTransport};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    run("pty, unpaced", None);
    run("pty paced like a 115200-baud line", Some(115200));
}

fn run(label: &str, pace_baud: Option<u32>) {
    let dir = std::env::temp_dir().join(format!("canter-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let config = EmulatorConfig {
        pace_baud,
        ..EmulatorConfig::default()
    };
    let emu = Emulator::spawn(config, &dir, "arm").expect("pty");
    let port = emu.path().to_string_lossy().into_owned();
    let transport = SerialTransport::open(&port, 115200).expect("open pty");
    let mut host = Host::new(transport, HostOptions::default());
    host.connect().expect("sign-on");
    for _ in 0..200 {
        host.poll().expect("warm-up poll");
    }

    let (runs, polls) = (9, 2000);
    let mut rates: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..polls {
                host.poll().expect("poll");
            }
            f64::from(polls) / t.elapsed().as_secs_f64()
        })
        .collect();
    let min_rate = rates.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "[{label}] poll rate: median {:.0} packets/s (min {:.0}) over {runs} runs of {polls} polls of 0x03, port opened at 115200 baud (target >= 200/s)",
        median(&mut rates),
        min_rate
    );

    let ctl = emu.control().clone();
    let trials = 41;
    let mut lat = Vec::with_capacity(trials);
    for i in 0..trials {
        let pressed_at = Arc::new(Mutex::new(None::<Instant>));
        let presser = {
            let (ctl, pressed_at) = (ctl.clone(), pressed_at.clone());
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(20 + (i as u64 * 7) % 23));
                *pressed_at.lock().expect("lock") = Some(Instant::now());
                ctl.press(1);
            })
        };
        let n = host.points().len();
        while host.points().len() == n {
            host.poll().expect("poll");
        }
        let captured = Instant::now();
        presser.join().expect("presser");
        let pressed = pressed_at.lock().expect("lock").expect("pressed");
        lat.push(captured.duration_since(pressed).as_secs_f64() * 1000.0);
        ctl.release();
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(40) {
            host.poll().expect("poll");
        }
    }
    let max = lat.iter().copied().fold(0.0, f64::max);
    println!(
        "[{label}] pedal latency: median {:.3} ms (max {:.3} ms) over {trials} presses, press to captured point (target < 20 ms)",
        median(&mut lat),
        max
    );
    host.close().expect("close");
    emu.stop();
    let _ = std::fs::remove_dir_all(&dir);
}
