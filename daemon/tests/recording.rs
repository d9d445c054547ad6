//! MCAP recordings: record a run from the emulator, download it, read it back with the `mcap`
//! crate, and check every channel's schema and message count, that the pose track matches the
//! run report, and that a recording cut short stays readable up to its last chunk.

mod common;

use std::collections::BTreeMap;

use axum::body::Body;
use axum::http::{Method, Request, StatusCode};
use base64::Engine;
use common::*;
use http_body_util::BodyExt;
use serde_json::{Value, json};
use tower::ServiceExt;

async fn download(d: &TestDaemon, uri: &str) -> (StatusCode, Vec<u8>) {
    let response = d
        .router
        .clone()
        .oneshot(
            Request::builder()
                .method(Method::GET)
                .uri(uri)
                .header("host", d.addr.to_string())
                .body(Body::empty())
                .unwrap(),
        )
        .await
        .unwrap();
    let status = response.status();
    (
        status,
        response
            .into_body()
            .collect()
            .await
            .unwrap()
            .to_bytes()
            .to_vec(),
    )
}

#[tokio::test]
async fn a_run_is_recorded_with_foxglove_schemas_and_reads_back() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let id = d.complete_run("emu", &rectangle()).await;
    let report = d.get(&format!("/api/runs/{id}")).await.1;
    assert_eq!(report["recording"], format!("{id}.mcap"));
    let (code, bytes) = download(&d, &format!("/api/runs/{id}/recording.mcap")).await;
    assert_eq!(code, StatusCode::OK);

    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut schemas: BTreeMap<String, Option<String>> = BTreeMap::new();
    let mut poses = Vec::new();
    let mut reference = Value::Null;
    let mut events = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let topic = message.channel.topic.clone();
        *counts.entry(topic.clone()).or_default() += 1;
        schemas.insert(
            topic.clone(),
            message.channel.schema.as_ref().map(|s| s.name.clone()),
        );
        if topic == "/pose" {
            let v: Value = serde_json::from_slice(&message.data).unwrap();
            poses.push([
                v["pose"]["position"]["x"].as_f64().unwrap() * 1000.0,
                v["pose"]["position"]["y"].as_f64().unwrap() * 1000.0,
            ]);
        }
        if topic == "/reference_path" {
            reference = serde_json::from_slice(&message.data).unwrap();
        }
        if topic == "/events" {
            events.push(serde_json::from_slice::<Value>(&message.data).unwrap());
        }
    }
    assert_eq!(schemas["/pose"].as_deref(), Some("foxglove.PoseInFrame"));
    assert_eq!(schemas["/tf"].as_deref(), Some("foxglove.FrameTransform"));
    assert_eq!(
        schemas["/reference_path"].as_deref(),
        Some("foxglove.PosesInFrame")
    );
    assert_eq!(schemas["/track"].as_deref(), Some("foxglove.PosesInFrame"));
    assert_eq!(schemas["/metrics"], None);
    let samples = report["metrics"]["samples"].as_u64().unwrap() as usize;
    assert_eq!(counts["/pose"], samples, "one pose per scored sample");
    assert_eq!(counts["/tf"], samples);
    assert_eq!(counts["/metrics"], samples);
    assert_eq!(counts["/reference_path"], 1);
    assert_eq!(counts["/track"], 1);
    assert!(
        counts["/events"] >= 5,
        "started, 4 waypoints, completed: {counts:?}"
    );
    assert!(
        counts["/raw/rx"] > 10 && counts.get("/raw/tx").copied().unwrap_or(0) >= 1,
        "{counts:?}"
    );
    assert!(counts["/link_stats"] >= 1);
    // Command outcomes are events: the run's start was recorded as it ended.
    assert!(
        events
            .iter()
            .any(|e| e["type"] == "command" && e["command"] == "start" && e["result"] == "done"),
        "{events:?}"
    );
    assert!(!counts.contains_key("/commands"));
    assert_eq!(reference["poses"].as_array().unwrap().len(), 5);
    assert_eq!(
        reference["poses"][1]["position"],
        json!({"x": 0.6, "y": 0.2, "z": 0.0})
    );
    // The report's track is the recorded poses, one every 100 ms of robot time.
    let track = report["track"].as_array().unwrap();
    let first = [track[0][0].as_f64().unwrap(), track[0][1].as_f64().unwrap()];
    assert!(
        (first[0] - poses[0][0]).abs() < 0.01 && (first[1] - poses[0][1]).abs() < 0.01,
        "{first:?} vs {:?}",
        poses[0]
    );
    let last_track = track.last().unwrap();
    assert!(
        poses
            .iter()
            .any(|p| (p[0] - last_track[0].as_f64().unwrap()).abs() < 0.01
                && (p[1] - last_track[1].as_f64().unwrap()).abs() < 0.01)
    );

    // Its samples, for the browser's replay and charts: one per recorded pose, in robot time,
    // at the recorded positions, headings and velocities.
    let (code, got) = d.get(&format!("/api/runs/{id}/samples")).await;
    assert_eq!(code, StatusCode::OK, "{got}");
    assert_eq!(got["every"], 1);
    let column = |name: &str| -> Vec<f64> {
        got[name]
            .as_array()
            .unwrap_or_else(|| panic!("column {name} in {got}"))
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect()
    };
    let (t, x, y, theta, v_cmd) = (
        column("t_ms"),
        column("x"),
        column("y"),
        column("theta"),
        column("v_cmd"),
    );
    assert_eq!(t.len(), samples);
    assert!(
        t.windows(2).all(|w| w[1] >= w[0]),
        "robot time goes forward"
    );
    let span_s = (t[t.len() - 1] - t[0]) / 1000.0;
    let duration = report["duration_s"].as_f64().unwrap();
    assert!(
        (span_s - duration).abs() < 0.05,
        "{span_s} s against {duration} s"
    );
    for (i, p) in poses.iter().enumerate() {
        assert!(
            (x[i] - p[0]).abs() < 1e-6 && (y[i] - p[1]).abs() < 1e-6,
            "sample {i}"
        );
    }
    // The rectangle's second leg drives up (+y): along its middle third, where the robot has
    // settled after the corner (it runs a few millimetres right of the line), the heading is
    // about π/2.
    let up: Vec<usize> = (0..samples)
        .filter(|&i| (x[i] - 600.0).abs() < 10.0 && y[i] > 300.0 && y[i] < 400.0)
        .collect();
    assert!(!up.is_empty(), "no sample on the second leg's middle third");
    for i in up {
        assert!(
            (theta[i] - std::f64::consts::FRAC_PI_2).abs() < 0.2,
            "θ {} at ({}, {})",
            theta[i],
            x[i],
            y[i]
        );
    }
    assert!(v_cmd.iter().any(|v| *v > 30.0));
    assert_eq!(
        got["cross_track_error_mm"].as_array().unwrap().len(),
        samples
    );
    assert_eq!(
        d.get("/api/runs/nothing/samples").await.0,
        StatusCode::NOT_FOUND
    );

    // Cut short (as by a crash): still readable up to its last complete chunk.
    let cut = &bytes[..bytes.len() * 6 / 10];
    let options = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let readable = mcap::MessageStream::new_with_options(cut, options)
        .unwrap()
        .take_while(Result::is_ok)
        .count();
    assert!(
        readable > samples / 3,
        "{readable} messages readable from 60 % of the file"
    );

    // Deleting the run removes its recording.
    assert_eq!(
        d.call(
            Method::DELETE,
            &format!("/api/runs/{id}"),
            None,
            Body::empty()
        )
        .await
        .0,
        StatusCode::NO_CONTENT
    );
    assert_eq!(
        download(&d, &format!("/api/runs/{id}/recording.mcap"))
            .await
            .0,
        StatusCode::NOT_FOUND
    );
    assert!(!d.store.recordings_dir().join(format!("{id}.mcap")).exists());
}

#[tokio::test]
async fn a_replayed_recording_gives_the_same_run_report() {
    let recorded = TestDaemon::emulated().await;
    recorded.connected("emu").await;
    let id = recorded.complete_run("emu", &rectangle()).await;
    let original = recorded.get(&format!("/api/runs/{id}")).await.1;
    let file = TempDir::new("replay");
    std::fs::create_dir_all(&file.0).unwrap();
    let copy = file.0.join("run.mcap");
    std::fs::copy(
        recorded.store.recordings_dir().join(format!("{id}.mcap")),
        &copy,
    )
    .unwrap();
    drop(recorded);

    // A fresh daemon, which never saw the robot or the mission, replays it 5× faster.
    let address = format!("replay:{}:speed=5", copy.display());
    let replay = TestDaemon::start(&[("again", address.as_str())], None).await;
    let status = replay
        .wait_for("again", 10, "connected", |s| {
            s.link == waylinkd::session::status::LinkState::Connected
        })
        .await;
    assert!(
        status.robot.is_some(),
        "the recording opens with the robot's hello"
    );
    replay
        .wait_for("again", 30, "a finished run", |s| {
            s.mission.state == waylinkd::session::status::MissionStateView::Completed
        })
        .await;
    let runs = replay.get("/api/robots/again/runs").await.1;
    let replayed = replay
        .get(&format!("/api/runs/{}", runs[0]["id"].as_str().unwrap()))
        .await
        .1;
    assert_eq!(replayed["outcome"], original["outcome"]);
    assert_eq!(replayed["mission_id"], original["mission_id"]);
    assert_eq!(
        replayed["metrics"]["samples"],
        original["metrics"]["samples"]
    );
    for metric in [
        "avg_cross_track_error_mm",
        "avg_velocity_error_mm_s",
        "max_cross_track_error_mm",
    ] {
        let (a, b) = (
            replayed["metrics"][metric].as_f64().unwrap(),
            original["metrics"][metric].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-9, "{metric}: replay {a}, original {b}");
    }
    assert_eq!(replayed["duration_s"], original["duration_s"]);
    assert_eq!(replayed["waypoints_reached"], original["waypoints_reached"]);
}

#[tokio::test]
async fn a_telemetry_flood_is_decimated_and_the_report_says_so() {
    use std::sync::Arc;
    use waylink_firmware::Point;
    use waylinkd::ids::{MissionId, RunId};
    use waylinkd::mission::StoredMission;
    use waylinkd::runs::{RunOutcome, RunScorer};
    use waylinkd::session::effect::{Persist, RecordEntry};
    use waylinkd::session::status::PoseView;
    use waylinkd::store::Store;

    let dir = TempDir::new("flood");
    let store = Store::open(&dir.0, None).unwrap();
    let path = [Point { x: 0.0, y: 0.0 }, Point { x: 100.0, y: 0.0 }];
    let mission = Arc::new(StoredMission::new(MissionId::new(1), &path));
    let run = RunId::new(1_000, 1);
    let start_ns = 1_000_000_000_000;
    let send = |write: Persist| {
        let store = store.clone();
        async move { store.reserve().await.unwrap().send(write) }
    };
    send(Persist::OpenRecording {
        run: run.clone(),
        robot: "emu".into(),
        mission: mission.clone(),
        hello: None,
        at_ns: start_ns,
    })
    .await;
    // Three seconds of a flood: 1000 poses and 200 KB of received bytes a second.
    for i in 0..3000u64 {
        let at_ns = start_ns + i * 1_000_000;
        let pose = PoseView {
            t_ms: i as u32,
            x: i as f64 / 30.0,
            y: 0.0,
            theta: 0.0,
            v_cmd: 40.0,
            omega_cmd: 0.0,
            v_meas: 40.0,
            omega_meas: 0.0,
            target: 1,
            cross_track_error_mm: Some(0.0),
        };
        for entry in [
            RecordEntry::Pose(Box::new(pose)),
            RecordEntry::Rx(vec![0x55; 200]),
        ] {
            send(Persist::Record {
                run: run.clone(),
                at_ns,
                entry,
            })
            .await;
        }
    }
    let report = RunScorer::new(
        run.clone(),
        "emu",
        mission.mission_id,
        path.to_vec(),
        40.0,
        1,
    )
    .finish(RunOutcome::Completed, None, None, 4_000);
    send(Persist::FinishRun {
        report: Box::new(report),
        at_ns: start_ns + 3_000_000_000,
    })
    .await;
    let stored = store.run(run.to_string()).await.unwrap().unwrap();
    let report = stored.report().unwrap();
    let bytes = std::fs::read(dir.0.join("recordings").join(format!("{run}.mcap"))).unwrap();
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut rx_bytes = 0;
    let mut notes = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        *counts.entry(message.channel.topic.clone()).or_default() += 1;
        match message.channel.topic.as_str() {
            "/raw/rx" => {
                assert_eq!(message.channel.message_encoding, "json");
                let schema = message.channel.schema.as_ref().expect("a schema");
                assert_eq!(
                    (schema.name.as_str(), schema.encoding.as_str()),
                    ("waylink.RawBytes", "jsonschema")
                );
                // Plain JSON and base64: any MCAP tool decodes them.
                let raw: Value = serde_json::from_slice(&message.data).unwrap();
                let data = raw["data"].as_str().unwrap();
                rx_bytes += base64::engine::general_purpose::STANDARD
                    .decode(data)
                    .unwrap()
                    .len();
            }
            "/events" => notes.push(serde_json::from_slice::<Value>(&message.data).unwrap()),
            _ => {}
        }
    }
    // A burst of 2 s of the rate, then the rate: 500 + 3 × 250 poses, not 3000.
    assert!((1240..=1250).contains(&counts["/pose"]), "{counts:?}");
    assert!(rx_bytes <= 5 * 64 * 1024, "{rx_bytes} received bytes kept");
    assert!(
        notes
            .iter()
            .any(|n| n["event"] == "decimated" && n["what"] == "poses" && n["limit"] == "250/s"),
        "{notes:?}"
    );
    let limited = report
        .recording_limited
        .as_deref()
        .expect("the report says so");
    assert!(
        limited.contains(&format!(
            "{} poses over 250/s dropped",
            3000 - counts["/pose"]
        )),
        "{limited}"
    );
    assert!(
        limited.contains("received bytes over 64 KiB/s dropped"),
        "{limited}"
    );
    let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
    let metadata = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(metadata.name, "waylink.limits");
    assert_eq!(metadata.metadata["dropped"], limited);
}
