//! GPU timings for the `gpu-check` script: `gpu ROW` times one row on the backend that
//! `PANO_GPU_BACKEND` names (`cuda` or `wgpu`) and prints one JSON line, the twin of
//! `tests/benches/compare.py ROW` run with `PANO_BENCH_DEVICE=cuda`.
//!
//! Rows: `forward:unifuse:BxH` (inference, no autodiff) and `train:unifuse:BxH` (forward, BerHu,
//! backward, Adam, as `pano train` steps), UniFuse R18 CEE+SE on random inputs. Each is run
//! once to warm up (kernel compilation and autotuning), then `RUNS` times, synchronising the
//! device after each; the median is reported.

#[cfg(not(any(feature = "wgpu", feature = "cuda")))]
fn main() {
    eprintln!("built without a GPU backend: build with --features cuda or --features wgpu");
}

#[cfg(any(feature = "wgpu", feature = "cuda"))]
fn main() {
    gpu::main()
}

#[cfg(any(feature = "wgpu", feature = "cuda"))]
mod gpu {
    use burn::prelude::*;
    use pano_data::{Batch, Rng};
    use pano_model::{Backbone, NetConfig};
    use pano_train::config::ExperimentConfig;
    use pano_train::run::{ShardedLoss, init_net};

    /// Timed runs after the warm-up.
    const RUNS: usize = 5;

    fn device() -> Device {
        match std::env::var("PANO_GPU_BACKEND").as_deref() {
            #[cfg(feature = "wgpu")]
            Ok("wgpu") => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
            #[cfg(feature = "cuda")]
            Ok("cuda") => Device::cuda(0),
            other => panic!("PANO_GPU_BACKEND={other:?} is not a GPU backend of this build"),
        }
    }

    /// A host tensor of normal numbers (the inputs; the values do not matter for timing).
    fn normal(shape: [usize; 4], seed: u64, device: &Device) -> Tensor<4> {
        let mut rng = Rng::new(&[seed]);
        let n = shape.iter().product();
        let values: Vec<f32> = (0..n)
            .map(|_| (rng.uniform() + rng.uniform() + rng.uniform() - 1.5) as f32 * 2.0)
            .collect();
        Tensor::from_data(TensorData::new(values, shape), device)
    }

    /// The median of `RUNS` timed calls of `f` after one warm-up call, in seconds.
    fn median_secs(device: &Device, mut f: impl FnMut()) -> f64 {
        f();
        device.sync().expect("the device runs");
        let mut times: Vec<f64> = (0..RUNS)
            .map(|_| {
                let start = std::time::Instant::now();
                f();
                device.sync().expect("the device runs");
                start.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[RUNS / 2]
    }

    pub fn main() {
        let row = std::env::args()
            .nth(1)
            .expect("usage: gpu forward:unifuse:BxH | train:unifuse:BxH");
        let parts: Vec<&str> = row.split(':').collect();
        let [kind, "unifuse", size] = parts[..] else {
            panic!("unknown row {row}")
        };
        let (b, h) = size.split_once('x').expect("BxH");
        let (b, h): (usize, usize) = (b.parse().unwrap(), h.parse().unwrap());
        let device = device();
        let mut cfg: ExperimentConfig =
            serde_json::from_str(include_str!("../../../configs/synthetic.json")).unwrap();
        cfg.model = NetConfig::unifuse(Backbone::ResNet18).with_size(h);
        let secs = match kind {
            "forward" => {
                let net = init_net(&cfg, &device).unwrap();
                let equi = normal([b, 3, h, 2 * h], 1, &device);
                let cube = normal([b, 3, h / 2, 3 * h], 2, &device);
                median_secs(&device, || {
                    let _ = net.forward(equi.clone(), cube.clone());
                })
            }
            "train" => {
                let ad = device.clone().autodiff();
                let mut net = Some(init_net(&cfg, &ad).unwrap());
                let mut optim = cfg.optim.init();
                let rgb = normal([b, 3, h, 2 * h], 1, &ad);
                let batch = Batch {
                    equi: rgb.clone(),
                    rgb,
                    cube: normal([b, 3, h / 2, 3 * h], 2, &ad),
                    depth: normal([b, 1, h, 2 * h], 3, &ad).abs() + 0.5,
                    mask: Tensor::ones([b, 1, h, 2 * h], &ad),
                    indices: (0..b).collect(),
                };
                let devices = [ad.clone()];
                median_secs(&ad, || {
                    let n = net.take().expect("the network");
                    let loss = ShardedLoss::new(&n, &batch, &devices).expect("valid pixels");
                    let grads = loss.grads(&n);
                    net = Some(optim.step(cfg.optim.lr, n, grads));
                })
            }
            other => panic!("unknown row kind {other}"),
        };
        let per_s = b as f64 / secs;
        println!(r#"{{"row": "{row}", "run": {secs:.6}, "samples_per_s": {per_s:.3}}}"#);
    }
}
