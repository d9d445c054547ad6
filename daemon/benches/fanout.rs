//! Daemon load, measured on a separate `waylinkd` process over loopback:
//! 1. `fanout`: one emulated robot at 200 Hz telemetry fanned out to 100 WebSocket clients:
//!    daemon CPU time per second and per pose sent (and the kernel's share of it),
//!    fan-out latency (daemon receive → client receive) p50/p99, and the same daemon's CPU
//!    with no client (what the emulated robot itself costs);
//!    `floor`: the same clients fed by the least a sender can do, one `write` per pose and
//!    client ([`floor_writer`]), to tell the socket writes from the daemon's own work;
//! 2. `robots`: 50 emulated robots at 50 Hz in one daemon: CPU time per second and peak memory;
//! 3. `foxglove`, with `--features foxglove`: the same robot to 10 Foxglove clients of the live
//!    server, subscribed to pose, transform and metrics: daemon CPU and latency.
//!
//! `cargo bench -p waylinkd --bench fanout [--features foxglove] -- [SCENARIO…] [OPTIONS]`
//!
//! With no scenario named all of them run. Options of `fanout` (and `floor`): `--clients N` (100),
//! `--seconds S` (10), `--format json|cbor` (json), `--runs N` (1; the daemon is started anew
//! for each run), `--perf FILE` (records the daemon with `perf record -e cpu-clock
//! --call-graph dwarf` over the measured window into FILE). `WAYLINKD_BIN` runs another
//! `waylinkd` binary than the one this bench was built with (for an A/B comparison).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use futures_util::StreamExt;
use serde::Deserialize;
use tokio_tungstenite::tungstenite::Message;

struct Daemon {
    child: Child,
    addr: String,
    dir: PathBuf,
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
    let dir = std::env::temp_dir().join(format!("waylinkd-bench-{}-{port}", std::process::id()));
    let binary = std::env::var_os("WAYLINKD_BIN").map_or_else(
        || PathBuf::from(env!("CARGO_BIN_EXE_waylinkd")),
        PathBuf::from,
    );
    let mut command = Command::new(binary);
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
    let (user, system) = cpu_split(pid);
    user + system
}

/// User and system CPU time of a process, s.
fn cpu_split(pid: u32) -> (f64, f64) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap()
        .split_whitespace()
        .collect();
    let seconds = |field: &str| field.parse::<f64>().unwrap() / 100.0;
    (seconds(fields[11]), seconds(fields[12]))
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

/// The machine's load average over the last minute.
fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

fn now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_micros() as u64
}

/// What a client reads of each message: its type and, for a pose, when the daemon received it,
/// how many poses this client skipped and its sequence number.
#[derive(Deserialize)]
struct Fields {
    #[serde(rename = "type")]
    kind: String,
    received_at_us: Option<u64>,
    missed: Option<u64>,
    seq: Option<u64>,
}

/// The encoding the clients ask for.
#[derive(Clone, Copy, PartialEq)]
enum Format {
    Json,
    Cbor,
}

fn decode(message: &Message) -> Option<Fields> {
    match message {
        Message::Text(text) => serde_json::from_str(text).ok(),
        Message::Binary(bytes) => ciborium::from_reader(&bytes[..]).ok(),
        _ => None,
    }
}

/// `perf record` of a process until dropped.
struct Profile(Child);

impl Profile {
    fn start(pid: u32, file: &std::path::Path) -> Self {
        let child = Command::new("perf")
            .args([
                "record",
                "-e",
                "cpu-clock",
                "-F",
                "999",
                "--call-graph",
                "dwarf",
            ])
            .arg("-o")
            .arg(file)
            .args(["-p", &pid.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("perf is installed");
        Self(child)
    }
}

impl Drop for Profile {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-INT", &self.0.id().to_string()])
            .status();
        let _ = self.0.wait();
    }
}

struct FanoutOptions {
    clients: usize,
    seconds: u64,
    format: Format,
    perf: Option<PathBuf>,
}

/// WebSocket clients that read from the moment they connect (so no pose waits in a socket
/// buffer for the others to connect) and count what arrives once all are connected.
struct Clients {
    tasks: Vec<tokio::task::JoinHandle<Received>>,
    start: tokio::sync::watch::Sender<Option<tokio::time::Instant>>,
}

/// What the clients received in the window: latencies (µs), the poses they were told they
/// missed, the first and last sequence numbers seen.
#[derive(Default)]
struct Received {
    latencies: Vec<u64>,
    missed: u64,
    seqs: Option<(u64, u64)>,
    /// Bytes of the pose messages' payloads.
    bytes: u64,
}

impl Received {
    fn add(&mut self, other: Self) {
        self.latencies.extend(other.latencies);
        self.missed += other.missed;
        self.bytes += other.bytes;
        self.seqs = match (self.seqs, other.seqs) {
            (Some((a, b)), Some((c, d))) => Some((a.min(c), b.max(d))),
            (a, b) => a.or(b),
        };
    }

    /// Poses the sender wrote in the window: every pose published then, to every client,
    /// less those the clients were told they missed (so a client that reads behind the
    /// sender does not make the sender look dearer per pose).
    fn sent(&self, clients: usize) -> f64 {
        let published = self.seqs.map_or(0, |(first, last)| last - first + 1);
        (published * clients as u64).saturating_sub(self.missed) as f64
    }

    /// Latency percentile, ms.
    fn percentile(&self, p: f64) -> f64 {
        self.latencies[((self.latencies.len() - 1) as f64 * p) as usize] as f64 / 1000.0
    }
}

impl Clients {
    async fn connect(url: &str, clients: usize, seconds: u64) -> Self {
        let (start, start_rx) = tokio::sync::watch::channel(None::<tokio::time::Instant>);
        let mut tasks = Vec::new();
        for _ in 0..clients {
            let (mut socket, _) = tokio_tungstenite::connect_async(url).await.unwrap();
            let start = start_rx.clone();
            tasks.push(tokio::spawn(async move {
                let mut received = Received::default();
                loop {
                    let window = *start.borrow();
                    let next = match window {
                        Some(at) => {
                            let end = at + Duration::from_secs(seconds);
                            match tokio::time::timeout_at(end, socket.next()).await {
                                Ok(next) => next,
                                Err(_) => break,
                            }
                        }
                        None => socket.next().await,
                    };
                    let Some(Ok(message)) = next else { break };
                    if let Some(fields) = decode(&message)
                        && fields.kind == "pose"
                        && window.is_some_and(|at| at <= tokio::time::Instant::now())
                    {
                        let sent_at = fields.received_at_us.unwrap();
                        received.latencies.push(now_us().saturating_sub(sent_at));
                        received.missed += fields.missed.unwrap();
                        received.bytes += message.len() as u64;
                        let seq = fields.seq.unwrap();
                        let (first, _) = received.seqs.unwrap_or((seq, seq));
                        received.seqs = Some((first, seq));
                    }
                }
                received
            }));
        }
        Self { tasks, start }
    }

    /// Opens the window and waits for its end.
    async fn run(self) -> Received {
        let _ = self.start.send(Some(tokio::time::Instant::now()));
        let mut received = Received::default();
        for task in self.tasks {
            received.add(task.await.unwrap());
        }
        received.latencies.sort_unstable();
        received
    }
}

async fn fanout(options: &FanoutOptions) {
    let FanoutOptions {
        clients, seconds, ..
    } = *options;
    let daemon = start(&["emu=emulator:telemetry_hz=200".to_string()], &[]).await;
    let pid = daemon.child.id();
    let idle_before = cpu_seconds(pid);
    tokio::time::sleep(Duration::from_secs(seconds)).await;
    let idle = cpu_seconds(pid) - idle_before;
    let query = match options.format {
        Format::Json => "",
        Format::Cbor => "?format=cbor",
    };
    let url = format!("ws://{}/api/robots/emu/telemetry{query}", daemon.addr);
    let clients_set = Clients::connect(&url, clients, seconds).await;
    let load = load_average();
    let (user_before, system_before) = cpu_split(pid);
    let profile = options
        .perf
        .as_deref()
        .map(|file| Profile::start(pid, file));
    let received = clients_set.run().await;
    let (user, system) = cpu_split(pid);
    drop(profile);
    let cpu = user - user_before + system - system_before;
    let kernel = (system - system_before) / cpu * 100.0;
    let format = match options.format {
        Format::Json => "JSON",
        Format::Cbor => "CBOR",
    };
    let per_s = |seconds_of_cpu: f64| seconds_of_cpu * 1000.0 / seconds as f64;
    if clients == 0 {
        println!(
            "1 robot at 200 Hz, no client, {seconds} s: daemon CPU {:.0} ms per s (load {load:.1})",
            per_s(idle)
        );
        return;
    }
    let delivered = received.latencies.len() as f64;
    let sent = received.sent(clients);
    println!(
        "1 robot at 200 Hz → {clients} WebSocket clients ({format}), {seconds} s: {:.0} poses/s per client read ({} skipped), \
         {:.0} bytes each, daemon CPU {:.0} ms per s ({kernel:.0} % in the kernel; {:.0} with no client; {:.1} µs per pose sent, \
         {:.1} µs above idle), fan-out latency p50 {:.2} ms, p99 {:.2} ms, peak RSS {:.1} MiB (load {load:.1})",
        delivered / clients as f64 / seconds as f64,
        received.missed,
        received.bytes as f64 / delivered,
        per_s(cpu),
        per_s(idle),
        cpu * 1e6 / sent,
        (cpu - idle) * 1e6 / sent,
        received.percentile(0.5),
        received.percentile(0.99),
        peak_rss_mib(pid)
    );
}

/// The floor of the fan-out on this machine: a process of its own (this bench, started
/// again with `--floor-writer`) that sends a pose message of the daemon's size at 200 Hz to
/// every client with one blocking `write` per message and client, the frame encoded once,
/// with no async runtime and no WebSocket library on the sending side.
async fn floor(clients: usize, seconds: u64) {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--floor-writer", &clients.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut port = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut port,
    )
    .unwrap();
    let url = format!("ws://127.0.0.1:{}/", port.trim());
    let clients_set = Clients::connect(&url, clients, seconds).await;
    let pid = child.id();
    let load = load_average();
    let (user_before, system_before) = cpu_split(pid);
    let received = clients_set.run().await;
    let (user, system) = cpu_split(pid);
    let cpu = user - user_before + system - system_before;
    let kernel = (system - system_before) / cpu * 100.0;
    let _ = child.kill();
    let _ = child.wait();
    let delivered = received.latencies.len() as f64;
    let sent = received.sent(clients);
    println!(
        "floor: one write per pose and client, 200 Hz → {clients} clients, {seconds} s: {:.0} poses/s per client read, \
         writer CPU {:.0} ms per s ({kernel:.0} % in the kernel; {:.1} µs per pose sent), latency p50 {:.2} ms, p99 {:.2} ms (load {load:.1})",
        delivered / clients as f64 / seconds as f64,
        cpu * 1000.0 / seconds as f64,
        cpu * 1e6 / sent,
        received.percentile(0.5),
        received.percentile(0.99),
    );
}

/// The writer of [`floor`]: accepts `clients` WebSocket clients, prints its port first.
fn floor_writer(clients: usize) {
    use std::io::Write;
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    println!("{}", listener.local_addr().unwrap().port());
    let mut sockets: Vec<std::net::TcpStream> = (0..clients)
        .map(|_| {
            let (stream, _) = listener.accept().unwrap();
            tokio_tungstenite::tungstenite::accept(stream)
                .unwrap()
                .into_inner()
        })
        .collect();
    let period = Duration::from_millis(5);
    let mut next = Instant::now();
    for seq in 1u64.. {
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        let payload = format!(
            "{{\"type\":\"pose\",\"missed\":0,\"seq\":{seq},\"t_ms\":{},\"x\":123.456,\"y\":-78.901,\
             \"theta\":1.23456,\"v_cmd\":40.0,\"omega_cmd\":-0.1234,\"v_meas\":39.871,\"omega_meas\":-0.1201,\
             \"target\":3,\"cross_track_error_mm\":0.125,\"received_at_us\":{}}}",
            seq * 5,
            now_us()
        );
        // A final text frame from the server: unmasked, 16-bit length.
        let mut frame = vec![0x81, 126];
        frame.extend_from_slice(&(payload.len() as u16).to_be_bytes());
        frame.extend_from_slice(payload.as_bytes());
        for socket in &mut sockets {
            if socket.write_all(&frame).is_err() {
                return;
            }
        }
    }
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

/// The scenarios named on the command line (all if none) and the options of `fanout`.
fn parse_args() -> (Vec<String>, FanoutOptions, usize) {
    let mut scenarios = Vec::new();
    let mut options = FanoutOptions {
        clients: 100,
        seconds: 10,
        format: Format::Json,
        perf: None,
    };
    let mut runs = 1;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = |name: &str| {
            args.next()
                .unwrap_or_else(|| panic!("{name} needs a value"))
        };
        match arg.as_str() {
            // Passed by `cargo bench` to every bench binary.
            "--bench" => {}
            "--clients" => options.clients = value("--clients").parse().expect("--clients N"),
            "--seconds" => options.seconds = value("--seconds").parse().expect("--seconds S"),
            "--runs" => runs = value("--runs").parse().expect("--runs N"),
            "--perf" => options.perf = Some(PathBuf::from(value("--perf"))),
            "--format" => {
                options.format = match value("--format").as_str() {
                    "json" => Format::Json,
                    "cbor" => Format::Cbor,
                    other => panic!("--format {other}: give json or cbor"),
                }
            }
            "fanout" | "floor" | "robots" | "foxglove" => scenarios.push(arg),
            other => {
                panic!("unknown argument {other}: give fanout, floor, robots, foxglove or options")
            }
        }
    }
    if scenarios.is_empty() {
        scenarios = ["fanout", "floor", "robots", "foxglove"]
            .map(String::from)
            .to_vec();
    }
    (scenarios, options, runs)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let [_, flag, clients] = &args[..]
        && flag == "--floor-writer"
    {
        floor_writer(clients.parse().unwrap());
        return;
    }
    tokio::runtime::Runtime::new().unwrap().block_on(run());
}

async fn run() {
    let (scenarios, options, runs) = parse_args();
    for scenario in &scenarios {
        for _ in 0..runs {
            match scenario.as_str() {
                "fanout" => fanout(&options).await,
                "floor" => floor(options.clients, options.seconds).await,
                "robots" => many_robots(50, 10).await,
                #[cfg(feature = "foxglove")]
                "foxglove" => foxglove_fanout(10, 10).await,
                _ => {}
            }
        }
    }
}
