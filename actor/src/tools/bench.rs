//! `actor bench-sim`: what the simulator costs on one core.
//!
//! - env steps/s for a scenario: everything an actor does per step but the network (the
//!   social force sub-steps, collisions, the laser scan, the observation, the reward and the
//!   n-step assembly), under a fixed cycle of commands from the discrete grid;
//! - laser scans/s alone, 360 beams against 20 discs and 10 wall segments.

use std::time::Instant;

use crate::process::actor::{ActionTaken, step_env};
use crate::process::nstep::NStepBuffer;
use crate::sim::env::Env;
use crate::sim::geometry::{Segment, StaticMap, Vec2};
use crate::sim::laser::{Disc, Laser};
use crate::sim::robot::ActionGrid;
use throng_shared::config::Config;
use throng_shared::seed::Rng;

/// Measured figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimBench {
    /// Env steps measured.
    pub steps: u64,
    /// Env steps per second on one core.
    pub steps_per_second: f64,
    /// Microseconds per env step.
    pub micros_per_step: f64,
    /// Laser scans measured.
    pub scans: u64,
    /// Scans per second.
    pub scans_per_second: f64,
    /// Microseconds per 360-beam scan with 20 discs and 10 segments.
    pub micros_per_scan: f64,
}

/// What an actor does per step besides the network: a fixed cycle of grid commands through
/// the actor's own [`step_env`] (the env step and the n-step assembly).
pub struct SimLoop {
    grid: ActionGrid,
    nstep: NStepBuffer,
    limits: throng_shared::config::RobotConfig,
    step: u64,
    episode: u64,
}

impl SimLoop {
    /// A loop for `config`; resets `env` to its first episode.
    pub fn new(config: &Config, env: &mut Env) -> Self {
        env.reset(0);
        Self {
            grid: ActionGrid::new(config),
            nstep: NStepBuffer::new(config.n_step(), config.gamma()),
            limits: config.robot.clone(),
            step: 0,
            episode: 0,
        }
    }

    /// Takes `steps` env steps (resetting finished episodes); returns the reward steps summed
    /// into emitted transitions (so the work cannot be optimised away).
    pub fn run(&mut self, env: &mut Env, steps: u64) -> u64 {
        let mut emitted = 0u64;
        for _ in 0..steps {
            let index = (self.step as usize / 7) % self.grid.len();
            self.step += 1;
            let taken = ActionTaken {
                command: self.grid.command(index),
                action_index: index as u32,
                q_taken: 0.0,
            };
            let result = step_env(env, &mut self.nstep, taken, &self.limits, |t, _, _| {
                emitted += u64::from(t.steps)
            });
            if result.outcome.is_some() {
                self.episode += 1;
                env.reset(self.episode);
            }
        }
        emitted
    }
}

/// Measures `steps` env steps of `config`'s scenario and `scans` scans.
pub fn run(config: &Config, steps: u64, scans: u64) -> SimBench {
    let mut env = Env::new(config);
    let mut sim = SimLoop::new(config, &mut env);
    sim.run(&mut env, steps / 10); // warm up
    let start = Instant::now();
    std::hint::black_box(sim.run(&mut env, steps));
    let step_time = start.elapsed().as_secs_f64();

    let (mut laser, map, discs) = scan_scene(config);
    let mut ranges = vec![0f32; laser.beams()];
    let mut rng = Rng::new(0);
    let start = Instant::now();
    for k in 0..scans {
        let heading = (k % 360) as f64 * 0.0174;
        laser.scan(
            Vec2::new(10.0, 0.2),
            heading,
            &discs,
            &map,
            &mut rng,
            &mut ranges,
        );
        std::hint::black_box(&ranges);
    }
    let scan_time = start.elapsed().as_secs_f64();
    SimBench {
        steps,
        steps_per_second: steps as f64 / step_time,
        micros_per_step: step_time * 1e6 / steps as f64,
        scans,
        scans_per_second: scans as f64 / scan_time,
        micros_per_scan: scan_time * 1e6 / scans as f64,
    }
}

/// The laser benchmark's scene: a 20 m × 4 m hallway split into 10 wall segments, 20 people.
pub fn scan_scene(config: &Config) -> (Laser, StaticMap, Vec<Disc>) {
    let laser = Laser::new(&config.laser);
    let mut segments = Vec::new();
    for i in 0..4 {
        let x = i as f64 * 5.0;
        segments.push(Segment::new(x, -2.0, x + 5.0, -2.0));
        segments.push(Segment::new(x, 2.0, x + 5.0, 2.0));
    }
    segments.push(Segment::new(0.0, -2.0, 0.0, 2.0));
    segments.push(Segment::new(20.0, -2.0, 20.0, 2.0));
    let mut rng = Rng::new(11);
    let discs = (0..20)
        .map(|_| Disc {
            center: Vec2::new(rng.range(0.5, 19.5), rng.range(-1.6, 1.6)),
            radius: 0.3,
        })
        .filter(|d| (d.center - Vec2::new(10.0, 0.2)).norm() > 0.7)
        .chain((0..20).map(|i| Disc {
            center: Vec2::new(1.0 + i as f64 * 0.9, if i % 2 == 0 { 1.2 } else { -1.2 }),
            radius: 0.3,
        }))
        .take(20)
        .collect();
    (laser, StaticMap::new(segments), discs)
}
