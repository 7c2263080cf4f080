//! PNG charts with axes, labels and legends (plotters on a bitmap, text
//! drawn with DejaVu Sans from the system's fonts-dejavu-core, or the TTF
//! named by `LAGVAE_FONT`).
use crate::error::{Error, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Where the font is looked for when `LAGVAE_FONT` is not set.
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A polyline through the points in order.
    Line,
    /// A thin, lighter line (a reference: truth, goal, identity).
    Reference,
    /// Dots.
    Points,
}

/// One named series of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub mark: Mark,
}

impl Series {
    /// A line series.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            mark: Mark::Line,
        }
    }

    /// A reference line.
    pub fn reference(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            mark: Mark::Reference,
        }
    }

    /// A scatter series.
    pub fn points(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            mark: Mark::Points,
        }
    }
}

/// A chart: title, axis labels, series, and whether y is logarithmic.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Caption.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// The data.
    pub series: Vec<Series>,
    /// Log-scaled y axis (values <= 0 are dropped).
    pub log_y: bool,
}

fn font() -> Result<()> {
    static LOADED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let path = std::env::var("LAGVAE_FONT").unwrap_or_else(|_| DEFAULT_FONT.to_string());
            let bytes = std::fs::read(&path).map_err(|e| {
                format!("{path}: {e} (charts need a TTF font: install fonts-dejavu-core, run scripts/setup.sh, or set LAGVAE_FONT)")
            })?;
            // plotters keeps fonts for the whole process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| format!("{path}: not a TrueType font plotters can read"))
        })
        .clone()
        .map_err(|why| Error::invalid("font", why))
}

/// The colour of series k (a palette readable on white).
fn colour(k: usize) -> RGBColor {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    PALETTE[k % PALETTE.len()]
}

fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return None;
    }
    let pad = ((hi - lo) * 0.05).max(1e-9 * (1.0 + lo.abs()));
    Some((lo - pad, hi + pad))
}

/// The corner of the plot area with the fewest points in it (upper right on
/// a tie), so the legend hides as little as it can. `y` is compared on the
/// axis's own scale.
fn legend_corner(
    points: &[(f64, f64)],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    log_y: bool,
) -> SeriesLabelPosition {
    let ys = |y: f64| if log_y { y.ln() } else { y };
    let (ly0, ly1) = (ys(y0), ys(y1));
    let norm = |p: &(f64, f64)| ((p.0 - x0) / (x1 - x0), (ys(p.1) - ly0) / (ly1 - ly0));
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let count = |right: bool, upper: bool| {
        points
            .iter()
            .map(norm)
            .filter(|&(x, y)| {
                (if right { x > 0.55 } else { x < 0.45 }) && (if upper { y > 0.6 } else { y < 0.4 })
            })
            .count()
    };
    let mut best = (SeriesLabelPosition::UpperRight, usize::MAX);
    for (pos, right, upper) in corners {
        let n = count(right, upper);
        if n < best.1 {
            best = (pos, n);
        }
    }
    best.0
}

/// Draws `chart` into an RGB buffer of `size` pixels.
pub fn render(chart: &Chart, size: (u32, u32)) -> Result<Vec<u8>> {
    font()?;
    let fail = |e: String| Error::invalid("chart", format!("{}: {e}", chart.title));
    let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let keep =
            |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!chart.log_y || p.1 > 0.0);
        let all = || {
            chart
                .series
                .iter()
                .flat_map(|s| s.points.iter().filter(|p| keep(p)))
        };
        let (x0, x1) = range(all().map(|p| p.0)).ok_or_else(|| fail("no finite points".into()))?;
        let (y0, y1) = if chart.log_y {
            let lo = all().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let hi = all().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            (lo / 1.2, hi * 1.2)
        } else {
            range(all().map(|p| p.1)).ok_or_else(|| fail("no finite points".into()))?
        };
        let kept: Vec<(f64, f64)> = all().copied().collect();
        let corner = legend_corner(&kept, (x0, x1), (y0, y1), chart.log_y);
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(&chart.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70);
        macro_rules! draw {
            ($ctx:expr) => {{
                let mut ctx = $ctx;
                ctx.configure_mesh()
                    .x_desc(chart.x_label.as_str())
                    .y_desc(chart.y_label.as_str())
                    .label_style(("sans-serif", 13))
                    .axis_desc_style(("sans-serif", 15))
                    .light_line_style(RGBColor(235, 235, 235))
                    // Log-axis ticks fall on values like 0.009999...: two
                    // significant digits keep them short.
                    .y_label_formatter(&|v| {
                        if chart.log_y {
                            format!("{v:.1e}")
                        } else {
                            // plotters' own format for an f64 axis.
                            plotters::data::float::FloatPrettyPrinter {
                                allow_scientific: false,
                                min_decimal: 1,
                                max_decimal: 5,
                            }
                            .print(*v)
                        }
                    })
                    .draw()
                    .map_err(|e| fail(e.to_string()))?;
                for (k, s) in chart.series.iter().enumerate() {
                    let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(keep).collect();
                    let c = colour(k);
                    let anno = match s.mark {
                        Mark::Line => ctx.draw_series(LineSeries::new(pts, c.stroke_width(2))),
                        Mark::Reference => {
                            ctx.draw_series(LineSeries::new(pts, c.mix(0.7).stroke_width(1)))
                        }
                        Mark::Points => ctx.draw_series(
                            pts.into_iter()
                                .map(|p| Circle::new(p, 2, c.mix(0.6).filled())),
                        ),
                    }
                    .map_err(|e| fail(e.to_string()))?;
                    anno.label(s.name.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
                    });
                }
                ctx.configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK.mix(0.4))
                    .label_font(("sans-serif", 13))
                    .position(corner.clone())
                    .draw()
                    .map_err(|e| fail(e.to_string()))?;
            }};
        }
        if chart.log_y {
            draw!(builder
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(|e| fail(e.to_string()))?);
        } else {
            draw!(builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| fail(e.to_string()))?);
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    Ok(buf)
}

/// Renders `chart` at 900 x 540 and writes it as a PNG (atomically).
pub fn save_chart(path: &Path, chart: &Chart) -> Result<()> {
    let size = (900, 540);
    let rgb = render(chart, size)?;
    let img = image::RgbImage::from_raw(size.0, size.1, rgb).expect("buffer of the chart's size");
    let mut png = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| Error::invalid("image", e.to_string()))?;
    crate::files::write_atomically(path, |f| f.write_all(&png))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_avoids_the_data() {
        // A curve rising to the upper right, as an error against horizon.
        let rising: Vec<(f64, f64)> = (1..=60).map(|t| (t as f64, 1e-4 * t as f64)).collect();
        let pos = legend_corner(&rising, (0.0, 61.0), (1e-4, 7e-3), true);
        assert!(!matches!(pos, SeriesLabelPosition::UpperRight), "{pos:?}");
        // Everything in the lower half: the legend stays at the top right.
        let low: Vec<(f64, f64)> = (0..50).map(|i| (i as f64, 0.1)).collect();
        let pos = legend_corner(&low, (0.0, 50.0), (0.0, 1.0), false);
        assert!(matches!(pos, SeriesLabelPosition::UpperRight), "{pos:?}");
    }
}
