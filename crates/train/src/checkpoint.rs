//! Run directories and checkpoints. Every file is written to a temporary name and renamed, and a
//! checkpoint is a folder renamed into place only when complete, so an interruption (or a full
//! disk) never leaves a broken checkpoint behind: at worst the last one is missing. A
//! checkpoint's `state.json` holds the CRC-32 of its `model.bpk` and `optim.bpk`, and every
//! reader verifies them, the weights' and Adam moments' finiteness, and that the optimiser
//! state is the network's, before using a checkpoint. The names, the checksums and the
//! network's checks are [`pano_model::checkpoint`]'s (inference reads checkpoints there); this
//! file writes checkpoints and resumes from them (the optimiser and training state, the lock).
//!
//! ```text
//! RUN_DIR/
//!   config.json               the experiment, written first
//!   steps.csv  epochs.csv     per-step loss, per-epoch validation metrics
//!   training.png              loss and validation AbsRel, refreshed every epoch
//!   samples/epoch-NNNN-*.png  validation predictions
//!   checkpoints/epoch-NNNN/   model.bpk (Burn record), optim.bpk (Adam state), state.json
//!                             (epoch, step, best, CRC-32 of the two files)
//!   checkpoints/latest        name of the newest complete checkpoint
//!   best/model.bpk            the best validation AbsRel, with its network config (eval/predict)
//!   lock                      held (an OS file lock) by the process training in the folder
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use burn::store::burn_pack::{self, DType};
use pano_data::io::write_atomic;
use pano_model::WeightsError;
use pano_model::checkpoint::{
    CHECKPOINT_PREFIX, Checksums, MODEL_FILE, STATE_FILE, complete_checkpoints, crc32,
    load_verified_model, read_json, unusable,
};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError, io_error};
use crate::reporter::Reporter;

/// Where a run stands; saved with every checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epoch: usize,
    /// Optimizer steps taken.
    pub step: u64,
    /// Best validation AbsRel so far and the epoch it was reached at.
    pub best: Option<(f64, usize)>,
    /// Where the run stopped inside epoch `epoch + 1` (a graceful stop), if it did: a resume
    /// goes on from that batch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_epoch: Option<EpochProgress>,
}

/// How far an epoch got before a graceful stop, and its sums so far (so that the epoch's row of
/// `epochs.csv` is the uninterrupted one's).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpochProgress {
    /// Batches of the epoch consumed (steps taken or skipped).
    pub batches: usize,
    /// Sum of the losses of the steps taken.
    pub loss_sum: f64,
    /// Steps taken.
    pub steps: usize,
    /// Batches without a valid pixel (no step).
    pub empty: usize,
    /// Steps skipped for a non-finite loss or gradient (with `skip_nonfinite`).
    pub nonfinite: usize,
}

/// What a checkpoint's `state.json` holds: the state, and the CRC-32 of each file beside it.
#[derive(Serialize, Deserialize)]
struct StateFile {
    #[serde(flatten)]
    state: TrainState,
    #[serde(flatten)]
    sums: Checksums,
}

/// The Adam state of a checkpoint folder (beside [`MODEL_FILE`] and [`STATE_FILE`]).
const OPTIM_FILE: &str = "optim.bpk";

/// A claim on a run folder while a process trains in it: the OS's advisory lock on the file
/// `RUN/lock` (holding the owner's process id). The lock ends with the process, however it
/// ends (`kill -9` included), so a stale file never blocks a later run. A run that made its
/// folder and fails before writing anything else leaves no folder behind: dropping the claim
/// removes the folders it created when the run folder holds only the lock.
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
    /// The folders this claim created, the run folder first, then its new parents.
    created: Vec<PathBuf>,
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let Some(run) = self.created.first() else {
            return;
        };
        let only_lock = std::fs::read_dir(run).is_ok_and(|entries| {
            entries
                .map(|e| e.map(|e| e.file_name()))
                .collect::<std::io::Result<Vec<_>>>()
                .is_ok_and(|names| names == ["lock"])
        });
        // Best effort: what stays is only an empty folder.
        if only_lock && std::fs::remove_file(run.join("lock")).is_ok() {
            for dir in &self.created {
                if std::fs::remove_dir(dir).is_err() {
                    break;
                }
            }
        }
    }
}

impl RunLock {
    /// Claim `run` (created if needed), or fail naming the process that holds it.
    pub fn claim(run: &Path) -> Result<Self> {
        use std::io::{Read, Seek, Write};
        let created = run
            .ancestors()
            .take_while(|dir| !dir.as_os_str().is_empty() && !dir.exists())
            .map(Path::to_path_buf)
            .collect();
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
        Ok(Self {
            _file: file,
            created,
        })
    }
}

/// Serialise a module's parameters (and BatchNorm statistics) to bytes. Takes the `valid()` copy:
/// right after a training step the live module's running statistics are one step stale
/// (as measured with Burn 0.22.1).
pub fn module_bytes<M: Module>(model: &M) -> Result<Vec<u8>> {
    let bytes =
        model
            .valid()
            .into_record()
            .into_bytes()
            .map_err(|source| WeightsError::Record {
                path: PathBuf::from("<model>"),
                source,
            })?;
    Ok(bytes.to_vec())
}

/// The checkpoints folder of a run.
pub fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

/// Save a complete checkpoint after `state.epoch` epochs (`epoch-N`; one stopped inside epoch
/// N is `epoch-N` too, replaced when that epoch ends), point `latest` at it, then delete all but
/// the newest `keep` checkpoints (a UniFuse R18 checkpoint with Adam's state is ~360 MB).
pub fn save_run_checkpoint<M: Module>(
    run: &Path,
    model: &M,
    optim: &ModuleOptimizer,
    state: &TrainState,
    keep: usize,
) -> Result<PathBuf> {
    let dir = checkpoints_dir(run);
    std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let epoch = state.epoch + usize::from(state.in_epoch.is_some());
    let name = format!("{CHECKPOINT_PREFIX}{epoch:04}");
    let tmp = dir.join(format!(".{name}.tmp"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_error(&tmp))?;
    }
    std::fs::create_dir(&tmp).map_err(io_error(&tmp))?;
    if let Err(e) = write_checkpoint_files(&tmp, model, optim, state) {
        // A full disk, say: the partial folder goes, so that it holds no space.
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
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

/// The three files of a checkpoint into the folder `dir`.
fn write_checkpoint_files<M: Module>(
    dir: &Path,
    model: &M,
    optim: &ModuleOptimizer,
    state: &TrainState,
) -> Result<()> {
    let model_bytes = module_bytes(model)?;
    write_atomic(&dir.join(MODEL_FILE), &model_bytes)?;
    let optim_bytes = optim.into_bytes().map_err(|source| WeightsError::Record {
        path: dir.join(OPTIM_FILE),
        source,
    })?;
    write_atomic(&dir.join(OPTIM_FILE), &optim_bytes)?;
    let file = StateFile {
        state: state.clone(),
        sums: Checksums {
            crc32: BTreeMap::from([
                (MODEL_FILE.to_string(), crc32(&model_bytes)),
                (OPTIM_FILE.to_string(), crc32(&optim_bytes)),
            ]),
        },
    };
    let json = serde_json::to_vec_pretty(&file).expect("a state file serialises");
    Ok(write_atomic(&dir.join(STATE_FILE), &json)?)
}

/// Remove the checkpoint folders left half-written (`checkpoints/.epoch-NNNN.tmp`) by a run
/// that was stopped while writing one, saying so to `report`; called by the process holding the
/// run's [`RunLock`], so no other process is writing them.
pub fn remove_partial_checkpoints(run: &Path, report: &dyn Reporter) -> Result<()> {
    let dir = checkpoints_dir(run);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(());
    };
    for entry in entries {
        let path = entry.map_err(io_error(&dir))?.path();
        let partial = path.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
            n.starts_with(&format!(".{CHECKPOINT_PREFIX}")) && n.ends_with(".tmp")
        });
        if partial && path.is_dir() {
            std::fs::remove_dir_all(&path).map_err(io_error(&path))?;
            report.line(&format!(
                "removed {}: a checkpoint that a stopped run left half-written",
                path.display()
            ));
        }
    }
    Ok(())
}

/// The newest complete checkpoint of a run, if any: the one `checkpoints/latest` names, or, when
/// that file is missing or names a folder that is gone, the complete checkpoint of the highest
/// epoch (with a warning to `report`).
pub fn latest_checkpoint(run: &Path, report: &dyn Reporter) -> Result<Option<PathBuf>> {
    let dir = checkpoints_dir(run);
    let latest = dir.join("latest");
    if latest.exists() {
        let name = std::fs::read_to_string(&latest).map_err(io_error(&latest))?;
        let named = dir.join(name.trim());
        if !name.trim().is_empty() && named.join("state.json").is_file() {
            return Ok(Some(named));
        }
        report.line(&format!(
            "warning: {} names {}, which is not a complete checkpoint; using the newest one there is",
            latest.display(),
            named.display()
        ));
    }
    Ok(complete_checkpoints(&dir)?
        .into_iter()
        .max_by_key(|(epoch, _)| *epoch)
        .map(|(_, path)| path))
}

/// The trainable parameters of a module: id and shape.
fn trainable<M: Module>(model: &M) -> BTreeMap<u64, Vec<usize>> {
    struct Collect(BTreeMap<u64, Vec<usize>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let value = param.val();
            if value.is_require_grad() {
                self.0.insert(param.id.val(), value.dims().to_vec());
            }
        }
    }
    let mut collect = Collect(BTreeMap::new());
    model.visit(&mut collect);
    collect.0
}

/// The Adam moments each parameter's state holds (Burn's `AdamState` as its record names it).
const MOMENTS: [&str; 2] = ["momentum.moment_1", "momentum.moment_2"];

/// Why an optimiser record (`optim.bpk`'s bytes) is not the Adam state of `model` after `step`
/// steps, if it is not: every trainable parameter needs both moments, of its shape and finite,
/// and a step count of `step`; a state of a parameter the network lacks is refused too.
fn optim_mismatch<M: Module>(bytes: Vec<u8>, model: &M, step: u64) -> Option<String> {
    let reader = match burn_pack::Reader::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes)) {
        Ok(reader) => reader,
        Err(e) => return Some(format!("not an optimiser state: {e}")),
    };
    let params = trainable(model);
    let times = reader.scalars().clone();
    let tensors = match reader.into_tensors() {
        Ok(tensors) => tensors,
        Err(e) => return Some(format!("not an optimiser state: {e}")),
    };
    let mut found: BTreeMap<String, (Vec<usize>, bool)> = BTreeMap::new();
    for tensor in tensors {
        let Ok((name, dtype, shape, _, data)) = tensor.into_parts() else {
            return Some("a tensor cannot be read".into());
        };
        let finite = dtype == DType::F32
            && data
                .chunks_exact(4)
                .all(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]).is_finite());
        found.insert(name, (shape.to_vec(), finite));
    }
    if step == 0 {
        return (!found.is_empty()).then(|| "holds a state, but no step was taken".into());
    }
    for (id, shape) in &params {
        for moment in MOMENTS {
            let key = format!("{id}.{moment}");
            match found.get(&key) {
                None => {
                    return Some(format!(
                        "has no Adam state for a parameter of shape {shape:?} of the network \
                         (another network's optimiser state?)"
                    ));
                }
                Some((s, _)) if s != shape => {
                    return Some(format!(
                        "its Adam state `{key}` has shape {s:?}, the network's parameter {shape:?}"
                    ));
                }
                Some((_, false)) => {
                    return Some(format!("its Adam state `{key}` is not finite (or not f32)"));
                }
                Some(_) => {}
            }
        }
        let time = times
            .get(&format!("{id}.momentum.time"))
            .and_then(|t| u64::try_from(*t).ok());
        if time != Some(step) {
            return Some(format!(
                "its Adam state of parameter {id} counts {} steps, the checkpoint {step} (the \
                 optimiser state of another epoch?)",
                time.map_or("no".to_string(), |t| t.to_string())
            ));
        }
    }
    let stray = found.keys().find(|k| {
        k.split('.')
            .next()
            .and_then(|id| id.parse().ok())
            .is_none_or(|id: u64| !params.contains_key(&id))
    });
    stray.map(|k| format!("holds `{k}`, the state of a parameter the network does not have"))
}

/// Load a checkpoint folder written by [`save_run_checkpoint`] into `model` and `optim`, after
/// verifying each file's checksum, the finiteness of the weights and Adam moments, and that the
/// optimiser state covers every trainable parameter of `model` with its shape and the
/// checkpoint's step. An error names the file and the previous checkpoint to use instead.
pub fn load_run_checkpoint<M: Module>(
    dir: &Path,
    model: M,
    optim: ModuleOptimizer,
) -> Result<(M, ModuleOptimizer, TrainState)> {
    let state: StateFile = read_json(&dir.join(STATE_FILE))?;
    let model = load_verified_model(dir, model, &state.sums)?;
    let bytes = state.sums.verified_bytes(dir, OPTIM_FILE)?;
    if let Some(reason) = optim_mismatch(bytes.clone(), &model, state.state.step) {
        return Err(unusable(dir, OPTIM_FILE, reason).into());
    }
    let optim = optim
        .from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
        .map_err(|source| WeightsError::Record {
            path: dir.join(OPTIM_FILE),
            source,
        })?;
    Ok((model, optim, state.state))
}

#[cfg(test)]
mod tests {
    use burn::nn::{Linear, LinearConfig};
    use burn::prelude::*;
    use pano_testkit::temp_dir;

    use super::*;
    use crate::reporter::Quiet;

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
            in_epoch: None,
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
        let saved = latest_checkpoint(&dir, &Quiet).unwrap().unwrap();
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
        assert!(
            matches!(err, TrainError::Weights(WeightsError::Unusable { .. })),
            "{err}"
        );
        assert!(err.to_string().contains("model.bpk: damaged"), "{err}");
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
        let found = latest_checkpoint(&dir, &Quiet).unwrap().unwrap();
        assert!(found.ends_with("epoch-10000"), "{}", found.display());
        // An incomplete folder (no state.json) is never taken.
        std::fs::remove_file(ckpts.join("epoch-10000/state.json")).unwrap();
        let found = latest_checkpoint(&dir, &Quiet).unwrap().unwrap();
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
        let Err(err) = load_run_checkpoint(&saved, other, burn::optim::AdamConfig::new().init())
        else {
            panic!("a checkpoint of another shape loaded");
        };
        assert!(err.to_string().contains("model.bpk"), "{err}");
    }

    /// Two steps of Adam on a small network, checkpointed: the model, the optimiser and the
    /// checkpoint folder.
    fn trained(dir: &Path, out: usize) -> (Linear, ModuleOptimizer, PathBuf) {
        use burn::optim::GradientsParams;
        let device = Device::flex().autodiff();
        device.seed(5);
        let mut model: Linear = LinearConfig::new(3, out).init(&device);
        let mut optim = crate::optim::OptimConfig::default().init();
        let x = Tensor::<2>::ones([2, 3], &device);
        for _ in 0..2 {
            let loss = model.forward(x.clone()).powi_scalar(2).sum();
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(1e-2, model, grads);
        }
        let state = TrainState {
            epoch: 1,
            step: 2,
            best: None,
            in_epoch: None,
        };
        let saved = save_run_checkpoint(dir, &model, &optim, &state, 3).unwrap();
        (model, optim, saved)
    }

    fn reload(saved: &Path, out: usize) -> Result<TrainState> {
        let device = Device::flex().autodiff();
        let fresh: Linear = LinearConfig::new(3, out).init(&device);
        load_run_checkpoint(saved, fresh, crate::optim::OptimConfig::default().init())
            .map(|(_, _, state)| state)
    }

    #[test]
    fn a_changed_byte_or_a_non_finite_value_in_a_checkpoint_is_refused() {
        let dir_tmp = temp_dir("crc");
        let dir = dir_tmp.path().to_path_buf();
        let (_, _, saved) = trained(&dir, 2);
        reload(&saved, 2).expect("the checkpoint as written loads");
        for file in ["model.bpk", "optim.bpk"] {
            let path = saved.join(file);
            let good = std::fs::read(&path).unwrap();
            let mut bad = good.clone();
            let middle = bad.len() - 9;
            bad[middle] ^= 0x01;
            std::fs::write(&path, &bad).unwrap();
            let err = reload(&saved, 2).unwrap_err().to_string();
            assert!(
                err.contains(&format!("{file}: damaged: its checksum is")),
                "{err}"
            );
            assert!(err.contains("start the run again"), "{err}");
            std::fs::write(&path, good).unwrap();
        }
        // A NaN saved with a matching checksum (as a bug would): found by the finiteness check.
        let (model, optim, _) = trained(&dir, 2);
        let nan = Linear {
            weight: Param::from_tensor(model.weight.val().mul_scalar(f32::NAN).detach()),
            ..model
        };
        let state = TrainState {
            epoch: 2,
            step: 2,
            best: None,
            in_epoch: None,
        };
        let saved = save_run_checkpoint(&dir, &nan, &optim, &state, 3).unwrap();
        let err = reload(&saved, 2).unwrap_err().to_string();
        assert!(err.contains("model.bpk: holds a NaN or infinite"), "{err}");
    }

    #[test]
    fn an_optimiser_state_of_another_network_or_step_is_refused() {
        let (a_tmp, b_tmp) = (temp_dir("optim-a"), temp_dir("optim-b"));
        let (_, _, a) = trained(a_tmp.path(), 2);
        let (_, _, b) = trained(b_tmp.path(), 4);
        // b's optimiser state (a network with 4 outputs) in a's checkpoint, checksum updated.
        let swap = |from: &Path, into: &Path| {
            let bytes = std::fs::read(from.join("optim.bpk")).unwrap();
            std::fs::write(into.join("optim.bpk"), &bytes).unwrap();
            let path = into.join("state.json");
            let mut state: StateFile =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            state.sums.crc32.insert("optim.bpk".into(), crc32(&bytes));
            std::fs::write(&path, serde_json::to_vec(&state).unwrap()).unwrap();
        };
        swap(&b, &a);
        let err = reload(&a, 2).unwrap_err().to_string();
        assert!(err.contains("optim.bpk: "), "{err}");
        assert!(
            err.contains("has no Adam state") || err.contains("has shape"),
            "{err}"
        );
        // The step count of the state is not the checkpoint's.
        let (_, _, c) = trained(&a_tmp.path().join("c"), 2);
        let path = c.join("state.json");
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("\"step\": 2", "\"step\": 3")).unwrap();
        let err = reload(&c, 2).unwrap_err().to_string();
        assert!(err.contains("counts 2 steps, the checkpoint 3"), "{err}");
    }

    #[test]
    fn a_partial_checkpoint_folder_is_removed() {
        let dir_tmp = temp_dir("partial");
        let run = dir_tmp.path();
        let partial = run.join("checkpoints/.epoch-0001.tmp");
        std::fs::create_dir_all(&partial).unwrap();
        std::fs::write(partial.join("model.bpk"), b"half").unwrap();
        std::fs::create_dir_all(run.join("checkpoints/epoch-0001")).unwrap();
        remove_partial_checkpoints(run, &Quiet).unwrap();
        assert!(!partial.exists() && run.join("checkpoints/epoch-0001").is_dir());
    }
}
