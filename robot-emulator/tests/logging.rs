//! The binary's log on a pipe: plain text without colour codes, or JSON objects one a line.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the child when the test ends, even on failure.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Serves on TCP with `args` added and returns what it logged up to the `robot running` line.
fn log_until_running(args: &[&str]) -> Vec<String> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_robot-emulator"))
        .args(["serve", "--tcp", "127.0.0.1:0"])
        .args(args)
        .env("RUST_LOG", "info")
        .env_remove("NO_COLOR")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let _guard = Killed(child);
    let (line_tx, line_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = line_tx.send(line);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut lines = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = line_rx
            .recv_timeout(left)
            .unwrap_or_else(|_| panic!("no `robot running` line: {lines:?}"));
        let running = line.contains("robot running");
        lines.push(line);
        if running {
            return lines;
        }
    }
}

#[test]
fn text_logs_on_a_pipe_have_no_colours() {
    let lines = log_until_running(&[]);
    assert!(lines.iter().all(|line| !line.contains('\x1b')), "{lines:?}");
}

#[test]
fn json_logs_are_one_object_a_line() {
    let lines = log_until_running(&["--log-format", "json"]);
    let events: Vec<serde_json::Value> = lines
        .iter()
        .map(|line| {
            serde_json::from_str(line).unwrap_or_else(|error| panic!("not JSON ({error}): {line}"))
        })
        .collect();
    for (line, event) in lines.iter().zip(&events) {
        assert!(event["level"].is_string(), "{line}");
        assert!(event["fields"]["message"].is_string(), "{line}");
    }
    let listening = events
        .iter()
        .find(|event| event["fields"]["message"] == "listening")
        .unwrap_or_else(|| panic!("no `listening` event: {lines:?}"));
    assert!(
        listening["fields"]["addr"]
            .as_str()
            .is_some_and(|addr| addr.starts_with("127.0.0.1:")),
        "{listening}"
    );
}
