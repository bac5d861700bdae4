//! Forward time of UniFuse R18 (CEE + SE) and Equi R18 at 1×3×512×1024 and 1×3×256×512, in
//! eval mode, on every compiled CPU backend (flex; ndarray with `--features ndarray`): median
//! seconds of 3 runs after a warm-up, GFLOP/s, and the peak resident memory of the case.
//!
//! Each case runs in a child process of its own so that its peak memory (`VmHWM`) is its own.
//! The cube strip is computed once outside the timing, as the reference's data loader does.
//!
//! Run: `cargo xtask bench model`.

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use burn::prelude::*;
use pano_model::{Backbone, NetConfig};

/// Forward FLOPs (2 per multiply-add, convolutions and linear layers), counted with
/// `torch.utils.flop_counter.FlopCounterMode` on the reference modules of
/// `tests/golden/pano_ref.py`; the issue quotes 124.6 GFLOP for UniFuse R18 at 512×1024.
const CASES: [(&str, usize, f64); 4] = [
    ("unifuse_r18", 512, 124.592),
    ("unifuse_r18", 256, 31.148),
    ("equi_r18", 512, 68.250),
    ("equi_r18", 256, 17.062),
];

const RUNS: usize = 3;

/// The environment variable that tells a child process which case to run.
const CASE_VAR: &str = "PANO_BENCH_MODEL_CASE";

fn devices() -> Vec<(&'static str, Device)> {
    #[allow(unused_mut)]
    let mut devices = vec![("flex", Device::flex())];
    #[cfg(feature = "ndarray")]
    #[allow(deprecated)]
    devices.push(("ndarray", Device::ndarray()));
    devices
}

fn run_case(backend: &str, device: &Device, case: usize) {
    let (name, h, gflop) = CASES[case];
    let config = match name {
        "unifuse_r18" => NetConfig::unifuse(Backbone::ResNet18),
        _ => NetConfig::equi(Backbone::ResNet18),
    };
    let net = config.with_size(h).init(device).expect("a valid size");
    let [equi, cube] = common::random_inputs(1, h, device);
    let secs = common::median_secs(RUNS, || {
        std::hint::black_box(net.forward(equi.clone(), cube.clone()).into_data());
    });
    let rss = common::peak_rss_mib().map_or("?".into(), |m| format!("{m:.0}"));
    println!(
        "{backend:8} {name:12} 1x3x{h}x{w}: {secs:7.3} s  {:6.1} GFLOP/s  peak RSS {rss} MiB",
        gflop / secs,
        w = 2 * h
    );
}

fn main() {
    pano_kernels::keep_freed_memory(); // as the `pano` binary does
    if let Ok(spec) = std::env::var(CASE_VAR) {
        let (backend, case) = spec.split_once(':').expect("backend:case");
        let case: usize = case.parse().expect("a case index");
        let (_, device) = devices()
            .into_iter()
            .find(|(b, _)| *b == backend)
            .expect("a compiled backend");
        run_case(backend, &device, case);
        return;
    }
    let exe = std::env::current_exe().expect("the bench executable");
    println!("forward, eval mode, median of {RUNS} runs after a warm-up");
    for (backend, _) in devices() {
        for case in 0..CASES.len() {
            let status = std::process::Command::new(&exe)
                .env(CASE_VAR, format!("{backend}:{case}"))
                .status()
                .expect("the bench re-runs itself");
            assert!(status.success(), "case {backend}:{case} failed");
        }
    }
}
