//! The `pano` command line: cubemap conversion, prediction, point-cloud pictures, data checks,
//! training and evaluation. Errors are printed as one line, with their causes
//! ([`pano_data::describe`]), and give a non-zero exit.

mod backend;
mod choice;
mod cubemap;
mod data;
mod info;
mod output;
mod panorama;
mod predict;
mod progress;
mod render;
mod score;
mod train;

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
    /// Train a network (default: UniFuse R18 on the embedded synthetic rooms, CPU, minutes).
    Train(Box<train::TrainArgs>),
    /// Evaluate a checkpoint or run: the nine metrics, per image, as the reference's evaluate.py.
    Eval(Box<train::EvalArgs>),
    /// Predict depth of panoramas with a checkpoint (ours or a reference `model.pth`).
    Predict(predict::PredictArgs),
    /// Render a PLY point cloud to a PNG picture, seen from outside (a dollhouse view).
    Render(render::RenderArgs),
    /// Describe a network: its architecture and trainable-parameter count (as the paper counts).
    Info(info::InfoArgs),
    /// Dataset tools: check a copy of a dataset, preview what the loader produces, synthesize
    /// stand-in copies, prepare the official downloads.
    Data(data::DataArgs),
    /// Convert an equirectangular panorama to a cubemap (strip F R B L U D, dice, or six faces).
    E2c(cubemap::E2cArgs),
    /// Convert a cubemap (strip or dice) back to an equirectangular panorama.
    C2e(cubemap::C2eArgs),
}

fn main() {
    // Before the first tensor: large tensors reuse freed memory instead of fresh pages.
    pano_kernels::keep_freed_memory();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::E2c(args) => cubemap::e2c(args),
        Command::C2e(args) => cubemap::c2e(args),
        Command::Info(args) => info::run(args),
        Command::Predict(args) => predict::run(args),
        Command::Render(args) => render::run(args),
        Command::Train(args) => train::run_train(*args),
        Command::Eval(args) => train::run_eval(*args),
        Command::Data(args) => data::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {}", pano_data::describe(err.as_ref()));
        std::process::exit(1);
    }
}
