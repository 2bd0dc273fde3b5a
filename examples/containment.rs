//! How far the components reach outside the skin: the canonical at rest, before and after
//! its skin is tucked over them; with `--walk`, two walk frames tucked round after round
//! (`canter animate --json` reports the walk's worst frame). Run:
//! `cargo run --release --example containment [-- --walk]`.

use glam::DVec3;

fn main() -> anyhow::Result<()> {
    let dir = env!("CARGO_MANIFEST_DIR");
    let canonical = canter::glb::read(&std::fs::read(format!("{dir}/canonical/horse.glb"))?)?;
    let o = canter::model::containment::components_outside(&canonical);
    println!("canonical at rest: {o:?}");
    // The rest skin tucked over its own bones.
    let mut skin = canonical.skin.mesh.positions.clone();
    let nb = canonical.skin.mesh.vertex_neighbours();
    let meshes: Vec<canter::geometry::TriMesh> = canonical
        .bone_meshes_world()
        .into_iter()
        .chain(canonical.tissue_meshes_world())
        .collect();
    let names: Vec<String> = canonical
        .bones
        .iter()
        .map(|b| format!("bone {}", b.name))
        .chain(
            canonical
                .tissues
                .iter()
                .map(|t| format!("tissue {}", t.name)),
        )
        .collect();
    let rigid: Vec<(&str, &[DVec3])> = names
        .iter()
        .zip(&meshes)
        .map(|(n, m)| (n.as_str(), &m.positions[..]))
        .collect();
    let t = canter::model::containment::tuck(
        &mut skin,
        &canonical.skin.mesh.triangles,
        &nb,
        &mut [],
        &[],
        &rigid,
    );
    println!(
        "tucked at rest: {} skin vertices moved (largest {:.1} mm): {:?}",
        t.skin_moved,
        t.skin_max_m * 1e3,
        t.outside
    );
    if std::env::args().any(|a| a == "--walk") {
        let options = canter::morph::skin::SkinOptions::paper(&canonical);
        let w = canter::anim::SkinWeights::new(&canonical, options)?;
        let gait = canter::anim::walk::Walk::new(&canonical)?;
        let frames = gait.frames(&canonical, 1, 30.0);
        for k in [5usize, 22] {
            let world = frames[k].pose.world(&canonical);
            let shapes = canonical.muscle_shapes(&world);
            let mut skin = w.deform(&canonical, &world, &shapes);
            let posed = canter::anim::baked(&canonical, &world, Vec::new());
            let meshes: Vec<canter::geometry::TriMesh> = posed
                .bone_meshes_world()
                .into_iter()
                .chain(posed.tissue_meshes_world())
                .collect();
            let rigid: Vec<(&str, &[DVec3])> = names
                .iter()
                .zip(&meshes)
                .map(|(n, m)| (n.as_str(), &m.positions[..]))
                .collect();
            for round in 0..4 {
                let t = canter::model::containment::tuck(
                    &mut skin,
                    &canonical.skin.mesh.triangles,
                    &nb,
                    &mut [],
                    &[],
                    &rigid,
                );
                println!(
                    "frame {k} round {round}: moved {} (max {:.1} mm): {:?}",
                    t.skin_moved,
                    t.skin_max_m * 1e3,
                    t.outside
                );
            }
        }
    }
    Ok(())
}
