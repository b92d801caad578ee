//! `actor tune-sfm`: the grid search that picks the Social Force baseline's person strength A
//! and range B, on seeds apart from the evaluation seeds, so the baseline is a fair one.

use serde::Serialize;

use crate::evaluation::{evaluate, summarize};
use crate::policy::{Policy, SocialForceRobot};
use throng_shared::config::Config;

/// One grid point's result.
#[derive(Debug, Clone, Serialize)]
pub struct GridPoint {
    /// Person strength A.
    pub strength: f64,
    /// Person range B (metres).
    pub range: f64,
    /// Success rate per crowd size, in the order asked for.
    pub success: Vec<f64>,
    /// Person-collision rate per crowd size.
    pub person_collisions: Vec<f64>,
    /// Mean success over the crowd sizes.
    pub mean_success: f64,
}

/// Evaluates every (A, B) of the grid on `episodes` episodes per crowd size.
pub fn grid(
    config: &Config,
    strengths: &[f64],
    ranges: &[f64],
    crowds: &[usize],
    episodes: usize,
    seed: u64,
    threads: usize,
) -> Vec<GridPoint> {
    let mut points = Vec::new();
    for &strength in strengths {
        for &range in ranges {
            let mut success = Vec::new();
            let mut person_collisions = Vec::new();
            for &n in crowds {
                let mut c = config.clone();
                c.baseline.person_strength = strength;
                c.baseline.person_range = range;
                c.scenario.pedestrians = n;
                let make = || Policy::SocialForce(SocialForceRobot::new(&c));
                let s = summarize(
                    &evaluate(&c, &make, episodes, seed, threads, &|| {}),
                    "sfm",
                    &c,
                    seed,
                );
                success.push(s.success_rate);
                person_collisions.push(s.person_collision_rate);
            }
            let mean_success = success.iter().sum::<f64>() / success.len().max(1) as f64;
            points.push(GridPoint {
                strength,
                range,
                success,
                person_collisions,
                mean_success,
            });
        }
    }
    points
}

/// The grid as a table, best first.
pub fn table(points: &[GridPoint], crowds: &[usize]) -> String {
    let mut sorted: Vec<&GridPoint> = points.iter().collect();
    sorted.sort_by(|a, b| b.mean_success.total_cmp(&a.mean_success));
    let mut out = String::from("  A      B    ");
    for n in crowds {
        out.push_str(&format!(" success@{n:<3} coll@{n:<3}"));
    }
    out.push_str("  mean success\n");
    for p in sorted {
        out.push_str(&format!("  {:<6} {:<4} ", p.strength, p.range));
        for (s, c) in p.success.iter().zip(&p.person_collisions) {
            out.push_str(&format!(" {:>10.1}% {:>7.1}%", 100.0 * s, 100.0 * c));
        }
        out.push_str(&format!("  {:>11.1}%\n", 100.0 * p.mean_success));
    }
    out
}
