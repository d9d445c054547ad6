//! UMBmark end to end through the HTTP API, as an operator with a tape measure does it: a real
//! `waylinkd` with an emulated robot whose right wheel is 0.5 % larger than its left and whose
//! true track width is 2 % larger than it believes. Each run's end point is measured from the
//! emulator's true pose (`GET /api/robots/{name}/true-pose`, the tape measure); the robot is set
//! back on the start mark before each run (the daemon sets its pose, which places the emulated
//! wheels there). The estimate must recover the truth, and after `apply` a second UMBmark must
//! show a systematic error at least ten times smaller.

use std::time::Duration;

use serde_json::{Value, json};
use waylink_e2e::*;

const TRUE_E_D: f64 = 1.005;
const TRUE_E_B: f64 = 1.02;

fn post_json(daemon: &Daemon, path: &str, body: &Value) -> (u16, Value) {
    http(
        &daemon.addr,
        "POST",
        path,
        Some("application/json"),
        body.to_string().as_bytes(),
    )
    .unwrap()
}

/// Sets the robot on the start mark, (500, 800) facing +x, as an operator places it.
fn on_the_mark(daemon: &Daemon) {
    let (code, body) = post_json(
        daemon,
        "/api/robots/emu/pose",
        &json!({ "x": 500, "y": 800, "theta": 0 }),
    );
    assert_eq!(code, 200, "{body}");
    daemon.wait_robot("emu", Duration::from_secs(5), "on the mark", |s| {
        (s["pose"]["x"].as_f64().unwrap_or(0.0) - 500.0).abs() < 0.01
    });
}

/// One whole UMBmark (5 runs each way of a 400 mm square) measured on the true pose; answers
/// the finished calibration.
fn umbmark(daemon: &Daemon) -> Value {
    on_the_mark(daemon);
    let (code, calibration) = post_json(
        daemon,
        "/api/robots/emu/calibrations",
        &json!({ "arena": { "width": 1000, "height": 1600 } }),
    );
    assert_eq!(code, 201, "{calibration}");
    let id = calibration["id"].as_u64().unwrap();
    assert_eq!(calibration["total_runs"], 10);
    for run in 1..=10 {
        let (code, body) = daemon.post(&format!("/api/calibrations/{id}/run"));
        assert_eq!(code, 202, "run {run}: {body}");
        wait_until(
            Duration::from_secs(60),
            &format!("run {run} to end"),
            || {
                let (_, c) = daemon.get(&format!("/api/calibrations/{id}")).ok()?;
                assert!(c["note"].is_null(), "run {run}: {c}");
                (c["next"]["action"] == "measure").then_some(())
            },
        );
        let (code, truth) = daemon.get("/api/robots/emu/true-pose").unwrap();
        assert_eq!(code, 200, "{truth}");
        let (code, body) = post_json(
            daemon,
            &format!("/api/calibrations/{id}/measurement"),
            &json!({ "x": truth["x"], "y": truth["y"] }),
        );
        assert_eq!(code, 200, "run {run}: {body}");
    }
    let (_, calibration) = daemon.get(&format!("/api/calibrations/{id}")).unwrap();
    assert_eq!(calibration["step"]["step"], "complete", "{calibration}");
    calibration
}

#[test]
fn umbmark_through_the_api_recovers_both_errors_and_its_correction_cuts_the_error_tenfold() {
    let dir = TempDir::new("e2e-calibration");
    let daemon = Daemon::start(
        &dir.0,
        &[format!(
            "emu=emulator:speed=50,telemetry_hz=50,diameter_ratio={TRUE_E_D},track_width_error={}",
            TRUE_E_B - 1.0
        )],
    );
    daemon.wait_robot("emu", Duration::from_secs(10), "with a pose", |s| {
        s["link"] == "connected" && s["pose"].is_object()
    });
    let before = umbmark(&daemon);
    let result = &before["result"];
    let (e_d, e_b) = (
        result["e_d"].as_f64().unwrap(),
        result["e_b"].as_f64().unwrap(),
    );
    assert!((e_d - TRUE_E_D).abs() < 0.001, "E_d {e_d}: {result}");
    assert!((e_b - TRUE_E_B).abs() < 0.005, "E_b {e_b}: {result}");

    let id = before["id"].as_u64().unwrap();
    let (code, applied) = daemon.post(&format!("/api/calibrations/{id}/apply"));
    assert_eq!(code, 200, "{applied}");
    let (_, params) = daemon.get("/api/robots/emu/params").unwrap();
    let corrected = &result["corrected"];
    for (param, key) in [
        ("right_wheel_diameter", "right_wheel_diameter_mm"),
        ("left_wheel_diameter", "left_wheel_diameter_mm"),
        ("track_width", "track_width_mm"),
    ] {
        let (set, wanted) = (
            params[param].as_f64().unwrap(),
            corrected[key].as_f64().unwrap(),
        );
        assert!((set - wanted).abs() < 1e-3, "{param}: {set}, not {wanted}");
    }

    let after = umbmark(&daemon);
    let comparison = &after["comparison"];
    assert_eq!(comparison["previous"], id, "{after}");
    let (was, now) = (
        comparison["before_mm"].as_f64().unwrap(),
        comparison["after_mm"].as_f64().unwrap(),
    );
    assert_eq!(was, result["e_max_syst_mm"].as_f64().unwrap());
    assert!(
        now * 10.0 <= was,
        "E_max,syst {was:.2} mm before, {now:.2} mm after: not ten times smaller"
    );
    println!(
        "E_d {e_d:.5} (true {TRUE_E_D}), E_b {e_b:.5} (true {TRUE_E_B}), E_max,syst {was:.2} → {now:.2} mm"
    );
}
