//! Benchmarks of the canonical horse: building it from its spec, and loading the committed
//! GLB. Targets (issue "canonical layered horse"): build under 20 s, load under 200 ms, on
//! the 2-core reference machine, release build. Run: `cargo bench --bench canonical`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::path::Path;
use std::time::Duration;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn build(c: &mut Criterion) {
    let spec = canter::spec::Spec::load(&root().join("canonical/horse")).expect("spec");
    let mut g = c.benchmark_group("canonical");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(60))
        .warm_up_time(Duration::from_secs(1));
    g.bench_function("build", |b| {
        b.iter(|| canter::canonical::build(&spec, &|_, _| {}).expect("build"))
    });
    g.finish();
}

fn load(c: &mut Criterion) {
    let bytes = std::fs::read(root().join("canonical/horse.glb")).expect("artifact");
    let mut g = c.benchmark_group("canonical");
    g.sample_size(20);
    g.bench_function("load_glb", |b| {
        b.iter(|| canter::glb::read(&bytes).expect("load"))
    });
    g.bench_function("validate", |b| {
        let m = canter::glb::read(&bytes).expect("load");
        b.iter(|| canter::model::validate(&m).expect("valid"))
    });
    g.bench_function("write_glb", |b| {
        let m = canter::glb::read(&bytes).expect("load");
        b.iter(|| canter::glb::write(&m).expect("write"))
    });
    g.finish();
}

criterion_group!(benches, build, load);
criterion_main!(benches);
