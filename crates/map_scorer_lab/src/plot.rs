//! Small PNG charts drawn by the binary itself (the demo's figures), so that a fresh
//! machine needs neither Python nor a system font: a raster canvas, an 8x8 bitmap font
//! (font8x8, public domain), axes with ticks, lines, points, bars, and the `png` encoder.
//!
//! Pure: every function returns the PNG's bytes; the caller writes them.

use font8x8::legacy::BASIC_LEGACY;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// Colours used across the figures.
pub mod colour {
    use super::Rgb;
    /// Black.
    pub const BLACK: Rgb = [0, 0, 0];
    /// Grid and route grey.
    pub const GREY: Rgb = [190, 190, 190];
    /// Kept landmarks, our score.
    pub const GREEN: Rgb = [30, 150, 60];
    /// Discarded landmarks, thresholds.
    pub const RED: Rgb = [210, 40, 40];
    /// The baseline, bars.
    pub const BLUE: Rgb = [40, 90, 200];
    /// Random.
    pub const ORANGE: Rgb = [235, 140, 20];
    /// Extra series.
    pub const PURPLE: Rgb = [130, 60, 170];
    /// Extra series.
    pub const TEAL: Rgb = [20, 150, 150];
    /// Extra series.
    pub const BROWN: Rgb = [140, 90, 40];
    /// Palette for coefficient traces.
    pub const SERIES: [Rgb; 7] = [BLUE, RED, GREEN, ORANGE, PURPLE, TEAL, BROWN];
}

/// A white RGB raster.
#[derive(Debug, Clone)]
pub struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    /// A white canvas of `w` x `h` pixels.
    pub fn new(w: usize, h: usize) -> Canvas {
        Canvas {
            w,
            h,
            px: vec![255; w * h * 3],
        }
    }

    /// Sets one pixel (outside the canvas: nothing).
    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }

    /// The pixel at (x, y).
    pub fn get(&self, x: usize, y: usize) -> Rgb {
        let i = (y * self.w + x) * 3;
        [self.px[i], self.px[i + 1], self.px[i + 2]]
    }

    /// Fills the rectangle between two corners (inclusive).
    pub fn fill_rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb) {
        let (xa, xb) = (x0.min(x1).round() as i64, x0.max(x1).round() as i64);
        let (ya, yb) = (y0.min(y1).round() as i64, y0.max(y1).round() as i64);
        for y in ya..=yb {
            for x in xa..=xb {
                self.set(x, y, c);
            }
        }
    }

    /// A line `width` pixels wide; `dash` > 0 draws dashes of that many pixels.
    pub fn line(&mut self, from: (f64, f64), to: (f64, f64), c: Rgb, width: usize, dash: usize) {
        let ((x0, y0), (x1, y1)) = (from, to);
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().clamp(1.0, 1e5) as usize;
        let half = (width as i64 - 1) / 2;
        for i in 0..=steps {
            if dash > 0 && (i / dash) % 2 == 1 {
                continue;
            }
            let f = i as f64 / steps as f64;
            let (x, y) = (
                (x0 + f * (x1 - x0)).round() as i64,
                (y0 + f * (y1 - y0)).round() as i64,
            );
            for dy in -half..=(width as i64 - 1 - half) {
                for dx in -half..=(width as i64 - 1 - half) {
                    self.set(x + dx, y + dy, c);
                }
            }
        }
    }

    /// A filled disc.
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if (dx * dx + dy * dy) as f64 <= r * r {
                    self.set(cx.round() as i64 + dx, cy.round() as i64 + dy, c);
                }
            }
        }
    }

    /// Text with its top-left corner at (x, y), each font pixel `scale` pixels wide.
    pub fn text(&mut self, x: f64, y: f64, s: &str, c: Rgb, scale: usize) {
        let (x, y) = (x.round() as i64, y.round() as i64);
        for (k, ch) in s.chars().enumerate() {
            let code = ch as usize;
            let glyph = if code < 128 {
                BASIC_LEGACY[code]
            } else {
                BASIC_LEGACY[b'?' as usize]
            };
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                self.set(
                                    x + ((k * 8 + col) * scale + sx) as i64,
                                    y + (row * scale + sy) as i64,
                                    c,
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// Width in pixels of `s` at `scale`.
    pub fn text_width(s: &str, scale: usize) -> f64 {
        (s.chars().count() * 8 * scale) as f64
    }

    /// The PNG encoding.
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, self.w as u32, self.h as u32);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            // Writing into a Vec cannot fail for a well-sized buffer.
            let mut writer = encoder.write_header().expect("PNG header into memory");
            writer
                .write_image_data(&self.px)
                .expect("PNG data into memory");
        }
        out
    }
}

/// About `n` round tick values covering [lo, hi].
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label: short, without float noise.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// A plotting area on a canvas with data ranges.
#[derive(Debug, Clone, Copy)]
pub struct Axes {
    /// Pixel box: left, top, right, bottom.
    pub rect: [f64; 4],
    /// Data x range.
    pub x: [f64; 2],
    /// Data y range.
    pub y: [f64; 2],
}

impl Axes {
    /// Pixel x of data x.
    pub fn px(&self, x: f64) -> f64 {
        self.rect[0] + (x - self.x[0]) / (self.x[1] - self.x[0]) * (self.rect[2] - self.rect[0])
    }

    /// Pixel y of data y.
    pub fn py(&self, y: f64) -> f64 {
        self.rect[3] - (y - self.y[0]) / (self.y[1] - self.y[0]) * (self.rect[3] - self.rect[1])
    }

    /// Frame, ticks, tick labels, title and axis labels (the y label above the axis).
    pub fn draw(&self, c: &mut Canvas, title: &str, xlabel: &str, ylabel: &str) {
        let [l, t, r, b] = self.rect;
        for x in nice_ticks(self.x[0], self.x[1], 6) {
            let p = self.px(x);
            c.line((p, t), (p, b), [235, 235, 235], 1, 0);
            c.line((p, b), (p, b + 4.0), colour::BLACK, 1, 0);
            let s = tick_label(x);
            c.text(
                p - Canvas::text_width(&s, 1) / 2.0,
                b + 7.0,
                &s,
                colour::BLACK,
                1,
            );
        }
        for y in nice_ticks(self.y[0], self.y[1], 5) {
            let p = self.py(y);
            c.line((l, p), (r, p), [235, 235, 235], 1, 0);
            c.line((l - 4.0, p), (l, p), colour::BLACK, 1, 0);
            let s = tick_label(y);
            c.text(
                l - 7.0 - Canvas::text_width(&s, 1),
                p - 4.0,
                &s,
                colour::BLACK,
                1,
            );
        }
        c.line((l, t), (r, t), colour::BLACK, 1, 0);
        c.line((l, b), (r, b), colour::BLACK, 1, 0);
        c.line((l, t), (l, b), colour::BLACK, 1, 0);
        c.line((r, t), (r, b), colour::BLACK, 1, 0);
        let mid = 0.5 * (l + r);
        c.text(
            mid - Canvas::text_width(title, 2) / 2.0,
            t - 34.0,
            title,
            colour::BLACK,
            2,
        );
        c.text(
            mid - Canvas::text_width(xlabel, 1) / 2.0,
            b + 22.0,
            xlabel,
            colour::BLACK,
            1,
        );
        c.text(l - 40.0, t - 14.0, ylabel, colour::BLACK, 1);
    }

    /// A polyline of data points (non-finite points break it).
    pub fn polyline(
        &self,
        c: &mut Canvas,
        points: &[(f64, f64)],
        col: Rgb,
        width: usize,
        dash: usize,
    ) {
        for w in points.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            if [x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
                c.line(
                    (self.px(x0), self.py(y0)),
                    (self.px(x1), self.py(y1)),
                    col,
                    width,
                    dash,
                );
            }
        }
    }

    /// A vertical line at data x across the box.
    pub fn vline(&self, c: &mut Canvas, x: f64, col: Rgb, dash: usize) {
        let p = self.px(x);
        if p >= self.rect[0] && p <= self.rect[2] {
            c.line((p, self.rect[1]), (p, self.rect[3]), col, 2, dash);
        }
    }

    /// A horizontal line at data y across the box.
    pub fn hline(&self, c: &mut Canvas, y: f64, col: Rgb, dash: usize) {
        let p = self.py(y);
        if p >= self.rect[1] && p <= self.rect[3] {
            c.line((self.rect[0], p), (self.rect[2], p), col, 2, dash);
        }
    }
}

/// A range with a margin, never empty.
pub fn padded(values: impl Iterator<Item = f64>, margin: f64) -> [f64; 2] {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return [0.0, 1.0];
    }
    if hi - lo < 1e-12 {
        return [lo - 0.5, hi + 0.5];
    }
    let m = (hi - lo) * margin;
    [lo - m, hi + m]
}

/// A legend box in the top-right corner of `axes`: (label, colour, dashed).
pub fn legend(c: &mut Canvas, axes: &Axes, entries: &[(&str, Rgb, bool)]) {
    let width = entries
        .iter()
        .map(|(s, _, _)| Canvas::text_width(s, 1))
        .fold(0.0, f64::max)
        + 40.0;
    let (x0, y0) = (axes.rect[2] - width - 8.0, axes.rect[1] + 8.0);
    c.fill_rect(
        x0,
        y0,
        x0 + width,
        y0 + 14.0 * entries.len() as f64 + 6.0,
        [250, 250, 250],
    );
    for (i, (label, col, dashed)) in entries.iter().enumerate() {
        let y = y0 + 10.0 + 14.0 * i as f64;
        c.line(
            (x0 + 6.0, y),
            (x0 + 26.0, y),
            *col,
            2,
            if *dashed { 4 } else { 0 },
        );
        c.text(x0 + 32.0, y - 4.0, label, colour::BLACK, 1);
    }
}

/// A line series.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub colour: Rgb,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Dashed.
    pub dashed: bool,
}

/// A line chart with optional vertical and horizontal markers: (position, colour, label).
pub fn line_chart(
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
    vlines: &[(f64, Rgb, String)],
    hlines: &[(f64, Rgb, String)],
) -> Vec<u8> {
    let mut c = Canvas::new(900, 600);
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let ys = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .chain(hlines.iter().map(|h| h.0));
    let axes = Axes {
        rect: [90.0, 70.0, 870.0, 540.0],
        x: padded(xs.chain(vlines.iter().map(|v| v.0)), 0.02),
        y: padded(ys, 0.06),
    };
    axes.draw(&mut c, title, xlabel, ylabel);
    for (x, col, _) in vlines {
        axes.vline(&mut c, *x, *col, 6);
    }
    for (y, col, _) in hlines {
        axes.hline(&mut c, *y, *col, 6);
    }
    for s in series {
        axes.polyline(&mut c, &s.points, s.colour, 2, if s.dashed { 5 } else { 0 });
        for p in &s.points {
            if p.0.is_finite() && p.1.is_finite() && s.points.len() <= 60 {
                c.disc(axes.px(p.0), axes.py(p.1), 3.0, s.colour);
            }
        }
    }
    let mut entries: Vec<(&str, Rgb, bool)> = series
        .iter()
        .map(|s| (s.label.as_str(), s.colour, s.dashed))
        .collect();
    entries.extend(
        vlines
            .iter()
            .chain(hlines)
            .map(|(_, col, l)| (l.as_str(), *col, true)),
    );
    legend(&mut c, &axes, &entries);
    c.to_png()
}

/// Bin counts of `values` over `edges` (len = bins + 1); values outside are clamped in.
pub fn histogram(values: &[f64], bins: usize, range: [f64; 2]) -> Vec<usize> {
    let mut counts = vec![0usize; bins.max(1)];
    let width = (range[1] - range[0]) / bins.max(1) as f64;
    for v in values.iter().filter(|v| v.is_finite()) {
        let k = ((v - range[0]) / width).floor();
        let k = (k.max(0.0) as usize).min(counts.len() - 1);
        counts[k] += 1;
    }
    counts
}

/// Draws a histogram into `axes` (whose x range is the histogram's).
fn bars(c: &mut Canvas, axes: &Axes, counts: &[usize], col: Rgb) {
    let width = (axes.x[1] - axes.x[0]) / counts.len() as f64;
    for (k, &n) in counts.iter().enumerate() {
        if n == 0 {
            continue;
        }
        let x0 = axes.x[0] + k as f64 * width;
        c.fill_rect(
            axes.px(x0) + 1.0,
            axes.py(n as f64),
            axes.px(x0 + width) - 1.0,
            axes.py(0.0),
            col,
        );
    }
}

/// One histogram panel of a grid: title and values.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Title (the predictor and its unit).
    pub title: String,
    /// Values.
    pub values: Vec<f64>,
}

/// Histograms in a grid of `cols` columns (the paper's predictor figure).
pub fn histogram_grid(title: &str, panels: &[Panel], cols: usize) -> Vec<u8> {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let (pw, ph) = (380.0, 260.0);
    let mut c = Canvas::new(
        (cols as f64 * pw) as usize + 20,
        (rows as f64 * ph) as usize + 60,
    );
    c.text(
        (c.w as f64 - Canvas::text_width(title, 2)) / 2.0,
        12.0,
        title,
        colour::BLACK,
        2,
    );
    for (i, p) in panels.iter().enumerate() {
        let (gx, gy) = ((i % cols) as f64 * pw, (i / cols) as f64 * ph + 50.0);
        let range = padded(p.values.iter().copied(), 0.0);
        let counts = histogram(&p.values, 30, range);
        let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64;
        let axes = Axes {
            rect: [gx + 70.0, gy + 50.0, gx + pw - 20.0, gy + ph - 40.0],
            x: range,
            y: [0.0, top * 1.08],
        };
        bars(&mut c, &axes, &counts, colour::BLUE);
        axes_draw_small(&mut c, &axes, &p.title);
    }
    c.to_png()
}

/// Axes for a small panel: a title in the small font.
fn axes_draw_small(c: &mut Canvas, axes: &Axes, title: &str) {
    let [l, t, r, b] = axes.rect;
    for x in nice_ticks(axes.x[0], axes.x[1], 4) {
        let p = axes.px(x);
        c.line((p, b), (p, b + 3.0), colour::BLACK, 1, 0);
        let s = tick_label(x);
        c.text(
            p - Canvas::text_width(&s, 1) / 2.0,
            b + 6.0,
            &s,
            colour::BLACK,
            1,
        );
    }
    for y in nice_ticks(axes.y[0], axes.y[1], 4) {
        let p = axes.py(y);
        c.line((l - 3.0, p), (l, p), colour::BLACK, 1, 0);
        let s = tick_label(y);
        c.text(
            l - 6.0 - Canvas::text_width(&s, 1),
            p - 4.0,
            &s,
            colour::BLACK,
            1,
        );
    }
    c.line((l, t), (r, t), colour::BLACK, 1, 0);
    c.line((l, b), (r, b), colour::BLACK, 1, 0);
    c.line((l, t), (l, b), colour::BLACK, 1, 0);
    c.line((r, t), (r, b), colour::BLACK, 1, 0);
    c.text(
        0.5 * (l + r) - Canvas::text_width(title, 1) / 2.0,
        t - 16.0,
        title,
        colour::BLACK,
        1,
    );
}

/// A histogram of `values` with a density curve over it (scaled to counts) and vertical
/// markers: the predicted-score figure.
pub fn histogram_with_density(
    title: &str,
    xlabel: &str,
    values: &[f64],
    density: Option<(&[f64], &[f64])>,
    vlines: &[(f64, Rgb, String)],
) -> Vec<u8> {
    let mut c = Canvas::new(900, 600);
    let bins = 40;
    let xs = values
        .iter()
        .copied()
        .chain(density.iter().flat_map(|d| d.0.iter().copied()));
    let range = padded(xs, 0.0);
    let counts = histogram(values, bins, range);
    let width = (range[1] - range[0]) / bins as f64;
    let scale = values.iter().filter(|v| v.is_finite()).count() as f64 * width;
    let top_density = density
        .map(|d| d.1.iter().copied().fold(0.0, f64::max) * scale)
        .unwrap_or(0.0);
    let top = (counts.iter().copied().max().unwrap_or(1) as f64).max(top_density);
    let axes = Axes {
        rect: [90.0, 70.0, 870.0, 540.0],
        x: range,
        y: [0.0, top * 1.08],
    };
    axes.draw(&mut c, title, xlabel, "landmarks");
    bars(&mut c, &axes, &counts, [150, 175, 230]);
    let mut entries: Vec<(&str, Rgb, bool)> = vec![("histogram", [150, 175, 230], false)];
    if let Some((x, y)) = density {
        let points: Vec<(f64, f64)> = x.iter().zip(y).map(|(a, b)| (*a, b * scale)).collect();
        axes.polyline(&mut c, &points, colour::BLACK, 2, 0);
        entries.push(("kernel density (x N x bin)", colour::BLACK, false));
    }
    for (x, col, _) in vlines {
        axes.vline(&mut c, *x, *col, 6);
    }
    entries.extend(vlines.iter().map(|(_, col, l)| (l.as_str(), *col, true)));
    legend(&mut c, &axes, &entries);
    c.to_png()
}

/// A map: a polyline (the route) and coloured points, equal scale on both axes.
pub fn map_plot(
    title: &str,
    route: &[[f64; 2]],
    points: &[([f64; 2], Rgb)],
    entries: &[(&str, Rgb)],
) -> Vec<u8> {
    let mut c = Canvas::new(1100, 700);
    let xs = route
        .iter()
        .map(|p| p[0])
        .chain(points.iter().map(|p| p.0[0]));
    let ys = route
        .iter()
        .map(|p| p[1])
        .chain(points.iter().map(|p| p.0[1]));
    let (mut x, mut y) = (padded(xs, 0.04), padded(ys, 0.04));
    let rect = [80.0, 70.0, 1070.0, 650.0];
    // Equal scale: widen the narrower range.
    let (sx, sy) = (
        (x[1] - x[0]) / (rect[2] - rect[0]),
        (y[1] - y[0]) / (rect[3] - rect[1]),
    );
    if sx > sy {
        let grow = (sx * (rect[3] - rect[1]) - (y[1] - y[0])) / 2.0;
        y = [y[0] - grow, y[1] + grow];
    } else {
        let grow = (sy * (rect[2] - rect[0]) - (x[1] - x[0])) / 2.0;
        x = [x[0] - grow, x[1] + grow];
    }
    let axes = Axes { rect, x, y };
    axes.draw(&mut c, title, "x (m)", "y (m)");
    let mut closed: Vec<(f64, f64)> = route.iter().map(|p| (p[0], p[1])).collect();
    if let Some(first) = closed.first().copied() {
        closed.push(first);
    }
    axes.polyline(&mut c, &closed, colour::GREY, 5, 0);
    for (p, col) in points {
        c.disc(axes.px(p[0]), axes.py(p[1]), 3.5, *col);
    }
    let e: Vec<(&str, Rgb, bool)> = entries.iter().map(|(l, c)| (*l, *c, false)).collect();
    legend(&mut c, &axes, &e);
    c.to_png()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            nice_ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        let t = nice_ticks(-3.7, 12.2, 6);
        assert!(t.first().unwrap() >= &-3.7 && t.last().unwrap() <= &12.2);
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(3.0), "3");
    }

    #[test]
    fn drawing_lands_where_the_data_is_and_encodes_as_png() {
        let mut c = Canvas::new(100, 50);
        let axes = Axes {
            rect: [10.0, 10.0, 90.0, 40.0],
            x: [0.0, 1.0],
            y: [0.0, 1.0],
        };
        axes.polyline(&mut c, &[(0.0, 0.0), (1.0, 1.0)], colour::RED, 1, 0);
        assert_eq!(c.get(10, 40), colour::RED);
        assert_eq!(c.get(90, 10), colour::RED);
        assert_eq!(c.get(90, 40), [255, 255, 255]);
        c.text(0.0, 0.0, "A", colour::BLACK, 1);
        assert!((0..8).any(|x| (0..8).any(|y| c.get(x, y) == colour::BLACK)));
        let png = c.to_png();
        assert_eq!(&png[1..4], b"PNG");
        let png = line_chart(
            "t",
            "x",
            "y",
            &[Series {
                label: "s".into(),
                colour: colour::BLUE,
                points: vec![(0.0, 1.0), (1.0, 2.0)],
                dashed: false,
            }],
            &[(0.5, colour::RED, "v".into())],
            &[],
        );
        assert_eq!(&png[1..4], b"PNG");
        assert_eq!(
            histogram(&[0.0, 0.1, 0.9, 1.0, 5.0], 2, [0.0, 1.0]),
            vec![2, 3]
        );
    }
}
