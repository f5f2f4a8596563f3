//! PNG plots for the benches (and, later, the hat scene's pictures): line and scatter plots with axes,
//! tick labels, axis labels, a legend, linear or log₁₀ scales, and a marked Pareto front.
//!
//! ```ignore
//! let series = [plot::Series::points("J = 4", vec![(0.1, 3e-3), (0.4, 1e-3)])];
//! plot::scatter_pareto(Path::new("out/thk2d.png"), "THK: error against cost", "cost", "error", &series)?;
//! ```
//!
//! `plotters` rasterises (bitmap backend into an RGB buffer; text through `ab_glyph` with the embedded
//! DejaVu Sans Mono, `atp/src/fonts/`, so no system font is needed), the `png` crate encodes. On a log
//! axis the values are plotted as log₁₀ and the ticks labelled with the values; points with a value ≤ 0
//! or not finite on a log axis (or not finite on a linear one) are left out of the picture.

// The line plots, linear scales and colours are API for the other benches and the hat scene (issue 14);
// `atp bench thk2d` uses the scatter plot only so far.
#![allow(dead_code)]

use plotters::prelude::*;
use std::path::Path;

/// DejaVu Sans Mono (Bitstream Vera licence, free to embed and redistribute; `atp/src/fonts/LICENSE`).
const FONT: &[u8] = include_bytes!("fonts/DejaVuSansMono.ttf");
/// The family name the font is registered under.
const FAMILY: &str = "sans-serif";

/// Width and height of every picture, pixels.
pub const SIZE: (u32, u32) = (960, 640);

/// One named set of points (x, y), drawn as markers, joined by a line when `line`.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// The points, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Join the points by a line (a line plot) as well as marking them.
    pub line: bool,
}

impl Series {
    /// Markers only (a scatter plot).
    pub fn points(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            line: false,
        }
    }
    /// Markers joined by a line.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            line: true,
        }
    }
}

/// An axis scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Linear.
    Linear,
    /// log₁₀.
    Log,
}

/// What a picture shows besides its series.
#[derive(Debug, Clone)]
pub struct Figure<'a> {
    /// Caption above the plot.
    pub title: &'a str,
    /// Axis labels.
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Axis scales.
    pub x_scale: Scale,
    pub y_scale: Scale,
    /// Mark the Pareto front of all the series' points (both coordinates minimised).
    pub pareto: bool,
}

/// The points of `points` not dominated by another (no other point is ≤ in both coordinates and < in
/// one): the best trade-offs when both coordinates are costs. Sorted by x; NaNs are left out.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| !x.is_nan() && !y.is_nan())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = vec![];
    for q in p {
        if front.last().map_or(true, |l| q.1 < l.1) {
            front.push(q);
        }
    }
    front
}

/// Scatter plot on log–log axes with the Pareto front (lower left) marked: error against cost.
pub fn scatter_pareto(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), String> {
    let fig = Figure {
        title,
        x_label,
        y_label,
        x_scale: Scale::Log,
        y_scale: Scale::Log,
        pareto: true,
    };
    write(path, &fig, series)
}

/// Line plot (markers joined) with the scales given.
pub fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    (x_scale, y_scale): (Scale, Scale),
    series: &[Series],
) -> Result<(), String> {
    let series: Vec<Series> = series
        .iter()
        .map(|s| Series {
            line: true,
            ..s.clone()
        })
        .collect();
    let fig = Figure {
        title,
        x_label,
        y_label,
        x_scale,
        y_scale,
        pareto: false,
    };
    write(path, &fig, &series)
}

/// The picture of `fig` and `series` as a PNG file at `path`.
pub fn write(path: &Path, fig: &Figure, series: &[Series]) -> Result<(), String> {
    let rgb = render(fig, series)?;
    write_png(path, SIZE, &rgb)
}

fn fonts() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    ok.then_some(())
        .ok_or_else(|| "the embedded plot font does not parse".to_string())
}

/// A value as plotted on an axis of this scale (None: not drawable).
fn to_axis(v: f64, s: Scale) -> Option<f64> {
    match s {
        Scale::Linear => v.is_finite().then_some(v),
        Scale::Log => (v.is_finite() && v > 0.0).then(|| v.log10()),
    }
}

/// A tick label: the axis value, or 10^value on a log axis.
fn tick(v: f64, s: Scale) -> String {
    let v = match s {
        Scale::Linear => v,
        Scale::Log => 10f64.powf(v),
    };
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        let t = format!("{v:.1e}");
        t.replace(".0e", "e")
    } else {
        let t = format!("{v:.3}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Data range of one axis, padded by 5 % (a unit wide around a single value).
fn range(vals: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
    lo - pad..hi + pad
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The colour of series k (for tests and callers that draw their own legend).
pub fn colour(k: usize) -> (u8, u8, u8) {
    let c = PALETTE[k % PALETTE.len()];
    (c.0, c.1, c.2)
}

/// The picture as RGB bytes, `SIZE.0 × SIZE.1 × 3`, row by row from the top.
pub fn render(fig: &Figure, series: &[Series]) -> Result<Vec<u8>, String> {
    fonts()?;
    let e = |e: &dyn std::fmt::Display| format!("plot {:?}: {e}", fig.title);
    let (w, h) = SIZE;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let data: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .filter_map(|&(x, y)| Some((to_axis(x, fig.x_scale)?, to_axis(y, fig.y_scale)?)))
                .collect()
        })
        .collect();
    let all: Vec<(f64, f64)> = data.iter().flatten().copied().collect();
    let xr = range(all.iter().map(|p| p.0));
    let yr = range(all.iter().map(|p| p.1));
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(fig.title, (FAMILY, 22))
            .margin(16)
            .x_label_area_size(56)
            .y_label_area_size(84)
            .build_cartesian_2d(xr, yr)
            .map_err(|x| e(&x))?;
        let (xs, ys) = (fig.x_scale, fig.y_scale);
        let fx = move |v: &f64| tick(*v, xs);
        let fy = move |v: &f64| tick(*v, ys);
        let scale_note = |l: &str, s: Scale| match s {
            Scale::Linear => l.to_string(),
            Scale::Log => format!("{l} (log scale)"),
        };
        chart
            .configure_mesh()
            .x_desc(scale_note(fig.x_label, xs))
            .y_desc(scale_note(fig.y_label, ys))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|x| e(&x))?;
        for (k, (s, pts)) in series.iter().zip(&data).enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            if s.line {
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(|x| e(&x))?;
            }
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 5, c.filled())))
                .map_err(|x| e(&x))?
                .label(s.name.as_str())
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
        }
        if fig.pareto && !all.is_empty() {
            let front = pareto_front(&all);
            chart
                .draw_series(LineSeries::new(front.clone(), BLACK.stroke_width(1)))
                .map_err(|x| e(&x))?;
            chart
                .draw_series(
                    front
                        .iter()
                        .map(|&p| Circle::new(p, 9, BLACK.stroke_width(2))),
                )
                .map_err(|x| e(&x))?
                .label("Pareto front")
                .legend(|(x, y)| Circle::new((x + 10, y), 7, BLACK.stroke_width(2)));
        }
        if !series.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FAMILY, 14))
                .draw()
                .map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))?;
    }
    Ok(buf)
}

/// The colour of `t` in [0, 1] on viridis (linear between 9 of its samples; below 0 and above 1
/// clamped): dark blue for low values, yellow for high.
pub fn viridis(t: f64) -> (u8, u8, u8) {
    const V: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (V.len() - 1) as f64;
    let i = (x.floor() as usize).min(V.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (V[i], V[i + 1]);
    (mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A field over points as a PNG at `path`: each point (x, y) a disc coloured by its value on
/// [`viridis`] (from the smallest to the largest finite value; higher values drawn on top), the axes
/// at equal scale (1 unit of x = 1 unit of y on the picture), a colour bar labelled `value_label` on
/// the right. Points or values that are not finite are left out. The particles of a specimen coloured
/// by plastic strain or temperature (the hat's pictures at onset).
pub fn field_map(
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    points: &[(f64, f64)],
    values: &[f64],
    value_label: &str,
) -> Result<(), String> {
    fonts()?;
    let e = |e: &dyn std::fmt::Display| format!("plot {title:?}: {e}");
    if points.len() != values.len() {
        return Err(e(&format!(
            "{} points, {} values",
            points.len(),
            values.len()
        )));
    }
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite() && values[i].is_finite())
        .collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let (vmin, vmax) = order
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
            (lo.min(values[i]), hi.max(values[i]))
        });
    let (vmin, vmax) = if !vmin.is_finite() {
        (0.0, 1.0)
    } else if vmax > vmin {
        (vmin, vmax)
    } else {
        (vmin - 0.5, vmin + 0.5)
    };
    let (w, h) = SIZE;
    let bar_w = 150u32;
    // The plotting area inside the axes, about: the chart's margins and label areas taken off.
    let (pw, ph) = (
        (w - bar_w - 16 * 2 - 84) as f64,
        (h - 16 * 2 - 56 - 30) as f64,
    );
    let mut xr = range(order.iter().map(|&i| points[i].0));
    let mut yr = range(order.iter().map(|&i| points[i].1));
    // Equal scale: widen the narrower range about its centre to the picture's aspect.
    let (dx, dy) = (xr.end - xr.start, yr.end - yr.start);
    if dx / dy < pw / ph {
        let c = 0.5 * (xr.start + xr.end);
        let half = 0.5 * dy * pw / ph;
        xr = c - half..c + half;
    } else {
        let c = 0.5 * (yr.start + yr.end);
        let half = 0.5 * dx * ph / pw;
        yr = c - half..c + half;
    }
    // Disc radius: half the mean spacing of the points on the picture (at least 2 pixels).
    let area_px = pw * ph * (dx * dy) / ((xr.end - xr.start) * (yr.end - yr.start));
    let r = (0.5 * (area_px / order.len().max(1) as f64).sqrt()).clamp(2.0, 12.0) as i32;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let (left, right) = root.split_horizontally(w - bar_w);
        let mut chart = ChartBuilder::on(&left)
            .caption(title, (FAMILY, 22))
            .margin(16)
            .x_label_area_size(56)
            .y_label_area_size(84)
            .build_cartesian_2d(xr, yr)
            .map_err(|x| e(&x))?;
        let f = |v: &f64| tick(*v, Scale::Linear);
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&f)
            .y_label_formatter(&f)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .disable_mesh()
            .draw()
            .map_err(|x| e(&x))?;
        chart
            .draw_series(order.iter().map(|&i| {
                let c = viridis((values[i] - vmin) / (vmax - vmin));
                Circle::new(points[i], r, RGBColor(c.0, c.1, c.2).filled())
            }))
            .map_err(|x| e(&x))?;
        let mut bar = ChartBuilder::on(&right)
            .margin_top(16 + 30)
            .margin_bottom(16 + 56)
            .margin_right(70)
            .y_label_area_size(0)
            .right_y_label_area_size(60)
            .build_cartesian_2d(0.0..1.0, vmin..vmax)
            .map_err(|x| e(&x))?;
        bar.configure_mesh()
            .disable_x_axis()
            .disable_mesh()
            .y_desc(value_label)
            .y_label_formatter(&f)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .draw()
            .map_err(|x| e(&x))?;
        let n = 128;
        bar.draw_series((0..n).map(|k| {
            let (a, b) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
            let c = viridis(0.5 * (a + b));
            Rectangle::new(
                [
                    (0.0, vmin + a * (vmax - vmin)),
                    (1.0, vmin + b * (vmax - vmin)),
                ],
                RGBColor(c.0, c.1, c.2).filled(),
            )
        }))
        .map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))?;
    }
    write_png(path, SIZE, &buf)
}

/// RGB bytes (8 bits per channel, rows from the top) as a PNG file.
pub fn write_png(path: &Path, (w, h): (u32, u32), rgb: &[u8]) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| format!("{}: {x}", path.display());
    if rgb.len() != (w * h * 3) as usize {
        return Err(e(&format!("{} bytes for {w} × {h} RGB", rgb.len())));
    }
    let file = std::fs::File::create(path).map_err(|x| e(&x))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().map_err(|x| e(&x))?;
    wr.write_image_data(rgb).map_err(|x| e(&x))?;
    wr.finish().map_err(|x| e(&x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pareto_front_keeps_the_undominated_points() {
        let p = [
            (1.0, 5.0),
            (2.0, 3.0),
            (3.0, 4.0), // dominated by (2, 3)
            (4.0, 1.0),
            (4.0, 2.0), // dominated by (4, 1)
            (0.5, 9.0),
            (5.0, 1.0), // dominated by (4, 1)
            (f64::NAN, 0.0),
        ];
        assert_eq!(
            pareto_front(&p),
            vec![(0.5, 9.0), (1.0, 5.0), (2.0, 3.0), (4.0, 1.0)]
        );
        assert!(pareto_front(&[]).is_empty());
    }

    #[test]
    fn ticks_label_the_values() {
        assert_eq!(tick(-2.0, Scale::Log), "0.01");
        assert_eq!(tick(-4.0, Scale::Log), "1e-4");
        assert_eq!(tick(0.5, Scale::Log), "3.162");
        assert_eq!(tick(2.5, Scale::Linear), "2.5");
        assert_eq!(tick(12345.0, Scale::Linear), "1.2e4");
        assert_eq!(tick(0.0, Scale::Linear), "0");
    }

    /// Decodes a PNG (the `png` crate) into (width, height, RGB bytes).
    fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
        let bytes = std::fs::read(path).expect("the PNG");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR", "the first chunk is IHDR");
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = dec.read_info().expect("a PNG header");
        let mut out = vec![0; r.output_buffer_size().expect("a size")];
        let info = r.next_frame(&mut out).expect("the image data");
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        out.truncate(info.buffer_size());
        (info.width, info.height, out)
    }

    fn count(rgb: &[u8], c: (u8, u8, u8)) -> usize {
        rgb.chunks_exact(3)
            .filter(|p| (p[0], p[1], p[2]) == c)
            .count()
    }

    #[test]
    fn a_scatter_plot_with_its_pareto_front_is_a_png_with_axes_text_and_markers() {
        let dir = std::env::temp_dir().join(format!("atp-plot-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a temporary directory");
        let path = dir.join("pareto.png");
        let series = [
            Series::points("J = 4", vec![(0.1, 3e-3), (0.2, 1e-3), (0.4, 8e-4)]),
            Series::points("J = 8", vec![(0.3, 2e-3), (0.6, 2e-4), (1.2, 1e-4)]),
            // Left out on log axes: not positive.
            Series::points("bad", vec![(0.0, 1.0), (1.0, -1.0)]),
        ];
        scatter_pareto(
            &path,
            "THK boundary: error against cost",
            "THK cost / force cost",
            "spurious energy fraction",
            &series,
        )
        .expect("the plot");
        let (w, h, rgb) = decode(&path);
        assert_eq!((w, h), SIZE);
        let white = count(&rgb, (255, 255, 255));
        let n = (w * h) as usize;
        assert!(white < n, "blank picture");
        assert!(white > n / 2, "mostly background: {white} of {n} white");
        // Both series' markers are drawn in their colours, the front and the text in black (or grey
        // anti-aliased text), somewhere left of the right margin.
        for k in 0..2 {
            let c = colour(k);
            assert!(
                count(&rgb, c) > 100,
                "series {k}: {} pixels",
                count(&rgb, c)
            );
        }
        assert!(count(&rgb, (0, 0, 0)) > 500, "axes, front and text");
        // The y-axis label area holds text (dark pixels in the left 80 columns, away from the axis).
        let dark_left = (0..h as usize)
            .flat_map(|y| (0..60).map(move |x| (y * w as usize + x) * 3))
            .filter(|&i| rgb[i] < 128 && rgb[i + 1] < 128 && rgb[i + 2] < 128)
            .count();
        assert!(dark_left > 50, "no tick labels or axis label: {dark_left}");
        // A line plot on linear axes, an empty plot.
        let path2 = dir.join("lines.png");
        lines(
            &path2,
            "energy",
            "t",
            "E",
            (Scale::Linear, Scale::Linear),
            &[Series::points(
                "E",
                vec![(0.0, 1.0), (1.0, 2.0), (2.0, 1.5)],
            )],
        )
        .expect("the line plot");
        let (_, _, rgb2) = decode(&path2);
        assert!(count(&rgb2, colour(0)) > 300, "the line");
        let path3 = dir.join("empty.png");
        scatter_pareto(&path3, "nothing", "x", "y", &[]).expect("an empty plot");
        assert_eq!(decode(&path3).0, SIZE.0);
        if std::env::var_os("ATP_KEEP_PLOT").is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    #[test]
    fn a_field_map_colours_each_point_by_its_value_with_a_colour_bar() {
        assert_eq!(viridis(0.0), (68, 1, 84));
        assert_eq!(viridis(1.0), (253, 231, 37));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        let dir = std::env::temp_dir().join(format!("atp-plot-map-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a temporary directory");
        let path = dir.join("map.png");
        // Two clusters far apart in value: the low one at the left, the high one at the right.
        let mut pts = vec![];
        let mut vals = vec![];
        for i in 0..20 {
            for j in 0..10 {
                pts.push((i as f64 * 1e-4, j as f64 * 1e-4));
                vals.push(if i < 10 { 0.0 } else { 2.0 });
            }
        }
        pts.push((f64::NAN, 0.0));
        vals.push(1.0);
        field_map(&path, "ε_p", ("x (m)", "y (m)"), &pts, &vals, "ε_p").expect("the map");
        let (w, h, rgb) = decode(&path);
        assert_eq!((w, h), SIZE);
        let (lo, hi) = (viridis(0.0), viridis(1.0));
        let px = |x: usize, y: usize| {
            let i = (y * w as usize + x) * 3;
            (rgb[i], rgb[i + 1], rgb[i + 2])
        };
        let row = h as usize / 2;
        let plot_w = (w - 150) as usize;
        let lo_x: Vec<usize> = (0..plot_w).filter(|&x| px(x, row) == lo).collect();
        let hi_x: Vec<usize> = (0..plot_w).filter(|&x| px(x, row) == hi).collect();
        assert!(
            lo_x.len() > 50 && hi_x.len() > 50,
            "{} {}",
            lo_x.len(),
            hi_x.len()
        );
        // The low cluster left of the high one, and (equal scale) about as wide.
        assert!(lo_x.last() < hi_x.first(), "{lo_x:?} {hi_x:?}");
        let ratio = lo_x.len() as f64 / hi_x.len() as f64;
        assert!((0.8..1.25).contains(&ratio), "{ratio}");
        // The colour bar: both ends of the map in the right strip.
        let strip: Vec<(u8, u8, u8)> = (0..h as usize)
            .flat_map(|y| (plot_w..w as usize).map(move |x| (x, y)))
            .map(|(x, y)| px(x, y))
            .collect();
        assert!(strip.iter().any(|c| *c == viridis(0.5 / 128.0)));
        assert!(strip.iter().any(|c| *c == viridis(127.5 / 128.0)));
        assert!(field_map(&path, "bad", ("x", "y"), &pts, &vals[1..], "v").is_err());
        if std::env::var_os("ATP_KEEP_PLOT").is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}
