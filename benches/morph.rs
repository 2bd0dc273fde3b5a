//! Benchmarks of the component morph (§3): from 89 markers, and from a full tape sheet.
//! Target: the component stage under 10 ms (the paper: about a second). Run:
//! `cargo bench --bench morph`.

mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;

fn morph(c: &mut Criterion) {
    let (canonical, s) = common::canonical_and_draft();
    let markers: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
    let tape = canter::measure::tape(&s.truth);
    let mut g = c.benchmark_group("morph");
    g.sample_size(50);
    g.bench_function("components_from_markers", |b| {
        b.iter(|| canter::morph::from_markers(&canonical, &markers).expect("morph"))
    });
    g.bench_function("components_from_tape", |b| {
        b.iter(|| canter::morph::from_tape(&canonical, &tape).expect("morph"))
    });
    // The capture screen's check of a new point against the others (it must show CHECK
    // within 100 ms of the pedal): the 89th marker against 88, the costliest case.
    let pts_mm: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p * 1e3)).collect();
    let last = pts_mm.len() - 1;
    let p = s.markers[last] * 1e3;
    g.bench_function("capture_check_89th", |b| {
        b.iter(|| {
            canter::capture::predict::check(&canonical, &pts_mm, &[], last, p).expect("check")
        })
    });
    // The same as the screen runs it: the pedal's point into the capture state machine
    // (journal in memory), the CHECK it raises, and the screen drawn (100 x 32, ratatui's
    // TestBackend); then Backspace, so the next press is the 89th again.
    {
        use canter::capture::machine::{Capture, Event, SourceKind};
        use canter::capture::session::{Mode, Session};
        use canter::capture::source::SourceEvent;
        use canter::tui::keys::Key;
        let canonical = std::sync::Arc::new(canonical.clone());
        let mut session = Session::new(Mode::Markers);
        for (i, p) in pts_mm.iter().enumerate().take(last) {
            session.apply(&canter::capture::journal::Entry::Capture {
                id: session.ids[i].clone(),
                point_mm: p.expect("a point").to_array(),
                raw_mm: p.expect("a point").to_array(),
                base: 0,
            });
        }
        let (mut screen, _) = Capture::new(canonical, session, SourceKind::Arm, "arm".into(), None);
        let mut journal: Vec<canter::capture::journal::Entry> = Vec::new();
        // A resumed session with an arm asks for a touch first; trust the base instead.
        screen
            .handle(Event::Key(Key::Esc), &mut journal)
            .expect("journal");
        let mut terminal =
            ratatui::Terminal::new(ratatui::backend::TestBackend::new(100, 32)).expect("term");
        let off = p + DVec3::new(0.0, 80.0, 0.0);
        g.bench_function("capture_pedal_to_check_on_screen", |b| {
            b.iter(|| {
                journal.clear();
                let ev = Event::Source(SourceEvent::Tip(off, true));
                screen.handle(ev, &mut journal).expect("journal");
                screen
                    .handle(Event::Key(Key::Enter), &mut journal)
                    .expect("journal");
                assert!(screen.status().starts_with("CHECK"), "{}", screen.status());
                let view = screen.view();
                terminal
                    .draw(|f| canter::tui::draw(f, &view))
                    .expect("draw");
                screen
                    .handle(Event::Key(Key::Backspace), &mut journal)
                    .expect("journal");
            })
        });
    }
    g.finish();
}

criterion_group!(benches, morph);
criterion_main!(benches);
