//! Pictures of one episode: a top-down view with the walls, the robot's path and every
//! pedestrian's path shaded from light (start) to dark (end), the bodies drawn at a few time
//! marks, the waypoint, and a cross where a collision happened. As a PNG, or an animated GIF.

use std::path::Path;

use anyhow::{Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::policy::Policy;
use crate::sim::env::Env;
use crate::sim::geometry::Vec2;
use throng_shared::wire::Outcome;

/// Positions over one episode.
#[derive(Debug, Clone)]
pub struct Trace {
    /// The robot's centre at each step (index 0: the start).
    pub robot: Vec<Vec2>,
    /// Every pedestrian's centre at each step.
    pub pedestrians: Vec<Vec<Vec2>>,
    /// The waypoint.
    pub goal: Vec2,
    /// How it ended.
    pub outcome: Outcome,
    /// Seconds per step.
    pub step_time: f64,
}

/// Runs the episode of `seed` under `policy`, recording positions.
pub fn record(env: &mut Env, policy: &mut Policy, seed: u64) -> Trace {
    env.reset(seed);
    policy.seed_episode(seed);
    let mut robot = vec![env.robot().position];
    let mut pedestrians = vec![env.crowd().position.clone()];
    let outcome = loop {
        let command = policy.act(env);
        let result = env.step(command);
        robot.push(env.robot().position);
        pedestrians.push(env.crowd().position.clone());
        if let Some(outcome) = result.outcome {
            break outcome;
        }
    };
    Trace {
        robot,
        pedestrians,
        goal: env.goal(),
        outcome,
        step_time: env.step_time(),
    }
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Pixels per metre in pictures.
const SCALE: f64 = 60.0;

fn canvas_size(env: &Env) -> (u32, u32) {
    let (lo, hi) = env.scenario().bounds();
    let w = ((hi.x - lo.x) * SCALE).clamp(300.0, 2000.0) as u32 + 60;
    let h = ((hi.y - lo.y) * SCALE).clamp(200.0, 1400.0) as u32 + 110;
    (w, h)
}

/// A step longer than this (m) is a person replaced by a new one, not a walk.
const REPLACED_JUMP: f64 = 1.0;

/// Draws the picture of `trace` up to step `until` on `area`.
fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    env: &Env,
    trace: &Trace,
    until: usize,
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    area.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let (lo, hi) = env.scenario().bounds();
    let margin = 0.5;
    let mut chart: Chart<DB> = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(lo.x - margin..hi.x + margin, lo.y - margin..hi.y + margin)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{e:?}");

    for s in env.scenario().map().segments() {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(s.a.x, s.a.y), (s.b.x, s.b.y)],
                BLACK.stroke_width(3),
            )))
            .map_err(err)?;
    }
    let steps = until.min(trace.robot.len() - 1);
    let shade = |base: (u8, u8, u8), t: f64| {
        // Light at the start, full colour at the end.
        let mix = |c: u8| (255.0 - (255.0 - f64::from(c)) * (0.25 + 0.75 * t)) as u8;
        RGBColor(mix(base.0), mix(base.1), mix(base.2))
    };
    let total = (trace.robot.len() - 1).max(1) as f64;
    let people = trace.pedestrians.first().map_or(0, Vec::len);
    for p in 0..people {
        for k in 1..=steps {
            let (a, b) = (trace.pedestrians[k - 1][p], trace.pedestrians[k][p]);
            if (b - a).norm() > REPLACED_JUMP {
                continue; // a person replaced by a new one (the arena's arrivals): no trail between them
            }
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(a.x, a.y), (b.x, b.y)],
                    shade((200, 90, 30), k as f64 / total).stroke_width(2),
                )))
                .map_err(err)?;
        }
    }
    for k in 1..=steps {
        let (a, b) = (trace.robot[k - 1], trace.robot[k]);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(a.x, a.y), (b.x, b.y)],
                shade((20, 60, 200), k as f64 / total).stroke_width(3),
            )))
            .map_err(err)?;
    }
    // Bodies at a few time marks (every 3 s) and at the current step.
    let every = ((3.0 / trace.step_time).round() as usize).max(1);
    let px = |r: f64| (r * SCALE * 0.9).max(2.0) as i32;
    let marks: Vec<usize> = (0..=steps)
        .step_by(every)
        .chain(std::iter::once(steps))
        .collect();
    for &k in &marks {
        let t = k as f64 / total;
        for q in &trace.pedestrians[k] {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (q.x, q.y),
                    px(env.crowd().radius()),
                    shade((200, 90, 30), t).stroke_width(1),
                )))
                .map_err(err)?;
        }
        let r = trace.robot[k];
        chart
            .draw_series(std::iter::once(Circle::new(
                (r.x, r.y),
                px(env.robot().radius()),
                shade((20, 60, 200), t).filled(),
            )))
            .map_err(err)?;
    }
    chart
        .draw_series(std::iter::once(Cross::new(
            (trace.goal.x, trace.goal.y),
            8,
            GREEN.stroke_width(3),
        )))
        .map_err(err)?;
    let collided = matches!(
        trace.outcome,
        Outcome::PersonCollision | Outcome::StruckFromBehind | Outcome::WallCollision
    );
    if collided && steps == trace.robot.len() - 1 {
        let r = trace.robot[steps];
        chart
            .draw_series(std::iter::once(Cross::new(
                (r.x, r.y),
                12,
                RED.stroke_width(4),
            )))
            .map_err(err)?;
    }
    Ok(())
}

fn title(trace: &Trace, until: usize, what: &str) -> String {
    let steps = until.min(trace.robot.len() - 1);
    format!(
        "{what} | t = {:.1} s | {}",
        steps as f64 * trace.step_time,
        if steps == trace.robot.len() - 1 {
            format!("{:?}", trace.outcome)
        } else {
            "…".into()
        }
    )
}

/// Writes the whole episode as one PNG.
pub fn png(env: &Env, trace: &Trace, what: &str, path: &Path) -> Result<()> {
    throng_shared::plot::register_font();
    let area = BitMapBackend::new(path, canvas_size(env)).into_drawing_area();
    draw(
        &area,
        env,
        trace,
        usize::MAX,
        &title(trace, usize::MAX, what),
    )?;
    area.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Writes the episode as an animated GIF, one frame per `frame_steps` steps.
pub fn gif(env: &Env, trace: &Trace, what: &str, path: &Path, frame_steps: usize) -> Result<()> {
    throng_shared::plot::register_font();
    let frame_steps = frame_steps.max(1);
    let delay_ms = (frame_steps as f64 * trace.step_time * 1000.0) as u32;
    let area = BitMapBackend::gif(path, canvas_size(env), delay_ms)
        .with_context(|| format!("creating {}", path.display()))?
        .into_drawing_area();
    let last = trace.robot.len() - 1;
    let mut k = 0;
    loop {
        draw(&area, env, trace, k, &title(trace, k, what))?;
        area.present()
            .with_context(|| format!("writing {}", path.display()))?;
        if k >= last {
            break;
        }
        k = (k + frame_steps).min(last);
    }
    Ok(())
}
