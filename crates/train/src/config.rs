//! Experiment configuration: one JSON file holds everything a run needs (network, data,
//! optimiser, schedule of the run) and is saved as `config.json` in the run directory, so `eval`
//! and `--resume` rebuild exactly the same run. Unknown keys are errors, and every check names
//! the field.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pano_data::{Augment, DatasetKind, MAX_EPOCH_SAMPLES, MAX_WORKERS, SyntheticSplits};
use pano_model::{MAX_NET_HEIGHT, NetConfig, SIZE_MULTIPLE, is_supported_height};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError, io_error};
use crate::optim::{OptimConfig, Schedule};

/// The largest config file read (the recipes are under 1 KiB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// The most epochs a run may have.
pub const MAX_EPOCHS: usize = 1_000_000;

/// The largest batch (the paper's is 6; a batch is allocated whole).
pub const MAX_BATCH: usize = 1024;

/// A whole experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// The network (architecture and input size).
    pub model: NetConfig,
    /// The data.
    pub data: DataConfig,
    /// Adam and the learning-rate schedule.
    #[serde(default)]
    pub optim: OptimConfig,
    /// Epochs to train.
    pub epochs: usize,
    /// Samples per batch.
    pub batch_size: usize,
    /// Seed of the initial weights and of every epoch's data order and augmentation.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Write a checkpoint every this many epochs (and always after the last one).
    #[serde(default = "one")]
    pub save_every: usize,
    /// Checkpoints kept (the newest ones); `best/` is kept apart.
    #[serde(default = "two")]
    pub keep_checkpoints: usize,
    /// Validation pictures saved per epoch.
    #[serde(default = "four")]
    pub pictures: usize,
    /// ImageNet weights (torchvision `.pth` or `.safetensors`) for both encoders.
    #[serde(default)]
    pub pretrained: Option<PathBuf>,
    /// On a NaN or infinite loss or gradient, skip the step and count it instead of stopping
    /// the run.
    #[serde(default)]
    pub skip_nonfinite: bool,
}

fn default_seed() -> u64 {
    100 // the reference's torch.manual_seed(100)
}
fn one() -> usize {
    1
}
fn four() -> usize {
    4
}

/// Where the data comes from and how it is augmented.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Which dataset.
    pub dataset: DatasetKind,
    /// The dataset's root folder (not used by `synthetic`).
    #[serde(default)]
    pub data_path: Option<PathBuf>,
    /// Folder with the reference's split lists `<dataset>_{train,val,test}.txt` [default: the
    /// data path] (not used by `synthetic`).
    #[serde(default)]
    pub splits: Option<PathBuf>,
    /// Loader threads.
    #[serde(default = "two")]
    pub workers: usize,
    /// Random yaw rotation (the reference's `--disable_yaw_rotation_augmentation` turns it off).
    #[serde(default = "yes")]
    pub yaw: bool,
    /// Random left-right flip (`--disable_LR_filp_augmentation`).
    #[serde(default = "yes")]
    pub flip: bool,
    /// Random colour jitter, drawn per sample (`--disable_color_augmentation`).
    #[serde(default = "yes")]
    pub color: bool,
    /// Skip unreadable samples (and report how many) instead of stopping at the first.
    #[serde(default)]
    pub skip_bad: bool,
    /// Times the training list is read per epoch [default: the dataset's, 10 for Stanford2D3D as
    /// in the reference, else 1].
    #[serde(default)]
    pub train_repeat: Option<usize>,
    /// Scenes of the synthetic splits, stored as `[train, val, test]`; their scenes are drawn
    /// from the run's `seed`.
    #[serde(default = "synthetic_sizes")]
    pub synthetic: SyntheticSplits,
    /// Pseudo-labelled panoramas mixed into every training batch (`pano_train::distill`)
    /// [default: none].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pseudo: Option<PseudoConfig>,
}

impl DataConfig {
    /// The training augmentation these switches turn on.
    pub fn augment(&self) -> Augment {
        Augment {
            yaw: self.yaw,
            flip: self.flip,
            color: self.color,
        }
    }
}

/// Pseudo-labels in training (`data.pseudo`): the folder (`pano_data::pseudo`), how many
/// pseudo-labelled panoramas go with each labelled sample, and the weight of their loss.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PseudoConfig {
    /// The pseudo-label folder (with its `manifest.json`).
    pub folder: PathBuf,
    /// Pseudo-labelled panoramas per labelled sample of a batch (each batch gets
    /// `max(1, round(batch_size · ratio))`), from 0.01 to 8.
    #[serde(default = "one_f64")]
    pub ratio: f64,
    /// Weight of the pseudo-label loss against the BerHu of the labelled samples (> 0, at most
    /// 100).
    #[serde(default = "one_f64")]
    pub weight: f64,
}

fn one_f64() -> f64 {
    1.0
}

impl PseudoConfig {
    /// The field and reason of a value out of range.
    fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        if !(0.01..=8.0).contains(&self.ratio) {
            return Err((
                "data.pseudo.ratio",
                format!("must be from 0.01 to 8, got {}", self.ratio),
            ));
        }
        if !(self.weight > 0.0 && self.weight <= 100.0) {
            return Err((
                "data.pseudo.weight",
                format!("must be above 0 and at most 100, got {}", self.weight),
            ));
        }
        Ok(())
    }
}

fn two() -> usize {
    2
}
fn yes() -> bool {
    true
}
fn synthetic_sizes() -> SyntheticSplits {
    SyntheticSplits {
        train: 200,
        val: 16,
        test: 16,
    }
}

impl ExperimentConfig {
    /// One line naming the network and the data, e.g. `UniFuse resnet18 (cee fusion, SE),
    /// 64×128, on synthetic, batch 4`.
    pub fn summary(&self) -> String {
        format!(
            "{} on {}, batch {}",
            self.model.summary(),
            self.data.dataset.name(),
            self.batch_size
        )
    }

    /// Read and validate a config file.
    pub fn load(path: &Path) -> Result<Self> {
        let config = Self::parse(path)?;
        config.validate(&path.display().to_string())?;
        Ok(config)
    }

    /// Read a config file (at most [`MAX_CONFIG_BYTES`]) without validating its values, so that
    /// command-line flags can still change them.
    pub fn parse(path: &Path) -> Result<Self> {
        use std::io::Read;
        let file = std::fs::File::open(path).map_err(io_error(path))?;
        let mut text = String::new();
        file.take(MAX_CONFIG_BYTES + 1)
            .read_to_string(&mut text)
            .map_err(io_error(path))?;
        if text.len() as u64 > MAX_CONFIG_BYTES {
            return Err(TrainError::Config {
                source_name: path.display().to_string(),
                field: "file".into(),
                reason: format!("is larger than {MAX_CONFIG_BYTES} bytes: not a config"),
            });
        }
        Self::from_json(&text, &path.display().to_string())
    }

    /// Parse a config from JSON; `source_name` names it in errors. Unknown keys are refused in
    /// every section, `model` included (Burn's `Config` derive of [`NetConfig`] would ignore
    /// them, so they are checked here against the keys a `NetConfig` has).
    pub fn from_json(text: &str, source_name: &str) -> Result<Self> {
        let syntax = |source| TrainError::ConfigJson {
            source_name: source_name.into(),
            source,
        };
        let value: serde_json::Value = serde_json::from_str(text).map_err(syntax)?;
        if let Some(model) = value.get("model").and_then(|m| m.as_object()) {
            let known = serde_json::to_value(NetConfig::unifuse_resnet18())
                .expect("a NetConfig serialises");
            let known = known.as_object().expect("a NetConfig is an object");
            if let Some(unknown) = model.keys().find(|k| !known.contains_key(*k)) {
                let mut names: Vec<&str> = known.keys().map(String::as_str).collect();
                names.sort_unstable();
                return Err(TrainError::Config {
                    source_name: source_name.into(),
                    field: format!("model.{unknown}"),
                    reason: format!("unknown key; the model section has {}", names.join(", ")),
                });
            }
        }
        serde_json::from_str(text).map_err(syntax)
    }

    /// The config a resumed run goes on with: `self` is the run's saved config, `asked` the one
    /// the command line gives. Settings that only say how to go on may change (more `epochs`,
    /// the data's location `data.data_path`/`data.splits`/`data.pseudo.folder`, `data.workers`, `data.skip_bad`,
    /// `skip_nonfinite`, `save_every`, `keep_checkpoints`, `pictures`); `pretrained` is ignored
    /// (the weights come from the checkpoint). Any other change would make the run train
    /// something else than it did so far, and is refused naming every such field.
    pub fn resumed_with(&self, asked: &Self, source_name: &str) -> Result<Self> {
        const SAFE: [&str; 10] = [
            "save_every",
            "keep_checkpoints",
            "pictures",
            "pretrained",
            "skip_nonfinite",
            "data.data_path",
            "data.splits",
            "data.workers",
            "data.skip_bad",
            "data.pseudo.folder",
        ];
        // The cosine schedule spans the run: its length is part of what it trains.
        let epochs_safe = !matches!(self.optim.schedule, Schedule::Cosine { .. });
        let (saved, new) = (leaves(self), leaves(asked));
        let refused: Vec<&str> = saved
            .keys()
            .chain(new.keys())
            .filter(|k| saved.get(*k) != new.get(*k))
            .map(String::as_str)
            .filter(|k| !(SAFE.contains(k) || (*k == "epochs" && epochs_safe)))
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        if !refused.is_empty() {
            return Err(TrainError::Config {
                source_name: source_name.into(),
                field: refused.join(", "),
                reason: "cannot change when resuming: the run would go on training something \
                         else than it did so far (start a new run with another --out)"
                    .into(),
            });
        }
        Ok(Self {
            pretrained: self.pretrained.clone(),
            ..asked.clone()
        })
    }

    /// Check the values that JSON types cannot (sizes, counts, rates, Adam's constants) and
    /// that a real dataset has its paths; each error names `source_name` and the field.
    pub fn validate(&self, source_name: &str) -> Result<()> {
        let bad = |field: &str, reason: String| TrainError::Config {
            source_name: source_name.into(),
            field: field.into(),
            reason,
        };
        let (h, w) = (self.model.height, self.model.width);
        if !is_supported_height(h) {
            return Err(bad(
                "model.height",
                format!(
                    "must be a positive multiple of {SIZE_MULTIPLE} up to {MAX_NET_HEIGHT}, got {h}"
                ),
            ));
        }
        if w != 2 * h {
            return Err(bad(
                "model.width",
                format!("must be twice the height ({}), got {w}", 2 * h),
            ));
        }
        self.optim
            .validate()
            .map_err(|(field, reason)| bad(field, reason))?;
        let counts = [
            ("epochs", self.epochs, 1, MAX_EPOCHS),
            ("batch_size", self.batch_size, 1, MAX_BATCH),
            ("save_every", self.save_every, 1, usize::MAX),
            ("keep_checkpoints", self.keep_checkpoints, 1, usize::MAX),
            ("data.workers", self.data.workers, 0, MAX_WORKERS),
            (
                "data.train_repeat",
                self.data.train_repeat.unwrap_or(1),
                1,
                MAX_EPOCH_SAMPLES,
            ),
        ];
        for (field, value, min, max) in counts {
            check_count(value, min, max).map_err(|reason| bad(field, reason))?;
        }
        if let Some(p) = &self.data.pseudo {
            p.validate().map_err(|(field, reason)| bad(field, reason))?;
        }
        if self.data.dataset == DatasetKind::Synthetic {
            let s = self.data.synthetic;
            let splits = [
                ("train", s.train, 1),
                ("val", s.val, 1),
                ("test", s.test, 0),
            ];
            for (split, value, min) in splits {
                check_count(value, min, MAX_EPOCH_SAMPLES)
                    .map_err(|reason| bad(&format!("data.synthetic ({split} scenes)"), reason))?;
            }
            let repeat = self.data.train_repeat.unwrap_or(1);
            if s.train.saturating_mul(repeat) > MAX_EPOCH_SAMPLES {
                return Err(bad(
                    "data.synthetic (train scenes), data.train_repeat",
                    format!(
                        "{} scenes read {repeat} times is more than {MAX_EPOCH_SAMPLES} samples \
                         per epoch",
                        s.train
                    ),
                ));
            }
        } else if self.data.data_path.is_none() {
            return Err(bad(
                "data.data_path",
                format!(
                    "{} needs the dataset's folder (--data-path)",
                    self.data.dataset.name()
                ),
            ));
        }
        Ok(())
    }
}

/// Whether `value` is in `min..=max`, as the reason it is not.
fn check_count(value: usize, min: usize, max: usize) -> std::result::Result<(), String> {
    if value < min {
        Err(format!("must be at least {min}, got {value}"))
    } else if value > max {
        Err(format!("must be at most {max}, got {value}"))
    } else {
        Ok(())
    }
}

/// Every leaf value of a config by its dotted path (`model.height`, `optim.schedule.kind`).
fn leaves(config: &ExperimentConfig) -> BTreeMap<String, serde_json::Value> {
    fn walk(prefix: &str, v: serde_json::Value, out: &mut BTreeMap<String, serde_json::Value>) {
        match v {
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    let path = if prefix.is_empty() {
                        k
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&path, v, out);
                }
            }
            leaf => {
                out.insert(prefix.to_string(), leaf);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(
        "",
        serde_json::to_value(config).expect("a config serialises"),
        &mut out,
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const RECIPE: &str = include_str!("../../../configs/synthetic.json");

    fn with_model_key(key: &str, value: &str) -> String {
        RECIPE.replacen(
            "\"model\": {",
            &format!("\"model\": {{\"{key}\": {value},"),
            1,
        )
    }

    #[test]
    fn unknown_or_misspelt_model_keys_are_refused() {
        assert!(
            RECIPE.contains("\"model\": {"),
            "the recipe's layout changed"
        );
        ExperimentConfig::from_json(RECIPE, "recipe").unwrap();
        for (key, value) in [
            ("se_in_fusion", "false"),
            ("max_depth", "8"),
            ("heigth", "64"),
        ] {
            let err = ExperimentConfig::from_json(&with_model_key(key, value), "cfg.json")
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(&format!("cfg.json: model.{key}: unknown key")),
                "{err}"
            );
            assert!(
                err.contains("backbone, erp_padding, fusion, height, net, se, width"),
                "{err}"
            );
        }
    }

    /// A run's `config.json` as `pano train` wrote it while `data.synthetic` was a bare
    /// `[usize; 3]` (copied from such a run folder).
    const OLD_RUN_CONFIG: &str = r#"{
  "model": {
    "net": "UniFuse",
    "backbone": "resnet18",
    "fusion": "cee",
    "se": true,
    "height": 64,
    "width": 128
  },
  "data": {
    "dataset": "synthetic",
    "data_path": null,
    "splits": null,
    "workers": 2,
    "yaw": true,
    "flip": true,
    "color": true,
    "skip_bad": false,
    "train_repeat": null,
    "synthetic": [
      240,
      16,
      16
    ]
  },
  "optim": {
    "lr": 0.0003,
    "beta1": 0.9,
    "beta2": 0.999,
    "eps": 1e-8,
    "weight_decay": 0.0,
    "schedule": {
      "kind": "constant"
    }
  },
  "epochs": 6,
  "batch_size": 4,
  "seed": 100,
  "save_every": 1,
  "keep_checkpoints": 2,
  "pictures": 4,
  "pretrained": null,
  "skip_nonfinite": false
}"#;

    #[test]
    fn an_older_run_config_loads_and_writes_back_byte_for_byte() {
        let cfg = ExperimentConfig::from_json(OLD_RUN_CONFIG, "config.json").unwrap();
        let sizes = SyntheticSplits {
            train: 240,
            val: 16,
            test: 16,
        };
        assert_eq!(cfg.data.synthetic, sizes);
        // As the run folder's config.json is written (`start::prepare_folder`): unchanged but
        // for the padding, missing from older configs, written out as the zero it reads as.
        let written = serde_json::to_vec_pretty(&cfg).unwrap();
        let with_padding = OLD_RUN_CONFIG.replacen(
            "\"width\": 128\n",
            "\"width\": 128,\n    \"erp_padding\": \"zero\"\n",
            1,
        );
        assert_ne!(with_padding, OLD_RUN_CONFIG, "the test's edit missed");
        assert_eq!(String::from_utf8(written).unwrap(), with_padding);
        // Still three sizes, no more, no fewer.
        let two = OLD_RUN_CONFIG.replacen("240,\n      16,\n      16", "240,\n      16", 1);
        assert_ne!(two, OLD_RUN_CONFIG, "the test's edit missed");
        let err =
            pano_data::describe(&ExperimentConfig::from_json(&two, "config.json").unwrap_err());
        assert!(err.contains("expected an array of length 3"), "{err}");
    }

    #[test]
    fn sizes_and_rates_out_of_range_are_refused_naming_the_field() {
        let ok = ExperimentConfig::from_json(RECIPE, "r").unwrap();
        let check = |edit: &dyn Fn(&mut ExperimentConfig), field: &str| {
            let mut c = ok.clone();
            edit(&mut c);
            let err = c.validate("r").unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        };
        check(&|c| c.model.height = 1 << 20, "model.height");
        check(&|c| c.model.width = usize::MAX, "model.width");
        check(&|c| c.optim.lr = f64::NAN, "optim.lr");
        check(&|c| c.optim.lr = 0.0, "optim.lr");
    }

    /// Every numeric field of the recipe (and of the step and cosine schedules), set to 0, −1,
    /// a string, a huge float, u64::MAX, 1e12, 1.5 and 100 000: each is refused with an error
    /// naming the file (and the field, past the JSON types), or accepted only where the table
    /// below says the value is harmless (a run that diverges stops with its own error).
    #[test]
    fn every_numeric_field_is_checked_against_odd_values() {
        const VALUES: [&str; 8] = [
            "0",
            "-1",
            "\"NaN\"",
            "1e308",
            "18446744073709551615",
            "1e12",
            "1.5",
            "100000",
        ];
        // The values accepted: sizes and counts within their bounds, rates of any positive size.
        let accepted: BTreeMap<&str, &[&str]> = BTreeMap::from([
            ("data.workers", &["0"][..]),
            // [train, val, test] scenes: none of val, none or any number of test.
            ("data.synthetic.0", &["100000"][..]),
            ("data.synthetic.1", &["100000"][..]),
            ("data.synthetic.2", &["0", "100000"][..]),
            (
                "optim.lr",
                &["1e308", "18446744073709551615", "1e12", "1.5", "100000"][..],
            ),
            ("optim.beta1", &["0"][..]),
            ("optim.beta2", &["0"][..]),
            (
                "optim.eps",
                &["18446744073709551615", "1e12", "1.5", "100000"][..],
            ),
            (
                "optim.weight_decay",
                &["0", "18446744073709551615", "1e12", "1.5", "100000"][..],
            ),
            (
                "optim.schedule.every",
                &["18446744073709551615", "100000"][..],
            ),
            (
                "optim.schedule.gamma",
                &["1e308", "18446744073709551615", "1e12", "1.5", "100000"][..],
            ),
            ("optim.schedule.min_lr", &["0"][..]),
            ("epochs", &["100000"][..]),
            ("seed", &["0", "18446744073709551615", "100000"][..]),
            ("save_every", &["18446744073709551615", "100000"][..]),
            ("keep_checkpoints", &["18446744073709551615", "100000"][..]),
            ("pictures", &["0", "18446744073709551615", "100000"][..]),
        ]);
        let mut base: serde_json::Value = serde_json::from_str(RECIPE).unwrap();
        base["data"]["train_repeat"] = 1.into();
        base["keep_checkpoints"] = 2.into();
        let schedules = [
            None,
            Some(serde_json::json!({"kind": "step", "every": 5, "gamma": 0.5})),
            Some(serde_json::json!({"kind": "cosine", "min_lr": 0.0})),
        ];
        let mut seen = Vec::new();
        for schedule in schedules {
            let mut base = base.clone();
            if let Some(schedule) = schedule {
                base["optim"]["schedule"] = schedule;
            }
            let mut numeric = Vec::new();
            numeric_leaves(&base, String::new(), &mut numeric);
            for pointer in numeric {
                // The table's key (array elements by index) and the name errors give.
                let key = pointer.trim_start_matches('/').replace('/', ".");
                let field = key.trim_end_matches(|c: char| c.is_ascii_digit() || c == '.');
                for value in VALUES {
                    let mut v = base.clone();
                    *v.pointer_mut(&pointer).unwrap() = serde_json::from_str(value).unwrap();
                    let text = serde_json::to_string(&v).unwrap();
                    let outcome = ExperimentConfig::from_json(&text, "cfg.json")
                        .and_then(|c| c.validate("cfg.json").map(|()| c));
                    let allowed = accepted
                        .get(key.as_str())
                        .is_some_and(|a| a.contains(&value));
                    match outcome {
                        Ok(_) => assert!(allowed, "{key} = {value} accepted"),
                        Err(e) => {
                            let msg = pano_data::describe(&e);
                            assert!(!allowed, "{key} = {value} refused: {msg}");
                            assert!(msg.starts_with("cfg.json"), "{msg}");
                            if matches!(e, TrainError::Config { .. }) {
                                assert!(msg.contains(field), "{field} not named: {msg}");
                            }
                        }
                    }
                    seen.push(key.clone());
                }
            }
        }
        for field in accepted.keys() {
            assert!(seen.iter().any(|s| s == field), "{field} never tried");
        }
        // The cases of the bug report, by name.
        for (from, to, field) in [
            ("\"beta1\": 0.9", "\"beta1\": 1.5", "optim.beta1"),
            (
                "\"weight_decay\": 0.0",
                "\"weight_decay\": -1",
                "optim.weight_decay",
            ),
            ("\"eps\": 1e-08", "\"eps\": 0", "optim.eps"),
            ("\"workers\": 2", "\"workers\": 100000", "data.workers"),
            ("240,", "1000000000000,", "data.synthetic (train scenes)"),
        ] {
            let text = RECIPE.replace(from, to);
            assert_ne!(text, RECIPE, "{from}");
            let err = ExperimentConfig::from_json(&text, "cfg.json")
                .unwrap()
                .validate("cfg.json")
                .unwrap_err()
                .to_string();
            assert!(err.starts_with(&format!("cfg.json: {field}: ")), "{err}");
        }
    }

    /// The JSON pointers of every number in `v`.
    fn numeric_leaves(v: &serde_json::Value, at: String, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Number(_) => out.push(at),
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    numeric_leaves(v, format!("{at}/{k}"), out);
                }
            }
            serde_json::Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    numeric_leaves(v, format!("{at}/{i}"), out);
                }
            }
            _ => {}
        }
    }

    #[test]
    fn epochs_may_grow_on_resume_unless_the_schedule_spans_the_run() {
        let saved = ExperimentConfig::from_json(RECIPE, "r").unwrap();
        let more = ExperimentConfig {
            epochs: saved.epochs + 4,
            ..saved.clone()
        };
        assert_eq!(saved.resumed_with(&more, "r").unwrap(), more);
        let cosine = ExperimentConfig {
            optim: OptimConfig {
                schedule: Schedule::Cosine { min_lr: 0.0 },
                ..saved.optim.clone()
            },
            ..saved
        };
        let longer = ExperimentConfig {
            epochs: cosine.epochs + 4,
            ..cosine.clone()
        };
        let err = cosine.resumed_with(&longer, "r").unwrap_err().to_string();
        assert!(
            err.contains("r: epochs: cannot change when resuming"),
            "{err}"
        );
    }
}
