//! `cargo xtask bench data` (or `cargo bench -p pano-tests --bench data`): samples per second of
//! the data pipeline at 512×1024 with all augmentations (yaw roll, flip, colour jitter), from
//! files in the Matterport3D layout (JPEG RGB + uint16 PNG depth, written here from rendered
//! scenes) and from the synthetic renderer, through the full [`Loader`] on the CPU (`flex`)
//! device. Plain `std::time`; no criterion.
//!
//! Environment: `PANO_BENCH_WORKERS` (default: the number of CPUs), `PANO_BENCH_SAMPLES`
//! (default 48), `PANO_BENCH_ONLY` (`render`, `files` or `synthetic`: run one part).

use std::path::Path;
use std::time::Instant;

use burn::prelude::Device;
use pano_data::io::{DepthFormat, write_depth, write_rgb};
use pano_data::resize::{Filter, resize};
use pano_data::synthetic::Scene;
use pano_data::{
    CubeStrip, DatasetKind, Loader, LoaderConfig, OpenOptions, Split, SplitSpec, SyntheticSplits,
    open,
};
use pano_testkit::temp_dir;

const H: usize = 512;
const W: usize = 1024;
const BATCH: usize = 4;

/// CPU seconds (user + system) used by this process so far, from `/proc/self/stat` (Linux);
/// `None` elsewhere. The project machine is shared, so samples per CPU-second say more than
/// wall time about what two idle cores would do.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0) // USER_HZ is 100 on Linux
}

fn env(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Write `n` Matterport3D-layout samples of `h × 2h` under `root`, and the split list.
fn write_matterport(root: &Path, n: usize, h: usize) -> std::path::PathBuf {
    let scene_dir = "bench0000000";
    std::fs::create_dir_all(root.join(scene_dir).join("pano_skybox_color")).unwrap();
    std::fs::create_dir_all(root.join(scene_dir).join("pano_depth")).unwrap();
    let mut list = String::new();
    for i in 0..n {
        let (rgb, depth) = Scene::generate(99, i as u64).render(H, W);
        let (rgb, depth) = if h == H {
            (rgb, depth)
        } else {
            (
                resize(&rgb, h, 2 * h, Filter::Linear),
                resize(&depth, h, 2 * h, Filter::Nearest),
            )
        };
        let rgb_rel = format!("{scene_dir}/pano_skybox_color/{i:032x}.jpg");
        let depth_rel = format!("{scene_dir}/pano_depth/{i:032x}.png");
        write_rgb(&root.join(&rgb_rel), &rgb).unwrap();
        write_depth(
            &root.join(&depth_rel),
            &depth,
            DepthFormat::U16Png { per_metre: 4000.0 },
        )
        .unwrap();
        list.push_str(&format!("{rgb_rel} {depth_rel}\n"));
    }
    let path = root.join("bench_train.txt");
    std::fs::write(&path, list).unwrap();
    path
}

fn run(name: &str, make: &dyn Fn() -> pano_data::Dataset, workers: usize, cube_strip: CubeStrip) {
    let device = Device::flex();
    let config = LoaderConfig {
        workers,
        cube_strip,
        ..LoaderConfig::train(BATCH, 1)
    };
    let loader = Loader::new(make(), config, &device);
    // Epoch 0 warms the page cache and the allocator; epoch 1 is timed.
    for b in loader.epoch(0) {
        b.unwrap();
    }
    let (start, cpu0) = (Instant::now(), cpu_seconds());
    let mut samples = 0;
    for b in loader.epoch(1) {
        samples += b.unwrap().indices.len();
    }
    let s = start.elapsed().as_secs_f64();
    let cpu = cpu_seconds().zip(cpu0).map(|(a, b)| a - b);
    report(&format!("{name}, cube on {cube_strip:?}"), samples, s, cpu);
}

/// One line: wall rate, and samples per CPU-second (what each busy core delivers).
fn report(name: &str, samples: usize, wall: f64, cpu: Option<f64>) {
    let per_cpu = cpu.map_or("-".to_string(), |c| format!("{:.1}", samples as f64 / c));
    eprintln!(
        "{name:<52} {:6.1} samples/s wall, {per_cpu:>6} per CPU-second ({samples} samples, {wall:.2} s)",
        samples as f64 / wall
    );
}

fn main() {
    let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
    let workers = env("PANO_BENCH_WORKERS", cpus);
    let n = env("PANO_BENCH_SAMPLES", 48);
    eprintln!(
        "data pipeline at {H}×{W}, batch {BATCH}, all augmentations, {cpus} CPUs, {workers} workers, \
         {n} samples; flex device"
    );

    let only = std::env::var("PANO_BENCH_ONLY").unwrap_or_default();
    let part = |name: &str| only.is_empty() || only == name;
    if part("render") {
        render_alone();
    }
    if part("files") {
        files(n, workers);
    }
    if part("synthetic") {
        let opts = synthetic_opts(n);
        let make = || {
            open(
                DatasetKind::Synthetic,
                None,
                SplitSpec::synthetic(Split::Train),
                H,
                W,
                &opts,
            )
            .unwrap()
        };
        for cube_strip in [CubeStrip::Device, CubeStrip::Workers] {
            run("synthetic renderer", &make, workers, cube_strip);
        }
    }
}

fn synthetic_opts(n: usize) -> OpenOptions {
    OpenOptions {
        synthetic: SyntheticSplits {
            train: n,
            ..SyntheticSplits::default()
        },
        ..OpenOptions::default()
    }
}

fn render_alone() {
    let (start, cpu0) = (Instant::now(), cpu_seconds());
    let k = 16;
    for i in 0..k {
        std::hint::black_box(Scene::generate(5, i).render(H, W));
    }
    let cpu = cpu_seconds().zip(cpu0).map(|(a, b)| a - b);
    report(
        "renderer alone (rayon over rows)",
        k as usize,
        start.elapsed().as_secs_f64(),
        cpu,
    );
}

fn files(n: usize, workers: usize) {
    // Removed when it goes out of scope, also when the bench panics.
    let root = temp_dir("bench-data");
    let opts = synthetic_opts(n);
    for (label, h) in [
        ("files 512×1024 (jpg + u16 png)", H),
        ("files 1024×2048 → 512×1024 (bicubic)", 2 * H),
    ] {
        let dir = root.path().join(format!("{h}"));
        let list = write_matterport(&dir, n, h);
        let make = || {
            open(
                DatasetKind::Matterport3d,
                Some(&dir),
                SplitSpec::list(Split::Train, &list),
                H,
                W,
                &opts,
            )
            .unwrap()
        };
        for cube_strip in [CubeStrip::Device, CubeStrip::Workers] {
            run(label, &make, workers, cube_strip);
        }
    }
}
