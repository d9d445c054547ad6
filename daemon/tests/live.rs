//! The live Foxglove server (feature `foxglove`) over loopback, with a client speaking the
//! Foxglove WebSocket protocol as the app does: channels advertised per robot with their
//! schemas, a run's poses, transforms, metrics, reference path, events and link statistics
//! delivered to a subscriber, and the token checked at the door.
#![cfg(feature = "foxglove")]

mod common;

use std::time::Duration;

use common::foxglove::*;
use common::*;
use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::{self, Message};
use waylinkd::live::LiveServer;

const ROBOT_TOPICS: [&str; 7] = [
    "/emu/pose",
    "/emu/tf",
    "/emu/metrics",
    "/emu/reference_path",
    "/emu/events",
    "/emu/link_stats",
    "/emu/track",
];

#[tokio::test]
async fn a_run_is_published_live_on_foxglove_channels() {
    let d = TestDaemon::start(
        &[
            ("emu", "emulator:speed=20,telemetry_hz=200"),
            ("second", "emulator:telemetry_hz=20"),
        ],
        None,
    )
    .await;
    d.connected("emu").await;
    let live = LiveServer::start("127.0.0.1:0".parse().unwrap(), None, &[], &d.sessions)
        .await
        .unwrap();
    let mut socket = connect(&format!("ws://{}/", live.local_addr()))
        .await
        .unwrap();
    let channels = advertised(&mut socket, 2 * ROBOT_TOPICS.len()).await;
    let schema_of = |topic: &str| channels[topic].schema_name.as_str();
    assert_eq!(schema_of("/emu/pose"), "foxglove.PoseInFrame");
    assert_eq!(schema_of("/emu/tf"), "foxglove.FrameTransform");
    assert_eq!(schema_of("/emu/reference_path"), "foxglove.PosesInFrame");
    assert_eq!(schema_of("/emu/track"), "foxglove.PosesInFrame");
    assert_eq!(schema_of("/second/pose"), "foxglove.PoseInFrame");
    assert_eq!(schema_of("/emu/metrics"), "");
    assert!(channels.values().all(|c| c.encoding == "json"));

    subscribe(&mut socket, &channels, &ROBOT_TOPICS).await;
    let session = d.session("emu").clone();
    let collector = tokio::spawn(async move {
        let mut received: Vec<Vec<(u64, Value)>> = vec![Vec::new(); ROBOT_TOPICS.len()];
        let deadline = tokio::time::Instant::now() + Duration::from_secs(40);
        // Done once the run completed, the robot, standing still, was seen where it stopped,
        // and the whole track was published.
        let done = |received: &Vec<Vec<(u64, Value)>>| {
            let completed_at = received[4]
                .iter()
                .find(|(_, e)| e["type"] == "mission" && e["event"] == "completed")
                .map(|(t, _)| *t);
            let whole_track =
                completed_at.is_some_and(|at| received[6].last().is_some_and(|(t, _)| *t > at));
            let at_rest =
                received[0]
                    .last()
                    .zip(session.status().pose)
                    .is_some_and(|((_, p), end)| {
                        let position = &p["pose"]["position"];
                        (position["x"].as_f64().unwrap() * 1000.0 - end.x).abs() < 0.01
                            && (position["y"].as_f64().unwrap() * 1000.0 - end.y).abs() < 0.01
                    });
            whole_track && at_rest && !received[3].is_empty() && !received[5].is_empty()
        };
        while !done(&received) {
            let Ok(Some(Ok(message))) = tokio::time::timeout_at(deadline, socket.next()).await
            else {
                break;
            };
            if let Message::Binary(bytes) = message
                && let Some((subscription, log_time, value)) = message_data(&bytes)
            {
                received[subscription].push((log_time, value));
            }
        }
        received
    });
    d.complete_run("emu", &rectangle()).await;
    let received = collector.await.unwrap();
    let [poses, tfs, metrics, reference, events, link, track] = &received[..] else {
        unreachable!()
    };
    assert!(
        events
            .iter()
            .any(|(_, e)| e["type"] == "mission" && e["event"] == "completed"),
        "no completed event among {events:?}"
    );

    // Poses: in metres in `map`, inside the rectangle's neighbourhood, timestamped now.
    assert!(poses.len() > 100, "{} poses", poses.len());
    let now_ns = waylinkd::clock::unix_time().as_nanos() as u64;
    for (log_time, pose) in poses {
        assert_eq!(pose["frame_id"], "map");
        let (x, y) = (
            pose["pose"]["position"]["x"].as_f64().unwrap(),
            pose["pose"]["position"]["y"].as_f64().unwrap(),
        );
        assert!(
            (0.15..0.65).contains(&x) && (0.15..0.55).contains(&y),
            "({x}, {y})"
        );
        assert!(now_ns - log_time < 120_000_000_000, "log time {log_time}");
        assert_eq!(
            *log_time,
            pose["timestamp"]["sec"].as_u64().unwrap() * 1_000_000_000
                + pose["timestamp"]["nsec"].as_u64().unwrap()
        );
    }
    // The robot was seen where it stopped (the collector waited for the resting pose), near the
    // last waypoint: within d_T (27 mm) and the last command period's travel.
    let end = &poses.last().unwrap().1["pose"]["position"];
    let (x, y) = (end["x"].as_f64().unwrap(), end["y"].as_f64().unwrap());
    assert!((x - 0.2).hypot(y - 0.2) < 0.05, "stopped at ({x}, {y})");
    let rest = d.session("emu").status().pose.unwrap();
    assert!(
        (x * 1000.0 - rest.x).abs() < 0.01 && (y * 1000.0 - rest.y).abs() < 0.01,
        "last pose ({x}, {y}) m, robot at rest at ({}, {}) mm",
        rest.x,
        rest.y
    );

    // A sample's messages go out in order (pose, transform, metrics), and the collector stops
    // after a pose: its transform and metrics may not be in yet.
    assert!(poses.len() - tfs.len() <= 1, "a transform per pose");
    assert!(
        tfs.iter().all(
            |(_, tf)| tf["parent_frame_id"] == "map" && tf["child_frame_id"] == "emu/base_link"
        )
    );
    assert!(poses.len() - metrics.len() <= 1, "metrics per pose");
    let scored: Vec<f64> = metrics
        .iter()
        .filter_map(|(_, m)| m["cross_track_error_mm"].as_f64())
        .collect();
    assert!(
        scored.len() > poses.len() / 2 && scored.iter().all(|e| (0.0..30.0).contains(e)),
        "{} of {} samples scored",
        scored.len(),
        poses.len()
    );

    let path = &reference.last().unwrap().1;
    assert_eq!(path["frame_id"], "map");
    assert_eq!(path["poses"].as_array().unwrap().len(), 5);
    assert_eq!(
        path["poses"][2]["position"],
        json!({ "x": 0.6, "y": 0.5, "z": 0.0 })
    );
    assert!(link.last().unwrap().1["frames_in"].as_u64().unwrap() > 100);
    // After the run, the track is the run report's.
    let report = &d.session("emu").status().run_id;
    assert!(report.is_none(), "the run has ended");
    let runs = d.store.runs(Some("emu".into())).await.unwrap();
    let expected = &runs.last().unwrap().report().expect("readable").track;
    let driven = track.last().unwrap().1["poses"].as_array().unwrap().clone();
    assert!(driven.len() > 100, "{} track poses", driven.len());
    assert_eq!(driven.len(), expected.len());
    for (pose, point) in driven.iter().zip(expected) {
        let position = &pose["position"];
        assert!(
            (position["x"].as_f64().unwrap() * 1000.0 - f64::from(point[0])).abs() < 1e-6
                && (position["y"].as_f64().unwrap() * 1000.0 - f64::from(point[1])).abs() < 1e-6,
            "{position} against {point:?}"
        );
    }
    // It was published while the run drove too.
    let completed_at = events
        .iter()
        .find(|(_, e)| e["event"] == "completed")
        .unwrap()
        .0;
    assert!(
        track
            .iter()
            .any(|(t, m)| *t < completed_at && !m["poses"].as_array().unwrap().is_empty()),
        "no track published during the run"
    );
    assert!(
        events
            .iter()
            .any(|(_, e)| e["type"] == "mission" && e["event"] == "started")
    );
    live.stop().await;
}

#[tokio::test]
async fn a_client_offering_only_foxglove_websocket_v1_gets_every_channel() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let live = LiveServer::start("127.0.0.1:0".parse().unwrap(), None, &[], &d.sessions)
        .await
        .unwrap();
    let url = format!("ws://{}/", live.local_addr());
    // As `@foxglove/ws-protocol` and Lichtblick connect: the older name alone.
    let (mut socket, accepted) = connect_offering(&url, "foxglove.websocket.v1")
        .await
        .unwrap();
    assert_eq!(accepted, "foxglove.websocket.v1");
    let channels = advertised(&mut socket, ROBOT_TOPICS.len()).await;
    assert!(
        ROBOT_TOPICS.iter().all(|t| channels.contains_key(*t)),
        "{:?}",
        channels.keys()
    );
    assert_eq!(channels["/emu/pose"].schema_name, "foxglove.PoseInFrame");
    // Subscribed, it receives the robot's poses in the same frames.
    subscribe(&mut socket, &channels, &["/emu/pose"]).await;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    let pose = loop {
        let message = tokio::time::timeout_at(deadline, socket.next())
            .await
            .expect("a pose within 10 s")
            .unwrap()
            .unwrap();
        if let Message::Binary(bytes) = message
            && let Some((0, _, value)) = message_data(&bytes)
        {
            break value;
        }
    };
    assert_eq!(pose["frame_id"], "map");
    // Offering both, a client gets the SDK's name, as before; offering neither, a 400.
    let (_, accepted) = connect_offering(&url, "foxglove.websocket.v1, foxglove.sdk.v1")
        .await
        .unwrap();
    assert_eq!(accepted, "foxglove.sdk.v1");
    match connect_offering(&url, "other.v1").await {
        Err(tungstenite::Error::Http(response)) => assert_eq!(response.status(), 400),
        other => panic!("expected 400, got {other:?}"),
    }
    live.stop().await;
}

#[tokio::test]
async fn the_token_is_checked_at_the_door() {
    let d = TestDaemon::emulated().await;
    let live = LiveServer::start(
        "127.0.0.1:0".parse().unwrap(),
        Some("s3cret".into()),
        &[],
        &d.sessions,
    )
    .await
    .unwrap();
    let addr = live.local_addr();
    for url in [format!("ws://{addr}/"), format!("ws://{addr}/?token=guess")] {
        match connect(&url).await {
            Err(tungstenite::Error::Http(response)) => {
                assert_eq!(response.status(), 401, "{url}");
                let body = String::from_utf8(response.body().clone().unwrap_or_default()).unwrap();
                assert!(body.contains("?token=TOKEN"), "{body}");
            }
            other => panic!("{url}: expected 401, got {other:?}"),
        }
    }
    let mut socket = connect(&format!("ws://{addr}/?token=s3cret"))
        .await
        .unwrap();
    let channels = advertised(&mut socket, ROBOT_TOPICS.len()).await;
    assert!(ROBOT_TOPICS.iter().all(|t| channels.contains_key(*t)));

    // Not HTTP at all: refused with the reason, and the door stays open for others.
    let mut raw = tokio::net::TcpStream::connect(addr).await.unwrap();
    tokio::io::AsyncWriteExt::write_all(&mut raw, b"\x16\x03\x01garbage\r\n\r\n")
        .await
        .unwrap();
    let mut answer = String::new();
    tokio::time::timeout(
        Duration::from_secs(5),
        tokio::io::AsyncReadExt::read_to_string(&mut raw, &mut answer),
    )
    .await
    .unwrap()
    .unwrap();
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    assert!(connect(&format!("ws://{addr}/?token=s3cret")).await.is_ok());
    live.stop().await;
}

#[tokio::test]
async fn unadmitted_connections_do_not_lock_out_a_client_with_the_token() {
    let d = TestDaemon::emulated().await;
    let live = LiveServer::start(
        "127.0.0.1:0".parse().unwrap(),
        Some("s3cret".into()),
        &[],
        &d.sessions,
    )
    .await
    .unwrap();
    let addr = live.local_addr();
    let mut waiting = Vec::new();
    for _ in 0..waylinkd::live::gate::MAX_CLIENTS + 1 {
        let mut raw = tokio::net::TcpStream::connect(addr).await.unwrap();
        tokio::io::AsyncWriteExt::write_all(&mut raw, b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            .await
            .unwrap();
        waiting.push(raw);
    }
    let mut socket = connect(&format!("ws://{addr}/?token=s3cret"))
        .await
        .expect("admitted while unauthenticated heads wait");
    let channels = advertised(&mut socket, ROBOT_TOPICS.len()).await;
    assert!(ROBOT_TOPICS.iter().all(|t| channels.contains_key(*t)));
    drop(waiting);
    live.stop().await;
}
