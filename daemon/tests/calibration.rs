//! The UMBmark calibration routes against the emulated robot: a whole calibration with every
//! refusal on the way, a run that does not complete, and the history kept across a restart.

mod common;

use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::*;
use serde_json::{Value, json};

fn setup(runs: usize) -> Value {
    json!({ "arena": { "width": 1000, "height": 1600 }, "runs": runs })
}

async fn robot_at_middle(d: &TestDaemon) {
    d.connected("emu").await;
    d.wait_for("emu", 5, "showing a pose", |s| s.pose.is_some())
        .await;
    let (code, body) = d
        .post_json(
            "/api/robots/emu/pose",
            &json!({ "x": 500, "y": 800, "theta": 0 }),
        )
        .await;
    assert_eq!(code, StatusCode::OK, "{body}");
    d.wait_for("emu", 5, "at the middle", |s| {
        s.pose.is_some_and(|p| (p.x - 500.0).abs() < 0.01)
    })
    .await;
    // A pose set is where the operator put the robot: the emulator's wheels stand there too.
    let (code, truth) = d.get("/api/robots/emu/true-pose").await;
    assert_eq!(code, StatusCode::OK, "{truth}");
    assert_eq!(truth, json!({ "x": 500.0, "y": 800.0, "theta": 0.0 }));
}

/// Polls the calibration until `done` holds for it, failing after 60 s.
async fn wait_calibration(
    d: &TestDaemon,
    id: u64,
    what: &str,
    done: impl Fn(&Value) -> bool,
) -> Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (code, body) = d.get(&format!("/api/calibrations/{id}")).await;
        assert_eq!(code, StatusCode::OK, "{body}");
        if done(&body) {
            return body;
        }
        assert!(
            Instant::now() < deadline,
            "calibration {id} not {what}: {body:#}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Drives the next run and waits until it awaits its measurement; the robot's believed end.
async fn drive_run(d: &TestDaemon, id: u64) -> (f64, f64) {
    let (code, body) = d.post(&format!("/api/calibrations/{id}/run")).await;
    assert_eq!(code, StatusCode::ACCEPTED, "{body}");
    assert_eq!(body["step"]["step"], "driving", "{body}");
    let body = wait_calibration(d, id, "awaiting a measurement", |c| {
        c["next"]["action"] == "measure"
    })
    .await;
    let believed = &body["next"]["believed"];
    (
        believed["x"].as_f64().unwrap(),
        believed["y"].as_f64().unwrap(),
    )
}

#[tokio::test]
async fn a_calibration_runs_both_ways_takes_each_measurement_and_applies_its_correction() {
    let d = TestDaemon::start(&[("emu", "emulator:speed=50,telemetry_hz=200")], None).await;
    d.connected("emu").await;
    d.wait_for("emu", 5, "showing a pose", |s| s.pose.is_some())
        .await;
    // At (200, 200) facing +x the clockwise square leaves the arena.
    let (code, body) = d.post_json("/api/robots/emu/calibrations", &setup(2)).await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(
        body["error"].as_str().unwrap().contains(
            "driven cw from the robot's pose (200.0, 200.0) leaves the 1000 × 1600 mm arena"
        ),
        "{body}"
    );
    robot_at_middle(&d).await;
    let (code, body) = d.post_json("/api/robots/emu/calibrations", &setup(1)).await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(
        body["error"]
            .as_str()
            .unwrap()
            .contains("2 to 20 runs each way"),
        "{body}"
    );
    let (code, body) = d
        .post_json("/api/robots/emu/calibrations", &json!({ "runs": 2 }))
        .await;
    assert_eq!(code, StatusCode::BAD_REQUEST, "{body}");

    let (code, body) = d.post_json("/api/robots/emu/calibrations", &setup(2)).await;
    assert_eq!(code, StatusCode::CREATED, "{body}");
    let id = body["id"].as_u64().unwrap();
    assert_eq!(body["side_mm"], 400.0);
    assert_eq!(body["total_runs"], 4);
    assert_eq!(
        body["next"],
        json!({ "action": "run", "run": 1, "direction": "cw" })
    );
    assert_eq!(body["squares"]["cw"][2], json!({ "x": 900.0, "y": 400.0 }));
    let uri = |action: &str| format!("/api/calibrations/{id}/{action}");

    let (code, body) = d
        .post_json(&uri("measurement"), &json!({ "x": 500, "y": 800 }))
        .await;
    assert_eq!(code, StatusCode::CONFLICT, "{body}");
    assert!(
        body["error"]
            .as_str()
            .unwrap()
            .contains("drive the next run first"),
        "{body}"
    );
    let (code, body) = d.post(&uri("apply")).await;
    assert_eq!(code, StatusCode::CONFLICT, "{body}");

    for run in 0..4 {
        let (x, y) = drive_run(&d, id).await;
        // The robot ends its square once within d_T (27 mm) of the start, give or take a
        // control period.
        assert!(
            (x - 500.0).hypot(y - 800.0) < 50.0,
            "run {run} ended at ({x}, {y})"
        );
        let (code, body) = d.post(&uri("run")).await;
        assert_eq!(code, StatusCode::CONFLICT, "{body}");
        let (code, body) = d
            .post_json(&uri("measurement"), &json!({ "x": x, "y": y + 150.0 }))
            .await;
        assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert!(
            body["error"]
                .as_str()
                .unwrap()
                .contains("far off the square"),
            "{body}"
        );
        // Clockwise runs 2 mm right of where the robot believes, counter-clockwise 2 mm left,
        // both 1 mm ahead: turns that fall short, a track width too small.
        let side = if run < 2 { -2.0 } else { 2.0 };
        let (code, body) = d
            .post_json(&uri("measurement"), &json!({ "x": x + 1.0, "y": y + side }))
            .await;
        assert_eq!(code, StatusCode::OK, "{body}");
    }
    let (_, body) = d.get(&format!("/api/calibrations/{id}")).await;
    assert_eq!(body["step"]["step"], "complete", "{body}");
    assert_eq!(body["next"]["action"], "apply");
    let result = &body["result"];
    // α = ((1 + 1) + (−2 − 2)) / (−8 · 400) rad; β = 0.
    let alpha = result["alpha_rad"].as_f64().unwrap();
    assert!((alpha - 2.0 / 3200.0).abs() < 1e-9, "{result}");
    assert!(
        (result["e_d"].as_f64().unwrap() - 1.0).abs() < 1e-9,
        "{result}"
    );
    let e_b = result["e_b"].as_f64().unwrap();
    assert!(e_b > 1.0, "{result}");
    assert!((result["e_max_syst_mm"].as_f64().unwrap() - 5f64.sqrt()).abs() < 1e-9);
    let corrected = result["corrected"]["track_width_mm"].as_f64().unwrap();

    let (code, body) = d.post(&uri("apply")).await;
    assert_eq!(code, StatusCode::OK, "{body}");
    assert_eq!(body["step"]["step"], "applied", "{body}");
    let (_, params) = d.get("/api/robots/emu/params").await;
    let track = params["track_width"].as_f64().unwrap();
    assert!(
        (track - corrected).abs() < 1e-4,
        "{track} is not {corrected}"
    );

    let (code, list) = d.get("/api/robots/emu/calibrations").await;
    assert_eq!(code, StatusCode::OK);
    assert_eq!(list.as_array().unwrap().len(), 1);
    assert_eq!(list[0]["id"], id);
    let (code, body) = d.get("/api/calibrations/999").await;
    assert_eq!(code, StatusCode::NOT_FOUND, "{body}");

    // The next calibration measures the correction just applied.
    let (code, body) = d.post_json("/api/robots/emu/calibrations", &setup(2)).await;
    assert_eq!(code, StatusCode::CREATED, "{body}");
    assert_eq!(body["previous"]["id"], id, "{body}");
}

#[tokio::test]
async fn a_stopped_run_is_to_be_driven_again_and_calibrations_survive_a_restart() {
    let dir = temp_dir("calibration-restart");
    let robots = [("emu", "emulator:speed=5,telemetry_hz=200")];
    let id = {
        let mut d = TestDaemon::start_in(dir.clone(), &robots, None, |_| {}).await;
        robot_at_middle(&d).await;
        let (code, body) = d.post_json("/api/robots/emu/calibrations", &setup(2)).await;
        assert_eq!(code, StatusCode::CREATED, "{body}");
        let id = body["id"].as_u64().unwrap();
        let (code, body) = d.post(&format!("/api/calibrations/{id}/run")).await;
        assert_eq!(code, StatusCode::ACCEPTED, "{body}");
        // While it drives, another calibration cannot begin.
        d.wait_for("emu", 5, "driving", |s| {
            s.mission.state == waylinkd::session::status::MissionStateView::Running
        })
        .await;
        let (code, body) = d.post_json("/api/robots/emu/calibrations", &setup(2)).await;
        assert_eq!(code, StatusCode::CONFLICT, "{body}");
        let (code, body) = d.post("/api/robots/emu/stop").await;
        assert_eq!(code, StatusCode::OK, "{body}");
        let body = wait_calibration(&d, id, "told the run did not complete", |c| {
            c["note"].is_string()
        })
        .await;
        assert_eq!(body["next"]["action"], "run", "{body}");
        assert!(
            body["note"]
                .as_str()
                .unwrap()
                .starts_with("run 1 (cw) did not complete: it was aborted"),
            "{body}"
        );
        assert_eq!(body["runs"], json!([]));
        // The robot's latest telemetry may still show it moving: a run waits for it to stand.
        d.wait_for("emu", 5, "standing still", |s| {
            s.pose.is_some_and(|p| p.v_meas == 0.0)
        })
        .await;
        // Driving again, then the daemon stops during the run.
        let (code, body) = d.post(&format!("/api/calibrations/{id}/run")).await;
        assert_eq!(code, StatusCode::ACCEPTED, "{body}");
        // Stopped without removing the data directory, which the next daemon opens.
        d.dir = temp_dir("calibration-scratch");
        id
    };
    let d = TestDaemon::start_in(dir, &robots, None, |_| {}).await;
    d.connected("emu").await;
    let (code, body) = d.get(&format!("/api/calibrations/{id}")).await;
    assert_eq!(code, StatusCode::OK, "{body}");
    assert_eq!(body["next"]["action"], "run", "{body}");
    assert!(
        body["note"]
            .as_str()
            .unwrap()
            .contains("the ground station restarted during the run"),
        "{body}"
    );
}
