//! The paper's tracking metrics (docs/CONTROL.md, "Metrics"), accumulated one sample per
//! control period. They live with the firmware because the robot computes them over every
//! period of its run (sent as [`RunMetrics`] in the event that ends it); the simulator and the
//! daemon's scoring of telemetry use the same definitions from here.

use waylink_protocol::RunMetrics;

use crate::control::{Point, Waypoints};

/// Distance from `p` to the infinite line through `a` and `b` (to `a` if they coincide), mm.
#[inline]
pub fn cross_track_error(p: Point, a: Point, b: Point) -> f64 {
    Line::new(a, b).distance(p)
}

#[inline]
fn distance(p: Point, q: Point) -> f64 {
    libm::sqrt(squared_distance(p, q))
}

#[inline]
fn squared_distance(p: Point, q: Point) -> f64 {
    (p.x - q.x) * (p.x - q.x) + (p.y - q.y) * (p.y - q.y)
}

/// Distance from `p` to the segment `a`–`b`, mm.
#[inline]
pub fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    Segment::new(a, b).distance(p)
}

/// The line from `a` to `b`, with what the distance to it needs: all a cross-track error
/// takes of a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    a: Point,
    dx: f64,
    dy: f64,
    length_squared: f64,
    length: f64,
}

impl Line {
    #[inline]
    fn new(a: Point, b: Point) -> Self {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let length_squared = dx * dx + dy * dy;
        Self {
            a,
            dx,
            dy,
            length_squared,
            length: libm::sqrt(length_squared),
        }
    }

    /// Distance from `p` to the infinite line (to `a` if it has no length), mm.
    #[inline]
    fn distance(&self, p: Point) -> f64 {
        let (a, dx, dy) = (self.a, self.dx, self.dy);
        if self.length == 0.0 {
            return distance(p, a);
        }
        ((p.x - a.x) * dy - (p.y - a.y) * dx).abs() / self.length
    }
}

/// A segment of a path, from `a` to `b`, with the quantities the distances to it need
/// computed once: a caller that measures against the same path many times (the simulator)
/// keeps its segments ready ([`Waypoints::kept_segments`]) and gets the same results as computing
/// them per sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    line: Line,
    /// The corners of the box that holds every point `a + t·(dx, dy)`, 0 ≤ t ≤ 1, as
    /// computed in floating point (see [`squared_distance_bound`](Self::squared_distance_bound)).
    low: Point,
    high: Point,
}

impl Segment {
    /// The segment from `a` to `b`.
    #[inline]
    pub fn new(a: Point, b: Point) -> Self {
        let line = Line::new(a, b);
        let end = Point {
            x: a.x + line.dx,
            y: a.y + line.dy,
        };
        Self {
            line,
            low: Point {
                x: a.x.min(end.x),
                y: a.y.min(end.y),
            },
            high: Point {
                x: a.x.max(end.x),
                y: a.y.max(end.y),
            },
        }
    }

    /// Distance from `p` to the infinite line through the segment (to its start if it has no
    /// length), mm.
    #[inline]
    pub fn line_distance(&self, p: Point) -> f64 {
        self.line.distance(p)
    }

    /// Distance from `p` to the segment, mm.
    #[inline]
    pub fn distance(&self, p: Point) -> f64 {
        libm::sqrt(self.squared_distance(p))
    }

    /// A lower bound of [`squared_distance`](Self::squared_distance) as computed, cheaper
    /// than it: the squared distance from `p` to the segment's box.
    ///
    /// It holds for the rounded values, not only the exact ones. The nearest point
    /// `q = a + t·(dx, dy)` is computed with t in [0, 1], so t·dx lies between 0 and dx and,
    /// rounding being monotonic, q.x between a.x and the computed a.x + dx: inside the box.
    /// For `p.x` left of the box, `q.x − p.x ≥ low.x − p.x`, so the rounded |p.x − q.x| is at
    /// least the rounded `low.x − p.x`; likewise on every side and for y. Squares and their
    /// sum, rounded, keep the order, so the bound never exceeds the computed distance.
    #[inline]
    fn squared_distance_bound(&self, p: Point) -> f64 {
        let gap = |v: f64, low: f64, high: f64| {
            if v < low {
                low - v
            } else if v > high {
                v - high
            } else {
                0.0
            }
        };
        let gx = gap(p.x, self.low.x, self.high.x);
        let gy = gap(p.y, self.low.y, self.high.y);
        gx * gx + gy * gy
    }

    /// The square of [`distance`](Self::distance), before the root.
    #[inline]
    fn squared_distance(&self, p: Point) -> f64 {
        let Line {
            a,
            dx,
            dy,
            length_squared,
            ..
        } = self.line;
        let t = if length_squared == 0.0 {
            0.0
        } else {
            (((p.x - a.x) * dx + (p.y - a.y) * dy) / length_squared).clamp(0.0, 1.0)
        };
        squared_distance(
            p,
            Point {
                x: a.x + t * dx,
                y: a.y + t * dy,
            },
        )
    }
}

/// Distance from `p` to the nearest point of the polyline `path`, mm (infinite for no point).
#[inline]
pub fn distance_to_polyline<W: Waypoints + ?Sized>(p: Point, path: &W) -> f64 {
    distance_to_polyline_from(p, path, 0)
}

/// [`distance_to_polyline`], measured first to segment `hint`, the one `p` is likely nearest.
///
/// The least squared distance is found first and its root taken once: the square root of
/// IEEE 754 is correctly rounded, hence monotonic, so this is bit for bit the least of the
/// segments' distances. Over kept segments, one whose
/// [bound](Segment::squared_distance_bound) is no nearer than the nearest so far is passed
/// over: its distance cannot be less, and the least of a set does not depend on the order.
#[inline]
fn distance_to_polyline_from<W: Waypoints + ?Sized>(p: Point, path: &W, hint: usize) -> f64 {
    let Some(first) = path.waypoint(0) else {
        return f64::INFINITY;
    };
    if path.count() == 1 {
        return distance(p, first);
    }
    let nearest = match path.kept_segments() {
        Some(segments) => {
            let mut nearest = segments
                .get(hint)
                .map_or(f64::INFINITY, |segment| segment.squared_distance(p));
            for (index, segment) in segments.iter().enumerate() {
                if index != hint && segment.squared_distance_bound(p) < nearest {
                    nearest = nearest.min(segment.squared_distance(p));
                }
            }
            nearest
        }
        None => (1..path.count())
            .filter_map(|i| Some(Segment::new(path.waypoint(i - 1)?, path.waypoint(i)?)))
            .map(|segment| segment.squared_distance(p))
            .fold(f64::INFINITY, f64::min),
    };
    libm::sqrt(nearest)
}

/// The line a sample was last measured against, with the bits of its end points. A target
/// changes once in hundreds of samples, and computing a line, its square root included, is
/// most of a sample's work on a processor without a double-precision FPU.
#[derive(Clone, Copy, Default)]
struct LineMemo(Option<([u64; 4], Line)>);

impl LineMemo {
    /// The line from `from` to `to`: the one kept if it joins the same points (the same
    /// bits, so the same line), else computed and kept.
    fn line(&mut self, from: Point, to: Point) -> Line {
        let ends = [
            from.x.to_bits(),
            from.y.to_bits(),
            to.x.to_bits(),
            to.y.to_bits(),
        ];
        match self.0 {
            Some((kept, line)) if kept == ends => line,
            _ => {
                let line = Line::new(from, to);
                self.0 = Some((ends, line));
                line
            }
        }
    }
}

/// A memo is no part of the metrics' value: two metrics with the same sums are equal and
/// print the same, whatever segment each remembers.
impl PartialEq for LineMemo {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl core::fmt::Debug for LineMemo {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("LineMemo")
    }
}

/// Running sums of the tracking metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingMetrics {
    /// The line of the last sample measured against the path's points.
    last_line: LineMemo,
    samples: u64,
    cross_track_sum: f64,
    cross_track_max: f64,
    path_distance: bool,
    polyline_sum: f64,
    velocity_error_sum: f64,
    measured_error_sum: f64,
    measured_samples: u64,
}

impl Default for TrackingMetrics {
    fn default() -> Self {
        Self::new()
    }
}

/// Averages of [`TrackingMetrics`].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct MetricsSummary {
    /// Samples averaged.
    pub samples: u64,
    /// Average distance to the line through the previous and current target, mm (Table 3).
    pub avg_cross_track_error_mm: f64,
    /// Largest cross-track error, mm.
    pub max_cross_track_error_mm: f64,
    /// Average distance to the nearest point of the whole path, mm.
    pub avg_path_distance_mm: f64,
    /// Average |v − v_r| of the commanded velocity, mm/s (Table 3).
    pub avg_velocity_error_mm_s: f64,
    /// Average |v − v_r| of the velocity measured from steps, mm/s.
    pub avg_measured_velocity_error_mm_s: f64,
}

impl TrackingMetrics {
    /// No samples yet; every metric kept, the distance to the whole path included (work
    /// proportional to the path's length per sample).
    pub fn new() -> Self {
        Self {
            last_line: LineMemo::default(),
            samples: 0,
            cross_track_sum: 0.0,
            cross_track_max: 0.0,
            path_distance: true,
            polyline_sum: 0.0,
            velocity_error_sum: 0.0,
            measured_error_sum: 0.0,
            measured_samples: 0,
        }
    }

    /// No samples yet; the [`RunMetrics`] only, in constant work per sample (the robot's
    /// choice: the distance to the whole path would cost it a pass over the mission every
    /// control period). `avg_path_distance_mm` stays 0.
    pub fn without_path_distance() -> Self {
        Self {
            path_distance: false,
            ..Self::new()
        }
    }

    /// Adds one sample: the robot at `position`, heading for `path[target]` (target ≥ 1) with
    /// commanded linear velocity `v_cmd` and, if known, measured `v_meas`, reference `v_r`.
    /// False, and nothing added, if the path has no waypoint `target` (as after the mission
    /// completed, when the target index is the path's length).
    #[inline]
    pub fn add<W: Waypoints + ?Sized>(
        &mut self,
        position: Point,
        path: &W,
        target: usize,
        v_cmd: f64,
        v_meas: Option<f64>,
        v_r: f64,
    ) -> bool {
        let from = target.saturating_sub(1);
        let line = match path.kept_segments() {
            Some(segments) if target > 0 => segments.get(from).map(|segment| segment.line),
            _ => path
                .waypoint(target)
                .zip(path.waypoint(from))
                .map(|(to, from)| self.last_line.line(from, to)),
        };
        let Some(line) = line else {
            return false;
        };
        let error = line.distance(position);
        self.samples += 1;
        self.cross_track_sum += error;
        self.cross_track_max = self.cross_track_max.max(error);
        if self.path_distance {
            self.polyline_sum += distance_to_polyline_from(position, path, from);
        }
        self.velocity_error_sum += (v_cmd - v_r).abs();
        if let Some(v) = v_meas {
            self.measured_error_sum += (v - v_r).abs();
            self.measured_samples += 1;
        }
        true
    }

    /// Samples so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The averages so far (zeros before the first sample).
    pub fn summary(&self) -> MetricsSummary {
        let n = self.samples.max(1) as f64;
        MetricsSummary {
            samples: self.samples,
            avg_cross_track_error_mm: self.cross_track_sum / n,
            max_cross_track_error_mm: self.cross_track_max,
            avg_path_distance_mm: self.polyline_sum / n,
            avg_velocity_error_mm_s: self.velocity_error_sum / n,
            avg_measured_velocity_error_mm_s: self.measured_error_sum
                / self.measured_samples.max(1) as f64,
        }
    }

    /// The averages so far as the robot reports them.
    pub fn run_metrics(&self) -> RunMetrics {
        let summary = self.summary();
        RunMetrics {
            samples: u32::try_from(summary.samples).unwrap_or(u32::MAX),
            avg_cross_track_error_mm: summary.avg_cross_track_error_mm,
            max_cross_track_error_mm: summary.max_cross_track_error_mm,
            avg_velocity_error_mm_s: summary.avg_velocity_error_mm_s,
            avg_measured_velocity_error_mm_s: summary.avg_measured_velocity_error_mm_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(x: f64, y: f64) -> Point {
        Point { x, y }
    }

    #[test]
    fn cross_track_error_is_the_distance_to_the_infinite_line() {
        assert_eq!(
            cross_track_error(pt(5.0, 3.0), pt(0.0, 0.0), pt(10.0, 0.0)),
            3.0
        );
        // Beyond the segment's end: still the line distance.
        assert_eq!(
            cross_track_error(pt(50.0, -4.0), pt(0.0, 0.0), pt(10.0, 0.0)),
            4.0
        );
        assert_eq!(
            cross_track_error(pt(3.0, 4.0), pt(0.0, 0.0), pt(0.0, 0.0)),
            5.0
        );
    }

    #[test]
    fn polyline_distance_uses_the_nearest_segment_point() {
        let path = [pt(0.0, 0.0), pt(10.0, 0.0), pt(10.0, 10.0)];
        assert_eq!(
            distance_to_polyline(pt(50.0, -4.0), &path),
            (40.0f64).hypot(4.0)
        );
        assert_eq!(distance_to_polyline(pt(12.0, 5.0), &path), 2.0);
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn distances_to_a_slanted_line_and_segment_away_from_the_origin() {
        // The line through (1, 2) and (4, 6), of length 5.
        let (a, b) = (pt(1.0, 2.0), pt(4.0, 6.0));
        // (5, 2) is 4 mm along x from a: 16/5 from the line; its foot (2.44, 3.92) lies
        // within the segment (t = 0.48).
        assert!(close(cross_track_error(pt(5.0, 2.0), a, b), 3.2));
        assert!(close(point_segment_distance(pt(5.0, 2.0), a, b), 3.2));
        assert!(close(cross_track_error(pt(5.0, 2.0), b, a), 3.2));
        // (7, 10) is past b: 0 from the line, 5 from the segment's end.
        assert!(close(cross_track_error(pt(7.0, 10.0), a, b), 0.0));
        assert!(close(point_segment_distance(pt(7.0, 10.0), a, b), 5.0));
        // Before a, at (−2, −2): 5 from a.
        assert!(close(point_segment_distance(pt(-2.0, -2.0), a, b), 5.0));
        // A segment of no length is its point.
        assert!(close(point_segment_distance(pt(4.0, 6.0), a, a), 5.0));
        let single = [pt(1.0, 2.0)];
        assert!(close(distance_to_polyline(pt(4.0, 6.0), &single[..]), 5.0));
        let none: [Point; 0] = [];
        assert_eq!(distance_to_polyline(pt(4.0, 6.0), &none[..]), f64::INFINITY);
        // The segment on to (8, 3) is nearer: 2.6 from (6.56, 4.08).
        let path = [a, b, pt(8.0, 3.0)];
        assert!(close(distance_to_polyline(pt(5.0, 2.0), &path[..]), 2.6));
    }

    #[test]
    fn the_path_distance_is_kept_when_asked_and_measured_samples_count_apart() {
        let path = [pt(0.0, 0.0), pt(100.0, 0.0), pt(100.0, 100.0)];
        let mut full = TrackingMetrics::new();
        let mut robot = TrackingMetrics::without_path_distance();
        for m in [&mut full, &mut robot] {
            // Cross-track 3, 5 and 10 mm; to the path 3, √425 and 10 mm.
            m.add(pt(50.0, 3.0), &path, 1, 40.0, Some(39.0), 40.0);
            m.add(pt(120.0, -5.0), &path, 1, 37.0, Some(43.0), 40.0);
            m.add(pt(90.0, 50.0), &path, 2, 40.0, None, 40.0);
        }
        let s = full.summary();
        assert_eq!(s.samples, 3);
        assert_eq!(s.avg_cross_track_error_mm, 6.0);
        assert_eq!(s.max_cross_track_error_mm, 10.0);
        assert!(close(s.avg_path_distance_mm, (13.0 + 425f64.sqrt()) / 3.0));
        assert_eq!(s.avg_velocity_error_mm_s, 1.0);
        assert_eq!(s.avg_measured_velocity_error_mm_s, 2.0);
        assert_eq!(
            robot.summary(),
            MetricsSummary {
                avg_path_distance_mm: 0.0,
                ..s
            }
        );
        assert_eq!(
            robot.run_metrics(),
            RunMetrics {
                samples: 3,
                avg_cross_track_error_mm: 6.0,
                max_cross_track_error_mm: 10.0,
                avg_velocity_error_mm_s: 1.0,
                avg_measured_velocity_error_mm_s: 2.0,
            }
        );
        assert_eq!(TrackingMetrics::default(), TrackingMetrics::new());
        assert_eq!(TrackingMetrics::new().summary(), MetricsSummary::default());
    }

    #[test]
    fn averages_follow_the_samples() {
        let path = [pt(0.0, 0.0), pt(100.0, 0.0)];
        let mut m = TrackingMetrics::new();
        m.add(pt(10.0, 2.0), &path, 1, 40.0, Some(39.0), 40.0);
        m.add(pt(20.0, -4.0), &path, 1, 37.0, None, 40.0);
        let s = m.summary();
        assert_eq!(s.samples, 2);
        assert_eq!(s.avg_cross_track_error_mm, 3.0);
        assert_eq!(s.max_cross_track_error_mm, 4.0);
        assert_eq!(s.avg_velocity_error_mm_s, 1.5);
        assert_eq!(s.avg_measured_velocity_error_mm_s, 1.0);
        // A target past the end (mission complete) adds nothing.
        m.add(pt(0.0, 0.0), &path, 2, 0.0, None, 40.0);
        assert_eq!(m.samples(), 2);
    }

    #[test]
    fn a_remembered_segment_serves_the_same_points_only() {
        // The same target index on another path, then on the first again: each sample is
        // measured against its own path's segment, as a fresh metrics would measure it.
        let first = [pt(0.0, 0.0), pt(100.0, 0.0)];
        let second = [pt(0.0, 0.0), pt(0.0, 100.0)];
        let mut m = TrackingMetrics::without_path_distance();
        for (path, position, error) in [
            (&first, pt(50.0, 3.0), 3.0),
            (&first, pt(60.0, -4.0), 4.0),
            (&second, pt(5.0, 50.0), 5.0),
            (&first, pt(70.0, 6.0), 6.0),
        ] {
            let mut fresh = TrackingMetrics::without_path_distance();
            fresh.add(position, path, 1, 40.0, None, 40.0);
            assert_eq!(fresh.summary().max_cross_track_error_mm, error);
            let before = m.summary();
            m.add(position, path, 1, 40.0, None, 40.0);
            let after = m.summary();
            let added = after.avg_cross_track_error_mm * after.samples as f64
                - before.avg_cross_track_error_mm * before.samples as f64;
            assert!(close(added, error), "{added} for {error}");
        }
        assert_eq!(m.summary().max_cross_track_error_mm, 6.0);
    }

    /// A waypoint list that keeps its segments, as the simulator's does.
    struct Kept(std::vec::Vec<Point>, std::vec::Vec<Segment>);

    impl Waypoints for Kept {
        fn count(&self) -> usize {
            self.0.len()
        }

        fn waypoint(&self, index: usize) -> Option<Point> {
            self.0.get(index).copied()
        }

        fn kept_segments(&self) -> Option<&[Segment]> {
            Some(&self.1)
        }
    }

    fn segments(path: &[Point]) -> std::vec::Vec<Segment> {
        path.windows(2).map(|w| Segment::new(w[0], w[1])).collect()
    }

    /// A xorshift's numbers in [−0.5, 0.5).
    fn noise(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    #[test]
    fn the_polyline_distance_is_the_least_segment_distance_bit_for_bit() {
        let mut draw = noise(7);
        let mut skipped = 0;
        for round in 0..400 {
            // Paths of 2 to 12 points, some with repeated points, some on a line.
            let count = 2 + round % 11;
            let path: std::vec::Vec<Point> = (0..count)
                .map(|i| match round % 4 {
                    0 => pt(1000.0 * draw(), 1000.0 * draw()),
                    1 => pt(100.0 * i as f64, 0.0),
                    2 => pt(if i % 3 == 0 { 5.0 } else { 400.0 * draw() }, 5.0),
                    _ => pt(600.0 + 300.0 * draw(), -200.0 + 0.001 * draw()),
                })
                .collect();
            for _ in 0..50 {
                let p = pt(1500.0 * draw(), 1500.0 * draw());
                let plain = path
                    .windows(2)
                    .map(|w| point_segment_distance(p, w[0], w[1]))
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(
                    distance_to_polyline(p, &path[..]).to_bits(),
                    plain.to_bits()
                );
                let kept = Kept(path.clone(), segments(&path));
                for hint in 0..count - 1 {
                    let found = distance_to_polyline_from(p, &kept, hint);
                    assert_eq!(found.to_bits(), plain.to_bits(), "{p:?} {path:?}");
                }
                for w in path.windows(2) {
                    let segment = Segment::new(w[0], w[1]);
                    let bound = segment.squared_distance_bound(p);
                    assert!(bound <= segment.squared_distance(p), "{p:?} {w:?}");
                    skipped += usize::from(bound >= plain * plain * 1.000_001);
                }
            }
        }
        assert!(skipped > 10_000, "the bound passed over {skipped} segments");
    }

    #[test]
    fn the_bound_holds_for_points_at_the_segment_box_edges() {
        // Points a rounding away from the box and segments whose end is not a + (b − a).
        let mut draw = noise(11);
        for _ in 0..20_000 {
            let a = pt(0.1 + 1e-3 * draw(), 0.3 * draw());
            let b = pt(1e6 * draw(), 0.7 + draw());
            let segment = Segment::new(a, b);
            let along = draw() + 0.5;
            let p = pt(
                a.x + along * (b.x - a.x) + 1e-12 * draw(),
                a.y.min(b.y) - 1e-15 * (draw() + 0.5),
            );
            assert!(segment.squared_distance_bound(p) <= segment.squared_distance(p));
        }
    }

    #[test]
    fn metrics_on_kept_segments_equal_metrics_computed_per_sample() {
        let points = std::vec![
            pt(200.0, 200.0),
            pt(800.0, 200.0),
            pt(650.0, 500.0),
            pt(350.0, 500.0),
            pt(200.0, 200.0),
        ];
        let kept = Kept(points.clone(), segments(&points));
        let mut draw = noise(3);
        let (mut plain, mut stored) = (TrackingMetrics::new(), TrackingMetrics::new());
        for i in 0..5000 {
            let p = pt(500.0 + 400.0 * draw(), 350.0 + 300.0 * draw());
            let (target, v_cmd, v_meas) = (i % 6, 40.0 * draw(), Some(draw()));
            plain.add(p, &points[..], target, v_cmd, v_meas, 40.0);
            stored.add(p, &kept, target, v_cmd, v_meas, 40.0);
        }
        assert_eq!(std::format!("{plain:?}"), std::format!("{stored:?}"));
        assert!(plain.samples() > 4000);
    }
}
