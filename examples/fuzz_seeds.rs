//! Writes the seed corpus of the fuzz targets (fuzz/seeds/TARGET/) from what canter ships:
//! the sheets, a journal, the spec files and a small model, so each target starts from
//! valid inputs and mutates them. `cargo run --release --example fuzz_seeds`.

use canter::bundled;
use std::path::Path;

fn write(target: &str, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    let dir = Path::new("fuzz/seeds").join(target);
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join(name), bytes)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let horse = bundled::canonical()?;
    let markers: String = std::iter::once("id,x,y,z,unit\n".to_string())
        .chain(horse.markers.iter().map(|m| {
            let p = m.position * 1000.0;
            format!("{},{:.1},{:.1},{:.1},mm\n", m.id, p.x, p.y, p.z)
        }))
        .collect();
    write("sheets", "markers.csv", markers.as_bytes())?;
    write("sheets", "pony-tape.csv", bundled::PONY_TAPE.as_bytes())?;
    write(
        "sheets",
        "hands.csv",
        b"id,value,unit\nwithers_height,14.2,hh\n\"heart_girth\",\"180\",cm\r\n# note\n",
    )?;

    let journal = concat!(
        "{\"event\":\"start\",\"mode\":\"markers\",\"source\":\"{\\\"typed\\\":null}\"}\n",
        "{\"event\":\"capture\",\"id\":\"muzzle\",\"point_mm\":[512.0,88.0,-140.0],\"raw_mm\":[512.0,88.0,-140.0],\"base\":0}\n",
        "{\"event\":\"skip\",\"id\":\"nasion\"}\n",
        "{\"event\":\"retake\",\"id\":\"muzzle\"}\n",
        "{\"event\":\"rebase_point\",\"id\":\"muzzle\",\"raw_mm\":[1.0,2.0,3.0]}\n",
        "{\"event\":\"rebase\",\"base\":1,\"transform\":[[1,0,0,5],[0,1,0,0],[0,0,1,0]],\"rms_mm\":0.4,\"markers\":[\"muzzle\"]}\n",
        "{\"event\":\"check\",\"id\":\"poll\",\"distance_mm\":80.0,\"limit_mm\":8.4}\n",
        "{\"event\":\"measurement\",\"id\":\"heart_girth\",\"value_m\":1.8,\"text\":\"180 cm\"}\n",
        "{\"event\":\"finish\"}\n",
    );
    write("journal", "session.jsonl", journal.as_bytes())?;

    for (k, (name, text)) in bundled::SPEC_FILES.iter().enumerate() {
        let mut bytes = vec![k as u8];
        bytes.extend(text.as_bytes());
        write("spec", name, &bytes)?;
    }

    // A small model: the horse's hierarchy, tissues and markers, without its skin and with
    // each bone cut to its first triangle (the whole canonical is 6 MB, too slow to mutate).
    let mut small = horse.clone();
    small.skin = Default::default();
    for b in &mut small.bones {
        let t = b.mesh.triangles.first().copied().unwrap_or([0, 0, 0]);
        let p: Vec<_> = t.iter().map(|&v| b.mesh.positions[v as usize]).collect();
        b.mesh = canter::geometry::TriMesh::new(p, vec![[0, 1, 2]]);
    }
    small.muscles.truncate(0);
    small.features.clear();
    small
        .markers
        .retain(|m| !matches!(m.anchor, canter::model::Anchor::Muscle { .. }));
    write("glb", "small.glb", &canter::glb::write(&small)?)?;

    let log = std::fs::read("protocols/sessions/draft-1to9.log")?;
    write("parsers", "session-head.log", &log[..log.len().min(8000)])?;
    write("parsers", "mus.txt", b"512.30, 88.00, -140.20\r\n1 2 3\n")?;
    write(
        "parsers",
        "fastrak.txt",
        b"01   12.345  -3.210   45.600  10.0  20.0  30.0\r\n",
    )?;
    println!("wrote fuzz/seeds/{{sheets,journal,spec,glb,parsers}}");
    Ok(())
}
