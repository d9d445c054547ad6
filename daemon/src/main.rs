//! `waylinkd`, the Waylink ground-station daemon: links to the robots, one session per robot,
//! and the HTTP/WebSocket API. With no arguments it runs one emulated robot named `emu` and
//! serves on 127.0.0.1:8080.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use waylink_host::logging::{self, LogFormat};
use waylink_host::signal::shutdown_signal;
use waylinkd::config::{FileConfig, MQTT_PASSWORD_ENV, Overrides, Settings, TOKEN_ENV};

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
    /// (repeatable). Without any, one emulated robot `emu` is started (in a build with the `emulator` feature, the default).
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
    /// Farthest a robot may stand from a mission's first waypoint for `start`, mm
    /// [default: the controller's d_T].
    #[arg(long, value_name = "MM")]
    start_distance: Option<f32>,
    /// Also serve the robots live to Foxglove on this WebSocket address (e.g. 127.0.0.1:8765;
    /// needs the `foxglove` feature; off by default).
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<std::net::SocketAddr>,
    /// Largest size of the run history database, MiB (1 to 1048576; no limit by default).
    /// Past it writes fail as on a full disk: finished runs are kept in memory and retried.
    #[arg(long, value_name = "MIB")]
    database_max_mib: Option<u64>,
    /// Connect every robot to this MQTT broker as a VDA 5050 vehicle: mqtt://HOST[:PORT] or
    /// mqtts://HOST[:PORT] (TLS). Off by default. The password comes from the config file or
    /// WAYLINK_MQTT_PASSWORD (there is no flag for it: a flag shows in `ps`).
    #[arg(long, value_name = "URL")]
    mqtt: Option<String>,
    /// MQTT user name.
    #[arg(long, value_name = "NAME")]
    mqtt_username: Option<String>,
    /// CA certificates (PEM) that verify an mqtts:// broker [default: the system's].
    #[arg(long, value_name = "FILE")]
    mqtt_ca: Option<PathBuf>,
    /// VDA 5050 manufacturer of the topics and headers [default: waylink]; the serial number
    /// is the robot's name unless [vda5050.serial_numbers] says otherwise.
    #[arg(long, value_name = "NAME")]
    vda5050_manufacturer: Option<String>,
    /// VDA 5050 map id of the robots' positions [default: arena].
    #[arg(long, value_name = "ID")]
    vda5050_map_id: Option<String>,
    /// VDA 5050 visualization messages per second, 0.1 to 50 [default: 10].
    #[arg(long, value_name = "HZ")]
    vda5050_visualization_hz: Option<f64>,
    /// VDA 5050 protocol version of every message published, 2.0.0 or 2.1.0 [default: 2.1.0].
    #[arg(long, value_name = "VERSION")]
    vda5050_version: Option<String>,
    /// Log to standard error as text (coloured only on a terminal) or as one JSON object a
    /// line, for journald and log shippers. RUST_LOG filters the events (info when unset).
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
    /// Resolve and check the settings as a start would (robot addresses and parameters, replay
    /// files, certificates, allowed hosts, names), print what would run and exit: 0 if they
    /// are valid. Opens no database, binds no port and starts no robot.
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

/// The settings a start with these flags runs with: the flags over the file over the defaults,
/// the token from the environment last.
fn resolve_settings(cli: Cli) -> Result<Settings> {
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
        start_distance_mm: cli.start_distance,
        database_max_mib: cli.database_max_mib,
        allowed_hosts: cli.allowed_hosts,
        robots: cli.robots,
        mqtt: cli.mqtt,
        mqtt_username: cli.mqtt_username,
        mqtt_password: std::env::var(MQTT_PASSWORD_ENV).ok(),
        mqtt_ca: cli.mqtt_ca,
        vda5050_manufacturer: cli.vda5050_manufacturer,
        vda5050_map_id: cli.vda5050_map_id,
        vda5050_visualization_hz: cli.vda5050_visualization_hz,
        vda5050_version: cli.vda5050_version,
    };
    let settings =
        Settings::resolve(file, flags, std::env::var(TOKEN_ENV).ok()).map_err(anyhow::Error::from);
    match &cli.config {
        Some(path) => settings.with_context(|| format!("settings from {}", path.display())),
        None => settings,
    }
}

/// `--check-config`: prints what a start would run (never the token itself), or why it would
/// not start.
fn check_config(cli: Cli) -> std::process::ExitCode {
    let config = cli.config.clone();
    let checked = resolve_settings(cli).and_then(|settings| {
        waylinkd::preflight::check(&settings)?;
        Ok(settings)
    });
    let settings = match checked {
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
    match &settings.fleet {
        Some(fleet) => {
            let login = match &fleet.credentials {
                Some((user, password)) if password.is_empty() => {
                    format!("user {user}, no password")
                }
                Some((user, _)) => format!("user {user}, password set"),
                None => "anonymous".into(),
            };
            println!("mqtt: {} ({login})", fleet.url);
            println!(
                "vda5050: version {}, manufacturer {}, map {}, visualization {} Hz",
                fleet.version, fleet.manufacturer, fleet.map_id, fleet.visualization_hz
            );
        }
        None => println!("mqtt: off"),
    }
    for (name, address) in &settings.robots {
        match settings
            .fleet
            .as_ref()
            .and_then(|f| f.serial_numbers.get(name))
        {
            Some(serial) => println!("robot {name}: {address} (VDA 5050 serial number {serial})"),
            None => println!("robot {name}: {address}"),
        }
    }
    if settings.robots.is_empty() {
        println!("robots: none");
    }
    println!("settings are valid");
    std::process::ExitCode::SUCCESS
}

async fn run(cli: Cli) -> Result<()> {
    let settings = resolve_settings(cli)?;
    if settings.robots.is_empty() {
        tracing::warn!("no robots configured: add one with --robot NAME=ADDRESS or [robots]");
    }
    let shutdown = shutdown_signal().context("cannot listen for signals")?;
    let listener = tokio::net::TcpListener::bind(settings.listen)
        .await
        .with_context(|| format!("cannot listen on {}", settings.listen))?;
    waylinkd::server::run(listener, settings, shutdown).await?;
    Ok(())
}
