//! End-to-end tests on a synthetic scan in the official raw layout ([`super::mock`]):
//! the stitched pair against the panorama the ray caster renders directly in the reference's
//! panorama frame, the two depth conversions against their formulas, the raw layouts (zips
//! included), `skip_existing`, and every bad input naming its scan, panorama and file.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use pano_geometry::{Image, Vec3};
use pano_testkit::{TempDir, temp_dir};

use super::mock::{Rig, Sizes, render_panorama, write_scan};
use super::*;
use pano_data::io::{DepthFormat, read_depth, read_rgb};
use pano_data::synthetic::{Light, Scene};

const SCAN: &str = "synthScan01";
/// Views and faces at a quarter of Matterport's size, the panorama at 512 × 256.
const REDUCE: usize = 4;
const WIDTH: usize = 512;

/// A large room (10 m cube; walls, floor and ceiling textured as a generated room's) with the
/// rigs near its middle. The views' centres are up to 2 cm above or below the rig's and 1.5 cm
/// off its axis, which moves a hit on a plane at distance `D` from the rig by up to
/// 2 cm / `D` of its depth: 0.45 % with every surface at least 4.5 m away. The reference's
/// placement (principal point at the crop centre, 0.4 px off at these reduced sizes; nearest
/// sampling, up to half a view pixel) adds up to about 0.5 % where surfaces are seen at
/// grazing angles.
fn scene() -> Scene {
    let g = Scene::generate(7, 3);
    let mut s = Scene::empty_room(Vec3::splat(10.0), Vec3::splat(5.0));
    s.surfaces = g.surfaces;
    s.decals = g.decals;
    s.lights = vec![
        Light {
            pos: Vec3::new(3.0, 9.8, 4.0),
            power: Vec3::splat(30.0),
        },
        Light {
            pos: Vec3::new(7.0, 9.8, 6.5),
            power: Vec3::new(25.0, 22.0, 18.0),
        },
    ];
    s.ambient = 0.25;
    s
}

fn rigs() -> Vec<(String, Rig)> {
    vec![
        (
            "0a1b2c3d4e5f60718293a4b5c6d7e8f9".into(),
            Rig::at(Vec3::new(5.0, 5.0, 5.0), 0.4, 0.03),
        ),
        (
            "ffeeddccbbaa99887766554433221100".into(),
            Rig::at(Vec3::new(5.3, 4.7, 5.2), -2.0, -0.02),
        ),
    ]
}

/// The synthetic raw scan, written once per test binary run and shared (read-only) by tests.
fn raw_root() -> &'static Path {
    static ROOT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    ROOT.get_or_init(|| {
        // Shared by the tests of this process: kept (the operating system clears temporary
        // files), as a static outlives every test.
        let root = temp_dir("raw").keep();
        write_scan(&root, SCAN, &scene(), &rigs(), Sizes::reduced(REDUCE)).unwrap();
        root
    })
}

/// A private copy of the raw scan that a test may damage.
fn copy_of_raw(tag: &str) -> TempDir {
    let dst = temp_dir(tag);
    copy_tree(raw_root(), dst.path());
    dst
}

fn copy_tree(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let to = dst.join(e.file_name());
        if e.path().is_dir() {
            copy_tree(&e.path(), &to);
        } else {
            std::fs::copy(e.path(), to).unwrap();
        }
    }
}

fn options(exact: bool) -> Options {
    Options {
        width: WIDTH,
        jpeg_quality: 95,
        exact_depth: exact,
    }
}

fn run_opts(skip_bad: bool) -> RunOptions {
    RunOptions {
        workers: 2,
        skip_existing: false,
        skip_bad,
    }
}

fn prepare(raw: &Path, out: &Path, o: Options, r: RunOptions) -> Result<Summary, PrepareError> {
    let plan = plan(raw, None, out, o, r.skip_bad)?;
    run(plan, &r, &|_| {})
}

fn read_pair(out: &Path, uuid: &str) -> (Image, Image) {
    let (rgb, depth) = output_paths(out, SCAN, uuid);
    (
        read_rgb(&rgb).unwrap(),
        read_depth(&depth, DepthFormat::U16Png { per_metre: 4000.0 }).unwrap(),
    )
}

/// The reference's panorama frame and view placement, checked against the ray caster:
/// depth (exact conversion) within 1 % wherever a view reaches, zeros at the poles, full
/// coverage between, and the skybox RGB within JPEG noise.
#[test]
fn stitching_reproduces_the_panorama_rendered_in_the_pano_frame() {
    let out_tmp = temp_dir("exact");
    let out = out_tmp.path().to_path_buf();
    let summary = prepare(raw_root(), &out, options(true), run_opts(false)).unwrap();
    assert_eq!(
        (summary.written, summary.skipped, summary.failed.len()),
        (2, 0, 0)
    );
    let scene = scene();
    for (uuid, rig) in rigs() {
        let (rgb, depth) = read_pair(&out, &uuid);
        assert_eq!((depth.height, depth.width), (WIDTH / 2, WIDTH));
        let (want_rgb, want_depth) = render_panorama(&scene, &rig, WIDTH / 2);
        let (h, w) = (depth.height, depth.width);
        let mut worst: f64 = 0.0;
        let mut covered = 0;
        for row in 0..h {
            let lat = 90.0 - (row as f64 + 0.5) * 180.0 / h as f64;
            for col in 0..w {
                let got = depth.get(row, col, 0) as f64;
                if lat.abs() > 68.0 {
                    assert_eq!(got, 0.0, "{uuid}: pole pixel ({row}, {col}) has depth");
                    continue;
                }
                // Up to 67.3° at the middle of each tilted view (42° + atan(127/269.1)), less
                // where two of them meet (their corners reach 54.6°, the overlap a little more).
                if lat.abs() < 54.0 {
                    assert!(
                        got > 0.0,
                        "{uuid}: pixel ({row}, {col}) at lat {lat:.1} empty"
                    );
                }
                if got > 0.0 {
                    covered += 1;
                    let want = want_depth.get(row, col, 0) as f64;
                    worst = worst.max((got / want - 1.0).abs());
                }
            }
        }
        assert!(
            worst < 0.01,
            "{uuid}: worst relative depth error {worst:.4}"
        );
        assert!(
            covered > h * w * 7 / 10,
            "{uuid}: only {covered} pixels covered"
        );
        // Mean absolute difference (levels) with the stitched RGB moved by (dr, dc) pixels,
        // away from the seam and the poles' last rows.
        let mae = |dr: isize, dc: isize| {
            let (mut sum, mut n) = (0.0f64, 0);
            for row in 2..h - 2 {
                for col in 2..w - 2 {
                    let (r2, c2) = ((row as isize + dr) as usize, (col as isize + dc) as usize);
                    for ch in 0..3 {
                        sum += (rgb.get(r2, c2, ch) - want_rgb.get(row, col, ch)).abs() as f64;
                        n += 1;
                    }
                }
            }
            sum / n as f64 * 255.0
        };
        let here = mae(0, 0);
        // Two JPEG generations (the faces at 75, the panorama at 95) and bilinear resampling
        // of textured surfaces: a few levels. A misplaced face would do worse than the same
        // face moved back by a pixel.
        assert!(
            here < 4.0,
            "{uuid}: RGB mean absolute error {here:.2} levels"
        );
        for (dr, dc) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let moved = mae(dr, dc);
            assert!(
                here < moved,
                "{uuid}: moved by ({dr}, {dc}): {moved:.2} ≤ {here:.2}"
            );
        }
        let mae = here;
        eprintln!(
            "{uuid}: depth worst {:.3} %, RGB MAE {mae:.2} levels",
            100.0 * worst
        );
    }
}

/// The reference's approximate conversion is exactly `uint16(value/4000 · √(X² + Y² + 1) ·
/// 4000)` of the nearest view pixel, and the exact one `|K⁻¹(x, y, 1)|` instead: checked
/// against the formulas at every pixel that one view alone reaches, finding that pixel with
/// the pano ↔ view pixel mapping of PanoBasic's `im2Sphere` (which the reference's `stitch.m`
/// uses; 1-based pixels) written out here.
#[test]
fn both_depth_conversions_match_their_formulas() {
    let ref_out_tmp = temp_dir("ref");
    let ref_out = ref_out_tmp.path().to_path_buf();
    let exact_out_tmp = temp_dir("ref-exact");
    let exact_out = exact_out_tmp.path().to_path_buf();
    prepare(raw_root(), &ref_out, options(false), run_opts(false)).unwrap();
    prepare(raw_root(), &exact_out, options(true), run_opts(false)).unwrap();
    let sizes = Sizes::reduced(REDUCE);
    let (uuid, rig) = &rigs()[0];
    let (_, ref_depth) = read_pair(&ref_out, uuid);
    let (_, exact_depth) = read_pair(&exact_out, uuid);
    let raw_dir = raw_root().join(SCAN).join("undistorted_depth_images");
    // View geometry from first principles: the rig's own poses (not the .conf parser), the
    // crop by hand for the reduced intrinsics (cx = 631.616/4 − 0.5 = 157.404: 2·157.404 =
    // 314.81 → 315 columns from column 1; cy = 126.926: 253.85 → 254 rows from row 1).
    let (cw, ch) = (315usize, 254usize);
    assert_eq!(crop(sizes.view_width, sizes.cx), Some((0, cw)));
    assert_eq!(crop(sizes.view_height, sizes.cy), Some((0, ch)));
    let axes = rig.axes();
    let to_rig = |v: Vec3<f64>| Vec3::new(axes[0].dot(v), axes[1].dot(v), axes[2].dot(v));
    struct V {
        n: Vec3<f64>,
        ex: Vec3<f64>,
        ey: Vec3<f64>,
        raw: Vec<u16>,
    }
    let views: Vec<V> = (0..18)
        .map(|k| {
            let (rot, _) = rig.view(k / 6, k % 6);
            let v = to_rig(rot[2]);
            let vx = 5.0 * PI / 6.0 + (-v.y).atan2(v.x);
            let vy = -v.z.asin();
            let n = Vec3::new(vy.cos() * vx.sin(), vy.cos() * vx.cos(), vy.sin());
            let ex = Vec3::new(vx.cos(), -vx.sin(), 0.0);
            let ey = n.cross(ex);
            let file = raw_dir.join(format!("{uuid}_d{}_{}.png", k / 6, k % 6));
            let raw = image::open(file).unwrap().into_luma16().into_raw();
            V { n, ex, ey, raw }
        })
        .collect();
    let (h, w) = (WIDTH / 2, WIDTH);
    let mut checked = 0;
    for row in 0..h {
        for col in 0..w {
            // 1-based TX, TY of `im2Sphere`.
            let lam = ((col + 1) as f64 - w as f64 / 2.0 - 0.5) / w as f64 * 2.0 * PI;
            let phi = -((row + 1) as f64 - h as f64 / 2.0 - 0.5) / h as f64 * PI;
            let r = Vec3::new(phi.cos() * lam.sin(), phi.cos() * lam.cos(), phi.sin());
            let hits: Vec<(usize, f64, f64)> = views
                .iter()
                .enumerate()
                .filter_map(|(k, v)| {
                    let d = r.dot(v.n);
                    let px = sizes.fx * r.dot(v.ex) / d + (cw as f64 + 1.0) / 2.0;
                    let py = sizes.fx * r.dot(v.ey) / d + (ch as f64 + 1.0) / 2.0;
                    let inside = d >= 0.0
                        && (1.0..=cw as f64).contains(&px)
                        && (1.0..=ch as f64).contains(&py);
                    inside.then_some((k, px, py))
                })
                .collect();
            let [(k, px, py)] = hits[..] else { continue };
            // Stay clear of pixel boundaries, where rounding could pick the neighbour, and of
            // every view's border, where the poses' six printed digits could move a sample in
            // or out.
            let near_border = views.iter().any(|v| {
                let d = r.dot(v.n);
                let px = sizes.fx * r.dot(v.ex) / d + (cw as f64 + 1.0) / 2.0;
                let py = sizes.fx * r.dot(v.ey) / d + (ch as f64 + 1.0) / 2.0;
                let close =
                    |p: f64, n: usize| (p - 1.0).abs() < 0.02 || (p - n as f64).abs() < 0.02;
                d > 0.0 && (close(px, cw) || close(py, ch))
            });
            if near_border || (px.fract() - 0.5).abs() < 0.02 || (py.fract() - 0.5).abs() < 0.02 {
                continue;
            }
            let (x, y) = (px.round() as usize, py.round() as usize);
            let raw = views[k].raw[(y - 1) * sizes.view_width + (x - 1)] as f64;
            let xx = (x as f64 - cw as f64 / 2.0 - 0.5) / cw as f64;
            let yy = (y as f64 - ch as f64 / 2.0 - 0.5) / ch as f64;
            let approx = raw / 4000.0 * (xx * xx + yy * yy + 1.0).sqrt() * 4000.0;
            let ex = ((x - 1) as f64 - sizes.cx) / sizes.fx;
            let ey = ((y - 1) as f64 - sizes.cy) / sizes.fy;
            let exact = raw / 4000.0 * (ex * ex + ey * ey + 1.0).sqrt() * 4000.0;
            let got_ref = (ref_depth.get(row, col, 0) as f64 * 4000.0).round();
            let got_exact = (exact_depth.get(row, col, 0) as f64 * 4000.0).round();
            assert_eq!(
                got_ref,
                approx.round(),
                "reference conversion at ({row}, {col})"
            );
            assert_eq!(
                got_exact,
                exact.round(),
                "exact conversion at ({row}, {col})"
            );
            checked += 1;
        }
    }
    assert!(checked > h * w / 3, "only {checked} pixels checked");
}

/// All layouts of the download give the same files: unpacked at the root (the fixture), in
/// `<scan>/<scan>/`, and the zips `download_mp.py` saves, under `v1/scans`.
#[test]
fn zips_and_nested_folders_give_the_same_output() {
    let flat_out_tmp = temp_dir("flat-out");
    let flat_out = flat_out_tmp.path().to_path_buf();
    prepare(raw_root(), &flat_out, options(false), run_opts(false)).unwrap();

    let nested_tmp = temp_dir("nested");
    let nested = nested_tmp.path().to_path_buf();
    copy_tree(&raw_root().join(SCAN), &nested.join(SCAN).join(SCAN));
    let zipped_tmp = temp_dir("zipped");
    let zipped = zipped_tmp.path().to_path_buf();
    let scan_dir = zipped.join("v1/scans").join(SCAN);
    std::fs::create_dir_all(&scan_dir).unwrap();
    for folder in [raw::SKYBOX, raw::DEPTH, raw::CAMERA] {
        let file = std::fs::File::create(scan_dir.join(format!("{folder}.zip"))).unwrap();
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        let src = raw_root().join(SCAN).join(folder);
        let mut names: Vec<_> = std::fs::read_dir(&src)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        for name in names {
            zip.start_file(format!("{SCAN}/{folder}/{name}"), opts)
                .unwrap();
            std::io::Write::write_all(&mut zip, &std::fs::read(src.join(&name)).unwrap()).unwrap();
        }
        zip.finish().unwrap();
    }
    for (tag, raw) in [("nested", &nested), ("zipped", &zipped)] {
        let out_tmp = temp_dir(&format!("{tag}-out"));
        let out = out_tmp.path().to_path_buf();
        let s = prepare(raw, &out, options(false), run_opts(false)).unwrap();
        assert_eq!(s.written, 2, "{tag}");
        for (uuid, _) in rigs() {
            let (a_rgb, a_depth) = output_paths(&flat_out, SCAN, &uuid);
            let (b_rgb, b_depth) = output_paths(&out, SCAN, &uuid);
            assert_eq!(
                std::fs::read(a_rgb).unwrap(),
                std::fs::read(b_rgb).unwrap(),
                "{tag}"
            );
            assert_eq!(
                std::fs::read(a_depth).unwrap(),
                std::fs::read(b_depth).unwrap(),
                "{tag}"
            );
        }
    }
}

/// `skip_existing` leaves complete pairs alone and redoes a panorama with one file missing;
/// progress is reported once per panorama.
#[test]
fn skip_existing_continues_an_interrupted_run() {
    let out_tmp = temp_dir("skip");
    let out = out_tmp.path().to_path_buf();
    prepare(raw_root(), &out, options(false), run_opts(false)).unwrap();
    let (uuid0, uuid1) = (rigs()[0].0.clone(), rigs()[1].0.clone());
    let (rgb1, _) = output_paths(&out, SCAN, &uuid1);
    std::fs::remove_file(&rgb1).unwrap();
    let seen = Mutex::new(Vec::new());
    let r = RunOptions {
        skip_existing: true,
        ..run_opts(false)
    };
    let plan = plan(
        raw_root(),
        Some(&[SCAN.to_string()]),
        &out,
        options(false),
        false,
    )
    .unwrap();
    let s = run(plan, &r, &|d| seen.lock().unwrap().push(d.clone())).unwrap();
    assert_eq!((s.written, s.skipped), (1, 1));
    assert!(rgb1.is_file());
    let mut seen = seen.into_inner().unwrap();
    seen.sort_by(|a, b| a.name.cmp(&b.name));
    assert_eq!(
        seen,
        vec![
            Done {
                name: format!("{SCAN}/{uuid0}"),
                outcome: Outcome::Skipped
            },
            Done {
                name: format!("{SCAN}/{uuid1}"),
                outcome: Outcome::Written
            },
        ]
    );
}

/// Damage one panorama's input and check the message names scan, panorama and file; with
/// `skip_bad` the other panorama is still written and the bad one has no output at all.
fn bad_input_case(tag: &str, damage: impl Fn(&Path), expect: &[&str]) {
    let raw_tmp = copy_of_raw(tag);
    let raw = raw_tmp.path().to_path_buf();
    damage(&raw.join(SCAN));
    let bad = &rigs()[1].0;
    let out_tmp = temp_dir(&format!("{tag}-out"));
    let out = out_tmp.path().to_path_buf();
    let err = prepare(&raw, &out, options(false), run_opts(false)).unwrap_err();
    let msg = describe(&err);
    for e in expect {
        assert!(msg.contains(e), "{tag}: {msg:?} lacks {e:?}");
    }
    let s = prepare(&raw, &out, options(false), run_opts(true)).unwrap();
    assert_eq!(s.written, 1, "{tag}");
    assert_eq!(s.failed.len(), 1, "{tag}");
    assert_eq!(s.failed[0].name, format!("{SCAN}/{bad}"), "{tag}");
    assert_eq!(s.failed[0].outcome, Outcome::Failed(msg), "{tag}");
    let (rgb, depth) = output_paths(&out, SCAN, bad);
    assert!(!rgb.exists() && !depth.exists(), "{tag}: partial output");
    for dir in ["pano_depth", "pano_skybox_color"] {
        for e in std::fs::read_dir(out.join(SCAN).join(dir)).unwrap() {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!name.contains("tmp"), "{tag}: temporary file {name} left");
        }
    }
}

#[test]
fn a_missing_view_names_scan_panorama_and_file() {
    let bad = rigs()[1].0.clone();
    bad_input_case(
        "missing",
        |scan| {
            let f = scan.join(format!("undistorted_depth_images/{bad}_d2_4.png"));
            std::fs::remove_file(f).unwrap();
        },
        &[
            &format!("scan {SCAN}, panorama {bad}"),
            &format!("{bad}_d2_4.png: missing"),
        ],
    );
}

#[test]
fn an_unreadable_image_names_the_file() {
    let bad = rigs()[1].0.clone();
    bad_input_case(
        "truncated",
        |scan| {
            let f = scan.join(format!("matterport_skybox_images/{bad}_skybox3_sami.jpg"));
            let bytes = std::fs::read(&f).unwrap();
            std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
        },
        &[
            &format!("scan {SCAN}, panorama {bad}"),
            &format!("{bad}_skybox3_sami.jpg: cannot decode image"),
        ],
    );
}

#[test]
fn a_pose_that_is_not_a_rotation_names_the_line() {
    let bad = rigs()[1].0.clone();
    bad_input_case(
        "pose",
        |scan| {
            let conf = scan.join(format!("undistorted_camera_parameters/{SCAN}.conf"));
            let text = std::fs::read_to_string(&conf).unwrap();
            let key = format!("scan {bad}_d1_2.png {bad}_i1_2.jpg ");
            let start = text.find(&key).unwrap() + key.len();
            // Double the first rotation entry.
            let end = start + text[start..].find(' ').unwrap();
            let v: f64 = text[start..end].parse().unwrap();
            let text = format!("{}{}{}", &text[..start], 2.0 * v + 0.5, &text[end..]);
            std::fs::write(conf, text).unwrap();
        },
        &[
            &format!("scan {SCAN}, panorama {bad}"),
            &format!("{SCAN}.conf line 41: the pose of {bad}_d1_2.png is not a rigid transform"),
        ],
    );
}

#[test]
fn a_conf_out_of_order_names_the_line() {
    let bad = rigs()[1].0.clone();
    bad_input_case(
        "order",
        |scan| {
            let conf = scan.join(format!("undistorted_camera_parameters/{SCAN}.conf"));
            let text = std::fs::read_to_string(&conf).unwrap();
            let text = text
                .replace(&format!("{bad}_d0_3.png {bad}_i0_3.jpg"), "@@")
                .replace(
                    &format!("{bad}_d0_4.png {bad}_i0_4.jpg"),
                    &format!("{bad}_d0_3.png {bad}_i0_3.jpg"),
                )
                .replace("@@", &format!("{bad}_d0_4.png {bad}_i0_4.jpg"));
            std::fs::write(conf, text).unwrap();
        },
        &[
            &format!("scan {SCAN}, panorama {bad}"),
            &format!("{SCAN}.conf line 34: expected view 0_3"),
        ],
    );
}

/// The picture in `crates/prepare/doc/`: a furnished synthetic room's scan stitched by `prepare`,
/// RGB above the depth (Turbo, 0–8 m, no depth black). Run by hand:
/// `cargo test --release -p pano-data -- --ignored write_doc_picture`.
#[test]
#[ignore = "writes crates/prepare/doc/matterport3d_stitched.png; run by hand"]
fn write_doc_picture() {
    let scene = Scene::generate(21, 4);
    let c = scene.camera.map(f64::from);
    let rig = Rig::at(Vec3::new(c.x, c.z, c.y), 0.7, 0.02);
    let uuid = "0123456789abcdef0123456789abcdef";
    let raw_tmp = temp_dir("doc-raw");
    let raw = raw_tmp.path().to_path_buf();
    // Skybox faces at their real size: below it, the reference's field of view π/2 + 0.001
    // no longer reaches a face's edge pixels and the seams show dots of no colour.
    let sizes = Sizes {
        skybox: 1024,
        ..Sizes::reduced(2)
    };
    write_scan(&raw, SCAN, &scene, &[(uuid.into(), rig)], sizes).unwrap();
    let out_tmp = temp_dir("doc-out");
    let out = out_tmp.path().to_path_buf();
    prepare(&raw, &out, options(false), run_opts(false)).unwrap();
    let (rgb, depth) = read_pair(&out, uuid);
    let depth = pano_data::colormap::colorize(&depth, 0.0, 8.0);
    let mut both = Image::zeros(2 * rgb.height, rgb.width, 3);
    both.paste(&rgb, 0, 0);
    both.paste(&depth, rgb.height, 0);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("doc/matterport3d_stitched.png");
    pano_data::io::write_rgb(&path, &both).unwrap();
}
