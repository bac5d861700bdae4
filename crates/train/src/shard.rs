//! Data parallelism: a training step's batch split across devices.

use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;
use pano_data::Batch;
use pano_model::DepthNet;

use crate::loss::BerhuPart;

/// Sample ranges of `batch` samples split over `n` devices: sizes differ by at most one, the
/// larger first.
fn shard_ranges(batch: usize, n: usize) -> Vec<std::ops::Range<usize>> {
    let (size, extra) = (batch / n, batch % n);
    let mut start = 0;
    (0..n)
        .map(|i| {
            let len = size + usize::from(i < extra);
            start += len;
            start - len..start
        })
        .collect()
}

/// A training step's loss with its batch split across devices (data parallelism as Burn's
/// `burn-train` runs it with `MultiDeviceOptim::OptimMainDevice`, `strategies/multi/epoch.rs`):
/// each device holds a replica of the network (`Module::fork`) and one shard of the batch.
/// The shards' BerHu shares use the threshold and valid pixel count of the whole batch, so the
/// loss is the whole batch's BerHu. BatchNorm normalises each shard by its own statistics (as
/// PyTorch's `DataParallel` and DDP without `SyncBatchNorm` do).
pub struct ShardedLoss {
    /// Each device's replica and its share of the loss.
    shards: Vec<(DepthNet, Tensor<1>)>,
    value: f64,
    /// Where the network lives and the gradients are summed.
    main: Device,
}

impl ShardedLoss {
    /// The forward pass and loss of `batch` (on `devices[0]`, where `net` lives) split over
    /// `devices` (one shard each, at least one sample per device), the devices running in
    /// parallel; `None` when the batch has no valid depth pixel. Panics if the batch has no
    /// [`Batch::targets`] (its loader did not upload them).
    pub fn new(net: &DepthNet, batch: &Batch, devices: &[Device]) -> Option<Self> {
        let targets = batch.targets.as_ref().expect(
            "a training batch has its targets on the device (LoaderConfig::upload_targets)",
        );
        let ranges = shard_ranges(batch.equi.dims()[0], devices.len());
        let forward = |i: usize| {
            let device = &devices[i];
            let r = ranges[i].clone();
            let shard = |t: &Tensor<4>| t.clone().narrow(0, r.start, r.len()).to_device(device);
            let replica = if i == 0 {
                net.clone()
            } else {
                net.clone().fork(device)
            };
            let pred = replica.forward(shard(&batch.equi), shard(&batch.cube));
            let part = BerhuPart::new(pred, shard(&targets.depth), shard(&targets.mask));
            (replica, part)
        };
        let (replicas, parts): (Vec<DepthNet>, Vec<BerhuPart>) =
            on_each((0..devices.len()).collect(), forward)
                .into_iter()
                .unzip();
        let (delta, count) = BerhuPart::batch(&parts)?;
        let shards: Vec<(DepthNet, Tensor<1>)> = replicas
            .into_iter()
            .zip(parts)
            .map(|(replica, part)| (replica, part.loss(delta, count)))
            .collect();
        let value = shards
            .iter()
            .map(|(_, loss)| loss.clone().into_scalar::<f32>() as f64)
            .sum();
        Some(Self {
            shards,
            value,
            main: devices[0].clone(),
        })
    }

    /// The batch loss.
    pub fn value(&self) -> f64 {
        self.value
    }

    /// The gradients of the batch loss on `net`'s device: each replica's backward pass on its
    /// own device, then its gradients moved to the main device and summed
    /// (`GradientsParams::to_device`, `GradientsAccumulator`). Every shard's loss was read in
    /// [`ShardedLoss::new`], so its device has run the forward pass: a plain `backward()` is
    /// safe here ([`crate::backward`] explains).
    pub fn grads(self, net: &DepthNet) -> GradientsParams {
        let main = &self.main;
        let grads = on_each(self.shards, |(replica, loss)| {
            GradientsParams::from_grads(loss.backward(), &replica).to_device(main, &replica)
        });
        let mut sum = GradientsAccumulator::<DepthNet>::new();
        for g in grads {
            sum.accumulate(net, g);
        }
        sum.grads()
    }
}

/// `f` of each item, each on its own thread (the first on this one), in order: one item per
/// device, so that the devices work at the same time.
fn on_each<I: Send, T: Send>(items: Vec<I>, f: impl Fn(I) -> T + Sync) -> Vec<T> {
    let mut items = items.into_iter();
    let first = items.next().expect("at least one device");
    std::thread::scope(|scope| {
        let f = &f;
        let others: Vec<_> = items.map(|item| scope.spawn(move || f(item))).collect();
        let mut out = vec![f(first)];
        out.extend(
            others
                .into_iter()
                .map(|h| h.join().expect("a device's step panicked")),
        );
        out
    })
}
