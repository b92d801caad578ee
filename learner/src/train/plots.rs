//! Learning-curve plots, redrawn during training into `runs/<id>/plots/learning_curves.png`:
//! success rates (exploring actors and greedy evaluation apart), collision rates, mean return,
//! the loss, and the thesis's Q diagnostics (mean max-Q over fixed states, Fig. 4.3; mean
//! |Q − observed return|, Fig. 4.4).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use throng_shared::run::{EvalRecord, LearnerRecord, Record, read_metrics};

/// Episodes the exploring curves average over.
const ROLLING_EPISODES: u64 = 100;

/// What runs along the x axis of the learning curves.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum XAxis {
    /// Learner updates.
    #[default]
    Updates,
    /// Env steps of all finished episodes.
    EnvSteps,
    /// Wall-clock minutes since the learner started.
    Minutes,
}

impl XAxis {
    fn label(self) -> &'static str {
        match self {
            XAxis::Updates => "learner updates",
            XAxis::EnvSteps => "env steps",
            XAxis::Minutes => "wall-clock minutes",
        }
    }
}

/// Where a value was recorded: at how many updates, env steps and minutes.
#[derive(Debug, Clone, Copy, Default)]
struct At {
    updates: f64,
    env_steps: f64,
    minutes: f64,
}

impl At {
    fn x(&self, axis: XAxis) -> f64 {
        match axis {
            XAxis::Updates => self.updates,
            XAxis::EnvSteps => self.env_steps,
            XAxis::Minutes => self.minutes,
        }
    }
}

type Series = Vec<(At, f64)>;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Style {
    /// A bold line.
    Line,
    /// Raw values behind their rolling mean: thin and pale, not in the legend.
    Faint,
    /// Rare points (greedy evaluations): a line with a marker at each, so one point shows.
    Points,
}

/// The history the plots are drawn from.
pub struct Plots {
    dir: PathBuf,
    axis: XAxis,
    /// Where the newest learner record was (evaluations are placed there).
    last: At,
    /// The newest learner records' (episodes, successes, return sum, person collisions),
    /// covering at least [`ROLLING_EPISODES`] episodes.
    window: VecDeque<(u64, f64, f64, f64)>,
    success_raw: Series,
    success: Series,
    person_collisions: Series,
    eval_success: Series,
    eval_collisions: Series,
    return_raw: Series,
    mean_return: Series,
    eval_return: Series,
    loss: Series,
    mean_q: Series,
    fixed_max_q: Series,
    q_gap: Series,
}

impl Plots {
    /// Empty plots drawn into `dir`, against learner updates.
    pub fn new(dir: PathBuf) -> Self {
        Self {
            dir,
            axis: XAxis::Updates,
            last: At::default(),
            window: VecDeque::new(),
            success_raw: Vec::new(),
            success: Vec::new(),
            person_collisions: Vec::new(),
            eval_success: Vec::new(),
            eval_collisions: Vec::new(),
            return_raw: Vec::new(),
            mean_return: Vec::new(),
            eval_return: Vec::new(),
            loss: Vec::new(),
            mean_q: Vec::new(),
            fixed_max_q: Vec::new(),
            q_gap: Vec::new(),
        }
    }

    /// Draws against `axis` from now on.
    pub fn with_axis(mut self, axis: XAxis) -> Self {
        self.axis = axis;
        self
    }

    /// Adds a learner record.
    pub fn add_learner(&mut self, record: &LearnerRecord) {
        let at = At {
            updates: record.updates as f64,
            env_steps: record.env_steps as f64,
            minutes: record.wall.time_s / 60.0,
        };
        self.last = at;
        let n = record.episodes_in_period;
        if n > 0 {
            self.success_raw.push((at, record.success_rate));
            self.return_raw.push((at, record.mean_return));
            self.window.push_back((
                n,
                record.success_rate * n as f64,
                record.mean_return * n as f64,
                record.person_collision_rate * n as f64,
            ));
            while self.window.len() > 1
                && self.window.iter().skip(1).map(|w| w.0).sum::<u64>() >= ROLLING_EPISODES
            {
                self.window.pop_front();
            }
            let (episodes, successes, returns, collisions) = self
                .window
                .iter()
                .fold((0, 0.0, 0.0, 0.0), |(e, s, r, c), w| {
                    (e + w.0, s + w.1, r + w.2, c + w.3)
                });
            let episodes = episodes as f64;
            self.success.push((at, successes / episodes));
            self.mean_return.push((at, returns / episodes));
            self.person_collisions.push((at, collisions / episodes));
        }
        self.loss.push((at, record.loss));
        self.mean_q.push((at, record.mean_q));
        if let Some(q) = record.fixed_max_q {
            self.fixed_max_q.push((at, q));
        }
    }

    /// Adds a greedy evaluation (placed at the newest learner record's env steps and minutes).
    pub fn add_eval(&mut self, record: &EvalRecord) {
        let at = At {
            updates: record.updates as f64,
            ..self.last
        };
        self.eval_success.push((at, record.success_rate));
        self.eval_collisions
            .push((at, record.person_collision_rate));
        self.eval_return.push((at, record.mean_return));
        if let Some(gap) = record.q_return_gap {
            self.q_gap.push((at, gap));
        }
    }

    /// The plots of a finished (or running) run, from its `metrics.jsonl`, against `axis`.
    pub fn from_metrics(dir: PathBuf, metrics: &Path, axis: XAxis) -> std::io::Result<Self> {
        let mut plots = Self::new(dir).with_axis(axis);
        let (records, skipped) = read_metrics(metrics)?;
        if skipped > 0 {
            tracing::warn!("{}: {skipped} line(s) not read", metrics.display());
        }
        for record in &records {
            match record {
                Record::Learner(r) => plots.add_learner(r),
                Record::Eval(r) => plots.add_eval(r),
                Record::Episode(_) => {}
            }
        }
        Ok(plots)
    }

    /// Redraws the PNG; a failure is logged, never fatal.
    pub fn draw(&self) {
        if self.is_empty() {
            return;
        }
        if let Err(e) = self.write_png() {
            tracing::warn!("could not draw the learning curves: {e}");
        }
    }

    /// Whether there is anything to draw yet (a learner record).
    pub fn is_empty(&self) -> bool {
        self.loss.is_empty()
    }

    /// Writes `learning_curves.png` into the plots directory.
    pub fn write_png(&self) -> Result<(), String> {
        throng_shared::plot::register_font();
        std::fs::create_dir_all(&self.dir).map_err(|e| e.to_string())?;
        let path = self.dir.join("learning_curves.png");
        let root = BitMapBackend::new(&path, (1200, 860)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((2, 2));
        let blue = RGBColor(31, 119, 180);
        let orange = RGBColor(255, 127, 14);
        let green = RGBColor(44, 160, 44);
        let red = RGBColor(214, 39, 40);
        let rolling = format!("exploring, mean of {ROLLING_EPISODES} episodes");
        let axis = self.axis;
        panel(
            &panels[0],
            axis,
            "success and person collisions",
            &[
                ("", &self.success_raw, blue, Style::Faint),
                (
                    &format!("success ({rolling})"),
                    &self.success,
                    blue,
                    Style::Line,
                ),
                (
                    "success (greedy eval)",
                    &self.eval_success,
                    green,
                    Style::Points,
                ),
                (
                    "collisions (exploring)",
                    &self.person_collisions,
                    orange,
                    Style::Line,
                ),
                (
                    "collisions (greedy eval)",
                    &self.eval_collisions,
                    red,
                    Style::Points,
                ),
            ],
            Some((0.0, 1.0)),
        )?;
        panel(
            &panels[1],
            axis,
            "mean return",
            &[
                ("", &self.return_raw, blue, Style::Faint),
                (&rolling, &self.mean_return, blue, Style::Line),
                ("greedy eval", &self.eval_return, green, Style::Points),
            ],
            None,
        )?;
        panel(
            &panels[2],
            axis,
            "loss",
            &[("loss", &self.loss, red, Style::Line)],
            None,
        )?;
        panel(
            &panels[3],
            axis,
            "Q diagnostics",
            &[
                ("mean Q(s,a) sampled", &self.mean_q, blue, Style::Line),
                (
                    "mean max Q, fixed states (Fig. 4.3)",
                    &self.fixed_max_q,
                    green,
                    Style::Line,
                ),
                (
                    "|Q - return| greedy (Fig. 4.4)",
                    &self.q_gap,
                    orange,
                    Style::Points,
                ),
            ],
            None,
        )?;
        root.present().map_err(|e| e.to_string())
    }
}

/// The y range of `values` (all finite ones, faint series aside), with a margin above.
fn y_range(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let lo = values.clone().fold(f64::INFINITY, f64::min);
    let hi = values.fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi > lo {
        (lo, hi + 0.05 * (hi - lo))
    } else if lo.is_finite() {
        (lo - 0.5, lo + 0.5)
    } else {
        (0.0, 1.0)
    }
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    axis: XAxis,
    title: &str,
    series: &[(&str, &Series, RGBColor, Style)],
    fixed_range: Option<(f64, f64)>,
) -> Result<(), String> {
    let all = series.iter().flat_map(|(_, s, _, _)| s.iter());
    let x_max = all.clone().map(|(at, _)| at.x(axis)).fold(1e-9, f64::max);
    let (y_min, y_max) = fixed_range.unwrap_or_else(|| {
        y_range(
            series
                .iter()
                .filter(|(_, _, _, style)| *style != Style::Faint)
                .flat_map(|(_, s, _, _)| s.iter().map(|p| p.1))
                .filter(|y| y.is_finite()),
        )
    });
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..x_max, y_min..y_max)
        .map_err(|e| format!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc(axis.label())
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    for &(label, points, color, style) in series {
        // Clipped to the chart: a spike (or a NaN) stays inside its panel.
        let clipped = points
            .iter()
            .filter(|p| !p.1.is_nan())
            .map(|(at, y)| (at.x(axis), y.clamp(y_min, y_max)));
        match style {
            Style::Faint => {
                chart
                    .draw_series(LineSeries::new(clipped, color.mix(0.25).stroke_width(1)))
                    .map_err(|e| format!("{e:?}"))?;
            }
            Style::Line | Style::Points => {
                if points.is_empty() {
                    continue;
                }
                chart
                    .draw_series(LineSeries::new(clipped.clone(), color.stroke_width(2)))
                    .map_err(|e| format!("{e:?}"))?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
                    });
                if style == Style::Points {
                    chart
                        .draw_series(clipped.map(|p| Circle::new(p, 4, color.filled())))
                        .map_err(|e| format!("{e:?}"))?;
                }
            }
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    Ok(())
}

/// One run's greedy evaluations for [`compare`]: (env steps, wall minutes, success) at each
/// evaluation, the first two read off the learner record nearest before it.
fn greedy_curve(metrics: &Path) -> std::io::Result<Vec<(f64, f64, f64)>> {
    let mut last = (0.0, 0.0);
    let mut curve = Vec::new();
    for record in read_metrics(metrics)?.0 {
        match record {
            Record::Learner(r) => last = (r.env_steps as f64, r.wall.time_s / 60.0),
            Record::Eval(r) => curve.push((last.0, last.1, r.success_rate)),
            Record::Episode(_) => {}
        }
    }
    Ok(curve)
}

/// Draws the greedy success of several runs (seeds) against env steps and against wall-clock
/// minutes into `out`: each run a thin line, their mean at each evaluation a bold one.
pub fn compare(title: &str, runs: &[PathBuf], out: &Path) -> Result<(), String> {
    throng_shared::plot::register_font();
    let curves: Vec<Vec<(f64, f64, f64)>> = runs
        .iter()
        .map(|r| {
            greedy_curve(&r.join("metrics.jsonl")).map_err(|e| format!("{}: {e}", r.display()))
        })
        .collect::<Result<_, _>>()?;
    let shortest = curves.iter().map(Vec::len).min().unwrap_or(0);
    let mean = |i: usize, f: &dyn Fn(&(f64, f64, f64)) -> f64| {
        curves.iter().map(|c| f(&c[i])).sum::<f64>() / curves.len() as f64
    };
    let root = BitMapBackend::new(out, (1200, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((1, 2));
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
    ];
    for (p, (x_desc, x_of)) in [
        (
            "env steps",
            &(|c: &(f64, f64, f64)| c.0) as &dyn Fn(&(f64, f64, f64)) -> f64,
        ),
        ("wall-clock minutes", &|c: &(f64, f64, f64)| c.1),
    ]
    .into_iter()
    .enumerate()
    {
        let x_max = curves.iter().flatten().map(x_of).fold(1.0, f64::max);
        let mut chart = ChartBuilder::on(&panels[p])
            .caption(format!("{title}: greedy success"), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)
            .map_err(|e| format!("{e:?}"))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .draw()
            .map_err(|e| format!("{e:?}"))?;
        for (i, (run, curve)) in runs.iter().zip(&curves).enumerate() {
            let color = colors[i % colors.len()];
            let name = run
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned());
            chart
                .draw_series(LineSeries::new(
                    curve.iter().map(|c| (x_of(c), c.2)),
                    color.stroke_width(1),
                ))
                .map_err(|e| format!("{e:?}"))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        chart
            .draw_series(LineSeries::new(
                (0..shortest).map(|i| (mean(i, x_of), mean(i, &|c| c.2))),
                BLACK.stroke_width(3),
            ))
            .map_err(|e| format!("{e:?}"))?
            .label("mean")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(3)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| format!("{e:?}"))?;
    }
    root.present().map_err(|e| e.to_string())
}
