//! How far the components reach outside the skin: the canonical at rest and the worst frame
//! of its walk (as `canter animate --json` reports it). Run:
//! `cargo run --release --example containment`.

fn main() -> anyhow::Result<()> {
    let dir = env!("CARGO_MANIFEST_DIR");
    let canonical = canter::glb::read(&std::fs::read(format!("{dir}/canonical/horse.glb"))?)?;
    let t = std::time::Instant::now();
    let o = canter::model::containment::components_outside(&canonical);
    println!(
        "canonical at rest: {o:?} ({:.0} ms)",
        t.elapsed().as_secs_f64() * 1e3
    );
    let options = canter::morph::skin::SkinOptions::paper(&canonical);
    let a = canter::export::gltf::walk(&canonical, options, 1, 30.0)?;
    println!("walk: {:?}", a.summary.components_outside_mm);
    Ok(())
}
