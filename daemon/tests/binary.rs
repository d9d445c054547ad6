//! The `waylinkd` binary: starts, serves, logs its URL, and exits 0 on SIGTERM and SIGINT.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;

fn run_and_signal(signal: i32) {
    let dir = common::TempDir::new("binary");
    let mut child = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .args(["--listen", "127.0.0.1:0", "--data-dir"])
        .arg(&dir.0)
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (url_tx, url_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(rest) = line.split("open http://").nth(1) {
                let _ = url_tx.send(rest.split('/').next().unwrap_or("").to_string());
            }
        }
    });
    let addr = url_rx
        .recv_timeout(Duration::from_secs(20))
        .expect("waylinkd logged no URL");
    let mut stream = std::net::TcpStream::connect(&addr).unwrap();
    std::io::Write::write_all(
        &mut stream,
        format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .unwrap();
    let mut response = String::new();
    std::io::Read::read_to_string(&mut stream, &mut response).unwrap();
    assert!(response.starts_with("HTTP/1.1 200"), "{response}");
    assert!(
        response.contains("\"robots\":1"),
        "one default robot: {response}"
    );
    assert_eq!(unsafe_kill(child.id(), signal), 0);
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "exit status {status}");
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "waylinkd did not exit after signal {signal}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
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
    run_and_signal(15);
}

#[test]
fn exits_cleanly_on_sigint() {
    run_and_signal(2);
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
}
