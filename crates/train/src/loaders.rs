//! The datasets and loaders of a run's splits, as its configuration describes them.

use burn::prelude::*;
use pano_data::{
    CubeStrip, Dataset, DatasetKind, Loader, LoaderConfig, OpenOptions, Split, SplitSpec, open,
};

use crate::config::ExperimentConfig;
use crate::error::{Result, TrainError};

/// Open one split of the configured dataset at the network's size.
pub fn open_split(cfg: &ExperimentConfig, split: Split) -> Result<Dataset> {
    let data = &cfg.data;
    let sel = match data.dataset {
        DatasetKind::Synthetic => SplitSpec::synthetic(split),
        kind => {
            let bad = |field: &str, reason: String| TrainError::Config {
                source_name: "data".into(),
                field: field.into(),
                reason,
            };
            let root = data.data_path.as_ref().ok_or_else(|| {
                bad(
                    "--data-path",
                    format!("dataset {kind} needs its folder (--data-path DIR)"),
                )
            })?;
            if !root.is_dir() {
                let reason = format!("{} is not a folder (the dataset's root)", root.display());
                return Err(bad("--data-path", reason));
            }
            let splits = data.splits.as_ref().unwrap_or(root);
            let list = kind
                .split_list(splits, split)
                .map_err(|e| bad("--splits", e.to_string()))?;
            SplitSpec::list(split, list)
        }
    };
    let options = OpenOptions {
        repeat: if split == Split::Train {
            data.train_repeat
        } else {
            None
        },
        synthetic: data.synthetic,
        synthetic_seed: cfg.seed,
    };
    let (h, w) = (cfg.model.height, cfg.model.width);
    Ok(open(
        data.dataset,
        data.data_path.as_deref(),
        sel,
        h,
        w,
        &options,
    )?)
}

/// The loader of one split: training shuffles, drops the last partial batch, augments as
/// configured and uploads the loss's targets; validation and test read every sample in order
/// and keep depth and mask on the host (the metrics read them there). `cube_strip`: where the
/// cube strip is computed (the caller knows its backend).
pub fn loader(
    cfg: &ExperimentConfig,
    split: Split,
    device: &Device,
    cube_strip: CubeStrip,
) -> Result<Loader> {
    let d = &cfg.data;
    let mut lc = match split {
        Split::Train => LoaderConfig::train(cfg.batch_size, cfg.seed),
        _ => LoaderConfig::eval(cfg.batch_size),
    };
    if split == Split::Train {
        lc.augment = d.augment();
    }
    lc.workers = d.workers;
    lc.skip_bad = d.skip_bad;
    lc.cube_strip = cube_strip;
    Ok(Loader::new(open_split(cfg, split)?, lc, device))
}
