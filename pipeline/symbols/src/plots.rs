//! PNG plots of the symbolic stages and the learning curves, drawn with plotters into an RGB buffer and encoded
//! with `image`: the k sweep (the paper's Fig. 5a, with the transition entropy beside
//! it) and a heatmap of each primitive's P^a.

use std::path::Path;
use std::sync::Once;

use ndarray::Array2;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use unbolt_schemas::{CurvePanel, Primitive};

use crate::SymbolsError;
use crate::sweep::SweepRow;

/// DejaVu Sans, shipped with the repository (licence beside it), so plots have text on
/// a machine with no fonts installed.
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in; a failure here is a broken build, and plots would
        // only lose their text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> SymbolsError {
    SymbolsError::File {
        path: path.to_path_buf(),
        problem: format!("drawing the plot: {e}"),
    }
}

/// A drawing function on the whole image.
type Draw<'f> =
    dyn FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String> + 'f;

/// Draws into a `width`×`height` RGB buffer with `draw` and writes it as PNG.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<(), SymbolsError> {
    let png = render_png(size, Box::new(draw)).map_err(|e| plot_error(path, e))?;
    std::fs::write(path, png).map_err(|e| plot_error(path, e))
}

/// Draws into a `width`×`height` RGB buffer with `draw` and encodes it as PNG.
fn render_png((width, height): (u32, u32), draw: Box<Draw<'_>>) -> Result<Vec<u8>, String> {
    register_font();
    let mut buffer = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        draw(&root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    let mut png = std::io::Cursor::new(Vec::new());
    image::write_buffer_with_format(
        &mut png,
        &buffer,
        width,
        height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| e.to_string())?;
    Ok(png.into_inner())
}

/// Panels side by side in rows of two, each with a logarithmic x axis labelled by the x
/// values of its lines (demonstration counts, say), as PNG bytes.
pub fn plot_curves(x_desc: &str, panels: &[CurvePanel]) -> Result<Vec<u8>, String> {
    let rows = panels.len().div_ceil(2).max(1);
    let size = (1200, 420 * rows as u32);
    render_png(
        size,
        Box::new(move |root| {
            let areas = root.split_evenly((rows, 2));
            for (panel, area) in panels.iter().zip(&areas) {
                draw_curve_panel(area, x_desc, panel)?;
            }
            Ok(())
        }),
    )
}

/// A panel's x values (sorted, distinct), its x range on the log axis and its y range.
#[allow(clippy::type_complexity)]
fn curve_ranges(panel: &CurvePanel) -> (Vec<f64>, (f64, f64), (f64, f64)) {
    let mut xs: Vec<f64> = panel
        .series
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .filter(|x| *x > 0.0)
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let x_range = match (xs.first(), xs.last()) {
        (Some(lo), Some(hi)) => (lo / 1.3, hi * 1.3),
        _ => (1.0, 10.0),
    };
    let values = panel.series.iter().flat_map(|l| {
        l.points
            .iter()
            .flat_map(|(_, v, r)| std::iter::once(*v).chain(r.iter().flatten().copied()))
    });
    let (v_lo, v_hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let y_range = if !v_lo.is_finite() {
        (0.0, 1.0)
    } else if panel.percent {
        (((v_lo - 2.0) / 10.0).floor().clamp(0.0, 9.0) * 10.0, 100.5)
    } else {
        (0.0, (v_hi * 1.1).max(1e-9))
    };
    (xs, x_range, y_range)
}

fn draw_curve_panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    x_desc: &str,
    panel: &CurvePanel,
) -> Result<(), String> {
    let s = |e: &dyn std::fmt::Display| e.to_string();
    let (xs, (x_lo, x_hi), (y_lo, y_hi)) = curve_ranges(panel);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d((x_lo..x_hi).log_scale(), y_lo..y_hi)
        .map_err(|e| s(&e))?;
    let ticks = xs.clone();
    let label = move |x: &f64| {
        ticks
            .iter()
            .find(|t| ((**t - x) / **t).abs() < 1e-6)
            .map_or_else(String::new, |t| format!("{t}"))
    };
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(&panel.y_desc)
        .x_labels(0)
        // A log axis labels its decades whatever x_labels says: blank them.
        .x_label_formatter(&|_| String::new())
        .disable_x_mesh()
        .draw()
        .map_err(|e| s(&e))?;
    // The x axis is labelled at the values the lines have, not at plotters' decades.
    for x in &xs {
        chart
            .draw_series(std::iter::once(Text::new(
                label(x),
                (*x, y_lo),
                ("sans-serif", 13)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Top)),
            )))
            .map_err(|e| s(&e))?;
    }
    for (i, line) in panel.series.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        let points: Vec<(f64, f64)> = line.points.iter().map(|p| (p.0, p.1)).collect();
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
            .map_err(|e| s(&e))?
            .label(line.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(points.iter().map(|p| Circle::new(*p, 4, colour.filled())))
            .map_err(|e| s(&e))?;
        chart
            .draw_series(line.points.iter().filter_map(|(x, _, r)| {
                let [lo, hi] = (*r)?;
                // A whisker of ±3 % of x is the same width everywhere on a log axis.
                let (l, r) = (x / 1.03, x * 1.03);
                Some(PathElement::new(
                    vec![(l, lo), (r, lo), (*x, lo), (*x, hi), (l, hi), (r, hi)],
                    colour.stroke_width(1),
                ))
            }))
            .map_err(|e| s(&e))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| s(&e))?;
    Ok(())
}

/// The sweep: incorrect sequences (share of demonstrations) and transition entropy vs
/// k, the threshold as a dashed line and the chosen k marked; with `discovery` (its
/// curve and threshold) a third panel: the state discovery's closest pair of groups vs
/// the number of groups, as the merging went down.
pub(crate) fn plot_sweep(
    path: &Path,
    rows: &[SweepRow],
    chosen_k: usize,
    threshold: f64,
    discovery: Option<(Vec<(usize, f64)>, f64)>,
) -> Result<(), SymbolsError> {
    let ks = rows
        .iter()
        .map(|r| r.k)
        .chain(discovery.iter().flat_map(|d| d.0.iter().map(|p| p.0)))
        .chain([chosen_k]);
    let (k_lo, k_hi) = ks.fold((usize::MAX, 0), |(lo, hi), k| (lo.min(k), hi.max(k)));
    let x = SweepAxis {
        k_lo: k_lo as f64 - 0.5,
        k_hi: k_hi as f64 + 0.5,
        labels: k_hi - k_lo + 2,
        chosen_k,
    };
    let mut series = vec![
        SweepPanel {
            title: "Incorrect sequences vs k",
            y_label: "incorrect sequences (% of demonstrations)",
            points: rows
                .iter()
                .map(|r| (r.k as f64, 100.0 * r.incorrect_rate))
                .collect(),
            threshold: Some(100.0 * threshold),
            colour: RED,
        },
        SweepPanel {
            title: "Transition entropy vs k",
            y_label: "H(S' | S, a) (bits)",
            points: rows
                .iter()
                .map(|r| (r.k as f64, r.transition_entropy))
                .collect(),
            threshold: None,
            colour: BLUE,
        },
    ];
    if let Some((curve, distinguishable)) = discovery {
        series.push(SweepPanel {
            title: "Distinguishable classes: closest pair",
            y_label: "held-out balanced accuracy (%)",
            points: curve.iter().map(|(k, s)| (*k as f64, 100.0 * s)).collect(),
            threshold: Some(100.0 * distinguishable),
            colour: MAGENTA,
        });
    }
    let width = 500 * series.len() as u32;
    render(path, (width, 420), |root| {
        let panels = root.split_evenly((1, series.len()));
        for (panel, spec) in panels.iter().zip(series) {
            draw_sweep_panel(panel, &spec, &x).map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// The k axis shared by the sweep's panels.
struct SweepAxis {
    k_lo: f64,
    k_hi: f64,
    labels: usize,
    chosen_k: usize,
}

/// One panel of the sweep: a score vs k.
struct SweepPanel {
    title: &'static str,
    y_label: &'static str,
    points: Vec<(f64, f64)>,
    threshold: Option<f64>,
    colour: RGBColor,
}

type PanelResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

fn draw_sweep_panel(
    panel: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    spec: &SweepPanel,
    x: &SweepAxis,
) -> PanelResult {
    let y_max = spec
        .points
        .iter()
        .map(|p| p.1)
        .chain(spec.threshold)
        .fold(0.0f64, f64::max)
        .max(1e-3)
        * 1.15;
    let mut chart = ChartBuilder::on(panel)
        .caption(spec.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x.k_lo..x.k_hi, 0.0..y_max)?;
    chart
        .configure_mesh()
        .x_desc("k (clusters)")
        .y_desc(spec.y_label)
        .x_labels(x.labels)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()?;
    let colour = spec.colour;
    chart.draw_series(LineSeries::new(spec.points.clone(), colour.stroke_width(2)))?;
    chart.draw_series(
        spec.points
            .iter()
            .map(|p| Circle::new(*p, 4, colour.filled())),
    )?;
    if let Some(y) = spec.threshold {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x.k_lo, y), (x.k_hi, y)],
                6,
                4,
                BLACK.stroke_width(1),
            ))?
            .label(format!("threshold {y:.0} %"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    let k = x.chosen_k as f64;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(k, 0.0), (k, y_max)],
            GREEN.stroke_width(2),
        )))?
        .label(format!("chosen k = {}", x.chosen_k))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// One named line of a line chart.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
}

/// A line chart of several series (the evaluation's plots): y from 0 to `y_max`, and
/// the x axis labelled by `x_labels` at 0, 1, … when given (categories), else numeric.
pub fn plot_lines(
    path: &Path,
    title: &str,
    (x_desc, y_desc): (&str, &str),
    x_labels: Option<&[String]>,
    y_max: f64,
    series: &[Series],
) -> Result<(), SymbolsError> {
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let (x_lo, x_hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (x_lo, x_hi) = if x_lo.is_finite() {
        (x_lo, x_hi)
    } else {
        (0.0, 1.0)
    };
    let pad = ((x_hi - x_lo) * 0.05).max(0.3);
    render(path, (900, 480), |root| {
        let s = |e: &dyn std::fmt::Display| e.to_string();
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x_lo - pad..x_hi + pad, 0.0..y_max)
            .map_err(|e| s(&e))?;
        let label = |x: &f64| match x_labels {
            Some(l) if (x - x.round()).abs() < 1e-9 && *x >= 0.0 => {
                l.get(x.round() as usize).cloned().unwrap_or_default()
            }
            Some(_) => String::new(),
            // Tick values such as 0.4 come out of the axis as 0.4000000000000001.
            None => {
                let text = format!("{x:.3}");
                text.trim_end_matches('0').trim_end_matches('.').to_owned()
            }
        };
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_labels(x_labels.map_or(10, |l| l.len() * 2 + 1))
            .x_label_formatter(&label)
            .draw()
            .map_err(|e| s(&e))?;
        for (i, line) in series.iter().enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(line.points.clone(), colour.stroke_width(2)))
                .map_err(|e| s(&e))?
                .label(line.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(
                    line.points
                        .iter()
                        .map(|p| Circle::new(*p, 4, colour.filled())),
                )
                .map_err(|e| s(&e))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| s(&e))?;
        Ok(())
    })
}

/// One bar per category of a grouped bar chart: a rate and, where known, its 95 %
/// interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Bars {
    /// The legend's name.
    pub name: String,
    /// Per category (in `categories`' order): the value and its interval.
    pub values: Vec<(f64, Option<[f64; 2]>)>,
}

/// A legend: per series a swatch of its palette colour and its name, top to bottom.
fn draw_legend<'a>(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    names: impl Iterator<Item = &'a str>,
) -> Result<(), String> {
    let s = |e: &dyn std::fmt::Display| e.to_string();
    for (j, name) in names.enumerate() {
        let colour = Palette99::pick(j).to_rgba();
        let y = 60 + 24 * j as i32;
        area.draw(&Rectangle::new([(4, y - 6), (18, y + 6)], colour.filled()))
            .map_err(|e| s(&e))?;
        area.draw(&Text::new(
            name.to_owned(),
            (24, y),
            ("sans-serif", 13)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(|e| s(&e))?;
    }
    Ok(())
}

/// A grouped bar chart: per category one bar of each series side by side, with an error
/// bar where the series has an interval; y from 0 to `y_max`.
pub fn plot_grouped_bars(
    path: &Path,
    title: &str,
    (x_desc, y_desc): (&str, &str),
    categories: &[String],
    y_max: f64,
    series: &[Bars],
) -> Result<(), SymbolsError> {
    let n = categories.len().max(1);
    let bars = series.len().max(1) as f64;
    // Each category spans [i, i + 1): its bars share 80 % of it.
    let width = 0.8 / bars;
    render(path, (1100, 520), |root| {
        let s = |e: &dyn std::fmt::Display| e.to_string();
        let (plot_area, legend_area) = root.split_horizontally(880);
        draw_legend(&legend_area, series.iter().map(|b| b.name.as_str()))?;
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(title, ("sans-serif", 20))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..n as f64, 0.0..y_max)
            .map_err(|e| s(&e))?;
        let label = |x: &f64| {
            let centre = x - 0.5;
            if (centre - centre.round()).abs() < 1e-6 && centre >= 0.0 {
                categories
                    .get(centre.round() as usize)
                    .cloned()
                    .unwrap_or_default()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_labels(2 * n + 1)
            .x_label_formatter(&label)
            .disable_x_mesh()
            .draw()
            .map_err(|e| s(&e))?;
        for (j, bar) in series.iter().enumerate() {
            let colour = Palette99::pick(j).to_rgba();
            let left = |i: usize| i as f64 + 0.1 + j as f64 * width;
            chart
                .draw_series(bar.values.iter().enumerate().map(|(i, (v, _))| {
                    Rectangle::new(
                        [(left(i), 0.0), (left(i) + width * 0.9, *v)],
                        colour.filled(),
                    )
                }))
                .map_err(|e| s(&e))?;
            let whisker = width * 0.25;
            chart
                .draw_series(bar.values.iter().enumerate().filter_map(|(i, (_, ci))| {
                    let [lo, hi] = (*ci)?;
                    let x = left(i) + width * 0.45;
                    Some(PathElement::new(
                        vec![
                            (x - whisker, lo),
                            (x + whisker, lo),
                            (x, lo),
                            (x, hi),
                            (x - whisker, hi),
                            (x + whisker, hi),
                        ],
                        BLACK.stroke_width(1),
                    ))
                }))
                .map_err(|e| s(&e))?;
        }
        Ok(())
    })
}

/// A heatmap of P^a with the states on both axes and each probability printed.
pub(crate) fn plot_transition(
    path: &Path,
    primitive: Primitive,
    p: &Array2<f64>,
    names: &[String],
) -> Result<(), SymbolsError> {
    let n = names.len();
    // Rows carry the states' whole labels (`c2 · PID+PPID`), columns their short names.
    let label_px = 7 * names.iter().map(|l| l.chars().count()).max().unwrap_or(0) as u32 + 16;
    let short = |name: &str| name.split(" · ").next().unwrap_or(name).to_owned();
    let cell_px = 64u32;
    let size = (
        cell_px * n as u32 + label_px.max(50) + 90,
        cell_px * n as u32 + 120,
    );
    render(path, size, |root| {
        let s = |e: &dyn std::fmt::Display| e.to_string();
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "P^{} (row: state before, column: state after)",
                    primitive.name()
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(label_px.max(50))
            .build_cartesian_2d((0..n - 1).into_segmented(), (0..n - 1).into_segmented())
            .map_err(|e| s(&e))?;
        // Row i of P is drawn at y = n − 1 − i so that the first state is on top.
        let name = |v: &SegmentValue<usize>, flip: bool| match v {
            SegmentValue::CenterOf(i) | SegmentValue::Exact(i) if *i < n => {
                if flip {
                    names[n - 1 - *i].clone()
                } else {
                    short(&names[*i])
                }
            }
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(n)
            .y_labels(n)
            .x_label_formatter(&|v| name(v, false))
            .y_label_formatter(&|v| name(v, true))
            .x_desc("after")
            .y_desc("before")
            .draw()
            .map_err(|e| s(&e))?;
        chart
            .draw_series((0..n).flat_map(|i| {
                (0..n).map(move |j| {
                    let v = p[[i, j]].clamp(0.0, 1.0);
                    let shade = (255.0 * (1.0 - v)) as u8;
                    Rectangle::new(
                        [
                            (SegmentValue::Exact(j), SegmentValue::Exact(n - 1 - i)),
                            (SegmentValue::Exact(j + 1), SegmentValue::Exact(n - i)),
                        ],
                        RGBColor(shade, shade, 255).filled(),
                    )
                })
            }))
            .map_err(|e| s(&e))?;
        chart
            .draw_series((0..n).flat_map(|i| {
                (0..n).filter(move |j| p[[i, *j]] >= 0.005).map(move |j| {
                    let v = p[[i, j]];
                    let colour = if v > 0.5 { WHITE } else { BLACK };
                    Text::new(
                        format!("{v:.2}"),
                        (SegmentValue::CenterOf(j), SegmentValue::CenterOf(n - 1 - i)),
                        ("sans-serif", 14)
                            .into_font()
                            .color(&colour)
                            .pos(Pos::new(HPos::Center, VPos::Center)),
                    )
                })
            }))
            .map_err(|e| s(&e))?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_are_pngs_with_ink() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<SweepRow> = (2..=6)
            .map(|k| SweepRow {
                k,
                inertia: 1.0,
                incorrect: 10 / k,
                incorrect_rate: 0.5 / k as f64,
                transition_entropy: 0.1 * k as f64,
            })
            .collect();
        let sweep = dir.path().join("sweep.png");
        plot_sweep(
            &sweep,
            &rows,
            4,
            0.1,
            Some((vec![(6, 0.5), (5, 0.55), (4, 0.9)], 0.65)),
        )
        .unwrap();
        let names: Vec<String> = ["c0", "c1", "s0", "s1", "s2", "⊥"]
            .map(String::from)
            .to_vec();
        let p = Array2::from_shape_fn((6, 6), |(i, j)| if i == j { 1.0 } else { 0.0 });
        let heat = dir.path().join("p.png");
        plot_transition(&heat, Primitive::Mate, &p, &names).unwrap();
        // Three panels: the discovery's beside the two k-sweep scores.
        assert_eq!(image::open(&sweep).unwrap().width(), 1500);
        for path in [sweep, heat] {
            let img = image::open(&path).unwrap().to_rgb8();
            let dark = img
                .pixels()
                .filter(|px| px.0.iter().all(|c| *c < 100))
                .count();
            // Axes and text draw dark pixels; a blank image would have none.
            assert!(dark > 500, "{}: {dark} dark pixels", path.display());
        }
    }
}
