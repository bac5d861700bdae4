//! Run directories and checkpoints. Every file is written to a temporary name and renamed, and a
//! checkpoint is a folder renamed into place only when complete, so an interruption (or a full
//! disk) never leaves a broken checkpoint behind: at worst the last one is missing.
//!
//! ```text
//! RUN_DIR/
//!   config.json               the experiment, written first
//!   steps.csv  epochs.csv     per-step loss, per-epoch validation metrics
//!   training.png              loss and validation AbsRel, refreshed every epoch
//!   samples/epoch-NNNN-*.png  validation predictions
//!   checkpoints/epoch-NNNN/   model.bpk (Burn record), optim.bpk (Adam state), state.json
//!   checkpoints/latest        name of the newest complete checkpoint
//!   best/model.bpk            the best validation AbsRel, with its network config (eval/predict)
//!   lock                      held (an OS file lock) by the process training in the folder
//! ```

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::store::ModuleRecord;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError, io_error};

/// Where a run stands; saved with every checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epoch: usize,
    /// Optimizer steps taken.
    pub step: u64,
    /// Best validation AbsRel so far and the epoch it was reached at.
    pub best: Option<(f64, usize)>,
}

pub use pano_data::io::write_atomic;

/// A claim on a run folder while a process trains in it: the OS's advisory lock on the file
/// `RUN/lock` (holding the owner's process id). The lock ends with the process, however it
/// ends (`kill -9` included), so a stale file never blocks a later run.
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

impl RunLock {
    /// Claim `run` (created if needed), or fail naming the process that holds it.
    pub fn claim(run: &Path) -> Result<Self> {
        use std::io::{Read, Seek, Write};
        std::fs::create_dir_all(run).map_err(io_error(run))?;
        let path = run.join("lock");
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io_error(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut owner = String::new();
                let _ = file.read_to_string(&mut owner);
                return Err(TrainError::RunLocked {
                    path: run.to_path_buf(),
                    pid: owner.trim().to_string(),
                });
            }
            Err(std::fs::TryLockError::Error(cause)) => {
                return Err(TrainError::Io { path, cause });
            }
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| write!(file, "{}", std::process::id()))
            .map_err(io_error(&path))?;
        Ok(Self { _file: file })
    }
}

/// Serialise a module's parameters (and BatchNorm statistics) to bytes. Takes the `valid()` copy:
/// right after a training step the live module's running statistics are one step stale
/// (as measured with Burn 0.22.1).
pub fn module_bytes<M: Module>(model: &M) -> Result<Vec<u8>> {
    let bytes = model
        .valid()
        .into_record()
        .into_bytes()
        .map_err(|source| TrainError::Record {
            path: PathBuf::from("<model>"),
            source,
        })?;
    Ok(bytes.to_vec())
}

/// Load a module's parameters from a Burn record file, refusing a damaged file or one of another
/// architecture with an error naming the file.
pub fn load_record<M: Module>(model: M, path: &Path) -> Result<M> {
    let bytes = std::fs::read(path).map_err(io_error(path))?;
    let bad = |source| TrainError::Record {
        path: path.into(),
        source,
    };
    let record =
        ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes)).map_err(bad)?;
    model.try_load_record(record).map_err(bad)
}

/// The checkpoints folder of a run.
pub fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

/// Save a complete checkpoint after `state.epoch` epochs, point `latest` at it, then delete all
/// but the newest `keep` checkpoints (a UniFuse R18 checkpoint with Adam's state is ~360 MB).
pub fn save_run_checkpoint<M: Module>(
    run: &Path,
    model: &M,
    optim: &ModuleOptimizer,
    state: &TrainState,
    keep: usize,
) -> Result<PathBuf> {
    let dir = checkpoints_dir(run);
    std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let name = format!("{CHECKPOINT_PREFIX}{:04}", state.epoch);
    let tmp = dir.join(format!(".{name}.tmp"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_error(&tmp))?;
    }
    std::fs::create_dir(&tmp).map_err(io_error(&tmp))?;
    write_atomic(&tmp.join("model.bpk"), &module_bytes(model)?)?;
    let optim_bytes = optim.into_bytes().map_err(|source| TrainError::Record {
        path: tmp.join("optim.bpk"),
        source,
    })?;
    write_atomic(&tmp.join("optim.bpk"), &optim_bytes)?;
    let json = serde_json::to_vec_pretty(state).expect("TrainState serialises");
    write_atomic(&tmp.join("state.json"), &json)?;
    let done = dir.join(&name);
    if done.exists() {
        std::fs::remove_dir_all(&done).map_err(io_error(&done))?;
    }
    std::fs::rename(&tmp, &done).map_err(io_error(&done))?;
    pano_data::io::sync_dir(&dir)?;
    write_atomic(&dir.join("latest"), name.as_bytes())?;
    let mut old = complete_checkpoints(&dir)?;
    old.sort_by_key(|(epoch, _)| std::cmp::Reverse(*epoch));
    for (_, stale) in old.iter().skip(keep.max(1)) {
        std::fs::remove_dir_all(stale).map_err(io_error(stale))?;
    }
    Ok(done)
}

/// Checkpoint folders are named `epoch-NNNN` (at least four digits).
const CHECKPOINT_PREFIX: &str = "epoch-";

/// The complete checkpoint folders in `dir` (renamed into place, so holding `state.json`) with
/// their epoch, parsed as a number: `epoch-10000` is newer than `epoch-9999`.
fn complete_checkpoints(dir: &Path) -> Result<Vec<(usize, PathBuf)>> {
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
            && path.join("state.json").is_file()
        {
            found.push((epoch, path));
        }
    }
    Ok(found)
}

/// The newest complete checkpoint of a run, if any: the one `checkpoints/latest` names, or, when
/// that file is missing or names a folder that is gone, the complete checkpoint of the highest
/// epoch (with a warning).
pub fn latest_checkpoint(run: &Path) -> Result<Option<PathBuf>> {
    let dir = checkpoints_dir(run);
    let latest = dir.join("latest");
    if latest.exists() {
        let name = std::fs::read_to_string(&latest).map_err(io_error(&latest))?;
        let named = dir.join(name.trim());
        if !name.trim().is_empty() && named.join("state.json").is_file() {
            return Ok(Some(named));
        }
        eprintln!(
            "warning: {} names {}, which is not a complete checkpoint; using the newest one there is",
            latest.display(),
            named.display()
        );
    }
    Ok(complete_checkpoints(&dir)?
        .into_iter()
        .max_by_key(|(epoch, _)| *epoch)
        .map(|(_, path)| path))
}

/// Load a checkpoint folder written by [`save_run_checkpoint`] into `model` and `optim`.
pub fn load_run_checkpoint<M: Module>(
    dir: &Path,
    model: M,
    optim: ModuleOptimizer,
) -> Result<(M, ModuleOptimizer, TrainState)> {
    let model = load_record(model, &dir.join("model.bpk"))?;
    let optim_path = dir.join("optim.bpk");
    let bytes = std::fs::read(&optim_path).map_err(io_error(&optim_path))?;
    let optim = optim
        .from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
        .map_err(|source| TrainError::Record {
            path: optim_path.clone(),
            source,
        })?;
    let state_path = dir.join("state.json");
    let text = std::fs::read_to_string(&state_path).map_err(io_error(&state_path))?;
    let state = serde_json::from_str(&text).map_err(|source| TrainError::State {
        path: state_path.clone(),
        source,
    })?;
    Ok((model, optim, state))
}

#[cfg(test)]
mod tests {
    use burn::nn::{Linear, LinearConfig};
    use burn::prelude::*;

    use super::*;

    fn temp_dir(name: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("pano-ckpt-{name}-"))
            .tempdir()
            .expect("a temporary folder")
    }

    #[test]
    fn checkpoint_round_trip_and_truncated_file_is_refused() {
        let device = Device::flex();
        let dir_tmp = temp_dir("rt");
        let dir = dir_tmp.path().to_path_buf();
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        let optim = burn::optim::AdamConfig::new().init();
        let state = TrainState {
            epoch: 3,
            step: 42,
            best: Some((0.5, 2)),
        };
        let saved = save_run_checkpoint(&dir, &model, &optim, &state, 2).unwrap();
        for epoch in 4..6 {
            let later = TrainState {
                epoch,
                ..state.clone()
            };
            save_run_checkpoint(&dir, &model, &optim, &later, 2).unwrap();
        }
        assert!(!saved.exists(), "only the newest two checkpoints are kept");
        let saved = latest_checkpoint(&dir).unwrap().unwrap();
        assert!(saved.ends_with("epoch-0005") && dir.join("checkpoints/epoch-0004").exists());
        let fresh: Linear = LinearConfig::new(3, 2).init(&device);
        let (loaded, _, back) =
            load_run_checkpoint(&saved, fresh, burn::optim::AdamConfig::new().init()).unwrap();
        assert_eq!(back, TrainState { epoch: 5, ..state });
        let w = |m: &Linear| m.weight.val().into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(w(&loaded), w(&model));

        let file = saved.join("model.bpk");
        let bytes = std::fs::read(&file).unwrap();
        std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
        let fresh: Linear = LinearConfig::new(3, 2).init(&device);
        let Err(err) = load_run_checkpoint(&saved, fresh, burn::optim::AdamConfig::new().init())
        else {
            panic!("a truncated checkpoint loaded");
        };
        assert!(matches!(err, TrainError::Record { .. }), "{err}");
        assert!(err.to_string().contains("model.bpk"), "{err}");
    }

    #[test]
    fn pruning_orders_epochs_as_numbers_and_a_dangling_latest_falls_back() {
        let device = Device::flex();
        let dir_tmp = temp_dir("prune");
        let dir = dir_tmp.path().to_path_buf();
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        let optim = burn::optim::AdamConfig::new().init();
        for epoch in [9998, 9999, 10000] {
            let state = TrainState {
                epoch,
                ..TrainState::default()
            };
            save_run_checkpoint(&dir, &model, &optim, &state, 2).unwrap();
        }
        let ckpts = dir.join("checkpoints");
        // As text, "epoch-10000" < "epoch-9998": the newest would have been deleted.
        assert!(ckpts.join("epoch-10000").is_dir() && ckpts.join("epoch-9999").is_dir());
        assert!(!ckpts.join("epoch-9998").exists());
        // `latest` naming a folder that is gone: the newest complete one is used.
        std::fs::write(ckpts.join("latest"), "epoch-12345").unwrap();
        let found = latest_checkpoint(&dir).unwrap().unwrap();
        assert!(found.ends_with("epoch-10000"), "{}", found.display());
        // An incomplete folder (no state.json) is never taken.
        std::fs::remove_file(ckpts.join("epoch-10000/state.json")).unwrap();
        let found = latest_checkpoint(&dir).unwrap().unwrap();
        assert!(found.ends_with("epoch-9999"), "{}", found.display());
    }

    #[test]
    fn checkpoint_of_another_shape_is_refused() {
        let device = Device::flex();
        let dir_tmp = temp_dir("shape");
        let dir = dir_tmp.path().to_path_buf();
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        let saved = save_run_checkpoint(
            &dir,
            &model,
            &burn::optim::AdamConfig::new().init(),
            &TrainState::default(),
            1,
        )
        .unwrap();
        let other: Linear = LinearConfig::new(4, 2).init(&device);
        let err = load_record(other, &saved.join("model.bpk")).unwrap_err();
        assert!(err.to_string().contains("model.bpk"), "{err}");
    }
}
