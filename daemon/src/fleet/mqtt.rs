//! The gateway's async shell over `rumqttc`: one MQTT client connection per robot (so that each
//! has its own last will, CONNECTIONBROKEN on its own `connection` topic), a task that polls it
//! and reconnects with capped exponential backoff, and the robot's [`Vehicle`] fed with broker
//! events, the session's status, the session's replies and its timers.
//!
//! Nothing here ever waits for the broker on a robot's behalf: publishes go to the client's
//! bounded queue with `try_publish` (a full queue drops a visualization message; a dropped state
//! or factsheet is sent again with the next), the session's status is read from its watch
//! channel, and requests to the session run as tasks of their own (at most
//! [`MAX_IN_FLIGHT`] at once).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use rumqttc::{
    AsyncClient, ConnectReturnCode, Event, EventLoop, LastWill, MqttOptions, Outgoing, Packet, QoS,
    TlsConfiguration, Transport,
};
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
/// Broker events queued for a vehicle before the polling task waits.
const EVENT_QUEUE: usize = 64;
/// Longest wait at shutdown for OFFLINE to reach the broker.
const OFFLINE_WAIT: Duration = Duration::from_secs(2);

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
/// publishes OFFLINE and disconnects.
pub fn spawn_vehicle(
    broker: &Broker,
    config: VehicleConfig,
    session: SessionHandle,
    shutdown: watch::Receiver<bool>,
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
        LastWill::new(will.name, will.payload, QoS::AtLeastOnce, true)
    };
    let client_id = format!("{}/{}", config.manufacturer, config.serial_number);
    let mut options = MqttOptions::new(client_id, broker.url.host.clone(), broker.url.port);
    options
        .set_keep_alive(KEEP_ALIVE)
        .set_clean_session(true)
        .set_max_packet_size(MAX_PACKET_BYTES, MAX_PACKET_BYTES)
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
    let label = format!("{} on {}", config.serial_number, broker.url);
    let poller = tokio::spawn(poll(eventloop, events_tx, label, will));
    let shell = Shell {
        vehicle,
        client,
        session,
        start,
        in_flight: Arc::new(Semaphore::new(MAX_IN_FLIGHT)),
    };
    tokio::spawn(shell.run(events, poller, shutdown))
}

/// Polls the client connection for ever: reconnects with backoff after every failure, each
/// connection with its own will (`will` of the number of connections made before).
async fn poll(
    mut eventloop: EventLoop,
    events: mpsc::Sender<BrokerEvent>,
    label: String,
    will: impl Fn(u32) -> LastWill,
) {
    let mut backoff = BACKOFF_START;
    let mut connections = 0u32;
    let mut connected = false;
    let mut last_error = String::new();
    loop {
        let event = match eventloop.poll().await {
            Ok(Event::Incoming(Packet::ConnAck(ack))) if ack.code == ConnectReturnCode::Success => {
                tracing::info!(vehicle = %label, "MQTT connected");
                connected = true;
                connections = connections.wrapping_add(1);
                backoff = BACKOFF_START;
                last_error.clear();
                BrokerEvent::Connected
            }
            Ok(Event::Incoming(Packet::Publish(publish))) => BrokerEvent::Message {
                topic: publish.topic,
                payload: publish.payload.to_vec(),
            },
            Ok(Event::Outgoing(Outgoing::Disconnect)) => return,
            Ok(_) => continue,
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
                eventloop.mqtt_options.set_last_will(will(connections));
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
            let sent = self
                .client
                .try_publish(offline.name, QoS::AtLeastOnce, true, offline.payload)
                .and_then(|()| self.client.try_disconnect());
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
    fn a_missing_ca_file_is_named() {
        let url: BrokerUrl = "mqtts://broker.lan".parse().unwrap();
        let error = Broker::new(url, None, Some(Path::new("/nonexistent/ca.pem")))
            .err()
            .unwrap()
            .to_string();
        assert!(error.contains("/nonexistent/ca.pem"), "{error}");
    }
}
