//! Learning from a teacher: pseudo-labelled panoramas mixed into every training batch
//! (Depth Anywhere, Wang et al. 2024; code `albert100121/Depth-Anywhere`, `train.py::process_both`
//! concatenates the labelled and the pseudo-labelled images into one forward pass, and
//! `utils/metric.py::affine_invariant_loss_V2_CUBE` adds the two losses with weights).
//!
//! Each labelled batch of `b` samples is followed, in the same forward pass, by
//! `max(1, round(b · ratio))` pseudo-labelled panoramas; the step's loss is
//! `BerHu(labelled) + weight · SSI(pseudo)` ([`crate::ssi`]). Which panoramas a batch gets is a
//! function of (seed, epoch, batch) alone ([`PseudoFeed::indices`]), so a resumed run sees the
//! same ones. They are augmented as the labelled ones are (the config's `data.yaw`, `flip`,
//! `color`), with their labels following the image
//! ([`pano_data::pseudo::augment`]: face labels turn by whole quarter turns only); each
//! sample's draw is a function of (seed, epoch, place in the epoch) too.

use burn::optim::GradientsParams;
use burn::prelude::*;
use pano_data::pseudo::augment::pseudo_draw;
use pano_data::pseudo::{LabelLayout, PseudoLabels};
use pano_data::{Augment, Batch, Rng, apply_chw, normalised_chw};
use pano_geometry::SampleMap;
use pano_model::DepthNet;

use crate::config::ExperimentConfig;
use crate::config::PseudoConfig;
use crate::loss::berhu;
use crate::shard::ShardedLoss;
use crate::ssi::{FaceDisparity, pseudo_loss};
use crate::{Result, TrainError};

/// Key of the pseudo-label draws in the run's random streams ("pseudo").
const PSEUDO_STREAM: u64 = 0x7073_6575_646f;

/// The pseudo-labelled panoramas of a run, batched on demand.
pub struct PseudoFeed {
    labels: PseudoLabels,
    per_batch: usize,
    seed: u64,
    weight: f32,
    height: usize,
    augment: Augment,
    cube_map: SampleMap,
    faces: Option<FaceDisparity>,
    device: Device,
}

/// One batch of pseudo-labelled panoramas on the device.
pub struct PseudoBatch {
    /// Network input `[p, 3, h, w]`.
    pub equi: Tensor<4>,
    /// Its cube strip `[p, 3, h/2, 3h]`.
    pub cube: Tensor<4>,
    /// Teacher disparity, face strips `[p, 1, h/2, 3h]` or ERP `[p, 1, h, w]`.
    pub disparity: Tensor<4>,
    /// Its validity (1 or 0), the same shape.
    pub valid: Tensor<4>,
}

impl PseudoFeed {
    /// Open `cfg.folder` for a run at `height × 2·height` with labelled batches of
    /// `batch_size`, augmented by `augment`, on `device` (the training device).
    pub fn open(
        cfg: &PseudoConfig,
        (height, batch_size): (usize, usize),
        seed: u64,
        augment: Augment,
        device: &Device,
    ) -> Result<Self> {
        let labels = PseudoLabels::open(&cfg.folder)?;
        let faces = (labels.manifest().layout == LabelLayout::Faces)
            .then(|| FaceDisparity::new(height, 2 * height, height / 2, device));
        Ok(Self {
            per_batch: ((batch_size as f64 * cfg.ratio).round() as usize).max(1),
            labels,
            seed,
            weight: cfg.weight as f32,
            height,
            augment,
            cube_map: SampleMap::network_e2c(height, 2 * height),
            faces,
            device: device.clone(),
        })
    }

    /// Pseudo-labelled panoramas per labelled batch.
    pub fn per_batch(&self) -> usize {
        self.per_batch
    }

    /// The panoramas of batch `k` of `epoch`: consecutive places of the epoch's shuffled order
    /// of the folder, wrapping around.
    pub fn indices(&self, epoch: usize, k: usize) -> Vec<usize> {
        let n = self.labels.len();
        let mut order: Vec<usize> = (0..n).collect();
        Rng::new(&[self.seed, PSEUDO_STREAM, epoch as u64]).shuffle(&mut order);
        (0..self.per_batch)
            .map(|j| order[(k * self.per_batch + j) % n])
            .collect()
    }

    /// Load batch `k` of `epoch` (see [`PseudoFeed::indices`]), each panorama augmented by
    /// the draw of its place `k · per_batch + j` in the epoch.
    pub fn batch(&self, epoch: usize, k: usize) -> Result<PseudoBatch> {
        let (h, w) = (self.height, 2 * self.height);
        let (mut equi, mut cube, mut disparity, mut valid) = (vec![], vec![], vec![], vec![]);
        let indices = self.indices(epoch, k);
        let layout = self.labels.manifest().layout;
        let mut label_shape = [0, 0];
        for (j, &i) in indices.iter().enumerate() {
            let place = (k * self.per_batch + j) as u64;
            let mut rng = Rng::new(&[self.seed, PSEUDO_STREAM, epoch as u64, place]);
            let draw = pseudo_draw(&mut rng, self.augment, layout, w);
            let s = self.labels.load(i, h)?.augmented(layout, &draw);
            let input = normalised_chw(&s.rgb);
            cube.extend(apply_chw(&self.cube_map, &input));
            equi.extend(input);
            label_shape = [s.disparity.height, s.disparity.width];
            disparity.extend(s.disparity.data);
            valid.extend(s.valid.data);
        }
        let p = indices.len();
        let t = |data: Vec<f32>, shape: [usize; 4]| {
            Tensor::<4>::from_data(TensorData::new(data, shape), &self.device)
        };
        let [lh, lw] = label_shape;
        Ok(PseudoBatch {
            equi: t(equi, [p, 3, h, w]),
            cube: t(cube, [p, 3, h / 2, 3 * h]),
            disparity: t(disparity, [p, 1, lh, lw]),
            valid: t(valid, [p, 1, lh, lw]),
        })
    }
}

/// A mixed step's loss: the labelled batch and the pseudo-labelled one through one forward
/// pass of `net`.
pub struct MixedLoss {
    net: DepthNet,
    loss: Tensor<1>,
    /// The BerHu of the labelled samples (NaN if they have no valid pixel).
    pub supervised: f64,
    /// The SSI of the pseudo-labelled ones (NaN if no face was fitted).
    pub pseudo: f64,
    /// The weighted sum that is minimised.
    pub value: f64,
}

impl MixedLoss {
    /// Forward `batch` (its targets uploaded) and `pseudo` together; `None` when neither part
    /// has anything to learn from.
    pub fn new(
        net: &DepthNet,
        batch: &Batch,
        pseudo: &PseudoBatch,
        feed: &PseudoFeed,
    ) -> Option<Self> {
        let targets = batch.targets.as_ref().expect(
            "a training batch has its targets on the device (LoaderConfig::upload_targets)",
        );
        let b = batch.equi.dims()[0];
        let p = pseudo.equi.dims()[0];
        let equi = Tensor::cat(vec![batch.equi.clone(), pseudo.equi.clone()], 0);
        let cube = Tensor::cat(vec![batch.cube.clone(), pseudo.cube.clone()], 0);
        let pred = net.forward(equi, cube);
        let sup = berhu(
            pred.clone().narrow(0, 0, b),
            targets.depth.clone(),
            targets.mask.clone(),
        );
        let ssi = pseudo_loss(
            pred.narrow(0, b, p),
            pseudo.disparity.clone(),
            pseudo.valid.clone(),
            feed.faces.as_ref(),
        )
        .map(|(l, _)| l);
        let read = |l: &Option<Tensor<1>>| {
            l.as_ref()
                .map_or(f64::NAN, |l| l.clone().into_scalar::<f32>() as f64)
        };
        let (supervised, pseudo_value) = (read(&sup), read(&ssi));
        let loss = match (sup, ssi) {
            (Some(a), Some(c)) => a + c * feed.weight,
            (Some(a), None) => a,
            (None, Some(c)) => c * feed.weight,
            (None, None) => return None,
        };
        let value = loss.clone().into_scalar::<f32>() as f64;
        Some(Self {
            net: net.clone(),
            loss,
            supervised,
            pseudo: pseudo_value,
            value,
        })
    }

    /// The gradients of the mixed loss on the network's parameters (the loss was read in
    /// [`MixedLoss::new`], so a plain `backward()` is safe: [`crate::backward`]).
    pub fn grads(self) -> GradientsParams {
        GradientsParams::from_grads(self.loss.backward(), &self.net)
    }
}

/// A training step's loss: labelled only (split across devices), or mixed with pseudo-labels.
pub(crate) enum StepLoss {
    /// BerHu of the labelled batch.
    Labelled(ShardedLoss),
    /// BerHu plus the weighted pseudo-label loss (boxed: it holds the network).
    Mixed(Box<MixedLoss>),
}

impl StepLoss {
    /// The loss of batch `k` of `epoch`; `None` when it has nothing to learn from.
    pub(crate) fn new(
        net: &DepthNet,
        batch: &Batch,
        devices: &[Device],
        pseudo: Option<&PseudoFeed>,
        (epoch, k): (usize, usize),
    ) -> Result<Option<Self>> {
        Ok(match pseudo {
            None => ShardedLoss::new(net, batch, devices).map(StepLoss::Labelled),
            Some(feed) => {
                let pseudo = feed.batch(epoch, k)?;
                MixedLoss::new(net, batch, &pseudo, feed).map(|l| StepLoss::Mixed(Box::new(l)))
            }
        })
    }

    /// The value minimised.
    pub(crate) fn value(&self) -> f64 {
        match self {
            StepLoss::Labelled(l) => l.value(),
            StepLoss::Mixed(l) => l.value,
        }
    }

    /// The labelled and the pseudo-label parts of a mixed step.
    pub(crate) fn parts(&self) -> Option<(f64, f64)> {
        match self {
            StepLoss::Labelled(_) => None,
            StepLoss::Mixed(l) => Some((l.supervised, l.pseudo)),
        }
    }

    /// The gradients on `net`'s device.
    pub(crate) fn grads(self, net: &DepthNet) -> GradientsParams {
        match self {
            StepLoss::Labelled(l) => l.grads(net),
            StepLoss::Mixed(l) => l.grads(),
        }
    }
}

/// The run's pseudo-label feed, if `data.pseudo` is set: one training device only.
pub(crate) fn pseudo_feed(
    cfg: &ExperimentConfig,
    devices: &[Device],
    source_name: &str,
) -> Result<Option<PseudoFeed>> {
    let Some(p) = &cfg.data.pseudo else {
        return Ok(None);
    };
    if devices.len() > 1 {
        return Err(TrainError::Config {
            source_name: source_name.into(),
            field: "data.pseudo".into(),
            reason: "pseudo-labels train on one device (--devices 1)".into(),
        });
    }
    let size = (cfg.model.height, cfg.batch_size);
    let feed = PseudoFeed::open(p, size, cfg.seed, cfg.data.augment(), &devices[0])?;
    feed.batch(1, 0)?; // a bad folder fails before the run's files change
    Ok(Some(feed))
}
