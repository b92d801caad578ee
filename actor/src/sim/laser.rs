//! The 2D laser scanner: ranges along evenly spaced beams against discs (people) and static
//! segments, by hand-written ray maths in the sensor frame.
//!
//! Each obstacle touches only the beams inside the angular interval it subtends from the
//! sensor, so a scan costs about one ray test per beam per obstacle side instead of one per
//! beam per obstacle. parry2d's `cast_ray` is the oracle in the tests.

use crate::sim::geometry::{StaticMap, Vec2, cross, wrap_angle};
use std::f64::consts::{PI, TAU};
use throng_shared::config::LaserConfig;
use throng_shared::seed::Rng;

/// A disc obstacle as the laser sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Centre, world frame.
    pub center: Vec2,
    /// Radius.
    pub radius: f64,
}

/// A laser scanner: its beams and their noise.
#[derive(Debug, Clone)]
pub struct Laser {
    /// Angle of beam 0 relative to the robot's heading.
    angle_min: f64,
    resolution: f64,
    max_range: f64,
    noise_std: f64,
    dropout: f64,
    /// Unit direction of each beam in the sensor frame.
    directions: Vec<Vec2>,
    /// Scratch for the map query (kept, so a scan allocates nothing).
    near: Vec<u32>,
}

impl Laser {
    /// The scanner of `config`: beam i points at −fov/2 + (i + ½)·resolution.
    pub fn new(config: &LaserConfig) -> Self {
        let beams = config.beams();
        let resolution = config.resolution_deg.to_radians();
        let angle_min = -config.fov_deg.to_radians() / 2.0 + resolution / 2.0;
        let directions = (0..beams)
            .map(|i| {
                let (s, c) = (angle_min + i as f64 * resolution).sin_cos();
                Vec2::new(c, s)
            })
            .collect();
        Self {
            angle_min,
            resolution,
            max_range: config.max_range,
            noise_std: config.noise_std,
            dropout: config.dropout,
            directions,
            near: Vec::new(),
        }
    }

    /// Number of beams.
    pub fn beams(&self) -> usize {
        self.directions.len()
    }

    /// Maximum range (metres); beams that hit nothing return it.
    pub fn max_range(&self) -> f64 {
        self.max_range
    }

    /// The world-frame angle of beam `i` for a sensor with heading `heading`.
    pub fn beam_angle(&self, i: usize, heading: f64) -> f64 {
        heading + self.angle_min + i as f64 * self.resolution
    }

    /// Scans from `position` with `heading` against `discs` and the map's segments, writing
    /// one range per beam into `ranges` (metres). Noise and dropout, when configured, draw
    /// from `rng`.
    pub fn scan(
        &mut self,
        position: Vec2,
        heading: f64,
        discs: &[Disc],
        map: &StaticMap,
        rng: &mut Rng,
        ranges: &mut [f32],
    ) {
        let ranges = &mut ranges[..self.beams()];
        let mut best = [0f64; throng_shared::wire::MAX_BEAMS];
        let best = &mut best[..self.beams()];
        best.fill(self.max_range);
        let (sin, cos) = heading.sin_cos();
        // World → sensor frame: rotate by −heading about the sensor.
        let to_sensor = |p: Vec2| {
            let d = p - position;
            Vec2::new(cos * d.x + sin * d.y, -sin * d.x + cos * d.y)
        };

        let mut near = std::mem::take(&mut self.near);
        map.near(position, self.max_range, &mut near);
        for &i in &near {
            let s = map.segments()[i as usize];
            self.cast_segment(to_sensor(s.a), to_sensor(s.b), best);
        }
        self.near = near;
        for disc in discs {
            self.cast_disc(to_sensor(disc.center), disc.radius, best);
        }

        for (out, &r) in ranges.iter_mut().zip(best.iter()) {
            let mut r = r;
            if self.dropout > 0.0 && rng.chance(self.dropout) {
                r = self.max_range;
            } else if self.noise_std > 0.0 {
                r = (r + self.noise_std * rng.normal()).clamp(0.0, self.max_range);
            }
            *out = r as f32;
        }
    }

    /// Calls `f(i)` for every beam whose angle lies in [lo, lo + width] (sensor frame,
    /// `width` in [0, π]).
    fn for_beams_in(&self, lo: f64, width: f64, mut f: impl FnMut(usize)) {
        let beams = self.beams() as f64;
        // Offset of the interval's start from beam 0's angle, in [0, 2π).
        let start = (lo - self.angle_min).rem_euclid(TAU);
        for shift in [0.0, -TAU] {
            let a = start + shift;
            let b = a + width;
            if b < 0.0 {
                continue;
            }
            let first = (a / self.resolution).ceil().max(0.0);
            let last = (b / self.resolution).floor().min(beams - 1.0);
            let mut i = first;
            while i <= last {
                f(i as usize);
                i += 1.0;
            }
        }
    }

    /// Ranges to segment (a, b), given in the sensor frame.
    fn cast_segment(&self, a: Vec2, b: Vec2, best: &mut [f64]) {
        let e = b - a;
        let area = cross(a, e); // twice the signed area of (origin, a, b)
        let len = e.norm();
        if len == 0.0 || (area / len).abs() >= self.max_range {
            // Degenerate, or the whole line is out of range.
            return;
        }
        if area == 0.0 {
            // The sensor is on the segment's line: beams along it graze its end only.
            return;
        }
        let (pa, pb) = (a.y.atan2(a.x), b.y.atan2(b.x));
        let mut width = wrap_angle(pb - pa);
        let mut lo = pa;
        if width < 0.0 {
            lo = pb;
            width = -width;
        }
        // A small margin so that beams through the very ends are tested; the exact test below
        // decides.
        let margin = 1e-9;
        let directions = &self.directions;
        self.for_beams_in(lo - margin, (width + 2.0 * margin).min(PI), |i| {
            let d = directions[i];
            let denom = cross(d, e);
            if denom == 0.0 {
                return;
            }
            let t = area / denom;
            let s = cross(a, d) / denom;
            if t >= 0.0 && (-1e-12..=1.0 + 1e-12).contains(&s) && t < best[i] {
                best[i] = t;
            }
        });
    }

    /// Ranges to the disc at `c` (sensor frame) of radius `r`.
    fn cast_disc(&self, c: Vec2, r: f64, best: &mut [f64]) {
        let dist2 = c.norm_squared();
        let dist = dist2.sqrt();
        if dist - r >= self.max_range {
            return;
        }
        if dist <= r {
            // The sensor is inside the disc (only after a collision): every beam starts in it.
            best.fill(0.0);
            return;
        }
        let half = (r / dist).asin();
        let center = c.y.atan2(c.x);
        let r2 = r * r;
        let directions = &self.directions;
        self.for_beams_in(center - half, 2.0 * half, |i| {
            let b = directions[i].dot(&c);
            let disc = r2 - (dist2 - b * b);
            if disc >= 0.0 {
                let t = b - disc.sqrt();
                if t >= 0.0 && t < best[i] {
                    best[i] = t;
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Segment;
    use nalgebra::{Isometry2, Point2, Vector2};
    use parry2d_f64::query::{Ray, RayCast};
    use parry2d_f64::shape::{Ball, Segment as ParrySegment};
    use throng_shared::config::Config;

    fn laser(fov_deg: f64) -> Laser {
        let mut config = Config::default().laser;
        config.fov_deg = fov_deg;
        Laser::new(&config)
    }

    /// The oracle: parry2d's `cast_ray` against every shape, for every beam (parry2d's f64
    /// build: in f32 its own rounding at grazing incidence exceeds the 1e-4 m tolerance).
    fn oracle(laser: &Laser, pos: Vec2, heading: f64, discs: &[Disc], map: &StaticMap) -> Vec<f64> {
        (0..laser.beams())
            .map(|i| {
                let angle = laser.beam_angle(i, heading);
                let ray = Ray::new(
                    Point2::new(pos.x, pos.y),
                    Vector2::new(angle.cos(), angle.sin()),
                );
                let max = laser.max_range();
                let mut best = max;
                for s in map.segments() {
                    let shape =
                        ParrySegment::new(Point2::new(s.a.x, s.a.y), Point2::new(s.b.x, s.b.y));
                    if let Some(t) = shape.cast_local_ray(&ray, max, true) {
                        best = best.min(t);
                    }
                }
                for d in discs {
                    let iso = Isometry2::translation(d.center.x, d.center.y);
                    if let Some(t) = Ball::new(d.radius).cast_ray(&iso, &ray, max, true) {
                        best = best.min(t);
                    }
                }
                best
            })
            .collect()
    }

    fn hallway_map() -> StaticMap {
        StaticMap::new(vec![
            Segment::new(0.0, -2.0, 20.0, -2.0),
            Segment::new(0.0, 2.0, 20.0, 2.0),
            Segment::new(0.0, -2.0, 0.0, 2.0),
            Segment::new(20.0, -2.0, 20.0, 2.0),
        ])
    }

    #[test]
    fn beams_match_parry_cast_ray_on_random_scenes() {
        let mut rng = Rng::new(2024);
        let mut ranges = vec![0f32; 360];
        for scene in 0..300 {
            let fov = if scene % 3 == 0 { 270.0 } else { 360.0 };
            let mut laser = laser(fov);
            // 10 random segments and 20 random discs around the sensor.
            let mut segments = Vec::new();
            for _ in 0..10 {
                let (x, y) = (rng.range(-8.0, 8.0), rng.range(-8.0, 8.0));
                let (dx, dy) = (rng.range(-6.0, 6.0), rng.range(-6.0, 6.0));
                segments.push(Segment::new(x, y, x + dx, y + dy));
            }
            let map = StaticMap::new(segments);
            let pos = Vec2::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
            let discs: Vec<Disc> = (0..20)
                .map(|_| {
                    loop {
                        let c = Vec2::new(rng.range(-11.0, 11.0), rng.range(-11.0, 11.0));
                        let radius = rng.range(0.1, 0.6);
                        if (c - pos).norm() > radius + 0.05 {
                            break Disc { center: c, radius };
                        }
                    }
                })
                .collect();
            let heading = rng.range(-PI, PI);
            laser.scan(pos, heading, &discs, &map, &mut Rng::new(0), &mut ranges);
            let expected = oracle(&laser, pos, heading, &discs, &map);
            for (i, (&got, want)) in ranges.iter().zip(&expected).enumerate() {
                assert!(
                    (f64::from(got) - want).abs() <= 1e-4,
                    "scene {scene} beam {i}: {got} vs parry {want}"
                );
            }
        }
    }

    #[test]
    fn an_empty_corridor_reads_the_walls() {
        let mut laser = laser(360.0);
        let map = hallway_map();
        let mut ranges = vec![0f32; 360];
        laser.scan(
            Vec2::new(10.0, 0.0),
            0.0,
            &[],
            &map,
            &mut Rng::new(0),
            &mut ranges,
        );
        // Beam 270 points at −180° + 270.5° = 90.5°: nearly straight at the left wall, 2 m away.
        let expected = 2.0 / (90.5f64.to_radians() - std::f64::consts::FRAC_PI_2).cos();
        assert!((f64::from(ranges[270]) - expected).abs() < 1e-5);
        // Along the corridor, the end walls are out of range.
        assert_eq!(ranges[180], 10.0);
    }

    #[test]
    fn noise_and_dropout_stay_within_range() {
        let mut config = Config::default().laser;
        config.noise_std = 0.5;
        config.dropout = 0.1;
        let mut laser = Laser::new(&config);
        let mut ranges = vec![0f32; 360];
        let mut rng = Rng::new(1);
        laser.scan(
            Vec2::new(10.0, 0.0),
            0.0,
            &[],
            &hallway_map(),
            &mut rng,
            &mut ranges,
        );
        assert!(ranges.iter().all(|&r| (0.0..=10.0).contains(&r)));
        assert!(ranges.iter().filter(|&&r| r == 10.0).count() > 10);
    }
}
