//! The buckling comparison of docs/animation.md (§5.2, the paper's Figure 7e): three
//! joints of the canonical flexed strongly, the skin carried by the feature points and
//! the zone interpolation against every vertex attached rigidly to its nearest bone or
//! tissue. Prints the table and writes docs/images/buckling-knee.png.
//! Run: `cargo run --release --example buckling`.

use canter::anim::buckling::{nearest_segments, region, rigid_skin, surface_change};
use canter::anim::{Pose, SkinWeights};
use canter::morph::skin::SkinOptions;
use canter::render::{MeshColors, RenderOptions, Scene, SceneMesh, Shading, View};
use glam::DVec3;

/// A flexed joint: name, the segment at its centre, the turns (segment, degrees about
/// world +X: positive swings the distal part back) and the region's radius.
type Flex = (
    &'static str,
    &'static str,
    &'static [(&'static str, f64)],
    f64,
);

const JOINTS: [Flex; 3] = [
    (
        "knee (carpus) flexed 90°",
        "l_carpus",
        &[("l_carpus", 60.0), ("l_fore_cannon", 30.0)],
        0.15,
    ),
    ("hock flexed 50°", "l_tarsus", &[("l_tarsus", -50.0)], 0.15),
    (
        "fore fetlock flexed 70°",
        "l_fore_p1",
        &[("l_fore_p1", 70.0)],
        0.10,
    ),
];

fn main() -> anyhow::Result<()> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb");
    let model = canter::glb::read(&std::fs::read(path)?)?;
    let weights = SkinWeights::new(&model, SkinOptions::paper(&model))?;
    println!(
        "| joint | skin | edges | dihedral change median / p99, ° | creases | collapsed triangles |"
    );
    println!("|---|---|---|---|---|---|");
    let mut picture = None;
    for (name, centre, turns, radius) in JOINTS {
        let mut pose = Pose::rest(&model);
        for (seg, deg) in turns {
            let s = model
                .segment(seg)
                .ok_or_else(|| anyhow::anyhow!("no segment {seg}"))?;
            pose.turn(&model, s, DVec3::X, deg.to_radians());
        }
        let world = pose.world(&model);
        let shapes = model.muscle_shapes(&world);
        let smooth = weights.deform(&model, &world, &shapes);
        let c = model
            .segment(centre)
            .ok_or_else(|| anyhow::anyhow!("no segment {centre}"))?;
        let r = region(&model, c, radius).ok_or_else(|| anyhow::anyhow!("no region"))?;
        let rigid = rigid_skin(&model, &r, &nearest_segments(&model, &r), &world, &smooth)
            .ok_or_else(|| anyhow::anyhow!("rigid skin"))?;
        for (label, skin) in [
            ("rigid, nearest component", &rigid),
            ("features + interpolation", &smooth),
        ] {
            let s = surface_change(&model, &r, skin).ok_or_else(|| anyhow::anyhow!("surface"))?;
            println!(
                "| {name} | {label} | {} | {:.1} / {:.1} | {} | {} |",
                s.edges, s.dihedral_median_deg, s.dihedral_p99_deg, s.creases, s.collapsed
            );
        }
        if picture.is_none() {
            picture = Some((name, r, rigid, smooth));
        }
    }
    if let Some((name, r, rigid, smooth)) = picture {
        // The region and a margin around it, cut out of each skin, side by side.
        let knee = model
            .segment("l_carpus")
            .ok_or_else(|| anyhow::anyhow!("no knee"))?;
        let wide = region(&model, knee, 0.28).ok_or_else(|| anyhow::anyhow!("no region"))?;
        let view = |skin: &[DVec3], caption: String| {
            let tris: Vec<[u32; 3]> = wide
                .triangles
                .iter()
                .map(|&t| model.skin.mesh.triangles[t])
                .collect();
            let scene = Scene {
                meshes: vec![SceneMesh {
                    positions: skin.to_vec(),
                    triangles: tris,
                    colors: MeshColors::Uniform([150, 98, 62]),
                    shading: Shading::Flat,
                    opacity: 1.0,
                }],
                ..Default::default()
            };
            let opts = RenderOptions {
                width: 800,
                height: 800,
                view: View::Side,
                caption: Some(caption),
                ground: false,
                ..Default::default()
            };
            canter::render::render(&scene, &opts)
        };
        let (Some(a), Some(b)) = (
            surface_change(&model, &r, &rigid),
            surface_change(&model, &r, &smooth),
        ) else {
            anyhow::bail!("the skins do not fit the model");
        };
        let caption = |how: &str, s: canter::anim::buckling::SurfaceChange| {
            format!(
                "{}: {how}\ndihedral change p99 {:.0} deg, {} creases",
                name.replace('°', " deg"),
                s.dihedral_p99_deg,
                s.creases
            )
        };
        let img = view(&rigid, caption("rigid, nearest component", a))
            .beside(&view(&smooth, caption("features + interpolation", b)));
        let out = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/images/buckling-knee.png");
        std::fs::write(out, img.to_png()?)?;
        println!("wrote docs/images/buckling-knee.png");
    }
    Ok(())
}
