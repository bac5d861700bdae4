//! Weights in and out: the reference's PyTorch checkpoints, torchvision's ImageNet weights, and
//! this project's own checkpoints.
//!
//! # Formats
//! - **Reference checkpoints** (`model.pth`, as UniFuse `trainer.py::Trainer.save_model` writes
//!   it): a state dict plus the plain values `layers, height, width, dataset, net, fusion,
//!   se_in_fusion`. Both PyTorch serialisations load (the zip one of PyTorch ≥ 1.6 and the legacy
//!   one the released models were saved with by PyTorch 1.4). The architecture is read from the
//!   plain values ([`read_reference_config`]); `projectors.*` (the C2E grids), `max_depth` and
//!   `*.num_batches_tracked` are skipped, since here they are constants.
//! - **State dicts** in the reference layout as `.pth` or `.safetensors`, for a network whose
//!   configuration is known ([`load_state_dict`]).
//! - **torchvision ImageNet weights** (`resnet18-5c106cde.pth`, ..., `mobilenet_v2-b0353104.pth`,
//!   or their `.safetensors`) into one or both encoders ([`load_imagenet`]); `fc.*`,
//!   `classifier.*` and `features.18.*` are ignored.
//! - **Our checkpoints**: Burn's burnpack format with the [`NetConfig`] as JSON in its
//!   metadata ([`save_net`]), so [`load_net`] rebuilds the network without
//!   flags. [`load_net`] also takes reference checkpoints, and [`load_net_or_state_dict`] plain
//!   state dicts (no settings) into a network whose configuration the caller gives.
//!
//! # Key mapping
//! Burn module paths follow the PyTorch attribute names, so a Burn path becomes a PyTorch key
//! by Burn's own adapter (BatchNorm `gamma`/`beta` → `weight`/`bias`, linear weights
//! transposed) plus the one table below ([`key_table`]) for the `nn.Sequential` indices
//! PyTorch uses where this crate has named fields, and the reference's `equi_decoder`
//! ModuleList. Every PyTorch import goes through one function: each expected key must be in the
//! file with the expected shape, and every other key in the file must be one of the skipped
//! ones, or the import fails with an error naming the key.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::burn_pack::{self, MAGIC_NUMBER, Tensor as PackTensor};
use burn::store::pytorch_reader::{PytorchError, PytorchReader};
use burn::store::{
    BurnToPyTorchAdapter, BurnpackStore, KeyRemapper, ModuleSnapshot, ModuleStore,
    PyTorchToBurnAdapter, PytorchStore, SafetensorsStore,
};

use crate::encoder::Backbone;
use crate::fusion::FusionKind;
use crate::net::{ConfigError, DepthNet, NetConfig, NetKind};

/// The cause of a [`WeightsError`] that comes from one of several readers (Burn's safetensors,
/// PyTorch and burnpack readers, serde), or is a message of this crate.
pub type Cause = Box<dyn std::error::Error + Send + Sync>;

/// What can go wrong reading or writing weights. Every variant names the file; the cause, where
/// there is one, is the error's [`source`](std::error::Error::source).
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file could not be opened or read.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a readable checkpoint of the expected format (truncated, corrupt, or
    /// another format).
    #[error("{path}: cannot read {format} weights")]
    Read {
        /// The file.
        path: PathBuf,
        /// The format it was read as.
        format: &'static str,
        /// The reader's error.
        #[source]
        source: Cause,
    },
    /// A tensor the network needs is not in the file.
    #[error("{path}: missing tensor `{key}` (expected shape {expected:?})")]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The key in the file's naming.
        key: String,
        /// The shape the network needs.
        expected: Vec<usize>,
    },
    /// A tensor of the file has another shape than the network's.
    #[error("{path}: tensor `{key}` has shape {found:?}, the network needs {expected:?}")]
    ShapeMismatch {
        /// The file.
        path: PathBuf,
        /// The key in the file's naming.
        key: String,
        /// The shape the network needs.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// The file has a tensor the network does not (another architecture?).
    #[error("{path}: unexpected tensor `{key}`: the network has no such parameter")]
    UnexpectedKey {
        /// The file.
        path: PathBuf,
        /// The key in the file.
        key: String,
    },
    /// Burn refused a tensor that passed the key and shape checks (e.g. its data type).
    #[error("{path}: cannot apply the weights: {cause}")]
    Apply {
        /// The file.
        path: PathBuf,
        /// Burn's report (its `ApplyResult`: lists of errors and missing tensors, not one error
        /// that could be the source).
        cause: String,
    },
    /// A PyTorch file without the plain values of a reference checkpoint.
    #[error(
        "{path}: setting `layers, height, width, net, fusion, se_in_fusion`: not a UniFuse \
         reference checkpoint"
    )]
    NotReference {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        #[source]
        source: PytorchError,
    },
    /// A plain value of a reference checkpoint, or the configuration of one of ours, is missing
    /// or unusable.
    #[error("{path}: setting `{key}`")]
    Setting {
        /// The file.
        path: PathBuf,
        /// The setting (`layers`, `net`, ...), or `config` for our checkpoints.
        key: &'static str,
        /// What is wrong with it.
        #[source]
        source: Cause,
    },
    /// The configuration stored in or given for the file is invalid.
    #[error("{path}")]
    Config {
        /// The file.
        path: PathBuf,
        /// The problem.
        #[source]
        source: ConfigError,
    },
    /// The weights read are not those written: the file changed on disk or in a copy.
    #[error(
        "{path}: damaged: its weights have checksum {found}, the file was written with \
         {expected}; use another copy, or a checkpoint of its run (`RUN/checkpoints/latest`)"
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// The CRC-32 recorded when the file was written.
        expected: String,
        /// The CRC-32 of the weights read.
        found: String,
    },
    /// A file of a run's checkpoint (or a network file) that is damaged, not finite, or not of
    /// its run, and what to use instead.
    #[error("{path}: {reason}; {advice}")]
    Unusable {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
        /// What to do: the previous checkpoint, with its path.
        advice: String,
    },
    /// A Burn record (the network or optimiser state of a run's checkpoint) cannot be written,
    /// or is damaged or of another network.
    #[error("{path}")]
    Record {
        /// The file.
        path: PathBuf,
        /// Burn's report.
        #[source]
        source: burn::store::RecordError,
    },
    /// A checkpoint's `state.json` (or its run's `config.json`) is not what it should hold.
    #[error("{path}")]
    State {
        /// The file.
        path: PathBuf,
        /// The JSON error.
        #[source]
        source: serde_json::Error,
    },
    /// Writing a checkpoint failed.
    #[error("{path}: cannot write the checkpoint")]
    Write {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        #[source]
        source: burn_pack::Error,
    },
}

/// The reference's `equi_decoder` ModuleList (the layout `trainer.py::Trainer.save_model` writes):
/// Burn module path, index for Equi, index for UniFuse. Level `k + 1` of the reference is index `k`
/// here.
const DECODER_TABLE: [(&str, Option<usize>, usize); 16] = [
    ("fusion.4", None, 0),                 // fusion_5
    ("decoder.upconv.4", Some(0), 1),      // upconv_5
    ("fusion.3", None, 2),                 // fusion_4
    ("decoder.deconv.3", Some(1), 3),      // deconv_4
    ("decoder.upconv.3", Some(2), 4),      // upconv_4
    ("fusion.2", None, 5),                 // fusion_3
    ("decoder.deconv.2", Some(3), 6),      // deconv_3
    ("decoder.upconv.2", Some(4), 7),      // upconv_3
    ("fusion.1", None, 8),                 // fusion_2
    ("decoder.deconv.1", Some(5), 9),      // deconv_2
    ("decoder.upconv.1", Some(6), 10),     // upconv_2
    ("fusion.0", None, 11),                // fusion_1
    ("decoder.deconv.0", Some(7), 12),     // deconv_1
    ("decoder.upconv.0", Some(8), 13),     // upconv_1
    ("decoder.deconv_0", Some(9), 14),     // deconv_0
    ("decoder.depthconv_0", Some(10), 15), // depthconv_0
];

/// Burn path → PyTorch key for the modules of this crate, where the PyTorch side is an
/// `nn.Sequential` (integer keys) and this crate has named fields. Applied after Burn's
/// `BurnToPyTorchAdapter` has renamed BatchNorm parameters.
const MODULE_TABLE: [(&str, &str); 7] = [
    // ResNet `downsample = Sequential(conv1x1, BatchNorm)`.
    (r"(^|\.)downsample\.conv\.", "${1}downsample.0."),
    (r"(^|\.)downsample\.bn\.", "${1}downsample.1."),
    // MobileNetV2 `Conv2dNormActivation = Sequential(conv, BN, ReLU6)`: `features.0` and the
    // first one or two entries `conv.j` of an `InvertedResidual.conv`.
    (
        r"^((?:.+\.)?(?:features|conv)\.\d+)\.conv\.(weight|bias)$",
        "$1.0.$2",
    ),
    (r"^((?:.+\.)?(?:features|conv)\.\d+)\.bn\.", "$1.1."),
    // `SELayer.fc = Sequential(Linear, ReLU, Linear, Sigmoid)`.
    (r"(^|\.)selayer\.fc1\.", "${1}selayer.fc.0."),
    (r"(^|\.)selayer\.fc2\.", "${1}selayer.fc.2."),
    // BiProj branches `Sequential(conv, activation)`.
    (r"(^|\.)(conv_e2c|conv_c2e|conv_mask)\.", "${1}$2.0."),
];

/// The Burn → PyTorch key table: the `nn.Sequential` rows above, plus the `equi_decoder`
/// indices of `net` (none for a single module or an encoder).
pub fn key_table(net: Option<NetKind>) -> KeyRemapper {
    let decoder = DECODER_TABLE.iter().filter_map(|&(burn, equi, unifuse)| {
        let index = match net? {
            NetKind::Equi => equi?,
            NetKind::UniFuse => unifuse,
        };
        Some((
            format!("^{}\\.", burn.replace('.', "\\.")),
            format!("equi_decoder.{index}."),
        ))
    });
    let modules = MODULE_TABLE
        .iter()
        .map(|&(from, to)| (from.to_string(), to.to_string()));
    KeyRemapper::from_pattern_iter(decoder.chain(modules)).expect("the key table is valid regex")
}

/// Whether a reference state-dict key is a constant of the reference that this port rebuilds
/// (the layout `trainer.py::Trainer.save_model` writes).
fn reference_constant(key: &str) -> bool {
    key.starts_with("projectors.") || key == "max_depth" || key.ends_with("num_batches_tracked")
}

/// Whether a torchvision ImageNet key belongs to the classifier, which the encoders drop.
fn imagenet_head(key: &str) -> bool {
    key.starts_with("fc.")
        || key.starts_with("classifier.")
        || key.starts_with("features.18.")
        || key.ends_with("num_batches_tracked")
}

/// The tensors of a `.safetensors` file (by extension) or a PyTorch file (zip, legacy, tar),
/// by key, without the key `prefix` (other keys are dropped).
fn read_tensors(path: &Path, prefix: &str) -> Result<BTreeMap<String, PackTensor>, WeightsError> {
    let safetensors = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("safetensors"));
    let read_error = |format, source: Cause| WeightsError::Read {
        path: path.to_path_buf(),
        format,
        source,
    };
    let tensors = if safetensors {
        SafetensorsStore::from_file(path)
            .get_all_tensors()
            .map_err(|e| read_error("safetensors", e.into()))?
            .clone()
    } else {
        PytorchStore::from_file(path)
            .map_indices_contiguous(false)
            .get_all_tensors()
            .map_err(|e| read_error("PyTorch", e.into()))?
            .clone()
    };
    Ok(tensors
        .into_iter()
        .filter_map(|(key, mut t)| {
            let key = key.strip_prefix(prefix)?.to_string();
            t.name = key.clone();
            Some((key, t))
        })
        .collect())
}

/// Load PyTorch-named `tensors` of `path` into `module`: every parameter's PyTorch key
/// (through Burn's adapter and `table`) must be present with the PyTorch shape; keys of the
/// file that the module lacks are an error unless `skip` accepts them.
fn import<M: Module>(
    module: M,
    path: &Path,
    tensors: BTreeMap<String, PackTensor>,
    table: &KeyRemapper,
    skip: impl Fn(&str) -> bool,
) -> Result<M, WeightsError> {
    let mut module = module;
    // The module's parameters as PyTorch would name and shape them.
    let expected = module.collect(None, Some(Box::new(BurnToPyTorchAdapter)), true);
    let (expected, names) = table.remap(expected); // names: (PyTorch key, Burn path)
    let mut renamed = Vec::with_capacity(expected.len());
    for (want, (key, burn_path)) in expected.iter().zip(names) {
        let Some(found) = tensors.get(&key) else {
            return Err(WeightsError::MissingKey {
                path: path.to_path_buf(),
                key,
                expected: want.shape.to_vec(),
            });
        };
        if found.shape != want.shape {
            return Err(WeightsError::ShapeMismatch {
                path: path.to_path_buf(),
                key,
                expected: want.shape.to_vec(),
                found: found.shape.to_vec(),
            });
        }
        let mut tensor = found.clone();
        tensor.name = burn_path;
        renamed.push(tensor);
    }
    let known: BTreeSet<&str> = expected.iter().map(|t| t.name.as_str()).collect();
    if let Some(key) = tensors
        .keys()
        .find(|k| !known.contains(k.as_str()) && !skip(k))
    {
        return Err(WeightsError::UnexpectedKey {
            path: path.to_path_buf(),
            key: key.clone(),
        });
    }
    let result = module.apply(renamed, None, Some(Box::new(PyTorchToBurnAdapter)), true);
    if !result.errors.is_empty() || !result.missing.is_empty() {
        return Err(WeightsError::Apply {
            path: path.to_path_buf(),
            cause: result.to_string(),
        });
    }
    Ok(module)
}

/// Load the PyTorch tensors under `prefix` of `path` (`.pth` or `.safetensors`) into any module
/// of this crate (a block, a fusion module, an encoder), by the same key table as the whole
/// networks; keys outside `prefix` and `num_batches_tracked` are ignored. Used to test single
/// modules against PyTorch.
pub fn load_torch_module<M: Module>(
    module: M,
    path: &Path,
    prefix: &str,
) -> Result<M, WeightsError> {
    let tensors = read_tensors(path, prefix)?;
    import(module, path, tensors, &key_table(None), |k| {
        k.ends_with("num_batches_tracked")
    })
}

/// Load a full state dict in the reference layout (UniFuse `trainer.py::Trainer.save_model`; `.pth`
/// or `.safetensors`) into `net`, whose architecture must match the file's.
pub fn load_state_dict(net: DepthNet, path: &Path) -> Result<DepthNet, WeightsError> {
    let kind = match net {
        DepthNet::UniFuse(_) => NetKind::UniFuse,
        DepthNet::Equi(_) => NetKind::Equi,
    };
    let tensors = read_tensors(path, "")?;
    import(
        net,
        path,
        tensors,
        &key_table(Some(kind)),
        reference_constant,
    )
}

/// The plain values a reference `model.pth` carries next to its state dict (the layout
/// `trainer.py::Trainer.save_model` writes).
#[derive(serde::Deserialize)]
struct ReferenceSettings {
    layers: i64,
    height: usize,
    width: usize,
    net: String,
    fusion: String,
    se_in_fusion: bool,
}

/// The error of reading a reference checkpoint's plain values: a file without them is not a
/// reference checkpoint; a truncated one is a read error.
fn reference_error(path: &Path, e: PytorchError) -> WeightsError {
    match e {
        PytorchError::Serde(_) => WeightsError::NotReference {
            path: path.to_path_buf(),
            source: e,
        },
        PytorchError::Io(source) if source.kind() != std::io::ErrorKind::UnexpectedEof => {
            WeightsError::Io {
                path: path.to_path_buf(),
                source,
            }
        }
        e => WeightsError::Read {
            path: path.to_path_buf(),
            format: "PyTorch",
            source: e.into(),
        },
    }
}

/// The architecture of a reference checkpoint, from its plain values `layers, height, width,
/// net, fusion, se_in_fusion` (the layout `trainer.py::Trainer.save_model` writes), read with
/// Burn's PyTorch reader.
pub fn read_reference_config(path: &Path) -> Result<NetConfig, WeightsError> {
    let settings: ReferenceSettings =
        PytorchReader::load_config(path, None).map_err(|e| reference_error(path, e))?;
    let bad = |key, message: String| WeightsError::Setting {
        path: path.to_path_buf(),
        key,
        source: message.into(),
    };
    let backbone = Backbone::from_layers(settings.layers).ok_or_else(|| {
        bad(
            "layers",
            format!("{} is not 2, 18, 34, 50, 101 or 152", settings.layers),
        )
    })?;
    let net: NetKind = settings.net.parse().map_err(|e| bad("net", e))?;
    let fusion: FusionKind = settings.fusion.parse().map_err(|e| bad("fusion", e))?;
    let config = NetConfig::new(net, backbone)
        .with_fusion(fusion)
        .with_se(settings.se_in_fusion)
        .with_height(settings.height)
        .with_width(settings.width);
    config.validate().map_err(|source| WeightsError::Config {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(config)
}

/// Which encoders get ImageNet weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoders {
    /// The equirectangular encoder only.
    Equi,
    /// UniFuse's cube encoder only.
    Cube,
    /// Every encoder of the network (the reference's `--imagenet_pretrained`).
    All,
}

/// Load torchvision ImageNet weights of the network's backbone (`.pth` or `.safetensors`) into
/// the chosen encoders; the classifier keys are ignored, anything else must match.
pub fn load_imagenet(
    net: DepthNet,
    path: &Path,
    which: Encoders,
) -> Result<DepthNet, WeightsError> {
    let tensors = read_tensors(path, "")?;
    let table = key_table(None);
    let load = |encoder| import(encoder, path, tensors.clone(), &table, imagenet_head);
    Ok(match net {
        DepthNet::Equi(mut n) => {
            if which != Encoders::Cube {
                n.equi_encoder = load(n.equi_encoder)?;
            }
            DepthNet::Equi(n)
        }
        DepthNet::UniFuse(mut n) => {
            if which != Encoders::Cube {
                n.equi_encoder = load(n.equi_encoder)?;
            }
            if which != Encoders::Equi {
                n.cube_encoder = load(n.cube_encoder)?;
            }
            DepthNet::UniFuse(n)
        }
    })
}

/// The burnpack metadata key holding the [`NetConfig`] as JSON.
const CONFIG_KEY: &str = "pano.net_config";

/// The burnpack metadata key holding [`tensor_crc32`] of the saved network (files written
/// before it existed have none and load unchecked).
const CHECKSUM_KEY: &str = "pano.tensor_crc32";

/// The CRC-32 (8 hex digits) of every float tensor of `module` (weights and BatchNorm
/// statistics) in module order, each as its dimensions (u64, little-endian) then its bytes:
/// computed when a network is saved and again on the network loaded, so any change to the
/// stored values is found.
pub fn tensor_crc32<M: Module>(module: &M) -> String {
    struct Crc(crc32fast::Hasher);
    impl burn::module::ModuleVisitor for Crc {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
            let value = param.val();
            for d in value.dims() {
                self.0.update(&(d as u64).to_le_bytes());
            }
            let data = value.into_data();
            self.0.update(data.as_bytes());
        }
    }
    let mut crc = Crc(crc32fast::Hasher::new());
    module.visit(&mut crc);
    format!("{:08x}", crc.0.finalize())
}

/// The burnpack metadata key naming the dataset the weights were trained on.
const TRAINED_ON_KEY: &str = "pano.trained_on";

/// Save `net` (as given: pass `net.valid()` after training so BatchNorm statistics are
/// current), its configuration, its [`tensor_crc32`] and, if known, the name of the dataset it
/// was trained on ([`trained_on`]) to `path` in Burn's burnpack format, replacing the file.
pub fn save_net(
    net: &DepthNet,
    config: &NetConfig,
    trained_on: Option<&str>,
    path: &Path,
) -> Result<(), WeightsError> {
    let json = serde_json::to_string(config).expect("a NetConfig serialises");
    let mut store = BurnpackStore::from_file(path)
        .auto_extension(false)
        .overwrite(true)
        .metadata(CONFIG_KEY, json)
        .metadata(CHECKSUM_KEY, tensor_crc32(net));
    if let Some(dataset) = trained_on {
        store = store.metadata(TRAINED_ON_KEY, dataset);
    }
    net.save_into(&mut store)
        .map_err(|source| WeightsError::Write {
            path: path.to_path_buf(),
            source,
        })
}

/// Whether `path` starts with the burnpack magic number; an empty file is an error saying so
/// (the PyTorch reader would only say that it finds no header).
fn is_burnpack(path: &Path) -> Result<bool, WeightsError> {
    use std::io::Read;
    let mut magic = [0u8; 4];
    let io = |source| WeightsError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    if file.metadata().map_err(io)?.len() == 0 {
        return Err(WeightsError::Read {
            path: path.to_path_buf(),
            format: "burnpack or PyTorch",
            source: "the file is empty".into(),
        });
    }
    Ok(file.read_exact(&mut magic).is_ok() && magic == MAGIC_NUMBER.to_le_bytes())
}

/// Load a checkpoint and the configuration it carries: one of ours ([`save_net`], its
/// [`tensor_crc32`] verified) or a reference `model.pth` ([`read_reference_config`], then
/// [`load_state_dict`]).
pub fn load_net(path: &Path, device: &Device) -> Result<(NetConfig, DepthNet), WeightsError> {
    let config_error = |source| WeightsError::Config {
        path: path.to_path_buf(),
        source,
    };
    if !is_burnpack(path)? {
        let config = read_reference_config(path)?;
        let net = config.init(device).map_err(config_error)?;
        return Ok((config, load_state_dict(net, path)?));
    }
    let read_error = |e: burn_pack::Error| WeightsError::Read {
        path: path.to_path_buf(),
        format: "burnpack",
        source: e.into(),
    };
    let reader = burn_pack::Reader::from_file(path).map_err(read_error)?;
    let setting = |source: Cause| WeightsError::Setting {
        path: path.to_path_buf(),
        key: "config",
        source,
    };
    let json = reader.metadata().get(CONFIG_KEY).ok_or_else(|| {
        setting(format!("no `{CONFIG_KEY}` metadata: not a pano checkpoint").into())
    })?;
    let config: NetConfig = serde_json::from_str(json).map_err(|e| setting(e.into()))?;
    let expected = reader.metadata().get(CHECKSUM_KEY).cloned();
    drop(reader);
    let mut net = config.init(device).map_err(config_error)?;
    let mut store = BurnpackStore::from_file(path).auto_extension(false);
    net.load_from(&mut store).map_err(read_error)?;
    if let Some(expected) = expected {
        let found = tensor_crc32(&net);
        if found != expected {
            return Err(WeightsError::Damaged {
                path: path.to_path_buf(),
                expected,
                found,
            });
        }
    }
    Ok((config, net))
}

/// The `dataset` value a reference `model.pth` carries (`trainer.py::Trainer.save_model`).
#[derive(serde::Deserialize)]
struct ReferenceDataset {
    dataset: Option<String>,
}

/// The dataset a checkpoint's weights were trained on, as the file records it: ours since they
/// record it ([`save_net`]), a reference `model.pth` in its `dataset` value. `None` where the file
/// does not say (checkpoints written before pano recorded it load all the same).
pub fn trained_on(path: &Path) -> Result<Option<String>, WeightsError> {
    if is_burnpack(path)? {
        let reader = burn_pack::Reader::from_file(path).map_err(|e| WeightsError::Read {
            path: path.to_path_buf(),
            format: "burnpack",
            source: e.into(),
        })?;
        return Ok(reader.metadata().get(TRAINED_ON_KEY).cloned());
    }
    let settings: ReferenceDataset =
        PytorchReader::load_config(path, None).map_err(|e| reference_error(path, e))?;
    Ok(settings.dataset)
}

/// [`load_net`]; a PyTorch file without the reference's settings (a plain `state_dict` in the
/// reference layout, such as Depth Anywhere's `UniFuse.pth`, which their `inference.py::
/// load_model` loads with `model.load_state_dict(torch.load(path))` into UniFuse R18, CEE with
/// SE, 512×1024) goes into a network of `plain` instead ([`load_state_dict`]).
pub fn load_net_or_state_dict(
    path: &Path,
    device: &Device,
    plain: &NetConfig,
) -> Result<(NetConfig, DepthNet), WeightsError> {
    match load_net(path, device) {
        Err(WeightsError::NotReference { .. }) => {
            let net = plain.init(device).map_err(|source| WeightsError::Config {
                path: path.to_path_buf(),
                source,
            })?;
            Ok((plain.clone(), load_state_dict(net, path)?))
        }
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;
    use pano_testkit::temp_dir;

    #[test]
    fn our_checkpoints_carry_their_config() {
        let device = Device::flex();
        let config = NetConfig::unifuse(Backbone::MobileNetV2)
            .with_fusion(FusionKind::BiProj)
            .with_size(64);
        let net = config.init(&device).unwrap();
        let dir = temp_dir("weights");
        let path = dir.path().join("net.bpk");
        save_net(&net, &config, None, &path).unwrap();
        assert_eq!(trained_on(&path).unwrap(), None, "an older checkpoint");
        save_net(&net, &config, Some("stanford2d3d"), &path)
            .expect("an existing checkpoint is replaced");
        assert_eq!(trained_on(&path).unwrap().as_deref(), Some("stanford2d3d"));
        let (loaded_config, loaded) = load_net(&path, &device).unwrap();
        assert_eq!(loaded_config, config);
        let x = Tensor::<4>::random([1, 3, 64, 128], Distribution::Normal(0.0, 1.0), &device);
        let want = net.forward_equi(x.clone()).into_data();
        loaded.forward_equi(x).into_data().assert_eq(&want, true);

        // A burnpack of some other program has no configuration to rebuild the network from.
        let other = dir.path().join("other.bpk");
        net.save_into(&mut BurnpackStore::from_file(&other).overwrite(true))
            .unwrap();
        let err = load_net(&other, &device).unwrap_err();
        assert!(
            matches!(err, WeightsError::Setting { key: "config", .. }),
            "{err:?}"
        );
    }

    /// A byte changed inside a tensor of a saved network (found by its values) is seen on load;
    /// a file of an older version, without the checksum, still loads.
    #[test]
    fn a_changed_weight_is_found_on_load() {
        let device = Device::flex();
        let config = NetConfig::equi(Backbone::ResNet18).with_size(64);
        let net = config.init(&device).unwrap();
        let dir = temp_dir("weights");
        let path = dir.path().join("net.bpk");
        save_net(&net, &config, None, &path).unwrap();
        let weight = net.collect(None, None, false)[0].to_bytes().unwrap();
        let needle = &weight[..32];
        let mut bytes = std::fs::read(&path).unwrap();
        let at = bytes
            .windows(needle.len())
            .position(|w| w == needle)
            .expect("the first tensor's bytes are in the file");
        bytes[at + 5] ^= 0x40;
        let damaged = dir.path().join("damaged.bpk");
        std::fs::write(&damaged, &bytes).unwrap();
        let err = load_net(&damaged, &device).unwrap_err();
        assert!(matches!(err, WeightsError::Damaged { .. }), "{err:?}");
        let msg = err.to_string();
        assert!(msg.contains("damaged.bpk: damaged") && msg.contains("checkpoints/latest"));

        let json = serde_json::to_string(&config).unwrap();
        let old = dir.path().join("old.bpk");
        let mut store = BurnpackStore::from_file(&old)
            .auto_extension(false)
            .metadata(CONFIG_KEY, json);
        net.save_into(&mut store).unwrap();
        load_net(&old, &device).expect("a file without a checksum loads");
    }

    #[test]
    fn a_missing_file_is_an_io_error_naming_it() {
        let dir = temp_dir("weights");
        let path = dir.path().join("does-not-exist.pth");
        let err = load_net(&path, &Device::flex()).unwrap_err();
        assert!(matches!(err, WeightsError::Io { .. }), "{err:?}");
        assert!(err.to_string().contains("does-not-exist.pth"), "{err}");
    }
}
