//! Builds the canonical horse and renders a few views to /tmp/look-*.png.
use canter::render::{RenderOptions, View, render};
use canter::scene::{parse_layers, scene};
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("canonical/horse");
    let spec = canter::spec::Spec::load(&dir)?;
    let c = canter::canonical::build(&spec, &|_, _| {})?;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let views = args.first().cloned().unwrap_or("side".into());
    let layers = args.get(1).cloned().unwrap_or("skin".into());
    for v in views.split(',') {
        let view: View = v.parse()?;
        let img = render(
            &scene(&c, &parse_layers(&layers)?),
            &RenderOptions {
                view,
                width: 1400,
                height: 900,
                ..Default::default()
            },
        );
        let path = format!("/tmp/look-{v}-{}.png", layers.replace(',', "_"));
        std::fs::write(&path, img.to_png()?)?;
        println!("{path}");
    }
    Ok(())
}
