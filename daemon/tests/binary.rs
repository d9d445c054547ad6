//! The `waylinkd` binary: starts, serves, logs its URL (as text without colours on a pipe, or
//! as JSON lines), and exits 0 on SIGTERM and SIGINT, having stopped a driving robot and
//! stored its run as interrupted.

use std::cell::RefCell;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;

/// What `waylinkd` logged, line by line, and the lines read so far.
struct Log {
    lines: std::sync::mpsc::Receiver<String>,
    read: RefCell<Vec<String>>,
}

impl Log {
    /// The text after `needle` on the first line (from here on) that holds it, up to the next
    /// `/` or space.
    fn after(&self, needle: &str) -> String {
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let line = self
                .lines
                .recv_timeout(left)
                .unwrap_or_else(|_| panic!("waylinkd logged no `{needle}`"));
            let found = line
                .split(needle)
                .nth(1)
                .map(|rest| rest.split(['/', ' ']).next().unwrap_or("").to_string());
            self.read.borrow_mut().push(line);
            if let Some(found) = found {
                return found;
            }
        }
    }

    /// Every line of the log, once the process has closed its standard error.
    fn all(self) -> Vec<String> {
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        let mut lines = self.read.into_inner();
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => lines.push(line),
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return lines,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    panic!("waylinkd's standard error stayed open: {lines:?}")
                }
            }
        }
    }
}

/// Runs waylinkd with `args` and its standard error on a pipe, lets `check` look at it while it
/// runs (given its HTTP address and its log), then sends `signal`, expects a clean exit and
/// returns the log.
fn run_and_signal(signal: i32, args: &[&str], check: impl FnOnce(&str, &Log)) -> Log {
    run_and_signal_in(&common::TempDir::new("binary").0, signal, args, check)
}

/// [`run_and_signal`] with the data directory `dir`, which stays.
fn run_and_signal_in(
    dir: &std::path::Path,
    signal: i32,
    args: &[&str],
    check: impl FnOnce(&str, &Log),
) -> Log {
    let mut child = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .args(["--listen", "127.0.0.1:0", "--data-dir"])
        .arg(dir)
        .args(args)
        .env("RUST_LOG", "info")
        .env_remove("NO_COLOR")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (line_tx, line_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = line_tx.send(line);
        }
    });
    let log = Log {
        lines: line_rx,
        read: RefCell::default(),
    };
    let addr = log.after("open http://");
    check(&addr, &log);
    assert_eq!(unsafe_kill(child.id(), signal), 0);
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "exit status {status}");
            return log;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "waylinkd did not exit after signal {signal}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends `request` to `addr` and reads until the end of the response head.
fn http_head(addr: &str, request: &str) -> String {
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    std::io::Write::write_all(&mut stream, request.as_bytes()).unwrap();
    let mut response = Vec::new();
    let mut byte = [0u8; 1];
    while !response.ends_with(b"\r\n\r\n") {
        match std::io::Read::read(&mut stream, &mut byte) {
            Ok(1) => response.push(byte[0]),
            _ => break,
        }
    }
    if !response.ends_with(b"\r\n\r\n") {
        return String::from_utf8_lossy(&response).into_owned();
    }
    let text = String::from_utf8_lossy(&response).into_owned();
    let length = text
        .lines()
        .find_map(|l| {
            l.to_ascii_lowercase()
                .strip_prefix("content-length: ")
                .map(str::to_string)
        })
        .and_then(|n| n.trim().parse::<usize>().ok())
        .unwrap_or(0);
    let mut body = vec![0u8; length];
    std::io::Read::read_exact(&mut stream, &mut body).unwrap();
    text + &String::from_utf8_lossy(&body)
}

/// Sends `method path` with a JSON `body` (if any) and returns the response.
fn http(addr: &str, method: &str, path: &str, body: Option<&str>) -> String {
    let body = body.unwrap_or("");
    http_head(
        addr,
        &format!(
            "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        ),
    )
}

/// Polls `GET /api/robots/{robot}` until its JSON satisfies `condition`, for at most 20 s.
fn wait_robot(
    addr: &str,
    robot: &str,
    what: &str,
    condition: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    loop {
        let response = http(addr, "GET", &format!("/api/robots/{robot}"), None);
        let body = response.split("\r\n\r\n").nth(1).unwrap_or("");
        if let Ok(status) = serde_json::from_str::<serde_json::Value>(body)
            && condition(&status)
        {
            return status;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "{robot} not {what} within 20 s: {response}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A robot on TCP, hosted here by the robot emulator's library: waylinkd reaches it at
/// `tcp:{addr}` as any networked robot.
struct TcpRobot {
    addr: std::net::SocketAddr,
    runtime: tokio::runtime::Runtime,
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<Box<waylink_robot::link::EmulatedFirmware>>,
}

impl TcpRobot {
    fn start(options: &str) -> Self {
        let runtime = tokio::runtime::Runtime::new().unwrap();
        let (firmware, link) = waylink_robot::options::EmulatorOptions::from_key_values(options)
            .unwrap()
            .boot()
            .unwrap();
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let (addr, task) = runtime.block_on(async {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let (robot, task) = waylink_robot::link::spawn_robot(firmware, link, stopped);
            let addr = listener.local_addr().unwrap();
            tokio::spawn(async move {
                while let Ok((stream, _)) = listener.accept().await {
                    robot.connect(stream).await;
                }
            });
            (addr, task)
        });
        Self {
            addr,
            runtime,
            stop,
            task,
        }
    }

    /// Stops the robot and hands back its firmware, to look at.
    fn finish(self) -> Box<waylink_robot::link::EmulatedFirmware> {
        self.stop.send_replace(true);
        self.runtime.block_on(self.task).unwrap()
    }
}

fn health(addr: &str, _log: &Log) {
    let response = http_head(
        addr,
        &format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"),
    );
    assert!(response.starts_with("HTTP/1.1 200"), "{response}");
    assert!(
        response.contains("\"robots\":1"),
        "one default robot: {response}"
    );
}

fn unsafe_kill(pid: u32, signal: i32) -> i32 {
    Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .map_or(-1, |s| s.code().unwrap_or(-1))
}

#[test]
fn exits_cleanly_on_sigterm() {
    run_and_signal(15, &[], health);
}

#[test]
fn exits_cleanly_on_sigint() {
    run_and_signal(2, &[], health);
}

#[test]
fn a_signal_right_after_ready_is_still_handled() {
    // The signal handlers are installed before the ready line, so even a signal sent the
    // moment it is logged ends the process cleanly rather than by the default action.
    for _ in 0..5 {
        run_and_signal(15, &[], |_, _| {});
        run_and_signal(2, &[], |_, _| {});
    }
}

#[test]
fn text_logs_on_a_pipe_have_no_colours() {
    let lines = run_and_signal(15, &[], health).all();
    assert!(
        lines.iter().any(|line| line.contains("waylinkd ready")),
        "{lines:?}"
    );
    assert!(lines.iter().all(|line| !line.contains('\x1b')), "{lines:?}");
}

#[test]
fn json_logs_are_one_object_a_line() {
    let lines = run_and_signal(15, &["--log-format", "json"], health).all();
    let messages: Vec<String> = lines
        .iter()
        .map(|line| {
            let event: serde_json::Value = serde_json::from_str(line)
                .unwrap_or_else(|error| panic!("not JSON ({error}): {line}"));
            assert!(event["level"].is_string(), "{line}");
            event["fields"]["message"]
                .as_str()
                .unwrap_or_else(|| panic!("no fields.message: {line}"))
                .to_string()
        })
        .collect();
    assert!(
        messages.iter().any(|m| m.starts_with("waylinkd ready")),
        "{messages:?}"
    );
    assert_eq!(messages.last().map(String::as_str), Some("stopped"));
}

#[test]
fn refuses_an_unknown_log_format() {
    let output = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .args(["--log-format", "xml"])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("possible values: text, json"), "{stderr}");
}

#[test]
#[cfg(feature = "foxglove")]
fn serves_foxglove_live_when_asked() {
    run_and_signal(15, &["--foxglove", "127.0.0.1:0"], |addr, log| {
        health(addr, log);
        let foxglove = log.after("open ws://");
        let upgrade = format!(
            "GET / HTTP/1.1\r\nHost: {foxglove}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        );
        let response = http_head(&foxglove, &upgrade);
        assert!(response.starts_with("HTTP/1.1 101"), "{response}");
        assert!(
            response
                .to_ascii_lowercase()
                .contains("sec-websocket-protocol: foxglove.sdk.v1"),
            "{response}"
        );
    });
}

#[test]
fn refuses_a_public_address_without_a_token() {
    let output = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .args(["--listen", "0.0.0.0:0"])
        .env_remove("WAYLINK_TOKEN")
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("needs a bearer token"), "{stderr}");
}

#[test]
fn plans_from_a_file_and_reports_impossible_requests() {
    let example =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/plan-paper.json");
    let output = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .arg("plan")
        .arg(&example)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let planned: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert!(planned["waypoints"].as_array().unwrap().len() > 10);
    let dir = common::TempDir::new("plan");
    std::fs::create_dir_all(&dir.0).unwrap();
    let bad = dir.0.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"arena":{"width":100,"height":100},"start":{"x":50,"y":50},"goal":{"x":60,"y":60}}"#,
    )
    .unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .arg("plan")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!output.status.success());
    assert!(
        String::from_utf8_lossy(&output.stderr)
            .contains("goal (60, 60) is outside the arena or closer than 42 mm")
    );
    let huge = dir.0.join("huge.json");
    std::fs::write(
        &huge,
        r#"{"arena":{"width":1e8,"height":1e8},"start":{"x":100,"y":100},"goal":{"x":99999900,"y":99999900},"samples":1,"spacing":1}"#,
    )
    .unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .arg("plan")
        .arg(&huge)
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1), "an error, not an abort");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("at most 100000 mm"), "{stderr}");
}

#[test]
fn sigterm_during_a_run_stops_the_robot_and_stores_the_run_interrupted() {
    let dir = common::TempDir::new("shutdown");
    // The robot's own failsafe would stop it only after a minute of silence.
    let robot = TcpRobot::start("speed=1,telemetry_hz=50,failsafe_timeout=60000");
    let target = format!("r1=tcp:{}", robot.addr);
    let mut run = String::new();
    let log = run_and_signal_in(&dir.0, 15, &["--robot", &target], |addr, _| {
        wait_robot(addr, "r1", "connected", |s| s["link"] == "connected");
        let mission = common::rectangle().to_string();
        let answer = http(addr, "PUT", "/api/robots/r1/mission", Some(&mission));
        assert!(answer.starts_with("HTTP/1.1 202"), "{answer}");
        wait_robot(addr, "r1", "ready", |s| s["mission"]["state"] == "ready");
        let answer = http(addr, "POST", "/api/robots/r1/start", None);
        assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
        let running = wait_robot(addr, "r1", "running", |s| s["run_id"].is_string());
        run = running["run_id"].as_str().unwrap().to_string();
    })
    .all();
    let firmware = robot.finish();
    assert_eq!(
        firmware.state(),
        waylink_protocol::MissionState::Aborted,
        "the robot was stopped: {log:#?}"
    );
    assert!(
        log.iter()
            .any(|line| line.contains("the robot acknowledged the stop")),
        "{log:#?}"
    );
    let db = rusqlite::Connection::open(dir.0.join("waylink.db")).unwrap();
    let (outcome, report): (String, String) = db
        .query_row(
            "SELECT outcome, report FROM runs WHERE id = ?1",
            [&run],
            |row| Ok((row.get(0)?, row.get(1)?)),
        )
        .unwrap_or_else(|error| panic!("run {run} is stored ({error}): {log:#?}"));
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(outcome, "interrupted");
    assert_eq!(report["reason"], "the ground station shut down");
    let recording = format!("{run}.mcap");
    assert_eq!(report["recording"], recording.as_str());
    assert!(dir.0.join("recordings").join(&recording).is_file());
}
