//! `waylinkd`, the Waylink ground-station daemon: links to the robots, one session per robot,
//! and the HTTP/WebSocket API. With no arguments it runs one emulated robot named `emu` and
//! serves on 127.0.0.1:8080.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use tokio::sync::watch;
use waylink_robot::signal::shutdown_signal;
use waylinkd::api::{AppState, router};
use waylinkd::config::{FileConfig, Overrides, Settings, TOKEN_ENV};
use waylinkd::session::core::SessionConfig;
use waylinkd::session::task::spawn_session;
use waylinkd::store::Store;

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
    /// Silence after which a robot's link counts as lost, ms [default: 3000].
    #[arg(long, value_name = "MS")]
    link_timeout: Option<u32>,
    /// Also serve the robots live to Foxglove on this WebSocket address (e.g. 127.0.0.1:8765;
    /// needs the `foxglove` feature; off by default).
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<std::net::SocketAddr>,
    /// Resolve the settings as a start would, print what would run and exit: 0 if they are
    /// valid. Opens no database, binds no port and starts no robot.
    #[arg(long)]
    check_config: bool,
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
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    if let Some(Commands::Plan { request }) = &cli.command {
        return match plan_command(request) {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(error) => {
                eprintln!("error: {error:#}");
                std::process::ExitCode::FAILURE
            }
        };
    }
    if cli.check_config {
        return check_config(cli);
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

#[cfg(feature = "foxglove")]
async fn start_live(
    address: Option<std::net::SocketAddr>,
    token: Option<&str>,
    sessions: &[waylinkd::session::task::SessionHandle],
    store: &Arc<Store>,
) -> Result<Option<waylinkd::live::LiveServer>> {
    let Some(address) = address else {
        return Ok(None);
    };
    let live =
        waylinkd::live::LiveServer::start(address, token.map(Arc::from), sessions, store.clone())
            .await?;
    let url = match token {
        Some(_) => format!("ws://{}/?token=TOKEN", live.local_addr()),
        None => format!("ws://{}", live.local_addr()),
    };
    tracing::info!("Foxglove live server ready: open {url} in Foxglove");
    Ok(Some(live))
}

/// The settings a start with these flags runs with: the flags over the file over the defaults,
/// the token from the environment last.
fn resolve_settings(cli: Cli) -> Result<Settings> {
    let file = match &cli.config {
        Some(path) => FileConfig::load(path).map_err(anyhow::Error::msg)?,
        None => FileConfig::default(),
    };
    let flags = Overrides {
        listen: cli.listen,
        data_dir: cli.data_dir,
        token: cli.token,
        link_timeout_ms: cli.link_timeout,
        foxglove: cli.foxglove,
        robots: cli.robots,
    };
    let settings =
        Settings::resolve(file, flags, std::env::var(TOKEN_ENV).ok()).map_err(anyhow::Error::msg);
    match &cli.config {
        Some(path) => settings.with_context(|| format!("settings from {}", path.display())),
        None => settings,
    }
}

/// `--check-config`: prints what a start would run (never the token itself), or why it would
/// not start.
fn check_config(cli: Cli) -> std::process::ExitCode {
    let config = cli.config.clone();
    let settings = match resolve_settings(cli) {
        Ok(settings) => settings,
        Err(error) => {
            eprintln!("error: {error:#}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match &config {
        Some(path) => println!("config file: {}", path.display()),
        None => println!("config file: none"),
    }
    println!("listen: {}", settings.listen);
    println!("data dir: {}", settings.data_dir.display());
    println!(
        "token: {}",
        if settings.token.is_some() {
            "set"
        } else {
            "not set"
        }
    );
    println!("link timeout: {} ms", settings.link_timeout_ms);
    match settings.foxglove {
        Some(address) => println!("foxglove: {address}"),
        None => println!("foxglove: off"),
    }
    for (name, address) in &settings.robots {
        println!("robot {name}: {address}");
    }
    println!("settings are valid");
    std::process::ExitCode::SUCCESS
}

async fn run(cli: Cli) -> Result<()> {
    let settings = resolve_settings(cli)?;
    let shutdown = shutdown_signal().context("cannot listen for signals")?;
    let store = Arc::new(Store::open(&settings.data_dir).with_context(|| {
        format!(
            "cannot open the data directory {}",
            settings.data_dir.display()
        )
    })?);
    tracing::info!(database = %store.path().display(), runs = store.run_count(), "run history open");
    let (stop_tx, stop_rx) = watch::channel(false);
    let config = SessionConfig {
        link_timeout_ms: settings.link_timeout_ms,
        ..SessionConfig::default()
    };
    let mut sessions = Vec::new();
    let mut tasks = Vec::new();
    for (name, address) in &settings.robots {
        let (session, task) = spawn_session(name, address, config, store.clone(), stop_rx.clone())
            .map_err(anyhow::Error::msg)?;
        tracing::info!(robot = %name, %address, "robot");
        sessions.push(session);
        tasks.push(task);
    }
    let listener = tokio::net::TcpListener::bind(settings.listen)
        .await
        .with_context(|| format!("cannot listen on {}", settings.listen))?;
    let local = listener.local_addr()?;
    tracing::info!("waylinkd ready: open http://{local}/ (API under http://{local}/api/robots)");
    #[cfg(feature = "foxglove")]
    let live = start_live(
        settings.foxglove,
        settings.token.as_deref(),
        &sessions,
        &store,
    )
    .await?;
    let app = router(AppState::new(sessions, store, settings.token));
    let mut stop_for_server = stop_rx.clone();
    let server = axum::serve(listener, app).with_graceful_shutdown(async move {
        let _ = stop_for_server.changed().await;
    });
    tokio::spawn(async move {
        shutdown.await;
        tracing::info!("shutting down");
        stop_tx.send_replace(true);
    });
    server.await.context("HTTP server failed")?;
    #[cfg(feature = "foxglove")]
    if let Some(live) = live {
        live.stop().await;
    }
    for task in tasks {
        let _ = tokio::time::timeout(Duration::from_secs(2), task).await;
    }
    tracing::info!("stopped");
    Ok(())
}
