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
    g.finish();
}

criterion_group!(benches, morph);
criterion_main!(benches);
