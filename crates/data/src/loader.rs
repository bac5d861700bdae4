//! Batches and the parallel loader.
//!
//! Worker threads decode and augment samples ahead of the consumer (a window of `prefetch`
//! batches); results are put back in epoch order, so a batch depends only on
//! `(seed, epoch)` and never on the worker count or on timing. Each sample's randomness comes
//! from `(seed, epoch, position in the epoch)`.
//!
//! The cube strip is the E2C (UniFuse `datasets/util.py::Equirec2Cube`, in float) of the same
//! augmented, normalised ERP image. E2C is a convex combination of pixels, so it commutes with
//! the per-channel normalisation. [`CubeStrip::Workers`] (the default) computes it on the CPU
//! worker threads; on the CPU backends this measured about twice as fast as the tensor gather
//! (which would also run on the training thread). [`CubeStrip::Device`] computes it on the
//! batch's device with [`Resampler::network_e2c`], so a GPU run does no CPU resampling. The
//! caller (the binary, which knows its backend) chooses.
//!
//! Only what the network and the loss read goes to the device: `equi` and `cube`, and, for a
//! loader that feeds the loss ([`LoaderConfig::upload_targets`], on for training), depth and
//! mask as [`Targets`]. The un-jittered RGB, and a host copy of depth and mask for the metrics
//! and pictures, stay in [`HostBatch`].

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

use burn::prelude::*;
use pano_geometry::depth::is_valid_depth;
use pano_geometry::tensor::Resampler;
use pano_geometry::{Image, SampleMap};

use crate::DataError;
use crate::augment::{Augment, AugmentDraw};
use crate::dataset::Dataset;
use crate::rng::Rng;

/// Keys the epoch's shuffle apart from the per-sample draws.
const SHUFFLE_KEY: u64 = 0x5855_4646_4c45;

/// ImageNet channel means (UniFuse `datasets/*.py`, `__getitem__`).
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet channel standard deviations (UniFuse `datasets/*.py`, `__getitem__`).
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// One batch: the tensors the network and the loss read, on the loader's device, and the host
/// values the metrics and pictures read.
#[derive(Clone, Debug)]
pub struct Batch {
    /// `[b, 3, h, w]` ImageNet-normalised network input (jittered when augmenting).
    pub equi: Tensor<4>,
    /// `[b, 3, h/2, 3h]` cube strip F R B L U D of `equi` (normalised, float).
    pub cube: Tensor<4>,
    /// The loss's targets on the device, with [`LoaderConfig::upload_targets`] (else `None`:
    /// the metrics read [`HostBatch::depth`] and [`HostBatch::mask`]).
    pub targets: Option<Targets>,
    /// The dataset index of each sample.
    pub indices: Vec<usize>,
    /// The same samples on the host.
    pub host: HostBatch,
}

/// A batch's ground truth on the device, for the loss.
#[derive(Clone, Debug)]
pub struct Targets {
    /// `[b, 1, h, w]` depth in metres (clamped values kept, UniFuse `datasets/*.py`,
    /// `__getitem__`).
    pub depth: Tensor<4>,
    /// `[b, 1, h, w]` 1.0 where the depth is valid ([`is_valid_depth`]), else 0.0; read it
    /// with [`pano_geometry::depth::mask_is_valid`].
    pub mask: Tensor<4>,
}

/// A batch's host values, `b` samples one after the other, each channel-major like the tensors.
#[derive(Clone, Debug, PartialEq)]
pub struct HostBatch {
    /// The `[height, width]` of every sample.
    pub size: [usize; 2],
    /// `b·3·h·w` un-jittered RGB in `[0, 1]` (after roll and flip), for pictures; never
    /// uploaded.
    pub rgb: Vec<f32>,
    /// `b·h·w` depth in metres, as [`Targets::depth`].
    pub depth: Vec<f32>,
    /// `b·h·w` validity, as [`Targets::mask`].
    pub mask: Vec<f32>,
}

impl HostBatch {
    /// Samples in the batch.
    pub fn len(&self) -> usize {
        self.depth.len() / (self.size[0] * self.size[1])
    }

    /// Whether the batch has no sample.
    pub fn is_empty(&self) -> bool {
        self.depth.is_empty()
    }

    /// Sample `i`'s RGB as an HWC image.
    pub fn rgb_image(&self, i: usize) -> Image {
        chw_image(&self.rgb, 3, self.size, i)
    }

    /// Sample `i`'s depth as a single-channel image.
    pub fn depth_image(&self, i: usize) -> Image {
        chw_image(&self.depth, 1, self.size, i)
    }

    /// Sample `i`'s mask as a single-channel image.
    pub fn mask_image(&self, i: usize) -> Image {
        chw_image(&self.mask, 1, self.size, i)
    }
}

/// Image `i` of `b` channel-major images of `channels × h × w` one after the other, as HWC.
pub fn chw_image(data: &[f32], channels: usize, [h, w]: [usize; 2], i: usize) -> Image {
    let n = h * w;
    let chw = &data[i * channels * n..(i + 1) * channels * n];
    let mut hwc = vec![0f32; channels * n];
    for k in 0..channels {
        for p in 0..n {
            hwc[p * channels + k] = chw[k * n + p];
        }
    }
    Image::new(h, w, channels, hwc)
}

/// Where the cube strip is computed (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum CubeStrip {
    /// On the CPU worker threads, per sample: the faster choice on a CPU backend.
    #[default]
    Workers,
    /// On the batch's device, from the `equi` tensor (no CPU work): for a GPU backend.
    Device,
}

/// How the loader batches a dataset.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LoaderConfig {
    /// Samples per batch.
    pub batch_size: usize,
    /// Shuffle the order each epoch (by `seed` and the epoch).
    pub shuffle: bool,
    /// Drop the last partial batch.
    pub drop_last: bool,
    /// Seed of the order and of every augmentation draw.
    pub seed: u64,
    /// Loader threads; 0 loads in the consumer's thread. Configs allow at most
    /// [`MAX_WORKERS`]; where the system refuses a thread, the epoch loads with those it got.
    pub workers: usize,
    /// Batches prepared ahead of the consumer.
    pub prefetch: usize,
    /// Which augmentations run.
    pub augment: Augment,
    /// Skip samples that fail to load (counted per epoch) instead of stopping with the error.
    pub skip_bad: bool,
    /// Where the cube strip is computed.
    pub cube_strip: CubeStrip,
    /// Upload depth and mask to the device ([`Batch::targets`]), for a loss; without it they
    /// are only on the host ([`Batch::host`]), which is all the metrics read.
    pub upload_targets: bool,
}

/// The most loader threads a config may ask for.
pub const MAX_WORKERS: usize = 256;

impl LoaderConfig {
    /// Training: shuffled, last partial batch dropped, all augmentations, 4 workers, targets
    /// uploaded for the loss.
    pub fn train(batch_size: usize, seed: u64) -> Self {
        Self {
            batch_size,
            shuffle: true,
            drop_last: true,
            seed,
            workers: 4,
            prefetch: 2,
            augment: Augment::ALL,
            skip_bad: false,
            cube_strip: CubeStrip::Workers,
            upload_targets: true,
        }
    }

    /// Evaluation: in order, every sample, no augmentation, targets on the host only.
    pub fn eval(batch_size: usize) -> Self {
        Self {
            shuffle: false,
            drop_last: false,
            augment: Augment::NONE,
            upload_targets: false,
            ..Self::train(batch_size, 0)
        }
    }
}

/// One sample ready for batching, channel-major.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedSample {
    /// Dataset index.
    pub index: usize,
    /// `3·h·w` un-jittered RGB in `[0, 1]`.
    pub rgb: Vec<f32>,
    /// `3·h·w` normalised network input.
    pub equi: Vec<f32>,
    /// `3·(h/2)·3h` normalised cube strip, with [`CubeStrip::Workers`].
    pub cube: Option<Vec<f32>>,
    /// `h·w` metres.
    pub depth: Vec<f32>,
    /// `h·w` validity.
    pub mask: Vec<f32>,
}

/// HWC → CHW.
fn to_chw(img: &Image) -> Vec<f32> {
    let c = img.channels;
    let mut out = Vec::with_capacity(img.data.len());
    for k in 0..c {
        out.extend(img.data.iter().skip(k).step_by(c));
    }
    out
}

/// The ImageNet-normalised copy of a CHW RGB buffer.
fn normalised(chw: &[f32]) -> Vec<f32> {
    let n = chw.len() / 3;
    let mut out = Vec::with_capacity(chw.len());
    for (k, plane) in chw.chunks_exact(n).enumerate() {
        let (m, inv) = (IMAGENET_MEAN[k], 1.0 / IMAGENET_STD[k]);
        out.extend(plane.iter().map(|v| (v - m) * inv));
    }
    out
}

/// The network input of an HWC RGB image in `[0, 1]`: ImageNet-normalised CHW values, with
/// exactly the loader's arithmetic (so inference rounds as training did).
pub fn normalised_chw(rgb: &Image) -> Vec<f32> {
    normalised(&to_chw(rgb))
}

/// The inverse of [`normalised_chw`] on a CHW buffer (3 planes): RGB in `[0, 1]` again, for
/// pictures of network inputs.
pub fn denormalised(chw: &[f32]) -> Vec<f32> {
    let n = chw.len() / 3;
    let mut out = Vec::with_capacity(chw.len());
    for (k, plane) in chw.chunks_exact(n).enumerate() {
        out.extend(plane.iter().map(|v| v * IMAGENET_STD[k] + IMAGENET_MEAN[k]));
    }
    out
}

/// Apply an RGB resampling map to a CHW buffer (3 planes), giving CHW: the cube strip of a
/// normalised input when `map` is [`SampleMap::network_e2c`].
pub fn apply_chw(map: &SampleMap, chw: &[f32]) -> Vec<f32> {
    let n_src = map.src_height * map.src_width;
    let n_dst = map.dst_height * map.dst_width;
    let mut out = Vec::with_capacity(3 * n_dst);
    for src in chw.chunks_exact(n_src) {
        out.extend(
            map.index
                .chunks_exact(map.taps)
                .zip(map.weight.chunks_exact(map.taps))
                .map(|(i, w)| {
                    i.iter()
                        .zip(w)
                        .map(|(&i, &w)| w * src[i as usize])
                        .sum::<f32>()
                }),
        );
    }
    out
}

/// What every worker needs: the dataset and the epoch's settings.
struct Job {
    dataset: Arc<Dataset>,
    seed: u64,
    epoch: u64,
    augment: Augment,
    cube_map: Option<Arc<SampleMap>>,
}

impl Job {
    fn prepare(&self, position: usize, index: usize) -> Result<PreparedSample, DataError> {
        let mut rng = Rng::new(&[self.seed, self.epoch, position as u64]);
        let draw = AugmentDraw::new(&mut rng, self.augment, self.dataset.yaw_max());
        prepare_sample(&self.dataset, index, &draw, self.cube_map.as_deref())
    }
}

/// Load sample `index` and apply `draw`: the per-sample pipeline of the loader, public so that
/// tests and tools see exactly what training sees. `cube_map` (an E2C map of the dataset's
/// size) adds the cube strip computed on the CPU.
pub fn prepare_sample(
    dataset: &Dataset,
    index: usize,
    draw: &AugmentDraw,
    cube_map: Option<&SampleMap>,
) -> Result<PreparedSample, DataError> {
    let sample = dataset.load(index)?;
    let rgb = draw.geometric(sample.rgb);
    let depth = draw.geometric(sample.depth);
    let rgb_chw = to_chw(&rgb);
    let equi = match &draw.jitter {
        None => normalised(&rgb_chw),
        Some(j) => {
            let mut input = rgb;
            j.apply(&mut input);
            normalised(&to_chw(&input))
        }
    };
    let cube = cube_map.map(|m| apply_chw(m, &equi));
    let mask = depth
        .data
        .iter()
        .map(|&d| if is_valid_depth(d) { 1.0 } else { 0.0 })
        .collect();
    Ok(PreparedSample {
        index,
        rgb: rgb_chw,
        equi,
        cube,
        depth: depth.data,
        mask,
    })
}

/// Batches a dataset on several threads; see the module docs.
pub struct Loader {
    dataset: Arc<Dataset>,
    config: LoaderConfig,
    device: Device,
    e2c: Option<Resampler>,
    cube_map: Option<Arc<SampleMap>>,
}

impl Loader {
    /// A loader over `dataset` producing batches on `device`. Panics if `batch_size` is 0.
    pub fn new(dataset: Dataset, config: LoaderConfig, device: &Device) -> Self {
        assert!(config.batch_size > 0, "batch size must be at least 1");
        let (h, w) = (dataset.height(), dataset.width());
        let (e2c, cube_map) = match config.cube_strip {
            CubeStrip::Device => (Some(Resampler::network_e2c(h, w, device)), None),
            CubeStrip::Workers => (None, Some(Arc::new(SampleMap::network_e2c(h, w)))),
        };
        Self {
            dataset: Arc::new(dataset),
            config,
            device: device.clone(),
            e2c,
            cube_map,
        }
    }

    /// Batches per epoch (assuming no sample is skipped).
    pub fn len(&self) -> usize {
        let (n, b) = (self.dataset.len(), self.config.batch_size);
        if self.config.drop_last {
            n / b
        } else {
            n.div_ceil(b)
        }
    }

    /// Whether an epoch has no batch.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.dataset
    }

    /// The configuration.
    pub fn config(&self) -> &LoaderConfig {
        &self.config
    }

    /// The sample order of `epoch` (dataset indices).
    pub fn order(&self, epoch: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.dataset.len()).collect();
        if self.config.shuffle {
            Rng::new(&[SHUFFLE_KEY, self.config.seed, epoch as u64]).shuffle(&mut order);
        }
        order
    }

    /// The batches of `epoch`. Workers start at once and stop when the iterator is dropped.
    /// Without `skip_bad`, the first failing sample ends the epoch with its error.
    pub fn epoch(&self, epoch: usize) -> Epoch {
        let order = self.order(epoch);
        let total = order.len();
        let job = Job {
            dataset: self.dataset.clone(),
            seed: self.config.seed,
            epoch: epoch as u64,
            augment: self.config.augment,
            cube_map: self.cube_map.clone(),
        };
        let shared = Arc::new(Shared {
            job,
            order,
            next_job: AtomicUsize::new(0),
            consumed: Mutex::new(0),
            cv: Condvar::new(),
            stop: AtomicBool::new(false),
            window: self.config.prefetch.max(1) * self.config.batch_size,
        });
        let (tx, rx) = channel();
        let mut handles = Vec::new();
        for _ in 0..self.config.workers {
            let (shared, tx) = (shared.clone(), tx.clone());
            match std::thread::Builder::new().spawn(move || worker(&shared, &tx)) {
                Ok(handle) => handles.push(handle),
                // The system refuses more threads: load with those there are (or inline).
                Err(_) => break,
            }
        }
        let inline = handles.is_empty();
        Epoch {
            shared,
            rx,
            handles,
            pending: BTreeMap::new(),
            next: 0,
            total,
            inline,
            config: self.config,
            device: self.device.clone(),
            e2c: self.e2c.clone(),
            height: self.dataset.height(),
            width: self.dataset.width(),
            skipped: Vec::new(),
            done: false,
        }
    }
}

struct Shared {
    job: Job,
    order: Vec<usize>,
    next_job: AtomicUsize,
    consumed: Mutex<usize>,
    cv: Condvar,
    stop: AtomicBool,
    window: usize,
}

type Item = (usize, Result<PreparedSample, DataError>);

fn worker(shared: &Shared, tx: &Sender<Item>) {
    loop {
        let pos = shared.next_job.fetch_add(1, Ordering::SeqCst);
        if pos >= shared.order.len() {
            return;
        }
        {
            let mut consumed = shared.consumed.lock().expect("loader lock");
            while pos >= *consumed + shared.window && !shared.stop.load(Ordering::SeqCst) {
                consumed = shared.cv.wait(consumed).expect("loader lock");
            }
        }
        if shared.stop.load(Ordering::SeqCst) {
            return;
        }
        // A panic (a bug, not bad data: that is an `Err`) must not leave the consumer waiting
        // for this position forever.
        let index = shared.order[pos];
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            shared.job.prepare(pos, index)
        }))
        .unwrap_or_else(|panic| {
            let msg = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("unknown panic");
            Err(DataError::WorkerPanic {
                index,
                message: msg.to_string(),
            })
        });
        if tx.send((pos, result)).is_err() {
            return;
        }
    }
}

/// The batches of one epoch, in order ([`Loader::epoch`]).
pub struct Epoch {
    shared: Arc<Shared>,
    rx: Receiver<Item>,
    handles: Vec<JoinHandle<()>>,
    pending: BTreeMap<usize, Result<PreparedSample, DataError>>,
    next: usize,
    total: usize,
    inline: bool,
    config: LoaderConfig,
    device: Device,
    e2c: Option<Resampler>,
    height: usize,
    width: usize,
    skipped: Vec<DataError>,
    done: bool,
}

impl Epoch {
    /// How many samples were skipped so far (with `skip_bad`).
    pub fn skipped(&self) -> usize {
        self.skipped.len()
    }

    /// The errors of the skipped samples, in epoch order.
    pub fn skipped_errors(&self) -> &[DataError] {
        &self.skipped
    }

    fn take(&mut self, pos: usize) -> Result<PreparedSample, DataError> {
        let result = if self.inline {
            self.shared.job.prepare(pos, self.shared.order[pos])
        } else {
            loop {
                if let Some(r) = self.pending.remove(&pos) {
                    break r;
                }
                let (p, r) = self
                    .rx
                    .recv()
                    .expect("a data worker thread panicked (see its message above)");
                self.pending.insert(p, r);
            }
        };
        *self.shared.consumed.lock().expect("loader lock") = pos + 1;
        self.shared.cv.notify_all();
        result
    }

    fn assemble(&self, items: Vec<PreparedSample>) -> Batch {
        let (b, h, w) = (items.len(), self.height, self.width);
        let cat = |f: &dyn Fn(&PreparedSample) -> &[f32]| -> Vec<f32> {
            let mut v = Vec::with_capacity(b * f(&items[0]).len());
            for it in &items {
                v.extend_from_slice(f(it));
            }
            v
        };
        let tensor = |data: Vec<f32>, shape: [usize; 4]| {
            Tensor::<4>::from_data(TensorData::new(data, shape), &self.device)
        };
        let equi = tensor(cat(&|p| &p.equi), [b, 3, h, w]);
        let cube = match &self.e2c {
            Some(e2c) => e2c.forward(equi.clone()),
            None => tensor(
                cat(&|p| p.cube.as_deref().expect("workers computed the cube")),
                [b, 3, h / 2, 3 * h],
            ),
        };
        let host = HostBatch {
            size: [h, w],
            rgb: cat(&|p| &p.rgb),
            depth: cat(&|p| &p.depth),
            mask: cat(&|p| &p.mask),
        };
        let targets = self.config.upload_targets.then(|| Targets {
            depth: tensor(host.depth.clone(), [b, 1, h, w]),
            mask: tensor(host.mask.clone(), [b, 1, h, w]),
        });
        Batch {
            equi,
            cube,
            targets,
            indices: items.iter().map(|p| p.index).collect(),
            host,
        }
    }
}

impl Iterator for Epoch {
    type Item = Result<Batch, DataError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let b = self.config.batch_size;
        let mut items = Vec::with_capacity(b);
        while items.len() < b && self.next < self.total {
            let pos = self.next;
            self.next += 1;
            match self.take(pos) {
                Ok(p) => items.push(p),
                Err(e) if self.config.skip_bad => self.skipped.push(e),
                Err(e) => {
                    self.done = true;
                    self.stop();
                    return Some(Err(e));
                }
            }
        }
        if items.is_empty() || (items.len() < b && self.config.drop_last) {
            self.done = true;
            return None;
        }
        Some(Ok(self.assemble(items)))
    }
}

impl Epoch {
    fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.cv.notify_all();
    }
}

impl Drop for Epoch {
    fn drop(&mut self) {
        self.stop();
        // Unblock workers waiting to send: the receiver goes with `self`, so just join them
        // after draining what is there.
        while self.rx.try_recv().is_ok() {}
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
