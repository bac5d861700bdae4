//! The training figure of a run (`training.png`): a title, the training loss per step (and its
//! epoch means) on top, the validation AbsRel after each epoch below, both against the training
//! step. Drawn with [`pano_data::picture::render`] (plotters' in-memory bitmap backend and an
//! embedded DejaVu Sans, so no system font or library is needed).

use std::ops::Range;

use pano_data::picture::{Area, FONT, render, tick_label};
use pano_geometry::Image;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// What [`training_figure`] draws.
#[derive(Clone, Copy, Debug)]
pub struct TrainingCurves<'a> {
    /// `(step, loss)` of every training step.
    pub step_loss: &'a [(f64, f64)],
    /// `(last step of the epoch, mean loss of the epoch)`.
    pub epoch_loss: &'a [(f64, f64)],
    /// `(step, validation AbsRel)`, step 0 being the validation before training.
    pub abs_rel: &'a [(f64, f64)],
    /// `(step, BerHu of the labelled samples)` and `(step, pseudo-label loss)` of each step of a
    /// run with pseudo-labels (`pano_train::distill`); empty otherwise.
    pub parts: [&'a [(f64, f64)]; 2],
}

/// The finite points, and for a log axis the positive ones.
fn usable(points: &[(f64, f64)], log: bool) -> Vec<(f64, f64)> {
    points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log || *y > 0.0))
        .collect()
}

/// Whether values span at least a decade, so a log axis shows them better than a linear one.
fn spans_decades(values: impl Iterator<Item = f64>) -> bool {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    hi >= 10.0 * lo
}

/// `lo..hi` of the values with a margin (8% of the span, or on a log axis a factor 1.3), never
/// empty; a linear range of non-negative values starts at 0 or above.
fn value_range(values: impl Iterator<Item = f64>, log: bool) -> Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        return if log { 0.1..1.0 } else { 0.0..1.0 };
    }
    if log {
        lo / 1.3..hi * 1.3
    } else {
        let pad = ((hi - lo) * 0.08).max(hi.abs() * 0.02).max(1e-6);
        (lo - pad).max(if lo >= 0.0 { 0.0 } else { f64::MIN })..hi + pad
    }
}

/// One line (thin) or marked (points with a line) series of a panel.
struct Series<'a> {
    label: &'a str,
    points: Vec<(f64, f64)>,
    colour: RGBColor,
    marked: bool,
}

fn panel<Y>(area: &Area<'_>, x: Range<f64>, y: Y, y_desc: &str, series: &[Series<'_>])
where
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let drawn = "drawing into a memory buffer with a registered font";
    let mut chart = ChartBuilder::on(area)
        .margin_left(12)
        .margin_right(24)
        .margin_top(8)
        .margin_bottom(4)
        .x_label_area_size(52)
        .y_label_area_size(84)
        .build_cartesian_2d::<Range<f64>, Y>(x, y)
        .expect(drawn);
    chart
        .configure_mesh()
        .x_desc("training step")
        .y_desc(y_desc)
        .label_style((FONT, 17))
        .axis_desc_style((FONT, 19))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .x_labels(8)
        .x_label_formatter(&|step| format!("{step:.0}"))
        .y_labels(6)
        .y_label_formatter(&|v| tick_label(*v))
        .draw()
        .expect(drawn);
    for s in series {
        let colour = s.colour;
        let width = if s.marked { 3 } else { 1 };
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                colour.stroke_width(width),
            ))
            .expect(drawn)
            .label(s.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
            });
        if s.marked {
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 5, colour.filled())))
                .expect(drawn);
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 17))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .draw()
        .expect(drawn);
}

/// Ticks 1, 2, 5 × 10^k inside `range` (positive).
fn log_ticks(range: &Range<f64>) -> Vec<f64> {
    let mut ticks = Vec::new();
    let mut decade = 10f64.powf(range.start.log10().floor());
    while decade <= range.end {
        for m in [1.0, 2.0, 5.0] {
            let v = m * decade;
            if range.contains(&v) {
                ticks.push(v);
            }
        }
        decade *= 10.0;
    }
    ticks
}

/// A panel of `series` with a log value axis when the values span a decade or more (the
/// points a log axis cannot show, ≤ 0, are left out), else a linear one.
fn axes_and_panel(area: &Area<'_>, x: Range<f64>, y_desc: &str, series: &[Series<'_>]) {
    let log = spans_decades(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let series: Vec<Series<'_>> = series
        .iter()
        .map(|s| Series {
            label: s.label,
            points: usable(&s.points, log),
            colour: s.colour,
            marked: s.marked,
        })
        .collect();
    let values = || series.iter().flat_map(|s| s.points.iter().map(|p| p.1));
    let range = value_range(values(), log);
    if log {
        let ticks = log_ticks(&range);
        panel(
            area,
            x,
            range.log_scale().with_key_points(ticks),
            y_desc,
            &series,
        );
    } else {
        let y: RangedCoordf64 = range.into();
        panel(area, x, y, y_desc, &series);
    }
}

/// The training figure, `width × height` pixels, RGB in `[0, 1]`. The loss panel has a log axis
/// when the losses span a decade or more.
pub fn training_figure(
    title: &str,
    curves: TrainingCurves<'_>,
    width: usize,
    height: usize,
) -> Image {
    render(width, height, |root| {
        let root = root
            .titled(title, (FONT, 26).into_font().style(FontStyle::Bold))
            .expect("drawing the title");
        let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 as f64 * 0.55);
        let x_max = curves
            .step_loss
            .iter()
            .chain(curves.abs_rel)
            .map(|p| p.0)
            .fold(1.0f64, f64::max);
        let x = 0.0..x_max;
        let mut loss = vec![
            Series {
                label: "each step",
                points: curves.step_loss.to_vec(),
                colour: RGBColor(240, 150, 130),
                marked: false,
            },
            Series {
                label: "epoch mean",
                points: curves.epoch_loss.to_vec(),
                colour: RGBColor(190, 30, 20),
                marked: true,
            },
        ];
        let [labelled, pseudo] = curves.parts;
        let name = if pseudo.is_empty() {
            "training loss (BerHu)"
        } else {
            loss.push(Series {
                label: "labelled part (BerHu)",
                points: labelled.to_vec(),
                colour: RGBColor(40, 150, 60),
                marked: false,
            });
            loss.push(Series {
                label: "pseudo-label part (SSI, unweighted)",
                points: pseudo.to_vec(),
                colour: RGBColor(150, 60, 180),
                marked: false,
            });
            "training loss (BerHu + weight · SSI)"
        };
        axes_and_panel(&top, x.clone(), name, &loss);
        let abs_rel = [Series {
            label: "validation AbsRel (at step 0: before training)",
            points: curves.abs_rel.to_vec(),
            colour: RGBColor(30, 80, 200),
            marked: true,
        }];
        axes_and_panel(&bottom, x, "validation AbsRel", &abs_rel);
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 800;
    const H: usize = 500;

    fn is(img: &Image, x: usize, y: usize, rgb: [u8; 3]) -> bool {
        let k = (y * img.width + x) * 3;
        (0..3).all(|c| (img.data[k + c] * 255.0).round() as u8 == rgb[c])
    }

    fn rows_with(img: &Image, rgb: [u8; 3]) -> Vec<usize> {
        (0..img.height)
            .filter(|&y| (0..img.width).any(|x| is(img, x, y, rgb)))
            .collect()
    }

    #[test]
    fn log_ticks_are_1_2_5_and_labels_are_short() {
        assert_eq!(log_ticks(&(0.25..9.0)), [0.5, 1.0, 2.0, 5.0]);
        assert_eq!(log_ticks(&(0.04..0.3)), [0.05, 0.1, 0.2]);
        let labels: Vec<String> = [0.5, 1.0, 0.05, 20.0, 0.125].map(tick_label).to_vec();
        assert_eq!(labels, ["0.5", "1", "0.05", "20", "0.125"]);
    }

    #[test]
    fn decades_choose_the_log_axis() {
        assert!(spans_decades([0.5, 0.04].into_iter()));
        assert!(!spans_decades([0.5, 0.06, f64::NAN, 0.0].into_iter()));
        assert!(!spans_decades(std::iter::empty()));
    }

    #[test]
    fn loss_on_top_abs_rel_below_title_above_both() {
        let steps: Vec<(f64, f64)> = (1..=100).map(|i| (i as f64, 2.0 / i as f64)).collect();
        let epochs: Vec<(f64, f64)> = (1..=4).map(|e| (25.0 * e as f64, 0.5 / e as f64)).collect();
        let abs_rel: Vec<(f64, f64)> = (0..=4)
            .map(|e| (25.0 * e as f64, 1.0 - 0.2 * e as f64))
            .collect();
        let curves = TrainingCurves {
            step_loss: &steps,
            epoch_loss: &epochs,
            abs_rel: &abs_rel,
            parts: [&[], &[]],
        };
        let img = training_figure("run test", curves, W, H);
        let red = rows_with(&img, [190, 30, 20]);
        let blue = rows_with(&img, [30, 80, 200]);
        let split = (H as f64 * 0.55) as usize;
        assert!(!red.is_empty() && !blue.is_empty());
        assert!(
            red.iter().all(|&y| y < split + 40),
            "loss below the split: {red:?}"
        );
        assert!(
            blue.iter().all(|&y| y > split - 40),
            "AbsRel above the split: {blue:?}"
        );
        // The title's text is dark, in the top 40 rows, and centred.
        let dark = |y: usize| (0..W).filter(|&x| img.data[(y * W + x) * 3] < 0.3).count();
        assert!((0..40).map(dark).sum::<usize>() > 50, "no title");
        // The AbsRel falls: its first marker (step 0) is higher than its last (step 100).
        let cols = |x0: usize, x1: usize| -> Vec<usize> {
            (split..H)
                .filter(|&y| (x0..x1).any(|x| is(&img, x, y, [30, 80, 200])))
                .collect()
        };
        let left = cols(0, W / 3);
        let right = cols(2 * W / 3, W);
        assert!(left.iter().min() < right.iter().min(), "{left:?} {right:?}");
    }

    #[test]
    fn empty_runs_draw_axes_without_panicking() {
        let curves = TrainingCurves {
            step_loss: &[],
            epoch_loss: &[],
            abs_rel: &[(0.0, 0.9)],
            parts: [&[], &[]],
        };
        let img = training_figure("empty", curves, 400, 300);
        assert_eq!((img.width, img.height), (400, 300));
    }
}
