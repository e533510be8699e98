//! Per-episode curves like the paper's Figs. 3, 18, 20 and 23: for each environment, the loss,
//! the reward per step and the steps per episode of every algorithm on one chart, the mean over
//! repeats with a shaded band of ± one standard deviation, as PNG and SVG; learning curves of
//! greedy return against training episodes and steps, IQM over repeats with a bootstrap band;
//! rliable's interval-estimate and probability-of-improvement figures (horizontal interval
//! bars, [`write_interval_panels`]); and heatmaps of a matrix such as cross-play
//! ([`write_heatmap`]).
//!
//! Every line chart has its legend in a column to the right of the plot, never over the data.
//! Series take their colours in order from a colour-blind-safe palette: Okabe and Ito's eight,
//! then Paul Tol's muted nine; past those the colours repeat dashed, then dotted. The suite's
//! charts draw the rows of [`default_rows`] and, under the same stem with `_all`, every row; a
//! row keeps its colour across them ([`palette_key`]).
//!
//! plotters is built without its system font stack: text is drawn with an embedded DejaVu Sans
//! (`assets/`, Bitstream Vera licence) through ab_glyph, so figures work on a bare machine.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, FontTransform};

use crate::{LearnerKind, RepeatResult, RunnerError, Scenario};

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Which per-episode number a figure shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Metric {
    Loss,
    Reward,
    Steps,
}

impl Metric {
    fn file_stem(self) -> &'static str {
        match self {
            Metric::Loss => "loss",
            Metric::Reward => "reward",
            Metric::Steps => "steps",
        }
    }

    fn axis(self) -> &'static str {
        match self {
            Metric::Loss => "log10 training loss",
            Metric::Reward => "reward per step",
            Metric::Steps => "steps per episode",
        }
    }

    /// The episode's value (mean over agents), training episodes then test episodes; the loss
    /// exists only while learning and is shown as log10.
    fn series(self, r: &RepeatResult) -> Vec<Option<f64>> {
        let mean = |xs: &mut dyn Iterator<Item = f64>| {
            let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
            (n > 0).then(|| s / n as f64)
        };
        let episodes = r.train.iter().chain(&r.test);
        match self {
            Metric::Loss => r
                .train
                .iter()
                .map(|e| mean(&mut e.loss.iter().flatten().copied()).filter(|v| *v > 0.0).map(f64::log10))
                .collect(),
            Metric::Reward => episodes.map(|e| mean(&mut e.reward_per_step.iter().copied())).collect(),
            Metric::Steps => episodes.map(|e| Some(e.steps as f64)).collect(),
        }
    }
}

/// A centred moving average over the defined values within `half` episodes either side.
fn smooth(xs: &[Option<f64>], half: usize) -> Vec<Option<f64>> {
    (0..xs.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(xs.len());
            let (s, n) = xs[lo..hi].iter().flatten().fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
            (n > 0 && xs[i].is_some()).then(|| s / n as f64)
        })
        .collect()
}

/// One curve: per point, (x, centre, band low, band high).
pub(crate) type Curve = Vec<(f64, f64, f64, f64)>;

fn band(results: &[&RepeatResult], metric: Metric) -> Curve {
    let series: Vec<Vec<Option<f64>>> = results
        .iter()
        .map(|r| {
            let s = metric.series(r);
            let half = s.len() / 200;
            smooth(&s, half)
        })
        .collect();
    let len = series.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .filter_map(|k| {
            let xs: Vec<f64> = series.iter().filter_map(|s| s.get(k).copied().flatten()).collect();
            if xs.is_empty() {
                return None;
            }
            let n = xs.len() as f64;
            let mean = xs.iter().sum::<f64>() / n;
            let sd = if xs.len() > 1 {
                (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            Some((k as f64, mean, mean - sd, mean + sd))
        })
        .collect()
}

/// Okabe and Ito's colour-blind-safe palette ("Color universal design", 2008), its yellow
/// last: it is the faintest on white.
const OKABE_ITO: [RGBColor; 8] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(230, 159, 0),   // orange
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(0, 0, 0),       // black
    RGBColor(240, 228, 66),  // yellow
];

/// Paul Tol's colour-blind-safe muted palette, for the series past Okabe and Ito's eight; its
/// colours nearest theirs (cyan, sand) last.
const TOL_MUTED: [RGBColor; 9] = [
    RGBColor(51, 34, 136),   // indigo
    RGBColor(204, 102, 119), // rose
    RGBColor(17, 119, 51),   // green
    RGBColor(153, 153, 51),  // olive
    RGBColor(136, 34, 85),   // wine
    RGBColor(68, 170, 153),  // teal
    RGBColor(170, 68, 153),  // purple
    RGBColor(136, 204, 238), // cyan
    RGBColor(221, 204, 119), // sand
];

/// How many distinct colours series get before their line style changes.
const PALETTE_LEN: usize = OKABE_ITO.len() + TOL_MUTED.len();

/// A line's dash pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dash {
    Solid,
    Dashed,
    Dotted,
}

/// How one series is drawn: its colour and dash pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct SeriesStyle {
    pub(crate) colour: RGBColor,
    pub(crate) dash: Dash,
}

/// The style of the `i`-th series: the palette's colours in order, solid, then the same
/// colours dashed, then dotted, then again from the start.
pub(crate) fn series_style(i: usize) -> SeriesStyle {
    let k = i % PALETTE_LEN;
    let colour = if k < OKABE_ITO.len() { OKABE_ITO[k] } else { TOL_MUTED[k - OKABE_ITO.len()] };
    let dash = [Dash::Solid, Dash::Dashed, Dash::Dotted][(i / PALETTE_LEN) % 3];
    SeriesStyle { colour, dash }
}

/// The rows a suite chart shows by default, from each row's (name, learner, whether its entry
/// overrides its preset), a name possibly listed once per task: the tuned rows (names ending
/// in `-tuned`) and the reference policies (learner kind [`LearnerKind::Reference`]); when no
/// row is tuned, every row that runs its preset unchanged
/// ([`crate::AlgorithmConfig::has_overrides`] false on every task that has it), which includes
/// the reference policies. The charts with the suffix `_all` show every row.
pub(crate) fn default_rows<'a>(rows: impl IntoIterator<Item = (&'a str, LearnerKind, bool)>) -> BTreeSet<String> {
    // per name: (a reference policy on some task, overrides on some task)
    let mut merged: BTreeMap<&str, (bool, bool)> = BTreeMap::new();
    for (name, kind, overrides) in rows {
        let e = merged.entry(name).or_default();
        e.0 |= kind == LearnerKind::Reference;
        e.1 |= overrides;
    }
    let tuned = merged.keys().any(|n| n.ends_with("-tuned"));
    let shown = |name: &str, (reference, overrides): (bool, bool)| {
        if tuned { name.ends_with("-tuned") || reference } else { !overrides }
    };
    merged.into_iter().filter(|(name, flags)| shown(name, *flags)).map(|(name, _)| name.to_string()).collect()
}

/// The rows of `scenarios` as [`default_rows`] takes them.
pub(crate) fn scenario_rows<'a>(
    scenarios: impl IntoIterator<Item = &'a Scenario>,
) -> impl Iterator<Item = (&'a str, LearnerKind, bool)> {
    scenarios.into_iter().flat_map(|s| s.file.algorithms.iter().map(|(n, a)| (n.as_str(), a.kind(), a.has_overrides())))
}

/// The order in which rows take their styles ([`series_style`]): the default rows by name,
/// then the others by name. A default chart so gets the palette's first colours, and every
/// row has the same colour in a default chart and its `_all` chart.
pub(crate) fn palette_key(all: &[String], default: &BTreeSet<String>) -> Vec<String> {
    let mut sorted: Vec<&String> = all.iter().collect();
    sorted.sort();
    sorted.dedup();
    let (first, rest): (Vec<&String>, Vec<&String>) = sorted.into_iter().partition(|n| default.contains(*n));
    first.into_iter().chain(rest).cloned().collect()
}

/// The style index of `name` in `key`; names not in it after all of it, in their order.
fn style_index(key: &[String], name: &str, fallback: &mut usize) -> usize {
    key.iter().position(|k| k == name).unwrap_or_else(|| {
        *fallback += 1;
        key.len() + *fallback - 1
    })
}

/// What one chart shows.
pub(crate) struct Chart<'a> {
    pub(crate) title: &'a str,
    pub(crate) x_desc: &'a str,
    pub(crate) y_desc: &'a str,
    /// a vertical line (the end of training)
    pub(crate) boundary: Option<f64>,
}

/// A drawing of a fixed size, as written by [`write_figure`] to SVG and PNG.
trait Figure {
    /// The canvas in pixels.
    fn size(&self) -> (u32, u32);
    /// Draw on `root`, the whole canvas.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static;
}

/// The error text of a drawing failure.
fn drawing_error<E: std::error::Error + Send + Sync>(err: DrawingAreaErrorKind<E>) -> String {
    err.to_string()
}

/// The width in pixels of `text` in the embedded font at `size`.
fn text_width(text: &str, size: u32) -> u32 {
    ("sans-serif", size).into_font().box_size(text).map_or(text.chars().count() as u32 * size * 3 / 5, |b| b.0)
}

/// The plot area of a line chart; its legend is a column to its right.
const PLOT_SIZE: (u32, u32) = (960, 540);
/// Height of one legend entry.
const LEGEND_ROW: u32 = 22;
/// Where the first legend entry sits, level with the top of the plotting area.
const LEGEND_TOP: u32 = 52;

/// A line chart with bands and a legend column right of the plot.
struct LineChart<'a> {
    spec: &'a Chart<'a>,
    /// (name, curve, style), in legend order
    series: Vec<(&'a str, &'a Curve, SeriesStyle)>,
}

impl LineChart<'_> {
    fn legend_width(&self) -> u32 {
        let widest = self.series.iter().map(|(n, _, _)| text_width(n, 14)).max();
        widest.map_or(0, |w| w + 72)
    }
}

impl Figure for LineChart<'_> {
    fn size(&self) -> (u32, u32) {
        let legend_h = LEGEND_TOP + LEGEND_ROW * self.series.len() as u32 + 16;
        (PLOT_SIZE.0 + self.legend_width(), PLOT_SIZE.1.max(legend_h))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = drawing_error::<DB::ErrorType>;
        root.fill(&WHITE).map_err(e)?;
        let (plot, legend) = root.split_horizontally(PLOT_SIZE.0);
        let spec = self.spec;
        let points = self.series.iter().flat_map(|(_, c, _)| c.iter());
        let (mut x_min, mut x_max, mut y_lo, mut y_hi) = (0.0_f64, 1.0_f64, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, _, lo, hi) in points {
            x_min = x_min.min(x);
            x_max = x_max.max(x);
            y_lo = y_lo.min(lo);
            y_hi = y_hi.max(hi);
        }
        if !(y_lo.is_finite() && y_hi.is_finite()) {
            (y_lo, y_hi) = (0.0, 1.0);
        }
        let pad = ((y_hi - y_lo) * 0.05).max(1e-9);
        // whole-number labels on a long axis or where every point sits at a whole number (counts)
        let whole = x_max - x_min > 20.0 || self.series.iter().all(|(_, c, _)| c.iter().all(|p| p.0.fract() == 0.0));
        let mut chart = ChartBuilder::on(&plot)
            .caption(spec.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(64)
            .build_cartesian_2d(x_min..x_max, (y_lo - pad)..(y_hi + pad))
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(spec.x_desc)
            .y_desc(spec.y_desc)
            .label_style(("sans-serif", 14))
            .x_label_formatter(&|x| if whole { format!("{x:.0}") } else { format!("{x:.2}") })
            .light_line_style(RGBColor(245, 245, 245))
            .draw()
            .map_err(e)?;
        if let Some(x) = spec.boundary.filter(|x| *x < x_max) {
            chart
                .draw_series(LineSeries::new([(x, y_lo - pad), (x, y_hi + pad)], BLACK.mix(0.7).stroke_width(2)))
                .map_err(e)?;
        }
        // bands first, lines over them: no band hides a line
        let shade = match self.series.len() {
            0..=4 => 0.18,
            5..=8 => 0.12,
            _ => 0.06,
        };
        for (_, curve, style) in &self.series {
            let mut outline: Vec<(f64, f64)> = curve.iter().map(|&(x, _, _, hi)| (x, hi)).collect();
            outline.extend(curve.iter().rev().map(|&(x, _, lo, _)| (x, lo)));
            chart.draw_series(std::iter::once(Polygon::new(outline, style.colour.mix(shade).filled()))).map_err(e)?;
        }
        for (_, curve, style) in &self.series {
            let points: Vec<(f64, f64)> = curve.iter().map(|&(x, m, _, _)| (x, m)).collect();
            let stroke = style.colour.stroke_width(2);
            match style.dash {
                Dash::Solid => chart.draw_series(LineSeries::new(points, stroke)).map(|_| ()),
                Dash::Dashed => chart.draw_series(DashedLineSeries::new(points, 9, 5, stroke)).map(|_| ()),
                Dash::Dotted => chart.draw_series(DashedLineSeries::new(points, 2, 4, stroke)).map(|_| ()),
            }
            .map_err(e)?;
        }
        draw_legend(&legend, &self.series.iter().map(|(n, _, s)| (*n, *s)).collect::<Vec<_>>())?;
        root.present().map_err(e)
    }
}

/// A legend column: per series a line sample in its style and its name.
fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, entries: &[(&str, SeriesStyle)]) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = drawing_error::<DB::ErrorType>;
    let text = TextStyle::from(("sans-serif", 14).into_font()).color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
    for (k, (name, style)) in entries.iter().enumerate() {
        let y = (LEGEND_TOP + LEGEND_ROW * k as u32) as i32;
        let line = [(6, y), (34, y)];
        let stroke = style.colour.stroke_width(3);
        match style.dash {
            Dash::Solid => area.draw(&PathElement::new(line, stroke)),
            Dash::Dashed => area.draw(&DashedPathElement::new(line, 8, 4, stroke)),
            Dash::Dotted => area.draw(&DashedPathElement::new(line, 3, 4, stroke)),
        }
        .map_err(e)?;
        area.draw_text(name, &text, (42, y)).map_err(e)?;
    }
    Ok(())
}

pub(crate) fn register_font() {
    REGISTER.call_once(|| {
        // the embedded font is valid: a failure here would be a packaging bug, and plotters
        // then reports missing glyphs when drawing, which surfaces as an error below
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Draw `figure` as `<dir>/<stem>.svg` and `<dir>/<stem>.png`, each written atomically.
fn write_figure(dir: &Path, stem: &str, figure: &impl Figure) -> Result<[PathBuf; 2], RunnerError> {
    register_font();
    let io = |path: &Path, message: String| RunnerError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(message),
    };
    let size = figure.size();
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        figure.draw(&root).map_err(|m| io(&svg_path, m))?;
    }
    crate::write_atomic(&svg_path, svg.as_bytes())?;
    // the encoder picks the format from the extension, so the temporary file ends in .png
    let png_path = dir.join(format!("{stem}.png"));
    crate::experiment::replace_atomically(&png_path, "tmp.png", |tmp| {
        let root = BitMapBackend::new(tmp, size).into_drawing_area();
        figure.draw(&root).map_err(std::io::Error::other)
    })?;
    Ok([svg_path, png_path])
}

/// Draw one chart as `<dir>/<stem>.svg` and `<dir>/<stem>.png`, each written atomically; the
/// series take the palette's styles in their order.
pub(crate) fn write_chart(
    dir: &Path,
    stem: &str,
    spec: &Chart<'_>,
    curves: &[(String, Curve)],
) -> Result<[PathBuf; 2], RunnerError> {
    let series = curves.iter().enumerate().map(|(i, (n, c))| (n.as_str(), c, series_style(i))).collect();
    write_figure(dir, stem, &LineChart { spec, series })
}

/// As [`write_chart`], each series styled by its name's place in `key` ([`palette_key`]).
pub(crate) fn write_chart_keyed(
    dir: &Path,
    stem: &str,
    spec: &Chart<'_>,
    curves: &[(String, Curve)],
    key: &[String],
) -> Result<[PathBuf; 2], RunnerError> {
    let mut fallback = 0;
    let series =
        curves.iter().map(|(n, c)| (n.as_str(), c, series_style(style_index(key, n, &mut fallback)))).collect();
    write_figure(dir, stem, &LineChart { spec, series })
}

/// `<dir>/<stem>.{svg,png}` with the curves of the `default` rows ([`default_rows`]; every
/// curve if none of them has one) and `<dir>/<stem>_all.{svg,png}` with every curve, styled
/// by `key`. Returns the four files.
pub(crate) fn write_selected(
    dir: &Path,
    stem: &str,
    spec: &Chart<'_>,
    curves: &[(String, Curve)],
    default: &BTreeSet<String>,
    key: &[String],
) -> Result<Vec<PathBuf>, RunnerError> {
    let mut chosen: Vec<(String, Curve)> = curves.iter().filter(|(n, _)| default.contains(n)).cloned().collect();
    if chosen.is_empty() {
        chosen = curves.to_vec();
    }
    let mut written = write_chart_keyed(dir, stem, spec, &chosen, key)?.to_vec();
    written.extend(write_chart_keyed(dir, &format!("{stem}_all"), spec, curves, key)?);
    Ok(written)
}

/// Write `<dir>/<environment>_<metric>.{png,svg}` for every environment and for the loss,
/// reward-per-step and steps curves (every row of the environment), each file atomically.
/// Returns the files written.
pub fn write_figures(envs: &[(String, Vec<RepeatResult>)], dir: &Path) -> Result<Vec<PathBuf>, RunnerError> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|source| RunnerError::Io { path: dir.to_path_buf(), source })?;
    let mut written = Vec::new();
    for (env, results) in envs {
        let names = row_names(results);
        let train_episodes = results.first().map_or(0, |r| r.train.len());
        for metric in [Metric::Loss, Metric::Reward, Metric::Steps] {
            let curves: Vec<(String, Curve)> = names
                .iter()
                .map(|&n| {
                    let rs: Vec<&RepeatResult> = results.iter().filter(|r| r.algorithm == n).collect();
                    (n.to_string(), band(&rs, metric))
                })
                .filter(|(_, c)| !c.is_empty())
                .collect();
            let title = format!("{env}: {} (mean ± 1 s.d. over repeats)", metric.axis());
            let spec = Chart {
                title: &title,
                x_desc: "episode (training, then test)",
                y_desc: metric.axis(),
                boundary: (metric != Metric::Loss).then_some(train_episodes as f64),
            };
            written.extend(write_chart(dir, &format!("{env}_{}", metric.file_stem()), &spec, &curves)?);
        }
    }
    Ok(written)
}

/// The algorithm names of some results, sorted, once each.
fn row_names(results: &[RepeatResult]) -> Vec<&str> {
    let mut names: Vec<&str> = results.iter().map(|r| r.algorithm.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    names
}

/// The learning curves of every environment whose repeats recorded greedy evaluations:
/// `<dir>/<environment>_greedy_{episodes,steps}.{png,svg}`, the greedy return (mean over
/// agents) against training episodes and against training environment steps, the
/// interquartile mean over repeats with a 95 % stratified-bootstrap band (2,000 resamples a
/// point, `makrl-eval`), every row of the environment. Returns the files written.
///
/// The suite draws its own learning curves ([`crate::write_suite_figures_with`]: the default
/// rows under these names, every row under `_all`); this function run after it on the same
/// folder would replace the default-row charts with every row.
pub fn write_learning_curves(envs: &[(String, Vec<RepeatResult>)], dir: &Path) -> Result<Vec<PathBuf>, RunnerError> {
    register_font();
    let mut written = Vec::new();
    for (env, results) in envs {
        for (stem, (title, x_desc), curves) in learning_curves(env, results) {
            std::fs::create_dir_all(dir).map_err(|source| RunnerError::Io { path: dir.to_path_buf(), source })?;
            let spec = Chart { title: &title, x_desc, y_desc: "greedy return", boundary: None };
            written.extend(write_chart(dir, &stem, &spec, &curves)?);
        }
    }
    Ok(written)
}

/// The suite's learning curves of one task, as [`write_learning_curves`] draws them but
/// [`write_selected`]: `<dir>/<task>_greedy_{episodes,steps}.{png,svg}` with the `default`
/// rows and `<dir>/<task>_greedy_{episodes,steps}_all.{png,svg}` with every row, styled by
/// `key`. Nothing when the task's repeats recorded no greedy evaluation.
pub(crate) fn write_suite_learning_curves(
    task: &str,
    results: &[RepeatResult],
    dir: &Path,
    default: &BTreeSet<String>,
    key: &[String],
) -> Result<Vec<PathBuf>, RunnerError> {
    register_font();
    let mut written = Vec::new();
    for (stem, (title, x_desc), curves) in learning_curves(task, results) {
        std::fs::create_dir_all(dir).map_err(|source| RunnerError::Io { path: dir.to_path_buf(), source })?;
        let spec = Chart { title: &title, x_desc, y_desc: "greedy return", boundary: None };
        written.extend(write_selected(dir, &stem, &spec, &curves, default, key)?);
    }
    Ok(written)
}

/// One environment's learning curves against episodes and against steps: (file stem,
/// (title, x axis), every row's curve); none without greedy evaluations.
type LearningCurves = Vec<(String, (String, &'static str), Vec<(String, Curve)>)>;

fn learning_curves(env: &str, results: &[RepeatResult]) -> LearningCurves {
    if results.iter().all(|r| r.evaluations.is_empty()) {
        return Vec::new();
    }
    let names = row_names(results);
    [(false, "greedy_episodes", "training episodes"), (true, "greedy_steps", "training environment steps")]
        .into_iter()
        .map(|(by_steps, stem, x_desc)| {
            let curves: Vec<(String, Curve)> = names
                .iter()
                .map(|&n| {
                    let rs: Vec<&RepeatResult> = results.iter().filter(|r| r.algorithm == n).collect();
                    (n.to_string(), greedy_band(env, n, &rs, by_steps))
                })
                .filter(|(_, c)| !c.is_empty())
                .collect();
            let title = format!("{env}: greedy return per agent (IQM, 95 % bootstrap band over repeats)");
            (format!("{env}_{stem}"), (title, x_desc), curves)
        })
        .collect()
}

/// One algorithm's learning curve: at each evaluation point, IQM over repeats of the mean
/// over agents, and its bootstrap interval; x is the episode count or the mean step count.
fn greedy_band(env: &str, algorithm: &str, rs: &[&RepeatResult], by_steps: bool) -> Curve {
    let points = rs.iter().map(|r| r.evaluations.len()).min().unwrap_or(0);
    (0..points)
        .filter_map(|k| {
            let xs: Vec<f64> = rs
                .iter()
                .map(|r| {
                    let p = &r.evaluations[k];
                    p.returns.iter().sum::<f64>() / p.returns.len().max(1) as f64
                })
                .collect();
            let x = if by_steps {
                rs.iter().map(|r| r.evaluations[k].env_steps as f64).sum::<f64>() / rs.len() as f64
            } else {
                rs[0].evaluations[k].train_episodes as f64
            };
            let scores = makrl_eval::Scores::single_task(xs).ok()?;
            let seed = crate::analysis::bootstrap_seed(&["curve", env, algorithm, &k.to_string()]);
            let i = makrl_eval::Bootstrap::comparisons(seed).interval(&scores, makrl_eval::aggregate_iqm).ok()?;
            Some((x, i.point, i.lower, i.upper))
        })
        .collect()
}

/// One panel of [`write_interval_panels`]: a statistic's intervals, one per row.
pub(crate) struct IntervalPanel<'a> {
    /// above the panel
    pub(crate) title: &'a str,
    /// under its x axis
    pub(crate) x_desc: &'a str,
    /// the x axis; `None` spans the rows' intervals
    pub(crate) range: Option<(f64, f64)>,
    /// a dashed vertical line (0.5 for a probability of improvement)
    pub(crate) reference: Option<f64>,
}

/// One row of [`write_interval_panels`]: its label left of the panels, its style index
/// ([`series_style`]) and its interval in each panel (`None`: no bar).
pub(crate) struct IntervalRow {
    pub(crate) label: String,
    pub(crate) style: usize,
    pub(crate) cells: Vec<Option<makrl_eval::Interval>>,
}

/// Height of one row of interval bars.
const BAR_ROW: u32 = 28;

/// rliable's interval-estimate figure: side-by-side panels, a row per algorithm on the y axis,
/// its interval a horizontal bar with a black tick at the point estimate.
struct IntervalFigure<'a> {
    title: &'a str,
    panels: &'a [IntervalPanel<'a>],
    rows: &'a [IntervalRow],
    panel_width: u32,
}

impl IntervalFigure<'_> {
    fn left_width(&self) -> u32 {
        self.rows.iter().map(|r| text_width(&r.label, 14)).max().unwrap_or(0) + 20
    }
}

impl Figure for IntervalFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let w = self.left_width() + self.panel_width * self.panels.len().max(1) as u32 + 16;
        let h = 44 + 36 + BAR_ROW * self.rows.len().max(1) as u32 + 64;
        (w.max(text_width(self.title, 22) + 40), h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = drawing_error::<DB::ErrorType>;
        root.fill(&WHITE).map_err(e)?;
        let (w, _) = root.dim_in_pixel();
        let title =
            TextStyle::from(("sans-serif", 22).into_font()).color(&BLACK).pos(Pos::new(HPos::Center, VPos::Top));
        root.draw_text(self.title, &title, (w as i32 / 2, 10)).map_err(e)?;
        let body = root.margin(44, 0, 0, 0);
        let (_, rest) = body.split_horizontally(self.left_width());
        let (middle, _) = rest.split_horizontally(self.panel_width * self.panels.len().max(1) as u32);
        let n = self.rows.len().max(1) as f64;
        let label = |h| TextStyle::from(("sans-serif", 14).into_font()).color(&BLACK).pos(Pos::new(h, VPos::Center));
        for (j, (panel, area)) in self.panels.iter().zip(middle.split_evenly((1, self.panels.len().max(1)))).enumerate()
        {
            let cells: Vec<(usize, makrl_eval::Interval)> = self
                .rows
                .iter()
                .enumerate()
                .filter_map(|(i, r)| r.cells.get(j).copied().flatten().map(|c| (i, c)))
                .collect();
            let (lo, hi) = panel.range.unwrap_or_else(|| {
                let lo = cells.iter().map(|(_, c)| c.lower.min(c.point)).fold(f64::INFINITY, f64::min);
                let hi = cells.iter().map(|(_, c)| c.upper.max(c.point)).fold(f64::NEG_INFINITY, f64::max);
                if lo.is_finite() && hi.is_finite() {
                    let pad = ((hi - lo) * 0.08).max(1e-3);
                    (lo - pad, hi + pad)
                } else {
                    (0.0, 1.0)
                }
            });
            let mut chart = ChartBuilder::on(&area)
                .caption(panel.title, ("sans-serif", 18))
                .margin_left(8)
                .margin_right(16)
                .x_label_area_size(52)
                .build_cartesian_2d(lo..hi, 0.0..n)
                .map_err(e)?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .x_labels(5)
                .x_desc(panel.x_desc)
                .label_style(("sans-serif", 13))
                .x_label_formatter(&|x| tick_label(*x, hi - lo))
                .light_line_style(WHITE)
                .bold_line_style(RGBColor(225, 225, 225))
                .draw()
                .map_err(e)?;
            // every other row shaded, so the eye follows a row across the panels
            let shaded = (0..self.rows.len()).filter(|i| i % 2 == 1).map(|i| {
                Rectangle::new([(lo, n - i as f64 - 1.0), (hi, n - i as f64)], RGBColor(244, 244, 244).filled())
            });
            chart.draw_series(shaded).map_err(e)?;
            if let Some(r) = panel.reference.filter(|r| (lo..=hi).contains(r)) {
                chart
                    .draw_series(DashedLineSeries::new([(r, 0.0), (r, n)], 6, 4, BLACK.mix(0.6).stroke_width(1)))
                    .map_err(e)?;
            }
            for (i, c) in &cells {
                let y = n - *i as f64 - 0.5;
                let style = series_style(self.rows[*i].style);
                let corners = [(c.lower, y - 0.32), (c.upper, y + 0.32)];
                // a colour's second use (dashed in the line charts) is a paler bar with a rim
                let fill = if style.dash == Dash::Solid { 0.85 } else { 0.4 };
                chart
                    .draw_series(std::iter::once(Rectangle::new(corners, style.colour.mix(fill).filled())))
                    .map_err(e)?;
                if style.dash != Dash::Solid {
                    chart
                        .draw_series(std::iter::once(Rectangle::new(corners, style.colour.stroke_width(2))))
                        .map_err(e)?;
                }
                for (stroke, reach) in [(WHITE.stroke_width(5), 0.42), (BLACK.stroke_width(2), 0.40)] {
                    chart
                        .draw_series(LineSeries::new([(c.point, y - reach), (c.point, y + reach)], stroke))
                        .map_err(e)?;
                }
            }
            // the row labels, level with the first panel's rows
            if j == 0 {
                for (i, row) in self.rows.iter().enumerate() {
                    let (x, y) = chart.backend_coord(&(lo, n - i as f64 - 0.5));
                    root.draw_text(&row.label, &label(HPos::Right), (x - 10, y)).map_err(e)?;
                }
            }
        }
        root.present().map_err(e)
    }
}

/// An axis tick: as many decimals as a span of `span` needs.
fn tick_label(x: f64, span: f64) -> String {
    let x = if x.abs() < 1e-12 { 0.0 } else { x };
    match span.abs() {
        s if s >= 5.0 => format!("{x:.0}"),
        s if s >= 0.5 => format!("{x:.1}"),
        _ => format!("{x:.2}"),
    }
}

/// rliable's interval figures (`plot_interval_estimates`, and `plot_probability_of_improvement`
/// with a panel per Y): `<dir>/<stem>.{svg,png}`, the panels side by side, `panel_width` pixels
/// each, with the rows on the y axis; each row's interval a horizontal bar in its colour with a
/// black tick at the point estimate.
pub(crate) fn write_interval_panels(
    dir: &Path,
    stem: &str,
    title: &str,
    panels: &[IntervalPanel<'_>],
    rows: &[IntervalRow],
    panel_width: u32,
) -> Result<[PathBuf; 2], RunnerError> {
    write_figure(dir, stem, &IntervalFigure { title, panels, rows, panel_width })
}

/// viridis (perceptually uniform, colour-blind safe, legible in grey) at nine equally spaced
/// points, as R's `viridis(9)`.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (0x44, 0x01, 0x54),
    (0x47, 0x2d, 0x7b),
    (0x3b, 0x52, 0x8b),
    (0x2c, 0x72, 0x8e),
    (0x21, 0x90, 0x8c),
    (0x27, 0xad, 0x81),
    (0x5d, 0xc8, 0x63),
    (0xaa, 0xdc, 0x32),
    (0xfd, 0xe7, 0x25),
];

/// viridis at `t` in [0, 1], linear between its anchors.
fn viridis(t: f64) -> RGBColor {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// `v` to two decimals, without a sign on a value that rounds to zero.
fn two_decimals(v: f64) -> String {
    let s = format!("{v:.2}");
    if s == "-0.00" { "0.00".into() } else { s }
}

/// Black or white, whichever reads better on `c`.
fn ink_on(c: RGBColor) -> RGBColor {
    let luma = 0.2126 * c.0 as f64 + 0.7152 * c.1 as f64 + 0.0722 * c.2 as f64;
    if luma > 120.0 { BLACK } else { WHITE }
}

/// A matrix drawn as coloured cells with its values written in them.
struct Heatmap<'a> {
    title: &'a str,
    rows: &'a [String],
    cols: &'a [String],
    values: &'a [Vec<Option<f64>>],
    x_desc: &'a str,
    y_desc: &'a str,
}

/// Cells and labels of a [`Heatmap`], in pixels.
struct HeatmapLayout {
    cell: (u32, u32),
    col_labels: u32,
    rotate: bool,
    matrix_x: u32,
    matrix_y: u32,
    size: (u32, u32),
}

/// The shortest colour bar of a heatmap, in pixels.
const HEATMAP_BAR: u32 = 120;

/// The longest label a heatmap writes in full; longer ones are cut with an ellipsis.
const HEATMAP_LABEL: usize = 32;

/// `label`, cut to [`HEATMAP_LABEL`] characters.
fn abbreviate(label: &str) -> String {
    if label.chars().count() <= HEATMAP_LABEL {
        label.to_string()
    } else {
        let cut: String = label.chars().take(HEATMAP_LABEL - 1).collect();
        format!("{cut}…")
    }
}

impl Heatmap<'_> {
    fn value(&self, i: usize, j: usize) -> Option<f64> {
        self.values.get(i).and_then(|r| r.get(j)).copied().flatten().filter(|v| v.is_finite())
    }

    fn range(&self) -> Option<(f64, f64)> {
        let vs = (0..self.rows.len()).flat_map(|i| (0..self.cols.len()).filter_map(move |j| self.value(i, j)));
        let (lo, hi) = vs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        lo.is_finite().then_some((lo, hi))
    }

    fn layout(&self) -> HeatmapLayout {
        let widest_value = (0..self.rows.len())
            .flat_map(|i| (0..self.cols.len()).map(move |j| (i, j)))
            .filter_map(|(i, j)| self.value(i, j))
            .map(|v| text_width(&two_decimals(v), 13))
            .max()
            .unwrap_or(0);
        let col_w = self.cols.iter().map(|c| text_width(&abbreviate(c), 13)).max().unwrap_or(0);
        let cell_w = (widest_value + 14).max(48);
        let rotate = col_w + 6 > cell_w;
        let cell = (cell_w, 30);
        let row_labels = self.rows.iter().map(|r| text_width(&abbreviate(r), 13)).max().unwrap_or(0) + 14;
        let col_labels = if rotate { col_w + 14 } else { 26 };
        let matrix_x = 36 + row_labels;
        let matrix_y = 52;
        let matrix_w = cell.0 * self.cols.len() as u32;
        let matrix_h = cell.1 * self.rows.len() as u32;
        // the colour bar: a gap, the bar, its labels
        let w = (matrix_x + matrix_w + 24 + 22 + 70).max(text_width(self.title, 20) + 40);
        let h = matrix_y + (matrix_h + col_labels + 40).max(HEATMAP_BAR + 20);
        HeatmapLayout { cell, col_labels, rotate, matrix_x, matrix_y, size: (w, h) }
    }
}

impl Figure for Heatmap<'_> {
    fn size(&self) -> (u32, u32) {
        self.layout().size
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = drawing_error::<DB::ErrorType>;
        let l = self.layout();
        root.fill(&WHITE).map_err(e)?;
        let style = |size: u32, h: HPos, v: VPos| TextStyle::from(("sans-serif", size).into_font()).pos(Pos::new(h, v));
        root.draw_text(self.title, &style(20, HPos::Center, VPos::Top).color(&BLACK), (l.size.0 as i32 / 2, 12))
            .map_err(e)?;
        let (cw, ch) = (l.cell.0 as i32, l.cell.1 as i32);
        let (x0, y0) = (l.matrix_x as i32, l.matrix_y as i32);
        let range = self.range();
        let scale = |v: f64| match range {
            Some((lo, hi)) if hi > lo => (v - lo) / (hi - lo),
            _ => 0.5,
        };
        for (i, row) in self.rows.iter().enumerate() {
            let y = y0 + ch * i as i32;
            for j in 0..self.cols.len() {
                let x = x0 + cw * j as i32;
                let value = self.value(i, j);
                let fill = value.map_or(RGBColor(200, 200, 200), |v| viridis(scale(v)));
                root.draw(&Rectangle::new([(x, y), (x + cw, y + ch)], fill.filled())).map_err(e)?;
                root.draw(&Rectangle::new([(x, y), (x + cw, y + ch)], WHITE.stroke_width(1))).map_err(e)?;
                let text = value.map_or("–".to_string(), two_decimals);
                let ink = if value.is_some() { ink_on(fill) } else { RGBColor(90, 90, 90) };
                root.draw_text(&text, &style(13, HPos::Center, VPos::Center).color(&ink), (x + cw / 2, y + ch / 2))
                    .map_err(e)?;
            }
            root.draw_text(&abbreviate(row), &style(13, HPos::Right, VPos::Center).color(&BLACK), (x0 - 8, y + ch / 2))
                .map_err(e)?;
        }
        let bottom = y0 + ch * self.rows.len() as i32;
        for (j, col) in self.cols.iter().enumerate() {
            let x = x0 + cw * j as i32 + cw / 2;
            let label = abbreviate(col);
            if l.rotate {
                // read upwards, ending just under the matrix
                let s = style(13, HPos::Right, VPos::Center).color(&BLACK).transform(FontTransform::Rotate270);
                root.draw_text(&label, &s, (x, bottom + 8)).map_err(e)?;
            } else {
                root.draw_text(&label, &style(13, HPos::Center, VPos::Top).color(&BLACK), (x, bottom + 6))
                    .map_err(e)?;
            }
        }
        let matrix_right = x0 + cw * self.cols.len() as i32;
        let desc = style(15, HPos::Center, VPos::Top).color(&BLACK);
        root.draw_text(self.x_desc, &desc, ((x0 + matrix_right) / 2, bottom + l.col_labels as i32 + 6)).map_err(e)?;
        let side = style(15, HPos::Center, VPos::Center).color(&BLACK).transform(FontTransform::Rotate270);
        root.draw_text(self.y_desc, &side, (14, (y0 + bottom) / 2)).map_err(e)?;
        // the colour bar, as tall as the matrix (at least HEATMAP_BAR pixels)
        if let Some((lo, hi)) = range {
            let (bx, bw) = (matrix_right + 24, 22);
            let bh = (bottom - y0).max(HEATMAP_BAR as i32);
            let steps = 64;
            for k in 0..steps {
                let t0 = k as f64 / steps as f64;
                let top = y0 + bh - ((k + 1) * bh) / steps;
                let bot = y0 + bh - (k * bh) / steps;
                root.draw(&Rectangle::new([(bx, top), (bx + bw, bot)], viridis(t0 + 0.5 / steps as f64).filled()))
                    .map_err(e)?;
            }
            root.draw(&Rectangle::new([(bx, y0), (bx + bw, y0 + bh)], BLACK.mix(0.5).stroke_width(1))).map_err(e)?;
            let ticks = if hi > lo { 5 } else { 1 };
            for k in 0..ticks {
                let t = if ticks > 1 { k as f64 / (ticks - 1) as f64 } else { 0.5 };
                let y = y0 + bh - (t * bh as f64).round() as i32;
                let v = if hi > lo { lo + t * (hi - lo) } else { lo };
                root.draw(&PathElement::new([(bx + bw, y), (bx + bw + 4, y)], BLACK.stroke_width(1))).map_err(e)?;
                root.draw_text(&two_decimals(v), &style(12, HPos::Left, VPos::Center).color(&BLACK), (bx + bw + 7, y))
                    .map_err(e)?;
            }
        }
        root.present().map_err(e)
    }
}

/// A heatmap of `values` (one row per entry of `rows`, one column per entry of `cols`):
/// `<dir>/<stem>.{svg,png}`, each written atomically, with every cell coloured on viridis
/// from the smallest to the largest value and labelled with its value to two decimals; `None`
/// (and non-finite) cells are grey. Row labels on the left, column labels below (read upwards
/// when they are wider than a cell; labels past 32 characters are cut with an ellipsis), a
/// colour bar on the right. For cross-play matrices: the team's row × the opponent's row.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_heatmap(
    dir: &Path,
    stem: &str,
    title: &str,
    rows: &[String],
    cols: &[String],
    values: &[Vec<Option<f64>>],
    x_desc: &str,
    y_desc: &str,
) -> Result<[PathBuf; 2], RunnerError> {
    std::fs::create_dir_all(dir).map_err(|source| RunnerError::Io { path: dir.to_path_buf(), source })?;
    write_figure(dir, stem, &Heatmap { title, rows, cols, values, x_desc, y_desc })
}

#[cfg(test)]
mod tests {
    use super::*;

    const PNG: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("makrl-figures-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn the_default_rows_are_the_tuned_and_reference_rows_or_else_the_unchanged_presets() {
        use LearnerKind::*;
        let untuned = [
            ("dqn", Dqn, false),
            ("dqn-big", Dqn, true),
            ("mak-td", MakTd, false),
            ("mak-td-epsilon", MakTd, true),
            ("random", Reference, false),
            // unchanged on one task, overridden on another: not unchanged
            ("maddpg", Maddpg, false),
            ("maddpg", Maddpg, true),
        ];
        let names = |s: BTreeSet<String>| s.into_iter().collect::<Vec<_>>();
        assert_eq!(names(default_rows(untuned)), ["dqn", "mak-td", "random"]);
        let tuned = untuned.into_iter().chain([("dqn-tuned", Dqn, true), ("mak-td-tuned", MakTd, true)]);
        assert_eq!(names(default_rows(tuned)), ["dqn-tuned", "mak-td-tuned", "random"]);
        assert!(default_rows(std::iter::empty()).is_empty());
    }

    #[test]
    fn default_rows_take_the_first_colours_and_keep_them_in_the_all_chart() {
        let all: Vec<String> = ["random", "dqn", "b-tuned", "a-tuned", "dqn"].map(String::from).to_vec();
        let default: BTreeSet<String> = ["a-tuned", "b-tuned", "random"].map(String::from).into();
        assert_eq!(palette_key(&all, &default), ["a-tuned", "b-tuned", "random", "dqn"]);
        // distinct colours for the whole palette, then dashed, then dotted
        let colours: BTreeSet<(u8, u8, u8)> =
            (0..PALETTE_LEN).map(|i| series_style(i).colour).map(|c| (c.0, c.1, c.2)).collect();
        assert_eq!(colours.len(), PALETTE_LEN);
        assert!((0..PALETTE_LEN).all(|i| series_style(i).dash == Dash::Solid));
        assert_eq!(series_style(PALETTE_LEN), SeriesStyle { colour: series_style(0).colour, dash: Dash::Dashed });
        assert_eq!(series_style(2 * PALETTE_LEN + 3).dash, Dash::Dotted);
    }

    #[test]
    fn the_legend_sits_right_of_the_plot() {
        let curve: Curve = (0..5).map(|k| (k as f64, k as f64, k as f64 - 1.0, k as f64 + 1.0)).collect();
        let spec = Chart { title: "t", x_desc: "x", y_desc: "y", boundary: None };
        let names: Vec<String> = (0..30).map(|k| format!("a-rather-long-row-name-{k:02}")).collect();
        let series = names.iter().enumerate().map(|(i, n)| (n.as_str(), &curve, series_style(i))).collect();
        let chart = LineChart { spec: &spec, series };
        let (w, h) = chart.size();
        assert!(w > PLOT_SIZE.0 + text_width(&names[0], 14), "{w}");
        assert!(h >= LEGEND_TOP + 30 * LEGEND_ROW, "{h}: every entry fits");
        let dir = scratch("legend");
        std::fs::create_dir_all(&dir).unwrap();
        let curves: Vec<(String, Curve)> = names.iter().map(|n| (n.clone(), curve.clone())).collect();
        let [svg, png] = write_chart(&dir, "many", &spec, &curves).unwrap();
        assert!(std::fs::read(png).unwrap().starts_with(&PNG));
        let svg = std::fs::read_to_string(svg).unwrap();
        assert!(svg.contains("a-rather-long-row-name-29"));
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_heatmap_writes_an_svg_and_a_png() {
        let dir = scratch("heatmap");
        let rows: Vec<String> = ["mak-td-posterior-tuned", "dqn", "random"].map(String::from).to_vec();
        let cols: Vec<String> =
            ["random", "greedy", "mak-sr-posterior-epsilon-with-a-very-long-name"].map(String::from).to_vec();
        let values = vec![
            vec![Some(-12.345), Some(0.5), None],
            vec![Some(3.0), Some(f64::NAN), Some(-1.0)],
            vec![Some(-0.001), Some(1.0), Some(2.0)],
        ];
        let [svg, png] =
            write_heatmap(&dir, "crossplay", "cross-play", &rows, &cols, &values, "opponent row", "team row").unwrap();
        assert_eq!(svg, dir.join("crossplay.svg"));
        assert_eq!(png, dir.join("crossplay.png"));
        let bytes = std::fs::read(&png).unwrap();
        assert!(bytes.starts_with(&PNG), "not a PNG");
        let svg = std::fs::read_to_string(&svg).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
        // values to two decimals; the missing and the NaN cell are dashes
        for text in ["-12.35", "0.50", "3.00", "-1.00", "2.00", "mak-td-posterior-tuned", "opponent row"] {
            assert!(svg.contains(text), "no {text}");
        }
        assert_eq!(svg.matches(">\n–\n<").count(), 2);
        assert!(!svg.contains("-0.00"), "a value that rounds to zero has no sign");
        // all cells missing: still drawn, without a colour bar
        let none = vec![vec![None; 3]; 3];
        write_heatmap(&dir, "empty", "empty", &rows, &cols, &none, "x", "y").unwrap();
        assert!(std::fs::read(dir.join("empty.png")).unwrap().starts_with(&PNG));
        let _ = std::fs::remove_dir_all(dir);
    }

    /// A one-task suite with two strata (the teams), a random reference, a preset row, the
    /// same preset with an override, and DQN: 3 seeds, a learning curve.
    const SUITE: &str = r#"
[environment]
scenario = { name = "simple_tag", num_good = 1, num_adversaries = 2, num_obstacles = 1 }
core = "modern"
max_cycles = 10

[protocol]
train_episodes = 3
test_episodes = 2
repeats = 3
eval_every = 1
eval_episodes = 1

[algorithms.random]
learner = "reference"
preset = "random"

[algorithms.mak-td-principled]
learner = "mak-td"
preset = "principled"

[algorithms.mak-td-principled-epsilon]
learner = "mak-td"
preset = "principled"
overrides = { action_rule = { rule = "epsilon-greedy", epsilon = 0.1, min_epsilon = 0.1, decay = 1.0 } }

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"
"#;

    type Suite = (Vec<(String, Vec<RepeatResult>)>, Vec<Scenario>);

    fn tiny_suite() -> &'static Suite {
        static SUITE_RUN: std::sync::OnceLock<Suite> = std::sync::OnceLock::new();
        SUITE_RUN.get_or_init(|| {
            let s = Scenario::parse(Path::new("tagsuite.toml"), SUITE).unwrap();
            let results = s
                .file
                .algorithms
                .keys()
                .flat_map(|n| (0..s.file.protocol.repeats).map(|k| crate::run_repeat(&s, n, k).unwrap()))
                .collect();
            (vec![(s.name.clone(), results)], vec![s])
        })
    }

    /// Whether an SVG of ours writes `text` as one text element (a legend entry, a label).
    fn has_text(svg: &str, text: &str) -> bool {
        svg.contains(&format!(">\n{text}\n<"))
    }

    #[test]
    fn the_suite_figures_are_written_for_the_default_rows_and_for_all_rows() {
        let (tasks, scenarios) = tiny_suite();
        let dir = scratch("suite");
        let written = crate::pages::write_suite_figures(tasks, scenarios, &dir).unwrap();
        let stems = [
            "tagsuite_greedy_episodes",
            "tagsuite_greedy_episodes_all",
            "tagsuite_greedy_steps",
            "tagsuite_greedy_steps_all",
            "suite_sample_efficiency",
            "suite_sample_efficiency_all",
            "suite_performance_profiles",
            "suite_performance_profiles_all",
            "suite_interval_estimates",
            "suite_interval_estimates_all",
            "suite_probability_of_improvement",
        ];
        assert_eq!(written.len(), 2 * stems.len(), "{written:?}");
        for stem in stems {
            let png = dir.join(format!("{stem}.png"));
            assert!(written.contains(&png) && written.contains(&dir.join(format!("{stem}.svg"))), "{stem}");
            assert!(std::fs::read(&png).unwrap().starts_with(&PNG), "{stem}");
        }
        let svg = |stem: &str| std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
        // no row is tuned: the default charts show the rows that run their preset unchanged
        for stem in ["tagsuite_greedy_steps", "suite_sample_efficiency", "suite_performance_profiles"] {
            let (default, all) = (svg(stem), svg(&format!("{stem}_all")));
            for row in ["random", "mak-td-principled", "dqn"] {
                assert!(has_text(&default, row) && has_text(&all, row), "{stem}: {row}");
            }
            assert!(!has_text(&default, "mak-td-principled-epsilon"), "{stem}: the override row is not a default");
            assert!(has_text(&all, "mak-td-principled-epsilon"), "{stem}_all");
        }
        // the interval estimates: the default rows, and every row with scores on all strata in `_all`
        let (intervals, all) = (svg("suite_interval_estimates"), svg("suite_interval_estimates_all"));
        for text in ["random", "IQM", "median", "mean", "optimality gap"] {
            assert!(has_text(&intervals, text) && has_text(&all, text), "{text}");
        }
        assert!(!has_text(&intervals, "mak-td-principled-epsilon") && has_text(&all, "mak-td-principled-epsilon"));
        let poi = svg("suite_probability_of_improvement");
        assert!(has_text(&poi, "mak-td-principled") && has_text(&poi, "Y = dqn"));
        // a tuned row: the default charts show it and the reference policy only
        let rename = |n: &str| if n == "dqn" { "dqn-tuned".to_string() } else { n.to_string() };
        let mut tuned_scenario = scenarios[0].clone();
        tuned_scenario.file.algorithms =
            tuned_scenario.file.algorithms.into_iter().map(|(n, a)| (rename(&n), a)).collect();
        let tuned_results: Vec<RepeatResult> =
            tasks[0].1.iter().map(|r| RepeatResult { algorithm: rename(&r.algorithm), ..r.clone() }).collect();
        let tuned_dir = scratch("suite-tuned");
        crate::pages::write_suite_figures(&[(tasks[0].0.clone(), tuned_results)], &[tuned_scenario], &tuned_dir)
            .unwrap();
        let default = std::fs::read_to_string(tuned_dir.join("suite_sample_efficiency.svg")).unwrap();
        assert!(has_text(&default, "dqn-tuned") && has_text(&default, "random"));
        assert!(!has_text(&default, "mak-td-principled"));
        let all = std::fs::read_to_string(tuned_dir.join("suite_sample_efficiency_all.svg")).unwrap();
        assert!(has_text(&all, "mak-td-principled") && has_text(&all, "mak-td-principled-epsilon"));
        let _ = std::fs::remove_dir_all(dir);
        let _ = std::fs::remove_dir_all(tuned_dir);
    }

    /// The interval figures draw the numbers of the suite page's tables: the same normalised
    /// scores, the same bootstrap seeds.
    #[test]
    fn the_interval_figures_agree_with_the_suite_page() {
        use crate::analysis::fmt_interval;
        let (tasks, scenarios) = tiny_suite();
        let page = crate::pages::suite_page(tasks, scenarios).unwrap();
        let section = |heading: &str| -> String {
            let rest = page.split(heading).nth(1).unwrap_or_else(|| panic!("no {heading}:\n{page}"));
            rest.split("\n## ").next().unwrap().to_string()
        };
        let (scores, norm) = crate::pages::suite_scores(tasks, scenarios, &[]);
        let names: Vec<String> = scenarios[0].file.algorithms.keys().cloned().collect();
        let across = section("## Across tasks");
        let rows = crate::pages::across_tasks_rows(&scores, &norm, &names, &names);
        assert_eq!(rows.len(), names.len());
        for row in &rows {
            let line = across.lines().find(|l| l.starts_with(&format!("| {} |", row.label))).unwrap();
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            for (k, cell) in row.cells.iter().enumerate() {
                assert_eq!(cells[k + 2], fmt_interval(*cell, 3), "{line}");
            }
        }
        let kinds: BTreeMap<String, (LearnerKind, crate::PresetName)> =
            scenarios[0].file.algorithms.iter().map(|(n, a)| (n.clone(), (a.kind(), a.preset()))).collect();
        let poi = section("## Probability of improvement, P(X > Y)");
        let header: Vec<&str> =
            poi.lines().find(|l| l.starts_with("| X \\ Y |")).unwrap().split('|').map(str::trim).collect();
        let (rivals, rows) = crate::pages::improvement_rows(&scores, &norm, &names, &kinds, &names);
        assert_eq!(rivals, ["dqn"]);
        assert_eq!(
            rows.iter().map(|r| r.label.as_str()).collect::<Vec<_>>(),
            ["mak-td-principled", "mak-td-principled-epsilon"]
        );
        for row in &rows {
            let line = poi.lines().find(|l| l.starts_with(&format!("| {} |", row.label))).unwrap();
            for (y, cell) in rivals.iter().zip(&row.cells) {
                let column = header.iter().position(|h| h == y).unwrap();
                assert_eq!(line.split('|').map(str::trim).nth(column), Some(fmt_interval(*cell, 2).as_str()), "{line}");
            }
        }
    }

    #[test]
    fn viridis_runs_from_purple_to_yellow_through_its_anchors() {
        assert_eq!(viridis(0.0), RGBColor(0x44, 0x01, 0x54));
        assert_eq!(viridis(1.0), RGBColor(0xfd, 0xe7, 0x25));
        assert_eq!(viridis(0.5), RGBColor(0x21, 0x90, 0x8c));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(ink_on(viridis(0.0)), WHITE);
        assert_eq!(ink_on(viridis(1.0)), BLACK);
    }
}
