//! `pano e2c` and `pano c2e`.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail, ensure};
use clap::{Args, ValueEnum};
use pano_data::MAX_IMAGE_HEIGHT;
use pano_data::io::{read_rgb, write_rgb, write_through};
use pano_geometry::{Face, Image, Interp, SampleMap, dice_to_strip, strip_to_dice};

use crate::output::{create_folder, create_parent};

/// How the cube faces are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum Layout {
    /// One row of six faces F R B L U D (`n × 6n`), the network's cube input.
    #[default]
    Strip,
    /// The unfolded cross (`3n × 4n`): U above F, then L F R B, then D below F.
    Dice,
    /// Six files `F.png R.png B.png L.png U.png D.png` in the folder OUT.
    Faces,
}

/// Arguments of `pano e2c`.
#[derive(Args, Debug)]
pub struct E2cArgs {
    /// Equirectangular panorama (PNG, JPEG or EXR; width 2 × height expected).
    input: PathBuf,
    /// Output image (`.png`, `.jpg` or `.exr`), or a folder with `--layout faces` (created if
    /// missing).
    output: PathBuf,
    /// Face size in pixels [default: height / 2].
    #[arg(long)]
    face_size: Option<usize>,
    /// Output layout.
    #[arg(long, value_enum, default_value_t)]
    layout: Layout,
}

/// Arguments of `pano c2e`.
#[derive(Args, Debug)]
pub struct C2eArgs {
    /// Cubemap: a strip (`n × 6n`, faces F R B L U D) or a dice cross (`3n × 4n`).
    input: PathBuf,
    /// Output equirectangular image (`.png`, `.jpg` or `.exr`; its folder is created if
    /// missing).
    output: PathBuf,
    /// Output height; the width is twice that [default: 2 × face size].
    #[arg(long)]
    height: Option<usize>,
}

const FACE_NAMES: [&str; 6] = ["F", "R", "B", "L", "U", "D"];

pub fn e2c(args: E2cArgs) -> Result<()> {
    let erp = read_rgb(&args.input)?;
    if erp.width != 2 * erp.height {
        eprintln!(
            "warning: {} is {}×{}, not 2:1; resampling it as a full sphere anyway",
            args.input.display(),
            erp.width,
            erp.height
        );
    }
    let n = args.face_size.unwrap_or(erp.height / 2);
    ensure!(
        (1..=MAX_IMAGE_HEIGHT / 2).contains(&n),
        "--face-size must be from 1 to {}, got {n}",
        MAX_IMAGE_HEIGHT / 2
    );
    let strip = SampleMap::e2c(erp.height, erp.width, n, Interp::Bilinear).apply(&erp);
    match args.layout {
        Layout::Strip => {
            create_parent(&args.output)?;
            write_through(&args.output, |t| write_rgb(t, &strip))?
        }
        Layout::Dice => {
            create_parent(&args.output)?;
            write_through(&args.output, |t| write_rgb(t, &strip_to_dice(&strip)))?
        }
        Layout::Faces => {
            create_folder(&args.output)?;
            for face in Face::ALL {
                let path = args
                    .output
                    .join(format!("{}.png", FACE_NAMES[face.index()]));
                write_through(&path, |t| {
                    write_rgb(t, &strip.crop(0, face.index() * n, n, n))
                })?;
            }
        }
    }
    let what = match args.layout {
        Layout::Faces => format!("{}/{{F,R,B,L,U,D}}.png", args.output.display()),
        _ => args.output.display().to_string(),
    };
    eprintln!("wrote {what}: cube faces of {n}×{n}");
    Ok(())
}

/// Accept a strip (`n × 6n`) or a dice cross (`3n × 4n`) and return the strip.
fn as_strip(cube: Image, path: &Path) -> Result<Image> {
    let (h, w) = (cube.height, cube.width);
    if w == 6 * h && h > 0 {
        Ok(cube)
    } else if 3 * w == 4 * h && w.is_multiple_of(4) && h > 0 {
        Ok(dice_to_strip(&cube))
    } else {
        bail!(
            "{} is {w}×{h}: a cube strip must be 6× as wide as it is high (faces F R B L U D), \
             a dice cross 4:3",
            path.display()
        )
    }
}

pub fn c2e(args: C2eArgs) -> Result<()> {
    let strip = as_strip(read_rgb(&args.input)?, &args.input)?;
    let n = strip.height;
    let h = args.height.unwrap_or(2 * n);
    ensure!(
        (2..=MAX_IMAGE_HEIGHT).contains(&h) && h.is_multiple_of(2),
        "--height must be an even number from 2 to {MAX_IMAGE_HEIGHT}, got {h}"
    );
    let erp = SampleMap::c2e(n, h, 2 * h, Interp::Bilinear).apply(&strip);
    create_parent(&args.output)?;
    write_through(&args.output, |t| write_rgb(t, &erp))?;
    eprintln!("wrote {}: {h}×{} panorama", args.output.display(), 2 * h);
    Ok(())
}
