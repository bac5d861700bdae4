//! Every recipe in `configs/` parses, and validation names the field that is wrong.

use std::path::{Path, PathBuf};

use pano_data::DatasetKind;
use pano_testkit::temp_dir;
use pano_train::config::ExperimentConfig;

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

#[test]
fn every_recipe_loads_and_validates_once_its_data_is_given() {
    let mut seen = 0;
    for entry in std::fs::read_dir(configs_dir()).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut cfg: ExperimentConfig =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let name = path.file_stem().unwrap().to_str().unwrap();
        if cfg.data.dataset == DatasetKind::Synthetic {
            cfg.validate(name).unwrap();
        } else {
            let err = cfg.validate(name).unwrap_err().to_string();
            assert!(err.contains("data.data_path"), "{name}: {err}");
            cfg.data.data_path = Some("/data".into());
            cfg.validate(name).unwrap();
            assert!(
                name.ends_with(cfg.data.dataset.name()),
                "{name} trains on {:?}",
                cfg.data.dataset
            );
        }
        seen += 1;
    }
    assert_eq!(
        seen, 9,
        "synthetic plus UniFuse and Equi for the four datasets"
    );
}

#[test]
fn paper_recipes_have_the_papers_sizes() {
    let load = |name: &str| -> ExperimentConfig {
        serde_json::from_str(&std::fs::read_to_string(configs_dir().join(name)).unwrap()).unwrap()
    };
    for ds in ["matterport3d", "stanford2d3d"] {
        let c = load(&format!("unifuse_r18_{ds}.json"));
        assert_eq!(
            (c.model.height, c.batch_size, c.epochs, c.model.se),
            (512, 6, 100, true)
        );
    }
    for ds in ["3d60", "panosuncg"] {
        let c = load(&format!("unifuse_r18_{ds}.json"));
        assert_eq!((c.model.height, c.batch_size, c.epochs), (256, 8, 30));
    }
    assert_eq!(load("unifuse_r18_matterport3d.json").optim.eps, 1e-8);
}

#[test]
fn bad_configs_name_the_field() {
    let dir_tmp = temp_dir("cfg");
    let dir = dir_tmp.path().to_path_buf();
    let good = std::fs::read_to_string(configs_dir().join("synthetic.json")).unwrap();
    let cases = [
        (good.replace("\"epochs\"", "\"epocs\""), "epocs"),
        (
            good.replace("\"height\": 64", "\"height\": 72"),
            "model.height",
        ),
        (
            good.replace("\"width\": 128", "\"width\": 100"),
            "model.width",
        ),
        (
            good.replace("\"batch_size\": 4", "\"batch_size\": 0"),
            "batch_size",
        ),
        (
            good.replace("\"se\": true", "\"se\": true, \"erp_padding\": \"wrap\""),
            "erp_padding",
        ),
    ];
    for (k, (text, field)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{k}.json"));
        std::fs::write(&path, text).unwrap();
        let err = pano_data::describe(&ExperimentConfig::load(&path).unwrap_err());
        assert!(err.contains(field) && err.contains("bad"), "{field}: {err}");
    }
    let real = good.replace(
        "\"dataset\": \"synthetic\"",
        "\"dataset\": \"matterport3d\"",
    );
    let path = dir.join("real.json");
    std::fs::write(&path, real).unwrap();
    let err = ExperimentConfig::load(&path).unwrap_err().to_string();
    assert!(err.contains("data.data_path"), "{err}");
}
