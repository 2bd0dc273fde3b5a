//! Builds the canonical horse from its spec and prints its summary and stage timings.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("canonical/horse");
    let spec = canter::spec::Spec::load(&dir)?;
    let t = std::time::Instant::now();
    let last = std::sync::Mutex::new(String::new());
    let c = canter::canonical::build(&spec, &|s, f| {
        let mut l = last.lock().unwrap();
        if *l != s.label() && f == 0.0 {
            eprintln!("{:>8.2}s start {}", t.elapsed().as_secs_f64(), s.label());
            *l = s.label().to_string();
        }
    })?;
    eprintln!("built in {:?}", t.elapsed());
    println!("{}", serde_json::to_string_pretty(&c.info())?);
    Ok(())
}
