//! The daemon assembled: the store, one session per robot, the API and (feature `foxglove`)
//! the live Foxglove server. [`run`] serves it on a listener until a shutdown future
//! resolves; `main.rs` and the tests both start it this way, and tests that call the router
//! directly use [`Daemon`].

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::access::HostRules;
use crate::api::{AppState, router};
use crate::config::Settings;
use crate::connections::Limits;
use crate::session::core::SessionConfig;
use crate::session::task::{SessionError, SessionHandle, spawn_session};
use crate::store::{Store, StoreError};

/// Longest wait at shutdown for the sessions to finish: to stop their driving robots
/// ([`crate::session::task::STOP_ACK_WAIT`]) and hand the store what they hold
/// ([`crate::session::outbox::DRAIN_LIMIT`]).
const SESSION_STOP: Duration = Duration::from_secs(5);
/// Longest wait at shutdown for the store to write what was queued.
const STORE_DRAIN: Duration = Duration::from_secs(5);

/// Why the daemon could not start or serve.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The data directory could not be opened.
    #[error("cannot open the data directory {}: {source}", dir.display())]
    Store {
        /// The directory.
        dir: PathBuf,
        /// Cause.
        source: StoreError,
    },
    /// A robot's session could not be set up.
    #[error("robot `{name}`: {cause}")]
    Session {
        /// Robot name.
        name: String,
        /// Cause (part of the message, not a separate source, so that it is said once).
        cause: SessionError,
    },
    /// The MQTT broker settings do not hold (TLS certificates).
    #[error(transparent)]
    Broker(#[from] crate::fleet::mqtt::BrokerError),
    /// The live Foxglove server could not start.
    #[cfg(feature = "foxglove")]
    #[error(transparent)]
    Live(#[from] crate::live::LiveError),
    /// The HTTP server failed.
    #[error("HTTP server failed: {0}")]
    Serve(std::io::Error),
}

/// A running daemon without its HTTP listener.
pub struct Daemon {
    state: AppState,
    tasks: Vec<JoinHandle<()>>,
    stop: Arc<watch::Sender<bool>>,
    #[cfg(feature = "foxglove")]
    live: Option<crate::live::LiveServer>,
}

impl Daemon {
    /// Opens the store and starts every robot's session (and the live Foxglove server if
    /// `settings` ask for it).
    pub async fn start(settings: &Settings) -> Result<Self, ServerError> {
        let preflight = crate::preflight::check(settings)?;
        let (dir, limit) = (settings.data_dir.clone(), settings.database_max_bytes);
        let opened = tokio::task::spawn_blocking(move || Store::open(&dir, limit))
            .await
            .unwrap_or_else(|error| {
                Err(StoreError::Io {
                    what: "opening the store failed",
                    source: std::io::Error::other(error),
                })
            });
        let store = opened.map_err(|source| ServerError::Store {
            dir: settings.data_dir.clone(),
            source,
        })?;
        match store.run_count().await {
            Ok(runs) => tracing::info!(runs, "run history open"),
            Err(error) => tracing::error!(%error, "run history open, but unreadable"),
        }
        let (stop, stop_rx) = watch::channel(false);
        let config = SessionConfig {
            link_timeout_ms: settings.link_timeout_ms,
            start_distance_mm: settings.start_distance_mm,
            ..SessionConfig::default()
        };
        let mut sessions = Vec::new();
        let mut tasks = Vec::new();
        for (name, address) in &settings.robots {
            let (session, task) =
                spawn_session(name, address, config, store.clone(), stop_rx.clone()).map_err(
                    |cause| ServerError::Session {
                        name: name.clone(),
                        cause,
                    },
                )?;
            tracing::info!(robot = %name, %address, "robot");
            sessions.push(session);
            tasks.push(task);
        }
        let gateway = Arc::<crate::fleet::mqtt::GatewayAlerts>::default();
        if let (Some(fleet), Some(broker)) = (&settings.fleet, &preflight.broker) {
            for session in &sessions {
                let config = crate::fleet::vehicle::VehicleConfig {
                    manufacturer: fleet.manufacturer.clone(),
                    serial_number: fleet.serial_numbers[&session.name].clone(),
                    map_id: fleet.map_id.clone(),
                    visualization_ms: (1000.0 / fleet.visualization_hz).round() as u64,
                    start_distance_mm: settings.start_distance_mm,
                    version: fleet.version,
                };
                tasks.push(crate::fleet::mqtt::spawn_vehicle(
                    broker,
                    config,
                    session.clone(),
                    stop_rx.clone(),
                    gateway.clone(),
                ));
            }
            tracing::info!(broker = %fleet.url, manufacturer = %fleet.manufacturer, vehicles = sessions.len(), "VDA 5050 gateway");
        }
        #[cfg(feature = "foxglove")]
        let live = match settings.foxglove {
            Some(address) => Some(
                crate::live::LiveServer::start(
                    address,
                    settings.token.as_deref().map(Arc::from),
                    &settings.allowed_hosts,
                    &sessions,
                )
                .await?,
            ),
            None => None,
        };
        Ok(Self {
            state: AppState {
                gateway,
                ..AppState::new(
                    sessions,
                    store,
                    settings.token.clone(),
                    HostRules::new(settings.listen, &settings.allowed_hosts),
                )
            },
            tasks,
            stop: Arc::new(stop),
            #[cfg(feature = "foxglove")]
            live,
        })
    }

    /// What the handlers reach.
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// The HTTP router (its `Host` and `Origin` rules name `settings.listen`).
    pub fn router(&self) -> Router {
        router(self.state.clone())
    }

    /// The session of robot `name`.
    pub fn session(&self, name: &str) -> Option<&SessionHandle> {
        self.state.sessions.get(name)
    }

    /// The store.
    pub fn store(&self) -> &Store {
        &self.state.store
    }

    /// The live Foxglove server's address, if it runs.
    #[cfg(feature = "foxglove")]
    pub fn foxglove_addr(&self) -> Option<std::net::SocketAddr> {
        self.live.as_ref().map(|live| live.local_addr())
    }

    /// Tells every session to stop (what a shutdown does first, so WebSockets close).
    pub fn signal_stop(&self) {
        self.stop.send_replace(true);
    }

    /// Stops the sessions and the live server, and waits for the store to write what was
    /// queued.
    pub async fn stop(self) {
        self.signal_stop();
        #[cfg(feature = "foxglove")]
        if let Some(live) = self.live {
            live.stop().await;
        }
        let deadline = tokio::time::Instant::now() + SESSION_STOP;
        for task in self.tasks {
            let _ = tokio::time::timeout_at(deadline, task).await;
        }
        let store = self.state.store.clone();
        drop(self.state);
        store.close(STORE_DRAIN).await;
    }
}

/// Serves `settings` on `listener` (whose address is the one the daemon answers to, whatever
/// `settings.listen` says) until `shutdown` resolves, then stops cleanly.
pub async fn run(
    listener: TcpListener,
    mut settings: Settings,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    settings.listen = listener.local_addr().map_err(ServerError::Serve)?;
    let daemon = Daemon::start(&settings).await?;
    let local = settings.listen;
    tracing::info!("waylinkd ready: open http://{local}/ (API under http://{local}/api/robots)");
    #[cfg(feature = "foxglove")]
    if let Some(address) = daemon.foxglove_addr() {
        let url = match settings.token {
            Some(_) => format!("ws://{address}/?token=TOKEN"),
            None => format!("ws://{address}"),
        };
        tracing::info!("Foxglove live server ready: open {url} in Foxglove");
    }
    let stop = daemon.stop.clone();
    crate::connections::serve(
        listener,
        daemon.router(),
        Limits::of(&settings),
        async move {
            shutdown.await;
            tracing::info!("shutting down");
            stop.send_replace(true);
        },
    )
    .await;
    daemon.stop().await;
    tracing::info!("stopped");
    Ok(())
}
