//! The PRM planner: planned paths are collision-free by an independent check, start and goal
//! are respected, impossible requests fail with the right error, and the simulated robot
//! drives a planned path to the goal without its disc touching an obstacle.

use std::time::Duration;
use waylink_firmware::Point;
use waylink_robot::sim::{SimConfig, simulate};
use waylinkd::plan::geometry::Obstacle;

use waylinkd::plan::{
    Arena, DEFAULT_MAX_WAYPOINTS, MAX_WORK, PLAN_TIME, PlanError, PlanRequest, Stop, paper_example,
    plan, plan_within,
};

/// Clearance of point `p` from an obstacle, by sampling its outline densely (independent of
/// the planner's exact segment geometry). Negative inside.
fn clearance(p: Point, o: &Obstacle) -> f64 {
    let outline: Vec<Point> = match o {
        Obstacle::Circle { x, y, r } => return (p.x - x).hypot(p.y - y) - r,
        Obstacle::Rect { x0, y0, x1, y1 } => vec![
            Point { x: *x0, y: *y0 },
            Point { x: *x1, y: *y0 },
            Point { x: *x1, y: *y1 },
            Point { x: *x0, y: *y1 },
        ],
        Obstacle::Polygon { points } => points.clone(),
    };
    let n = outline.len();
    let mut best = f64::INFINITY;
    let mut inside = true;
    for i in 0..n {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        for k in 0..=200 {
            let t = k as f64 / 200.0;
            best = best.min((p.x - (a.x + t * (b.x - a.x))).hypot(p.y - (a.y + t * (b.y - a.y))));
        }
        let side = (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
        let orientation = {
            let c = outline[(i + 2) % n];
            (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
        };
        if side * orientation < 0.0 {
            inside = false;
        }
    }
    if inside { -best } else { best }
}

/// Smallest clearance along the path, sampled every millimetre, over every obstacle and wall.
fn path_clearance(waypoints: &[Point], request: &PlanRequest) -> f64 {
    let mut worst = f64::INFINITY;
    for w in waypoints.windows(2) {
        let steps = ((w[1].x - w[0].x).hypot(w[1].y - w[0].y)).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let p = Point {
                x: w[0].x + t * (w[1].x - w[0].x),
                y: w[0].y + t * (w[1].y - w[0].y),
            };
            for o in &request.obstacles {
                worst = worst.min(clearance(p, o));
            }
            worst = worst
                .min(p.x)
                .min(p.y)
                .min(request.arena.width - p.x)
                .min(request.arena.height - p.y);
        }
    }
    worst
}

#[test]
fn the_papers_setup_is_planned_around_the_obstacles() {
    let request = paper_example();
    let planned = plan(&request).unwrap();
    let w = &planned.waypoints;
    assert_eq!(w.first(), Some(&request.start));
    assert_eq!(w.last(), Some(&request.goal));
    let worst = path_clearance(w, &request);
    assert!(
        worst >= request.robot_radius + request.margin - 0.01,
        "clearance {worst}"
    );
    let direct = (request.goal.x - request.start.x).hypot(request.goal.y - request.start.y);
    assert!(
        planned.path_length_mm > direct + 10.0,
        "the obstacles force a detour: {} vs {direct}",
        planned.path_length_mm
    );
    assert!(
        w.windows(2)
            .all(|p| (p[1].x - p[0].x).hypot(p[1].y - p[0].y) <= request.spacing + 1e-9)
    );
    assert!(planned.roadmap.nodes > 400 && planned.roadmap.edges > planned.roadmap.nodes);
    assert_eq!(
        plan(&request).unwrap(),
        planned,
        "the same seed gives the same plan"
    );
}

#[test]
fn many_seeds_and_layouts_give_collision_free_paths() {
    for seed in 0..10 {
        let mut request = paper_example();
        request.seed = seed;
        request.margin = 2.0 + seed as f64;
        let planned = plan(&request).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let worst = path_clearance(&planned.waypoints, &request);
        assert!(
            worst >= request.robot_radius + request.margin - 0.01,
            "seed {seed}: clearance {worst}"
        );
    }
}

#[test]
fn impossible_requests_fail_with_the_reason() {
    let mut request = paper_example();
    request.start = Point { x: 330.0, y: 520.0 };
    assert!(matches!(
        plan(&request),
        Err(PlanError::Blocked { which: "start", .. })
    ));
    let mut request = paper_example();
    request.goal = Point {
        x: 990.0,
        y: 1400.0,
    };
    let error = plan(&request).unwrap_err();
    assert!(
        matches!(error, PlanError::Blocked { which: "goal", .. }),
        "{error}"
    );
    assert!(error.to_string().contains("wall"));
    let mut request = paper_example();
    request.obstacles.push(Obstacle::Rect {
        x0: 0.0,
        y0: 900.0,
        x1: 1000.0,
        y1: 950.0,
    });
    let error = plan(&request).unwrap_err();
    assert!(matches!(error, PlanError::NoPath { .. }), "{error}");
    assert!(error.to_string().contains("raise `samples`"));
    let mut request = paper_example();
    request.obstacles.push(Obstacle::Circle {
        x: 1.0,
        y: 1.0,
        r: 0.0,
    });
    assert!(
        plan(&request)
            .unwrap_err()
            .to_string()
            .contains("obstacle 4: circle radius 0 must be positive")
    );
    let request = PlanRequest {
        arena: Arena {
            width: -1.0,
            height: 5.0,
        },
        ..paper_example()
    };
    assert!(matches!(plan(&request), Err(PlanError::Invalid(_))));
}

#[test]
fn the_simulated_robot_drives_a_planned_path_without_touching_an_obstacle() {
    // The controller cuts corners by up to about d_T (27 mm): plan with that much margin.
    let mut request = paper_example();
    request.margin = 30.0;
    let planned = plan(&request).unwrap();
    let path: Vec<Point> = planned.waypoints.clone();
    let config = SimConfig {
        start: waylink_firmware::Pose {
            x: 200.0,
            y: 200.0,
            theta: 1.0,
        },
        record_every: 1,
        ..SimConfig::default()
    };
    let result = simulate(&path, &config);
    assert!(result.reached_all_waypoints, "{result:?}");
    let goal = request.goal;
    let end = result.final_true_pose;
    assert!(
        (end.x - goal.x).hypot(end.y - goal.y) <= 30.0,
        "stops near the goal: {end:?}"
    );
    let worst = result
        .trajectory
        .iter()
        .flat_map(|s| {
            request.obstacles.iter().map(move |o| {
                clearance(
                    Point {
                        x: s.true_pose.x,
                        y: s.true_pose.y,
                    },
                    o,
                )
            })
        })
        .fold(f64::INFINITY, f64::min);
    assert!(
        worst > request.robot_radius,
        "the robot's centre came within {worst} mm of an obstacle (radius 37)"
    );
}

#[test]
fn oversized_requests_are_refused_with_the_limit_named() {
    let open = |width: f64, goal: f64, spacing: f64| PlanRequest {
        arena: Arena {
            width,
            height: width,
        },
        start: Point { x: 100.0, y: 100.0 },
        goal: Point { x: goal, y: goal },
        samples: 1,
        spacing,
        obstacles: Vec::new(),
        ..paper_example()
    };
    // A straight 141 m path at 1 mm spacing would be 141 000 waypoints.
    let error = plan(&open(100_000.0, 99_900.0, 1.0)).unwrap_err();
    assert!(
        matches!(error, PlanError::TooManyWaypoints { limit: 1024, .. }),
        "{error}"
    );
    assert!(
        error
            .to_string()
            .contains("raise `spacing` to at least 139 mm"),
        "{error}"
    );
    // The same path at a spacing it allows fits the robot.
    let planned = plan(&open(100_000.0, 99_900.0, 139.0)).unwrap();
    assert!(planned.waypoints.len() <= 1024);
    let error = plan(&open(1e8, 99_999_900.0, 1.0)).unwrap_err();
    assert!(error.to_string().contains("at most 100000 mm"), "{error}");
    let request = PlanRequest {
        samples: 1_000_000,
        ..paper_example()
    };
    assert!(
        plan(&request)
            .unwrap_err()
            .to_string()
            .contains("1 to 5000"),
        "samples are bounded"
    );
    let request = PlanRequest {
        obstacles: vec![
            Obstacle::Circle {
                x: 900.0,
                y: 100.0,
                r: 1.0
            };
            257
        ],
        ..paper_example()
    };
    assert!(
        plan(&request)
            .unwrap_err()
            .to_string()
            .contains("at most 256 obstacles"),
        "obstacles are bounded"
    );
    let mut request = paper_example();
    request.obstacles.push(Obstacle::Polygon {
        points: (0..100)
            .map(|i| {
                let a = f64::from(i) * std::f64::consts::TAU / 100.0;
                Point {
                    x: 900.0 + 10.0 * a.cos(),
                    y: 100.0 + 10.0 * a.sin(),
                }
            })
            .collect(),
    });
    assert!(
        plan(&request)
            .unwrap_err()
            .to_string()
            .contains("at most 64 points"),
        "polygons are bounded"
    );
}

/// The largest request every per-field limit admits: 5000 samples and 256 convex 64-gons
/// over a 100 m arena (about 807 KB of JSON; it cost 47 s of CPU before the budget).
fn heaviest_request() -> PlanRequest {
    let mut request = paper_example();
    request.arena = Arena {
        width: 100_000.0,
        height: 100_000.0,
    };
    request.samples = 5_000;
    request.obstacles = (0..256)
        .map(|i| {
            let (cx, cy) = (
                5_000.0 + f64::from(i % 16) * 5_600.0,
                5_000.0 + f64::from(i / 16) * 5_600.0,
            );
            Obstacle::Polygon {
                points: (0..64)
                    .map(|k| {
                        let a = f64::from(k) * std::f64::consts::TAU / 64.0;
                        Point {
                            x: cx + 300.0 * a.cos(),
                            y: cy + 300.0 * a.sin(),
                        }
                    })
                    .collect(),
            }
        })
        .collect();
    request
}

#[test]
fn a_request_over_the_cpu_budget_is_refused_before_planning() {
    let error = plan(&heaviest_request()).unwrap_err();
    let PlanError::TooCostly { estimate, limit } = error else {
        panic!("{error}");
    };
    assert_eq!(limit, MAX_WORK);
    assert!(estimate > 10 * MAX_WORK, "{estimate}");
    let message = error.to_string();
    assert!(
        message.contains(&format!("limit of {MAX_WORK}")),
        "{message}"
    );
    assert!(message.contains(&estimate.to_string()), "{message}");
}

#[test]
fn a_request_within_the_budget_is_planned() {
    let mut request = heaviest_request();
    request.samples = 500;
    request.obstacles.truncate(8);
    assert!(plan(&request).is_ok());
}

#[test]
fn a_cancelled_plan_stops() {
    let stop = Stop::after(PLAN_TIME);
    drop(stop.cancel_on_drop());
    assert_eq!(
        plan_within(&paper_example(), DEFAULT_MAX_WAYPOINTS, &stop),
        Err(PlanError::Cancelled)
    );
    let stop = Stop::after(PLAN_TIME);
    stop.cancel();
    assert_eq!(
        plan_within(&paper_example(), DEFAULT_MAX_WAYPOINTS, &stop),
        Err(PlanError::Cancelled)
    );
}

#[test]
fn a_plan_past_its_deadline_stops() {
    let error = plan_within(
        &paper_example(),
        DEFAULT_MAX_WAYPOINTS,
        &Stop::after(Duration::ZERO),
    )
    .unwrap_err();
    assert!(matches!(error, PlanError::TimedOut { .. }), "{error}");
}
