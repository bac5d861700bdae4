//! Loss curves as PNG-ready images: a line chart with axes and numeric labels drawn with a tiny
//! built-in bitmap font, so no font files or plotting libraries are needed.

use pano_geometry::Image;

/// 3×5 glyphs for the characters axis labels need; each row is 3 bits, MSB left.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        'e' => [0, 7, 7, 4, 7],
        _ => [0; 5],
    }
}

struct Canvas {
    img: Image,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, rgb: [f32; 3]) {
        let (w, h) = (self.img.width as i64, self.img.height as i64);
        if (0..w).contains(&x) && (0..h).contains(&y) {
            let k = (y * w + x) as usize * 3;
            self.img.data[k..k + 3].copy_from_slice(&rgb);
        }
    }

    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), rgb: [f32; 3]) {
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            self.set(x.round() as i64, y.round() as i64, rgb);
        }
    }

    /// Text with its top-left corner at (x, y), glyphs scaled 2×.
    fn text(&mut self, x: i64, y: i64, s: &str, rgb: [f32; 3]) {
        for (i, c) in s.chars().enumerate() {
            for (row, bits) in glyph(c).iter().enumerate() {
                for col in 0..3 {
                    if bits >> (2 - col) & 1 == 1 {
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            self.set(
                                x + i as i64 * 8 + col * 2 + dx,
                                y + row as i64 * 2 + dy,
                                rgb,
                            );
                        }
                    }
                }
            }
        }
    }
}

fn label(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e6 {
        format!("{v:.0}")
    } else if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e4) {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}")
    }
}

/// A curve: its `(x, y)` points and its RGB colour.
pub type Series<'a> = (&'a [(f64, f64)], [f32; 3]);

/// Draw one or more series (`(x, y)` points, each with a colour) on shared axes, `width × height`
/// pixels, white background. The y-range covers all finite points; labels show both ends of
/// both axes.
pub fn line_chart(series: &[Series<'_>], width: usize, height: usize) -> Image {
    let mut c = Canvas {
        img: Image::new(height, width, 3, vec![1.0; width * height * 3]),
    };
    let pts = || {
        series
            .iter()
            .flat_map(|(s, _)| s.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts() {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if x0 > x1 {
        return c.img; // nothing to draw yet
    }
    if x1 == x0 {
        x1 = x0 + 1.0;
    }
    if y1 == y0 {
        y1 = y0 + 1.0;
    }
    let (left, right, top, bottom) = (70.0, width as f64 - 10.0, 10.0, height as f64 - 24.0);
    let px = |x: f64| left + (x - x0) / (x1 - x0) * (right - left);
    let py = |y: f64| bottom - (y - y0) / (y1 - y0) * (bottom - top);
    let axis = [0.2, 0.2, 0.2];
    c.line((left, top), (left, bottom), axis);
    c.line((left, bottom), (right, bottom), axis);
    c.text(2, top as i64, &label(y1), axis);
    c.text(2, bottom as i64 - 10, &label(y0), axis);
    c.text(left as i64, bottom as i64 + 6, &label(x0), axis);
    let xl = label(x1);
    c.text(
        right as i64 - 8 * xl.len() as i64,
        bottom as i64 + 6,
        &xl,
        axis,
    );
    for (s, rgb) in series {
        let finite: Vec<_> = s
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        for pair in finite.windows(2) {
            c.line(
                (px(pair[0].0), py(pair[0].1)),
                (px(pair[1].0), py(pair[1].1)),
                *rgb,
            );
        }
        if let [only] = finite.as_slice() {
            c.set(px(only.0) as i64, py(only.1) as i64, *rgb);
        }
    }
    c.img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_falling_curve_is_drawn_from_top_left_to_bottom_right() {
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|i| (i as f64, 1.0 / (1.0 + i as f64)))
            .collect();
        let red = [1.0, 0.0, 0.0];
        let img = line_chart(&[(&pts, red)], 200, 120);
        let is_red = |x: usize, y: usize| img.data[(y * 200 + x) * 3..][..3] == red;
        // First point at the top of the plot area, last at the bottom.
        assert!(is_red(70, 10), "start of the curve");
        assert!(is_red(190, 96), "end of the curve");
        assert!(!is_red(190, 10), "no curve in the top-right corner");
    }

    #[test]
    fn empty_series_give_a_blank_image() {
        let img = line_chart(&[(&[], [0.0; 3])], 40, 30);
        assert!(img.data.iter().all(|&v| v == 1.0));
    }
}
