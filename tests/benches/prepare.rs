//! `cargo xtask bench prepare` (or `cargo bench -p pano-tests --bench prepare`): one
//! Matterport3D panorama prepared at the real sizes (18 depth views of 1280 × 1024, six skybox
//! faces of 1024², a 2048 × 1024 output pair; the synthetic scan of `pano_prepare::matterport3d::mock`,
//! written once, untimed) and one Stanford2D3D pole filling at 2048 × 1024. Median of 3 runs
//! after a warm-up; reading and decoding the inputs, stitching, encoding and writing included.
//! Plain `std::time`; the rayon pool has one thread per CPU (`RAYON_NUM_THREADS` to change).

#![allow(missing_docs, clippy::print_stdout)]

mod common;

use pano_data::synthetic::Scene;
use pano_geometry::Vec3;
use pano_prepare::matterport3d::mock::{Rig, Sizes, write_scan};
use pano_prepare::stanford2d3d::{HEIGHT, PoleMaps, WIDTH, fill_poles};
use pano_prepare::{RunOptions, matterport3d};
use pano_testkit::temp_dir;

fn main() {
    let threads = rayon::current_num_threads();
    // Removed when it goes out of scope, also when the bench panics.
    let root = temp_dir("bench-prepare");
    let (raw, out) = (root.path().join("raw"), root.path().join("out"));
    let mut scene = Scene::generate(5, 1);
    scene.objects.clear();
    let centre = scene.camera.map(f64::from);
    let rig = Rig::at(Vec3::new(centre.x, centre.z, centre.y), 0.3, 0.01);
    let start = std::time::Instant::now();
    write_scan(
        &raw,
        "benchScan01",
        &scene,
        &[("00000000000000000000000000000001".into(), rig)],
        Sizes::REAL,
    )
    .unwrap();
    eprintln!(
        "synthetic raw scan written in {:.1} s",
        start.elapsed().as_secs_f64()
    );

    let run = RunOptions {
        workers: 1,
        skip_existing: false,
        skip_bad: false,
    };
    for exact_depth in [false, true] {
        let options = matterport3d::Options {
            exact_depth,
            ..matterport3d::Options::default()
        };
        let secs = common::median_secs(3, || {
            let plan = matterport3d::plan(&raw, None, &out, options, false).unwrap();
            let summary = matterport3d::run(plan, &run, &|_| {}).unwrap();
            assert_eq!(summary.written, 1);
        });
        println!(
            "matterport3d: one 2048x1024 panorama (RGB + depth{}), {threads} threads: {secs:.3} s",
            if exact_depth { ", exact depth" } else { "" }
        );
    }

    let maps = PoleMaps::default();
    let mut rgb = vec![0u8; HEIGHT * WIDTH * 3];
    for (k, v) in rgb.iter_mut().enumerate() {
        let row = k / (WIDTH * 3);
        if (120..HEIGHT - 140).contains(&row) {
            *v = (k % 251) as u8;
        }
    }
    let secs = common::median_secs(3, || {
        std::hint::black_box(fill_poles(&rgb, &maps));
    });
    println!(
        "stanford2d3d: pole filling of one 2048x1024 panorama, {threads} threads: {secs:.3} s"
    );
    if let Some(mib) = common::peak_rss_mib() {
        println!("peak RSS {mib:.0} MiB");
    }
}
