//! Prints the canonical's tape measurements.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb"))?;
    let c = canter::glb::read(&bytes)?;
    for (t, v) in canter::protocol::tape()
        .iter()
        .zip(canter::measure::tape(&c))
    {
        println!("{:28} {:?}", t.id, v.map(|x| (x * 1000.0).round() / 10.0));
    }
    Ok(())
}
