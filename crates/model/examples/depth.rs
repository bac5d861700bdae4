//! Depth of one panorama with the library alone: load a checkpoint, cut the panorama into cube
//! faces (E2C), run the network, write the depth as a `.npy` file.
//!
//! ```text
//! cargo run --release --example depth -- PANORAMA.png OUT.npy [CHECKPOINT]
//! ```
//!
//! `CHECKPOINT` is a `best/model.bpk` of `pano train` or a reference `model.pth` (e.g.
//! `../shared/fixtures/unifuse_mv2_cat_256/model.pth`); without one, a freshly initialised
//! UniFuse R18 at 64×128 is used, whose depth is meaningless but shows every step.

use std::error::Error;
use std::path::PathBuf;

use burn::prelude::*;
use pano_data::resize::{Filter, resize};
use pano_data::{io::read_rgb, normalised_chw, npy::write_npy};
use pano_geometry::{Image, Interp, SampleMap};
use pano_model::weights::load_net;
use pano_model::{Backbone, NetConfig};

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [input, output, checkpoint @ ..] = args.as_slice() else {
        return Err("usage: depth PANORAMA.png OUT.npy [CHECKPOINT]".into());
    };
    let device = Device::flex();
    let (config, net) = match checkpoint.first() {
        Some(path) => load_net(path, &device)?,
        None => {
            let config = NetConfig::unifuse(Backbone::ResNet18).with_size(64);
            let net = config.init(&device)?;
            (config, net)
        }
    };
    let (h, w) = (config.height, config.width);

    // The network's input: the panorama at its size, and its cube strip F R B L U D.
    let erp = resize(&read_rgb(input)?, h, w, Filter::Linear);
    let strip = SampleMap::e2c(h, w, h / 2, Interp::Bilinear).apply(&erp);
    let equi = network_input(&erp, &device); // [1, 3, h, w]
    let cube = network_input(&strip, &device); // [1, 3, h/2, 3h]

    let depth = net.forward(equi, cube); // [1, 1, h, w], metres
    let values = depth.into_data().try_into_vec::<f32>()?;
    write_npy(output, &Image::new(h, w, 1, values))?;
    eprintln!("wrote {}: {h}×{w} depth in metres", output.display());
    Ok(())
}

/// An HWC RGB image as a `[1, 3, height, width]` ImageNet-normalised tensor.
fn network_input(rgb: &Image, device: &Device) -> Tensor<4> {
    let data = TensorData::new(normalised_chw(rgb), [1, 3, rgb.height, rgb.width]);
    Tensor::from_data(data, device)
}
