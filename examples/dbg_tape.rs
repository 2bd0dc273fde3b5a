use canter::synth::{Preset, SynthOptions, synth};
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb"))?;
    let c = canter::glb::read(&bytes)?;
    let s = synth(
        &c,
        &SynthOptions {
            preset: Preset::Pony,
            seed: 1,
            noise: 0.001,
            scale: 1.0,
        },
    );
    let tape = canter::measure::tape(&s.truth);
    let est = canter::morph::tape::estimate_markers(&c, &tape).unwrap();
    let m = canter::morph::from_tape(&c, &tape)?;
    let re = canter::measure::tape(&m.model);
    let ids = canter::protocol::markers();
    let ix = |id: &str| ids.iter().position(|k| k.id == id).unwrap();
    for (i, t) in canter::protocol::tape().iter().enumerate() {
        let l = &t.landmarks;
        let est_v = if l.len() == 2 && t.kind != "height" {
            Some(est[ix(&l[0])].distance(est[ix(&l[1])]))
        } else {
            None
        };
        println!(
            "{:26} entered {:?} est {:?} re {:?}",
            t.id,
            tape[i].map(|x| (x * 1000.0).round()),
            est_v.map(|x| (x * 1000.0).round()),
            re[i].map(|x| (x * 1000.0).round())
        );
    }
    let mut res: Vec<(f64, String, String)> = m
        .model
        .markers
        .iter()
        .zip(&m.markers)
        .map(|(a, b)| {
            (
                a.position.distance(*b),
                a.id.clone(),
                format!("{:?}", a.anchor).chars().take(40).collect(),
            )
        })
        .collect();
    res.sort_by(|a, b| b.0.total_cmp(&a.0));
    for r in &res[..12] {
        println!("residual {:.1} mm {} {}", r.0 * 1000.0, r.1, r.2);
    }
    for id in ["l_supraorbital", "l_tuber_coxae", "l_tuber_ischii"] {
        println!("{id}: anchor {:?}", c.marker(id).unwrap().anchor);
    }
    Ok(())
}
