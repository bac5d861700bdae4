//! The checkpoint folders of a training run as inference reads them: which network a
//! `--checkpoint` argument names, and its verified weights. A checkpoint folder
//! (`RUN/checkpoints/epoch-NNNN/`) holds `model.bpk` (the Burn record of the network),
//! `state.json` (the CRC-32 of the files beside it, and the training state) and, for training,
//! `optim.bpk`; the run's `config.json` holds the network's configuration under `model`.
//! `pano-train` writes the folders and resumes from them (the optimiser state, the training
//! state, the run lock), with the names, checksums and checks of this file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use serde::{Deserialize, Serialize};

use crate::finite::module_is_finite;
use crate::net::{DepthNet, NetConfig};
use crate::weights::{WeightsError, load_net_or_state_dict};

/// The network's record in a checkpoint folder.
pub const MODEL_FILE: &str = "model.bpk";
/// The state and checksums of a checkpoint folder.
pub const STATE_FILE: &str = "state.json";
/// Checkpoint folders are named `epoch-NNNN` (at least four digits).
pub const CHECKPOINT_PREFIX: &str = "epoch-";

/// The CRC-32 of a file's bytes, as `state.json` records it (8 hex digits).
pub fn crc32(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

/// The checksums a checkpoint's `state.json` records, by file name (`model.bpk`,
/// `optim.bpk`); empty in checkpoints of versions before them, which load unchecked.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Checksums {
    /// CRC-32 ([`crc32`]) of each file.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub crc32: BTreeMap<String, String>,
}

impl Checksums {
    /// The checksums in the `state.json` of checkpoint `dir`.
    pub fn read(dir: &Path) -> Result<Self, WeightsError> {
        read_json(&dir.join(STATE_FILE))
    }

    /// The bytes of `file` in checkpoint `dir`, refused if they are not those recorded.
    pub fn verified_bytes(&self, dir: &Path, file: &str) -> Result<Vec<u8>, WeightsError> {
        let path = dir.join(file);
        let bytes = std::fs::read(&path).map_err(io_error(&path))?;
        if let Some(expected) = self.crc32.get(file) {
            let found = crc32(&bytes);
            if found != *expected {
                return Err(unusable(
                    dir,
                    file,
                    format!(
                        "damaged: its checksum is {found}, {STATE_FILE} recorded {expected} \
                         when it was written"
                    ),
                ));
            }
        }
        Ok(bytes)
    }
}

/// A checkpoint's `state.json` (or a run's `config.json`) read as `T`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, WeightsError> {
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    serde_json::from_str(&text).map_err(|source| WeightsError::State {
        path: path.to_path_buf(),
        source,
    })
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> WeightsError {
    let path = path.to_path_buf();
    move |source| WeightsError::Io { path, source }
}

/// The complete checkpoint folders in `dir` (renamed into place, so holding `state.json`) with
/// their epoch, parsed as a number: `epoch-10000` is newer than `epoch-9999`.
pub fn complete_checkpoints(dir: &Path) -> Result<Vec<(usize, PathBuf)>, WeightsError> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_error(dir))? {
        let path = entry.map_err(io_error(dir))?.path();
        let epoch = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix(CHECKPOINT_PREFIX))
            .and_then(|n| n.parse::<usize>().ok());
        if let Some(epoch) = epoch
            && path.join(STATE_FILE).is_file()
        {
            found.push((epoch, path));
        }
    }
    Ok(found)
}

/// What to do about a checkpoint that cannot be used: its previous one, if the run keeps one.
fn advice(dir: &Path) -> String {
    let this = dir
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix(CHECKPOINT_PREFIX))
        .and_then(|n| n.parse::<usize>().ok());
    let parent = dir.parent().unwrap_or(Path::new("."));
    let previous = complete_checkpoints(parent)
        .unwrap_or_default()
        .into_iter()
        .filter(|(epoch, _)| this.is_some_and(|t| *epoch < t))
        .max_by_key(|(epoch, _)| *epoch);
    match previous {
        Some((_, prev)) => format!(
            "the previous checkpoint is {}: move {} out of {} to resume from it",
            prev.display(),
            dir.display(),
            parent.display()
        ),
        None => format!(
            "the run keeps no earlier checkpoint: move {} out of {} and start the run again \
             without --resume",
            dir.display(),
            parent.display()
        ),
    }
}

/// The error for a file of checkpoint `dir` that cannot be used, naming the checkpoint to use
/// instead.
pub fn unusable(dir: &Path, file: &str, reason: String) -> WeightsError {
    WeightsError::Unusable {
        path: dir.join(file),
        reason,
        advice: advice(dir),
    }
}

/// The model of checkpoint `dir` loaded into `model`, verified: its checksum in `sums`, the
/// architecture (Burn's record loading) and finiteness.
pub fn load_verified_model<M: Module>(
    dir: &Path,
    model: M,
    sums: &Checksums,
) -> Result<M, WeightsError> {
    let bytes = sums.verified_bytes(dir, MODEL_FILE)?;
    let record = ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes));
    let model = record
        .and_then(|r| model.try_load_record(r))
        .map_err(|source| WeightsError::Record {
            path: dir.join(MODEL_FILE),
            source,
        })?;
    if !module_is_finite(&model) {
        return Err(unusable(
            dir,
            MODEL_FILE,
            "holds a NaN or infinite weight or BatchNorm statistic".into(),
        ));
    }
    Ok(model)
}

/// Where the network of a `--checkpoint` argument is: a network file that carries its
/// configuration, or a checkpoint folder of a run.
enum Source {
    Net(PathBuf),
    Checkpoint(PathBuf),
}

/// Resolve a `--checkpoint` argument: a checkpoint folder (`RUN/checkpoints/epoch-N`, or its
/// `model.bpk`, or `RUN/checkpoints/latest`), a run folder (its `best/model.bpk`), or a network
/// file (`best/model.bpk`, a reference `model.pth`).
fn resolve(path: &Path) -> Result<Source, WeightsError> {
    let is_checkpoint =
        |dir: &Path| dir.join(STATE_FILE).is_file() && dir.join(MODEL_FILE).is_file();
    if path.is_dir() {
        return Ok(if is_checkpoint(path) {
            Source::Checkpoint(path.to_path_buf())
        } else {
            Source::Net(path.join("best").join(MODEL_FILE))
        });
    }
    let parent = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().and_then(|n| n.to_str());
    if name == Some("latest") && parent.file_name().is_some_and(|n| n == "checkpoints") {
        let text = std::fs::read_to_string(path).map_err(io_error(path))?;
        return Ok(Source::Checkpoint(parent.join(text.trim())));
    }
    if name == Some(MODEL_FILE) && is_checkpoint(parent) {
        return Ok(Source::Checkpoint(parent.to_path_buf()));
    }
    Ok(Source::Net(path.to_path_buf()))
}

/// The `model` section of a run's `config.json`.
#[derive(Deserialize)]
struct RunConfig {
    model: NetConfig,
}

/// The network to evaluate or predict with, named by a `--checkpoint` argument (see
/// [`resolve`]), verified: a network file's checksum
/// ([`load_net`](crate::weights::load_net)), a checkpoint's checksum with its run's
/// `config.json` for the architecture, and finiteness; a plain state dict (a PyTorch file
/// without the reference's settings) goes into a network of `plain`
/// ([`load_net_or_state_dict`]). Returns the configuration, the network and the file it came
/// from.
pub fn load_model(
    path: &Path,
    device: &Device,
    plain: &NetConfig,
) -> Result<(NetConfig, DepthNet, PathBuf), WeightsError> {
    match resolve(path)? {
        Source::Net(file) => {
            let (config, net) = load_net_or_state_dict(&file, device, plain)?;
            if !module_is_finite(&net) {
                return Err(WeightsError::Unusable {
                    path: file,
                    reason: "holds a NaN or infinite weight or BatchNorm statistic".into(),
                    advice: "use another copy, or a checkpoint of its run".into(),
                });
            }
            Ok((config, net, file))
        }
        Source::Checkpoint(dir) => {
            let run = dir
                .parent()
                .and_then(Path::parent)
                .unwrap_or(Path::new("."));
            let config_path = run.join("config.json");
            let config = read_json::<RunConfig>(&config_path)?.model;
            let net = config.init(device).map_err(|source| WeightsError::Config {
                path: config_path,
                source,
            })?;
            let net = load_verified_model(&dir, net, &Checksums::read(&dir)?)?;
            Ok((config, net, dir.join(MODEL_FILE)))
        }
    }
}
