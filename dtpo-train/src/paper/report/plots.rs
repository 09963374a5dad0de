//! The report's charts, drawn with plotters into an SVG and a PNG each (no C dependencies: the
//! PNG's text is rasterized by ab_glyph from the bundled DejaVu Sans).

use super::stats::BoxStats;
use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// DejaVu Sans (Bitstream Vera licence, `assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
/// The family every text style names.
pub(crate) const SANS: &str = "sans-serif";

/// Registers the bundled font as `sans-serif` (once; plotters' ab_glyph backend has no system fonts).
pub(crate) fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut ok = true;
    ONCE.call_once(|| {
        ok = plotters::style::register_font(SANS, FontStyle::Normal, FONT).is_ok();
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the bundled font could not be loaded"))
    }
}

/// Text width and height in pixels, as both backends lay it out.
pub(crate) fn text_size(text: &str, px: u32) -> (u32, u32) {
    (SANS, px)
        .into_font()
        .box_size(text)
        .unwrap_or((text.len() as u32 * px / 2, px))
}

/// Colour-blind-safe palette (seaborn "colorblind").
pub(crate) const BLUE: RGBColor = RGBColor(0x01, 0x73, 0xb2);
pub(crate) const ORANGE: RGBColor = RGBColor(0xde, 0x8f, 0x05);
pub(crate) const GREEN: RGBColor = RGBColor(0x02, 0x9e, 0x73);
pub(crate) const RED: RGBColor = RGBColor(0xd5, 0x5e, 0x00);
pub(crate) const PURPLE: RGBColor = RGBColor(0xcc, 0x78, 0xbc);
pub(crate) const BROWN: RGBColor = RGBColor(0xca, 0x91, 0x61);
pub(crate) const GREY: RGBColor = RGBColor(0x60, 0x60, 0x60);
/// Further series cycle through these.
pub(crate) const PALETTE: [RGBColor; 6] = [BLUE, ORANGE, GREEN, RED, PURPLE, BROWN];

/// Something drawn into both an SVG and a PNG.
pub(crate) trait Figure {
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draws onto `root` (already white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static;
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e:?}")
}

/// Writes `dir/stem.svg` and `dir/stem.png`; returns their paths (PNG first).
pub(crate) fn save<F: Figure>(fig: &F, dir: &Path, stem: &str) -> Result<(PathBuf, PathBuf)> {
    register_font()?;
    let size = fig.size();
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(|e| anyhow!("{}: {e:?}", svg.display()))?;
    }
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(|e| anyhow!("{}: {e:?}", png.display()))?;
    }
    Ok((png, svg))
}

/// Draws the notes (evaluation protocol etc.) as lines of small text at the bottom of `area`.
fn draw_notes<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, notes: &[String]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let style = (SANS, 14).into_font().color(&GREY);
    for (i, n) in notes.iter().enumerate() {
        area.draw(&Text::new(n.as_str(), (14, 4 + 19 * i as i32), style.clone()))
            .map_err(err)?;
    }
    Ok(())
}

fn notes_height(notes: &[String]) -> u32 {
    if notes.is_empty() {
        0
    } else {
        10 + 19 * notes.len() as u32
    }
}

/// A tick label without trailing zeros.
pub(crate) fn tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let s = if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    };
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// The y range of `values`, padded by 5 % (not above 0 when every value is ≤ 0, as returns are).
fn y_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) };
    let mut top = hi + 0.05 * span;
    if hi <= 0.0 && top > 0.0 {
        top = if hi < 0.0 { 0.0 } else { 0.02 * span };
    }
    (lo - 0.05 * span, top)
}

/// What a legend entry shows beside its text.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Swatch {
    /// A line, solid or dashed, optionally over a shaded band.
    Line { color: RGBColor, dashed: bool, band: bool },
    /// A dotted grey reference line.
    Reference,
    /// A filled box.
    Box(RGBColor),
    /// A dot.
    Dot(RGBColor),
    /// A cross.
    Cross,
}

const LEGEND_ROW: i32 = 22;

/// Legend entries laid out in columns below the chart, so that they never cover data.
struct Legend<'a> {
    entries: &'a [(Swatch, String)],
    columns: usize,
    column_px: i32,
}

impl<'a> Legend<'a> {
    fn new(entries: &'a [(Swatch, String)], width: u32) -> Self {
        let widest = entries.iter().map(|(_, t)| text_size(t, 15).0).max().unwrap_or(0) as i32 + 52;
        let columns = ((width as i32 - 80) / widest.max(1)).clamp(1, 3) as usize;
        let column_px = (width as i32 - 80) / columns as i32;
        Legend {
            entries,
            columns,
            column_px,
        }
    }

    fn height(&self) -> u32 {
        if self.entries.is_empty() {
            return 0;
        }
        (self.entries.len().div_ceil(self.columns) as i32 * LEGEND_ROW + 8) as u32
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let font = (SANS, 15).into_font().color(&BLACK);
        for (i, (swatch, text)) in self.entries.iter().enumerate() {
            let (row, col) = ((i / self.columns) as i32, (i % self.columns) as i32);
            let x = 80 + col * self.column_px;
            let y = 4 + row * LEGEND_ROW + LEGEND_ROW / 2;
            let line = |c: RGBColor| vec![(x, y), (x + 30, y)].into_iter().map(move |p| (p, c));
            match *swatch {
                Swatch::Line { color, dashed, band } => {
                    if band {
                        area.draw(&Rectangle::new([(x, y - 7), (x + 30, y + 7)], color.mix(0.2).filled()))
                            .map_err(err)?;
                    }
                    let pts: Vec<(i32, i32)> = line(color).map(|(p, _)| p).collect();
                    if dashed {
                        area.draw(&DashedPathElement::new(pts, 6, 4, color.stroke_width(2)))
                            .map_err(err)?;
                    } else {
                        area.draw(&PathElement::new(pts, color.stroke_width(2))).map_err(err)?;
                    }
                }
                Swatch::Reference => {
                    let pts: Vec<(i32, i32)> = line(BLACK).map(|(p, _)| p).collect();
                    area.draw(&DashedPathElement::new(pts, 2, 4, BLACK.mix(0.6)))
                        .map_err(err)?;
                }
                Swatch::Box(color) => {
                    area.draw(&Rectangle::new(
                        [(x + 4, y - 7), (x + 26, y + 7)],
                        color.mix(0.35).filled(),
                    ))
                    .map_err(err)?;
                    area.draw(&Rectangle::new(
                        [(x + 4, y - 7), (x + 26, y + 7)],
                        color.stroke_width(1),
                    ))
                    .map_err(err)?;
                }
                Swatch::Dot(color) => {
                    area.draw(&Circle::new((x + 15, y), 4, color.filled())).map_err(err)?;
                }
                Swatch::Cross => {
                    area.draw(&Cross::new((x + 15, y), 6, BLACK.stroke_width(2)))
                        .map_err(err)?;
                }
            }
            area.draw(&Text::new(
                text.as_str(),
                (x + 38, y),
                font.clone().pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Left,
                    plotters::style::text_anchor::VPos::Center,
                )),
            ))
            .map_err(err)?;
        }
        Ok(())
    }
}

/// Splits `root` into the chart, the legend strip and the notes strip.
#[allow(clippy::type_complexity)]
fn layout<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    legend: &Legend<'_>,
    notes: &[String],
) -> Result<(DrawingArea<DB, Shift>, DrawingArea<DB, Shift>)>
where
    DB::ErrorType: 'static,
{
    let (_, h) = root.dim_in_pixel();
    let (upper, rest) = root.split_vertically(h - legend.height() - notes_height(notes));
    let (legend_area, notes_area) = rest.split_vertically(legend.height());
    draw_notes(&notes_area, notes)?;
    Ok((upper, legend_area))
}

/// One line of a curve chart.
#[derive(Clone, Debug)]
pub(crate) struct Line {
    pub label: String,
    pub color: RGBColor,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Lower and upper edges of a shaded band (mean ± s.e.).
    pub band: Option<(Vec<f64>, Vec<f64>)>,
    pub dashed: bool,
}

/// Return against timesteps or seconds.
#[derive(Clone, Debug)]
pub(crate) struct CurveChart {
    pub title: String,
    pub x_desc: String,
    pub y_desc: String,
    /// Plotted x = data x / `x_scale`.
    pub x_scale: f64,
    pub lines: Vec<Line>,
    /// A dotted horizontal reference line and its legend label.
    pub hline: Option<(f64, String)>,
    pub notes: Vec<String>,
}

/// A scale for x values up to `max`, and its unit's name: (divisor, "millions of …").
pub(crate) fn x_scale(max: f64, unit: &str) -> (f64, String) {
    if max >= 2e6 {
        (1e6, format!("millions of {unit}"))
    } else if max >= 2e4 {
        (1e3, format!("thousands of {unit}"))
    } else {
        (1.0, unit.to_owned())
    }
}

impl CurveChart {
    fn legend_entries(&self) -> Vec<(Swatch, String)> {
        let mut e: Vec<(Swatch, String)> = self
            .lines
            .iter()
            .map(|l| {
                (
                    Swatch::Line {
                        color: l.color,
                        dashed: l.dashed,
                        band: l.band.is_some(),
                    },
                    l.label.clone(),
                )
            })
            .collect();
        e.extend(self.hline.as_ref().map(|(_, t)| (Swatch::Reference, t.clone())));
        e
    }
}

const WIDTH: u32 = 1100;

impl Figure for CurveChart {
    fn size(&self) -> (u32, u32) {
        let entries = self.legend_entries();
        let legend = Legend::new(&entries, WIDTH);
        (WIDTH, 600 + legend.height() + notes_height(&self.notes))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let entries = self.legend_entries();
        let legend = Legend::new(&entries, WIDTH);
        let (upper, legend_area) = layout(root, &legend, &self.notes)?;
        legend.draw(&legend_area)?;
        let s = self.x_scale;
        let xs = self.lines.iter().flat_map(|l| l.x.iter().map(|x| x / s));
        let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let (x0, x1) = if x0.is_finite() {
            (x0.min(0.0), x1.max(x0 + 1e-9))
        } else {
            (0.0, 1.0)
        };
        let values = self.lines.iter().flat_map(|l| {
            l.y.iter()
                .chain(l.band.iter().flat_map(|(lo, hi)| lo.iter().chain(hi)))
                .copied()
        });
        let (y0, y1) = y_range(values.chain(self.hline.as_ref().map(|h| h.0)));
        let mut chart = ChartBuilder::on(&upper)
            .caption(&self.title, (SANS, 24))
            .margin(18)
            .x_label_area_size(58)
            .y_label_area_size(86)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_desc)
            .y_desc(&self.y_desc)
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .label_style((SANS, 15))
            .axis_desc_style((SANS, 17))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(err)?;
        for l in &self.lines {
            if let Some((lo, hi)) = &l.band {
                let mut poly: Vec<(f64, f64)> = l.x.iter().zip(hi).map(|(x, y)| (x / s, *y)).collect();
                poly.extend(l.x.iter().zip(lo).rev().map(|(x, y)| (x / s, *y)));
                chart
                    .draw_series(std::iter::once(Polygon::new(poly, l.color.mix(0.2).filled())))
                    .map_err(err)?;
            }
        }
        for l in &self.lines {
            let pts: Vec<(f64, f64)> = l.x.iter().zip(&l.y).map(|(x, y)| (x / s, *y)).collect();
            let color = l.color;
            if l.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 7, 5, color.mix(0.9).stroke_width(2)))
                    .map_err(err)?;
            } else if pts.len() == 1 {
                chart
                    .draw_series(std::iter::once(Circle::new(pts[0], 4, color.filled())))
                    .map_err(err)?;
            } else {
                chart
                    .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                    .map_err(err)?;
            }
        }
        if let Some((y, _)) = &self.hline {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x0, *y), (x1, *y)],
                    2,
                    4,
                    BLACK.mix(0.6).stroke_width(1),
                ))
                .map_err(err)?;
        }
        Ok(())
    }
}

/// One box (and its dots) of a box chart.
#[derive(Clone, Debug)]
pub(crate) struct BoxItem {
    /// Index into the categories.
    pub category: usize,
    /// Per-episode returns pooled over seeds.
    pub stats: Option<BoxStats>,
    /// Per-seed final mean returns.
    pub seed_means: Vec<f64>,
    /// The paper's mean for this category.
    pub paper: Option<f64>,
}

/// One colour of boxes.
#[derive(Clone, Debug)]
pub(crate) struct BoxSeries {
    pub label: String,
    pub color: RGBColor,
    pub items: Vec<BoxItem>,
}

/// Box plots per category (Figure 3).
#[derive(Clone, Debug)]
pub(crate) struct BoxChart {
    pub title: String,
    pub x_desc: String,
    pub y_desc: String,
    pub categories: Vec<String>,
    pub series: Vec<BoxSeries>,
    pub notes: Vec<String>,
}

impl BoxChart {
    fn legend_entries(&self) -> Vec<(Swatch, String)> {
        let mut e = Vec::new();
        for s in &self.series {
            e.push((Swatch::Box(s.color), format!("{}: per-episode returns", s.label)));
            e.push((
                Swatch::Dot(dot_color(s.color)),
                format!("{}: per-seed mean return", s.label),
            ));
        }
        if self.series.iter().any(|s| s.items.iter().any(|i| i.paper.is_some())) {
            e.push((Swatch::Cross, "paper's mean over seeds (Tables 1-2)".into()));
        }
        e
    }
}

fn dot_color(c: RGBColor) -> RGBColor {
    RGBColor(c.0 / 2, c.1 / 2, c.2 / 2)
}

impl Figure for BoxChart {
    fn size(&self) -> (u32, u32) {
        let entries = self.legend_entries();
        let legend = Legend::new(&entries, WIDTH);
        (WIDTH, 600 + legend.height() + notes_height(&self.notes))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let entries = self.legend_entries();
        let legend = Legend::new(&entries, WIDTH);
        let (upper, legend_area) = layout(root, &legend, &self.notes)?;
        legend.draw(&legend_area)?;
        let n = self.categories.len().max(1);
        let groups = self.series.len().max(1);
        let width = (0.7 / groups as f64).min(0.5);
        let offset = |g: usize| (g as f64 - (groups as f64 - 1.0) / 2.0) * width * 1.15;
        let values = self.series.iter().flat_map(|s| {
            s.items.iter().flat_map(|i| {
                i.stats
                    .iter()
                    .flat_map(|b| [b.whisker_lo, b.whisker_hi])
                    .chain(i.seed_means.iter().copied())
                    .chain(i.paper)
            })
        });
        let (y0, y1) = y_range(values.collect::<Vec<_>>().into_iter());
        let xr = -0.5..n as f64 - 0.5;
        let mut chart = ChartBuilder::on(&upper)
            .caption(&self.title, (SANS, 24))
            .margin(18)
            .x_label_area_size(58)
            .y_label_area_size(86)
            .build_cartesian_2d(xr, y0..y1)
            .map_err(err)?;
        let cats = &self.categories;
        let fmt = |v: &f64| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 {
                cats.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_desc(&self.x_desc)
            .y_desc(&self.y_desc)
            .x_label_formatter(&fmt)
            .y_label_formatter(&|v| tick(*v))
            .label_style((SANS, 15))
            .axis_desc_style((SANS, 17))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(err)?;
        let mut paper_points = Vec::new();
        for (g, s) in self.series.iter().enumerate() {
            let color = s.color;
            let dx = offset(g);
            let boxes: Vec<(f64, BoxStats)> = s
                .items
                .iter()
                .filter_map(|i| Some((i.category as f64 + dx, i.stats?)))
                .collect();
            let half = width / 2.0;
            chart
                .draw_series(
                    boxes
                        .iter()
                        .map(|(x, b)| Rectangle::new([(x - half, b.q1), (x + half, b.q3)], color.mix(0.35).filled())),
                )
                .map_err(err)?;
            chart
                .draw_series(
                    boxes
                        .iter()
                        .map(|(x, b)| Rectangle::new([(x - half, b.q1), (x + half, b.q3)], color.stroke_width(1))),
                )
                .map_err(err)?;
            for (x, b) in &boxes {
                let cap = half * 0.5;
                let lines = [
                    vec![(x - half, b.median), (x + half, b.median)],
                    vec![(*x, b.q3), (*x, b.whisker_hi)],
                    vec![(*x, b.q1), (*x, b.whisker_lo)],
                    vec![(x - cap, b.whisker_hi), (x + cap, b.whisker_hi)],
                    vec![(x - cap, b.whisker_lo), (x + cap, b.whisker_lo)],
                ];
                for (i, pts) in lines.into_iter().enumerate() {
                    let width = if i == 0 { 3 } else { 1 };
                    chart
                        .draw_series(std::iter::once(PathElement::new(pts, color.stroke_width(width))))
                        .map_err(err)?;
                }
            }
            let dots: Vec<(f64, f64)> = s
                .items
                .iter()
                .flat_map(|i| {
                    let m = i.seed_means.len();
                    let x = i.category as f64 + dx;
                    i.seed_means.iter().enumerate().map(move |(j, y)| {
                        let jitter = if m > 1 {
                            -0.3 + 0.6 * j as f64 / (m - 1) as f64
                        } else {
                            0.0
                        };
                        (x + jitter * half, *y)
                    })
                })
                .collect();
            let dc = dot_color(color);
            chart
                .draw_series(dots.iter().map(|p| Circle::new(*p, 4, dc.filled())))
                .map_err(err)?;
            paper_points.extend(s.items.iter().filter_map(|i| Some((i.category as f64 + dx, i.paper?))));
        }
        chart
            .draw_series(paper_points.iter().map(|p| Cross::new(*p, 7, BLACK.stroke_width(2))))
            .map_err(err)?;
        Ok(())
    }
}

/// One leaf budget of a size chart: its seeds' returns.
#[derive(Clone, Debug)]
pub(crate) struct SizePoint {
    /// The leaf budget (`--max-leaf-nodes`).
    pub leaves: usize,
    /// One return per seed.
    pub returns: Vec<f64>,
}

/// Return against the leaf budget on a log2 axis: a dot per seed, a line through the medians
/// and a dotted target line (the size study, `report --table sizes --figures`).
#[derive(Clone, Debug)]
pub(crate) struct SizeChart {
    pub title: String,
    pub y_desc: String,
    /// By leaf budget, ascending.
    pub points: Vec<SizePoint>,
    /// A dotted horizontal line at a target return and its legend label.
    pub target: Option<(f64, String)>,
    pub notes: Vec<String>,
}

impl SizeChart {
    fn legend_entries(&self) -> Vec<(Swatch, String)> {
        let mut e = vec![
            (Swatch::Dot(dot_color(BLUE)), "one seed's held-out return".to_owned()),
            (
                Swatch::Line {
                    color: BLUE,
                    dashed: false,
                    band: false,
                },
                "median over seeds".to_owned(),
            ),
        ];
        e.extend(self.target.as_ref().map(|(_, t)| (Swatch::Reference, t.clone())));
        e
    }
}

/// The median of the finite values of `x`; NaN for none.
fn median_of(x: &[f64]) -> f64 {
    let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    super::stats::median(&finite)
}

impl Figure for SizeChart {
    fn size(&self) -> (u32, u32) {
        let entries = self.legend_entries();
        let legend = Legend::new(&entries, WIDTH);
        (WIDTH, 600 + legend.height() + notes_height(&self.notes))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let entries = self.legend_entries();
        let legend = Legend::new(&entries, WIDTH);
        let (upper, legend_area) = layout(root, &legend, &self.notes)?;
        legend.draw(&legend_area)?;
        let log2 = |l: usize| (l.max(1) as f64).log2();
        let (lo, hi) = self
            .points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(log2(p.leaves)), b.max(log2(p.leaves)))
            });
        let (lo, hi) = if lo.is_finite() {
            (lo.floor(), hi.ceil())
        } else {
            (1.0, 5.0)
        };
        let values = self.points.iter().flat_map(|p| p.returns.iter().copied());
        let (y0, y1) = y_range(values.chain(self.target.as_ref().map(|t| t.0)));
        let mut chart = ChartBuilder::on(&upper)
            .caption(&self.title, (SANS, 24))
            .margin(18)
            .x_label_area_size(58)
            .y_label_area_size(86)
            .build_cartesian_2d(lo - 0.5..hi + 0.5, y0..y1)
            .map_err(err)?;
        // Ticks at the powers of two only, labelled with the leaf count.
        let fmt = |v: &f64| {
            let k = v.round();
            if (v - k).abs() < 1e-6 && k >= 0.0 {
                format!("{}", 1u64 << (k as u32).min(63))
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels((hi - lo) as usize + 2)
            .x_desc("leaf budget (--max-leaf-nodes, log2 scale)")
            .y_desc(&self.y_desc)
            .x_label_formatter(&fmt)
            .y_label_formatter(&|v| tick(*v))
            .label_style((SANS, 15))
            .axis_desc_style((SANS, 17))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(err)?;
        let medians: Vec<(f64, f64)> = self
            .points
            .iter()
            .map(|p| (log2(p.leaves), median_of(&p.returns)))
            .filter(|(_, y)| y.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(medians.clone(), BLUE.stroke_width(2)))
            .map_err(err)?;
        chart
            .draw_series(medians.iter().map(|p| Circle::new(*p, 3, BLUE.filled())))
            .map_err(err)?;
        let dots: Vec<(f64, f64)> = self
            .points
            .iter()
            .flat_map(|p| {
                let m = p.returns.len();
                let x = log2(p.leaves);
                p.returns.iter().enumerate().map(move |(j, y)| {
                    let jitter = if m > 1 {
                        -0.08 + 0.16 * j as f64 / (m - 1) as f64
                    } else {
                        0.0
                    };
                    (x + jitter, *y)
                })
            })
            .filter(|(_, y)| y.is_finite())
            .collect();
        let dc = dot_color(BLUE);
        chart
            .draw_series(dots.iter().map(|p| Circle::new(*p, 5, dc.filled())))
            .map_err(err)?;
        if let Some((y, _)) = &self.target {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(lo - 0.5, *y), (hi + 0.5, *y)],
                    2,
                    4,
                    BLACK.mix(0.6).stroke_width(1),
                ))
                .map_err(err)?;
        }
        Ok(())
    }
}
