//! Helpers for the end-to-end tests: locating and starting the real `waylinkd` and
//! `robot-emulator` binaries as processes (killed when dropped, even when a test fails), a
//! small HTTP client, and waiting on conditions with deadlines; a real MQTT broker
//! ([`broker`]) and the VDA 5050 message checks ([`vda5050`]) for the fleet tests; the
//! firmware on an emulated STM32F4 ([`qemu`]) for the hardware-in-the-loop test.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

pub mod broker;
pub mod qemu;
pub mod vda5050;

/// The target directory this program runs from (`target/<profile>`): tests live in its
/// `deps/`, binaries such as the soak run in it directly.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("own path");
    let dir = exe.parent().expect("a directory").to_path_buf();
    if dir.ends_with("deps") {
        dir.parent().expect("target/<profile>").to_path_buf()
    } else {
        dir
    }
}

/// The variables cargo sets for a test process about its own crate (cargo's reference,
/// "Environment variables Cargo sets for crates"), which a nested build must not inherit.
const TEST_ENV_PREFIXES: [&str; 8] = [
    "CARGO_MANIFEST_",
    "CARGO_PKG_",
    "CARGO_CRATE_NAME",
    "CARGO_BIN_",
    "CARGO_PRIMARY_PACKAGE",
    "CARGO_TARGET_TMPDIR",
    "CARGO_RUSTC_CURRENT_DIR",
    "OUT_DIR",
];

/// Removes from `command`'s environment what cargo set for this test process: it describes
/// this crate, not a build. Left in, it reaches build scripts that watch it (ring's watches
/// CARGO_MANIFEST_DIR), which then rerun and rebuild half the workspace, and the next outer
/// build back again.
pub fn without_test_env(command: &mut Command) {
    for (key, _) in std::env::vars_os() {
        let Some(key) = key.to_str() else { continue };
        if TEST_ENV_PREFIXES
            .iter()
            .any(|prefix| key.starts_with(prefix))
        {
            command.env_remove(key);
        }
    }
}

/// The target directory of this build (the parent of `target/<profile>`).
pub fn target_dir() -> PathBuf {
    profile_dir()
        .parent()
        .expect("target/<profile> has a parent")
        .to_path_buf()
}

/// Says loudly that something a test needs is missing, so the test does not run; a failure
/// in CI (`CI=true`), where scripts/install-test-deps.sh has installed everything.
pub fn missing(message: &str) {
    assert!(std::env::var("CI").as_deref() != Ok("true"), "{message}");
    eprintln!("\n!!!!!!!!!! {message} !!!!!!!!!!\n");
}

/// Path of a workspace binary, brought up to date (same profile) once per process: the e2e
/// crate does not depend on the binaries' crates, so cargo would not rebuild them for it.
pub fn bin(name: &str) -> PathBuf {
    static BUILT: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    BUILT.get_or_init(|| {
        let release = profile_dir().ends_with("release");
        let mut cargo = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        // The same selection as the test build of scripts/test.sh (the workspace with its test
        // targets and every feature, so the same feature unification): a no-op right after
        // it, a rebuild of the binaries after a change when one test crate is run alone.
        cargo.args([
            "build",
            "--quiet",
            "--workspace",
            "--tests",
            "--all-features",
        ]);
        if release {
            cargo.arg("--release");
        }
        without_test_env(&mut cargo);
        let status = cargo.status().expect("cargo build");
        assert!(status.success(), "building the binaries failed");
    });
    profile_dir().join(name)
}

/// A free TCP port on 127.0.0.1.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A temporary directory, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// A new empty directory.
    pub fn new(tag: &str) -> Self {
        let path = std::env::temp_dir().join(format!(
            "waylink-e2e-{tag}-{}-{}",
            std::process::id(),
            rand::random::<u32>()
        ));
        std::fs::create_dir_all(&path).unwrap();
        Self(path)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A child process killed when dropped.
pub struct Process(pub Child);

impl Process {
    /// Kills it now and waits for it.
    pub fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }

    /// Sends a signal (e.g. 15 for SIGTERM).
    pub fn signal(&self, signal: i32) {
        let _ = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(self.0.id().to_string())
            .status();
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The workspace's `target/`, where scripts/install-test-deps.sh puts `test-deps/`.
pub fn repo_target() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../target")
}

/// Polls `condition` every 20 ms until it holds, panicking with `what` after `timeout`.
pub fn wait_until<T>(timeout: Duration, what: &str, mut condition: impl FnMut() -> Option<T>) -> T {
    wait_seeing(timeout, what, || condition().ok_or("nothing"))
}

/// Polls `condition` every 20 ms until it gives `Ok`, panicking with `what` and the last `Err`
/// it gave (what was seen instead) after `timeout`.
pub fn wait_seeing<T, Seen: std::fmt::Display>(
    timeout: Duration,
    what: &str,
    mut condition: impl FnMut() -> Result<T, Seen>,
) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        let seen = match condition() {
            Ok(value) => return value,
            Err(seen) => seen,
        };
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout:?} waiting for {what}; last seen: {seen}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// One HTTP/1.1 request; returns the status and the body as JSON (a JSON string if the body
/// is not JSON).
pub fn http(
    addr: &str,
    method: &str,
    path: &str,
    content_type: Option<&str>,
    body: &[u8],
) -> std::io::Result<(u16, Value)> {
    let mut stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(30)))?;
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    if let Some(ct) = content_type {
        head.push_str(&format!("Content-Type: {ct}\r\n"));
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    let mut response = Vec::new();
    stream.read_to_end(&mut response)?;
    let text = String::from_utf8_lossy(&response);
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let value = serde_json::from_str(body).unwrap_or_else(|_| Value::String(body.to_string()));
    Ok((status, value))
}

/// A running `waylinkd`.
pub struct Daemon {
    /// The process.
    pub process: Process,
    /// `127.0.0.1:PORT`.
    pub addr: String,
    /// Where its standard error goes.
    pub log: PathBuf,
}

/// How a [`Daemon`] starts, past its data directory and robots.
#[derive(Clone, Copy, Debug)]
pub struct DaemonOptions<'a> {
    /// The broker of the VDA 5050 gateway (`--mqtt URL`), if any.
    pub mqtt: Option<&'a str>,
    /// The daemon's `RUST_LOG`.
    pub log_level: &'a str,
    /// How long it may take to answer `/healthz`.
    pub ready_within: Duration,
    /// More arguments.
    pub args: &'a [&'a str],
}

impl Default for DaemonOptions<'_> {
    /// No broker, `info` logs, 30 s to be ready, no more arguments.
    fn default() -> Self {
        Self {
            mqtt: None,
            log_level: "info",
            ready_within: Duration::from_secs(30),
            args: &[],
        }
    }
}

impl Daemon {
    /// Starts `waylinkd` on a free port with `data_dir` and `robots` (`NAME=ADDRESS`) and the
    /// default [`DaemonOptions`], and waits until it answers `/healthz`.
    pub fn start(data_dir: &Path, robots: &[String]) -> Self {
        Self::start_with(data_dir, robots, DaemonOptions::default())
    }

    /// Starts `waylinkd` on a free port with `data_dir`, `robots` (`NAME=ADDRESS`) and
    /// `options`, its standard error appended to `waylinkd-PORT.log` in `data_dir`, and waits
    /// until it answers `/healthz`.
    pub fn start_with(data_dir: &Path, robots: &[String], options: DaemonOptions<'_>) -> Self {
        let port = free_port();
        let mut command = Command::new(bin("waylinkd"));
        command
            .args(["--listen", &format!("127.0.0.1:{port}"), "--data-dir"])
            .arg(data_dir);
        if let Some(broker) = options.mqtt {
            command.args(["--mqtt", broker]);
        }
        for robot in robots {
            command.args(["--robot", robot]);
        }
        command.args(options.args);
        let log = data_dir.join(format!("waylinkd-{port}.log"));
        let stderr = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .unwrap();
        let child = command
            .env("RUST_LOG", options.log_level)
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .unwrap();
        let daemon = Self {
            process: Process(child),
            addr: format!("127.0.0.1:{port}"),
            log,
        };
        wait_until(options.ready_within, "waylinkd to answer /healthz", || {
            daemon
                .get("/healthz")
                .ok()
                .filter(|(s, _)| *s == 200)
                .map(|_| ())
        });
        daemon
    }

    /// The last `lines` lines of its log, for a failure to show what the daemon saw.
    pub fn log_tail(&self, lines: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }

    /// `GET path`.
    pub fn get(&self, path: &str) -> std::io::Result<(u16, Value)> {
        http(&self.addr, "GET", path, None, b"")
    }

    /// `POST path` with no body.
    pub fn post(&self, path: &str) -> (u16, Value) {
        http(&self.addr, "POST", path, None, b"").unwrap()
    }

    /// `PUT path` with a JSON body.
    pub fn put_json(&self, path: &str, body: &Value) -> (u16, Value) {
        http(
            &self.addr,
            "PUT",
            path,
            Some("application/json"),
            body.to_string().as_bytes(),
        )
        .unwrap()
    }

    /// The status of robot `name`.
    pub fn robot(&self, name: &str) -> Value {
        self.get(&format!("/api/robots/{name}"))
            .map(|(_, v)| v)
            .unwrap_or(Value::Null)
    }

    /// Waits until robot `name`'s status satisfies `condition`.
    pub fn wait_robot(
        &self,
        name: &str,
        timeout: Duration,
        what: &str,
        mut condition: impl FnMut(&Value) -> bool,
    ) -> Value {
        wait_seeing(timeout, &format!("{name} {what}"), || {
            let status = self.robot(name);
            if condition(&status) {
                Ok(status)
            } else {
                Err(status)
            }
        })
    }
}

/// A `robot-emulator serve` process.
pub struct Emulator {
    /// The process.
    pub process: Process,
    /// The PTY path, for `--pty`.
    pub pty: Option<String>,
}

impl Emulator {
    /// Starts `robot-emulator serve ARGS…`; with `--pty`, reads the `pty: PATH` line.
    pub fn start(args: &[&str], log: &Path) -> Self {
        let log = std::fs::File::create(log).unwrap();
        let mut child = Command::new(bin("robot-emulator"))
            .arg("serve")
            .args(args)
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let process = Process(child);
        let pty = args.contains(&"--pty").then(|| pty_line(stdout));
        Self { process, pty }
    }
}

/// The pseudo-terminal a robot announces as the first line of its output, `pty: PATH`
/// (`robot-emulator serve --pty`, scripts/qemu-robot.sh).
pub fn pty_line(stdout: std::process::ChildStdout) -> String {
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).unwrap();
    line.trim()
        .strip_prefix("pty: ")
        .unwrap_or_else(|| panic!("the first line was {line:?}, not `pty: PATH`"))
        .to_string()
}

/// The run metrics the robot computes itself (a run report's `robot_metrics`), with the names
/// `robot-emulator sim --json` gives them.
pub const ROBOT_METRICS: [&str; 4] = [
    "avg_cross_track_error_mm",
    "max_cross_track_error_mm",
    "avg_velocity_error_mm_s",
    "avg_measured_velocity_error_mm_s",
];

/// The paper's closed rectangle as a mission body.
pub fn rectangle() -> Value {
    serde_json::json!({ "waypoints": [
        {"x": 200, "y": 200}, {"x": 600, "y": 200}, {"x": 600, "y": 500}, {"x": 200, "y": 500}, {"x": 200, "y": 200}
    ]})
}

/// A WebSocket client of a robot's telemetry.
pub type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Opens `/api/robots/{robot}/telemetry{query}` on `addr`.
pub async fn telemetry(addr: &str, robot: &str, query: &str) -> Socket {
    let url = format!("ws://{addr}/api/robots/{robot}/telemetry{query}");
    tokio_tungstenite::connect_async(url)
        .await
        .expect("WebSocket connect")
        .0
}

/// Reads messages until one satisfies `pred`, within `timeout`; returns it.
pub async fn next_matching(
    socket: &mut Socket,
    timeout: Duration,
    what: &str,
    mut pred: impl FnMut(&Value) -> bool,
) -> Value {
    use futures_util::StreamExt;
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let message = tokio::time::timeout_at(deadline, socket.next())
            .await
            .unwrap_or_else(|_| panic!("no {what} within {timeout:?}"))
            .expect("WebSocket closed")
            .expect("WebSocket error");
        if let tokio_tungstenite::tungstenite::Message::Text(text) = message {
            let value: Value = serde_json::from_str(&text).expect("JSON message");
            if pred(&value) {
                return value;
            }
        }
    }
}

/// Resident and peak memory of a process, MiB, from `/proc`.
pub fn memory_mib(pid: u32) -> (f64, f64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
            / 1024.0
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// `robot-emulator sim --path PATH --json` with extra arguments.
pub fn sim_json(args: &[&str]) -> Value {
    let output = Command::new(bin("robot-emulator"))
        .arg("sim")
        .args(args)
        .arg("--json")
        .output()
        .expect("robot-emulator sim");
    assert!(
        output.status.success(),
        "sim failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("sim JSON")
}

/// A serial link the test controls like udev's /dev/serial/by-id: a stable symlink that can
/// be pointed at a new pseudo-terminal.
pub struct StableLink {
    /// The symlink path the daemon opens.
    pub path: PathBuf,
}

impl StableLink {
    /// A symlink `name` in `dir` pointing at `target`.
    pub fn new(dir: &Path, name: &str, target: &str) -> Self {
        let link = Self {
            path: dir.join(name),
        };
        link.point_to(target);
        link
    }

    /// Atomically re-points the symlink at `target`.
    pub fn point_to(&self, target: &str) {
        let tmp = self.path.with_extension("new");
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(target, &tmp).unwrap();
        std::fs::rename(&tmp, &self.path).unwrap();
    }
}
