//! The `canter` binary: parses the command line and runs it. Exit codes: 0 success,
//! 1 error (the cause chain is printed), 2 usage error.

#![deny(clippy::unwrap_used, clippy::panic)]

use clap::Parser;
use std::io::Write;

fn main() {
    let cli = canter::cli::Cli::parse();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let result = canter::cli::run(cli, &mut out).and_then(|()| out.flush().map_err(Into::into));
    if let Err(e) = result {
        // A closed pipe (`canter ... | head`) is not an error.
        let broken_pipe = e.chain().any(|c| {
            c.downcast_ref::<std::io::Error>()
                .map(std::io::Error::kind)
                .or_else(|| {
                    c.downcast_ref::<serde_json::Error>()
                        .and_then(serde_json::Error::io_error_kind)
                })
                == Some(std::io::ErrorKind::BrokenPipe)
        });
        if broken_pipe {
            std::process::exit(0);
        }
        let mut err = std::io::stderr().lock();
        let _ = writeln!(err, "error: {e}");
        for cause in e.chain().skip(1) {
            let _ = writeln!(err, "  caused by: {cause}");
        }
        std::process::exit(1);
    }
}
