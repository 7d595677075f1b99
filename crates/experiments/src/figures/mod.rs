//! Figures with plotters, PNG and SVG, text in the embedded DejaVu Sans.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use qpath_environments::{Cell, Grid};
use rayon::prelude::*;

use crate::output::{OutputError, io_at};

mod builders;

pub use builders::{
    ablation_figure, cost_figure, depth_figure, drive_figure, efficiency_figure,
    improvement_figure, iqm_figure, path_figure, profiles_figure, scaling_figure, steps_figure,
    values_figure, weights_figure,
};

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in and known to be valid; a failure here is a build defect.
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            panic!("embedded DejaVuSans.ttf failed to load");
        }
    });
}

/// A curve over episodes: mean over seeds with a 95% band (normal approximation; the tables
/// carry bootstrap CIs, which would be too slow per plotted point).
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend label.
    pub label: String,
    /// x values.
    pub xs: Vec<f64>,
    /// Mean.
    pub mean: Vec<f64>,
    /// Band lower edge.
    pub low: Vec<f64>,
    /// Band upper edge.
    pub high: Vec<f64>,
}

impl Curve {
    /// A curve through `(x, (centre, band low, band high))` points, e.g. estimates with CIs.
    pub fn from_bands(
        label: &str,
        points: impl IntoIterator<Item = (f64, (f64, f64, f64))>,
    ) -> Curve {
        let mut curve = Curve {
            label: label.to_string(),
            xs: Vec::new(),
            mean: Vec::new(),
            low: Vec::new(),
            high: Vec::new(),
        };
        for (x, (centre, low, high)) in points {
            curve.xs.push(x);
            curve.mean.push(centre);
            curve.low.push(low);
            curve.high.push(high);
        }
        curve
    }

    /// Mean and band of `samples[seed][point]` at `xs`, skipping NaN entries (e.g. failures).
    pub fn from_samples(label: &str, xs: Vec<f64>, samples: &[Vec<f64>]) -> Curve {
        let mut curve = Curve {
            label: label.to_string(),
            xs,
            mean: Vec::new(),
            low: Vec::new(),
            high: Vec::new(),
        };
        for point in 0..curve.xs.len() {
            let values: Vec<f64> = samples
                .iter()
                .map(|s| s[point])
                .filter(|v| v.is_finite())
                .collect();
            let n = values.len() as f64;
            let mean = if n > 0.0 {
                values.iter().sum::<f64>() / n
            } else {
                f64::NAN
            };
            let sd = if n > 1.0 {
                (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            let half = 1.96 * sd / n.max(1.0).sqrt();
            curve.mean.push(mean);
            curve.low.push(mean - half);
            curve.high.push(mean + half);
        }
        curve
    }
}

/// How a panel draws its curves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Lines with a band, and a few markers (each curve's own shape, at its own offset) so
    /// that curves lying on each other can still be told apart.
    Lines,
    /// One marker per point with its interval as an error bar, curves offset a little along x:
    /// for ordinal or few-valued x (a bay's depth, a weight) where a line would invent a trend.
    Points,
}

/// A panel of curves.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Caption.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// The curves.
    pub curves: Vec<Curve>,
    /// A horizontal reference line (e.g. the optimal length), with its legend label.
    pub reference: Option<(f64, String)>,
    /// The x range; `None` for 0 to the largest x (episodes).
    pub x_range: Option<(f64, f64)>,
    /// What the quantity can be: bands and means are clamped into it (a share stays in 0–100%,
    /// a length at or above the optimum).
    pub bounds: (f64, f64),
    /// The y range when it is set from outside (panels that share their axis); `None` for the
    /// curves' own.
    pub y_range: Option<(f64, f64)>,
    /// Lines or points.
    pub style: Style,
}

impl Panel {
    /// A line panel with no bounds, reference, fixed range or y range.
    pub fn lines(
        title: impl Into<String>,
        x_label: &str,
        y_label: &str,
        curves: Vec<Curve>,
    ) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            curves,
            reference: None,
            x_range: None,
            bounds: (f64::NEG_INFINITY, f64::INFINITY),
            y_range: None,
            style: Style::Lines,
        }
    }

    /// The y extent of its bands (clamped to its bounds) and reference line.
    fn y_extent(&self) -> (f64, f64) {
        let (lo, hi) = self.bounds;
        let ys = self
            .curves
            .iter()
            .flat_map(|c| c.low.iter().chain(&c.high).chain(&c.mean))
            .filter(|v| v.is_finite())
            .map(|v| v.clamp(lo, hi));
        let (mut y_min, mut y_max) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        if let Some((reference, _)) = self.reference {
            y_min = y_min.min(reference);
            y_max = y_max.max(reference);
        }
        if !y_min.is_finite() {
            (y_min, y_max) = (0.0, 1.0);
        }
        (y_min, y_max)
    }
}

/// Where a figure's legends go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Legend {
    /// In a column right of each panel's plot, never over the data, with a note naming the
    /// curves that lie on each other.
    Right,
    /// None: each panel's title names its one curve.
    Off,
}

fn color(index: usize) -> RGBColor {
    const COLORS: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    COLORS[index % COLORS.len()]
}

/// Tick labels without spurious decimals: `1000`, not `1000.0`; `0.25` stays.
fn tick(value: f64) -> String {
    // `-0` is a rounding artefact of a value just below zero, not a different tick.
    let value = if value.abs() < 5e-4 { 0.0 } else { value };
    let text = format!("{value:.3}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn plot_error(e: impl std::fmt::Display) -> OutputError {
    OutputError::Plot(e.to_string())
}

/// Whether two curves lie on each other at half their common points or more.
fn coincides(a: &Curve, b: &Curve) -> bool {
    // The first point of `b` at `x`: by bisection where b's xs ascend (every curve drawn so
    // far): a scan per point made this quadratic, 43% of the 20 000-episode figures' outputs.
    let ascending = b.xs.is_sorted();
    let at = |x: &f64| -> Option<usize> {
        if ascending {
            let k = b.xs.partition_point(|bx| bx < x);
            (b.xs.get(k) == Some(x)).then_some(k)
        } else {
            b.xs.iter().position(|bx| bx == x)
        }
    };
    let equal: Vec<bool> =
        a.xs.iter()
            .zip(&a.mean)
            .filter_map(|(x, y)| at(x).map(|k| b.mean[k] == *y))
            .collect();
    !equal.is_empty() && 2 * equal.iter().filter(|&&e| e).count() >= equal.len()
}

/// Draws `points` as curve `shape`'s markers: each curve its own shape, so that curves lying on
/// each other can still be told apart.
fn draw_markers<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    shape: usize,
    points: &[(f64, f64)],
    c: RGBColor,
) -> Result<(), OutputError>
where
    DB::ErrorType: 'static,
{
    let at = points.iter().copied();
    match shape % 5 {
        0 => chart
            .draw_series(at.map(|p| Circle::new(p, 4, c.filled())))
            .map(|_| ()),
        1 => chart
            .draw_series(at.map(|p| TriangleMarker::new(p, 5, c.filled())))
            .map(|_| ()),
        2 => chart
            .draw_series(
                at.map(|p| EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], c.filled())),
            )
            .map(|_| ()),
        3 => chart
            .draw_series(at.map(|p| Cross::new(p, 4, c.stroke_width(2))))
            .map(|_| ()),
        _ => chart
            .draw_series(at.map(|p| Circle::new(p, 4, c.stroke_width(2))))
            .map(|_| ()),
    }
    .map_err(plot_error)
}

/// Groups of curves (by index) that lie on each other; each group has two or more.
fn coinciding(curves: &[Curve]) -> Vec<Vec<usize>> {
    let mut group_of: Vec<Option<usize>> = vec![None; curves.len()];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for i in 0..curves.len() {
        for j in i + 1..curves.len() {
            if group_of[j].is_some() || !coincides(&curves[i], &curves[j]) {
                continue;
            }
            let g = *group_of[i].get_or_insert_with(|| {
                groups.push(vec![i]);
                groups.len() - 1
            });
            groups[g].push(j);
            group_of[j] = Some(g);
        }
    }
    groups
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    first_color: usize,
    legend: Legend,
) -> Result<(), OutputError>
where
    DB::ErrorType: 'static,
{
    let (plot, key) = match legend {
        Legend::Right => {
            let (left, right) = area.split_horizontally(area.dim_in_pixel().0 * 7 / 10);
            (left, Some(right))
        }
        Legend::Off => (area.clone(), None),
    };
    let finite = |v: &&f64| v.is_finite();
    let all_x = panel.curves.iter().flat_map(|c| c.xs.iter()).filter(finite);
    let (x_min, x_max) = panel
        .x_range
        .unwrap_or_else(|| (0.0, all_x.fold(1.0_f64, |m, &v| m.max(v))));
    let (y_min, y_max) = panel.y_range.unwrap_or_else(|| panel.y_extent());
    let pad = ((y_max - y_min) * 0.05).max(1e-3);
    let x_pad = if panel.style == Style::Points {
        (x_max - x_min).max(1e-9) * 0.04
    } else {
        0.0
    };
    let mut chart = ChartBuilder::on(&plot)
        .caption(&panel.title, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (x_min - x_pad)..(x_max + x_pad),
            (y_min - pad)..(y_max + pad),
        )
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(plot_error)?;
    let (lo, hi) = panel.bounds;
    let n = panel.curves.len().max(1);
    let mut xs: Vec<f64> = panel
        .curves
        .iter()
        .flat_map(|c| c.xs.iter().copied())
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let gap = xs
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min)
        .min(x_max - x_min)
        .max(1e-9);
    for (i, curve) in panel.curves.iter().enumerate() {
        let c = color(first_color + i);
        let points = |ys: &[f64]| -> Vec<(f64, f64)> {
            curve
                .xs
                .iter()
                .copied()
                .zip(ys.iter().map(|y| y.clamp(lo, hi)))
                .filter(|(_, y)| y.is_finite())
                .collect()
        };
        match panel.style {
            Style::Lines => {
                let mut band = points(&curve.high);
                band.extend(points(&curve.low).into_iter().rev());
                chart
                    .draw_series(std::iter::once(Polygon::new(band, c.mix(0.18).filled())))
                    .map_err(plot_error)?;
                let line = points(&curve.mean);
                chart
                    .draw_series(LineSeries::new(line.clone(), c.stroke_width(2)))
                    .map_err(plot_error)?;
                // Eight markers per curve, each curve's shifted by its index, so a curve under
                // another still shows its own.
                let step = (line.len() / 8).max(1);
                let offset = i * step / n;
                let marks: Vec<(f64, f64)> =
                    line.iter().copied().skip(offset).step_by(step).collect();
                draw_markers(&mut chart, i, &marks, c)?;
            }
            Style::Points => {
                // Curves side by side around each x, together within 60% of the smallest gap
                // between two xs, so each x's points stay apart from the next x's.
                let shift = (i as f64 - (n as f64 - 1.0) / 2.0) * gap * 0.6 / n as f64;
                let (means, lows, highs) =
                    (points(&curve.mean), points(&curve.low), points(&curve.high));
                for ((m, l), h) in means.iter().zip(&lows).zip(&highs) {
                    let x = m.0 + shift;
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(x, l.1), (x, h.1)],
                            c.stroke_width(2),
                        )))
                        .map_err(plot_error)?;
                    draw_markers(&mut chart, i, &[(x, m.1)], c)?;
                }
            }
        }
    }
    if let Some((reference, _)) = &panel.reference {
        let line = vec![(x_min - x_pad, *reference), (x_max + x_pad, *reference)];
        chart
            .draw_series(LineSeries::new(line, BLACK.stroke_width(1)))
            .map_err(plot_error)?;
    }
    if let Some(key) = key {
        draw_key(&key, panel, first_color)?;
    }
    Ok(())
}

/// The legend column of a panel: a line and marker per curve that has points, the reference
/// line, and a note naming the curves that lie on each other.
fn draw_key<DB: DrawingBackend>(
    key: &DrawingArea<DB, Shift>,
    panel: &Panel,
    first_color: usize,
) -> Result<(), OutputError>
where
    DB::ErrorType: 'static,
{
    let font = ("sans-serif", 12).into_font();
    let mut y = 40;
    let drawn: Vec<usize> = (0..panel.curves.len())
        .filter(|&i| panel.curves[i].mean.iter().any(|v| v.is_finite()))
        .collect();
    for &i in &drawn {
        let c = color(first_color + i);
        key.draw(&PathElement::new(vec![(4, y), (28, y)], c.stroke_width(2)))
            .map_err(plot_error)?;
        let shape = i % 5;
        let at = (16, y);
        match shape {
            0 => key.draw(&Circle::new(at, 4, c.filled())),
            1 => key.draw(&TriangleMarker::new(at, 5, c.filled())),
            2 => key.draw(&Rectangle::new([(12, y - 4), (20, y + 4)], c.filled())),
            3 => key.draw(&Cross::new(at, 4, c.stroke_width(2))),
            _ => key.draw(&Circle::new(at, 4, c.stroke_width(2))),
        }
        .map_err(plot_error)?;
        key.draw(&Text::new(
            panel.curves[i].label.clone(),
            (34, y - 7),
            font.clone(),
        ))
        .map_err(plot_error)?;
        y += 18;
    }
    if let Some((_, label)) = &panel.reference {
        key.draw(&PathElement::new(
            vec![(4, y), (28, y)],
            BLACK.stroke_width(1),
        ))
        .map_err(plot_error)?;
        key.draw(&Text::new(label.clone(), (34, y - 7), font.clone()))
            .map_err(plot_error)?;
        y += 18;
    }
    let hidden: Vec<&str> = (0..panel.curves.len())
        .filter(|i| !drawn.contains(i))
        .map(|i| panel.curves[i].label.as_str())
        .collect();
    let mut notes: Vec<String> = coinciding(&panel.curves)
        .iter()
        .map(|g| {
            let names: Vec<&str> = g.iter().map(|&i| panel.curves[i].label.as_str()).collect();
            format!("on top of each other: {}", names.join(", "))
        })
        .collect();
    if !hidden.is_empty() {
        notes.push(format!("no point to draw: {}", hidden.join(", ")));
    }
    // Notes wrap at the column's width, about six pixels a character at this size.
    let width = (key.dim_in_pixel().0 as usize / 6).max(12);
    y += 6;
    for note in notes {
        let mut line = String::new();
        for word in note.split(' ') {
            if !line.is_empty() && line.len() + 1 + word.len() > width {
                key.draw(&Text::new(line.clone(), (4, y), font.clone()))
                    .map_err(plot_error)?;
                y += 15;
                line.clear();
            }
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
        key.draw(&Text::new(line, (4, y), font.clone()))
            .map_err(plot_error)?;
        y += 20;
    }
    Ok(())
}

/// What one figure draws, on any backend.
pub trait Figure {
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draws on `area`.
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), OutputError>
    where
        DB::ErrorType: 'static;
}

/// Renders `figure` to `base.png` and `base.svg`.
pub fn render(figure: &impl Figure, base: &Path) -> Result<(), OutputError> {
    register_font();
    let png = base.with_extension("png");
    let svg = base.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, figure.size()).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        figure.draw(&root)?;
        root.present().map_err(plot_error)?;
    }
    let root = SVGBackend::new(&svg, figure.size()).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    figure.draw(&root)?;
    root.present().map_err(plot_error)?;
    Ok(())
}

/// Panels stacked in a grid of `columns` columns under a title.
#[derive(Debug, Clone)]
pub struct PanelFigure {
    /// Figure title.
    pub title: String,
    /// The panels.
    pub panels: Vec<Panel>,
    /// Columns of the grid.
    pub columns: usize,
    /// Whether each panel's curves use their own colour index (one method per panel).
    pub color_per_panel: bool,
    /// Where each panel's legend goes.
    pub legend: Legend,
    /// Whether every panel takes one y range, so that panels compare (Fig. 2's learners).
    pub shared_y: bool,
}

impl Figure for PanelFigure {
    fn size(&self) -> (u32, u32) {
        let rows = self.panels.len().div_ceil(self.columns) as u32;
        // A legend column takes three tenths of a panel.
        let width = match (self.columns, self.legend) {
            (1, Legend::Right) => 1180,
            (1, Legend::Off) => 960,
            (_, Legend::Right) => 860,
            (_, Legend::Off) => 640,
        };
        (width * self.columns as u32, 70 + 380 * rows)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), OutputError>
    where
        DB::ErrorType: 'static,
    {
        let area = area
            .titled(&self.title, ("sans-serif", 24))
            .map_err(plot_error)?;
        let rows = self.panels.len().div_ceil(self.columns);
        let shared = self.shared_y.then(|| {
            self.panels
                .iter()
                .map(Panel::y_extent)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (lo, hi)| {
                    (a.min(lo), b.max(hi))
                })
        });
        for (i, (panel, cell)) in self
            .panels
            .iter()
            .zip(area.split_evenly((rows, self.columns)))
            .enumerate()
        {
            let first_color = if self.color_per_panel { i } else { 0 };
            let mut panel = panel.clone();
            panel.y_range = panel.y_range.or(shared);
            draw_panel(&cell, &panel, first_color, self.legend)?;
        }
        Ok(())
    }
}

type MapChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart of the map, y down as in the map files, with the obstacles drawn.
fn map_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    grid: &Grid,
    caption: &str,
    caption_size: u32,
) -> Result<MapChart<'a, DB>, OutputError>
where
    DB::ErrorType: 'static,
{
    let (w, h) = (grid.width() as f64, grid.height() as f64);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", caption_size))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(30)
        .build_cartesian_2d(0.0..w, h..0.0)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(plot_error)?;
    let blocked = (0..grid.n_cells())
        .map(|i| grid.cell(i))
        .filter(|c| !grid.is_free(*c));
    chart
        .draw_series(blocked.map(|c| {
            let (x, y) = (c.x as f64, c.y as f64);
            Rectangle::new([(x, y), (x + 1.0, y + 1.0)], RGBColor(70, 70, 70).filled())
        }))
        .map_err(plot_error)?;
    Ok(chart)
}

fn centre(c: &Cell) -> (f64, f64) {
    (c.x as f64 + 0.5, c.y as f64 + 0.5)
}

/// Start (green) and goal (red) dots, with legend entries.
fn draw_endpoints<DB: DrawingBackend>(
    chart: &mut MapChart<'_, DB>,
    start: Cell,
    goal: Cell,
    radius: u32,
) -> Result<(), OutputError>
where
    DB::ErrorType: 'static,
{
    for (cell, label, c) in [
        (start, "start", RGBColor(0, 150, 0)),
        (goal, "goal", RGBColor(200, 0, 0)),
    ] {
        chart
            .draw_series(std::iter::once(Circle::new(
                centre(&cell),
                radius,
                c.filled(),
            )))
            .map_err(plot_error)?
            .label(format!("{label} {cell}"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, c.filled()));
    }
    Ok(())
}

/// One method's drive among the movers.
#[derive(Debug, Clone)]
pub struct DrivePanel {
    /// Panel title (method and outcome).
    pub title: String,
    /// The robot's cell at every step.
    pub cells: Vec<Cell>,
    /// Steps `t` on which it collided (it ended step `t` on `cells[t + 1]`).
    pub collision_steps: Vec<usize>,
}

impl DrivePanel {
    fn collision_cells(&self) -> impl Iterator<Item = &Cell> {
        self.collision_steps
            .iter()
            .filter_map(|&t| self.cells.get(t + 1))
    }
}

/// Fig. 3 among moving obstacles: small multiples of the map, each with the movers' tracks and
/// one method's drive.
#[derive(Debug, Clone)]
pub struct DriveFigure {
    /// Title.
    pub title: String,
    /// The map.
    pub grid: Grid,
    /// Start.
    pub start: Cell,
    /// Goal.
    pub goal: Cell,
    /// The cells each mover crosses during the drive budget, one list per mover.
    pub tracks: Vec<Vec<Cell>>,
    /// Every mover's cell at every step `0..=budget`: `movers_at[t][m]`.
    pub movers_at: Vec<Vec<Cell>>,
    /// One per method.
    pub panels: Vec<DrivePanel>,
}

const DRIVE_COLUMNS: usize = 3;

impl Figure for DriveFigure {
    fn size(&self) -> (u32, u32) {
        let rows = self.panels.len().div_ceil(DRIVE_COLUMNS).max(1) as u32;
        (1500, 90 + 500 * rows)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), OutputError>
    where
        DB::ErrorType: 'static,
    {
        let titled = area
            .titled(&self.title, ("sans-serif", 22))
            .map_err(plot_error)?;
        // The key, once for every panel: what the dots, crosses and cells mean.
        let (key, body) = titled.split_vertically(30);
        let font = ("sans-serif", 15).into_font();
        let mut x = 20;
        let items: [(&str, RGBColor, u8); 5] = [
            ("start", RGBColor(0, 150, 0), 0),
            ("goal", RGBColor(200, 0, 0), 0),
            ("where the drive ends short of the goal", BLACK, 1),
            ("collision", RED, 2),
            ("mover tracks", RGBColor(255, 190, 110), 3),
        ];
        for (label, c, kind) in items {
            let at = (x + 8, 14);
            match kind {
                0 => key.draw(&Circle::new(at, 6, c.filled())),
                1 => key.draw(&Rectangle::new(
                    [(x + 2, 8), (x + 14, 20)],
                    c.stroke_width(3),
                )),
                2 => key.draw(&Cross::new(at, 6, c.stroke_width(3))),
                _ => key.draw(&Rectangle::new([(x + 2, 8), (x + 14, 20)], c.filled())),
            }
            .map_err(plot_error)?;
            key.draw(&Text::new(label, (x + 22, 6), font.clone()))
                .map_err(plot_error)?;
            x += 40 + 8 * label.len() as i32;
        }
        let rows = self.panels.len().div_ceil(DRIVE_COLUMNS).max(1);
        for (i, (panel, cell_area)) in self
            .panels
            .iter()
            .zip(body.split_evenly((rows, DRIVE_COLUMNS)))
            .enumerate()
        {
            let mut chart = map_chart(&cell_area, &self.grid, &panel.title, 15)?;
            // Cells rather than lines: a shuttle's track drawn as a line folds onto itself.
            chart
                .draw_series(self.tracks.iter().flatten().map(|c| {
                    let (x, y) = (c.x as f64, c.y as f64);
                    Rectangle::new(
                        [(x + 0.1, y + 0.1), (x + 0.9, y + 0.9)],
                        RGBColor(255, 190, 110).filled(),
                    )
                }))
                .map_err(plot_error)?;
            let c = color(i);
            chart
                .draw_series(LineSeries::new(
                    panel.cells.iter().map(centre),
                    c.stroke_width(3),
                ))
                .map_err(plot_error)?;
            chart
                .draw_series(
                    panel
                        .collision_cells()
                        .map(|cell| Cross::new(centre(cell), 7, RED.stroke_width(3))),
                )
                .map_err(plot_error)?;
            draw_endpoints(&mut chart, self.start, self.goal, 6)?;
            // A drive that stops short of the goal ends in a black square: where it was trapped.
            if let Some(end) = panel.cells.last().filter(|&&c| c != self.goal) {
                let (x, y) = (end.x as f64, end.y as f64);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x + 0.05, y + 0.05), (x + 0.95, y + 0.95)],
                        BLACK.stroke_width(3),
                    )))
                    .map_err(plot_error)?;
            }
        }
        Ok(())
    }
}

const ANIMATION_COLUMNS: usize = 4;
const ANIMATION_PANEL: u32 = 250;
/// Frames shown after the last drive that reaches the goal has arrived.
const ANIMATION_HOLD: usize = 8;

/// Writes the drives of `figure` as an animated GIF, one frame per time step: every method's
/// robot (red on a step it collided) with its trail, and the movers where they are at that step.
/// It runs until the slowest drive that reaches the goal has arrived (trapped drives are shown
/// for that long), so the file stays small enough to share.
///
/// Every frame shares one 256-colour palette, learnt once (`color_quant`'s NeuQuant, which `gif`
/// uses too) from the first, middle and last frames: the frames are drawn from the same few
/// colours and their anti-aliased blends, so one palette fits all of them, colours do not shift
/// from frame to frame, and the palette is in the file once. A colour none of the three shows
/// (a collision's red, if no robot collides on them) takes its nearest entry. Learning a
/// palette for each frame, as `gif::Frame::from_rgb_speed` does, was 9% of a `reproduce
/// --quick`'s CPU time (perf). The frames are drawn, mapped to the palette and compressed in
/// parallel, a batch at a time to bound the memory, then written in order.
pub fn animate_drives(figure: &DriveFigure, path: &Path) -> Result<(), OutputError> {
    register_font();
    let arrival = figure
        .panels
        .iter()
        .filter(|p| p.cells.last() == Some(&figure.goal))
        .map(|p| p.cells.len() - 1)
        .max()
        .unwrap_or(0);
    let last = (arrival + ANIMATION_HOLD).min(figure.movers_at.len().saturating_sub(1));
    let rows = figure.panels.len().div_ceil(ANIMATION_COLUMNS).max(1);
    let size = (
        ANIMATION_PANEL * ANIMATION_COLUMNS as u32,
        40 + ANIMATION_PANEL * rows as u32,
    );
    let draw = |t: usize| -> Result<Vec<u8>, OutputError> {
        let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
            draw_frame(&root, figure, t, rows)?;
            root.present().map_err(plot_error)?;
        }
        Ok(rgb)
    };
    let mut sampled = vec![0, last / 2, last];
    sampled.dedup();
    let samples = sampled
        .into_par_iter()
        .map(draw)
        .collect::<Result<Vec<_>, _>>()?;
    let palette = Palette::learn(&samples.concat());
    let (width, height) = (size.0 as u16, size.1 as u16);
    let file = std::fs::File::create(path).map_err(io_at(path))?;
    let mut encoder =
        gif::Encoder::new(std::io::BufWriter::new(file), width, height, &palette.rgb())
            .map_err(plot_error)?;
    encoder
        .set_repeat(gif::Repeat::Infinite)
        .map_err(plot_error)?;
    let steps: Vec<usize> = (0..=last).collect();
    for batch in steps.chunks(ANIMATION_BATCH) {
        // Compressed in parallel too: LZW was a third of what was left on one thread.
        let frames = batch
            .par_iter()
            .map(|&t| {
                let indices = palette.indices(&draw(t)?);
                let mut frame = gif::Frame::from_indexed_pixels(width, height, &indices, None);
                frame.delay = ANIMATION_DELAY_CS;
                frame.make_lzw_pre_encoded();
                Ok(frame)
            })
            .collect::<Result<Vec<_>, OutputError>>()?;
        for frame in &frames {
            encoder
                .write_lzw_pre_encoded_frame(frame)
                .map_err(plot_error)?;
        }
    }
    encoder
        .into_inner()
        .map_err(plot_error)?
        .into_inner()
        .map_err(|e| io_at(path)(e.into_error()))?;
    Ok(())
}

/// Frames drawn and mapped at a time: ~2.4 MB of RGB each.
const ANIMATION_BATCH: usize = 32;
/// Hundredths of a second per frame.
const ANIMATION_DELAY_CS: u16 = 12;
/// NeuQuant's sampling factor (1 best, 30 fastest); plotters' GIF backend uses 10.
const GIF_SPEED: i32 = 10;

/// The animation's shared palette.
struct Palette(color_quant::NeuQuant);

impl Palette {
    /// Learns 256 colours from `rgb` pixels.
    fn learn(rgb: &[u8]) -> Self {
        let rgba: Vec<u8> = rgb
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 0xFF])
            .collect();
        Self(color_quant::NeuQuant::new(GIF_SPEED, 256, &rgba))
    }

    /// The palette as the GIF's global colour table.
    fn rgb(&self) -> Vec<u8> {
        self.0.color_map_rgb()
    }

    /// Each of the `rgb` pixels' nearest palette entry. A frame has a few thousand distinct
    /// colours among its ~800 000 pixels, most of them in runs of one colour, so each colour is
    /// searched for once and a run repeats the last answer.
    fn indices(&self, rgb: &[u8]) -> Vec<u8> {
        let mut known = std::collections::BTreeMap::new();
        let mut last = None;
        rgb.chunks_exact(3)
            .map(|p| {
                let colour = [p[0], p[1], p[2]];
                match last {
                    Some((seen, index)) if seen == colour => index,
                    _ => {
                        let index = *known.entry(colour).or_insert_with(|| {
                            self.0.index_of(&[colour[0], colour[1], colour[2], 0xFF]) as u8
                        });
                        last = Some((colour, index));
                        index
                    }
                }
            })
            .collect()
    }
}

/// Frame `t` of [`animate_drives`].
fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &DriveFigure,
    t: usize,
    rows: usize,
) -> Result<(), OutputError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(plot_error)?;
    let body = root
        .titled(
            &format!(
                "{}, seed 0, step {t}: robot blue (red on a collision), movers orange",
                figure.title_short()
            ),
            ("sans-serif", 16),
        )
        .map_err(plot_error)?;
    for (i, (panel, area)) in figure
        .panels
        .iter()
        .zip(body.split_evenly((rows, ANIMATION_COLUMNS)))
        .enumerate()
    {
        let method = panel.title.split(':').next().unwrap_or(&panel.title);
        let mut chart = map_chart(&area, &figure.grid, method, 12)?;
        let movers = figure.movers_at.get(t).map_or(&[][..], Vec::as_slice);
        chart
            .draw_series(movers.iter().map(|c| {
                let (x, y) = (c.x as f64, c.y as f64);
                Rectangle::new(
                    [(x, y), (x + 1.0, y + 1.0)],
                    RGBColor(245, 150, 30).filled(),
                )
            }))
            .map_err(plot_error)?;
        let now = t.min(panel.cells.len() - 1);
        chart
            .draw_series(LineSeries::new(
                panel.cells[..=now].iter().map(centre),
                color(i).stroke_width(2),
            ))
            .map_err(plot_error)?;
        draw_endpoints(&mut chart, figure.start, figure.goal, 4)?;
        let hit = t > 0 && now == t && panel.collision_steps.contains(&(t - 1));
        let robot = if hit { RED } else { RGBColor(40, 90, 220) };
        chart
            .draw_series(std::iter::once(Circle::new(
                centre(&panel.cells[now]),
                5,
                robot.filled(),
            )))
            .map_err(plot_error)?;
    }
    Ok(())
}

impl DriveFigure {
    /// The title up to its parenthesised legend, for the animation's frames.
    fn title_short(&self) -> &str {
        self.title.split(" (").next().unwrap_or(&self.title).trim()
    }
}

/// The map with paths drawn over it (Fig. 3).
#[derive(Debug, Clone)]
pub struct PathFigure {
    /// Title.
    pub title: String,
    /// The map.
    pub grid: Grid,
    /// Start and goal.
    pub start: Cell,
    /// Goal.
    pub goal: Cell,
    /// `(label, cells)`; an empty path is listed in the legend as failed.
    pub paths: Vec<(String, Vec<Cell>)>,
}

impl Figure for PathFigure {
    fn size(&self) -> (u32, u32) {
        (900, 900)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), OutputError>
    where
        DB::ErrorType: 'static,
    {
        let mut chart = map_chart(area, &self.grid, &self.title, 20)?;
        for (i, (label, cells)) in self.paths.iter().enumerate() {
            let c = color(i);
            // Offset each path a little so overlapping paths stay visible.
            let shift = (i as f64 - self.paths.len() as f64 / 2.0) * 0.08;
            let points: Vec<(f64, f64)> = cells
                .iter()
                .map(centre)
                .map(|(x, y)| (x + shift, y + shift))
                .collect();
            let legend = if cells.is_empty() {
                format!("{label} (greedy path fails)")
            } else {
                label.clone()
            };
            chart
                .draw_series(LineSeries::new(points, c.stroke_width(3)))
                .map_err(plot_error)?
                .label(legend)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                });
        }
        draw_endpoints(&mut chart, self.start, self.goal, 9)?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .legend_area_size(25)
            .draw()
            .map_err(plot_error)?;
        Ok(())
    }
}

/// Viridis-like colour of a value in [0, 1] (dark purple to yellow); the figures' and the
/// recording's heatmaps share it.
pub fn viridis(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let mix = |k: usize| (STOPS[i][k] + (STOPS[i + 1][k] - STOPS[i][k]) * f) as u8;
    [mix(0), mix(1), mix(2)]
}

/// Per learner a heatmap of values over the map (NaN on blocked cells), coloured by each cell's
/// rank within its panel, with a path drawn over it.
#[derive(Debug, Clone)]
pub struct ValueFigure {
    /// Title.
    pub title: String,
    /// The map.
    pub grid: Grid,
    /// Start cell.
    pub start: Cell,
    /// Goal cell.
    pub goal: Cell,
    /// `(caption, value per state, path)` per panel.
    pub panels: Vec<(String, Vec<f32>, Vec<Cell>)>,
}

/// Panels per row of a [`ValueFigure`].
const VALUE_COLUMNS: usize = 2;
const VALUE_PANEL: u32 = 560;

impl Figure for ValueFigure {
    fn size(&self) -> (u32, u32) {
        let rows = self.panels.len().div_ceil(VALUE_COLUMNS).max(1) as u32;
        (VALUE_PANEL * VALUE_COLUMNS as u32, VALUE_PANEL * rows + 40)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), OutputError>
    where
        DB::ErrorType: 'static,
    {
        let (top, body) = area.split_vertically(40);
        top.draw(&Text::new(
            self.title.clone(),
            (10, 12),
            ("sans-serif", 16).into_font(),
        ))
        .map_err(plot_error)?;
        let rows = self.panels.len().div_ceil(VALUE_COLUMNS).max(1);
        let cells = body.split_evenly((rows, VALUE_COLUMNS));
        for ((caption, values, path), panel) in self.panels.iter().zip(&cells) {
            let mut chart = map_chart(panel, &self.grid, caption, 16)?;
            // Colour by rank among the free cells: values span many orders of magnitude (γ^L
            // along a 300-step corridor) and a linear scale shows one bright cell.
            let mut sorted: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
            sorted.sort_by(f32::total_cmp);
            let last = sorted.len().saturating_sub(1).max(1) as f32;
            let rank = |v: f32| sorted.partition_point(|&x| x < v) as f32 / last;
            chart
                .draw_series(
                    values
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.is_finite())
                        .map(|(state, &v)| {
                            let c = self.grid.cell(state);
                            let [r, g, b] = viridis(rank(v));
                            let (x, y) = (c.x as f64, c.y as f64);
                            Rectangle::new([(x, y), (x + 1.0, y + 1.0)], RGBColor(r, g, b).filled())
                        }),
                )
                .map_err(plot_error)?;
            chart
                .draw_series(LineSeries::new(
                    path.iter().map(centre),
                    RGBColor(230, 60, 60).stroke_width(2),
                ))
                .map_err(plot_error)?;
            draw_endpoints(&mut chart, self.start, self.goal, 5)?;
        }
        Ok(())
    }
}

/// One bar: label, mean, CI low, CI high.
pub type Bar = (String, f64, f64, f64);

/// Horizontal bars with CI whiskers, one per labelled value (the ablation figure).
#[derive(Debug, Clone)]
pub struct BarFigure {
    /// Title.
    pub title: String,
    /// One panel per metric: `(axis label, [(bar label, mean, ci low, ci high)])`.
    pub panels: Vec<(String, Vec<Bar>)>,
    /// Panels per row.
    pub columns: usize,
}

impl BarFigure {
    fn grid(&self) -> (usize, usize) {
        let columns = self.columns.clamp(1, self.panels.len().max(1));
        (self.panels.len().div_ceil(columns).max(1), columns)
    }
}

impl Figure for BarFigure {
    fn size(&self) -> (u32, u32) {
        let bars = self.panels.first().map_or(1, |p| p.1.len()) as u32;
        let (rows, columns) = self.grid();
        let row_height = 34 * bars + if rows == 1 { 120 } else { 80 };
        (520 * columns as u32, row_height * rows as u32)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), OutputError>
    where
        DB::ErrorType: 'static,
    {
        let area = area
            .titled(&self.title, ("sans-serif", 22))
            .map_err(plot_error)?;
        let cells = area.split_evenly(self.grid());
        for ((axis, bars), cell) in self.panels.iter().zip(&cells) {
            let n = bars.len();
            let x_max = bars
                .iter()
                .map(|b| b.3.max(b.1))
                .filter(|v| v.is_finite())
                .fold(1e-9, f64::max)
                * 1.15;
            let mut chart = ChartBuilder::on(cell)
                .margin(10)
                .x_label_area_size(40)
                .build_cartesian_2d(0.0..x_max, 0.0..n as f64)
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .x_desc(axis)
                .y_labels(0)
                .label_style(("sans-serif", 12))
                .axis_desc_style(("sans-serif", 14))
                .draw()
                .map_err(plot_error)?;
            for (i, (label, mean, low, high)) in bars.iter().enumerate() {
                let y = (n - 1 - i) as f64;
                if mean.is_finite() {
                    let bar = Rectangle::new(
                        [(0.0, y + 0.15), (*mean, y + 0.85)],
                        color(i).mix(0.55).filled(),
                    );
                    chart
                        .draw_series(std::iter::once(bar))
                        .map_err(plot_error)?;
                }
                if low.is_finite() && high.is_finite() {
                    let whisker = PathElement::new(
                        vec![(*low, y + 0.5), (*high, y + 0.5)],
                        BLACK.stroke_width(2),
                    );
                    chart
                        .draw_series(std::iter::once(whisker))
                        .map_err(plot_error)?;
                }
                let text = if mean.is_finite() {
                    format!("{label}  {mean:.2}")
                } else {
                    format!("{label}  n/a")
                };
                let text = Text::new(text, (x_max * 0.01, y + 0.62), ("sans-serif", 12));
                chart
                    .draw_series(std::iter::once(text))
                    .map_err(plot_error)?;
            }
        }
        Ok(())
    }
}

/// A square matrix of probabilities with CIs, coloured from 0 (red) through ½ (white) to 1
/// (blue): the probability-of-improvement figure.
#[derive(Debug, Clone)]
pub struct MatrixFigure {
    /// Title.
    pub title: String,
    /// Row and column labels.
    pub labels: Vec<String>,
    /// `cells[row][column]`: (value, CI low, CI high); `None` on the diagonal.
    pub cells: Vec<Vec<Option<(f64, f64, f64)>>>,
}

/// Where the matrix starts: room for the row labels on the left and the column labels on top.
const MATRIX_LEFT: i32 = 230;
const MATRIX_TOP: i32 = 250;
const MATRIX_CELL: i32 = 84;

impl Figure for MatrixFigure {
    fn size(&self) -> (u32, u32) {
        let n = self.labels.len() as u32;
        (
            MATRIX_LEFT as u32 + MATRIX_CELL as u32 * n + 20,
            MATRIX_TOP as u32 + MATRIX_CELL as u32 * n + 30,
        )
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), OutputError>
    where
        DB::ErrorType: 'static,
    {
        let title = ("sans-serif", 18).into_font();
        area.draw(&Text::new(self.title.clone(), (10, 10), title))
            .map_err(plot_error)?;
        let label = ("sans-serif", 13).into_font();
        for (i, name) in self.labels.iter().enumerate() {
            let offset = MATRIX_CELL * i as i32;
            area.draw(&Text::new(
                name.clone(),
                (10, MATRIX_TOP + offset + MATRIX_CELL / 2 - 7),
                label.clone(),
            ))
            .map_err(plot_error)?;
            // Column labels, rotated to fit over narrow columns.
            let column = label
                .clone()
                .transform(FontTransform::Rotate270)
                .into_text_style(area);
            area.draw(&Text::new(
                name.clone(),
                (MATRIX_LEFT + offset + MATRIX_CELL / 2 - 7, MATRIX_TOP - 8),
                column,
            ))
            .map_err(plot_error)?;
        }
        for (row, values) in self.cells.iter().enumerate() {
            for (column, value) in values.iter().enumerate() {
                let x = MATRIX_LEFT + MATRIX_CELL * column as i32;
                let y = MATRIX_TOP + MATRIX_CELL * row as i32;
                let fill = value.map_or(RGBColor(230, 230, 230), |(p, _, _)| diverging(p));
                area.draw(&Rectangle::new(
                    [(x, y), (x + MATRIX_CELL, y + MATRIX_CELL)],
                    fill.filled(),
                ))
                .map_err(plot_error)?;
                area.draw(&Rectangle::new(
                    [(x, y), (x + MATRIX_CELL, y + MATRIX_CELL)],
                    WHITE.stroke_width(1),
                ))
                .map_err(plot_error)?;
                if let Some((p, low, high)) = value {
                    let big = ("sans-serif", 17).into_font();
                    let small = ("sans-serif", 11).into_font();
                    area.draw(&Text::new(format!("{p:.2}"), (x + 24, y + 24), big))
                        .map_err(plot_error)?;
                    area.draw(&Text::new(
                        format!("[{low:.2}, {high:.2}]"),
                        (x + 8, y + 50),
                        small,
                    ))
                    .map_err(plot_error)?;
                }
            }
        }
        Ok(())
    }
}

/// Red for 0, white for ½, blue for 1.
fn diverging(p: f64) -> RGBColor {
    let p = p.clamp(0.0, 1.0);
    let mix =
        |from: u8, to: u8, t: f64| (f64::from(from) + (f64::from(to) - f64::from(from)) * t) as u8;
    if p < 0.5 {
        let t = p / 0.5;
        RGBColor(mix(214, 255, t), mix(96, 255, t), mix(77, 255, t))
    } else {
        let t = (p - 0.5) / 0.5;
        RGBColor(mix(255, 67, t), mix(255, 147, t), mix(255, 195, t))
    }
}

#[cfg(test)]
mod tests {
    use qpath_environments::{Cell, Grid};

    use super::{
        ANIMATION_HOLD, Curve, DriveFigure, DrivePanel, Palette, animate_drives, coincides,
    };

    fn curve(points: &[(f64, f64)]) -> Curve {
        Curve {
            label: String::new(),
            xs: points.iter().map(|p| p.0).collect(),
            mean: points.iter().map(|p| p.1).collect(),
            low: vec![0.0; points.len()],
            high: vec![0.0; points.len()],
        }
    }

    #[test]
    fn curves_coincide_at_half_their_common_points() {
        let a = curve(&[(0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0)]);
        // Common xs 1, 2, 3 (and 5, which a lacks): equal at 1 and 3, so 2 of 3.
        let b = curve(&[(1.0, 2.0), (2.0, 9.0), (3.0, 4.0), (5.0, 0.0)]);
        // Common xs 1, 2, 3: equal at 2 only, 1 of 3.
        let c = curve(&[(1.0, 7.0), (2.0, 3.0), (3.0, 8.0)]);
        assert!(coincides(&a, &b));
        assert!(!coincides(&a, &c));
        assert!(!coincides(&a, &curve(&[(9.0, 1.0)])), "no common point");
        // The same points out of order take the scan, and agree.
        let shuffled = |k: &Curve| {
            let mut points: Vec<(f64, f64)> = k.xs.iter().copied().zip(k.mean.clone()).collect();
            points.reverse();
            curve(&points)
        };
        assert!(!shuffled(&b).xs.is_sorted());
        assert!(coincides(&a, &shuffled(&b)));
        assert!(!coincides(&a, &shuffled(&c)));
    }

    #[test]
    fn each_pixel_takes_its_nearest_palette_entry() {
        // Runs of one colour and colours that come back after others: the cache of the last
        // colour and of every colour seen must give what a search for each pixel gives.
        let colours = [
            [255, 255, 255],
            [0, 0, 0],
            [40, 90, 220],
            [230, 140, 30],
            [128, 128, 128],
        ];
        let rgb: Vec<u8> = (0..4000)
            .map(|i| colours[(i / 7 + i % 3) % colours.len()])
            .chain((0..200).map(|i| [i as u8, 255 - i as u8, 77]))
            .flatten()
            .collect();
        let palette = Palette::learn(&rgb);
        let indices = palette.indices(&rgb);
        assert_eq!(indices.len(), rgb.len() / 3);
        for (pixel, &index) in rgb.chunks_exact(3).zip(&indices) {
            let searched = palette.0.index_of(&[pixel[0], pixel[1], pixel[2], 0xFF]);
            assert_eq!(usize::from(index), searched, "pixel {pixel:?}");
        }
        // Five flat colours among 256 entries: each is in the palette as drawn, or within a few
        // levels of it.
        let table = palette.rgb();
        for colour in colours {
            let i = usize::from(palette.indices(&colour)[0]);
            let entry = &table[3 * i..3 * i + 3];
            let off = entry.iter().zip(colour).map(|(&a, b)| a.abs_diff(b)).max();
            assert!(off <= Some(8), "{colour:?} drawn as {entry:?}");
        }
    }

    #[test]
    fn the_animation_runs_until_the_last_arrival_on_one_palette() {
        let cell = |x, y| Cell { x, y };
        let arriving = DrivePanel {
            title: "arrives: 5 steps".to_string(),
            cells: (0..6).map(|x| cell(x, 0)).collect(),
            collision_steps: vec![2],
        };
        let trapped = DrivePanel {
            title: "trapped".to_string(),
            cells: vec![cell(0, 0); 30],
            collision_steps: Vec::new(),
        };
        let figure = DriveFigure {
            title: "test".to_string(),
            grid: Grid::open(6, 6),
            start: cell(0, 0),
            goal: cell(5, 0),
            tracks: vec![(0..6).map(|y| cell(3, y)).collect()],
            movers_at: (0..30).map(|t| vec![cell(3, t % 6)]).collect(),
            panels: vec![arriving, trapped],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("drive.gif");
        animate_drives(&figure, &path).unwrap();
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::Indexed);
        let mut decoder = options
            .read_info(std::fs::File::open(&path).unwrap())
            .unwrap();
        let palette = decoder.global_palette().unwrap().to_vec();
        assert_eq!(palette.len(), 256 * 3);
        assert_eq!((decoder.width(), decoder.height()), (1000, 290));
        let mut frames = Vec::new();
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert!(
                frame.palette.is_none(),
                "every frame uses the global palette"
            );
            frames.push(frame.buffer.to_vec());
        }
        // Frames 0 to the arrival at step 5, then the hold.
        assert_eq!(frames.len(), 5 + ANIMATION_HOLD + 1);
        // The background is white.
        let mut counts = [0usize; 256];
        frames[0].iter().for_each(|&i| counts[usize::from(i)] += 1);
        let background = (0..256).max_by_key(|&i| counts[i]).unwrap();
        assert!(
            palette[3 * background..3 * background + 3]
                .iter()
                .all(|&c| c >= 250)
        );
        // Blue (the robot) in every frame; reddish pixels (the collision mark and the red
        // robot) added once the robot has collided, on step 2.
        let count = |frame: &[u8], hue: fn(&[u8]) -> bool| {
            frame
                .iter()
                .filter(|&&i| hue(&palette[3 * usize::from(i)..][..3]))
                .count()
        };
        let red: fn(&[u8]) -> bool = |c| c[0] > 180 && c[1] < 80 && c[2] < 80;
        let blue: fn(&[u8]) -> bool = |c| c[2] > 180 && c[0] < 100;
        assert!(frames.iter().all(|f| count(f, blue) > 0));
        assert!(count(&frames[3], red) > count(&frames[0], red));
    }
}
