//! Depth pictures as pano writes them everywhere (predict, eval samples, training samples, data
//! preview): Turbo colours ([`crate::colormap`]) shown at a readable size, with one colour
//! bar under them that names the range in metres and how it was chosen. The bar is drawn by
//! [`colour_bar`] alone, so every picture reads the same way.
//!
//! A sample figure ([`sample_figure`]) stacks RGB, ground truth, prediction (one shared colour
//! bar) and the absolute-error map (its own bar) under a title (the caller's, e.g. with the
//! image's AbsRel).
//!
//! Text is drawn with plotters' in-memory bitmap backend ([`render`]) and an embedded DejaVu
//! Sans, so no system font or library is needed; the training figure of `pano-train` draws
//! with the same.

use std::fmt;
use std::str::FromStr;
use std::sync::Once;

use pano_geometry::Image;
use pano_geometry::depth::{MAX_DEPTH, mask_is_valid};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::colormap::{ROBUST_PERCENTILES, colorize, robust_range, turbo};
use crate::resize::{Filter, resize};

/// The font family name every picture's text asks for.
pub const FONT: &str = "sans-serif";

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for (style, bytes) in [
            (FontStyle::Normal, dejavu::sans::regular()),
            (FontStyle::Bold, dejavu::sans::bold()),
        ] {
            if register_font(FONT, style, bytes).is_err() {
                panic!("the embedded DejaVu Sans is a valid TrueType font");
            }
        }
    });
}

/// The drawing area [`render`] hands to its drawing function.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// A `width × height` picture (RGB in `[0, 1]`) that `draw` draws on a white drawing area
/// with the embedded font registered.
pub fn render(width: usize, height: usize, draw: impl FnOnce(&Area<'_>)) -> Image {
    register_fonts();
    let mut buf = vec![255u8; width * height * 3];
    {
        let root =
            BitMapBackend::with_buffer(&mut buf, (width as u32, height as u32)).into_drawing_area();
        draw(&root);
        root.present().expect("drawing into a memory buffer");
    }
    Image::new(
        height,
        width,
        3,
        buf.into_iter().map(|v| v as f32 / 255.0).collect(),
    )
}

/// A tick value with at most three decimals and no trailing zeros.
pub fn tick_label(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Depth pictures with the invalid pixels of `mask` shown black.
pub fn masked(depth: &Image, mask: &Image) -> Image {
    let data = depth
        .data
        .iter()
        .zip(&mask.data)
        .map(|(&d, &m)| if mask_is_valid(m) { d } else { 0.0 })
        .collect();
    Image::new(depth.height, depth.width, 1, data)
}

/// Pictures narrower than this many pixels are enlarged (each pixel repeated) until they are not.
pub const READABLE_WIDTH: usize = 512;

/// How the colour range of a depth picture is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthScale {
    /// Per image: the 2nd to the 98th percentile of its measured depths
    /// ([`ROBUST_PERCENTILES`]), so the room's near and far parts get different colours.
    Auto,
    /// 0 to this many metres for every picture, so pictures of different images compare.
    UpTo(f32),
}

impl DepthScale {
    /// The colour range `(lo, hi)` in metres of `depth` (values in metres, 0 or NaN unmeasured)
    /// and the words for the colour bar's caption. An image with no measured pixel gets 0–10 m.
    pub fn range(self, depth: &[f32]) -> ((f32, f32), String) {
        match self {
            DepthScale::UpTo(max) => ((0.0, max), "fixed".into()),
            DepthScale::Auto => match robust_range(depth) {
                Some(r) => (r, percentile_words()),
                None => ((0.0, MAX_DEPTH), "no measured pixel".into()),
            },
        }
    }
}

/// "2nd–98th percentile of this image".
fn percentile_words() -> String {
    let (lo, hi) = ROBUST_PERCENTILES;
    let ordinal = |p: f64| {
        let n = (p * 100.0).round() as u32;
        let suffix = match (n % 10, n % 100) {
            (1, 11) | (2, 12) | (3, 13) => "th",
            (1, _) => "st",
            (2, _) => "nd",
            (3, _) => "rd",
            _ => "th",
        };
        format!("{n}{suffix}")
    };
    format!("{}–{} percentile", ordinal(lo), ordinal(hi))
}

impl fmt::Display for DepthScale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DepthScale::Auto => write!(f, "auto"),
            DepthScale::UpTo(max) => write!(f, "{max}"),
        }
    }
}

impl FromStr for DepthScale {
    type Err = String;

    /// `auto`, or a positive number of metres.
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(DepthScale::Auto);
        }
        match s.parse::<f32>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(DepthScale::UpTo(v)),
            _ => Err(format!(
                "`{s}` is neither `auto` nor a positive number of metres (e.g. 10)"
            )),
        }
    }
}

/// Text height in pixels for a picture `width` pixels wide.
fn text_size(width: usize) -> u32 {
    (width / 48).clamp(14, 64) as u32
}

/// The height of a colour bar whose text is `t` pixels high: the colours, the ticks, the
/// caption and a gap below.
fn bar_height(t: u32) -> usize {
    (5.0 * f64::from(t)) as usize
}

/// `img` enlarged by the smallest whole factor that makes it at least [`READABLE_WIDTH`] wide
/// (each pixel repeated, nothing interpolated); unchanged if it already is.
pub fn readable(img: &Image) -> Image {
    let k = READABLE_WIDTH.div_ceil(img.width.max(1));
    if k <= 1 {
        return img.clone();
    }
    resize(img, k * img.height, k * img.width, Filter::Nearest)
}

/// The colour bar, `width` pixels wide: Turbo from `lo` (blue) to `hi` (red) with ticks in
/// metres, captioned `"{what} {lo}–{hi} m ({how})"` (to the centimetre).
pub fn colour_bar(width: usize, (lo, hi): (f32, f32), what: &str, how: &str) -> Image {
    let t = text_size(width);
    let caption = format!("{what} {lo:.2}–{hi:.2} m ({how})");
    let (lo, hi) = (f64::from(lo), f64::from(hi));
    let height = bar_height(t);
    render(width, height, |area| {
        let drawn = "drawing into a memory buffer with a registered font";
        let mut chart = ChartBuilder::on(area)
            .margin_left(2 * t)
            .margin_right(2 * t)
            .margin_top(t / 2)
            .margin_bottom(t / 2)
            .x_label_area_size(2.6 * f64::from(t))
            .build_cartesian_2d(lo..hi, 0.0..1.0)
            .expect(drawn);
        const STEPS: usize = 256;
        let part = |k: usize| lo + (hi - lo) * k as f64 / STEPS as f64;
        chart
            .draw_series((0..STEPS).map(|k| {
                let [r, g, b] = turbo((k as f32 + 0.5) / STEPS as f32).map(|c| (c * 255.0) as u8);
                Rectangle::new(
                    [(part(k), 0.0), (part(k + 1), 1.0)],
                    RGBColor(r, g, b).filled(),
                )
            }))
            .expect(drawn);
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_y_axis()
            .x_labels(6)
            .x_label_formatter(&|v| tick_label(*v))
            .x_desc(caption.as_str())
            .label_style((FONT, t))
            .axis_desc_style((FONT, t))
            .draw()
            .expect(drawn);
    })
}

/// A line of centred text, `width` pixels wide, bold if `bold`.
fn text_line(width: usize, text: &str, bold: bool) -> Image {
    let t = text_size(width) + if bold { 3 } else { 1 };
    let style = if bold {
        FontStyle::Bold
    } else {
        FontStyle::Normal
    };
    render(width, (1.6 * f64::from(t)) as usize, |area| {
        area.titled(text, (FONT, t).into_font().style(style))
            .expect("drawing text into a memory buffer");
    })
}

/// The pictures one under the other (all as wide as the first).
fn stack(parts: &[Image]) -> Image {
    let width = parts[0].width;
    let height = parts.iter().map(|p| p.height).sum();
    let mut out = Image::zeros(height, width, 3);
    let mut row = 0;
    for part in parts {
        assert_eq!(part.width, width, "stacked pictures have one width");
        out.paste(part, row, 0);
        row += part.height;
    }
    out
}

/// A depth map (metres; 0 or NaN black) in Turbo colours over `range`, at a [`readable`] size,
/// with its [`colour_bar`] below: the picture `pano predict` and `pano data preview` write.
pub fn depth_picture(depth: &Image, range: (f32, f32), how: &str) -> Image {
    let map = readable(&colorize(depth, range.0, range.1));
    let bar = colour_bar(map.width, range, "depth", how);
    stack(&[map, bar])
}

/// What a sample figure shows: one image of a batch, all at the network's size.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    /// RGB in `[0, 1]`.
    pub rgb: &'a Image,
    /// Ground-truth depth, metres.
    pub gt: &'a Image,
    /// Validity mask of the ground truth.
    pub mask: &'a Image,
    /// Predicted depth, metres.
    pub pred: &'a Image,
}

/// The sample figure: the title `title` (bold), then RGB, ground truth (black: no depth) and
/// prediction over the ground truth's [`DepthScale::Auto`] range with one colour bar for both,
/// then `|prediction − ground truth|` over valid pixels from 0 to its 98th percentile with its
/// own bar; all at a [`readable`] size.
pub fn sample_figure(title: &str, s: Sample<'_>) -> Image {
    let gt = masked(s.gt, s.mask);
    let (range, how) = DepthScale::Auto.range(&gt.data);
    let how = format!("ground truth's {how}");
    let error = Image::new(
        gt.height,
        gt.width,
        1,
        (s.gt.data.iter().zip(&s.pred.data).zip(&s.mask.data))
            .map(|((g, p), m)| {
                if mask_is_valid(*m) {
                    (p - g).abs()
                } else {
                    0.0
                }
            })
            .collect(),
    );
    let error_max = robust_range(&error.data).map_or(1.0, |r| r.1);
    let rgb = readable(s.rgb);
    let w = rgb.width;
    let map = |d: &Image, (lo, hi): (f32, f32)| readable(&colorize(d, lo, hi));
    stack(&[
        text_line(w, title, true),
        text_line(w, "RGB", false),
        rgb,
        text_line(w, "ground truth (black: no depth)", false),
        map(&gt, range),
        text_line(w, "prediction", false),
        map(s.pred, range),
        colour_bar(w, range, "depth", &how),
        text_line(w, "absolute error |prediction − ground truth|", false),
        map(&error, (0.0, error_max)),
        colour_bar(w, (0.0, error_max), "error", "0 to its 98th percentile"),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixel(img: &Image, row: usize, col: usize) -> [f32; 3] {
        let k = (row * img.width + col) * 3;
        [img.data[k], img.data[k + 1], img.data[k + 2]]
    }

    /// Within 0.05 per channel (the strip has 256 steps; Turbo's ends and middle differ by 0.5
    /// or more).
    fn near(a: [f32; 3], b: [f32; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 0.05)
    }

    #[test]
    fn scales_parse_and_give_their_ranges() {
        assert_eq!("auto".parse(), Ok(DepthScale::Auto));
        assert_eq!("6.5".parse(), Ok(DepthScale::UpTo(6.5)));
        for bad in ["0", "-2", "nan", "inf", "far"] {
            let err = bad.parse::<DepthScale>().unwrap_err();
            assert!(err.contains(bad) && err.contains("auto"), "{err}");
        }
        let depth: Vec<f32> = (1..=100).map(|v| v as f32 / 10.0).collect();
        assert_eq!(
            DepthScale::Auto.range(&depth),
            ((0.3, 9.8), "2nd–98th percentile".to_string())
        );
        assert_eq!(DepthScale::UpTo(4.0).range(&depth).0, (0.0, 4.0));
        assert_eq!(DepthScale::Auto.range(&[0.0; 4]).0, (0.0, MAX_DEPTH));
    }

    #[test]
    fn small_pictures_are_enlarged_by_a_whole_factor() {
        let img = Image::new(1, 2, 1, vec![1.0, 2.0]);
        let big = readable(&img);
        assert_eq!((big.height, big.width), (256, 512));
        assert_eq!((big.data[255], big.data[256]), (1.0, 2.0));
        assert_eq!(readable(&Image::zeros(2, 600, 1)).width, 600);
    }

    /// The bar runs from Turbo's blue end at the left to its red end at the right, and its
    /// caption and tick labels are dark text below the colours.
    #[test]
    fn colour_bar_runs_blue_to_red_with_text_below() {
        let bar = colour_bar(512, (1.0, 3.0), "depth", "fixed");
        assert_eq!(bar.width, 512);
        let t = text_size(512) as usize;
        // The colour strip: from margin_top to the label area.
        let row = t / 2 + 4;
        let first = (0..512).find(|&c| pixel(&bar, row, c) != [1.0; 3]).unwrap();
        let last = (0..512)
            .rev()
            .find(|&c| pixel(&bar, row, c) != [1.0; 3])
            .unwrap();
        // Each column shows Turbo at its place along the strip.
        let along = |c: usize| turbo((c - first) as f32 / (last - first) as f32);
        for c in [first + 1, (first + last) / 2, last - 1] {
            assert!(near(pixel(&bar, row, c), along(c)), "column {c}");
        }
        let (left, right) = (pixel(&bar, row, first + 1), pixel(&bar, row, last - 1));
        assert!(
            left[2] > left[0] && right[0] > right[2] + 0.3,
            "{left:?} {right:?}"
        );
        let dark_below = (row + 8..bar.height)
            .flat_map(|r| (0..512).map(move |c| (r, c)))
            .filter(|&(r, c)| pixel(&bar, r, c).iter().all(|&v| v < 0.3))
            .count();
        assert!(dark_below > 100, "no text under the bar: {dark_below}");
    }

    #[test]
    fn a_sample_figure_shows_four_panels_and_two_bars() {
        let (h, w) = (8, 16);
        let rgb = Image::new(h, w, 3, vec![0.5; 3 * h * w]);
        let gt = Image::new(h, w, 1, (0..h * w).map(|i| 1.0 + i as f32 / 32.0).collect());
        let mask = Image::new(h, w, 1, vec![1.0; h * w]);
        let pred = Image::new(h, w, 1, gt.data.iter().map(|g| g * 1.1).collect());
        let s = Sample {
            rgb: &rgb,
            gt: &gt,
            mask: &mask,
            pred: &pred,
        };
        let fig = sample_figure("test", s);
        assert_eq!(fig.width, READABLE_WIDTH);
        // Four 256-row panels, two bars, five text lines.
        let t = text_size(READABLE_WIDTH);
        let bars = 2 * bar_height(t);
        let lines = (1.6 * f64::from(t + 3)) as usize + 4 * (1.6 * f64::from(t + 1)) as usize;
        assert_eq!(fig.height, 4 * 256 + bars + lines);
        // The RGB panel's grey, right under the title and its label.
        let rgb_top = (1.6 * f64::from(t + 3)) as usize + (1.6 * f64::from(t + 1)) as usize;
        assert_eq!(pixel(&fig, rgb_top + 10, 100), [0.5; 3]);
    }
}
