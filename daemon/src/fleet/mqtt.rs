//! The gateway's async shell over `rumqttc`: one MQTT 5 client connection per robot (so that
//! each has its own last will, CONNECTIONBROKEN on its own `connection` topic), a task that polls
//! it and reconnects with capped exponential backoff, and the robot's [`Vehicle`] fed with broker
//! events, the session's status, the session's replies and its timers.
//!
//! MQTT 5 because it lets the broker keep the daemon out of two loops a 3.1.1 client cannot
//! tell from other failures: the client's Maximum Packet Size makes the broker drop a message too
//! large for the daemon (a 3.1.1 client has to drop the connection, and a retained one comes
//! back on every resubscription), and a `DISCONNECT` with reason Session taken over names a
//! second client with the same client id (a second daemon serving the same robot). Brokers that
//! close the taken-over connection without saying why (mosquitto 2.0.11) are caught by
//! `Takeovers`, which tells the loop they make. Retained `order` and `instantActions` messages
//! (sent on subscribing, never live) are ignored with a warning.
//!
//! Nothing here ever waits for the broker on a robot's behalf: publishes go to the client's
//! bounded queue with `try_publish` (a full queue drops a visualization message; a dropped state
//! or factsheet is sent again with the next), the session's status is read from its watch
//! channel, and requests to the session run as tasks of their own (at most
//! [`MAX_IN_FLIGHT`] at once).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::mqttbytes::v5::{ConnectReturnCode, DisconnectReasonCode, LastWill, Packet};
use rumqttc::v5::{AsyncClient, ConnectionError, Event, EventLoop, MqttOptions, StateError};
use rumqttc::{Outgoing, TlsConfiguration, Transport};
use tokio::sync::{Semaphore, mpsc, oneshot, watch};
use tokio::task::JoinHandle;
use tokio::time::Instant;

use super::messages::{ConnectionState, Topic};
use super::order::MAX_PACKET_BYTES;
use super::state::RobotView;
use super::vehicle::{
    Output, Publish, Qos, SessionReply, SessionRequest, Vehicle, VehicleConfig, connection_message,
};
use crate::clock::{sleep_until_or_never, unix_time};
use crate::session::outcome::describe;
use crate::session::task::{Request, SessionHandle};

/// First reconnect delay.
pub const BACKOFF_START: Duration = Duration::from_millis(250);
/// Longest reconnect delay.
pub const BACKOFF_CAP: Duration = Duration::from_secs(10);
/// MQTT keep-alive: the broker declares a silent connection broken after 1.5 times this (the
/// specification suggests about 15 s).
pub const KEEP_ALIVE: Duration = Duration::from_secs(15);
/// Requests to the session a vehicle may have under way at once; past it an instant action
/// that needs one fails at once.
pub const MAX_IN_FLIGHT: usize = 16;
/// Messages the MQTT client queues for the broker, per robot.
const CLIENT_QUEUE: usize = 256;
/// QoS 1 publishes a vehicle has unacknowledged by the broker at once. The MQTT client keeps
/// a table of this many publishes per connection, sized by the broker's Receive Maximum
/// unless capped (mosquitto offers 65 535: 13 MiB a robot); a vehicle publishes a few
/// messages a second, so a small window never holds it back.
const OUTGOING_IN_FLIGHT: u16 = 64;
/// Broker events queued for a vehicle before the polling task waits.
const EVENT_QUEUE: usize = 64;
/// Longest wait at shutdown for OFFLINE to reach the broker.
const OFFLINE_WAIT: Duration = Duration::from_secs(2);
/// A connection the broker ends within this time of accepting it is short-lived.
pub const SHORT_LIVED: Duration = Duration::from_secs(5);
/// Short-lived connections in a row that tell a takeover loop.
pub const TAKEOVER_LOOP: u32 = 3;

/// Why the broker settings do not hold.
#[derive(Debug, thiserror::Error)]
pub enum BrokerError {
    /// The URL is not `mqtt://HOST:PORT` or `mqtts://HOST:PORT`.
    #[error("MQTT broker `{0}` is not mqtt://HOST[:PORT] or mqtts://HOST[:PORT]")]
    Url(String),
    /// The CA file could not be read.
    #[error("cannot read the MQTT CA certificates {}: {cause}", path.display())]
    Ca {
        /// The file.
        path: PathBuf,
        /// Why.
        cause: String,
    },
    /// No CA certificate to verify the broker with.
    #[error("no CA certificate to verify the MQTT broker with: {0}")]
    NoCa(String),
    /// rustls refused the configuration.
    #[error("TLS: {0}")]
    Tls(#[from] rustls::Error),
}

/// Where the broker is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerUrl {
    /// TLS (`mqtts://`).
    pub tls: bool,
    /// Host name or address.
    pub host: String,
    /// Port (1883 for `mqtt://`, 8883 for `mqtts://` unless given).
    pub port: u16,
}

impl std::str::FromStr for BrokerUrl {
    type Err = BrokerError;

    fn from_str(text: &str) -> Result<Self, BrokerError> {
        let bad = || BrokerError::Url(text.to_string());
        let (tls, rest) = if let Some(rest) = text.strip_prefix("mqtts://") {
            (true, rest)
        } else if let Some(rest) = text.strip_prefix("mqtt://") {
            (false, rest)
        } else {
            return Err(bad());
        };
        let rest = rest.strip_suffix('/').unwrap_or(rest);
        let default = if tls { 8883 } else { 1883 };
        let port = |text: &str| text.parse::<u16>().map_err(|_| bad());
        let (host, port) = if let Some(bracketed) = rest.strip_prefix('[') {
            let (host, after) = bracketed.split_once(']').ok_or_else(bad)?;
            match after {
                "" => (host, default),
                after => (host, port(after.strip_prefix(':').ok_or_else(bad)?)?),
            }
        } else {
            match rest.split_once(':') {
                Some((host, text)) => (host, port(text)?),
                None => (rest, default),
            }
        };
        if host.is_empty() || host.contains(['/', '@', '?', '#']) || port == 0 {
            return Err(bad());
        }
        Ok(Self {
            tls,
            host: host.to_string(),
            port,
        })
    }
}

impl std::fmt::Display for BrokerUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let scheme = if self.tls { "mqtts" } else { "mqtt" };
        if self.host.contains(':') {
            write!(f, "{scheme}://[{}]:{}", self.host, self.port)
        } else {
            write!(f, "{scheme}://{}:{}", self.host, self.port)
        }
    }
}

/// How to reach and log in to the broker.
#[derive(Clone)]
pub struct Broker {
    /// Where it is.
    pub url: BrokerUrl,
    /// User name and password, if the broker asks for them.
    pub credentials: Option<(String, String)>,
    /// The TLS configuration of `mqtts://`.
    pub tls: Option<Arc<rustls::ClientConfig>>,
}

impl Broker {
    /// The broker at `url`, verifying a TLS broker with the CA certificates of `ca_file` (PEM)
    /// or, without one, the system's.
    pub fn new(
        url: BrokerUrl,
        credentials: Option<(String, String)>,
        ca_file: Option<&Path>,
    ) -> Result<Self, BrokerError> {
        let tls = if url.tls {
            Some(tls_config(ca_file)?)
        } else {
            None
        };
        Ok(Self {
            url,
            credentials,
            tls,
        })
    }
}

fn tls_config(ca_file: Option<&Path>) -> Result<Arc<rustls::ClientConfig>, BrokerError> {
    use rustls::pki_types::CertificateDer;
    use rustls::pki_types::pem::PemObject;
    let mut roots = rustls::RootCertStore::empty();
    match ca_file {
        Some(path) => {
            let ca = |cause: String| BrokerError::Ca {
                path: path.to_path_buf(),
                cause,
            };
            let certs = CertificateDer::pem_file_iter(path).map_err(|e| ca(e.to_string()))?;
            for cert in certs {
                let cert = cert.map_err(|e| ca(e.to_string()))?;
                roots.add(cert).map_err(|e| ca(e.to_string()))?;
            }
            if roots.is_empty() {
                return Err(ca("it holds no certificate".into()));
            }
        }
        None => {
            let found = rustls_native_certs::load_native_certs();
            for cert in found.certs {
                let _ = roots.add(cert);
            }
            if roots.is_empty() {
                let why = found
                    .errors
                    .first()
                    .map_or("the system has none".to_string(), ToString::to_string);
                return Err(BrokerError::NoCa(format!(
                    "{why}; give one with --mqtt-ca FILE"
                )));
            }
        }
    }
    // ring, the one TLS back-end of the tree (rumqttc's certificate checks use it too; no C
    // build needing CMake). rustls deprecates it for lacking post-quantum key exchange, which
    // docs/FLEET.md states.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(Arc::new(config))
}

/// What the gateway says in `/healthz`: a sentence for each vehicle whose broker connection has
/// ended for good (another client took it over), by vehicle.
#[derive(Debug, Default)]
pub struct GatewayAlerts(Mutex<BTreeMap<String, String>>);

impl GatewayAlerts {
    fn raise(&self, vehicle: &str, sentence: String) {
        if let Ok(mut alerts) = self.0.lock() {
            alerts.insert(vehicle.to_string(), sentence);
        }
    }

    /// The sentences, by vehicle.
    pub fn sentences(&self) -> Vec<String> {
        self.0
            .lock()
            .map(|alerts| alerts.values().cloned().collect())
            .unwrap_or_default()
    }
}

/// What the polling task tells the vehicle.
enum BrokerEvent {
    Connected,
    Disconnected,
    Message { topic: String, payload: Vec<u8> },
}

fn qos(qos: Qos) -> QoS {
    match qos {
        Qos::AtMostOnce => QoS::AtMostOnce,
        Qos::AtLeastOnce => QoS::AtLeastOnce,
    }
}

/// Starts robot `session`'s vehicle on `broker`; it runs until `shutdown` turns true, then
/// publishes OFFLINE and disconnects. A connection taken over by another client with the same
/// client id is not made again, and said in `alerts`.
pub fn spawn_vehicle(
    broker: &Broker,
    config: VehicleConfig,
    session: SessionHandle,
    shutdown: watch::Receiver<bool>,
    alerts: Arc<GatewayAlerts>,
) -> JoinHandle<()> {
    let epoch_unix_ms = unix_time().as_millis() as u64;
    let start = Instant::now();
    let vehicle = Vehicle::new(config.clone(), epoch_unix_ms);
    // The will of broker connection `c`, made at the time it is made.
    let will_config = config.clone();
    let will = move |connection: u32| {
        let now = start.elapsed().as_millis() as u64;
        let will = connection_message(
            &will_config,
            epoch_unix_ms,
            now,
            connection,
            ConnectionState::Connectionbroken,
        );
        LastWill::new(will.name, will.payload, QoS::AtLeastOnce, true, None)
    };
    let client_id = format!("{}/{}", config.manufacturer, config.serial_number);
    let mut options = MqttOptions::new(client_id.clone(), broker.url.host.clone(), broker.url.port);
    options
        .set_keep_alive(KEEP_ALIVE)
        .set_clean_start(true)
        .set_max_packet_size(Some(MAX_PACKET_BYTES as u32))
        .set_outgoing_inflight_upper_limit(OUTGOING_IN_FLIGHT)
        .set_last_will(will(0));
    if let Some((user, password)) = &broker.credentials {
        options.set_credentials(user.clone(), password.clone());
    }
    if let Some(tls) = &broker.tls {
        options.set_transport(Transport::tls_with_config(TlsConfiguration::Rustls(
            tls.clone(),
        )));
    }
    let (client, eventloop) = AsyncClient::new(options, CLIENT_QUEUE);
    let (events_tx, events) = mpsc::channel(EVENT_QUEUE);
    let vehicle_id = VehicleId {
        label: format!("{} on {}", config.serial_number, broker.url),
        client_id,
    };
    let poller = tokio::spawn(poll(eventloop, events_tx, vehicle_id, alerts, will));
    let shell = Shell {
        vehicle,
        client,
        session,
        start,
        in_flight: Arc::new(Semaphore::new(MAX_IN_FLIGHT)),
    };
    tokio::spawn(shell.run(events, poller, shutdown))
}

/// Which vehicle a polling task serves, for its logs and alerts.
struct VehicleId {
    /// `SERIAL on URL`.
    label: String,
    /// The MQTT client id.
    client_id: String,
}

/// Whether the broker ended the connection because another client connected with its client id.
fn taken_over(error: &ConnectionError) -> bool {
    matches!(
        error,
        ConnectionError::MqttState(StateError::ServerDisconnect {
            reason_code: DisconnectReasonCode::SessionTakenOver,
            ..
        })
    )
}

/// Tells a takeover loop from the other ways a connection fails: the broker accepted the
/// connection and ended it within [`SHORT_LIVED`], [`TAKEOVER_LOOP`] times in a row, every
/// reconnection accepted at once. That is what two clients with one client id do to each other
/// (each connection takes the other's over); a broker going away refuses the next connection,
/// and a network failure lets a connection live longer than a few reconnection delays.
#[derive(Debug, Default)]
struct Takeovers {
    connected_at: Option<Instant>,
    short_lived: u32,
}

impl Takeovers {
    /// The broker accepted the connection at `now`.
    fn on_connected(&mut self, now: Instant) {
        self.connected_at = Some(now);
    }

    /// A connection, or an attempt to make one, failed at `now`: true if that makes a
    /// takeover loop.
    fn on_failed(&mut self, now: Instant) -> bool {
        match self.connected_at.take() {
            Some(at) if now.duration_since(at) < SHORT_LIVED => self.short_lived += 1,
            _ => self.short_lived = 0,
        }
        self.short_lived >= TAKEOVER_LOOP
    }
}

/// Polls the client connection: reconnects with backoff after every failure, each connection
/// with its own will (`will` of the number of connections made before), until another client
/// with the same client id takes the connection over (the broker says so, or [`Takeovers`]
/// sees the loop).
async fn poll(
    mut eventloop: EventLoop,
    events: mpsc::Sender<BrokerEvent>,
    vehicle: VehicleId,
    alerts: Arc<GatewayAlerts>,
    will: impl Fn(u32) -> LastWill,
) {
    let label = &vehicle.label;
    let mut takeovers = Takeovers::default();
    let mut backoff = BACKOFF_START;
    let mut connections = 0u32;
    let mut connected = false;
    let mut last_error = String::new();
    loop {
        let event = match eventloop.poll().await {
            Ok(Event::Incoming(Packet::ConnAck(ack))) if ack.code == ConnectReturnCode::Success => {
                tracing::info!(vehicle = %label, "MQTT connected");
                takeovers.on_connected(Instant::now());
                connected = true;
                connections = connections.wrapping_add(1);
                backoff = BACKOFF_START;
                last_error.clear();
                BrokerEvent::Connected
            }
            Ok(Event::Incoming(Packet::Publish(publish))) => {
                let topic = String::from_utf8_lossy(&publish.topic).into_owned();
                if publish.retain {
                    tracing::warn!(
                        vehicle = %label,
                        %topic,
                        bytes = publish.payload.len(),
                        "retained message ignored: the broker kept it from an earlier master, and driving it again would replay an old command"
                    );
                    continue;
                }
                BrokerEvent::Message {
                    topic,
                    payload: publish.payload.to_vec(),
                }
            }
            Ok(Event::Outgoing(Outgoing::Disconnect)) => return,
            Ok(_) => continue,
            Err(error) if takeovers.on_failed(Instant::now()) || taken_over(&error) => {
                let sentence = format!(
                    "VDA 5050 vehicle {label}: another MQTT client connected with the client id {} and took over the connection (the broker said so, or ended it {TAKEOVER_LOOP} times in a row within {} s of accepting it): a second daemon serving the same robot? This vehicle stays off the broker until the daemon is restarted",
                    vehicle.client_id,
                    SHORT_LIVED.as_secs()
                );
                tracing::error!("{sentence}");
                alerts.raise(label, sentence);
                let _ = events.send(BrokerEvent::Disconnected).await;
                return;
            }
            Err(error) => {
                let error = error.to_string();
                if connected || error != last_error {
                    tracing::warn!(vehicle = %label, %error, retry_s = backoff.as_secs_f64(), "MQTT connection failed");
                }
                last_error = error;
                let was = std::mem::replace(&mut connected, false);
                if was && events.send(BrokerEvent::Disconnected).await.is_err() {
                    return;
                }
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(BACKOFF_CAP);
                eventloop.options.set_last_will(will(connections));
                continue;
            }
        };
        if events.send(event).await.is_err() {
            return;
        }
    }
}

struct Shell {
    vehicle: Vehicle,
    client: AsyncClient,
    session: SessionHandle,
    start: Instant,
    in_flight: Arc<Semaphore>,
}

impl Shell {
    fn now(&self) -> u64 {
        self.start.elapsed().as_millis() as u64
    }

    async fn run(
        mut self,
        mut events: mpsc::Receiver<BrokerEvent>,
        poller: JoinHandle<()>,
        mut shutdown: watch::Receiver<bool>,
    ) {
        let (replies_tx, mut replies) = mpsc::channel(MAX_IN_FLIGHT);
        let mut status = self.session.status_watch();
        let view = RobotView::of(&status.borrow_and_update());
        self.vehicle.on_status(self.now(), view);
        loop {
            self.flush(&replies_tx);
            let deadline = self
                .vehicle
                .next_deadline()
                .map(|at| self.start + Duration::from_millis(at));
            tokio::select! {
                biased;
                _ = shutdown.changed() => break,
                Some((token, reply)) = replies.recv() => {
                    let now = self.now();
                    self.vehicle.on_reply(now, token, reply);
                }
                Some(event) = events.recv() => {
                    let now = self.now();
                    match event {
                        BrokerEvent::Connected => {
                            for topic in self.vehicle.subscriptions() {
                                if let Err(error) = self.client.try_subscribe(topic, QoS::AtMostOnce) {
                                    tracing::warn!(%error, "cannot subscribe");
                                }
                            }
                            self.vehicle.on_connected(now);
                        }
                        BrokerEvent::Disconnected => self.vehicle.on_disconnected(),
                        BrokerEvent::Message { topic, payload } => {
                            self.vehicle.on_message(now, &topic, &payload);
                        }
                    }
                }
                changed = status.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    let view = RobotView::of(&status.borrow_and_update());
                    let now = self.now();
                    self.vehicle.on_status(now, view);
                }
                () = sleep_until_or_never(deadline) => {
                    let now = self.now();
                    self.vehicle.on_tick(now);
                }
            }
        }
        self.stop(poller).await;
    }

    /// The clean end: OFFLINE (retained, QoS 1), then an MQTT disconnect, so the broker does
    /// not publish the will.
    async fn stop(mut self, poller: JoinHandle<()>) {
        if self.vehicle.broker_connected() {
            let offline = self
                .vehicle
                .connection(self.now(), ConnectionState::Offline);
            let sent =
                match self
                    .client
                    .try_publish(offline.name, QoS::AtLeastOnce, true, offline.payload)
                {
                    Ok(()) => self.client.try_disconnect(),
                    Err(error) => Err(error),
                };
            if let Err(error) = sent {
                tracing::warn!(%error, "cannot send OFFLINE");
            }
            if tokio::time::timeout(OFFLINE_WAIT, poller).await.is_err() {
                tracing::warn!(
                    vehicle = %self.vehicle.topics().of(Topic::Connection),
                    "the broker did not take OFFLINE in time"
                );
            }
        } else {
            poller.abort();
        }
    }

    fn flush(&mut self, replies: &mpsc::Sender<(u64, SessionReply)>) {
        for output in self.vehicle.take_outputs() {
            match output {
                Output::Publish(publish) => self.send(publish),
                Output::Session { token, request } => self.forward(token, request, replies),
            }
        }
    }

    fn send(&mut self, publish: Publish) {
        let Publish {
            topic,
            name,
            qos: level,
            retain,
            payload,
        } = publish;
        if let Err(error) = self.client.try_publish(name, qos(level), retain, payload) {
            tracing::debug!(%error, topic = topic.name(), "MQTT queue full: message dropped");
            self.vehicle.on_publish_dropped(topic);
        }
    }

    /// Hands `request` to the session in a task of its own; its reply comes back on `replies`.
    fn forward(
        &mut self,
        token: u64,
        request: SessionRequest,
        replies: &mpsc::Sender<(u64, SessionReply)>,
    ) {
        let replies = replies.clone();
        let Ok(permit) = self.in_flight.clone().try_acquire_owned() else {
            let busy = format!("{MAX_IN_FLIGHT} requests to the robot's session are under way");
            let reply = match request {
                SessionRequest::Upload(_) => SessionReply::Uploaded(Err(busy)),
                SessionRequest::Command(_) => SessionReply::Commanded(Err(busy)),
            };
            let now = self.now();
            self.vehicle.on_reply(now, token, reply);
            return;
        };
        let session = self.session.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let gone = || "the robot's session has ended".to_string();
            let reply = match request {
                SessionRequest::Upload(points) => {
                    let (reply, answer) = oneshot::channel();
                    let request = Request::Upload {
                        points,
                        from_robot: false,
                        reply,
                    };
                    let result = if session.request(request).await {
                        match answer.await {
                            Ok(result) => result.map(|(id, _)| id).map_err(|r| r.to_string()),
                            Err(_) => Err(gone()),
                        }
                    } else {
                        Err(gone())
                    };
                    SessionReply::Uploaded(result)
                }
                SessionRequest::Command(command) => {
                    let (reply, answer) = oneshot::channel();
                    let result = if session.request(Request::Command { command, reply }).await {
                        match answer.await {
                            Ok(Ok(outcome)) => Ok(describe(&command, outcome)),
                            Ok(Err(refusal)) => Err(refusal.to_string()),
                            Err(_) => Err(gone()),
                        }
                    } else {
                        Err(gone())
                    };
                    SessionReply::Commanded(result)
                }
            };
            let _ = replies.send((token, reply)).await;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broker_urls_take_mqtt_and_mqtts_with_default_ports() {
        let url: BrokerUrl = "mqtt://127.0.0.1:1884".parse().unwrap();
        assert_eq!(
            (url.tls, url.host.as_str(), url.port),
            (false, "127.0.0.1", 1884)
        );
        let url: BrokerUrl = "mqtts://broker.lan".parse().unwrap();
        assert_eq!((url.tls, url.port), (true, 8883));
        assert_eq!(url.to_string(), "mqtts://broker.lan:8883");
        let url: BrokerUrl = "mqtt://[::1]:1883".parse().unwrap();
        assert_eq!(url.host, "::1");
        assert_eq!(url.to_string(), "mqtt://[::1]:1883");
        for bad in [
            "tcp://x:1",
            "mqtt://",
            "mqtt://host:port",
            "mqtt://user@host:1",
            "mqtt://h:0",
        ] {
            let error = bad.parse::<BrokerUrl>().unwrap_err().to_string();
            assert!(error.contains("mqtt://HOST[:PORT]"), "{bad}: {error}");
        }
    }

    #[test]
    fn only_short_lived_connections_in_a_row_make_a_takeover_loop() {
        let start = Instant::now();
        let at = |ms: u64| start + Duration::from_millis(ms);
        let mut takeovers = Takeovers::default();
        // A broker restart: the long connection ends, the reconnections are refused.
        takeovers.on_connected(at(0));
        assert!(!takeovers.on_failed(at(60_000)));
        assert!(!takeovers.on_failed(at(60_250)));
        // Short-lived connections, broken by a refused attempt, then three in a row.
        for (connected, failed) in [(61_000, 61_200), (61_500, 61_700)] {
            takeovers.on_connected(at(connected));
            assert!(!takeovers.on_failed(at(failed)));
        }
        assert!(!takeovers.on_failed(at(62_000)));
        let mut tripped = Vec::new();
        for i in 0..3 {
            takeovers.on_connected(at(70_000 + i * 500));
            tripped.push(takeovers.on_failed(at(70_250 + i * 500)));
        }
        assert_eq!(tripped, [false, false, true]);
        // A connection that lived past SHORT_LIVED starts the count again.
        let mut takeovers = Takeovers::default();
        for (connected, lived) in [(0, 100), (200, 300), (400, 5_400), (5_500, 5_600)] {
            takeovers.on_connected(at(connected));
            assert!(!takeovers.on_failed(at(lived)), "{connected}");
        }
    }

    #[test]
    fn a_missing_ca_file_is_named() {
        let url: BrokerUrl = "mqtts://broker.lan".parse().unwrap();
        let error = Broker::new(url, None, Some(Path::new("/nonexistent/ca.pem")))
            .err()
            .unwrap()
            .to_string();
        assert!(error.contains("/nonexistent/ca.pem"), "{error}");
    }
}
