use canter::geometry::Bvh;
use canter::morph::skin::{SkinOptions, SkinRbf};
use canter::synth::posture::Posture;
use canter::synth::*;
fn main() {
    let root = env!("CARGO_MANIFEST_DIR");
    let c =
        canter::glb::read(&std::fs::read(format!("{root}/canonical/horse.glb")).unwrap()).unwrap();
    let spec =
        canter::spec::Spec::load(std::path::Path::new(&format!("{root}/canonical/horse"))).unwrap();
    let r = spec.resolve().unwrap();
    let src = SkinSource::new(&r, &spec.creature.skin);
    let name = std::env::args().nth(1).unwrap_or("standing".into());
    let preset: Preset = std::env::args()
        .nth(2)
        .unwrap_or("riding".into())
        .parse()
        .unwrap();
    let p = Posture::named(&name, &c).unwrap();
    let s = synth_posed(
        &c,
        src,
        &SynthOptions {
            preset,
            seed: 1,
            noise: 1e-3,
            scale: 1.0,
        },
        &p,
    )
    .unwrap();
    let rbf = SkinRbf::new(&c, SkinOptions::paper(&c)).unwrap();
    let pts: Vec<_> = s.markers.iter().map(|q| Some(*q)).collect();
    let mut m = canter::morph::from_markers(&c, &pts).unwrap();
    canter::morph::morph_skin(&rbf, &mut m).unwrap();
    let bl = s.truth.body_length();
    let tb = Bvh::new(&s.truth.skin.mesh);
    let mb = Bvh::new(&m.model.skin.mesh);
    let mut hist = std::collections::BTreeMap::new();
    for (v, p) in m.model.skin.mesh.positions.iter().enumerate() {
        let d = tb.closest_point(*p, 10.0).unwrap().distance;
        if d > 0.03 * bl {
            *hist
                .entry(format!(
                    "morph->truth {}",
                    c.zones[c.skin.zone[v] as usize].name
                ))
                .or_insert(0) += 1;
        }
    }
    for (v, p) in s.truth.skin.mesh.positions.iter().enumerate() {
        let d = mb.closest_point(*p, 10.0).unwrap().distance;
        if d > 0.03 * bl {
            *hist
                .entry(format!(
                    "truth->morph {} y<{:.1}",
                    c.zones[s.truth.skin.zone[v] as usize].name,
                    (p.y * 5.0).ceil() / 5.0
                ))
                .or_insert(0) += 1;
        }
    }
    println!(
        "verts morph {} truth {}",
        m.model.skin.mesh.positions.len(),
        s.truth.skin.mesh.positions.len()
    );
    for (k, n) in hist {
        println!("{k}: {n}");
    }
}
