//! Route tests: the real router with `oneshot`, real sessions, the real emulator firmware
//! over an in-memory link.

mod common;

use axum::body::Body;
use axum::http::{Method, StatusCode};
use common::*;
use serde_json::{Value, json};
use waylink_firmware::params::{CONTROLLER_ORDERS, CONTROLLER_PARAMS};
use waylink_protocol::PROTOCOL_VERSION;
use waylink_robot::sim::{SimConfig, simulate};
use waylinkd::session::status::{MissionStateView, UploadState};

async fn upload_rectangle(d: &TestDaemon) -> String {
    let (status, body) = d.put_json("/api/robots/emu/mission", &rectangle()).await;
    assert_eq!(status, StatusCode::ACCEPTED, "{body}");
    let id = body["mission_id"].as_str().unwrap().to_string();
    d.wait_for("emu", 10, "ready", |s| {
        s.mission.state == MissionStateView::Ready
            && s.mission.mission_id.map(|m| m.to_string()).as_deref() == Some(id.as_str())
    })
    .await;
    id
}

#[tokio::test]
async fn lists_robots_and_reports_link_robot_and_pose() {
    let d = TestDaemon::emulated().await;
    let status = d.connected("emu").await;
    assert_eq!(status.robot.unwrap().waypoint_capacity, 1024);
    let (code, list) = d.get("/api/robots").await;
    assert_eq!(code, StatusCode::OK);
    assert_eq!(list[0]["name"], "emu");
    assert_eq!(list[0]["link"], "connected");
    let (code, one) = d.get("/api/robots/emu").await;
    assert_eq!(code, StatusCode::OK);
    assert_eq!(one["robot"]["protocol_version"], PROTOCOL_VERSION);
    // The robot's failsafe as its hello reported it.
    assert_eq!(
        one["robot"]["failsafe"],
        serde_json::json!({"timeout_ms": 3000, "action": "stop"})
    );
    assert_eq!(one["mission"]["state"], "none");
    assert_eq!(one["params"]["k2"], 2.9671);
    assert_eq!(one["params"]["track_width"], 54.0);
    d.wait_for("emu", 5, "showing a pose", |s| s.pose.is_some())
        .await;
    let (_, one) = d.get("/api/robots/emu").await;
    assert_eq!(one["pose"]["x"], 200.0);
    let (code, health) = d.get("/healthz").await;
    assert_eq!(
        (code, health["status"].as_str()),
        (StatusCode::OK, Some("ok"))
    );
}

#[tokio::test]
async fn uploads_json_and_csv_and_returns_the_held_mission() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let id = upload_rectangle(&d).await;
    let (code, mission) = d.get("/api/robots/emu/mission").await;
    assert_eq!(code, StatusCode::OK);
    assert_eq!(mission["mission_id"], id.as_str());
    assert_eq!(mission["crc"], "37abc494");
    assert_eq!(mission["waypoints"].as_array().unwrap().len(), 5);
    assert_eq!(mission["upload"]["state"], "completed");
    let csv = "x,y\n0,0\n100,0\n100,100\n";
    let (code, body) = d
        .call(
            Method::PUT,
            "/api/robots/emu/mission",
            Some("text/csv"),
            csv,
        )
        .await;
    assert_eq!(code, StatusCode::ACCEPTED, "{body}");
    let new_id = body["mission_id"].as_str().unwrap().to_string();
    d.wait_for("emu", 10, "holding the CSV mission", |s| {
        s.mission.mission_id.map(|m| m.to_string()).as_deref() == Some(new_id.as_str())
            && s.mission.count == 3
    })
    .await;
}

#[tokio::test]
async fn a_run_is_scored_like_the_simulator() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    upload_rectangle(&d).await;
    let (code, body) = d.post("/api/robots/emu/start").await;
    assert_eq!((code, &body), (StatusCode::OK, &json!({"result": "done"})));
    let running = d
        .wait_for("emu", 10, "running", |s| s.run_id.is_some())
        .await;
    let run_id = running.run_id.unwrap();
    d.wait_for("emu", 30, "completed", |s| {
        s.mission.state == MissionStateView::Completed
    })
    .await;
    let (code, report) = d.get(&format!("/api/runs/{run_id}")).await;
    assert_eq!(code, StatusCode::OK, "{report}");
    assert_eq!(report["outcome"], "completed");
    assert_eq!(report["waypoints"], 5);
    assert_eq!(report["waypoints_reached"], 4);
    assert_eq!(report["reached_all_waypoints"], true);
    let sim = simulate(&waylink_host::paths::rectangle(), &SimConfig::default());
    let robot = &report["robot_metrics"];
    assert_eq!(robot["samples"], sim.metrics.samples, "{robot}");
    for (metric, simulated) in [
        (
            "avg_cross_track_error_mm",
            sim.metrics.avg_cross_track_error_mm,
        ),
        (
            "max_cross_track_error_mm",
            sim.metrics.max_cross_track_error_mm,
        ),
        (
            "avg_velocity_error_mm_s",
            sim.metrics.avg_velocity_error_mm_s,
        ),
        (
            "avg_measured_velocity_error_mm_s",
            sim.metrics.avg_measured_velocity_error_mm_s,
        ),
    ] {
        let exact = robot[metric].as_f64().unwrap();
        assert!(
            (exact - simulated).abs() < 1e-6,
            "{metric}: robot {exact}, sim {simulated}"
        );
    }
    let cte = report["metrics"]["avg_cross_track_error_mm"]
        .as_f64()
        .unwrap();
    let verr = report["metrics"]["avg_velocity_error_mm_s"]
        .as_f64()
        .unwrap();
    let duration = report["duration_s"].as_f64().unwrap();
    // Telemetry samples every 100 ms of robot time (200 Hz at 20× speed) instead of every 5 ms.
    assert!(
        (cte - sim.metrics.avg_cross_track_error_mm).abs() < 1.0,
        "run {cte} mm, sim {} mm",
        sim.metrics.avg_cross_track_error_mm
    );
    assert!(
        (verr - sim.metrics.avg_velocity_error_mm_s).abs() < 1.0,
        "run {verr}, sim {}",
        sim.metrics.avg_velocity_error_mm_s
    );
    assert!(
        (duration - sim.duration_s).abs() < 0.5,
        "run {duration} s, sim {} s",
        sim.duration_s
    );
    let (_, runs) = d.get("/api/robots/emu/runs").await;
    assert_eq!(runs.as_array().unwrap().len(), 1);
    assert!(runs[0].get("track").is_none(), "lists leave the track out");
    assert!(report["track"].as_array().unwrap().len() > 50);
}

/// The next `command` event, as the WebSocket shows it.
async fn next_command_event(
    events: &mut tokio::sync::broadcast::Receiver<
        std::sync::Arc<waylinkd::session::status::SessionEvent>,
    >,
) -> Value {
    loop {
        let event = tokio::time::timeout(std::time::Duration::from_secs(5), events.recv())
            .await
            .expect("no event within 5 s")
            .unwrap();
        let value = serde_json::to_value(&*event).unwrap();
        if value["type"] == "command" {
            return value;
        }
    }
}

#[tokio::test]
async fn commands_follow_the_robot_state() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let mut events = d.session("emu").events();
    let (code, body) = d.post("/api/robots/emu/start").await;
    assert_eq!(
        code,
        StatusCode::CONFLICT,
        "start without a mission: {body}"
    );
    assert!(body["error"].as_str().unwrap().contains("no mission"));
    // Viewers hear how it ended, in the words of the HTTP answer.
    let event = next_command_event(&mut events).await;
    assert_eq!(
        (event["command"].as_str(), event["result"].as_str()),
        (Some("start"), Some("refused"))
    );
    assert_eq!(event["detail"], body["error"]);
    let (code, _) = d.post("/api/robots/emu/resume").await;
    assert_eq!(code, StatusCode::CONFLICT);
    upload_rectangle(&d).await;
    assert_eq!(d.post("/api/robots/emu/start").await.0, StatusCode::OK);
    d.wait_for("emu", 5, "running", |s| {
        s.mission.state == MissionStateView::Running
    })
    .await;
    let (code, body) = d.put_json("/api/robots/emu/mission", &rectangle()).await;
    assert_eq!(code, StatusCode::CONFLICT, "upload while running: {body}");
    assert_eq!(d.post("/api/robots/emu/pause").await.0, StatusCode::OK);
    d.wait_for("emu", 5, "paused", |s| {
        s.mission.state == MissionStateView::Paused
    })
    .await;
    assert_eq!(d.post("/api/robots/emu/resume").await.0, StatusCode::OK);
    assert_eq!(d.post("/api/robots/emu/stop").await.0, StatusCode::OK);
    let mut ended = Vec::new();
    while ended.last().map(|e: &Value| e["command"].clone()) != Some(json!("stop")) {
        ended.push(next_command_event(&mut events).await);
    }
    let names: Vec<_> = ended
        .iter()
        .map(|e| {
            format!(
                "{} {}",
                e["command"].as_str().unwrap(),
                e["result"].as_str().unwrap()
            )
        })
        .collect();
    assert_eq!(
        names,
        [
            "resume refused",
            "start done",
            "pause done",
            "resume done",
            "stop done"
        ]
    );
    assert!(ended[1]["detail"].is_null());
    let stopped = d
        .wait_for("emu", 5, "aborted", |s| {
            s.mission.state == MissionStateView::Aborted
        })
        .await;
    assert!(stopped.run_id.is_none());
    let (_, runs) = d.get("/api/runs").await;
    assert_eq!(runs[0]["outcome"], "aborted");
    let pose = json!({"x": 100.0, "y": 150.0, "theta": 0.5});
    let (code, body) = d
        .call(
            Method::POST,
            "/api/robots/emu/pose",
            Some("application/json"),
            pose.to_string(),
        )
        .await;
    assert_eq!(code, StatusCode::OK, "{body}");
    d.wait_for("emu", 5, "at the new pose", |s| {
        s.pose.is_some_and(|p| p.x == 100.0 && p.y == 150.0)
    })
    .await;
}

#[tokio::test]
async fn params_are_validated_merged_and_applied() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let (code, body) = d
        .put_json("/api/robots/emu/params", &json!({"v_max": 60, "k1": 0.03}))
        .await;
    assert_eq!(code, StatusCode::OK, "{body}");
    let (_, params) = d.get("/api/robots/emu/params").await;
    assert_eq!(
        (
            params["v_max"].as_f64(),
            params["k1"].as_f64(),
            params["k2"].as_f64()
        ),
        (Some(60.0), Some(0.03), Some(2.9671))
    );
    let (_, table) = d.get("/api/params").await;
    assert_eq!(
        (&params["table"], &params["orders"]),
        (&table["table"], &table["orders"])
    );
    let (code, body) = d
        .put_json("/api/robots/emu/params", &json!({"v_max": 500}))
        .await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["detail"]["field"], "v_max");
    let (code, body) = d
        .put_json("/api/robots/emu/params", &json!({"gain": 1}))
        .await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        body["error"]
            .as_str()
            .unwrap()
            .contains("unknown parameter `gain`")
    );
    let (_, params) = d.get("/api/robots/emu/params").await;
    assert_eq!(
        params["v_max"].as_f64(),
        Some(60.0),
        "a refused change changes nothing"
    );
}

#[tokio::test]
async fn the_parameter_table_is_served_and_every_bound_answers_422() {
    let d = TestDaemon::emulated().await;
    let (code, body) = d.get("/api/params").await;
    assert_eq!(code, StatusCode::OK, "{body}");
    let table: Vec<Value> = CONTROLLER_PARAMS
        .iter()
        .map(|p| {
            json!({
                "name": p.name, "label": p.label, "unit": p.unit, "description": p.description,
                "default": p.default, "min": p.min, "min_exclusive": p.min_exclusive, "max": p.max,
            })
        })
        .collect();
    let orders: Vec<Value> = CONTROLLER_ORDERS
        .iter()
        .map(|o| json!({ "lower": o.lower, "upper": o.upper }))
        .collect();
    assert_eq!(body, json!({ "table": table, "orders": orders }));
    assert_eq!(body["table"][0]["label"], "k₁");
    assert_eq!(body["table"][8]["min_exclusive"], true);

    d.connected("emu").await;
    for p in CONTROLLER_PARAMS {
        let below = if p.min_exclusive { p.min } else { p.min - 1.0 };
        for value in [below, p.max + 1.0] {
            let change = [(p.name.to_string(), json!(value))].into_iter().collect();
            let (code, answer) = d
                .put_json("/api/robots/emu/params", &Value::Object(change))
                .await;
            assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
            assert_eq!(
                (
                    &answer["detail"]["field"],
                    answer["detail"]["value"].as_f64()
                ),
                (&json!(p.name), Some(value)),
                "{answer}"
            );
            let error = answer["error"].as_str().unwrap();
            assert!(error.contains(p.unit), "{error}");
        }
    }
    let (_, params) = d.get("/api/robots/emu/params").await;
    for p in CONTROLLER_PARAMS {
        assert_eq!(params[p.name].as_f64(), Some(p.default), "{}", p.name);
    }
}

#[tokio::test]
async fn every_bad_request_gets_its_status_and_changes_nothing() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let id = upload_rectangle(&d).await;
    let runs_before = d.get("/api/runs").await.1;
    let cases: Vec<(&str, Option<&str>, String, StatusCode, &str)> = vec![
        (
            "malformed JSON",
            Some("application/json"),
            "{\"waypoints\": [".into(),
            StatusCode::BAD_REQUEST,
            "malformed JSON",
        ),
        (
            "wrong field",
            Some("application/json"),
            "{\"points\": []}".into(),
            StatusCode::BAD_REQUEST,
            "unknown field",
        ),
        (
            "wrong content type",
            Some("text/plain"),
            "x,y\n0,0\n1,1\n".into(),
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "Content-Type",
        ),
        (
            "no content type",
            None,
            "{}".into(),
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "Content-Type",
        ),
        (
            "NaN in CSV",
            Some("text/csv"),
            "x,y\n0,0\nNaN,1\n".into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            "waypoint 1",
        ),
        (
            "NaN literal in JSON",
            Some("application/json"),
            "{\"waypoints\":[{\"x\":NaN,\"y\":0}]}".into(),
            StatusCode::BAD_REQUEST,
            "malformed JSON",
        ),
        (
            "one waypoint",
            Some("application/json"),
            json!({"waypoints":[{"x":1,"y":1}]}).to_string(),
            StatusCode::UNPROCESSABLE_ENTITY,
            "at least 2",
        ),
        (
            "duplicate consecutive",
            Some("application/json"),
            json!({"waypoints":[{"x":1,"y":1},{"x":5,"y":5},{"x":5,"y":5}]}).to_string(),
            StatusCode::UNPROCESSABLE_ENTITY,
            "waypoint 2 repeats waypoint 1",
        ),
        (
            "out of range",
            Some("application/json"),
            json!({"waypoints":[{"x":1,"y":1},{"x":1e9,"y":5}]}).to_string(),
            StatusCode::UNPROCESSABLE_ENTITY,
            "beyond",
        ),
    ];
    for (what, content_type, body, expected, message) in cases {
        let (code, answer) = d
            .call(Method::PUT, "/api/robots/emu/mission", content_type, body)
            .await;
        assert_eq!(code, expected, "{what}: {answer}");
        assert!(
            answer["error"].as_str().unwrap().contains(message),
            "{what}: {answer}"
        );
    }
    let over: Vec<Value> = (0..2000).map(|i| json!({"x": i, "y": 0})).collect();
    let (code, answer) = d
        .put_json("/api/robots/emu/mission", &json!({"waypoints": over}))
        .await;
    assert_eq!(
        code,
        StatusCode::UNPROCESSABLE_ENTITY,
        "over capacity: {answer}"
    );
    assert_eq!(answer["detail"], json!({"count": 2000, "capacity": 1024}));
    let huge: Vec<Value> = (0..100_000).map(|i| json!({"x": i, "y": i})).collect();
    let (code, answer) = d
        .put_json("/api/robots/emu/mission", &json!({"waypoints": huge}))
        .await;
    assert_eq!(
        code,
        StatusCode::PAYLOAD_TOO_LARGE,
        "100 000 waypoints: {answer}"
    );
    let (code, answer) = d.put_json("/api/robots/nobody/mission", &rectangle()).await;
    assert_eq!(code, StatusCode::NOT_FOUND);
    assert!(answer["error"].as_str().unwrap().contains("nobody"));
    assert_eq!(d.get("/api/runs/nope").await.0, StatusCode::NOT_FOUND);
    assert_eq!(d.get("/api/nothing").await.0, StatusCode::NOT_FOUND);
    let (code, _) = d
        .call(
            Method::POST,
            "/api/robots/emu/pose",
            Some("application/json"),
            "{\"x\": 1}",
        )
        .await;
    assert_eq!(code, StatusCode::BAD_REQUEST);
    // Nothing changed: the robot holds the same mission, no run appeared.
    let (_, mission) = d.get("/api/robots/emu/mission").await;
    assert_eq!(mission["mission_id"], id.as_str());
    assert_eq!(mission["waypoints"].as_array().unwrap().len(), 5);
    assert_eq!(d.get("/api/runs").await.1, runs_before);
}

#[tokio::test]
async fn a_token_protects_the_api_but_not_health() {
    let d = TestDaemon::start(&[("emu", "emulator:")], Some("s3cret")).await;
    assert_eq!(d.get("/api/robots").await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(d.get("/metrics").await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(d.get("/healthz").await.0, StatusCode::OK);
    let request = axum::http::Request::get("/api/robots")
        .header("host", d.addr.to_string())
        .header("authorization", "Bearer s3cret")
        .body(Body::empty())
        .unwrap();
    let response = tower::ServiceExt::oneshot(d.router.clone(), request)
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
}

#[tokio::test]
async fn metrics_speak_prometheus() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    upload_rectangle(&d).await;
    let (code, body) = d.get("/metrics").await;
    assert_eq!(code, StatusCode::OK);
    let text = body.as_str().unwrap();
    assert!(
        text.contains("waylink_link_state{robot=\"emu\",state=\"connected\"} 1"),
        "{text}"
    );
    assert!(
        text.contains("waylink_uploads_total{robot=\"emu\",outcome=\"completed\"} 1"),
        "{text}"
    );
    assert!(text.contains("waylink_websocket_clients 0"));
}

#[tokio::test]
async fn an_unreachable_robot_answers_503_with_the_reason() {
    let d = TestDaemon::start(&[("r1", "serial:/dev/waylink-absent")], None).await;
    d.wait_for("r1", 5, "in error", |s| {
        s.link == waylinkd::session::status::LinkState::Error
    })
    .await;
    let (code, body) = d.put_json("/api/robots/r1/mission", &rectangle()).await;
    assert_eq!(code, StatusCode::SERVICE_UNAVAILABLE, "{body}");
    assert!(
        body["error"]
            .as_str()
            .unwrap()
            .contains("cannot open serial:/dev/waylink-absent"),
        "{body}"
    );
    let (code, _) = d.post("/api/robots/r1/start").await;
    assert_eq!(code, StatusCode::SERVICE_UNAVAILABLE);
    let (_, status) = d.get("/api/robots/r1").await;
    assert_eq!(status["link"], "error");
}

#[tokio::test]
async fn plans_over_http_with_the_same_json_as_the_cli() {
    let d = TestDaemon::start(&[("emu", "emulator:")], None).await;
    let request: Value =
        serde_json::from_str(include_str!("../../examples/plan-paper.json")).unwrap();
    let (code, planned) = d.post_json("/api/plan", &request).await;
    assert_eq!(code, StatusCode::OK, "{planned}");
    let waypoints = planned["waypoints"].as_array().unwrap();
    assert_eq!(waypoints.first().unwrap(), &json!({"x": 200.0, "y": 200.0}));
    assert_eq!(waypoints.last().unwrap(), &json!({"x": 700.0, "y": 1400.0}));
    assert!(planned["path_length_mm"].as_f64().unwrap() > 1300.0);
    assert!(planned["roadmap"]["nodes"].as_u64().unwrap() > 2);
    // Ready to PUT as a mission.
    let (code, body) = d
        .put_json(
            "/api/robots/emu/mission",
            &json!({ "waypoints": waypoints }),
        )
        .await;
    assert!(
        code == StatusCode::ACCEPTED || code == StatusCode::SERVICE_UNAVAILABLE,
        "{body}"
    );
    let mut blocked = request.clone();
    blocked["start"] = json!({"x": 330, "y": 520});
    let (code, answer) = d.post_json("/api/plan", &blocked).await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(answer["detail"]["kind"], "blocked");
    assert!(
        answer["error"]
            .as_str()
            .unwrap()
            .contains("start (330, 520)")
    );
    let (code, _) = d
        .call(
            Method::POST,
            "/api/plan",
            Some("application/json"),
            "{\"arena\":",
        )
        .await;
    assert_eq!(code, StatusCode::BAD_REQUEST);
    let (code, answer) = d.call(Method::POST, "/api/plan", Some("application/json"), "{\"arena\":{\"width\":1,\"height\":1},\"start\":{\"x\":0,\"y\":0},\"goal\":{\"x\":1,\"y\":1},\"obstacles\":[{\"blob\":{}}]}").await;
    assert_eq!(code, StatusCode::BAD_REQUEST, "{answer}");
}

#[tokio::test]
async fn oversized_plans_are_refused_with_the_limit_named() {
    let d = TestDaemon::start(&[("emu", "emulator:")], None).await;
    let request = |size: f64| {
        json!({"arena": {"width": size, "height": size}, "start": {"x": 100, "y": 100},
            "goal": {"x": size - 100.0, "y": size - 100.0}, "samples": 1, "spacing": 1})
    };
    let (code, answer) = d.post_json("/api/plan", &request(1e8)).await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    assert_eq!(answer["detail"]["kind"], "invalid");
    assert!(
        answer["error"]
            .as_str()
            .unwrap()
            .contains("at most 100000 mm"),
        "{answer}"
    );
    let (code, answer) = d.post_json("/api/plan", &request(1e5)).await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    assert_eq!(answer["detail"]["kind"], "too_many_waypoints");
    assert_eq!(answer["detail"]["limit"], 1024);
    assert!(answer["detail"]["needed"].as_u64().unwrap() > 100_000);
}

#[tokio::test]
async fn a_plan_over_the_cpu_budget_is_refused_with_the_estimate() {
    let d = TestDaemon::start(&[("emu", "emulator:")], None).await;
    let polygon = |i: u32| {
        let (cx, cy) = (
            5_000.0 + f64::from(i % 16) * 5_600.0,
            5_000.0 + f64::from(i / 16) * 5_600.0,
        );
        let points: Vec<_> = (0..64)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 64.0;
                json!({"x": cx + 300.0 * a.cos(), "y": cy + 300.0 * a.sin()})
            })
            .collect();
        json!({"polygon": {"points": points}})
    };
    let request = json!({"arena": {"width": 100_000, "height": 100_000},
        "start": {"x": 1000, "y": 1000}, "goal": {"x": 99_000, "y": 99_000}, "samples": 5000,
        "spacing": 1000, "obstacles": (0..256).map(polygon).collect::<Vec<_>>()});
    let (code, answer) = d.post_json("/api/plan", &request).await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    assert_eq!(answer["detail"]["kind"], "too_costly");
    assert_eq!(answer["detail"]["limit"], waylinkd::plan::MAX_WORK);
    assert!(answer["detail"]["estimate"].as_u64().unwrap() > waylinkd::plan::MAX_WORK);
    assert!(
        answer["error"]
            .as_str()
            .unwrap()
            .contains("limit of 100000000"),
        "{answer}"
    );
}

#[tokio::test]
async fn a_run_can_be_deleted_and_uploads_and_link_events_are_recorded() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let id = d
        .complete_run(
            "emu",
            &json!({"waypoints":[{"x":200,"y":200},{"x":260,"y":200}]}),
        )
        .await;
    assert_eq!(
        d.delete(&format!("/api/runs/{id}")).await,
        StatusCode::NO_CONTENT
    );
    assert_eq!(
        d.get(&format!("/api/runs/{id}")).await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        d.delete(&format!("/api/runs/{id}")).await,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        d.store
            .uploads("emu".into())
            .await
            .unwrap()
            .last()
            .unwrap()
            .outcome,
        UploadState::Completed
    );
    assert!(
        d.store
            .link_events("emu".into())
            .await
            .unwrap()
            .iter()
            .any(|(state, _)| state == "connected")
    );
}

#[tokio::test]
async fn a_robot_stuck_with_its_target_behind_it_ends_the_run_stalled() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let out_and_back =
        json!({ "waypoints": [{"x": 200, "y": 200}, {"x": 400, "y": 200}, {"x": 200, "y": 200}] });
    let (code, body) = d.put_json("/api/robots/emu/mission", &out_and_back).await;
    assert_eq!(code, StatusCode::ACCEPTED, "{body}");
    d.wait_for("emu", 10, "ready", |s| {
        s.mission.state == MissionStateView::Ready
    })
    .await;
    assert_eq!(d.post("/api/robots/emu/start").await.0, StatusCode::OK);
    let running = d
        .wait_for("emu", 10, "running", |s| s.run_id.is_some())
        .await;
    // About 5 s to the turn and 5 s stalled there, at 20× speed.
    let stalled = d
        .wait_for("emu", 10, "stalled", |s| {
            s.mission.state == MissionStateView::Stalled
        })
        .await;
    let reason = stalled.mission.reason.unwrap_or_default();
    assert!(reason.contains("no progress toward waypoint 2"), "{reason}");
    let (code, report) = d
        .get(&format!("/api/runs/{}", running.run_id.unwrap()))
        .await;
    assert_eq!(code, StatusCode::OK, "{report}");
    assert_eq!(report["outcome"], "stalled");
    assert!(
        report["reason"]
            .as_str()
            .is_some_and(|r| r.contains("for 5.0 s")),
        "{report}"
    );
    assert_eq!(report["waypoints_reached"], 1);
}

#[tokio::test]
async fn a_pose_that_is_not_finite_or_out_of_range_is_refused_and_changes_nothing() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let cases = [
        ("{\"x\": 1e999, \"y\": 0}", StatusCode::BAD_REQUEST),
        ("{\"x\": 0, \"y\": -1e999}", StatusCode::BAD_REQUEST),
        ("{\"x\": NaN, \"y\": 0}", StatusCode::BAD_REQUEST),
        (
            "{\"x\": 0, \"y\": 0, \"theta\": 1e999}",
            StatusCode::BAD_REQUEST,
        ),
        ("{\"x\": 1e300, \"y\": 0}", StatusCode::UNPROCESSABLE_ENTITY),
        (
            "{\"x\": 0, \"y\": 0, \"theta\": 1e39}",
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            "{\"x\": 0, \"y\": 0, \"theta\": -6.3}",
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
    ];
    for (body, expected) in cases {
        let (code, answer) = d
            .call(
                Method::POST,
                "/api/robots/emu/pose",
                Some("application/json"),
                body,
            )
            .await;
        assert_eq!(code, expected, "{body}: {answer}");
        assert!(
            answer["error"].as_str().is_some_and(|e| !e.is_empty()),
            "{answer}"
        );
    }
    let status = d
        .wait_for("emu", 5, "showing a pose", |s| s.pose.is_some())
        .await;
    let pose = status.pose.unwrap();
    assert_eq!((pose.x, pose.y, pose.theta), (200.0, 200.0, 0.0));
}

#[tokio::test]
async fn points_that_round_to_the_same_wire_point_are_refused_as_duplicates() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let mission = json!({ "waypoints": [{"x": 200, "y": 200}, {"x": 200.000001, "y": 200}] });
    let (code, body) = d.put_json("/api/robots/emu/mission", &mission).await;
    assert_eq!(code, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(body["detail"]["index"], 1, "{body}");
}

/// Moves the (stopped) emulated robot's dead-reckoned pose to (`x`, `y`, 0).
async fn place_robot(d: &TestDaemon, x: f64, y: f64) {
    let pose = json!({"x": x, "y": y, "theta": 0.0}).to_string();
    let (code, body) = d
        .call(
            Method::POST,
            "/api/robots/emu/pose",
            Some("application/json"),
            pose,
        )
        .await;
    assert_eq!(code, StatusCode::OK, "{body}");
    d.wait_for("emu", 5, "at the new pose", |s| {
        s.pose.is_some_and(|p| p.x == x && p.y == y)
    })
    .await;
}

#[tokio::test]
async fn a_mission_starts_where_the_robot_is_or_begins_at_it_on_request() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    place_robot(&d, 1460.0, 200.0).await;
    upload_rectangle(&d).await;
    let (code, body) = d.post("/api/robots/emu/start").await;
    assert_eq!(code, StatusCode::CONFLICT, "{body}");
    let error = body["error"].as_str().unwrap();
    assert!(
        error.contains("1260 mm") && error.contains("27 mm"),
        "{error}"
    );
    assert_eq!(
        body["detail"],
        json!({"distance_mm": 1260.0, "limit_mm": 27.0})
    );
    assert_eq!(
        d.session("emu").status().mission.state,
        MissionStateView::Ready
    );
    // Begin the mission at the robot instead: its position becomes waypoint 0.
    let (code, body) = d
        .put_json("/api/robots/emu/mission?from=robot", &rectangle())
        .await;
    assert_eq!(code, StatusCode::ACCEPTED, "{body}");
    assert_eq!(body["waypoints"], 6, "{body}");
    d.wait_for("emu", 10, "holding the longer mission", |s| {
        s.mission.state == MissionStateView::Ready && s.mission.count == 6
    })
    .await;
    let (_, mission) = d.get("/api/robots/emu/mission").await;
    assert_eq!(mission["waypoints"][0], json!({"x": 1460.0, "y": 200.0}));
    assert_eq!(mission["waypoints"][1], json!({"x": 200.0, "y": 200.0}));
    assert_eq!(
        mission["start_added"], true,
        "the report says so: {mission}"
    );
    assert_eq!(d.post("/api/robots/emu/start").await.0, StatusCode::OK);
}

#[tokio::test]
async fn a_robot_already_at_waypoint_0_gets_the_mission_as_given_from_robot() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    d.wait_for("emu", 5, "showing a pose", |s| s.pose.is_some())
        .await;
    let (code, body) = d
        .put_json("/api/robots/emu/mission?from=robot", &rectangle())
        .await;
    assert_eq!(
        (code, &body["waypoints"]),
        (StatusCode::ACCEPTED, &json!(5)),
        "{body}"
    );
    let id = body["mission_id"].clone();
    d.wait_for("emu", 10, "holding the mission", |s| {
        s.mission.state == MissionStateView::Ready
    })
    .await;
    let (_, mission) = d.get("/api/robots/emu/mission").await;
    assert_eq!(
        (&mission["mission_id"], &mission["start_added"]),
        (&id, &json!(false)),
        "{mission}"
    );
    let (code, body) = d
        .put_json("/api/robots/emu/mission?from=somewhere", &rectangle())
        .await;
    assert_eq!(code, StatusCode::BAD_REQUEST, "{body}");
}

#[tokio::test]
async fn a_plan_naming_a_robot_starts_at_its_pose() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    place_robot(&d, 300.0, 250.0).await;
    let mut request: Value =
        serde_json::from_str(include_str!("../../examples/plan-paper.json")).unwrap();
    request.as_object_mut().unwrap().remove("start");
    request["robot"] = json!("emu");
    let (code, planned) = d.post_json("/api/plan", &request).await;
    assert_eq!(code, StatusCode::OK, "{planned}");
    assert_eq!(planned["waypoints"][0], json!({"x": 300.0, "y": 250.0}));
    request["robot"] = json!("nobody");
    let (code, _) = d.post_json("/api/plan", &request).await;
    assert_eq!(code, StatusCode::NOT_FOUND);
}
