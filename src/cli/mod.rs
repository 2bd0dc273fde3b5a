//! The `canter` command line: argument structs (syntax only) and one `run` per command,
//! each writing to the `out` it is given. All the work is done by library functions.

pub mod animate;
pub mod args;
mod canonical;
pub mod capture;
mod demo;
pub mod digitizer;
pub mod export;
pub mod morph;
mod paths;
pub mod protocols;
mod render;

pub use args::{Cli, Command};

use std::io::Write;

/// Runs the parsed command line.
pub fn run(cli: Cli, out: &mut dyn Write) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(a) => demo::run(&a, out),
        Command::Canonical(c) => canonical::run(c, out),
        Command::Render(a) => render::run(&a, out),
        Command::Ports(a) => digitizer::run_ports(&a, out),
        Command::Digitizer(c) => digitizer::run_digitizer(&c, out),
        Command::Replay(a) => digitizer::run_replay(&a, out),
        Command::Markers(a) => protocols::run_markers(&a, out),
        Command::Measurements(a) => protocols::run_measurements(&a, out),
        Command::Morph(a) => morph::run_morph(&a, out),
        Command::Report(a) => morph::run_report(&a, out),
        Command::Capture(a) => capture::run(&a, out),
        Command::Synth(a) => morph::run_synth(&a, out),
        Command::Animate(a) => animate::run(&a, out),
        Command::Export(a) => export::run(&a, out),
    }
}
