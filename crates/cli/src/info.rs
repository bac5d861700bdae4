//! `pano info`: what a network is and how big, from flags or from a checkpoint.

use std::path::PathBuf;

use anyhow::Result;
use burn::prelude::{Device, Tensor};
use burn::tensor::Distribution;
use clap::Args;
use pano_model::checkpoint::load_model;
use pano_model::{Backbone, FusionKind, NetConfig, NetKind};

use crate::backend::Backend;
use crate::choice;

/// Arguments of `pano info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Describe this checkpoint (ours or a reference `model.pth`) instead of the flags.
    #[arg(long, conflicts_with_all = ["net", "backbone", "fusion", "no_se", "height"])]
    checkpoint: Option<PathBuf>,
    /// Network.
    #[arg(long, default_value = "unifuse", value_parser = choice::net())]
    net: NetKind,
    /// Encoder: resnet18, resnet34, resnet50, resnet101, resnet152, mobilenetv2.
    #[arg(long, default_value = "resnet18")]
    backbone: Backbone,
    /// UniFuse fusion: cee, cat, biproj.
    #[arg(long, default_value = "cee")]
    fusion: FusionKind,
    /// CEE fusion without squeeze-and-excitation.
    #[arg(long)]
    no_se: bool,
    /// Input height (the width is twice that).
    #[arg(long, default_value_t = 512)]
    height: usize,
    /// Also time the forward pass of a random panorama (one warm-up call, then the median of
    /// --runs calls) and report the peak memory.
    #[arg(long)]
    measure: bool,
    /// Timed forward passes of --measure, after the warm-up.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    runs: u32,
    /// Backend for `--measure`.
    #[arg(long, value_enum, default_value_t)]
    backend: Backend,
}

/// Peak resident memory of this process so far, MiB (Linux `VmHWM`).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kib: f64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kib / 1024.0)
}

/// `1234567` → `1,234,567`.
fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// One line naming the architecture, e.g. `UniFuse resnet18, fusion cee with SE, 512×1024`.
fn describe(config: &NetConfig) -> String {
    let fusion = match (config.net, config.fusion) {
        (NetKind::Equi, _) => String::new(),
        (_, FusionKind::Cee) if config.se => ", fusion cee with SE".to_string(),
        (_, FusionKind::Cee) => ", fusion cee without SE".to_string(),
        (_, kind) => format!(", fusion {kind}"),
    };
    format!(
        "{} {}{fusion}, {}×{}",
        config.net, config.backbone, config.height, config.width
    )
}

#[allow(clippy::print_stdout)] // the description is the command's output
pub fn run(args: InfoArgs) -> Result<()> {
    // The flex device only builds the modules; parameters stay lazy for counting.
    let device = Device::flex();
    let (config, net) = match &args.checkpoint {
        Some(path) => {
            // A plain state dict: the network Depth Anywhere's checkpoints hold, at 512×1024.
            let (config, net, _) = load_model(path, &device, &NetConfig::unifuse_resnet18())?;
            (config, net)
        }
        None => {
            let config = NetConfig::new(args.net, args.backbone)
                .with_fusion(args.fusion)
                .with_se(!args.no_se)
                .with_size(args.height);
            let net = config.init(&device)?;
            (config, net)
        }
    };
    println!("{}", describe(&config));
    println!(
        "trainable parameters: {} (BatchNorm affine included; running statistics, max_depth \
         and C2E maps excluded, as the paper counts)",
        thousands(net.trainable_params())
    );
    let weights_mib = net.trainable_params() as f64 * 4.0 / (1024.0 * 1024.0);
    println!(
        "forward: {:.1} GFLOP per sample (PyTorch flop_counter convention); weights {weights_mib:.0} MiB in f32",
        net.flops() / 1e9
    );
    println!("config: {}", config_json(&config)?);
    if args.measure {
        measure(&config, args.backend, args.runs)?;
    }
    Ok(())
}

/// The configuration as JSON with only the fields the network has (Equi has no fusion or SE).
fn config_json(config: &NetConfig) -> Result<String> {
    let mut json = serde_json::to_value(config)?;
    if let (NetKind::Equi, Some(fields)) = (config.net, json.as_object_mut()) {
        fields.remove("fusion");
        fields.remove("se");
    }
    Ok(json.to_string())
}

/// The median of `secs` (the upper middle value for an even count).
fn median(mut secs: Vec<f64>) -> f64 {
    secs.sort_by(f64::total_cmp);
    secs[secs.len() / 2]
}

/// Time the forward pass of a random panorama on `backend`: one warm-up call, then `runs`
/// timed ones; print their median and range, and the peak memory.
#[allow(clippy::print_stdout)] // part of the command's output
fn measure(config: &NetConfig, backend: Backend, runs: u32) -> Result<()> {
    let device = backend.device()?;
    let net = config.init(&device)?;
    let input = || {
        Tensor::<4>::random(
            [1, 3, config.height, config.width],
            Distribution::Normal(0.0, 1.0),
            &device,
        )
    };
    let before = peak_rss_mib();
    let time = || {
        let x = input();
        let start = std::time::Instant::now();
        drop(net.forward_equi(x).into_data());
        start.elapsed().as_secs_f64()
    };
    let warm_up = time();
    let secs: Vec<f64> = (0..runs).map(|_| time()).collect();
    let (lo, hi) = secs.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &s| {
        (lo.min(s), hi.max(s))
    });
    let mid = median(secs);
    let peak = peak_rss_mib().map_or("unknown".into(), |p| {
        format!(
            "{p:.0} MiB (before the passes {:.0} MiB)",
            before.unwrap_or(0.0)
        )
    });
    println!(
        "measured on {backend:?}: forward median {mid:.3} s of {runs} runs (range {lo:.3}–{hi:.3} \
         s; {:.1} GFLOP/s) after a warm-up call of {warm_up:.3} s; peak RSS {peak}",
        net.flops() / 1e9 / mid
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_counts_and_names() {
        assert_eq!(thousands(30_263_281), "30,263,281");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1000), "1,000");
        let config = NetConfig::unifuse(Backbone::ResNet18).with_size(256);
        assert_eq!(
            describe(&config),
            "UniFuse resnet18, fusion cee with SE, 256×512"
        );
        let config = NetConfig::equi(Backbone::MobileNetV2);
        assert_eq!(describe(&config), "Equi mobilenetv2, 512×1024");
        let json = config_json(&config).unwrap();
        assert!(
            !json.contains("fusion") && !json.contains("\"se\""),
            "{json}"
        );
        assert!(json.contains("\"backbone\""), "{json}");
        let unifuse = config_json(&NetConfig::unifuse(Backbone::ResNet18)).unwrap();
        assert!(
            unifuse.contains("fusion") && unifuse.contains("\"se\""),
            "{unifuse}"
        );
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 3.0);
    }
}
