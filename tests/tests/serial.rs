//! End-to-end scenarios over a real serial stack: `robot-emulator serve --pty` on a
//! pseudo-terminal, `waylinkd --robot r1=serial:<pty>` opening it through tokio-serial, and
//! the test as an HTTP and WebSocket client. Every process is killed when its guard drops.

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use waylink_e2e::*;

fn emulator(dir: &TempDir, name: &str, extra: &[&str]) -> Emulator {
    let mut args = vec!["--pty"];
    args.extend_from_slice(extra);
    Emulator::start(&args, &dir.0.join(format!("{name}.log")))
}

fn serial_daemon(dir: &TempDir, pty: &str) -> Daemon {
    let daemon = Daemon::start(&dir.0, &[format!("r1=serial:{pty}")]);
    daemon.wait_robot("r1", Duration::from_secs(15), "connected", |s| {
        s["link"] == "connected"
    });
    daemon
}

fn upload(daemon: &Daemon, body: &Value, timeout: Duration) -> Value {
    let (code, answer) = daemon.put_json("/api/robots/r1/mission", body);
    assert_eq!(code, 202, "{answer}");
    let id = answer["mission_id"].as_str().unwrap().to_string();
    daemon.wait_robot("r1", timeout, "holding the new mission", |s| {
        s["mission"]["upload"]["state"] == "completed" && s["mission"]["mission_id"] == id.as_str()
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn happy_path_matches_the_simulator() {
    let dir = TempDir::new("happy");
    let robot = emulator(&dir, "robot", &["--speed", "5", "--telemetry-hz", "200"]);
    let daemon = serial_daemon(&dir, robot.pty.as_deref().unwrap());
    upload(&daemon, &rectangle(), Duration::from_secs(10));
    let mut socket = telemetry(&daemon.addr, "r1", "?hz=1").await;
    assert_eq!(daemon.post("/api/robots/r1/start").0, 200);
    let run = next_matching(&mut socket, Duration::from_secs(30), "run report", |m| {
        m["type"] == "run"
    })
    .await;
    let report = &run["report"];
    assert_eq!(report["outcome"], "completed");
    assert_eq!(report["waypoints_reached"], 4);
    let sim = sim_json(&["--path", "rectangle"]);
    // The robot scored every control period of its run itself: the simulator's figures.
    let robot = &report["robot_metrics"];
    assert_eq!(robot["samples"], sim["samples"], "{robot}");
    for metric in ROBOT_METRICS {
        let (exact, simulated) = (
            robot[metric].as_f64().unwrap(),
            sim[metric].as_f64().unwrap(),
        );
        assert!(
            (exact - simulated).abs() < 1e-6,
            "{metric}: robot {exact}, sim {simulated}"
        );
    }
    let (cte, sim_cte) = (
        report["metrics"]["avg_cross_track_error_mm"]
            .as_f64()
            .unwrap(),
        sim["avg_cross_track_error_mm"].as_f64().unwrap(),
    );
    let (verr, sim_verr) = (
        report["metrics"]["avg_velocity_error_mm_s"]
            .as_f64()
            .unwrap(),
        sim["avg_velocity_error_mm_s"].as_f64().unwrap(),
    );
    let (duration, sim_duration) = (
        report["duration_s"].as_f64().unwrap(),
        sim["duration_s"].as_f64().unwrap(),
    );
    eprintln!(
        "run: {cte:.3} mm, {verr:.3} mm/s, {duration:.2} s; sim: {sim_cte:.3} mm, {sim_verr:.3} mm/s, {sim_duration:.2} s"
    );
    // Same control loop; the run is scored from telemetry samples 25 ms of robot time apart
    // (200 Hz of wall time at 5× speed) where the simulator scores every 5 ms control period,
    // and the duration runs from the first to the last sample: a scheduling delay of the
    // emulator's wall-clock telemetry shifts it by 5× that delay in robot time.
    assert!(
        (cte - sim_cte).abs() < 0.5,
        "cross-track: run {cte}, sim {sim_cte}"
    );
    assert!(
        (verr - sim_verr).abs() < 0.5,
        "velocity error: run {verr}, sim {sim_verr}"
    );
    assert!(
        (duration - sim_duration).abs() < 0.5,
        "duration: run {duration}, sim {sim_duration}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lossy_radio_still_uploads_500_waypoints_exactly() {
    let dir = TempDir::new("lossy");
    let robot = emulator(
        &dir,
        "robot",
        &["--loss", "0.2", "--corrupt", "0.0005", "--seed", "7"],
    );
    let daemon = serial_daemon(&dir, robot.pty.as_deref().unwrap());
    let waypoints: Vec<Value> = (0..500).map(|i| json!({"x": (i % 25) as f64 * 40.0 + (i / 25) as f64 * 0.5, "y": (i / 25) as f64 * 40.0})).collect();
    let status = upload(
        &daemon,
        &json!({ "waypoints": waypoints }),
        Duration::from_secs(60),
    );
    let (_, mission) = daemon.get("/api/robots/r1/mission").unwrap();
    assert_eq!(status["mission"]["count"], 500);
    assert_eq!(
        status["mission"]["crc"], mission["crc"],
        "the robot's CRC of what it holds is the CRC of what was sent"
    );
    let stats = &status["stats"];
    eprintln!(
        "500 waypoints over 20 % loss + corruption: uploaded in {} ms, {} retransmissions, loss {}%, {} CRC errors",
        status["mission"]["upload"]["elapsed_ms"],
        stats["retransmissions"],
        stats["loss_percent"],
        stats["crc_errors"]
    );
    assert!(stats["retransmissions"].as_u64().unwrap() > 0);
    assert!(stats["crc_errors"].as_u64().unwrap() + stats["lost_frames"].as_u64().unwrap() > 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_link_cut_mid_mission_is_seen_and_the_failsafe_fires() {
    let dir = TempDir::new("cut");
    bin("waylinkd");
    let started = Instant::now();
    // The emulator's link goes silent from 6 s to 11 s after it starts; its failsafe stops it
    // after 3 s without the ground station.
    let robot = emulator(
        &dir,
        "robot",
        &["--outage", "6000-11000", "--failsafe-timeout", "3000"],
    );
    let daemon = serial_daemon(&dir, robot.pty.as_deref().unwrap());
    upload(&daemon, &rectangle(), Duration::from_secs(10));
    assert_eq!(daemon.post("/api/robots/r1/start").0, 200);
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "setup took too long for the scripted outage"
    );
    let lost = daemon.wait_robot("r1", Duration::from_secs(12), "lost", |s| {
        s["link"] == "lost"
    });
    let lost_at = started.elapsed();
    assert!(
        lost["reason"].as_str().unwrap().contains("no frame"),
        "{lost}"
    );
    // Lost within the 3 s liveness timeout of the outage's start (plus scheduling slack).
    assert!(
        lost_at < Duration::from_millis(6000 + 3000 + 1000),
        "lost at {lost_at:?}"
    );
    let back = daemon.wait_robot("r1", Duration::from_secs(15), "connected again", |s| {
        s["link"] == "connected"
    });
    assert!(started.elapsed() >= Duration::from_millis(10_900));
    assert_eq!(back["stats"]["link_losses"], 1);
    let aborted = daemon.wait_robot("r1", Duration::from_secs(5), "failsafe reported", |s| {
        s["mission"]["state"] == "aborted"
            && s["mission"]["reason"]
                .as_str()
                .is_some_and(|r| r.contains("failsafe"))
    });
    eprintln!("after the cut: {}", aborted["mission"]["reason"]);
    let (_, runs) = daemon.get("/api/robots/r1/runs").unwrap();
    let run = runs
        .as_array()
        .unwrap()
        .last()
        .expect("a run report")
        .clone();
    assert_eq!(run["outcome"], "failsafe");
    assert!(run["reason"].as_str().unwrap().contains("silent"), "{run}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_usb_unplug_and_replug_at_the_same_path_reconnects_and_flies_again() {
    let dir = TempDir::new("unplug");
    let mut first = emulator(&dir, "first", &["--speed", "2", "--boot-id", "1"]);
    let link = StableLink::new(&dir.0, "ttyROBOT", first.pty.as_deref().unwrap());
    let daemon = serial_daemon(&dir, &link.path.display().to_string());
    upload(&daemon, &rectangle(), Duration::from_secs(10));
    assert_eq!(daemon.post("/api/robots/r1/start").0, 200);
    daemon.wait_robot("r1", Duration::from_secs(5), "running", |s| {
        s["run_id"].is_string()
    });
    first.process.kill();
    daemon.wait_robot("r1", Duration::from_secs(10), "in error", |s| {
        s["link"] == "error"
    });
    let second = emulator(&dir, "second", &["--speed", "20", "--boot-id", "2"]);
    link.point_to(second.pty.as_deref().unwrap());
    let back = daemon.wait_robot(
        "r1",
        Duration::from_secs(15),
        "reconnected to the new boot",
        |s| s["link"] == "connected" && s["robot"]["boot_id"] == "00000002",
    );
    assert_eq!(back["mission"]["state"], "interrupted");
    assert!(
        back["mission"]["reason"]
            .as_str()
            .unwrap()
            .contains("rebooted")
    );
    let (_, runs) = daemon.get("/api/robots/r1/runs").unwrap();
    assert_eq!(runs[0]["outcome"], "interrupted");
    upload(&daemon, &rectangle(), Duration::from_secs(10));
    assert_eq!(daemon.post("/api/robots/r1/start").0, 200);
    daemon.wait_robot("r1", Duration::from_secs(20), "completed", |s| {
        s["mission"]["state"] == "completed"
    });
    let (_, runs) = daemon.get("/api/robots/r1/runs").unwrap();
    assert_eq!(runs[1]["outcome"], "completed");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_restart_keeps_the_runs_and_its_sigterm_stops_the_driving_robot() {
    let dir = TempDir::new("restart");
    let robot = emulator(
        &dir,
        "robot",
        &[
            "--speed",
            "4",
            "--failsafe-timeout",
            "20000",
            "--telemetry-hz",
            "100",
        ],
    );
    let pty = robot.pty.clone().unwrap();
    let mut daemon = serial_daemon(&dir, &pty);
    // A first, finished run, ending where the rectangle starts (within d_T of it).
    upload(
        &daemon,
        &json!({"waypoints":[{"x":200,"y":200},{"x":260,"y":200},{"x":230,"y":250},{"x":200,"y":200}]}),
        Duration::from_secs(10),
    );
    assert_eq!(daemon.post("/api/robots/r1/start").0, 200);
    daemon.wait_robot("r1", Duration::from_secs(20), "completed", |s| {
        s["mission"]["state"] == "completed"
    });
    let (_, finished) = daemon.get("/api/runs").unwrap();
    assert_eq!(finished.as_array().unwrap().len(), 1);
    // A second run, interrupted by a daemon restart: the SIGTERM stops the robot.
    let status = upload(&daemon, &rectangle(), Duration::from_secs(10));
    let mission_id = status["mission"]["mission_id"].clone();
    assert_eq!(daemon.post("/api/robots/r1/start").0, 200);
    let running = daemon.wait_robot("r1", Duration::from_secs(5), "running", |s| {
        s["run_id"].is_string()
    });
    daemon.process.signal(15);
    wait_until(Duration::from_secs(10), "waylinkd to exit", || {
        daemon.process.0.try_wait().ok().flatten()
    });
    let daemon = serial_daemon(&dir, &pty);
    let (_, runs) = daemon.get("/api/runs").unwrap();
    let runs = runs.as_array().unwrap();
    assert_eq!(runs.len(), 2, "{runs:?}");
    assert_eq!(
        runs[0]["id"], finished[0]["id"],
        "the finished run is still there"
    );
    let interrupted = &runs[1];
    assert_eq!(interrupted["id"], running["run_id"]);
    assert_eq!(interrupted["outcome"], "interrupted");
    assert_eq!(interrupted["reason"], "the ground station shut down");
    assert_eq!(interrupted["mission_id"], mission_id);
    let stopped = daemon.wait_robot("r1", Duration::from_secs(5), "stopped", |s| {
        s["mission"]["state"] == "aborted"
    });
    assert!(stopped["run_id"].is_null(), "no new run: {stopped}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_of_another_protocol_version_is_reported_and_sent_no_mission() {
    let dir = TempDir::new("version");
    let robot = emulator(&dir, "robot", &["--protocol-version", "4"]);
    let daemon = Daemon::start(
        &dir.0,
        &[format!("r1=serial:{}", robot.pty.as_deref().unwrap())],
    );
    let status = daemon.wait_robot("r1", Duration::from_secs(10), "in error", |s| {
        s["link"] == "error"
    });
    let reason = status["reason"].as_str().unwrap();
    assert!(
        reason.contains("robot speaks version 4, waylinkd speaks version 3"),
        "{reason}"
    );
    let sent = status["stats"]["frames_out"].as_u64().unwrap();
    let (code, answer) = daemon.put_json("/api/robots/r1/mission", &rectangle());
    assert_eq!(code, 503, "{answer}");
    assert!(answer["error"].as_str().unwrap().contains("version"));
    // Nothing more goes to the robot: wait for two heartbeat intervals and compare.
    let later = Instant::now() + Duration::from_millis(2500);
    let status = wait_until(Duration::from_secs(5), "2.5 s to pass", || {
        (Instant::now() >= later).then(|| daemon.robot("r1"))
    });
    assert_eq!(status["stats"]["frames_out"].as_u64().unwrap(), sent);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_their_status_and_change_nothing() {
    let dir = TempDir::new("bad");
    let robot = emulator(&dir, "robot", &[]);
    let daemon = serial_daemon(&dir, robot.pty.as_deref().unwrap());
    let held = upload(&daemon, &rectangle(), Duration::from_secs(10));
    let runs_before = daemon.get("/api/runs").unwrap().1;
    let huge: Vec<Value> = (0..100_000).map(|i| json!({"x": i, "y": i})).collect();
    let huge = json!({ "waypoints": huge }).to_string();
    let one = json!({"waypoints":[{"x":1,"y":1}]}).to_string();
    let dup = json!({"waypoints":[{"x":1,"y":1},{"x":2,"y":2},{"x":2,"y":2}]}).to_string();
    type Case<'a> = (&'a str, Option<&'a str>, &'a [u8], u16, &'a str);
    let cases: [Case; 7] = [
        (
            "malformed JSON",
            Some("application/json"),
            b"{\"waypoints\": [",
            400,
            "malformed JSON",
        ),
        (
            "wrong content type",
            Some("application/xml"),
            b"<path/>",
            415,
            "Content-Type",
        ),
        (
            "NaN coordinates",
            Some("text/csv"),
            b"x,y\n0,0\nNaN,5\n",
            422,
            "not a finite number",
        ),
        (
            "one waypoint",
            Some("application/json"),
            one.as_bytes(),
            422,
            "at least 2 waypoints",
        ),
        (
            "duplicate consecutive",
            Some("application/json"),
            dup.as_bytes(),
            422,
            "waypoint 2 repeats waypoint 1",
        ),
        (
            "100 000 waypoints",
            Some("application/json"),
            huge.as_bytes(),
            413,
            "larger than",
        ),
        (
            "unknown robot",
            Some("application/json"),
            one.as_bytes(),
            404,
            "no robot named",
        ),
    ];
    for (what, content_type, body, expected, message) in cases {
        let path = if what == "unknown robot" {
            "/api/robots/r9/mission"
        } else {
            "/api/robots/r1/mission"
        };
        let (code, answer) = http(&daemon.addr, "PUT", path, content_type, body).unwrap();
        assert_eq!(code, expected, "{what}: {answer}");
        assert!(
            answer["error"].as_str().unwrap_or("").contains(message),
            "{what}: {answer}"
        );
    }
    // Start without a mission, on a second robot that holds none.
    let other = emulator(&dir, "other", &[]);
    drop(daemon);
    let daemon = Daemon::start(
        &dir.0,
        &[
            format!("r1=serial:{}", robot.pty.as_deref().unwrap()),
            format!("r2=serial:{}", other.pty.as_deref().unwrap()),
        ],
    );
    daemon.wait_robot("r2", Duration::from_secs(15), "connected", |s| {
        s["link"] == "connected"
    });
    let (code, answer) = daemon.post("/api/robots/r2/start");
    assert_eq!(code, 409, "{answer}");
    assert!(answer["error"].as_str().unwrap().contains("no mission"));
    // Afterwards: the robot still holds its mission, the stored runs are unchanged.
    let now = daemon.wait_robot("r1", Duration::from_secs(15), "connected", |s| {
        s["link"] == "connected"
    });
    assert_eq!(now["mission"]["mission_id"], held["mission"]["mission_id"]);
    assert_eq!(now["mission"]["crc"], held["mission"]["crc"]);
    assert_eq!(daemon.get("/api/runs").unwrap().1, runs_before);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_viewers_and_one_that_never_reads() {
    use futures_util::StreamExt;
    let dir = TempDir::new("viewers");
    let robot = emulator(&dir, "robot", &["--telemetry-hz", "50"]);
    let daemon = serial_daemon(&dir, robot.pty.as_deref().unwrap());
    let pid = daemon.process.0.id();
    let _stalled = telemetry(&daemon.addr, "r1", "").await;
    let mut viewers = Vec::new();
    for _ in 0..49 {
        viewers.push(telemetry(&daemon.addr, "r1", "").await);
    }
    let (rss_before, _) = memory_mib(pid);
    let window = Duration::from_secs(5);
    let counts = futures_util::future::join_all(viewers.iter_mut().map(|socket| async move {
        let end = tokio::time::Instant::now() + window;
        let mut poses = 0;
        while let Ok(Some(Ok(message))) = tokio::time::timeout_at(end, socket.next()).await {
            if message
                .to_text()
                .is_ok_and(|t| t.contains("\"type\":\"pose\""))
            {
                poses += 1;
            }
        }
        poses
    }))
    .await;
    let (rss_after, peak) = memory_mib(pid);
    eprintln!(
        "50 viewers: poses per reader in 5 s min {} max {}; RSS {rss_before:.1} → {rss_after:.1} MiB (peak {peak:.1})",
        counts.iter().min().unwrap(),
        counts.iter().max().unwrap()
    );
    for poses in &counts {
        assert!(*poses >= 225, "a reader got {poses} poses in 5 s at 50 Hz");
    }
    assert!(
        rss_after - rss_before < 20.0,
        "memory grew from {rss_before:.1} to {rss_after:.1} MiB"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_run_history_survives_a_kill_9_mid_run() {
    let dir = TempDir::new("kill9");
    let robots = ["emu=emulator:speed=20,telemetry_hz=100".to_string()];
    let mut daemon = Daemon::start(&dir.0, &robots);
    daemon.wait_robot("emu", Duration::from_secs(10), "connected", |s| {
        s["link"] == "connected"
    });
    let (code, _) = daemon.put_json(
        "/api/robots/emu/mission",
        &json!({"waypoints":[{"x":200,"y":200},{"x":300,"y":200},{"x":250,"y":260},{"x":200,"y":200}]}),
    );
    assert_eq!(code, 202);
    daemon.wait_robot("emu", Duration::from_secs(10), "ready", |s| {
        s["mission"]["state"] == "ready"
    });
    assert_eq!(daemon.post("/api/robots/emu/start").0, 200);
    daemon.wait_robot("emu", Duration::from_secs(20), "completed", |s| {
        s["mission"]["state"] == "completed"
    });
    let (_, before) = daemon.get("/api/runs").unwrap();
    assert_eq!(before.as_array().unwrap().len(), 1);
    // A second run, and the daemon is killed without warning while it drives.
    let (code, _) = daemon.put_json("/api/robots/emu/mission", &rectangle());
    assert_eq!(code, 202);
    daemon.wait_robot("emu", Duration::from_secs(10), "ready", |s| {
        s["mission"]["state"] == "ready"
    });
    assert_eq!(daemon.post("/api/robots/emu/start").0, 200);
    daemon.wait_robot("emu", Duration::from_secs(5), "running", |s| {
        s["run_id"].is_string()
    });
    daemon.process.signal(9);
    wait_until(Duration::from_secs(5), "waylinkd to die", || {
        daemon.process.0.try_wait().ok().flatten()
    });
    // It starts again on the same database (the integrity check runs at open) with the
    // committed run intact.
    let daemon = Daemon::start(&dir.0, &robots);
    let (_, after) = daemon.get("/api/runs").unwrap();
    assert_eq!(after, before);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_lossy_robot_of_the_example_config_makes_exactly_one_run_per_start() {
    // waylink.example.toml's `lossy` robot: loss, corruption, and latency with jitter, so
    // frames overtake each other both ways.
    let dir = TempDir::new("lossy-runs");
    let robots =
        ["lossy=emulator:speed=10,loss=0.1,corrupt=0.001,latency=20,jitter=10".to_string()];
    let daemon = Daemon::start(&dir.0, &robots);
    daemon.wait_robot("lossy", Duration::from_secs(15), "connected", |s| {
        s["link"] == "connected" && s["pose"].is_object()
    });
    let (code, answer) = daemon.put_json(
        "/api/robots/lossy/mission",
        &json!({"waypoints":[{"x":200,"y":200},{"x":300,"y":200},{"x":250,"y":260},{"x":200,"y":200}]}),
    );
    assert_eq!(code, 202, "{answer}");
    daemon.wait_robot("lossy", Duration::from_secs(20), "ready", |s| {
        s["mission"]["state"] == "ready"
    });
    let runs = |daemon: &Daemon| -> Vec<Value> {
        let (_, runs) = daemon.get("/api/robots/lossy/runs").unwrap();
        runs.as_array().cloned().unwrap_or_default()
    };
    let starts = 4;
    for start in 1..=starts {
        // A start whose every answer was lost (504) is asked again, unless the robot drives.
        wait_until(Duration::from_secs(20), "the robot to start", || {
            let (code, _) = daemon.post("/api/robots/lossy/start");
            let driving = daemon.robot("lossy")["mission"]["state"] == "running";
            (code == 200 || driving).then_some(())
        });
        let done = daemon.wait_robot("lossy", Duration::from_secs(30), "done with the run", |s| {
            s["mission"]["state"] == "completed" && s["run_id"].is_null()
        });
        // Late frames land within a few hundred ms: let 50 more frames (about a second of
        // telemetry) arrive, giving any phantom run the time to appear.
        let seen = done["stats"]["frames_in"].as_u64().unwrap();
        daemon.wait_robot("lossy", Duration::from_secs(10), "50 more frames", |s| {
            s["stats"]["frames_in"].as_u64().unwrap() >= seen + 50
        });
        let runs = runs(&daemon);
        let outcomes: Vec<&Value> = runs.iter().map(|r| &r["outcome"]).collect();
        assert_eq!(runs.len(), start, "start {start}: {outcomes:?}");
        assert!(
            runs.iter().all(|r| r["outcome"] == "completed"),
            "start {start}: {outcomes:?}"
        );
    }
}
