//! `pano predict`: depth of equirectangular panoramas with a checkpoint (ours or a reference
//! `model.pth`), written as `.npy` metres, 16-bit PNG millimetres, a colour picture and a
//! coloured PLY point cloud.
//!
//! Each input (PNG, JPEG or EXR, any 2:1 size; [`crate::panorama`]) is resized to the network
//! size (bilinear, as the reference's `cv2.resize`), normalised with the ImageNet mean and std,
//! and its cube strip computed by the project's E2C in float (without the reference's rounding
//! to 8 bit). A folder is a pipeline of three threads: the next image is loaded, resized and
//! cut into cube faces while the network runs on the current one, and the outputs of the
//! previous one are written meanwhile; the model is loaded once.

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::time::Instant;

use anyhow::{Context, Result, bail, ensure};
use burn::prelude::*;
use clap::{Args, ValueEnum};
use pano_data::io::{DepthFormat, write_depth, write_rgb, write_through};
use pano_data::npy::write_npy;
use pano_data::picture::{DepthScale, depth_picture};
use pano_data::ply::{PointCloud, write_ply};
use pano_data::prediction::PredKind;
use pano_data::resize::{Filter, resize};
use pano_data::{DatasetKind, apply_chw, normalised_chw};
use pano_geometry::{Erp, Image, SampleMap};
use pano_model::checkpoint::load_model;
use pano_model::seam::HalfTurn;
use pano_model::weights::trained_on;
use pano_model::{DepthNet, NetConfig};

use crate::backend::Backend;
use crate::choice;
use crate::panorama::read_panorama;
use crate::progress::Progress;

/// The size of the written depth and point cloud.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum OutputSize {
    /// The network's input size (the checkpoint's height × width).
    #[default]
    Network,
    /// The input image's size (depth upsampled bilinearly, colours from the input).
    Input,
}

/// What `pano predict` writes for each panorama.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// `<stem>_depth.npy`: float32 metres, `[height, width]`.
    Npy,
    /// `<stem>_depth_mm.png`: 16-bit grey, millimetres.
    Png16,
    /// `<stem>_depth_colour.png`: colour picture (Turbo over --max-depth) with a colour bar in
    /// metres.
    Colour,
    /// `<stem>.ply`: coloured point cloud, binary little-endian PLY, metres.
    Ply,
}

/// Arguments of `pano predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Checkpoint: ours (`pano train`; a run directory means its best model) or a reference
    /// `model.pth`; the network is rebuilt from it.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Panoramas (PNG, JPEG or EXR, 2:1), or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output folder (created if needed).
    #[arg(short, long = "out", value_name = "DIR")]
    output: PathBuf,
    /// Size of the written depth and point cloud.
    #[arg(long, value_enum, default_value_t)]
    size: OutputSize,
    /// Outputs, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "npy,png16,colour"
    )]
    format: Vec<Format>,
    /// Also write the point cloud (the same as adding `ply` to --format).
    #[arg(long)]
    ply: bool,
    /// Colour range of the colour picture: `auto` (each image from its 2nd to its 98th
    /// percentile of depth), or the metres at the red end of a fixed scale from 0 (e.g. 10, so
    /// pictures of different images compare).
    #[arg(long, default_value = "auto", allow_negative_numbers = true, value_parser = DepthScale::from_str)]
    max_depth: DepthScale,
    /// Leave out the rows within this many degrees of each pole (depth 0 in the maps, no
    /// points): e.g. 23 for the ~13% of rows at each pole where Matterport3D has no depth, so
    /// the network's guesses there do not end up in the point cloud. Off by default.
    #[arg(long, value_name = "DEGREES", allow_negative_numbers = true, value_parser = parse_pole_degrees)]
    mask_poles: Option<f64>,
    /// What the network outputs: depth (metres), or disparity (written as depth 1/x, up to an
    /// unknown scale), as Depth Anywhere's UniFuse checkpoints (README, "Comparing methods").
    #[arg(long, value_parser = choice::pred_kind(), default_value = "depth")]
    output_kind: PredKind,
    /// The network's rows (width twice that) for a plain state dict, which does not say.
    #[arg(long, default_value_t = 512)]
    height: usize,
    /// Run each panorama also turned by half a turn of yaw and blend the two predictions, so
    /// that the depth has no seam at the left and right borders (twice the network time).
    #[arg(long)]
    roll: bool,
    /// Compute backend.
    #[arg(long, value_enum, default_value_t)]
    backend: Backend,
}

fn parse_pole_degrees(s: &str) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v < 90.0 => Ok(v),
        _ => Err(format!(
            "`{s}` is not an angle in degrees strictly between 0 and 90 (e.g. 23)"
        )),
    }
}

/// What predict says, once, about a model trained on the synthetic rooms; the README section
/// it names lists the paper's checkpoints.
const SYNTHETIC_WARNING: &str = "warning: this model was trained on pano's synthetic rooms \
(box rooms with ceiling lights): a real panorama is out of its domain, and its depth comes out \
as a rough bowl. For real rooms use the paper's released checkpoints, listed in README.md, \
section \"Depth from your own panoramas\".";

const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "exr"];

/// Millimetres per metre in the 16-bit PNG.
const MM_PER_METRE: f32 = 1000.0;

/// The colour picture of `<stem>`.
const COLOUR_SUFFIX: &str = "_depth_colour.png";

/// The 16-bit PNG of `<stem>`.
const MM_SUFFIX: &str = "_depth_mm.png";

/// Whether `path` is named as one of this command's picture outputs (`NAME_depth_mm.png`,
/// `NAME_depth_colour.png`): a folder's images leave them out, so predicting into the input
/// folder twice does not take the first run's outputs as panoramas.
fn is_own_output(path: &Path) -> bool {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    name.ends_with(MM_SUFFIX) || name.ends_with(COLOUR_SUFFIX)
}

/// Whether a folder's entry is hidden (`.NAME`): the temporary files of writers
/// ([`pano_data::io::write_through`]) among them, so a folder is never read with the leftovers
/// of a run that was killed while writing into it.
fn is_hidden(path: &Path) -> bool {
    path.file_name()
        .is_some_and(|n| n.as_encoded_bytes().starts_with(b"."))
}

/// The inputs with folders replaced by their images (sorted by name), leaving out hidden
/// files and this command's own outputs.
fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("reading folder {}", input.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                    }) && !is_own_output(p)
                        && !is_hidden(p)
                })
                .collect();
            ensure!(
                !found.is_empty(),
                "folder {} has no PNG, JPEG or EXR image",
                input.display()
            );
            found.sort();
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    // Outputs are named by the file stem: two inputs with one stem would overwrite each other.
    let mut seen = std::collections::HashMap::new();
    for file in &files {
        if let Some(other) = seen.insert(file.file_stem(), file) {
            bail!(
                "{} and {} would both write their outputs as {}_*: rename one, or predict them \
                 into different folders",
                other.display(),
                file.display(),
                file.file_stem().unwrap_or_default().to_string_lossy()
            );
        }
    }
    Ok(files)
}

/// What the stages share: sizes, the cube map and the output options.
pub struct Plan {
    /// The network's `[height, width]`.
    pub net_size: [usize; 2],
    /// E2C map of the network size (UniFuse), or `None` (Equi needs no cube).
    pub cube_map: Option<SampleMap>,
    /// Size of the outputs.
    pub size: OutputSize,
    /// What to write.
    pub formats: Vec<Format>,
    /// The colour picture's range.
    pub max_depth: DepthScale,
    /// Degrees left out at each pole.
    pub mask_poles: Option<f64>,
    /// Output folder.
    pub output: PathBuf,
}

/// A panorama on its way through the pipeline.
pub struct Job {
    file: PathBuf,
    /// The file's stem, which names its outputs.
    stem: String,
    /// RGB at the output size: colours of the point cloud.
    rgb: Image,
    /// The input's `[height, width]`.
    input_size: [usize; 2],
}

/// Network input of one panorama: normalised CHW equirectangular image and cube strip.
pub struct NetInput {
    /// `3·h·w` values.
    pub equi: Vec<f32>,
    /// `3·(h/2)·3h` values (UniFuse only).
    pub cube: Option<Vec<f32>>,
}

/// Stage 1: read, resize, E2C.
fn load(file: &Path, plan: &Plan) -> Result<(Job, NetInput)> {
    let stem = file
        .file_stem()
        .and_then(|s| s.to_str())
        .with_context(|| {
            format!(
                "{}: the file name is not valid UTF-8, and its outputs are named after it: \
                 rename the file",
                file.display()
            )
        })?
        .to_string();
    let rgb = read_panorama(file)?;
    let input_size = [rgb.height, rgb.width];
    let [nh, nw] = plan.net_size;
    let resized = if input_size == plan.net_size {
        rgb.clone()
    } else {
        resize(&rgb, nh, nw, Filter::Linear)
    };
    // The loader's arithmetic: normalise, then E2C of the normalised image.
    let equi = normalised_chw(&resized);
    let cube = plan.cube_map.as_ref().map(|m| apply_chw(m, &equi));
    let input = NetInput { equi, cube };
    let rgb = match plan.size {
        OutputSize::Network => resized,
        OutputSize::Input => rgb,
    };
    let job = Job {
        file: file.to_path_buf(),
        stem,
        rgb,
        input_size,
    };
    Ok((job, input))
}

/// Set the rows within `degrees` of either pole to 0 (no depth).
fn mask_poles(depth: &mut Image, degrees: f64) {
    let erp = Erp::new(depth.height, depth.width);
    let limit = (90.0 - degrees).to_radians();
    let w = depth.width;
    for row in 0..depth.height {
        if erp.pixel_centre(row, 0).lat.abs() > limit {
            depth.data[row * w..(row + 1) * w].fill(0.0);
        }
    }
}

/// Stage 3: the outputs of one panorama from its depth at the network size.
fn write_outputs(plan: &Plan, job: &Job, depth: Image) -> Result<()> {
    let stem = &job.stem;
    let [h, w] = job.input_size;
    let mut depth = match plan.size {
        OutputSize::Input if [h, w] != plan.net_size => resize(&depth, h, w, Filter::Linear),
        _ => depth,
    };
    if let Some(degrees) = plan.mask_poles {
        mask_poles(&mut depth, degrees);
    }
    let dir = &plan.output;
    for format in &plan.formats {
        match format {
            Format::Npy => write_npy(&dir.join(format!("{stem}_depth.npy")), &depth)?,
            Format::Png16 => {
                let mm = DepthFormat::U16Png {
                    per_metre: MM_PER_METRE,
                };
                write_through(&dir.join(format!("{stem}{MM_SUFFIX}")), |tmp| {
                    write_depth(tmp, &depth, mm)
                })?
            }
            Format::Colour => {
                let (range, how) = plan.max_depth.range(&depth.data);
                write_through(&dir.join(format!("{stem}{COLOUR_SUFFIX}")), |tmp| {
                    write_rgb(tmp, &depth_picture(&depth, range, &how))
                })?
            }
            Format::Ply => write_ply(
                &dir.join(format!("{stem}.ply")),
                &PointCloud::from_depth(&depth, &job.rgb),
            )?,
        }
    }
    Ok(())
}

/// Seconds spent in each stage, summed over the images, and the wall time.
#[derive(Clone, Debug, Default)]
pub struct Timing {
    /// Images done.
    pub images: usize,
    /// The inputs that could not be read, each with its error.
    pub failed: Vec<String>,
    /// Reading, resizing, E2C.
    pub load: f64,
    /// The network.
    pub network: f64,
    /// Writing the outputs.
    pub write: f64,
    /// From the start of the first load to the last write.
    pub wall: f64,
}

/// What the network stage hands the writer: a depth to write, or why an input could not be
/// read.
type Predicted = std::result::Result<(Job, Image), String>;

/// Stage 2, on the calling thread: the network on each loaded panorama, in order, passing the
/// inputs that could not be read on to the writer, which reports and counts them. Returns when
/// the inputs run out, at the network's first error, or when the writer has stopped (its error
/// is reported by the caller); dropping the channels on return stops the other stages.
fn network_stage(
    loaded: Receiver<Result<(Job, NetInput)>>,
    to_writer: SyncSender<Predicted>,
    predict: &mut impl FnMut(NetInput) -> Result<Image>,
) -> Result<f64> {
    let mut secs = 0.0;
    for item in loaded {
        let item = match item {
            Ok((job, input)) => {
                let start = Instant::now();
                let depth = predict(input)?;
                secs += start.elapsed().as_secs_f64();
                Ok((job, depth))
            }
            Err(e) => Err(pano_data::describe(e.as_ref())),
        };
        if to_writer.send(item).is_err() {
            break;
        }
    }
    Ok(secs)
}

/// Stage 3: write each predicted panorama, and report (once, above the progress bar) and count
/// each input that could not be read; both advance the progress. Returns the panoramas written,
/// the seconds spent writing and the failures.
fn writer_stage(
    predicted: Receiver<Predicted>,
    plan: &Plan,
    inputs: usize,
) -> Result<(usize, f64, Vec<String>)> {
    let mut progress = Progress::new("predict", inputs as u64);
    let (mut done, mut secs, mut failed) = (0, 0.0, Vec::new());
    for item in predicted {
        match item {
            Ok((job, depth)) => {
                let t = Instant::now();
                write_outputs(plan, &job, depth)?;
                secs += t.elapsed().as_secs_f64();
                done += 1;
                progress.inc(&job.file.display().to_string());
            }
            Err(message) => {
                progress.println(&format!("error: {message}"));
                failed.push(message);
                progress.inc("could not be read");
            }
        }
    }
    let failures = match failed.len() {
        0 => String::new(),
        n => format!(", {n} not readable"),
    };
    progress.finish(&format!("{} written{failures}", panoramas(done)));
    Ok((done, secs, failed))
}

/// Run the three stages over `files`: load (a thread), `predict` (this thread: the network's
/// depth at the network size from its input), write (a thread). An input that cannot be read
/// is reported and counted in [`Timing::failed`]; any other error stops all.
pub fn run_pipeline(
    files: &[PathBuf],
    plan: &Plan,
    mut predict: impl FnMut(NetInput) -> Result<Image>,
) -> Result<Timing> {
    let start = Instant::now();
    let (load_tx, load_rx) = sync_channel(1);
    let (write_tx, write_rx) = sync_channel::<Predicted>(1);
    std::thread::scope(|scope| {
        let loader = scope.spawn(move || {
            let mut secs = 0.0;
            for file in files {
                let t = Instant::now();
                let item = load(file, plan);
                secs += t.elapsed().as_secs_f64();
                if load_tx.send(item).is_err() {
                    break;
                }
            }
            secs
        });
        let writer = scope.spawn(move || writer_stage(write_rx, plan, files.len()));
        let network = network_stage(load_rx, write_tx, &mut predict);
        let written = writer.join().expect("the writer thread does not panic");
        let load = loader.join().expect("the loader thread does not panic");
        let network = network?;
        let (images, write, failed) = written?;
        Ok(Timing {
            images,
            failed,
            load,
            network,
            write,
            wall: start.elapsed().as_secs_f64(),
        })
    })
}

/// "1 panorama", "3 panoramas".
fn panoramas(n: usize) -> String {
    if n == 1 {
        "1 panorama".into()
    } else {
        format!("{n} panoramas")
    }
}

/// The network's depth `[h, w]` (metres) for one input on `device`, blended with its half
/// turn's if `turn` is given, from an output of `kind`.
fn forward(
    net: &DepthNet,
    input: NetInput,
    turn: Option<&HalfTurn>,
    kind: PredKind,
    device: &Device,
) -> Result<Image> {
    let [h, w] = net.input_size();
    let equi = Tensor::from_data(TensorData::new(input.equi, [1, 3, h, w]), device);
    let mut depth = match input.cube {
        Some(cube) => {
            let cube = Tensor::from_data(TensorData::new(cube, [1, 3, h / 2, 3 * h]), device);
            net.forward(equi.clone(), cube)
        }
        None => net.forward_equi(equi.clone()),
    }; // [1, 1, h, w]
    if let Some(turn) = turn {
        depth = turn.blend(net, equi, depth);
    }
    let data = depth
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading the depth back from the device: {e:?}"))?;
    let data = data.into_iter().map(|v| kind.depth_of(v) as f32).collect();
    Ok(Image::new(h, w, 1, data))
}

pub fn run(args: PredictArgs) -> Result<()> {
    let files = expand_inputs(&args.inputs)?;
    if !args.checkpoint.exists() {
        bail!(
            "{} does not exist (a checkpoint: a run directory of `pano train`, its \
             best/model.bpk or checkpoints/epoch-N, or a reference model.pth)",
            args.checkpoint.display()
        );
    }
    let device = args.backend.device()?;
    let plain = NetConfig::unifuse_resnet18().with_size(args.height);
    let (config, net, ckpt) = load_model(&args.checkpoint, &device, &plain)?;
    let trained_on = trained_on(&ckpt)?;
    let on = trained_on
        .as_deref()
        .map_or(String::new(), |d| format!(", trained on {d}"));
    eprintln!("{}: {}{on}", ckpt.display(), config.summary());
    if trained_on.as_deref() == Some(DatasetKind::Synthetic.name()) {
        eprintln!("{SYNTHETIC_WARNING}");
    }
    let net_size = net.input_size();
    let mut formats = args.format.clone();
    if args.ply && !formats.contains(&Format::Ply) {
        formats.push(Format::Ply);
    }
    let plan = Plan {
        net_size,
        cube_map: matches!(net, DepthNet::UniFuse(_))
            .then(|| SampleMap::network_e2c(net_size[0], net_size[1])),
        size: args.size,
        formats,
        max_depth: args.max_depth,
        mask_poles: args.mask_poles,
        output: args.output.clone(),
    };
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating output folder {}", args.output.display()))?;
    if let Some(notice) = pano_data::io::remove_stale_temps(&args.output)?.notice() {
        eprintln!("{notice}");
    }
    let turn = args.roll.then(|| HalfTurn::new(&net, &device));
    let t = run_pipeline(&files, &plan, |input| {
        forward(&net, input, turn.as_ref(), args.output_kind, &device)
    })?;
    let per = |s: f64| s / t.images.max(1) as f64;
    if t.images > 0 {
        eprintln!(
            "wrote {} to {} in {:.1} s: {:.3} images/s at {}×{} (per image: loading {:.2} s, \
         network {:.2} s, writing {:.2} s)",
            panoramas(t.images),
            args.output.display(),
            t.wall,
            t.images as f64 / t.wall,
            net_size[0],
            net_size[1],
            per(t.load),
            per(t.network),
            per(t.write)
        );
    }
    if !t.failed.is_empty() {
        let written = match t.images {
            0 => "nothing was written".to_string(),
            n => format!("{} written", panoramas(n)),
        };
        bail!(
            "{} of {} inputs could not be read (each is reported above); {written}",
            t.failed.len(),
            files.len(),
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_data::ply::read_ply;
    use pano_data::synthetic::Scene;
    use pano_geometry::Vec3;
    use pano_testkit::temp_dir;

    #[test]
    fn inputs_with_one_stem_are_refused() {
        let dir_tmp = temp_dir("stems");
        let dir = dir_tmp.path().to_path_buf();
        for name in ["a/room.png", "b/room.jpg", "b/hall.png"] {
            let path = dir.join(name);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, b"").unwrap();
        }
        let err = expand_inputs(&[dir.join("a"), dir.join("b")])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("room.png and ") && err.contains("room.jpg would both"),
            "{err}"
        );
        let files = expand_inputs(&[dir.join("b")]).unwrap();
        assert_eq!(files, [dir.join("b/hall.png"), dir.join("b/room.jpg")]);
        // A second run into the input folder: the first run's pictures are not inputs.
        // Nor are hidden files, the temporary files of a run killed while writing among them.
        for name in [
            "room_depth_mm.png",
            "room_depth_colour.png",
            ".room_depth_mm.4000000000.tmp.png",
            ".hall.png",
        ] {
            std::fs::write(dir.join("b").join(name), b"").unwrap();
        }
        let again = expand_inputs(&[dir.join("b")]).unwrap();
        assert_eq!(again, files);
    }

    fn plan(dir: &Path, net_size: [usize; 2], size: OutputSize, poles: Option<f64>) -> Plan {
        Plan {
            net_size,
            cube_map: Some(SampleMap::network_e2c(net_size[0], net_size[1])),
            size,
            formats: vec![Format::Npy, Format::Png16, Format::Colour, Format::Ply],
            max_depth: DepthScale::UpTo(4.0),
            mask_poles: poles,
            output: dir.join("out"),
        }
    }

    /// An empty synthetic room (walls, floor and ceiling only): its panorama on disk and its
    /// true depth.
    fn empty_room(dir: &Path, h: usize) -> (PathBuf, Scene, Image) {
        let scene = Scene::empty_room([4.0, 2.8, 5.5], [1.3, 1.5, 3.2]);
        let (rgb, depth) = scene.render(h, 2 * h);
        let path = dir.join("room.png");
        write_rgb(&path, &rgb).unwrap();
        (path, scene, depth)
    }

    #[test]
    fn a_room_predicted_as_its_true_depth_gives_points_on_its_walls() {
        let dir_tmp = temp_dir("room");
        let dir = dir_tmp.path().to_path_buf();
        let (file, scene, depth) = empty_room(&dir, 32);
        let plan = plan(&dir, [32, 64], OutputSize::Network, None);
        std::fs::create_dir_all(&plan.output).unwrap();
        let t = run_pipeline(&[file], &plan, |input| {
            assert_eq!(input.equi.len(), 3 * 32 * 64);
            assert_eq!(input.cube.as_ref().map(Vec::len), Some(3 * 16 * 96));
            Ok(depth.clone())
        })
        .unwrap();
        assert_eq!(t.images, 1);
        let cloud = read_ply(&plan.output.join("room.ply")).unwrap();
        assert_eq!(cloud.len(), 32 * 64);
        // File axes X left, Y up, Z front → room coordinates (x right) = camera + (−X, Y, Z).
        let [sx, sy, sz]: [f32; 3] = scene.size.into();
        let c = scene.camera;
        for p in &cloud.points {
            let q = [c[0] - p[0], c[1] + p[1], c[2] + p[2]];
            let to_wall = [q[0], sx - q[0], q[1], sy - q[1], q[2], sz - q[2]]
                .into_iter()
                .map(f32::abs)
                .fold(f32::INFINITY, f32::min);
            assert!(to_wall < 1e-3, "point {q:?} is {to_wall} m from every wall");
        }
        for name in [
            "room_depth.npy",
            "room_depth_mm.png",
            "room_depth_colour.png",
        ] {
            assert!(plan.output.join(name).exists(), "{name}");
        }
    }

    #[test]
    fn a_fixed_sphere_at_input_size_with_masked_poles() {
        let dir_tmp = temp_dir("sphere");
        let dir = dir_tmp.path().to_path_buf();
        let (file, _, _) = empty_room(&dir, 64);
        // Network at 32×64, outputs at the input's 64×128, 45° left out at each pole.
        let plan = plan(&dir, [32, 64], OutputSize::Input, Some(45.0));
        std::fs::create_dir_all(&plan.output).unwrap();
        run_pipeline(&[file], &plan, |_| {
            Ok(Image::new(32, 64, 1, vec![2.5; 32 * 64]))
        })
        .unwrap();
        let cloud = read_ply(&plan.output.join("room.ply")).unwrap();
        // Rows 16..48 of 64 have |lat| < 45°: 32 rows of 128 points.
        assert_eq!(cloud.len(), 32 * 128);
        // The first point: row 16, col 0 → lat = −((16.5/64) − 0.5)·180° = 43.59375°,
        // lon = (0.5/128 − 0.5)·360° = −178.59375°; file X = −cos(lat)·sin(lon).
        let (lat, lon) = (43.59375f64.to_radians(), (-178.59375f64).to_radians());
        let want = [
            -2.5 * lat.cos() * lon.sin(),
            2.5 * lat.sin(),
            2.5 * lat.cos() * lon.cos(),
        ];
        for (got, want) in cloud.points[0].iter().zip(want) {
            assert!(
                (*got as f64 - want).abs() < 1e-5,
                "{:?} vs {want:?}",
                cloud.points[0]
            );
        }
        for p in &cloud.points {
            let r = Vec3::from(*p).norm();
            assert!((r - 2.5).abs() < 1e-5);
        }
    }

    #[test]
    fn a_bad_input_is_reported_and_the_others_are_written() {
        let dir_tmp = temp_dir("bad");
        let dir = dir_tmp.path().to_path_buf();
        let (good, _, _) = empty_room(&dir, 32);
        let bad = dir.join("broken.png");
        std::fs::write(&bad, b"not a png").unwrap();
        let plan = plan(&dir, [32, 64], OutputSize::Network, None);
        std::fs::create_dir_all(&plan.output).unwrap();
        let after = dir.join("after.png");
        std::fs::copy(&good, &after).unwrap();
        // A readable panorama whose name is not UTF-8 (Latin-1 "é"): refused before the
        // network runs on it, and the batch goes on.
        use std::os::unix::ffi::OsStrExt;
        let latin1 = dir.join(std::ffi::OsStr::from_bytes(b"caf\xe9.png"));
        std::fs::copy(&good, &latin1).unwrap();
        let files = [good, bad, latin1, dir.join("never.png"), after];
        let mut runs = 0;
        let t = run_pipeline(&files, &plan, |_| {
            runs += 1;
            Ok(Image::zeros(32, 64, 1))
        })
        .unwrap();
        assert_eq!((t.images, runs), (2, 2));
        assert_eq!(t.failed.len(), 3, "{:?}", t.failed);
        assert!(t.failed[0].contains("broken.png"), "{:?}", t.failed);
        assert!(t.failed[1].contains("not valid UTF-8"), "{:?}", t.failed);
        assert!(t.failed[2].contains("never.png"), "{:?}", t.failed);
        assert!(plan.output.join("after_depth.npy").exists());
    }
}
