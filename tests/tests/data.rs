//! Data tests against the reference's real split lists (`../shared/splits`, third-party, read in
//! place and never copied; skipped with a message when absent) and `pano data check` on a
//! directory built from a few lines of the Matterport3D test list.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use pano_data::check::check;
use pano_data::mock::write_synthetic_copy;
use pano_data::split::{SplitEntry, read_split, recover_3d60};
use pano_data::{DatasetKind, OpenOptions, Split, SplitSpec, open};
use pano_testkit::temp_dir;

fn splits_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/splits");
    pano_tests::shared_exists(&dir).then_some(dir)
}

fn is_hex(s: &str, len: usize) -> bool {
    s.len() == len && s.chars().all(|c| c.is_ascii_hexdigit())
}

/// The path pattern of one line of each dataset (the reference's split lists
/// `datasets/<name>_{train,val,test}.txt`).
fn check_pattern(kind: &str, e: &SplitEntry) -> Result<(), String> {
    let bad = |why: &str| Err(format!("line {}: {why}: {} {}", e.line, e.rgb, e.depth));
    let (r, d): (Vec<&str>, Vec<&str>) = (e.rgb.split('/').collect(), e.depth.split('/').collect());
    match kind {
        "matterport3d" => {
            let ok = r.len() == 3
                && d.len() == 3
                && r[0] == d[0]
                && r[0].len() == 11
                && r[1] == "pano_skybox_color"
                && d[1] == "pano_depth"
                && r[2].strip_suffix(".jpg").is_some_and(|id| is_hex(id, 32))
                && r[2].replace(".jpg", ".png") == d[2];
            if !ok {
                return bad("not <scene>/pano_skybox_color/<id>.jpg <scene>/pano_depth/<id>.png");
            }
        }
        "stanford2d3d" => {
            let ok = r.len() == 3
                && d.len() == 3
                && r[0] == d[0]
                && r[0].starts_with("area_")
                && r[1] == "rgb_"
                && d[1] == "depth"
                && r[2].starts_with("camera_")
                && r[2].strip_suffix("_rgb.png") == d[2].strip_suffix("_depth.png");
            if !ok {
                return bad("not area_N/rgb_/camera_…_rgb.png area_N/depth/camera_…_depth.png");
            }
        }
        "3d60" => {
            let (rgb, rot) = recover_3d60(&e.rgb)?;
            let (depth, rot_d) = recover_3d60(&e.depth)?;
            let ok = ["Matterport3D", "Stanford2D3D", "SunCG"].contains(&r[0])
                && [0, 90, 180, 270].contains(&rot)
                && rot == rot_d
                && rgb.ends_with("_Left_Down_0.0.png")
                && depth.ends_with("_Left_Down_0.0.exr")
                && rgb.replace("_color_", "_depth_").replace(".png", ".exr") == depth;
            if !ok {
                return bad(
                    "not <set>/…_color_0_Left_Down_<rot>.0.png …_depth_0_Left_Down_<rot>.0.exr",
                );
            }
        }
        "panosuncg" => {
            let ok = r.len() == 4
                && d.len() == 4
                && r[..3] == d[..3]
                && r[0] == "rotated"
                && is_hex(r[1], 32)
                && r[2]
                    .strip_suffix(".txt")
                    .is_some_and(|k| k.parse::<u32>().is_ok())
                && r[3].strip_suffix("_color.png") == d[3].strip_suffix("_depth.png");
            if !ok {
                return bad("not rotated/<house>/<k>.txt/<n>_color.png …/<n>_depth.png");
            }
        }
        _ => unreachable!(),
    }
    Ok(())
}

/// Every line of every list parses into two paths of its dataset's pattern, and the counts are
/// the reference's lists ( 7829/957/2014, 1000/40/373, –/800/1298, 19934/1091/3944).
#[test]
fn real_split_lists_parse_with_expected_patterns_and_counts() {
    let Some(dir) = splits_dir() else { return };
    let expected: BTreeMap<&str, usize> = [
        ("matterport3d_train", 7829),
        ("matterport3d_val", 957),
        ("matterport3d_test", 2014),
        ("stanford2d3d_train", 1000),
        ("stanford2d3d_val", 40),
        ("stanford2d3d_test", 373),
        ("3d60_val", 800),
        ("3d60_test", 1298),
        ("panosuncg_train", 19934),
        ("panosuncg_val", 1091),
        ("panosuncg_test", 3944),
    ]
    .into();
    let mut seen = 0;
    for (name, count) in &expected {
        let path = dir.join(format!("{name}.txt"));
        if !pano_tests::shared_exists(&path) {
            continue;
        }
        seen += 1;
        let entries = read_split(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(entries.len(), *count, "{name}");
        let kind = name.split('_').next().unwrap();
        for e in &entries {
            check_pattern(kind, e).unwrap_or_else(|msg| panic!("{name}: {msg}"));
        }
        // Each list opens as its dataset (every 3D60 rotation parses, only Left_Down views).
        let kind: DatasetKind = kind.parse().unwrap();
        let split = SplitSpec::list(Split::Test, &path);
        let ds = open(
            kind,
            Some(Path::new("/data")),
            split,
            256,
            512,
            &OpenOptions::default(),
        );
        assert_eq!(ds.unwrap().len(), *count, "{name}");
    }
    assert!(seen > 0, "no split list found in {}", dir.display());

    let scenes = |name: &str| -> Option<usize> {
        let entries = read_split(&dir.join(format!("{name}.txt"))).ok()?;
        let s: BTreeSet<String> = entries
            .iter()
            .map(|e| e.rgb.split('/').next().unwrap().to_string())
            .collect();
        Some(s.len())
    };
    // Matterport3D's official scene split: 61 / 11 / 18.
    for (name, n) in [
        ("matterport3d_train", 61),
        ("matterport3d_val", 11),
        ("matterport3d_test", 18),
    ] {
        if let Some(got) = scenes(name) {
            assert_eq!(got, n, "{name} scenes");
        }
    }
    // Stanford2D3D test = area 5a (143) + area 5b (230).
    if let Ok(entries) = read_split(&dir.join("stanford2d3d_test.txt")) {
        let mut areas: BTreeMap<String, usize> = BTreeMap::new();
        for e in entries {
            *areas
                .entry(e.rgb.split('/').next().unwrap().to_string())
                .or_default() += 1;
        }
        assert_eq!(
            areas,
            [("area_5a".to_string(), 143), ("area_5b".to_string(), 230)].into()
        );
    }
}

/// `pano data check` on a Matterport3D-layout directory built from the first lines of the real
/// test list (or made-up names without it), with rendered images, one missing file and one
/// corrupt one: both are reported with their split lines and the rest is counted as fine.
#[test]
fn data_check_reports_missing_and_corrupt_files_with_lines() {
    let root_tmp = temp_dir("check");
    let root = root_tmp.path().to_path_buf();
    let lines: Vec<String> = match splits_dir() {
        Some(dir) => std::fs::read_to_string(dir.join("matterport3d_test.txt"))
            .unwrap()
            .lines()
            .take(5)
            .map(str::to_string)
            .collect(),
        None => (0..5)
            .map(|i| {
                format!(
                    "2t7WUuJeko7/pano_skybox_color/{i:032x}.jpg 2t7WUuJeko7/pano_depth/{i:032x}.png"
                )
            })
            .collect(),
    };
    let list = root.join("mp3d_few.txt");
    std::fs::write(&list, lines.join("\n")).unwrap();
    let written =
        write_synthetic_copy(DatasetKind::Matterport3d, &root, &list, 16, 0, false).unwrap();
    assert_eq!(written.samples, 5);
    let clean = check(DatasetKind::Matterport3d, &root, &list, &|| {}).unwrap();
    assert!(!clean.has_problems(), "{clean}");
    assert_eq!((clean.lines, clean.ok), (5, 5));
    let stats = clean.depth.clone().unwrap();
    assert!(
        stats.min > 0.0
            && stats.max <= 10.0
            && stats.min <= stats.median
            && stats.median <= stats.max
    );
    assert!((stats.valid_fraction - 1.0).abs() < 1e-9);
    assert_eq!(clean.sizes, [((16, 32), 5)].into());

    // Line 2: depth missing. Line 4: RGB truncated.
    let (_, depth2) = lines[1].split_once(' ').unwrap();
    std::fs::remove_file(root.join(depth2)).unwrap();
    let (rgb4, _) = lines[3].split_once(' ').unwrap();
    let bytes = std::fs::read(root.join(rgb4)).unwrap();
    std::fs::write(root.join(rgb4), &bytes[..bytes.len() / 3]).unwrap();
    let report = check(DatasetKind::Matterport3d, &root, &list, &|| {}).unwrap();
    assert!(report.has_problems());
    assert_eq!((report.lines, report.ok), (5, 3));
    assert_eq!(
        report.missing.iter().map(|p| p.line).collect::<Vec<_>>(),
        vec![2]
    );
    assert_eq!(
        report
            .undecodable
            .iter()
            .map(|p| p.line)
            .collect::<Vec<_>>(),
        vec![4]
    );
    let text = report.to_string();
    assert!(
        text.contains("missing files: 1") && text.contains("line 2:"),
        "{text}"
    );
    assert!(text.contains(depth2) && text.contains(rgb4), "{text}");
    assert!(text.contains("PROBLEMS FOUND"), "{text}");
}

/// `data synthesize` renders line k of each list from (seed, the list's name, k): the train and
/// test lists of a stand-in copy share no room, and one list gives the same rooms anywhere.
#[test]
fn synthesized_lists_of_other_names_share_no_room() {
    let tmp = temp_dir("synth-lists");
    let depth_of = |folder: &str, list_name: &str| {
        let root = tmp.path().join(folder);
        std::fs::create_dir_all(&root).unwrap();
        let list = root.join(list_name);
        let lines = "s/a/pano_skybox_color/0.jpg s/a/pano_depth/0.png\n\
                     s/a/pano_skybox_color/1.jpg s/a/pano_depth/1.png\n";
        std::fs::write(&list, lines).unwrap();
        write_synthetic_copy(DatasetKind::Matterport3d, &root, &list, 16, 0, false).unwrap();
        [0, 1].map(|k| std::fs::read(root.join(format!("s/a/pano_depth/{k}.png"))).unwrap())
    };
    let train = depth_of("train", "m_train.txt");
    let test = depth_of("test", "m_test.txt");
    let again = depth_of("again", "m_train.txt");
    for k in 0..2 {
        assert_ne!(train[k], test[k], "line {k} is the same room in both lists");
        assert_eq!(
            train[k], again[k],
            "line {k} of one list differs between copies"
        );
    }
    assert_ne!(train[0], train[1]);
}
