//! Daemon load, measured on a separate `waylinkd` process over loopback:
//! 1. one emulated robot at 200 Hz telemetry fanned out to 100 WebSocket clients: daemon CPU
//!    time per second and fan-out latency (daemon receive → client receive) p50/p99;
//! 2. 50 emulated robots at 50 Hz in one daemon: CPU time per second and peak memory;
//! 3. with `--features foxglove`: the same robot to 10 Foxglove clients of the live server,
//!    subscribed to pose, transform and metrics: daemon CPU and latency (receive → client).
//!
//! `cargo bench -p waylinkd --bench fanout [--features foxglove]`

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use futures_util::StreamExt;
use tokio_tungstenite::tungstenite::Message;

struct Daemon {
    child: Child,
    addr: String,
    dir: std::path::PathBuf,
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

async fn start(robots: &[String], args: &[&str]) -> Daemon {
    let port = free_port();
    let dir = std::env::temp_dir().join(format!("waylinkd-bench-{}", std::process::id()));
    let mut command = Command::new(env!("CARGO_BIN_EXE_waylinkd"));
    command
        .args(["--listen", &format!("127.0.0.1:{port}"), "--data-dir"])
        .arg(&dir);
    for robot in robots {
        command.args(["--robot", robot]);
    }
    command.args(args);
    let child = command
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let daemon = Daemon {
        child,
        addr: format!("127.0.0.1:{port}"),
        dir,
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(
            Instant::now() < deadline,
            "daemon did not connect its robots"
        );
        if let Ok(body) = http_get(&daemon.addr, "/api/robots").await
            && body.matches("\"link\":\"connected\"").count() == robots.len()
        {
            return daemon;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn http_get(addr: &str, path: &str) -> std::io::Result<String> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut stream = tokio::net::TcpStream::connect(addr).await?;
    stream
        .write_all(
            format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
        )
        .await?;
    let mut response = String::new();
    stream.read_to_string(&mut response).await?;
    Ok(response)
}

/// User plus system CPU time of a process, s.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap()
        .split_whitespace()
        .collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    ticks / 100.0
}

/// Peak resident memory of a process, MiB.
fn peak_rss_mib(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace()
        .nth(1)
        .unwrap()
        .parse::<f64>()
        .unwrap()
        / 1024.0
}

fn now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_micros() as u64
}

async fn fanout(clients: usize, seconds: u64) {
    let daemon = start(&["emu=emulator:telemetry_hz=200".to_string()], &[]).await;
    let url = format!("ws://{}/api/robots/emu/telemetry", daemon.addr);
    let mut tasks = Vec::new();
    let (start_tx, _) = tokio::sync::broadcast::channel::<()>(1);
    for _ in 0..clients {
        let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
        let mut go = start_tx.subscribe();
        tasks.push(tokio::spawn(async move {
            let _ = go.recv().await;
            let end = tokio::time::Instant::now() + Duration::from_secs(seconds);
            let mut latencies = Vec::new();
            while let Ok(Some(Ok(message))) = tokio::time::timeout_at(end, socket.next()).await {
                if let Message::Text(text) = message {
                    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                    if v["type"] == "pose" {
                        latencies
                            .push(now_us().saturating_sub(v["received_at_us"].as_u64().unwrap()));
                    }
                }
            }
            latencies
        }));
    }
    let pid = daemon.child.id();
    let cpu_before = cpu_seconds(pid);
    let _ = start_tx.send(());
    let mut all = Vec::new();
    for task in tasks {
        all.extend(task.await.unwrap());
    }
    let cpu = cpu_seconds(pid) - cpu_before;
    all.sort_unstable();
    let pct = |p: f64| all[((all.len() - 1) as f64 * p) as usize] as f64 / 1000.0;
    println!(
        "1 robot at 200 Hz → {clients} WebSocket clients, {seconds} s: {:.0} poses/s per client, daemon CPU {:.0} ms per s, \
         fan-out latency p50 {:.2} ms, p99 {:.2} ms, peak RSS {:.1} MiB",
        all.len() as f64 / clients as f64 / seconds as f64,
        cpu * 1000.0 / seconds as f64,
        pct(0.5),
        pct(0.99),
        peak_rss_mib(pid)
    );
}

async fn many_robots(robots: usize, seconds: u64) {
    let names: Vec<String> = (0..robots)
        .map(|i| format!("r{i}=emulator:telemetry_hz=50"))
        .collect();
    let daemon = start(&names, &[]).await;
    let pid = daemon.child.id();
    let before = cpu_seconds(pid);
    tokio::time::sleep(Duration::from_secs(seconds)).await;
    let cpu = cpu_seconds(pid) - before;
    let body = http_get(&daemon.addr, "/api/robots").await.unwrap();
    let connected = body.matches("\"link\":\"connected\"").count();
    println!(
        "{robots} emulated robots at 50 Hz, {seconds} s: {connected}/{robots} connected, daemon CPU {:.0} ms per s \
         (emulators included), peak RSS {:.1} MiB",
        cpu * 1000.0 / seconds as f64,
        peak_rss_mib(pid)
    );
}

#[cfg(feature = "foxglove")]
#[path = "../tests/common/foxglove.rs"]
mod foxglove_client;

#[cfg(feature = "foxglove")]
async fn foxglove_fanout(clients: usize, seconds: u64) {
    use foxglove_client::{advertised, connect, message_data, subscribe};
    let port = free_port();
    let address = format!("127.0.0.1:{port}");
    let daemon = start(
        &["emu=emulator:telemetry_hz=200".to_string()],
        &["--foxglove", &address],
    )
    .await;
    let pid = daemon.child.id();
    let idle_before = cpu_seconds(pid);
    tokio::time::sleep(Duration::from_secs(seconds)).await;
    let idle = cpu_seconds(pid) - idle_before;
    let topics = ["/emu/pose", "/emu/tf", "/emu/metrics"];
    let (start_tx, _) = tokio::sync::broadcast::channel::<()>(1);
    let mut tasks = Vec::new();
    for _ in 0..clients {
        let mut socket = connect(&format!("ws://{address}/")).await.unwrap();
        let channels = advertised(&mut socket, 6).await;
        subscribe(&mut socket, &channels, &topics).await;
        let mut go = start_tx.subscribe();
        tasks.push(tokio::spawn(async move {
            let _ = go.recv().await;
            let end = tokio::time::Instant::now() + Duration::from_secs(seconds);
            let mut latencies = Vec::new();
            let mut messages = 0usize;
            while let Ok(Some(Ok(message))) = tokio::time::timeout_at(end, socket.next()).await {
                if let Message::Binary(bytes) = message
                    && let Some((subscription, log_time, _)) = message_data(&bytes)
                {
                    messages += 1;
                    if subscription == 0 {
                        latencies.push((now_us() * 1000).saturating_sub(log_time) / 1000);
                    }
                }
            }
            (messages, latencies)
        }));
    }
    let cpu_before = cpu_seconds(pid);
    let _ = start_tx.send(());
    let mut all = Vec::new();
    let mut messages = 0;
    for task in tasks {
        let (count, latencies) = task.await.unwrap();
        messages += count;
        all.extend(latencies);
    }
    let cpu = cpu_seconds(pid) - cpu_before;
    all.sort_unstable();
    let pct = |p: f64| all[((all.len() - 1) as f64 * p) as usize] as f64 / 1000.0;
    println!(
        "1 robot at 200 Hz → {clients} Foxglove clients (pose, tf, metrics), {seconds} s: {:.0} poses/s and {:.0} messages/s per client, \
         daemon CPU {:.0} ms per s ({:.0} with no client), latency (daemon receive → client receive) p50 {:.2} ms, p99 {:.2} ms, peak RSS {:.1} MiB",
        all.len() as f64 / clients as f64 / seconds as f64,
        messages as f64 / clients as f64 / seconds as f64,
        cpu * 1000.0 / seconds as f64,
        idle * 1000.0 / seconds as f64,
        pct(0.5),
        pct(0.99),
        peak_rss_mib(pid)
    );
}

#[tokio::main]
async fn main() {
    fanout(100, 10).await;
    many_robots(50, 10).await;
    #[cfg(feature = "foxglove")]
    foxglove_fanout(10, 10).await;
}
