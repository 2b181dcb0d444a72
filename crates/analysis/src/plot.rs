//! Figures as data, rendered with plotters to SVG (a string, for inlining) and PNG (a file),
//! and written as CSV (the numbers behind the figure).
//!
//! A [`Figure`] is a grid of [`Panel`]s; a panel has axes (linear or log10, with labels that
//! carry units), [`Series`] (lines, dashed lines, markers, error bars, filled bands) and an
//! optional inset panel. Log axes are drawn by plotting log10 of the data on a linear axis
//! and labelling the ticks with powers of ten, so every panel has one coordinate type.
//! Text uses the DejaVu Sans font embedded in the binary (no system fonts).

use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Once;

/// Marker shape of a point series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    /// Filled circle.
    Dot,
    /// Open circle.
    Circle,
    /// ×.
    Cross,
    /// Filled triangle pointing up.
    TriangleUp,
    /// Open triangle pointing down (drawn as an open circle-free triangle).
    TriangleDown,
    /// Filled square.
    Square,
}

/// How a series is drawn.
#[derive(Clone, Debug, PartialEq)]
pub enum Style {
    /// A solid polyline.
    Line,
    /// A solid polyline of a width (pixels), for transition diagrams.
    Thick(u32),
    /// A dashed polyline.
    Dashed,
    /// A staircase through the points (for CDFs and histograms).
    Step,
    /// Markers of a size (pixels).
    Points(Marker, u32),
    /// Markers with vertical error bars (`Series::err` holds (lo, hi)).
    ErrorBars(Marker),
    /// A filled band between `Series::err` lower values and the points' y (stacked areas).
    Band,
}

/// One data series.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label (empty: no legend entry).
    pub label: String,
    /// Colour (r, g, b).
    pub color: (u8, u8, u8),
    /// Drawing style.
    pub style: Style,
    /// Points (x, y) in data units.
    pub points: Vec<(f64, f64)>,
    /// Per point (lower, upper) values: error bars, or the lower edge of a band (upper unused).
    pub err: Vec<(f64, f64)>,
}

impl Series {
    /// A series of a style.
    pub fn new(
        label: impl Into<String>,
        color: (u8, u8, u8),
        style: Style,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Self {
            label: label.into(),
            color,
            style,
            points,
            err: Vec::new(),
        }
    }
    /// With per-point (lower, upper) values.
    pub fn with_err(mut self, err: Vec<(f64, f64)>) -> Self {
        self.err = err;
        self
    }
}

/// A text annotation at a position in data units.
#[derive(Clone, Debug, PartialEq)]
pub struct Note {
    /// Position (x, y) in data units.
    pub at: (f64, f64),
    /// Text.
    pub text: String,
}

/// A corner of a panel's axes (where its legend goes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Corner {
    /// Upper left.
    UpperLeft,
    /// Upper right.
    UpperRight,
    /// Lower left.
    LowerLeft,
    /// Lower right (the default).
    #[default]
    LowerRight,
}

/// One set of axes.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// x-axis label with units.
    pub x_label: String,
    /// y-axis label with units.
    pub y_label: String,
    /// log10 x axis.
    pub x_log: bool,
    /// log10 y axis.
    pub y_log: bool,
    /// Fixed x range (data units) or automatic.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (data units) or automatic.
    pub y_range: Option<(f64, f64)>,
    /// The series.
    pub series: Vec<Series>,
    /// Text annotations.
    pub notes: Vec<Note>,
    /// Preferred legend position (inside the axes). The legend goes to another corner if
    /// this one would cover data, and the y range grows to make room if every corner would
    /// (see `place_legend`).
    pub legend: Corner,
    /// An inset panel, drawn in the upper-left or lower-right quarter (see `inset_upper_left`).
    pub inset: Option<Box<Panel>>,
    /// Whether the inset sits in the upper left (else lower right).
    pub inset_upper_left: bool,
}

/// A figure: panels in a grid of `cols` columns.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// File stem (e.g. `fig03-cdf-gamma`).
    pub name: String,
    /// The paper's figure label(s) this corresponds to.
    pub paper_label: String,
    /// Heading.
    pub title: String,
    /// Caption: what is plotted, from how many packings, which estimator.
    pub caption: String,
    /// Panels.
    pub panels: Vec<Panel>,
    /// Columns of the panel grid.
    pub cols: usize,
}

/// Error while rendering or writing a figure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters failed.
    #[error("figure {figure}: drawing failed: {message}")]
    Draw {
        /// Figure name.
        figure: String,
        /// plotters' message.
        message: String,
    },
    /// Writing a file failed.
    #[error("figure {figure}: cannot write {path}: {source}")]
    Write {
        /// Figure name.
        figure: String,
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
}

static FONT: Once = Once::new();

/// Register the embedded DejaVu Sans as plotters' "sans-serif" (once per process).
pub fn register_font() {
    FONT.call_once(|| {
        // The font is embedded and valid; a failure would leave plotters without glyphs,
        // which the report tests would catch (blank PNGs).
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// A palette of `n` distinguishable colours along a viridis-like ramp (dark blue → green →
/// yellow-green), for one colour per N or per P.
pub fn palette(i: usize, n: usize) -> (u8, u8, u8) {
    const STOPS: [(f64, f64, f64); 6] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (190.0, 200.0, 40.0),
        (230.0, 150.0, 20.0),
    ];
    let t = if n <= 1 {
        0.0
    } else {
        i as f64 / (n - 1) as f64
    };
    let s = t * (STOPS.len() - 1) as f64;
    let k = (s.floor() as usize).min(STOPS.len() - 2);
    let f = s - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    (
        (a.0 + f * (b.0 - a.0)) as u8,
        (a.1 + f * (b.1 - a.1)) as u8,
        (a.2 + f * (b.2 - a.2)) as u8,
    )
}

/// Named colours used across figures.
pub mod colors {
    /// Black.
    pub const BLACK: (u8, u8, u8) = (0, 0, 0);
    /// Grey.
    pub const GREY: (u8, u8, u8) = (128, 128, 128);
    /// Blue (break).
    pub const BLUE: (u8, u8, u8) = (31, 119, 180);
    /// Red (make).
    pub const RED: (u8, u8, u8) = (214, 39, 40);
    /// Light red (make with rattler).
    pub const PINK: (u8, u8, u8) = (240, 140, 140);
    /// Green.
    pub const GREEN: (u8, u8, u8) = (44, 160, 44);
    /// Purple.
    pub const PURPLE: (u8, u8, u8) = (148, 103, 189);
    /// Orange.
    pub const ORANGE: (u8, u8, u8) = (255, 127, 14);
}

impl Figure {
    /// Pixel size of the figure.
    pub fn size(&self) -> (u32, u32) {
        let cols = self.cols.max(1).min(self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols).max(1);
        (520 * cols as u32, 420 * rows as u32)
    }

    /// Render to an SVG document.
    pub fn to_svg(&self) -> Result<String, PlotError> {
        register_font();
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, self.size()).into_drawing_area();
            self.draw(&root)?;
        }
        Ok(s)
    }

    /// Render to a PNG file.
    pub fn write_png(&self, path: &Path) -> Result<(), PlotError> {
        register_font();
        let root = BitMapBackend::new(path, self.size()).into_drawing_area();
        self.draw(&root)?;
        root.present().map_err(|e| self.err(e))?;
        Ok(())
    }

    /// The numbers behind the figure as CSV: one row per point, columns
    /// panel, series, x, y, lower, upper.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("panel,series,x,y,lower,upper\n");
        let write_panel = |title: &str, p: &Panel, s: &mut String| {
            for se in &p.series {
                for (k, (x, y)) in se.points.iter().enumerate() {
                    let (lo, hi) = se.err.get(k).copied().unwrap_or((f64::NAN, f64::NAN));
                    let _ = writeln!(
                        s,
                        "{},{},{},{},{},{}",
                        csv_field(title),
                        csv_field(&se.label),
                        csv_num(*x),
                        csv_num(*y),
                        csv_num(lo),
                        csv_num(hi)
                    );
                }
            }
        };
        for (i, p) in self.panels.iter().enumerate() {
            let t = if p.title.is_empty() {
                format!("panel {}", i + 1)
            } else {
                p.title.clone()
            };
            write_panel(&t, p, &mut s);
            if let Some(ins) = &p.inset {
                write_panel(&format!("{t} (inset)"), ins, &mut s);
            }
        }
        s
    }

    fn err<E: std::fmt::Display>(&self, e: E) -> PlotError {
        PlotError::Draw {
            figure: self.name.clone(),
            message: e.to_string(),
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        root.fill(&WHITE).map_err(|e| self.err(e))?;
        let cols = self.cols.max(1).min(self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols).max(1);
        let areas = root.split_evenly((rows, cols));
        for (p, a) in self.panels.iter().zip(areas.iter()) {
            draw_panel(a, p, 15).map_err(|e| self.err(e))?;
            if let Some(ins) = &p.inset {
                let (w, h) = a.dim_in_pixel();
                let (iw, ih) = (w * 34 / 100, h * 32 / 100);
                let (x0, y0) = if p.inset_upper_left {
                    (w * 19 / 100, h * 6 / 100)
                } else {
                    (w - iw - w * 4 / 100, h - ih - h * 20 / 100)
                };
                let sub = a.clone().shrink((x0, y0), (iw, ih));
                sub.fill(&WHITE).map_err(|e| self.err(e))?;
                draw_panel(&sub, ins, 11).map_err(|e| self.err(e))?;
            }
        }
        Ok(())
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn csv_num(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x:e}")
    }
}

/// Transform a value to axis coordinates (log10 on log axes; None if not drawable).
fn tr(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() {
        return None;
    }
    if log {
        (v > 0.0).then(|| v.log10())
    } else {
        Some(v)
    }
}

/// Range of the transformed data of a panel's series, padded.
fn auto_range(p: &Panel, x: bool) -> (f64, f64) {
    let log = if x { p.x_log } else { p.y_log };
    if let Some((a, b)) = if x { p.x_range } else { p.y_range } {
        if let (Some(a), Some(b)) = (tr(a, log), tr(b, log)) {
            return (a, b);
        }
    }
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in &p.series {
        for (k, (px, py)) in s.points.iter().enumerate() {
            let mut vals = vec![if x { *px } else { *py }];
            if !x {
                if let Some((l, h)) = s.err.get(k) {
                    vals.push(*l);
                    if s.style != Style::Band {
                        vals.push(*h);
                    }
                }
            }
            for v in vals.into_iter().filter_map(|v| tr(v, log)) {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return if log { (-1.0, 1.0) } else { (0.0, 1.0) };
    }
    if hi - lo < 1e-12 {
        let d = if log { 0.5 } else { lo.abs().max(1e-12) * 0.1 };
        return (lo - d, hi + d);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Tick label. On a log axis spanning two or more decades (`decades`, ticks on integer
/// exponents) a power of ten; on a narrower log axis every tick as a decimal with two
/// significant digits, so that one axis never mixes "10⁻¹" with "0.16"; a short number on a
/// linear axis.
fn tick_label(v: f64, log: bool, decades: bool) -> String {
    if log {
        let r = v.round();
        if decades && (v - r).abs() < 1e-6 {
            return format!("10{}", superscript(r as i64));
        }
        return sig2(10f64.powf(v));
    }
    short_num(v)
}

/// Two significant digits (for ticks between decades on a log axis).
fn sig2(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return short_num(v);
    }
    let mag = v.abs().log10().floor() as i32;
    let r = (v / 10f64.powi(mag - 1)).round() * 10f64.powi(mag - 1);
    short_num(r)
}

/// How many tick labels to ask for: on a log axis spanning two or more decades, one per
/// decade (plotters then puts them on integer exponents).
fn label_count(lo: f64, hi: f64, log: bool) -> usize {
    let r = hi - lo;
    if log && r >= 2.0 {
        (r.floor() as usize + 1).min(9)
    } else {
        6
    }
}

fn superscript(k: i64) -> String {
    const D: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if k < 0 {
        s.push('⁻');
    }
    for c in k.unsigned_abs().to_string().chars() {
        s.push(D[c as usize - '0' as usize]);
    }
    s
}

/// A compact number: up to 3 significant digits, scientific outside [1e-3, 1e4).
pub fn short_num(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e4).contains(&a) {
        let s = format!("{v:.1e}");
        return s.replace(".0e", "e");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s
    }
}

fn rgb(c: (u8, u8, u8)) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    font: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (x0, x1) = auto_range(p, true);
    let (y0, y1) = auto_range(p, false);
    let (legend, y1) = place_legend(p, area.dim_in_pixel(), font, (x0, x1), (y0, y1));
    // a label is about four font sizes wide: a narrow panel (an inset) gets fewer of them
    let max_x_labels = (area.dim_in_pixel().0 / (4 * font.max(1))).max(2) as usize;
    let mut b = ChartBuilder::on(area);
    b.margin(8)
        .x_label_area_size(font * 3)
        .y_label_area_size(font * 4 + 10);
    if !p.title.is_empty() {
        b.caption(&p.title, ("sans-serif", font + 2));
    }
    let mut chart = b.build_cartesian_2d(x0..x1, y0..y1)?;
    let (xl, yl) = (p.x_log, p.y_log);
    // a tick at zero computed as ±1e-20 prints as 0
    let (xs, ys) = (x1 - x0, y1 - y0);
    let (xd, yd) = (xs >= 2.0, ys >= 2.0);
    let xf = move |v: &f64| tick_label(if v.abs() < 1e-9 * xs { 0.0 } else { *v }, xl, xd);
    let yf = move |v: &f64| tick_label(if v.abs() < 1e-9 * ys { 0.0 } else { *v }, yl, yd);
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .x_labels(label_count(x0, x1, xl).min(max_x_labels))
        .y_labels(label_count(y0, y1, yl))
        .label_style(("sans-serif", font))
        .axis_desc_style(("sans-serif", font + 1))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    let tp = |(x, y): (f64, f64)| -> Option<(f64, f64)> { Some((tr(x, xl)?, tr(y, yl)?)) };
    let mut any_label = false;
    for s in &p.series {
        let c = rgb(s.color);
        // points outside a fixed range are dropped (plotters does not clip lines)
        let inside = |(x, y): (f64, f64)| {
            (p.x_range.is_none() || (x >= x0 && x <= x1))
                && (p.y_range.is_none() || (y >= y0 && y <= y1))
        };
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter_map(|q| tp(*q))
            .filter(|q| s.style == Style::Band || inside(*q))
            .collect();
        let lab = !s.label.is_empty();
        any_label |= lab;
        match &s.style {
            Style::Line | Style::Step => {
                let pts = if s.style == Style::Step {
                    staircase(&pts)
                } else {
                    pts
                };
                let a = chart.draw_series(LineSeries::new(pts, c.stroke_width(2)))?;
                if lab {
                    a.label(&s.label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                    });
                }
            }
            Style::Thick(w) => {
                chart.draw_series(LineSeries::new(pts, c.mix(0.7).stroke_width(*w)))?;
            }
            Style::Dashed => {
                let a = chart.draw_series(DashedLineSeries::new(pts, 6, 4, c.stroke_width(2)))?;
                if lab {
                    a.label(&s.label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 6, y)], c.stroke_width(2))
                    });
                }
            }
            Style::Points(m, _) | Style::ErrorBars(m) => {
                let size = match &s.style {
                    Style::Points(_, sz) => *sz,
                    _ => 4,
                };
                if let Style::ErrorBars(_) = s.style {
                    let bars: Vec<_> = s
                        .points
                        .iter()
                        .zip(&s.err)
                        .filter_map(|(&(x, y), &(lo, hi))| {
                            let (x, y) = tp((x, y))?;
                            let lo = tr(lo, yl).unwrap_or(y);
                            let hi = tr(hi, yl).unwrap_or(y);
                            Some(ErrorBar::new_vertical(x, lo, y, hi, c.stroke_width(1), 6))
                        })
                        .collect();
                    chart.draw_series(bars)?;
                }
                let sz = size as i32;
                macro_rules! mk {
                    ($q:ident => $e:expr) => {{
                        let a = chart.draw_series(pts.iter().map(|&$q| $e))?;
                        if lab {
                            a.label(&s.label).legend(move |(x, y)| {
                                let $q = (x + 8, y);
                                $e
                            });
                        }
                    }};
                }
                match m {
                    Marker::Dot => mk!(q => Circle::new(q, size, c.filled())),
                    Marker::Circle => mk!(q => Circle::new(q, size, c.stroke_width(1))),
                    Marker::Cross => mk!(q => Cross::new(q, size, c.stroke_width(2))),
                    Marker::TriangleUp => mk!(q => TriangleMarker::new(q, size, c.filled())),
                    Marker::TriangleDown => mk!(q => EmptyElement::at(q)
                        + PathElement::new(vec![(-sz, -sz / 2), (sz, -sz / 2), (0, sz), (-sz, -sz / 2)], c.stroke_width(1))),
                    Marker::Square => mk!(q => EmptyElement::at(q)
                        + Rectangle::new([(-sz + 1, -sz + 1), (sz - 1, sz - 1)], c.filled())),
                }
            }
            Style::Band => {
                let lower: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .zip(&s.err)
                    .filter_map(|(&(x, _), &(lo, _))| tp((x, lo)))
                    .collect();
                let mut poly = pts.clone();
                poly.extend(lower.into_iter().rev());
                let a =
                    chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.85).filled())))?;
                if lab {
                    a.label(&s.label).legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled())
                    });
                }
            }
        }
    }
    for n in &p.notes {
        if let Some(q) = tp(n.at) {
            chart.draw_series(std::iter::once(Text::new(
                n.text.clone(),
                q,
                ("sans-serif", font).into_font(),
            )))?;
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .position(match legend {
                Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
                Corner::UpperRight => SeriesLabelPosition::UpperRight,
                Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
                Corner::LowerRight => SeriesLabelPosition::LowerRight,
            })
            .label_font(("sans-serif", font.saturating_sub(2).max(9)))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()?;
    }
    Ok(())
}

/// Where a panel's legend goes, and the top of its y range (axis coordinates).
///
/// The legend's box is estimated from its labels and the font (in pixels, then as a fraction
/// of the plot area). A corner is free if no data point, no sampled point of a drawn line and
/// no marker's extent falls in that box. The preferred corner (`Panel::legend`) is kept if
/// free, else the first free corner in the order preferred, same side, same height, opposite.
/// If none is free and the y range is automatic, the range grows upward (by at most the
/// range itself) until the legend fits above all data in the preferred upper corner;
/// otherwise the legend goes to the corner that covers the fewest data.
fn place_legend(
    p: &Panel,
    (w, h): (u32, u32),
    font: u32,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> (Corner, f64) {
    let labels: Vec<&str> = p
        .series
        .iter()
        .filter(|s| !s.label.is_empty())
        .map(|s| s.label.as_str())
        .collect();
    if labels.is_empty() || x1 <= x0 || y1 <= y0 {
        return (p.legend, y1);
    }
    let lf = font.saturating_sub(2).max(9) as f64;
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as f64;
    // plot area in pixels: the panel minus the label areas, the margins and the caption
    let caption = if p.title.is_empty() {
        0.0
    } else {
        font as f64 + 12.0
    };
    let pw = (w as f64 - (font * 4 + 10) as f64 - 16.0).max(1.0);
    let ph = (h as f64 - (font * 3) as f64 - 16.0 - caption).max(1.0);
    // box of the legend, with the offset from the axes' corner, as fractions of the plot area
    let fw = ((0.6 * lf * chars + 45.0) / pw).min(1.0);
    let fh = ((labels.len() as f64 * (lf + 6.0) + 20.0) / ph).min(1.0);
    // data in plot-area fractions (0..1 both ways), with each marker's radius in fractions
    let (xl, yl) = (p.x_log, p.y_log);
    let mut pts: Vec<(f64, f64, f64, f64)> = Vec::new();
    for s in &p.series {
        let r = match s.style {
            Style::Points(_, sz) => sz as f64 + 1.0,
            Style::ErrorBars(_) => 5.0,
            Style::Thick(wd) => wd as f64 / 2.0 + 1.0,
            _ => 2.0,
        };
        let t: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter_map(|&(x, y)| Some((tr(x, xl)?, tr(y, yl)?)))
            .map(|(x, y)| ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0)))
            .collect();
        let lines = matches!(
            s.style,
            Style::Line | Style::Step | Style::Dashed | Style::Thick(_)
        );
        for (k, &(x, y)) in t.iter().enumerate() {
            pts.push((x, y, r / pw, r / ph));
            if lines && k > 0 {
                let (xa, ya) = t[k - 1];
                for j in 1..16 {
                    let f = j as f64 / 16.0;
                    pts.push((xa + f * (x - xa), ya + f * (y - ya), r / pw, r / ph));
                }
            }
        }
    }
    let hits = |c: Corner, top: f64| -> usize {
        // the box in fractions of a y range whose top is `top` (≥ 1: the range grown)
        let (bx0, bx1) = match c {
            Corner::UpperLeft | Corner::LowerLeft => (0.0, fw),
            _ => (1.0 - fw, 1.0),
        };
        let (by0, by1) = match c {
            Corner::UpperLeft | Corner::UpperRight => (top - fh * top, top),
            _ => (0.0, fh * top),
        };
        pts.iter()
            .filter(|&&(x, y, rx, ry)| {
                x + rx >= bx0 && x - rx <= bx1 && y + ry >= by0 && y - ry <= by1
            })
            .count()
    };
    let flip_x = |c: Corner| match c {
        Corner::UpperLeft => Corner::UpperRight,
        Corner::UpperRight => Corner::UpperLeft,
        Corner::LowerLeft => Corner::LowerRight,
        Corner::LowerRight => Corner::LowerLeft,
    };
    let flip_y = |c: Corner| match c {
        Corner::UpperLeft => Corner::LowerLeft,
        Corner::LowerLeft => Corner::UpperLeft,
        Corner::UpperRight => Corner::LowerRight,
        Corner::LowerRight => Corner::UpperRight,
    };
    let order = [
        p.legend,
        flip_x(p.legend),
        flip_y(p.legend),
        flip_x(flip_y(p.legend)),
    ];
    if let Some(&c) = order.iter().find(|&&c| hits(c, 1.0) == 0) {
        return (c, y1);
    }
    // a fixed range cannot grow: the corner that covers the least data
    let least = || {
        order
            .iter()
            .copied()
            .min_by_key(|&c| hits(c, 1.0))
            .unwrap_or(p.legend)
    };
    if p.y_range.is_some() || fh >= 0.9 {
        return (least(), y1);
    }
    let up = match p.legend {
        Corner::LowerLeft => Corner::UpperLeft,
        Corner::LowerRight => Corner::UpperRight,
        c => c,
    };
    // grow the top until the legend's box clears every datum (at most to twice the range)
    let mut top = 1.0;
    while top < 2.0 && hits(up, top) > 0 {
        top += 0.02;
    }
    if hits(up, top) > 0 {
        return (least(), y1);
    }
    // the data keep their fractions of the old range; the axis top becomes y0 + top·(y1 − y0)
    (up, y0 + top * (y1 - y0))
}

fn staircase(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(pts.len() * 2);
    for (k, &(x, y)) in pts.iter().enumerate() {
        if k > 0 {
            out.push((x, pts[k - 1].1));
        }
        out.push((x, y));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels() {
        assert_eq!(tick_label(-7.0, true, true), "10⁻⁷");
        assert_eq!(tick_label(2.0, true, true), "10²");
        assert_eq!(tick_label(0.5, false, false), "0.5");
        // a log axis narrower than two decades labels its decade ticks as decimals too
        assert_eq!(tick_label(-1.0, true, false), "0.1");
        assert_eq!(tick_label(-0.8, true, false), "0.16");
        assert_eq!(short_num(1.26e-5), "1.3e-5");
        assert_eq!(short_num(12.0), "12");
    }

    #[test]
    fn legend_avoids_data() {
        let panel = |pts: Vec<(f64, f64)>| Panel {
            legend: Corner::LowerRight,
            series: vec![Series::new(
                "a label",
                colors::BLUE,
                Style::Points(Marker::Dot, 4),
                pts,
            )],
            ..Default::default()
        };
        let size = (520, 420);
        // a free preferred corner is kept
        let p = panel(vec![(0.0, 1.0), (0.5, 0.9)]);
        assert_eq!(
            place_legend(&p, size, 15, (0.0, 1.0), (0.0, 1.0)),
            (Corner::LowerRight, 1.0)
        );
        // data in the lower right: the legend moves across
        let p = panel(vec![(1.0, 0.0), (0.5, 0.5)]);
        assert_eq!(
            place_legend(&p, size, 15, (0.0, 1.0), (0.0, 1.0)).0,
            Corner::LowerLeft
        );
        // data in every corner: the range grows and the legend sits above the data
        let corners = vec![(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)];
        let p = panel(corners.clone());
        let (c, top) = place_legend(&p, size, 15, (0.0, 1.0), (0.0, 1.0));
        assert_eq!(c, Corner::UpperRight);
        assert!(top > 1.1 && top < 2.0, "{top}");
        // a fixed range cannot grow: the legend keeps the range
        let mut p = panel(corners);
        p.y_range = Some((0.0, 1.0));
        assert_eq!(place_legend(&p, size, 15, (0.0, 1.0), (0.0, 1.0)).1, 1.0);
    }

    #[test]
    fn csv_holds_every_point() {
        let f = Figure {
            name: "t".into(),
            paper_label: String::new(),
            title: "t".into(),
            caption: String::new(),
            cols: 1,
            panels: vec![Panel {
                title: "a, b".into(),
                series: vec![Series::new(
                    "s",
                    colors::BLUE,
                    Style::Line,
                    vec![(1.0, 2.0), (3.0, 4.0)],
                )
                .with_err(vec![(1.5, 2.5), (f64::NAN, f64::NAN)])],
                ..Default::default()
            }],
        };
        let c = f.to_csv();
        assert_eq!(c.lines().count(), 3);
        assert!(c.contains("\"a, b\",s,1e0,2e0,1.5e0,2.5e0"), "{c}");
        assert!(c.lines().nth(2).unwrap().ends_with("4e0,,"));
        let svg = f.to_svg().unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("polyline"),
            "{}",
            &svg[..200]
        );
    }

    #[test]
    fn palette_ends() {
        assert_eq!(palette(0, 5), (68, 1, 84));
        assert_eq!(palette(4, 5), (230, 150, 20));
        assert_eq!(palette(0, 1), (68, 1, 84));
    }
}
