//! Benchmarks of posing the skin (§5.2) on the 84,782-vertex canonical: one walk frame
//! from the precomputed weight rows (target: under 16 ms median on two cores, real time
//! at 60 fps), the same frame by solving and evaluating every zone interpolant anew (what
//! the weights replace), and building the weights once per model. The weights' memory
//! (target: under 500 MB) is printed before the runs. And the skin's spatial queries that
//! each walk frame asks tens of thousands of times (docs/benchmarks.md, "The walk's
//! spatial queries"). Run: `cargo bench --bench anim`.

use canter::anim::SkinWeights;
use canter::anim::walk::Walk;
use canter::morph::skin::{SkinOptions, SkinRbf, Targets};
use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;

fn anim(c: &mut Criterion) {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb"))
        .expect("artifact");
    let model = canter::glb::read(&bytes).expect("load");
    let options = SkinOptions::paper(&model);
    let weights = SkinWeights::new(&model, options).expect("weights");
    println!(
        "weights: {:.1} MB in {} columns over {} vertices",
        weights.weight_bytes() as f64 / 1e6,
        weights.columns(),
        model.skin.mesh.positions.len()
    );
    let walk = Walk::new(&model).expect("walk");
    let frames = walk.frames(&model, 1, 30.0);
    // 40 % of the stride: the left fore early in stance, the others in stance or swing,
    // every limb away from rest.
    let pose = &frames[frames.len() * 2 / 5].pose;
    let world = pose.world(&model);
    let shapes = model.muscle_shapes(&world);
    let mut out = vec![DVec3::ZERO; model.skin.mesh.positions.len()];

    let mut g = c.benchmark_group("anim");
    g.sample_size(30);
    g.bench_function("skin_frame", |b| {
        b.iter(|| weights.deform_into(&model, &world, &shapes, &mut out))
    });
    g.bench_function("frame_with_muscles", |b| {
        b.iter(|| {
            let w = pose.world(&model);
            let s = model.muscle_shapes(&w);
            weights.deform_into(&model, &w, &s, &mut out)
        })
    });
    // The same skin by the morph's route: solve 19 zones for the posed feature points,
    // then evaluate every interpolant at its vertices.
    let rbf = SkinRbf::new(&model, options).expect("rbf");
    let rest = &model.skin.mesh.positions;
    let rest_world = model.rest_transforms();
    let rest_shapes = model.muscle_shapes(&rest_world);
    let features: Vec<DVec3> = model
        .features
        .iter()
        .map(|f| {
            let moved = f.anchor.position(&world, &shapes, &model.tissues)
                - f.anchor.position(&rest_world, &rest_shapes, &model.tissues);
            rest[f.vertex as usize] + moved
        })
        .collect();
    let targets = Targets {
        features,
        markers: vec![DVec3::ZERO; model.markers.len()],
    };
    g.bench_function("solve_and_evaluate_frame", |b| {
        b.iter(|| rbf.morph(&targets).expect("skin"))
    });
    g.sample_size(10);
    g.bench_function("build_weights", |b| {
        b.iter(|| SkinWeights::new(&model, options).expect("weights"))
    });
    g.finish();
}

/// The skin's side queries at rest: building them, a point's side by ray crossings for
/// every tissue vertex, and the whole measure of the components against the skin.
fn skin_side(c: &mut Criterion) {
    use canter::geometry::side::SurfaceSide;
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb"))
        .expect("artifact");
    let model = canter::glb::read(&bytes).expect("load");
    let side = SurfaceSide::new(&model.skin.mesh);
    let tissue: Vec<DVec3> = model
        .tissue_meshes_world()
        .into_iter()
        .flat_map(|m| m.positions)
        .collect();
    println!("{} tissue vertices", tissue.len());
    let mut g = c.benchmark_group("skin_side");
    g.sample_size(10);
    g.bench_function("build", |b| b.iter(|| SurfaceSide::new(&model.skin.mesh)));
    g.bench_function("outside_every_tissue_vertex", |b| {
        b.iter(|| tissue.iter().filter(|p| side.outside(**p)).count())
    });
    g.bench_function("components_outside", |b| {
        b.iter(|| canter::model::containment::components_outside(&model))
    });
    g.finish();
}

criterion_group!(benches, anim, skin_side);
criterion_main!(benches);
