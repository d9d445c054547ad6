//! Slow and idle clients over real loopback sockets, against `server::run`: the connection
//! limit answers new connections `503` without touching the open ones, and a client that never
//! finishes its request head (or its body) is closed after the timeouts.

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use common::*;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tokio::time::{Instant, timeout};
use waylinkd::config::Settings;
use waylinkd::server::{self, ServerError};

struct Server {
    addr: SocketAddr,
    stop: oneshot::Sender<()>,
    task: JoinHandle<Result<(), ServerError>>,
    _dir: TempDir,
}

async fn start(change: impl FnOnce(&mut Settings)) -> Server {
    start_with_token(None, change).await
}

/// As [`start`], the API protected by `token` when one is given.
async fn start_with_token(token: Option<&str>, change: impl FnOnce(&mut Settings)) -> Server {
    let dir = TempDir::new("connections");
    let mut settings = settings(&[("emu", "emulator:")], &dir.0, token);
    change(&mut settings);
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(server::run(listener, settings, async move {
        let _ = stopped.await;
    }));
    Server {
        addr,
        stop,
        task,
        _dir: dir,
    }
}

impl Server {
    async fn shutdown(self) {
        self.stop.send(()).unwrap();
        timeout(Duration::from_secs(10), self.task)
            .await
            .expect("server stopped within 10 s")
            .unwrap()
            .unwrap();
    }
}

/// Reads one answer: the status and the body (by its content-length).
async fn answer(stream: &mut TcpStream) -> (u16, String) {
    let read = async {
        let mut buf = Vec::new();
        let mut byte = [0u8; 1];
        while !buf.ends_with(b"\r\n\r\n") {
            assert_eq!(stream.read(&mut byte).await.unwrap(), 1, "{buf:?}");
            buf.push(byte[0]);
        }
        let head = String::from_utf8(buf).unwrap();
        let status = head[9..12].parse().unwrap();
        let length: usize = head
            .lines()
            .find_map(|line| {
                let (name, value) = line.split_once(':')?;
                name.eq_ignore_ascii_case("content-length")
                    .then(|| value.trim().parse().unwrap())
            })
            .unwrap();
        let mut body = vec![0u8; length];
        stream.read_exact(&mut body).await.unwrap();
        (status, String::from_utf8(body).unwrap())
    };
    timeout(Duration::from_secs(5), read)
        .await
        .expect("an answer within 5 s")
}

async fn get(stream: &mut TcpStream, addr: SocketAddr, path: &str) -> (u16, String) {
    let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n");
    stream.write_all(request.as_bytes()).await.unwrap();
    answer(stream).await
}

/// Waits for the server to close `stream`; returns how long that took.
async fn closed(stream: &mut TcpStream) -> Duration {
    let begun = Instant::now();
    let mut rest = Vec::new();
    let _ = timeout(Duration::from_secs(5), stream.read_to_end(&mut rest))
        .await
        .expect("closed within 5 s");
    begun.elapsed()
}

#[tokio::test]
async fn past_the_limit_new_connections_get_503_and_the_open_ones_keep_working() {
    let server = start(|s| {
        s.max_connections = 3;
        s.header_timeout_ms = 30_000;
    })
    .await;
    let addr = server.addr;
    let mut first = TcpStream::connect(addr).await.unwrap();
    assert_eq!(get(&mut first, addr, "/healthz").await.0, 200);
    let _idle = [
        TcpStream::connect(addr).await.unwrap(),
        TcpStream::connect(addr).await.unwrap(),
    ];
    let mut over = TcpStream::connect(addr).await.unwrap();
    let (status, body) = get(&mut over, addr, "/healthz").await;
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("too many connections: 3 at most"), "{body}");
    closed(&mut over).await;
    // The open connection is untouched: the robot's session and health answer on it.
    let (status, body) = get(&mut first, addr, "/api/robots/emu").await;
    assert_eq!(status, 200, "{body}");
    assert!(body.contains("\"name\":\"emu\""), "{body}");
    assert_eq!(get(&mut first, addr, "/healthz").await.0, 200);
    server.shutdown().await;
}

/// Connections refused at once, more than the 32 refusals that are given time to read.
const FLOOD: usize = 96;

#[tokio::test]
async fn every_connection_past_the_limit_gets_its_503_when_many_come_at_once() {
    let server = start(|s| {
        s.max_connections = 1;
        s.header_timeout_ms = 30_000;
    })
    .await;
    let addr = server.addr;
    let mut first = TcpStream::connect(addr).await.unwrap();
    assert_eq!(get(&mut first, addr, "/healthz").await.0, 200);
    // Every refused connection is opened before any reads its answer, so that the first
    // refusals still hold their place in the refusal pool when the later ones come.
    let mut refused = Vec::new();
    for _ in 0..FLOOD {
        refused.push(TcpStream::connect(addr).await.unwrap());
    }
    for (i, stream) in refused.iter_mut().enumerate() {
        let mut answer = Vec::new();
        let _ = timeout(Duration::from_secs(5), stream.read_to_end(&mut answer))
            .await
            .expect("closed within 5 s");
        let answer = String::from_utf8_lossy(&answer);
        assert!(
            answer.starts_with("HTTP/1.1 503")
                && answer.contains("too many connections: 1 at most"),
            "connection {i} of {FLOOD}: {answer:?}"
        );
    }
    assert_eq!(get(&mut first, addr, "/healthz").await.0, 200);
    server.shutdown().await;
}

#[tokio::test]
async fn idle_half_open_and_stalled_connections_are_closed_after_the_timeouts() {
    let server = start(|s| {
        s.max_connections = 2;
        s.header_timeout_ms = 300;
        s.idle_timeout_ms = 400;
    })
    .await;
    let addr = server.addr;
    // One connection sends nothing, the other half a request head; together they hold every
    // slot until the header timeout closes them.
    let mut silent = TcpStream::connect(addr).await.unwrap();
    let mut half = TcpStream::connect(addr).await.unwrap();
    half.write_all(format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\n").as_bytes())
        .await
        .unwrap();
    assert!(closed(&mut silent).await >= Duration::from_millis(250));
    closed(&mut half).await;
    // Their slots are free again: health answers on a new connection.
    let mut fresh = TcpStream::connect(addr).await.unwrap();
    let request = format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    fresh.write_all(request.as_bytes()).await.unwrap();
    assert_eq!(answer(&mut fresh).await.0, 200);
    closed(&mut fresh).await;
    // A body that never comes: closed after the idle timeout.
    let mut stalled = TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST /api/plan HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{{"
    );
    stalled.write_all(head.as_bytes()).await.unwrap();
    assert!(closed(&mut stalled).await >= Duration::from_millis(300));
    server.shutdown().await;
}

/// Writes the head `head`, then a byte of its body every 100 ms until the server closes the
/// connection (or 10 s have passed); the task ends when the connection does.
fn trickle(stream: TcpStream, head: String) -> (tokio::net::tcp::OwnedReadHalf, JoinHandle<()>) {
    let (read, mut write) = stream.into_split();
    let task = tokio::spawn(async move {
        if write.write_all(head.as_bytes()).await.is_err() {
            return;
        }
        for _ in 0..100 {
            if write.write_all(b" ").await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    (read, task)
}

/// Reads an answer's status line from `read` and then everything up to the close, within 5 s.
async fn status_then_close(read: &mut tokio::net::tcp::OwnedReadHalf) -> (u16, String) {
    let mut all = Vec::new();
    timeout(Duration::from_secs(5), read.read_to_end(&mut all))
        .await
        .expect("answered and closed within 5 s")
        .unwrap();
    let text = String::from_utf8_lossy(&all).into_owned();
    let status = text.get(9..12).and_then(|s| s.parse().ok()).unwrap_or(0);
    (status, text)
}

#[tokio::test]
async fn a_body_that_trickles_in_is_answered_408_at_its_deadline() {
    let server = start(|s| {
        s.header_timeout_ms = 30_000;
        s.idle_timeout_ms = 400;
        s.body_timeout_ms = 600;
    })
    .await;
    let addr = server.addr;
    // A byte every 100 ms: the idle timer never fires, the body's deadline does.
    let stream = TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "PUT /api/robots/emu/mission HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n"
    );
    let begun = Instant::now();
    let (mut read, writer) = trickle(stream, head);
    let (status, text) = status_then_close(&mut read).await;
    assert_eq!(status, 408, "{text}");
    assert!(text.contains("body_timeout_ms"), "{text}");
    assert!(
        begun.elapsed() >= Duration::from_millis(500),
        "{:?}",
        begun.elapsed()
    );
    writer.abort();
    // Nothing was stored or sent: the robot still has no mission.
    let mut fresh = TcpStream::connect(addr).await.unwrap();
    let (code, body) = get(&mut fresh, addr, "/api/robots/emu").await;
    assert_eq!(code, 200);
    let robot: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert!(robot["mission"]["upload"].is_null(), "{robot}");
    server.shutdown().await;
}

#[tokio::test]
async fn routes_that_never_read_a_body_do_not_wait_for_one_that_trickles_in() {
    let server = start_with_token(Some("secret"), |s| {
        s.header_timeout_ms = 30_000;
        s.idle_timeout_ms = 400;
        s.body_timeout_ms = 5_000;
    })
    .await;
    let addr = server.addr;
    // A static page and an API route refused for its token: both answer without reading the
    // body, and the connection closes at once rather than at the body's deadline.
    for (path, expected) in [("/", 200), ("/api/robots", 401)] {
        let stream = TcpStream::connect(addr).await.unwrap();
        let head = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 100000\r\n\r\n");
        let begun = Instant::now();
        let (mut read, writer) = trickle(stream, head);
        let (status, text) = status_then_close(&mut read).await;
        assert_eq!(status, expected, "{path}: {}", &text[..text.len().min(300)]);
        assert!(
            begun.elapsed() < Duration::from_secs(3),
            "{path}: closed after {:?}",
            begun.elapsed()
        );
        writer.abort();
    }
    server.shutdown().await;
}
