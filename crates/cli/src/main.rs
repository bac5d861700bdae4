//! The `pano` command line: cubemap conversion, and (as they land) prediction, data checks,
//! training and evaluation. Errors are printed as one line and give a non-zero exit.

mod backend;
mod cubemap;

use clap::{Parser, Subcommand};

/// pano: 360° panorama depth estimation (UniFuse) on Burn.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Convert an equirectangular panorama to a cubemap (strip F R B L U D, dice, or six faces).
    E2c(cubemap::E2cArgs),
    /// Convert a cubemap (strip or dice) back to an equirectangular panorama.
    C2e(cubemap::C2eArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::E2c(args) => cubemap::e2c(args),
        Command::C2e(args) => cubemap::c2e(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
