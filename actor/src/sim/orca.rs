//! Optimal reciprocal collision avoidance (van den Berg, Guy, Lin, Manocha 2011), the model of
//! CrowdNav's humans: each pedestrian picks the velocity closest to its preferred one that is
//! collision-free for `time_horizon` seconds against every neighbour, taking half the
//! responsibility for avoiding each (the half-planes of the paper's section 5.2), solved by
//! the paper's incremental 2D linear program with its fallback for crowded, infeasible cases
//! (section 5.3).
//!
//! Where this differs from the paper (and from RVO2, the reference implementation): walls are
//! not polygonal obstacles with their own velocity obstacles. Each wall segment within
//! `neighbor_distance` adds one hard half-plane at its closest point, "do not close the gap
//! d − r to the wall faster than (d − r) / time_horizon_walls", which the fallback never
//! relaxes; the crowd's hard wall constraint backs it up. CrowdNav's scenarios have no walls.
//! And where the fallback leaves people overlapping (in jams of 20), the crowd pushes them
//! apart (`Crowd::separate_overlaps`).

use crate::sim::geometry::{StaticMap, Vec2};
use throng_shared::config::OrcaConfig;

/// A boundary of the permitted velocities: those `v` with det(direction, point − v) ≤ 0, i.e.
/// on the left of the directed line.
#[derive(Debug, Clone, Copy)]
struct Line {
    point: Vec2,
    direction: Vec2,
}

/// One body a pedestrian avoids.
#[derive(Debug, Clone, Copy)]
pub struct Neighbour {
    /// Position.
    pub position: Vec2,
    /// Velocity.
    pub velocity: Vec2,
    /// Radius of its disc.
    pub radius: f64,
}

/// The solver, with its scratch memory (reused from step to step: nothing is allocated once
/// the buffers have grown to the crowd's size).
#[derive(Debug, Clone)]
pub struct Orca {
    params: OrcaConfig,
    lines: Vec<Line>,
    projected: Vec<Line>,
    nearest: Vec<(f64, u32)>,
    walls: Vec<u32>,
}

const EPSILON: f64 = 1e-9;

fn det(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

impl Orca {
    /// A solver with CrowdNav's (or the configured) parameters.
    pub fn new(params: &OrcaConfig) -> Self {
        Self {
            params: params.clone(),
            lines: Vec::new(),
            projected: Vec::new(),
            nearest: Vec::new(),
            walls: Vec::new(),
        }
    }

    /// The new velocity of body `index` of `bodies` (which avoids all the others) after a
    /// step of `dt`, heading for `goal` at `speed`.
    pub fn velocity(
        &mut self,
        index: usize,
        bodies: &[Neighbour],
        goal: Vec2,
        speed: f64,
        dt: f64,
        map: &StaticMap,
    ) -> Vec2 {
        let me = bodies[index];
        self.lines.clear();
        self.wall_lines(me, map);
        let walls = self.lines.len();

        // The nearest `max_neighbors` within range, nearest first.
        let range2 = self.params.neighbor_distance * self.params.neighbor_distance;
        self.nearest.clear();
        for (i, other) in bodies.iter().enumerate() {
            let d2 = (other.position - me.position).norm_squared();
            if i != index && d2 < range2 {
                self.nearest.push((d2, i as u32));
            }
        }
        self.nearest.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        self.nearest.truncate(self.params.max_neighbors as usize);
        for k in 0..self.nearest.len() {
            let other = bodies[self.nearest[k].1 as usize];
            let line = self.reciprocal_line(me, other, dt);
            self.lines.push(line);
        }

        // Preferred velocity: toward the goal at `speed`, slowing within a metre of it (RVO2's).
        let to_goal = goal - me.position;
        let preferred = if to_goal.norm() > 1.0 {
            to_goal * (speed / to_goal.norm())
        } else {
            to_goal * speed
        };
        let mut result = Vec2::zeros();
        let failed = linear_program_2(&self.lines, speed, preferred, false, &mut result);
        if failed < self.lines.len() {
            linear_program_3(
                &self.lines,
                walls,
                failed,
                speed,
                &mut result,
                &mut self.projected,
            );
        }
        result
    }

    /// One hard half-plane per nearby wall segment (see the module docs).
    fn wall_lines(&mut self, me: Neighbour, map: &StaticMap) {
        map.near(me.position, self.params.neighbor_distance, &mut self.walls);
        for &i in &self.walls {
            let q = map.segments()[i as usize].closest_point(me.position);
            let away = me.position - q;
            let d = away.norm();
            if d < EPSILON {
                continue;
            }
            let normal = away / d;
            let gap = (d - me.radius).max(0.0);
            // Permitted: v · normal ≥ −gap / τ.
            self.lines.push(Line {
                point: -normal * (gap / self.params.time_horizon_walls),
                direction: Vec2::new(normal.y, -normal.x),
            });
        }
    }

    /// The paper's ORCA half-plane of `me` induced by `other`, taking half the responsibility.
    fn reciprocal_line(&self, me: Neighbour, other: Neighbour, dt: f64) -> Line {
        let relative_position = other.position - me.position;
        let relative_velocity = me.velocity - other.velocity;
        let dist2 = relative_position.norm_squared();
        // Both discs grow by the safety space, as CrowdNav's RVO2 agents do.
        let combined = me.radius + other.radius + 2.0 * self.params.safety_space;
        let combined2 = combined * combined;
        let inv_horizon = 1.0 / self.params.time_horizon;

        let (direction, u) = if dist2 > combined2 {
            // No collision yet. w: from the centre of the truncation circle to the velocity.
            let w = relative_velocity - relative_position * inv_horizon;
            let w_len2 = w.norm_squared();
            let dot = w.dot(&relative_position);
            if dot < 0.0 && dot * dot > combined2 * w_len2 {
                // Closest to the truncation circle.
                let w_len = w_len2.sqrt();
                let unit = w / w_len;
                (
                    Vec2::new(unit.y, -unit.x),
                    unit * (combined * inv_horizon - w_len),
                )
            } else {
                // Closest to one of the cone's legs.
                let leg = (dist2 - combined2).sqrt();
                let (p, r) = (relative_position, combined);
                let direction = if det(p, w) > 0.0 {
                    Vec2::new(p.x * leg - p.y * r, p.x * r + p.y * leg) / dist2
                } else {
                    -Vec2::new(p.x * leg + p.y * r, -p.x * r + p.y * leg) / dist2
                };
                let along = relative_velocity.dot(&direction);
                (direction, direction * along - relative_velocity)
            }
        } else {
            // Already overlapping: get apart within this step.
            let inv_dt = 1.0 / dt;
            let w = relative_velocity - relative_position * inv_dt;
            let w_len = w.norm().max(EPSILON);
            let unit = w / w_len;
            (
                Vec2::new(unit.y, -unit.x),
                unit * (combined * inv_dt - w_len),
            )
        };
        Line {
            point: me.velocity + u * 0.5,
            direction,
        }
    }
}

/// The velocity on line `line` within the disc of radius `radius` that is closest to
/// `optimum` (or furthest along it when `direction_only`), subject to lines before it; false
/// when there is none.
fn linear_program_1(
    lines: &[Line],
    line: usize,
    radius: f64,
    optimum: Vec2,
    direction_only: bool,
    result: &mut Vec2,
) -> bool {
    let Line { point, direction } = lines[line];
    let dot = point.dot(&direction);
    let discriminant = dot * dot + radius * radius - point.norm_squared();
    if discriminant < 0.0 {
        // The disc misses the line.
        return false;
    }
    let root = discriminant.sqrt();
    let (mut t_left, mut t_right) = (-dot - root, -dot + root);
    for earlier in &lines[..line] {
        let denominator = det(direction, earlier.direction);
        let numerator = det(earlier.direction, point - earlier.point);
        if denominator.abs() <= EPSILON {
            // Parallel lines.
            if numerator < 0.0 {
                return false;
            }
            continue;
        }
        let t = numerator / denominator;
        if denominator >= 0.0 {
            t_right = t_right.min(t);
        } else {
            t_left = t_left.max(t);
        }
        if t_left > t_right {
            return false;
        }
    }
    let t = if direction_only {
        if optimum.dot(&direction) > 0.0 {
            t_right
        } else {
            t_left
        }
    } else {
        direction.dot(&(optimum - point)).clamp(t_left, t_right)
    };
    *result = point + direction * t;
    true
}

/// The velocity within the disc of radius `radius` and every line's half-plane closest to
/// `optimum`; returns the number of lines satisfied before one proved infeasible (all of
/// them on success).
fn linear_program_2(
    lines: &[Line],
    radius: f64,
    optimum: Vec2,
    direction_only: bool,
    result: &mut Vec2,
) -> usize {
    *result = if direction_only {
        optimum * radius
    } else if optimum.norm_squared() > radius * radius {
        optimum.normalize() * radius
    } else {
        optimum
    };
    for (i, line) in lines.iter().enumerate() {
        if det(line.direction, line.point - *result) > 0.0 {
            let previous = *result;
            if !linear_program_1(lines, i, radius, optimum, direction_only, result) {
                *result = previous;
                return i;
            }
        }
    }
    lines.len()
}

/// The fallback when the half-planes leave nothing: the velocity that violates the soft
/// lines (those from `hard` on) least, keeping the `hard` first ones.
fn linear_program_3(
    lines: &[Line],
    hard: usize,
    begin: usize,
    radius: f64,
    result: &mut Vec2,
    projected: &mut Vec<Line>,
) {
    let mut distance = 0.0;
    for i in begin..lines.len() {
        if det(lines[i].direction, lines[i].point - *result) <= distance {
            continue;
        }
        projected.clear();
        projected.extend_from_slice(&lines[..hard]);
        for j in hard..i {
            let determinant = det(lines[i].direction, lines[j].direction);
            let point = if determinant.abs() <= EPSILON {
                if lines[i].direction.dot(&lines[j].direction) > 0.0 {
                    // Same direction: line j adds nothing.
                    continue;
                }
                (lines[i].point + lines[j].point) * 0.5
            } else {
                lines[i].point
                    + lines[i].direction
                        * (det(lines[j].direction, lines[i].point - lines[j].point) / determinant)
            };
            projected.push(Line {
                point,
                direction: (lines[j].direction - lines[i].direction).normalize(),
            });
        }
        let previous = *result;
        let outward = Vec2::new(-lines[i].direction.y, lines[i].direction.x);
        if linear_program_2(projected, radius, outward, true, result) < projected.len() {
            // Only rounding can make this fail; keep the previous result.
            *result = previous;
        }
        distance = det(lines[i].direction, lines[i].point - *result);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::config::Config;

    fn solver() -> Orca {
        Orca::new(&Config::default().crowd.orca)
    }

    fn body(x: f64, y: f64, vx: f64, vy: f64) -> Neighbour {
        Neighbour {
            position: Vec2::new(x, y),
            velocity: Vec2::new(vx, vy),
            radius: 0.3,
        }
    }

    #[test]
    fn alone_a_pedestrian_takes_its_preferred_velocity() {
        let mut orca = solver();
        let me = body(0.0, 0.0, 0.0, 0.0);
        let v = orca.velocity(
            0,
            &[me],
            Vec2::new(10.0, 0.0),
            1.0,
            0.05,
            &StaticMap::new(Vec::new()),
        );
        assert!((v - Vec2::new(1.0, 0.0)).norm() < 1e-12, "{v}");
    }

    #[test]
    fn a_head_on_encounter_turns_aside_by_half_and_keeps_within_the_speed_limit() {
        let mut orca = solver();
        // Two pedestrians 4 m apart walking at each other at 1 m/s: they would touch in 1.7 s,
        // within the 5 s horizon, so each must change its velocity.
        let a = body(0.0, 0.0, 1.0, 0.0);
        let b = body(4.0, 0.01, -1.0, 0.0);
        let map = StaticMap::new(Vec::new());
        let va = orca.velocity(0, &[a, b], Vec2::new(10.0, 0.0), 1.0, 0.05, &map);
        let vb = orca.velocity(1, &[a, b], Vec2::new(-6.0, 0.01), 1.0, 0.05, &map);
        assert!(va.norm() <= 1.0 + 1e-9 && vb.norm() <= 1.0 + 1e-9);
        assert!(va.y.abs() > 1e-3 && vb.y.abs() > 1e-3, "{va} {vb}");
        // Reciprocity: they turn to opposite sides, and together their new relative velocity
        // leaves the velocity obstacle (no contact within the horizon at constant velocity).
        assert!(va.y * vb.y < 0.0, "{va} {vb}");
        let rel_p = b.position - a.position;
        let rel_v = va - vb;
        let t_closest = (rel_p.dot(&rel_v) / rel_v.norm_squared()).clamp(0.0, 5.0);
        let closest = (rel_p - rel_v * t_closest).norm();
        assert!(closest >= 0.6 - 1e-6, "closest approach {closest}");
    }
}
