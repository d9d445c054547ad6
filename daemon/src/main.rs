//! `waylinkd`, the Waylink ground-station daemon: links to the robots, one session per robot,
//! and the HTTP/WebSocket API. With no arguments it runs one emulated robot named `emu` and
//! serves on 127.0.0.1:8080.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use waylink_robot::logging::{self, LogFormat};
use waylink_robot::signal::shutdown_signal;
use waylinkd::config::{FileConfig, Overrides, Settings, TOKEN_ENV};

#[derive(Parser)]
#[command(
    name = "waylinkd",
    version,
    about = "Waylink ground station: uploads waypoint missions to robots and streams their pose"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Commands>,
    /// HTTP listen address [default: 127.0.0.1:8080].
    #[arg(long, value_name = "ADDR")]
    listen: Option<std::net::SocketAddr>,
    /// A robot, NAME=ADDRESS with ADDRESS serial:PATH[:BAUD], tcp:HOST:PORT, emulator:[options]
    /// or replay:FILE.mcap[:speed=K]
    /// (repeatable). Without any, one emulated robot `emu` is started.
    #[arg(long = "robot", value_name = "NAME=ADDRESS")]
    robots: Vec<String>,
    /// Settings file (TOML); flags override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where run reports and missions are kept [default: $XDG_DATA_HOME/waylink].
    #[arg(long, value_name = "DIR")]
    data_dir: Option<PathBuf>,
    /// Bearer token required on every API request (also from WAYLINK_TOKEN).
    #[arg(long)]
    token: Option<String>,
    /// Another name (NAME or NAME:PORT) the daemon answers to, besides localhost, 127.0.0.1 and
    /// [::1] (or the listen address) (repeatable; also `allowed_hosts` in the config file).
    #[arg(long = "allowed-host", value_name = "NAME")]
    allowed_hosts: Vec<String>,
    /// Silence after which a robot's link counts as lost, ms [default: 3000].
    #[arg(long, value_name = "MS")]
    link_timeout: Option<u32>,
    /// Also serve the robots live to Foxglove on this WebSocket address (e.g. 127.0.0.1:8765;
    /// needs the `foxglove` feature; off by default).
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<std::net::SocketAddr>,
    /// Log to standard error as text (coloured only on a terminal) or as one JSON object a
    /// line, for journald and log shippers. RUST_LOG filters the events (info when unset).
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
}

#[derive(clap::Subcommand)]
enum Commands {
    /// Plan a path around obstacles (the JSON of POST /api/plan) and print the answer.
    Plan {
        /// The request: a JSON file, or - for standard input.
        request: PathBuf,
    },
}

fn plan_command(request: &std::path::Path) -> Result<()> {
    let text = if request.as_os_str() == "-" {
        std::io::read_to_string(std::io::stdin()).context("cannot read standard input")?
    } else {
        std::fs::read_to_string(request)
            .with_context(|| format!("cannot read {}", request.display()))?
    };
    let request: waylinkd::plan::PlanRequest =
        serde_json::from_str(&text).context("malformed plan request")?;
    let planned = waylinkd::plan::plan(&request)?;
    println!("{}", serde_json::to_string(&planned)?);
    Ok(())
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    if let Err(error) = logging::init(cli.log_format) {
        eprintln!("error: {error}");
        return std::process::ExitCode::FAILURE;
    }
    if let Some(Commands::Plan { request }) = &cli.command {
        return match plan_command(request) {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(error) => {
                eprintln!("error: {error:#}");
                std::process::ExitCode::FAILURE
            }
        };
    }
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(runtime) => runtime,
        Err(error) => {
            eprintln!("error: cannot start the runtime: {error}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(cli)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

async fn run(cli: Cli) -> Result<()> {
    let file = match &cli.config {
        Some(path) => FileConfig::load(path)?,
        None => FileConfig::default(),
    };
    let flags = Overrides {
        listen: cli.listen,
        data_dir: cli.data_dir,
        token: cli.token,
        link_timeout_ms: cli.link_timeout,
        foxglove: cli.foxglove,
        allowed_hosts: cli.allowed_hosts,
        robots: cli.robots,
    };
    let settings = Settings::resolve(file, flags, std::env::var(TOKEN_ENV).ok())?;
    let shutdown = shutdown_signal().context("cannot listen for signals")?;
    let listener = tokio::net::TcpListener::bind(settings.listen)
        .await
        .with_context(|| format!("cannot listen on {}", settings.listen))?;
    waylinkd::server::run(listener, settings, shutdown).await?;
    Ok(())
}
