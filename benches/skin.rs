//! Benchmarks of the skin morph (§4) and the fit report (§5.1) on the 84,782-vertex
//! canonical, and of the dense solve behind them (faer against nalgebra). Targets: skin
//! stage under 150 ms, full morph under 200 ms, leave-one-out report under 1 s. Run:
//! `cargo bench --bench skin`; medians in target/criterion/*/new/estimates.json.

use canter::morph::skin::{SkinOptions, SkinRbf, Targets};
use canter::rbf::{Kernel, RbfSystem};
use canter::report::{self, Flagging};
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;

fn skin(c: &mut Criterion) {
    let (canonical, s) = common::canonical_and_draft();
    let markers: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
    let options = SkinOptions::paper(&canonical);
    let rbf = SkinRbf::new(&canonical, options).expect("rbf");
    let components = canter::morph::from_markers(&canonical, &markers).expect("morph");
    let mut g = c.benchmark_group("skin");
    g.sample_size(20);
    // The zone systems: built and factorised once per canonical and options.
    g.bench_function("factorise_zones", |b| {
        b.iter(|| SkinRbf::new(&canonical, options).expect("rbf"))
    });
    // The skin stage of a morph: feature targets, 19 solves, 84,782 evaluations.
    g.bench_function("morph_skin", |b| {
        b.iter(|| {
            let t = Targets::of(&components.model, &components.markers);
            rbf.morph(&t).expect("skin")
        })
    });
    // A whole morph from 89 markers, components and skin.
    g.bench_function("full_morph", |b| {
        b.iter(|| {
            let mut m = canter::morph::from_markers(&canonical, &markers).expect("morph");
            canter::morph::morph_skin(&rbf, &mut m).expect("skin");
            m
        })
    });
    // Mending a mid-stride skin where its bends squash it (part of `morph_skin`).
    let walking = common::walking(&canonical);
    let pts: Vec<Option<DVec3>> = walking.markers.iter().map(|p| Some(*p)).collect();
    let stride = canter::morph::from_markers(&canonical, &pts).expect("morph");
    let raw = rbf
        .morph(&Targets::of(&stride.model, &stride.markers))
        .expect("skin");
    g.bench_function("mend_walk_frame", |b| {
        b.iter(|| {
            let mut p = raw.clone();
            rbf.mend(&mut p)
        })
    });
    // A tape morph fitted to its sheet (the draft's 30 measurements, and the bundled pony
    // sheet's 9), then its skin morphed and mended; then the whole library morph with the
    // leave-one-out report.
    let draft_tape = canter::measure::tape(&s.truth);
    let pony = canter::input::load_tape(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/protocols/examples/pony-tape.csv"
        )
        .as_ref(),
    )
    .expect("pony sheet");
    let pony: Vec<Option<f64>> = pony.iter().map(|(_, v)| v).collect();
    for (name, sheet) in [("draft_30", &draft_tape), ("pony_9", &pony)] {
        g.bench_function(format!("sheet_fit_{name}"), |b| {
            b.iter(|| {
                let mut fit =
                    canter::morph::sheet_fit::fit_sheet(&canonical, &rbf, sheet).expect("fit");
                canter::morph::morph_skin(&rbf, &mut fit.morph).expect("skin");
                fit
            })
        });
        let input = report::Input::Tape(sheet.clone());
        g.bench_function(format!("tape_morph_with_report_{name}"), |b| {
            b.iter(|| report::morph_input(&canonical, &rbf, &input, name, 0.0).expect("morph"))
        });
    }
    g.bench_function("full_morph_walk_frame", |b| {
        b.iter(|| {
            let mut m = canter::morph::from_markers(&canonical, &pts).expect("morph");
            canter::morph::morph_skin(&rbf, &mut m).expect("skin");
            m
        })
    });
    let mut full = components.clone();
    canter::morph::morph_skin(&rbf, &mut full).expect("skin");
    g.bench_function("leave_one_out_report", |b| {
        b.iter(|| report::marker_fits(&canonical, &rbf, &full, Flagging::default()))
    });
    // The same with the morph's default smoothing (`SkinOptions::morph`), side by side.
    let smoothed = SkinRbf::new(&canonical, SkinOptions::morph(&canonical)).expect("rbf");
    g.bench_function("factorise_zones_smoothed", |b| {
        b.iter(|| SkinRbf::new(&canonical, SkinOptions::morph(&canonical)).expect("rbf"))
    });
    g.bench_function("full_morph_smoothed", |b| {
        b.iter(|| {
            let mut m = canter::morph::from_markers(&canonical, &markers).expect("morph");
            canter::morph::morph_skin(&smoothed, &mut m).expect("skin");
            m
        })
    });
    let mut full = components.clone();
    canter::morph::morph_skin(&smoothed, &mut full).expect("skin");
    g.bench_function("leave_one_out_report_smoothed", |b| {
        b.iter(|| report::marker_fits(&canonical, &smoothed, &full, Flagging::default()))
    });
    g.finish();

    // The dense solve of the largest zone (barrel, 895 centres): faer's Cholesky with
    // the Schur complement (what canter uses) against nalgebra's LU and Cholesky of the
    // bordered system.
    let zone = rbf
        .zones
        .iter()
        .max_by_key(|z| z.centres.len())
        .expect("zones");
    let pts: Vec<DVec3> = zone
        .centres
        .iter()
        .map(|c| match *c {
            canter::morph::skin::Centre::Feature(i) => {
                canonical.skin.mesh.positions[canonical.features[i].vertex as usize]
            }
            canter::morph::skin::Centre::Marker(i) => canonical.markers[i].position,
        })
        .collect();
    let kernel = Kernel::Soliton(canonical.body_length() / 6.0);
    let values: Vec<DVec3> = pts
        .iter()
        .map(|p| DVec3::new(p.x.sin(), p.y, p.z * 0.5))
        .collect();
    let mut g = c.benchmark_group("solve");
    g.sample_size(20);
    g.bench_function(format!("faer_cholesky_schur_{}", pts.len()), |b| {
        b.iter(|| {
            RbfSystem::new(&pts, kernel, true)
                .expect("system")
                .solve(&values)
                .expect("solve")
        })
    });
    let n = pts.len();
    let kmat = nalgebra::DMatrix::<f64>::from_fn(n, n, |i, j| kernel.eval(pts[i].distance(pts[j])));
    let full = nalgebra::DMatrix::<f64>::from_fn(n + 4, n + 4, |i, j| match (i < n, j < n) {
        (true, true) => kmat[(i, j)],
        (true, false) => poly(pts[i], j - n),
        (false, true) => poly(pts[j], i - n),
        _ => 0.0,
    });
    let rhs =
        nalgebra::DMatrix::<f64>::from_fn(n + 4, 3, |i, j| if i < n { values[i][j] } else { 0.0 });
    g.bench_function(format!("nalgebra_lu_{}", pts.len()), |b| {
        b.iter(|| full.clone().lu().solve(&rhs).expect("solve"))
    });
    g.bench_function(format!("nalgebra_cholesky_kernel_{}", pts.len()), |b| {
        b.iter(|| {
            kmat.clone()
                .cholesky()
                .expect("pd")
                .solve(&rhs.rows(0, n).into_owned())
        })
    });
    g.finish();
}

fn poly(p: DVec3, j: usize) -> f64 {
    [1.0, p.x, p.y, p.z][j]
}

criterion_group!(benches, skin);
criterion_main!(benches);
