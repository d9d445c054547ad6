//! The telemetry WebSocket over real loopback TCP: hello, poses at the telemetry rate,
//! per-client decimation with missed counts, events, the origin check, and a client that
//! never reads not holding back the others.

mod common;

use std::time::Duration;

use common::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};

async fn serve(d: &TestDaemon) -> std::net::SocketAddr {
    d.serve()
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(addr: std::net::SocketAddr, query: &str) -> Socket {
    let url = format!("ws://{addr}/api/robots/emu/telemetry{query}");
    tokio_tungstenite::connect_async(url).await.unwrap().0
}

async fn next_json(socket: &mut Socket) -> Value {
    loop {
        let message = tokio::time::timeout(Duration::from_secs(5), socket.next())
            .await
            .expect("no message within 5 s")
            .unwrap()
            .unwrap();
        if let Message::Text(text) = message {
            return serde_json::from_str(&text).unwrap();
        }
    }
}

/// Messages of `kind` received within `window`.
async fn collect(socket: &mut Socket, kind: &str, window: Duration) -> Vec<Value> {
    let end = tokio::time::Instant::now() + window;
    let mut out = Vec::new();
    while let Ok(Some(Ok(message))) = tokio::time::timeout_at(end, socket.next()).await {
        if let Message::Text(text) = message {
            let value: Value = serde_json::from_str(&text).unwrap();
            if value["type"] == kind {
                out.push(value);
            }
        }
    }
    out
}

#[tokio::test]
async fn streams_hello_then_poses_at_the_telemetry_rate() {
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=50")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let mut socket = connect(addr, "").await;
    let hello = next_json(&mut socket).await;
    assert_eq!(hello["type"], "hello");
    assert_eq!(hello["robot"]["name"], "emu");
    let poses = collect(&mut socket, "pose", Duration::from_secs(2)).await;
    assert!(
        (85..=110).contains(&poses.len()),
        "{} poses in 2 s at 50 Hz",
        poses.len()
    );
    assert!(
        poses
            .windows(2)
            .all(|w| w[1]["seq"].as_u64() > w[0]["seq"].as_u64())
    );
    assert_eq!(poses.last().unwrap()["x"], 200.0);
    assert!(
        poses.iter().all(|p| p["missed"] == 0),
        "a reading client misses nothing"
    );
}

#[tokio::test]
async fn decimation_sends_fewer_poses_and_counts_the_rest_as_missed() {
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=50")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let mut socket = connect(addr, "?hz=5").await;
    let poses = collect(&mut socket, "pose", Duration::from_secs(2)).await;
    assert!(
        (8..=12).contains(&poses.len()),
        "{} poses in 2 s at hz=5",
        poses.len()
    );
    let missed: u64 = poses
        .iter()
        .skip(1)
        .map(|p| p["missed"].as_u64().unwrap())
        .sum();
    assert!(missed > 60, "missed {missed}");
    let bad =
        tokio_tungstenite::connect_async(format!("ws://{addr}/api/robots/emu/telemetry?hz=-1"))
            .await;
    assert!(bad.is_err());
}

#[tokio::test]
async fn events_and_stats_reach_viewers() {
    let d = TestDaemon::emulated().await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let mut socket = connect(addr, "?hz=1").await;
    let (code, _) = d.put_json("/api/robots/emu/mission", &rectangle()).await;
    assert_eq!(code, 202);
    let mut seen = Vec::new();
    while !(seen
        .iter()
        .any(|e: &Value| e["type"] == "mission" && e["event"] == "accepted")
        && seen.iter().any(|e| e["type"] == "stats"))
    {
        seen.push(next_json(&mut socket).await);
    }
    let upload = seen
        .iter()
        .find(|e| e["type"] == "upload" && e["state"] == "completed")
        .expect("upload completed event");
    assert_eq!(upload["total"], 5);
}

#[tokio::test]
async fn a_foreign_origin_is_refused() {
    let d = TestDaemon::emulated().await;
    let addr = serve(&d).await;
    let mut request = format!("ws://{addr}/api/robots/emu/telemetry")
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("origin", "http://evil.example".parse().unwrap());
    let error = tokio_tungstenite::connect_async(request).await.unwrap_err();
    assert!(error.to_string().contains("403"), "{error}");
    let mut request = format!("ws://{addr}/api/robots/emu/telemetry")
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("origin", format!("http://{addr}").parse().unwrap());
    assert!(tokio_tungstenite::connect_async(request).await.is_ok());
    let error =
        tokio_tungstenite::connect_async(format!("ws://{addr}/api/robots/nobody/telemetry"))
            .await
            .unwrap_err();
    assert!(error.to_string().contains("404"), "{error}");
}

#[tokio::test]
async fn a_client_that_never_reads_does_not_hold_back_the_others() {
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=200")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let _stalled = connect(addr, "").await;
    let mut readers = Vec::new();
    for _ in 0..9 {
        readers.push(connect(addr, "").await);
    }
    let counts = futures_util::future::join_all(
        readers
            .iter_mut()
            .map(|s| collect(s, "pose", Duration::from_secs(3))),
    )
    .await;
    for poses in &counts {
        assert!(
            poses.len() > 450,
            "a reader got {} poses in 3 s at 200 Hz",
            poses.len()
        );
    }
    let (_, metrics) = d.get("/metrics").await;
    assert!(
        metrics
            .as_str()
            .unwrap()
            .contains("waylink_websocket_clients 10")
    );
    let mut closing = readers.pop().unwrap();
    closing.send(Message::Close(None)).await.unwrap();
}

#[tokio::test]
async fn a_rate_out_of_range_is_refused_with_its_range() {
    let d = TestDaemon::start(&[("emu", "emulator:")], None).await;
    let addr = serve(&d).await;
    for hz in ["1e-300", "5e-324", "0", "-1", "inf", "1e9"] {
        let url = format!("ws://{addr}/api/robots/emu/telemetry?hz={hz}");
        match tokio_tungstenite::connect_async(url).await {
            Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
                assert_eq!(response.status(), 400, "hz={hz}");
                let body =
                    String::from_utf8_lossy(response.body().as_deref().unwrap_or(b"")).into_owned();
                assert!(body.contains("0.01 to 1000"), "hz={hz}: {body}");
            }
            other => panic!("hz={hz}: {:?}", other.map(|_| "upgraded")),
        }
    }
    // The daemon still serves: a valid rate upgrades.
    let _ = connect(addr, "?hz=0.01").await;
}
