//! `pano predict` throughput on a folder at 512×1024: UniFuse R18 (CEE + SE, the released
//! checkpoints' network; random weights) on synthetic room panoramas, every output format.
//!
//! The binary runs twice, on 1 and on `IMAGES` panoramas, and the figure is the marginal rate
//! `(IMAGES − 1) / (t_IMAGES − t_1)`, which leaves out starting up and loading the model. The
//! binary's own summary (per-image seconds of loading, network and writing, which overlap) is
//! printed too. Run: `cargo xtask bench predict`.

#![allow(missing_docs, clippy::print_stdout)]

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use burn::prelude::Device;
use pano_data::io::write_rgb;
use pano_data::synthetic::Scene;
use pano_model::NetConfig;
use pano_model::weights::save_net;
use pano_testkit::temp_dir;

const IMAGES: usize = 4;
const HEIGHT: usize = 512;

/// Seconds `pano predict` takes on the panoramas in `inputs`, and its summary line.
fn predict(ckpt: &Path, inputs: &Path, out: &Path) -> (f64, String) {
    let start = Instant::now();
    let run = Command::new(env!("CARGO_BIN_EXE_pano"))
        .args(["predict", "--checkpoint"])
        .arg(ckpt)
        .arg(inputs)
        .arg("-o")
        .arg(out)
        .args(["--format", "npy,png16,colour,ply"])
        .output()
        .expect("the pano binary runs");
    let secs = start.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "pano predict failed: {err}");
    let summary = err
        .lines()
        .find(|l| l.starts_with("wrote "))
        .unwrap_or("")
        .to_string();
    (secs, summary)
}

fn main() {
    pano_kernels::keep_freed_memory(); // as the `pano` binary does
    // Removed when it goes out of scope, also when the bench panics.
    let tmp = temp_dir("bench-predict");
    let dir = tmp.path();
    let (one, many) = (dir.join("one"), dir.join("many"));
    std::fs::create_dir_all(&one).unwrap();
    std::fs::create_dir_all(&many).unwrap();
    let config = NetConfig::unifuse_resnet18().with_size(HEIGHT);
    let ckpt = dir.join("unifuse_r18.bpk");
    save_net(&config.init(&Device::flex()).unwrap(), &config, None, &ckpt).unwrap();
    for i in 0..IMAGES {
        let (rgb, _) = Scene::generate(1, i as u64).render(HEIGHT, 2 * HEIGHT);
        write_rgb(&many.join(format!("room{i}.png")), &rgb).unwrap();
        if i == 0 {
            write_rgb(&one.join("room0.png"), &rgb).unwrap();
        }
    }
    let (t1, _) = predict(&ckpt, &one, &dir.join("out1"));
    let (tn, summary) = predict(&ckpt, &many, &dir.join("outn"));
    println!(
        "pano predict, UniFuse R18 CEE+SE at {HEIGHT}×{}, npy+png16+colour+ply: 1 image {t1:.1} s, \
         {IMAGES} images {tn:.1} s → {:.3} images/s ({:.2} s per image) after start-up",
        2 * HEIGHT,
        (IMAGES - 1) as f64 / (tn - t1),
        (tn - t1) / (IMAGES - 1) as f64
    );
    println!("  the binary's summary: {summary}");
}
