//! Static geometry: walls, pillars and user-drawn polygons as line segments, held as parry2d
//! shapes in a parry2d BVH so that queries near a point touch only the nearby segments.
//!
//! The simulator works in f64 (`nalgebra::Vector2<f64>`); parry2d 0.25 is f32, so the BVH is
//! queried with slightly dilated f32 boxes and the exact maths runs on the f64 copies.

use nalgebra::{Point2, Vector2};
use parry2d::bounding_volume::Aabb;
use parry2d::partitioning::{Bvh, BvhBuildStrategy};
use parry2d::shape::Segment as ParrySegment;

/// A 2D vector in world metres.
pub type Vec2 = Vector2<f64>;

/// One static line segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// One end.
    pub a: Vec2,
    /// The other end.
    pub b: Vec2,
}

impl Segment {
    /// The segment from (x0, y0) to (x1, y1).
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self {
            a: Vec2::new(x0, y0),
            b: Vec2::new(x1, y1),
        }
    }

    /// The point of the segment closest to `p`.
    pub fn closest_point(&self, p: Vec2) -> Vec2 {
        let e = self.b - self.a;
        let len2 = e.norm_squared();
        if len2 == 0.0 {
            return self.a;
        }
        let t = ((p - self.a).dot(&e) / len2).clamp(0.0, 1.0);
        self.a + e * t
    }

    /// The segment as a parry2d shape (f32).
    pub fn to_parry(&self) -> ParrySegment {
        ParrySegment::new(
            Point2::new(self.a.x as f32, self.a.y as f32),
            Point2::new(self.b.x as f32, self.b.y as f32),
        )
    }
}

/// All static geometry of a scenario.
#[derive(Debug, Clone)]
pub struct StaticMap {
    segments: Vec<Segment>,
    bvh: Bvh,
}

impl StaticMap {
    /// A map of `segments`.
    pub fn new(segments: Vec<Segment>) -> Self {
        let leaves: Vec<Aabb> = segments.iter().map(|s| s.to_parry().local_aabb()).collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::default(), &leaves);
        Self { segments, bvh }
    }

    /// Every segment.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Replaces `out` with the indices of segments whose bounding box comes within `radius` of
    /// `center` (a superset of the segments within `radius`).
    pub fn near(&self, center: Vec2, radius: f64, out: &mut Vec<u32>) {
        out.clear();
        if self.segments.is_empty() {
            return;
        }
        // Dilated by a millimetre so that f32 rounding never drops a segment at the edge.
        let r = (radius + 1e-3) as f32;
        let c = Point2::new(center.x as f32, center.y as f32);
        let query = Aabb::new(Point2::new(c.x - r, c.y - r), Point2::new(c.x + r, c.y + r));
        out.extend(self.bvh.intersect_aabb(&query));
    }

    /// Distance from `p` to the nearest segment among `candidates`, with the closest point.
    pub fn nearest(&self, p: Vec2, candidates: &[u32]) -> Option<(f64, Vec2)> {
        candidates
            .iter()
            .map(|&i| {
                let q = self.segments[i as usize].closest_point(p);
                ((p - q).norm(), q)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }
}

/// The segments of a closed polygon.
pub fn polygon_segments(corners: &[[f64; 2]]) -> impl Iterator<Item = Segment> + '_ {
    (0..corners.len()).map(move |i| {
        let [x0, y0] = corners[i];
        let [x1, y1] = corners[(i + 1) % corners.len()];
        Segment::new(x0, y0, x1, y1)
    })
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// The 2D cross product a × b.
pub fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// `v` rotated by `angle` radians.
pub fn rotate(v: Vec2, angle: f64) -> Vec2 {
    let (s, c) = angle.sin_cos();
    Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_clamps_to_the_ends() {
        let s = Segment::new(0.0, 0.0, 2.0, 0.0);
        assert_eq!(s.closest_point(Vec2::new(1.0, 1.0)), Vec2::new(1.0, 0.0));
        assert_eq!(s.closest_point(Vec2::new(-1.0, 1.0)), Vec2::new(0.0, 0.0));
        assert_eq!(s.closest_point(Vec2::new(5.0, -1.0)), Vec2::new(2.0, 0.0));
    }

    #[test]
    fn near_finds_exactly_the_segments_close_by() {
        let map = StaticMap::new(vec![
            Segment::new(0.0, 0.0, 1.0, 0.0),
            Segment::new(10.0, 0.0, 11.0, 0.0),
            Segment::new(0.0, 5.0, 1.0, 5.0),
        ]);
        let mut out = Vec::new();
        map.near(Vec2::new(0.5, 1.0), 1.5, &mut out);
        assert_eq!(out, vec![0]);
        map.near(Vec2::new(0.5, 2.5), 3.0, &mut out);
        out.sort_unstable();
        assert_eq!(out, vec![0, 2]);
        let (d, q) = map.nearest(Vec2::new(0.5, 1.0), &[0, 2]).unwrap();
        assert!((d - 1.0).abs() < 1e-12 && q == Vec2::new(0.5, 0.0));
    }

    #[test]
    fn angles_wrap_into_the_half_open_interval() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(-2.0 * PI + 0.1) - 0.1).abs() < 1e-12);
    }
}
