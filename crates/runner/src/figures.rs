//! Per-episode curves like the paper's Figs. 3, 18, 20 and 23: for each environment, the loss,
//! the reward per step and the steps per episode of every algorithm on one chart, the mean over
//! repeats with a shaded band of ± one standard deviation, as PNG and SVG; and learning curves
//! of greedy return against training episodes and steps, IQM over repeats with a bootstrap band.
//!
//! plotters is built without its system font stack: text is drawn with an embedded DejaVu Sans
//! (`assets/`, Bitstream Vera licence) through ab_glyph, so figures work on a bare machine.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::{RepeatResult, RunnerError};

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

/// One colour per series, distinct for up to 20 series (the benchmark suite draws up to 18).
const COLOURS: [RGBColor; 20] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
    RGBColor(0, 0, 128),
    RGBColor(128, 0, 0),
    RGBColor(0, 128, 128),
    RGBColor(128, 128, 0),
    RGBColor(0, 0, 0),
    RGBColor(230, 190, 0),
    RGBColor(0, 100, 0),
    RGBColor(75, 0, 130),
    RGBColor(210, 105, 30),
    RGBColor(255, 105, 180),
];

/// What one chart shows.
pub(crate) struct Chart<'a> {
    pub(crate) title: &'a str,
    pub(crate) x_desc: &'a str,
    pub(crate) y_desc: &'a str,
    /// a vertical line (the end of training)
    pub(crate) boundary: Option<f64>,
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    chart_spec: &Chart<'_>,
    curves: &[(String, Curve)],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let points = curves.iter().flat_map(|(_, c)| c.iter());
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
    let mut chart = ChartBuilder::on(&root)
        .caption(chart_spec.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x_min..x_max, (y_lo - pad)..(y_hi + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(chart_spec.x_desc)
        .y_desc(chart_spec.y_desc)
        .label_style(("sans-serif", 14))
        .x_label_formatter(&|x| if x_max - x_min > 20.0 { format!("{x:.0}") } else { format!("{x:.2}") })
        .light_line_style(RGBColor(245, 245, 245))
        .draw()
        .map_err(e)?;
    if let Some(x) = chart_spec.boundary.filter(|x| *x < x_max) {
        chart
            .draw_series(LineSeries::new([(x, y_lo - pad), (x, y_hi + pad)], BLACK.mix(0.7).stroke_width(2)))
            .map_err(e)?;
    }
    for (i, (name, curve)) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let mut outline: Vec<(f64, f64)> = curve.iter().map(|&(x, _, _, hi)| (x, hi)).collect();
        outline.extend(curve.iter().rev().map(|&(x, _, lo, _)| (x, lo)));
        chart.draw_series(std::iter::once(Polygon::new(outline, colour.mix(0.18).filled()))).map_err(e)?;
        chart
            .draw_series(LineSeries::new(curve.iter().map(|&(x, m, _, _)| (x, m)), colour.stroke_width(2)))
            .map_err(e)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

pub(crate) fn register_font() {
    REGISTER.call_once(|| {
        // the embedded font is valid: a failure here would be a packaging bug, and plotters
        // then reports missing glyphs when drawing, which surfaces as an error below
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Draw one chart as `<dir>/<stem>.svg` and `<dir>/<stem>.png`, each written atomically.
pub(crate) fn write_chart(
    dir: &Path,
    stem: &str,
    spec: &Chart<'_>,
    curves: &[(String, Curve)],
) -> Result<[PathBuf; 2], RunnerError> {
    let io = |path: &Path, message: String| RunnerError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(message),
    };
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    draw(SVGBackend::with_string(&mut svg, (960, 540)).into_drawing_area(), spec, curves)
        .map_err(|m| io(&svg_path, m))?;
    crate::write_atomic(&svg_path, svg.as_bytes())?;
    // the encoder picks the format from the extension, so the temporary file ends in .png
    let png_path = dir.join(format!("{stem}.png"));
    crate::experiment::replace_atomically(&png_path, "tmp.png", |tmp| {
        draw(BitMapBackend::new(tmp, (960, 540)).into_drawing_area(), spec, curves).map_err(std::io::Error::other)
    })?;
    Ok([svg_path, png_path])
}

/// Write `<dir>/<environment>_<metric>.{png,svg}` for every environment and for the loss,
/// reward-per-step and steps curves, each file atomically. Returns the files written.
pub fn write_figures(envs: &[(String, Vec<RepeatResult>)], dir: &Path) -> Result<Vec<PathBuf>, RunnerError> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|source| RunnerError::Io { path: dir.to_path_buf(), source })?;
    let mut written = Vec::new();
    for (env, results) in envs {
        let mut names: Vec<&str> = results.iter().map(|r| r.algorithm.as_str()).collect();
        names.sort_unstable();
        names.dedup();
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

/// The learning curves of every environment whose repeats recorded greedy evaluations:
/// `<dir>/<environment>_greedy_{episodes,steps}.{png,svg}`, the greedy return (mean over
/// agents) against training episodes and against training environment steps, the
/// interquartile mean over repeats with a 95 % stratified-bootstrap band (2,000 resamples a
/// point, `makrl-eval`). Returns the files written.
pub fn write_learning_curves(envs: &[(String, Vec<RepeatResult>)], dir: &Path) -> Result<Vec<PathBuf>, RunnerError> {
    register_font();
    let mut written = Vec::new();
    for (env, results) in envs {
        if results.iter().all(|r| r.evaluations.is_empty()) {
            continue;
        }
        std::fs::create_dir_all(dir).map_err(|source| RunnerError::Io { path: dir.to_path_buf(), source })?;
        let mut names: Vec<&str> = results.iter().map(|r| r.algorithm.as_str()).collect();
        names.sort_unstable();
        names.dedup();
        for (by_steps, stem, x_desc) in
            [(false, "greedy_episodes", "training episodes"), (true, "greedy_steps", "training environment steps")]
        {
            let curves: Vec<(String, Curve)> = names
                .iter()
                .map(|&n| {
                    let rs: Vec<&RepeatResult> = results.iter().filter(|r| r.algorithm == n).collect();
                    (n.to_string(), greedy_band(env, n, &rs, by_steps))
                })
                .filter(|(_, c)| !c.is_empty())
                .collect();
            let title = format!("{env}: greedy return per agent (IQM, 95 % bootstrap band over repeats)");
            let spec = Chart { title: &title, x_desc, y_desc: "greedy return", boundary: None };
            written.extend(write_chart(dir, &format!("{env}_{stem}"), &spec, &curves)?);
        }
    }
    Ok(written)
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
