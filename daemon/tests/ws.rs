//! The telemetry WebSocket over real loopback TCP: hello, poses at the telemetry rate,
//! per-client decimation with missed counts, events, the origin check, a client that never
//! reads not holding back the others, a slow client told what it missed, CBOR with the
//! fields of JSON, the shared pose bytes, pings both ways (a client that answers none is
//! disconnected), and the robot's fan-out restarting.

mod common;

use std::sync::atomic::Ordering;
use std::time::Duration;

use common::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};

async fn serve(d: &TestDaemon) -> std::net::SocketAddr {
    d.serve()
}

type Socket = WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(addr: std::net::SocketAddr, query: &str) -> Socket {
    let url = format!("ws://{addr}/api/robots/emu/telemetry{query}");
    tokio_tungstenite::connect_async(url).await.unwrap().0
}

async fn next_json<S>(socket: &mut WebSocketStream<S>) -> Value
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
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

/// The next pose of a CBOR client, decoded to the same JSON value model.
async fn next_cbor(socket: &mut Socket) -> Value {
    loop {
        let message = tokio::time::timeout(Duration::from_secs(5), socket.next())
            .await
            .expect("no message within 5 s")
            .unwrap()
            .unwrap();
        match message {
            Message::Binary(bytes) => return ciborium::from_reader(&bytes[..]).unwrap(),
            Message::Text(text) => panic!("a CBOR client got a text message: {text}"),
            _ => {}
        }
    }
}

/// Poses read until the `count`th, by sequence number.
async fn poses_by_seq(
    socket: &mut Socket,
    cbor: bool,
    count: usize,
) -> std::collections::BTreeMap<u64, Value> {
    let mut poses = std::collections::BTreeMap::new();
    while poses.len() < count {
        let value = if cbor {
            next_cbor(socket).await
        } else {
            next_json(socket).await
        };
        if value["type"] == "pose" {
            poses.insert(value["seq"].as_u64().unwrap(), value);
        }
    }
    poses
}

#[tokio::test]
async fn cbor_clients_get_the_same_fields_as_json_clients() {
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=200")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let mut json = connect(addr, "?format=json").await;
    let mut cbor = connect(addr, "?format=cbor").await;
    let mut cbor_too = connect(addr, "?format=cbor").await;
    let hello = next_cbor(&mut cbor).await;
    assert_eq!(hello["type"], "hello");
    assert_eq!(hello["robot"]["name"], "emu");
    assert_eq!(next_json(&mut json).await["type"], "hello");
    let (from_json, from_cbor, _) = tokio::join!(
        poses_by_seq(&mut json, false, 100),
        poses_by_seq(&mut cbor, true, 100),
        poses_by_seq(&mut cbor_too, true, 100),
    );
    let common: Vec<u64> = from_json
        .keys()
        .filter(|seq| from_cbor.contains_key(seq))
        .copied()
        .collect();
    assert!(common.len() > 50, "{} poses in common", common.len());
    for seq in common {
        let (j, c) = (&from_json[&seq], &from_cbor[&seq]);
        assert_eq!(j.as_object().unwrap().len(), 14, "{j}");
        // `missed` is this client's own; every other field is the sample's.
        let without_missed = |v: &Value| {
            let mut v = v.clone();
            v.as_object_mut().unwrap().remove("missed");
            v
        };
        assert_eq!(without_missed(c), without_missed(j), "seq {seq}");
    }
}

#[tokio::test]
async fn clients_that_keep_up_get_the_same_bytes_for_a_pose() {
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=200")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let mut sockets = Vec::new();
    for _ in 0..3 {
        sockets.push(connect(addr, "").await);
    }
    let texts = futures_util::future::join_all(sockets.iter_mut().map(|socket| async move {
        let mut texts = std::collections::BTreeMap::new();
        while texts.len() < 100 {
            let message = tokio::time::timeout(Duration::from_secs(5), socket.next())
                .await
                .expect("no message within 5 s")
                .unwrap()
                .unwrap();
            if let Message::Text(text) = message
                && text.starts_with("{\"type\":\"pose\",\"missed\":0,")
            {
                let value: Value = serde_json::from_str(&text).unwrap();
                texts.insert(value["seq"].as_u64().unwrap(), text.to_string());
            }
        }
        texts
    }))
    .await;
    let mut compared = 0;
    for (seq, text) in &texts[0] {
        for other in &texts[1..] {
            if let Some(same) = other.get(seq) {
                assert_eq!(same, text, "seq {seq}");
                compared += 1;
            }
        }
    }
    assert!(compared > 100, "{compared} poses compared");
}

/// A telemetry client of `d` through an in-memory pipe that holds `capacity` bytes each way,
/// so the daemon's writes to it stall as soon as it stops reading (a socket's send buffer is
/// megabytes here).
async fn connect_through_pipe(
    d: &TestDaemon,
    capacity: usize,
) -> WebSocketStream<tokio::io::DuplexStream> {
    let (client, server) = tokio::io::duplex(capacity);
    let service = hyper_util::service::TowerToHyperService::new(d.router.clone());
    tokio::spawn(
        hyper::server::conn::http1::Builder::new()
            .serve_connection(hyper_util::rt::TokioIo::new(server), service)
            .with_upgrades(),
    );
    let url = format!("ws://{}/api/robots/emu/telemetry", d.addr);
    tokio_tungstenite::client_async(url, client)
        .await
        .unwrap()
        .0
}

#[tokio::test]
async fn a_client_that_stops_reading_is_told_how_many_poses_it_missed() {
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=200")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let mut slow = connect_through_pipe(&d, 2048).await;
    let mut reader = connect(addr, "").await;
    let mut previous = None;
    let mut skipped = 0;
    for _ in 0..3 {
        // The slow client reads nothing while the reader sees 100 poses go by…
        let seen = collect_poses(&mut reader, 100).await;
        let target = seen.last().unwrap()["seq"].as_u64().unwrap();
        // …then it reads up to where the reader was: each pose says how many it skipped.
        loop {
            let pose = next_json(&mut slow).await;
            if pose["type"] != "pose" {
                continue;
            }
            let seq = pose["seq"].as_u64().unwrap();
            let missed = pose["missed"].as_u64().unwrap();
            if let Some(previous) = previous {
                assert_eq!(missed, seq - previous - 1, "seq {seq} after {previous}");
            }
            previous = Some(seq);
            skipped += missed;
            if seq >= target {
                break;
            }
        }
    }
    // 300 poses went by; the pipe holds a few.
    assert!(skipped > 200, "skipped {skipped}");
    // The reader missed none.
    let poses = collect_poses(&mut reader, 10).await;
    assert!(poses.iter().all(|p| p["missed"] == 0));
}

/// The next `count` poses.
async fn collect_poses<S>(socket: &mut WebSocketStream<S>, count: usize) -> Vec<Value>
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    let mut poses = Vec::new();
    while poses.len() < count {
        let value = next_json(socket).await;
        if value["type"] == "pose" {
            poses.push(value);
        }
    }
    poses
}

#[tokio::test]
async fn a_ping_is_answered_and_the_fan_out_restarts_after_the_last_client_left() {
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=200")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    for round in 0..2 {
        let mut socket = connect(addr, "").await;
        assert_eq!(
            collect_poses(&mut socket, 5).await.len(),
            5,
            "round {round}"
        );
        socket
            .send(Message::Ping(b"are you there".to_vec().into()))
            .await
            .unwrap();
        let pong = loop {
            let message = tokio::time::timeout(Duration::from_secs(5), socket.next())
                .await
                .expect("no pong within 5 s")
                .unwrap()
                .unwrap();
            if let Message::Pong(payload) = message {
                break payload;
            }
        };
        assert_eq!(&pong[..], b"are you there");
        socket.send(Message::Close(None)).await.unwrap();
        // Wait until the daemon has let the client go, checking at every status update.
        let mut updates = d.session("emu").status_watch();
        tokio::time::timeout(Duration::from_secs(5), async {
            while d.state.ws_clients.load(Ordering::Relaxed) != 0 {
                updates.changed().await.unwrap();
            }
        })
        .await
        .expect("the daemon let the client go within 5 s");
    }
}

#[tokio::test]
async fn an_unknown_format_is_refused_with_the_formats() {
    let d = TestDaemon::start(&[("emu", "emulator:")], None).await;
    let addr = serve(&d).await;
    for format in ["xml", "CBOR", ""] {
        let url = format!("ws://{addr}/api/robots/emu/telemetry?format={format}");
        match tokio_tungstenite::connect_async(url).await {
            Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
                assert_eq!(response.status(), 400, "format={format}");
                let body =
                    String::from_utf8_lossy(response.body().as_deref().unwrap_or(b"")).into_owned();
                assert!(
                    body.contains("give json or cbor"),
                    "format={format}: {body}"
                );
            }
            other => panic!("format={format}: {:?}", other.map(|_| "upgraded")),
        }
    }
}

#[tokio::test(start_paused = true)]
async fn a_client_that_answers_no_ping_is_disconnected_and_one_that_reads_stays() {
    use waylinkd::api::ws::{PING_PERIOD, SILENCE_LIMIT};
    let d = TestDaemon::start(&[("emu", "emulator:telemetry_hz=50")], None).await;
    d.connected("emu").await;
    let addr = serve(&d).await;
    let begun = tokio::time::Instant::now();
    // Never read: its pings are never answered.
    let _deaf = connect(addr, "").await;
    // Reads everything; reading answers the pings.
    let mut reader = connect(addr, "").await;
    let pings = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let counted = pings.clone();
    let reading = tokio::spawn(async move {
        while let Some(Ok(message)) = reader.next().await {
            if matches!(message, Message::Ping(_)) {
                counted.fetch_add(1, Ordering::Relaxed);
            }
        }
    });
    let clients = || d.state.ws_clients.load(Ordering::Relaxed);
    while clients() == 2 {
        assert!(
            begun.elapsed() < SILENCE_LIMIT + 2 * PING_PERIOD,
            "the deaf client is still connected after {:?}",
            begun.elapsed()
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(
        begun.elapsed() >= SILENCE_LIMIT,
        "disconnected after only {:?}",
        begun.elapsed()
    );
    // The reader stays for several silence limits more.
    tokio::time::sleep(3 * SILENCE_LIMIT).await;
    assert_eq!(clients(), 1, "the reading client was disconnected");
    assert!(!reading.is_finished());
    let pinged = pings.load(Ordering::Relaxed);
    assert!(pinged >= 10, "the reader saw {pinged} pings");
    reading.abort();
}
