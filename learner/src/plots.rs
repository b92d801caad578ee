//! Learning-curve plots, redrawn during training into `runs/<id>/plots/learning_curves.png`:
//! success rates (exploring actors and greedy evaluation apart), collision rates, mean return,
//! the loss, and the thesis's Q diagnostics (mean max-Q over fixed states, Fig. 4.3; mean
//! |Q − observed return|, Fig. 4.4).

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use throng_shared::run::{EvalRecord, LearnerRecord, Record, read_metrics};

type Series = Vec<(f64, f64)>;

/// The history the plots are drawn from.
pub struct Plots {
    dir: PathBuf,
    success: Series,
    person_collisions: Series,
    eval_success: Series,
    eval_collisions: Series,
    mean_return: Series,
    eval_return: Series,
    loss: Series,
    mean_q: Series,
    fixed_max_q: Series,
    q_gap: Series,
}

impl Plots {
    /// Empty plots drawn into `dir`.
    pub fn new(dir: PathBuf) -> Self {
        Self {
            dir,
            success: Vec::new(),
            person_collisions: Vec::new(),
            eval_success: Vec::new(),
            eval_collisions: Vec::new(),
            mean_return: Vec::new(),
            eval_return: Vec::new(),
            loss: Vec::new(),
            mean_q: Vec::new(),
            fixed_max_q: Vec::new(),
            q_gap: Vec::new(),
        }
    }

    /// Adds a learner record.
    pub fn add_learner(&mut self, record: &LearnerRecord) {
        let x = record.updates as f64;
        if record.episodes_in_period > 0 {
            self.success.push((x, record.success_rate));
            self.person_collisions
                .push((x, record.person_collision_rate));
            self.mean_return.push((x, record.mean_return));
        }
        self.loss.push((x, record.loss));
        self.mean_q.push((x, record.mean_q));
        if let Some(q) = record.fixed_max_q {
            self.fixed_max_q.push((x, q));
        }
    }

    /// Adds a greedy evaluation.
    pub fn add_eval(&mut self, record: &EvalRecord) {
        let x = record.updates as f64;
        self.eval_success.push((x, record.success_rate));
        self.eval_collisions.push((x, record.person_collision_rate));
        self.eval_return.push((x, record.mean_return));
        if let Some(gap) = record.q_return_gap {
            self.q_gap.push((x, gap));
        }
    }

    /// The plots of a finished (or running) run, from its `metrics.jsonl`.
    pub fn from_metrics(dir: PathBuf, metrics: &Path) -> std::io::Result<Self> {
        let mut plots = Self::new(dir);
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
        panel(
            &panels[0],
            "success and person collisions",
            &[
                ("success (exploring)", &self.success, blue),
                ("success (greedy eval)", &self.eval_success, green),
                ("collisions (exploring)", &self.person_collisions, orange),
                ("collisions (greedy eval)", &self.eval_collisions, red),
            ],
            Some((0.0, 1.0)),
        )?;
        panel(
            &panels[1],
            "mean return",
            &[
                ("exploring", &self.mean_return, blue),
                ("greedy eval", &self.eval_return, green),
            ],
            None,
        )?;
        panel(&panels[2], "loss", &[("loss", &self.loss, red)], None)?;
        panel(
            &panels[3],
            "Q diagnostics",
            &[
                ("mean Q(s,a) sampled", &self.mean_q, blue),
                (
                    "mean max Q, fixed states (Fig. 4.3)",
                    &self.fixed_max_q,
                    green,
                ),
                ("|Q - return| greedy (Fig. 4.4)", &self.q_gap, orange),
            ],
            None,
        )?;
        root.present().map_err(|e| e.to_string())
    }
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    series: &[(&str, &Series, RGBColor)],
    y_range: Option<(f64, f64)>,
) -> Result<(), String> {
    let points = series.iter().flat_map(|(_, s, _)| s.iter());
    let x_max = points.clone().map(|p| p.0).fold(1.0, f64::max);
    let (y_min, y_max) = y_range.unwrap_or_else(|| {
        let lo = points.clone().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let hi = points.map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && hi > lo {
            (lo, hi + 0.05 * (hi - lo))
        } else {
            (lo.min(0.0), lo.max(0.0) + 1.0)
        }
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
        .x_desc("learner updates")
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    for &(label, points, color) in series {
        if points.is_empty() {
            continue;
        }
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(|e| format!("{e:?}"))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
            });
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
