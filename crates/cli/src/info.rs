//! `pano info`: what a network is and how big, from flags or from a checkpoint.

use std::path::PathBuf;

use anyhow::Result;
use burn::prelude::Device;
use clap::Args;
use pano_model::weights::load_checkpoint;
use pano_model::{Backbone, FusionKind, NetConfig, NetKind};

/// Arguments of `pano info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Describe this checkpoint (ours or a reference `model.pth`) instead of the flags.
    #[arg(long, conflicts_with_all = ["net", "backbone", "fusion", "no_se", "height"])]
    checkpoint: Option<PathBuf>,
    /// Network: unifuse or equi.
    #[arg(long, default_value = "unifuse")]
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
        Some(path) => load_checkpoint(path, &device)?,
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
    println!("config: {}", serde_json::to_string(&config)?);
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
    }
}
