//! The holonomic robot: a disc driven by body-frame velocity commands (v_x, v_y, ω) under speed
//! and acceleration limits, and the discrete command grid DQN chooses from.

use crate::sim::geometry::{Vec2, rotate};
use throng_networks::network::project_action;
use throng_shared::config::{Config, RobotConfig};
use throng_shared::wire::ACTION_DIM;

/// A body-frame velocity command: forward, leftward (m/s) and turn rate (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Forward speed.
    pub vx: f64,
    /// Leftward speed.
    pub vy: f64,
    /// Turn rate, counter-clockwise.
    pub omega: f64,
}

impl Command {
    /// The command in units of the limits, as it travels on the wire and enters the critic.
    pub fn normalized(&self, limits: &RobotConfig) -> [f32; ACTION_DIM] {
        let w = if limits.max_turn_rate > 0.0 {
            self.omega / limits.max_turn_rate
        } else {
            0.0
        };
        [
            (self.vx / limits.max_speed) as f32,
            (self.vy / limits.max_speed) as f32,
            w as f32,
        ]
    }

    /// The command that moves the robot, facing `heading`, at `velocity` in the world frame
    /// without turning.
    pub fn from_world_velocity(velocity: Vec2, heading: f64) -> Self {
        let body = rotate(velocity, -heading);
        Command {
            vx: body.x,
            vy: body.y,
            omega: 0.0,
        }
    }

    /// The command from a continuous action in units of the limits (DDPG, TD3), through the
    /// one projection the networks use too ([`project_action`]): components into [-1, 1], the
    /// linear speed to `max_speed`. `normalized` of the result gives the projected action back.
    pub fn from_normalized(action: &[f32], limits: &RobotConfig) -> Self {
        let mut a = [0f32; ACTION_DIM];
        for (to, from) in a.iter_mut().zip(action) {
            *to = *from;
        }
        project_action(&mut a);
        Self {
            vx: f64::from(a[0]) * limits.max_speed,
            vy: f64::from(a[1]) * limits.max_speed,
            omega: f64::from(a[2]) * limits.max_turn_rate,
        }
    }
}

/// The discrete commands, in the documented order: every forward heading at every speed, the
/// reverse headings, stop, then turn left and turn right when turning is on.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionGrid {
    commands: Vec<Command>,
}

impl ActionGrid {
    /// The grid of `config.robot.actions`, with `[ablation]`'s stop and turns.
    pub fn new(config: &Config) -> Self {
        let a = &config.robot.actions;
        let turn_rate = if config.turns() {
            config.ablation.turn_rate
        } else {
            0.0
        };
        let polar = |speed: f64, heading_deg: f64| {
            let (s, c) = heading_deg.to_radians().sin_cos();
            Command {
                vx: speed * c,
                vy: speed * s,
                omega: 0.0,
            }
        };
        let mut commands = Vec::new();
        for &heading in &a.headings_deg {
            for &speed in &a.speeds {
                commands.push(polar(speed, heading));
            }
        }
        for &heading in &a.reverse_headings_deg {
            commands.push(polar(a.reverse_speed, heading));
        }
        if config.ablation.stop_action {
            commands.push(Command::default());
        }
        if turn_rate > 0.0 {
            for omega in [turn_rate, -turn_rate] {
                commands.push(Command {
                    vx: 0.0,
                    vy: 0.0,
                    omega,
                });
            }
        }
        Self { commands }
    }

    /// Number of commands.
    pub fn len(&self) -> usize {
        self.commands.len()
    }

    /// Whether the grid is empty (never, for a validated configuration).
    pub fn is_empty(&self) -> bool {
        self.commands.is_empty()
    }

    /// Command `index`.
    pub fn command(&self, index: usize) -> Command {
        self.commands[index]
    }

    /// Every command, in order.
    pub fn commands(&self) -> &[Command] {
        &self.commands
    }
}

/// The robot's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Centre, world frame.
    pub position: Vec2,
    /// Heading (radians, world frame).
    pub heading: f64,
    /// Current body-frame velocity.
    pub velocity: Command,
    limits: RobotConfig,
}

impl Robot {
    /// A robot at rest at `position` facing `heading`.
    pub fn new(limits: &RobotConfig, position: Vec2, heading: f64) -> Self {
        Self {
            position,
            heading,
            velocity: Command::default(),
            limits: limits.clone(),
        }
    }

    /// Puts the robot at rest at `position` facing `heading` (no allocation).
    pub fn place(&mut self, position: Vec2, heading: f64) {
        self.position = position;
        self.heading = heading;
        self.velocity = Command::default();
    }

    /// Radius of the robot's disc.
    pub fn radius(&self) -> f64 {
        self.limits.radius
    }

    /// The robot's limits.
    pub fn limits(&self) -> &RobotConfig {
        &self.limits
    }

    /// World-frame linear velocity.
    pub fn world_velocity(&self) -> Vec2 {
        rotate(Vec2::new(self.velocity.vx, self.velocity.vy), self.heading)
    }

    /// Moves for `dt` toward the commanded velocity: the linear velocity changes by at most
    /// `max_accel · dt` (as a vector), the turn rate by `max_turn_accel · dt`, and both stay
    /// within their speed limits.
    pub fn step(&mut self, command: Command, dt: f64) {
        let l = &self.limits;
        let mut target = Vec2::new(command.vx, command.vy);
        let speed = target.norm();
        if speed > l.max_speed {
            target *= l.max_speed / speed;
        }
        let current = Vec2::new(self.velocity.vx, self.velocity.vy);
        let mut change = target - current;
        let max_change = l.max_accel * dt;
        let norm = change.norm();
        if norm > max_change {
            change *= max_change / norm;
        }
        let v = current + change;
        let omega_target = command.omega.clamp(-l.max_turn_rate, l.max_turn_rate);
        let max_turn_change = l.max_turn_accel * dt;
        let omega = self.velocity.omega
            + (omega_target - self.velocity.omega).clamp(-max_turn_change, max_turn_change);
        self.velocity = Command {
            vx: v.x,
            vy: v.y,
            omega,
        };
        self.position += self.world_velocity() * dt;
        self.heading += omega * dt;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::config::Config;

    #[test]
    fn the_default_grid_has_strong_sideways_moves_a_slow_reverse_and_no_turns() {
        let config = Config::default();
        let grid = ActionGrid::new(&config);
        assert_eq!(grid.len(), config.discrete_actions());
        assert_eq!(grid.len(), 17);
        // No stop: in a scene that does not move it would be absorbing for a greedy policy.
        assert!(grid.commands().iter().all(|c| c.vx.hypot(c.vy) > 0.1));
        let max = config.robot.max_speed;
        assert!(grid.commands().iter().any(|c| (c.vy - max).abs() < 1e-9));
        assert!(grid.commands().iter().any(|c| (c.vy + max).abs() < 1e-9));
        let reverse = grid.commands().iter().filter(|c| c.vx < -1e-9);
        assert!(reverse.clone().count() >= 1);
        assert!(reverse.clone().all(|c| c.vx.hypot(c.vy) <= 0.5));
        assert!(grid.commands().iter().all(|c| c.omega == 0.0));
        assert!(
            grid.commands()
                .iter()
                .all(|c| c.vx.hypot(c.vy) <= max + 1e-9)
        );
    }

    #[test]
    fn acceleration_and_speed_are_limited() {
        let config = Config::default().robot;
        let mut robot = Robot::new(&config, Vec2::zeros(), 0.0);
        let command = Command {
            vx: 5.0,
            vy: 0.0,
            omega: 0.0,
        };
        robot.step(command, 0.1);
        assert!((robot.velocity.vx - config.max_accel * 0.1).abs() < 1e-12);
        for _ in 0..100 {
            robot.step(command, 0.1);
        }
        assert!((robot.velocity.vx - config.max_speed).abs() < 1e-12);
    }

    #[test]
    fn continuous_actions_are_clipped_to_the_speed_limit() {
        let config = Config::default().robot;
        let c = Command::from_normalized(&[1.0, 1.0, 0.0], &config);
        // The projection runs in f32 (as the networks do): exact to its precision.
        assert!((c.vx.hypot(c.vy) - config.max_speed).abs() < 1e-6);
        let back = c.normalized(&config);
        assert!((back[0] - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
    }
}
