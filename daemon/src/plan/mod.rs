//! Path planning with a probabilistic roadmap (Kavraki et al. 1996): sample collision-free
//! configurations of the robot's disc, connect near neighbours with collision-free straight
//! segments, search the roadmap with A*, shorten the path by shortcutting, then space the
//! waypoints so the controller tracks corners well. Deterministic for a given seed.
//! `POST /api/plan` and `waylinkd plan REQUEST.json` take the same [`PlanRequest`].

pub mod budget;
pub mod geometry;

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use waylink_firmware::Point;

pub use budget::{MAX_WORK, PLAN_TIME, Stop};
use geometry::{Obstacle, distance};

/// The arena: x in [0, width], y in [0, height], mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    /// Width, mm.
    pub width: f64,
    /// Height, mm.
    pub height: f64,
}

/// The robot's radius a plan keeps from obstacles by default, mm (an e-puck's).
pub const ROBOT_RADIUS_MM: f64 = 37.0;

fn default_radius() -> f64 {
    ROBOT_RADIUS_MM
}
fn default_margin() -> f64 {
    5.0
}
fn default_seed() -> u64 {
    1
}
fn default_samples() -> usize {
    500
}
fn default_spacing() -> f64 {
    50.0
}

/// A planning request (millimetres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// The arena.
    pub arena: Arena,
    /// Robot radius (e-puck: 37 mm).
    #[serde(default = "default_radius")]
    pub robot_radius: f64,
    /// Extra clearance kept from obstacles and walls.
    #[serde(default = "default_margin")]
    pub margin: f64,
    /// Start point.
    pub start: Point,
    /// Goal point.
    pub goal: Point,
    /// Seed of the sampling.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Roadmap samples (the budget).
    #[serde(default = "default_samples")]
    pub samples: usize,
    /// Largest distance between consecutive waypoints of the answer.
    #[serde(default = "default_spacing")]
    pub spacing: f64,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}

/// Size of the roadmap built.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RoadmapSize {
    /// Nodes (start and goal included).
    pub nodes: usize,
    /// Collision-free edges.
    pub edges: usize,
}

/// A planned path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Waypoints from the start to the goal, ready to upload.
    pub waypoints: Vec<Point>,
    /// Length of the path, mm.
    pub path_length_mm: f64,
    /// The roadmap.
    pub roadmap: RoadmapSize,
}

/// Why there is no plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The request is not well formed.
    #[error("{0}")]
    Invalid(String),
    /// The start or goal cannot hold the robot.
    #[error("{which} ({x}, {y}) {why}")]
    Blocked {
        /// `start` or `goal`.
        which: &'static str,
        /// X, mm.
        x: f64,
        /// Y, mm.
        y: f64,
        /// What is in the way.
        why: String,
    },
    /// The roadmap does not connect start and goal.
    #[error(
        "no path found with {samples} samples: raise `samples`, lower `margin` or `robot_radius`, or check that the obstacles leave a passage wider than {width:.0} mm"
    )]
    NoPath {
        /// Samples used.
        samples: usize,
        /// The disc diameter the passage must admit, mm.
        width: f64,
    },
    /// The path, spaced as asked, has more waypoints than a robot holds.
    #[error(
        "the path needs {needed} waypoints at a spacing of {spacing} mm, more than the {limit} a robot holds: raise `spacing` to at least {min_spacing:.0} mm"
    )]
    TooManyWaypoints {
        /// Waypoints the spaced path would have.
        needed: usize,
        /// Waypoints an answer may hold.
        limit: usize,
        /// The spacing asked for, mm.
        spacing: f64,
        /// The smallest spacing that fits the limit, mm.
        min_spacing: f64,
    },
    /// The request would cost more than the planner's CPU budget.
    #[error(
        "the plan would cost about {estimate} work units (segment-edge tests), more than the limit of {limit}: lower `samples` or the number of obstacle edges (a circle counts 1, a rect 4, a polygon its points)"
    )]
    TooCostly {
        /// The estimate, work units ([`budget::work`]).
        estimate: u64,
        /// [`MAX_WORK`].
        limit: u64,
    },
    /// The plan ran past its deadline.
    #[error(
        "the plan ran past its limit of {seconds} s and was stopped: lower `samples` or the number of obstacles"
    )]
    TimedOut {
        /// The time it had, s.
        seconds: f64,
    },
    /// The plan was cancelled (its client went away).
    #[error("the plan was cancelled")]
    Cancelled,
}

/// Largest arena side, mm (100 m).
pub const MAX_ARENA_MM: f64 = 100_000.0;
/// Largest roadmap budget: the roadmap's work grows with its square.
pub const MAX_SAMPLES: usize = 5_000;
/// Most obstacles a request may hold.
pub const MAX_OBSTACLES: usize = 256;
/// Most vertices of one polygon obstacle.
pub const MAX_POLYGON_POINTS: usize = 64;
/// Waypoints an answer holds at most when no robot's capacity is known: the emulated
/// robot's default capacity.
pub const DEFAULT_MAX_WAYPOINTS: usize = 1024;
const NEIGHBOURS: usize = 12;

struct World<'a> {
    request: &'a PlanRequest,
    clearance: f64,
}

impl World<'_> {
    fn wall_problem(&self, p: Point) -> Option<String> {
        let (c, a) = (self.clearance, self.request.arena);
        (p.x < c || p.y < c || p.x > a.width - c || p.y > a.height - c).then(|| {
            format!(
                "is outside the arena or closer than {c} mm (robot radius plus margin) to its wall"
            )
        })
    }

    /// True if the robot's disc can travel the segment.
    fn free(&self, a: Point, b: Point) -> bool {
        self.wall_problem(a).is_none()
            && self.wall_problem(b).is_none()
            && self
                .request
                .obstacles
                .iter()
                .all(|o| o.distance_to_segment(a, b) > self.clearance)
    }
}

#[derive(PartialEq)]
struct Open(f64, usize);

impl Eq for Open {}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

fn check(request: &PlanRequest) -> Result<(), PlanError> {
    let invalid = |m: String| Err(PlanError::Invalid(m));
    let a = request.arena;
    let side = 0.0..=MAX_ARENA_MM;
    if !(side.contains(&a.width) && side.contains(&a.height) && a.width > 0.0 && a.height > 0.0) {
        return invalid(format!(
            "arena must have a positive width and height of at most {MAX_ARENA_MM} mm, got {} × {}",
            a.width, a.height
        ));
    }
    if !(request.robot_radius.is_finite() && request.robot_radius > 0.0) {
        return invalid(format!(
            "robot_radius must be positive, got {}",
            request.robot_radius
        ));
    }
    if !(request.margin.is_finite() && request.margin >= 0.0) {
        return invalid(format!(
            "margin must be zero or more, got {}",
            request.margin
        ));
    }
    if !(request.spacing.is_finite() && request.spacing >= 1.0) {
        return invalid(format!(
            "spacing must be at least 1 mm, got {}",
            request.spacing
        ));
    }
    if request.samples == 0 || request.samples > MAX_SAMPLES {
        return invalid(format!(
            "samples must be 1 to {MAX_SAMPLES}, got {}",
            request.samples
        ));
    }
    for (which, p) in [("start", request.start), ("goal", request.goal)] {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return invalid(format!("{which} is not a finite point"));
        }
    }
    if request.obstacles.len() > MAX_OBSTACLES {
        return invalid(format!(
            "at most {MAX_OBSTACLES} obstacles, got {}",
            request.obstacles.len()
        ));
    }
    for (i, o) in request.obstacles.iter().enumerate() {
        if let Obstacle::Polygon { points } = o
            && points.len() > MAX_POLYGON_POINTS
        {
            return invalid(format!(
                "obstacle {i}: a polygon has at most {MAX_POLYGON_POINTS} points, got {}",
                points.len()
            ));
        }
        if let Some(problem) = o.problem() {
            return invalid(format!("obstacle {i}: {problem}"));
        }
    }
    Ok(())
}

/// Plans a path for `request` whose answer holds at most [`DEFAULT_MAX_WAYPOINTS`], within
/// [`PLAN_TIME`].
pub fn plan(request: &PlanRequest) -> Result<Plan, PlanError> {
    plan_within(request, DEFAULT_MAX_WAYPOINTS, &Stop::after(PLAN_TIME))
}

/// Plans a path for `request` whose answer holds at most `max_waypoints` (the capacity of
/// the robot that will drive it), ending with [`PlanError::TimedOut`] or
/// [`PlanError::Cancelled`] when `stop` says so. A request whose [`budget::work`] is over
/// [`MAX_WORK`] is refused before any planning.
pub fn plan_within(
    request: &PlanRequest,
    max_waypoints: usize,
    stop: &Stop,
) -> Result<Plan, PlanError> {
    check(request)?;
    let estimate = budget::work(request);
    if estimate > MAX_WORK {
        return Err(PlanError::TooCostly {
            estimate,
            limit: MAX_WORK,
        });
    }
    let world = World {
        request,
        clearance: request.robot_radius + request.margin,
    };
    for (which, p) in [("start", request.start), ("goal", request.goal)] {
        if let Some(why) = world.wall_problem(p) {
            return Err(PlanError::Blocked {
                which,
                x: p.x,
                y: p.y,
                why,
            });
        }
        if let Some(i) = request
            .obstacles
            .iter()
            .position(|o| o.distance_to_segment(p, p) <= world.clearance)
        {
            let why = format!(
                "leaves the robot less than {} mm from obstacle {i}",
                world.clearance
            );
            return Err(PlanError::Blocked {
                which,
                x: p.x,
                y: p.y,
                why,
            });
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(request.seed);
    let mut nodes = vec![request.start, request.goal];
    let (c, arena) = (world.clearance, request.arena);
    let mut attempts = 0;
    while nodes.len() < request.samples + 2 && attempts < request.samples * 20 {
        attempts += 1;
        stop.check()?;
        if arena.width <= 2.0 * c || arena.height <= 2.0 * c {
            break;
        }
        let p = Point {
            x: rng.random_range(c..arena.width - c),
            y: rng.random_range(c..arena.height - c),
        };
        if world.free(p, p) {
            nodes.push(p);
        }
    }
    // Roadmap: each node tries its nearest neighbours.
    let mut adjacency: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nodes.len()];
    let mut edges = 0;
    for i in 0..nodes.len() {
        stop.check()?;
        let mut near: Vec<(f64, usize)> = (0..nodes.len())
            .filter(|&j| j != i)
            .map(|j| (distance(nodes[i], nodes[j]), j))
            .collect();
        let nearest = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        if near.len() > NEIGHBOURS {
            near.select_nth_unstable_by(NEIGHBOURS, nearest);
            near.truncate(NEIGHBOURS);
        }
        near.sort_by(nearest);
        for &(d, j) in &near {
            if adjacency[i].iter().any(|&(k, _)| k == j) {
                continue;
            }
            if world.free(nodes[i], nodes[j]) {
                adjacency[i].push((j, d));
                adjacency[j].push((i, d));
                edges += 1;
            }
        }
    }
    let route = astar(&nodes, &adjacency, 0, 1).ok_or(PlanError::NoPath {
        samples: nodes.len() - 2,
        width: 2.0 * world.clearance,
    })?;
    let points: Vec<Point> = route.iter().map(|&i| nodes[i]).collect();
    let short = shortcut(&world, &points, stop)?;
    let needed = spaced_len(&short, request.spacing);
    if needed > max_waypoints {
        let length: f64 = short.windows(2).map(|w| distance(w[0], w[1])).sum();
        let room = max_waypoints.saturating_sub(short.len()).max(1);
        return Err(PlanError::TooManyWaypoints {
            needed,
            limit: max_waypoints,
            spacing: request.spacing,
            min_spacing: (length / room as f64).ceil(),
        });
    }
    let waypoints = space(&short, request.spacing);
    let path_length_mm = waypoints.windows(2).map(|w| distance(w[0], w[1])).sum();
    Ok(Plan {
        waypoints,
        path_length_mm,
        roadmap: RoadmapSize {
            nodes: nodes.len(),
            edges,
        },
    })
}

fn astar(
    nodes: &[Point],
    adjacency: &[Vec<(usize, f64)>],
    start: usize,
    goal: usize,
) -> Option<Vec<usize>> {
    let mut cost = vec![f64::INFINITY; nodes.len()];
    let mut came = vec![usize::MAX; nodes.len()];
    let mut open = BinaryHeap::new();
    cost[start] = 0.0;
    open.push(Open(distance(nodes[start], nodes[goal]), start));
    while let Some(Open(_, i)) = open.pop() {
        if i == goal {
            let mut route = vec![goal];
            while *route.last()? != start {
                route.push(came[*route.last()?]);
            }
            route.reverse();
            return Some(route);
        }
        for &(j, d) in &adjacency[i] {
            let c = cost[i] + d;
            if c < cost[j] {
                cost[j] = c;
                came[j] = i;
                open.push(Open(c + distance(nodes[j], nodes[goal]), j));
            }
        }
    }
    None
}

/// Greedy shortcutting: from each kept point, jump to the farthest later point in view.
fn shortcut(world: &World<'_>, points: &[Point], stop: &Stop) -> Result<Vec<Point>, PlanError> {
    let mut out = vec![points[0]];
    let mut i = 0;
    while i < points.len() - 1 {
        let mut next = i + 1;
        for j in (i + 2..points.len()).rev() {
            stop.check()?;
            if world.free(points[i], points[j]) {
                next = j;
                break;
            }
        }
        out.push(points[next]);
        i = next;
    }
    Ok(out)
}

/// Steps of `spacing` at most that cover the segment `a`–`b` (at least one).
fn steps(a: Point, b: Point, spacing: f64) -> usize {
    (distance(a, b) / spacing).ceil().max(1.0) as usize
}

/// The number of waypoints [`space`] makes of `points`, computed without making them.
fn spaced_len(points: &[Point], spacing: f64) -> usize {
    points
        .windows(2)
        .map(|w| steps(w[0], w[1], spacing))
        .fold(1, usize::saturating_add)
}

/// Inserts evenly spaced points so that no two consecutive waypoints are farther apart than
/// `spacing`; the corners are kept.
fn space(points: &[Point], spacing: f64) -> Vec<Point> {
    let mut out = vec![points[0]];
    for w in points.windows(2) {
        let n = steps(w[0], w[1], spacing);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            out.push(Point {
                x: w[0].x + t * (w[1].x - w[0].x),
                y: w[0].y + t * (w[1].y - w[0].y),
            });
        }
    }
    out
}

/// The paper's setup: a 1000 × 1600 mm table, from (200, 200) to (700, 1400), with obstacles
/// placed across the direct line so the path must go around them.
pub fn paper_example() -> PlanRequest {
    let p = |x, y| Point { x, y };
    PlanRequest {
        arena: Arena {
            width: 1000.0,
            height: 1600.0,
        },
        robot_radius: default_radius(),
        margin: default_margin(),
        start: p(200.0, 200.0),
        goal: p(700.0, 1400.0),
        seed: 1,
        samples: default_samples(),
        spacing: default_spacing(),
        obstacles: vec![
            Obstacle::Circle {
                x: 330.0,
                y: 520.0,
                r: 110.0,
            },
            Obstacle::Rect {
                x0: 420.0,
                y0: 760.0,
                x1: 1000.0,
                y1: 860.0,
            },
            Obstacle::Rect {
                x0: 0.0,
                y0: 1040.0,
                x1: 560.0,
                y1: 1120.0,
            },
            Obstacle::Polygon {
                points: vec![p(650.0, 1180.0), p(820.0, 1230.0), p(760.0, 1320.0)],
            },
        ],
    }
}
