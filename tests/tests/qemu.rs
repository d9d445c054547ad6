//! Hardware in the loop: the firmware built for an STM32F405, running in
//! `qemu-system-arm -machine netduinoplus2` (scripts/qemu-robot.sh), with `waylinkd` in front
//! of it over the pseudo-terminal of the robot's USART3, as it would be in front of an
//! e-puck2 over Bluetooth. The paper's rectangle completes with the robot's own metrics bit
//! for bit the host emulator's; a stop mid-run stops the robot; a reset from QEMU's monitor
//! is seen as a reboot and ends the run as interrupted.
//!
//! Without qemu-system-arm or the thumbv7em-none-eabihf target (both installed by
//! scripts/install-test-deps.sh), the tests say so and pass, except in CI (`CI=true`), where
//! that is a failure.

use std::time::Duration;

use serde_json::Value;
use waylink_e2e::qemu::{self, QemuRobot};
use waylink_e2e::*;

/// The QEMU robot and the daemon in front of it, connected.
fn robot_and_daemon(dir: &TempDir) -> (QemuRobot, Daemon) {
    bin("waylinkd");
    let robot = QemuRobot::start(&dir.0);
    let daemon = Daemon::start(&dir.0, &[format!("q=serial:{}:115200", robot.pty)]);
    daemon.wait_robot("q", Duration::from_secs(20), "connected", |s| {
        s["link"] == "connected"
    });
    (robot, daemon)
}

/// Uploads the paper's rectangle and starts it.
fn start_rectangle(daemon: &Daemon) {
    let (code, answer) = daemon.put_json("/api/robots/q/mission", &rectangle());
    assert_eq!(code, 202, "{answer}");
    let id = answer["mission_id"].as_str().unwrap().to_string();
    daemon.wait_robot("q", Duration::from_secs(10), "holding the rectangle", |s| {
        s["mission"]["upload"]["state"] == "completed" && s["mission"]["mission_id"] == id.as_str()
    });
    let (code, answer) = daemon.post("/api/robots/q/start");
    assert_eq!(code, 200, "{answer}");
}

/// The robot's runs, oldest first.
fn runs(daemon: &Daemon) -> Vec<Value> {
    let (_, runs) = daemon.get("/api/robots/q/runs").unwrap();
    runs.as_array().unwrap().clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_rectangle_on_an_emulated_stm32f4_scores_as_the_host_emulator() {
    if !qemu::available() {
        return;
    }
    let dir = TempDir::new("qemu-rectangle");
    let (_robot, daemon) = robot_and_daemon(&dir);
    start_rectangle(&daemon);
    // Real time: the rectangle takes 34 s of robot time at 1 kHz of QEMU's virtual clock.
    daemon.wait_robot("q", Duration::from_secs(90), "completed", |s| {
        s["mission"]["state"] == "completed"
    });
    let run = wait_until(Duration::from_secs(10), "the run report", || {
        runs(&daemon).pop()
    });
    assert_eq!(run["outcome"], "completed", "{run}");
    assert_eq!(run["waypoints_reached"], 4, "{run}");
    let sim = sim_json(&["--path", "rectangle"]);
    let robot = &run["robot_metrics"];
    assert_eq!(robot["samples"], sim["samples"], "{robot}");
    // The same control loop in software f64 on a Cortex-M4 and on the host: the same bits.
    for metric in ROBOT_METRICS {
        assert_eq!(
            robot[metric], sim[metric],
            "{metric}: robot {robot}, sim {sim}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stop_halts_the_emulated_stm32f4_and_a_reset_interrupts_its_run() {
    if !qemu::available() {
        return;
    }
    let dir = TempDir::new("qemu-stop-reset");
    let (robot, daemon) = robot_and_daemon(&dir);
    let booted = daemon.robot("q")["robot"]["boot_id"].clone();

    // A stop mid-run: the robot reports itself aborted and stands still from then on.
    start_rectangle(&daemon);
    daemon.wait_robot("q", Duration::from_secs(10), "moving", |s| {
        s["pose"]["x"].as_f64().is_some_and(|x| x > 205.0)
    });
    let (code, answer) = daemon.post("/api/robots/q/stop");
    assert_eq!(code, 200, "{answer}");
    let stopped = daemon.wait_robot("q", Duration::from_secs(5), "aborted", |s| {
        s["mission"]["state"] == "aborted"
    });
    // From a pose reported after the stop on, the robot stands: the same pose 500 ms later.
    let after = |t_ms: u64, what: &str| {
        daemon.wait_robot("q", Duration::from_secs(5), what, |s| {
            s["pose"]["t_ms"].as_u64().is_some_and(|t| t >= t_ms)
        })["pose"]
            .clone()
    };
    let stopped_ms = stopped["pose"]["t_ms"].as_u64().unwrap();
    let standing = after(stopped_ms + 100, "a pose after the stop");
    let later = after(
        standing["t_ms"].as_u64().unwrap() + 500,
        "a pose 500 ms later",
    );
    for field in ["x", "y", "theta"] {
        assert_eq!(
            later[field], standing[field],
            "{field} changed after the stop"
        );
    }
    assert_eq!(later["v_meas"], 0.0, "{later}");
    let run = wait_until(Duration::from_secs(10), "the stopped run", || {
        runs(&daemon).pop()
    });
    assert_eq!(run["outcome"], "aborted", "{run}");

    // A reset mid-run: a new boot id, the run ends as interrupted.
    start_rectangle(&daemon);
    daemon.wait_robot("q", Duration::from_secs(10), "running", |s| {
        s["mission"]["state"] == "running"
    });
    robot.system_reset();
    // On a loaded machine QEMU gets little CPU: the reboot and the handshake after it took
    // longer than 15 s there once (3 s on a quiet one).
    let back = daemon.wait_robot("q", Duration::from_secs(40), "rebooted", |s| {
        s["link"] == "connected" && s["robot"]["boot_id"] != booted
    });
    assert_eq!(back["mission"]["state"], "interrupted", "{back}");
    let run = wait_until(Duration::from_secs(10), "the interrupted run", || {
        runs(&daemon).into_iter().nth(1)
    });
    assert_eq!(run["outcome"], "interrupted", "{run}");
}
