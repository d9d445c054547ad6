//! The async shell of a robot session: opens the transport, reconnects with capped
//! exponential backoff, moves bytes between the transport and [`SessionCore`], answers the
//! API's requests, carries out the core's effects (store writes through the [`Outbox`],
//! mission look-ups as tasks of their own), and publishes status, poses and events.

use std::collections::HashMap;
use std::io;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::time::Instant;
use tokio_serial::SerialPortBuilderExt;
use waylink_firmware::Point;
use waylink_host::stream::Stream;
use waylink_protocol::{Command, CommandOutcome, Millis};
#[cfg(feature = "emulator")]
use waylink_robot::link::{RobotHandle, spawn_robot};

use super::core::{Refusal, SessionConfig, SessionCore};
use super::effect::Effect;
use super::outbox::Outbox;
use super::status::{PoseView, RobotStatus, SessionEvent};
use crate::address::Address;
use crate::api::ws::SharedPose;
use crate::clock::{sleep_until_or_never, unix_time};
use crate::ids::{MissionId, RandomIds};
use crate::mission::StoredMission;
use crate::recording::RecordingError;
use crate::store::{Store, StoreError};

/// First reconnect delay.
pub const BACKOFF_START: Duration = Duration::from_millis(250);
/// Longest reconnect delay.
pub const BACKOFF_CAP: Duration = Duration::from_secs(5);
/// Longest wait for a transport to open or a write to complete.
const IO_TIMEOUT: Duration = Duration::from_secs(5);
/// Longest wait at shutdown for a driving robot to acknowledge its stop.
pub const STOP_ACK_WAIT: Duration = Duration::from_secs(2);
/// Events kept for slow WebSocket clients before they are told they missed some.
const EVENT_BACKLOG: usize = 1024;

/// Why a session could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The emulator's options do not hold.
    #[cfg(feature = "emulator")]
    #[error("emulator: {0}")]
    Emulator(#[from] waylink_robot::options::OptionsError),
    /// The recording to replay could not be read.
    #[error(transparent)]
    Replay(#[from] RecordingError),
}

/// A request from the API to a session.
pub enum Request {
    /// Upload a validated path.
    Upload {
        /// Waypoints, mm.
        points: Vec<Point>,
        /// Begin the mission at the robot's position ([`SessionCore::begin_at_robot`]).
        from_robot: bool,
        /// The mission id and its number of waypoints, or why not.
        reply: oneshot::Sender<Result<(MissionId, usize), Refusal>>,
    },
    /// Send a command and wait for its acknowledgement.
    Command {
        /// The command.
        command: Command,
        /// How it ended, or why it was not sent.
        reply: oneshot::Sender<Result<CommandOutcome, Refusal>>,
    },
}

/// The newest telemetry sample, for viewers.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PoseSample {
    /// Sample number since the daemon started; gaps tell a viewer how many it missed.
    pub seq: u64,
    /// The pose and velocities.
    #[serde(flatten)]
    pub pose: PoseView,
    /// When the daemon received it, µs since the Unix epoch.
    pub received_at_us: u64,
    /// Its telemetry WebSocket messages, encoded once for every viewer that keeps up.
    #[serde(skip)]
    pub shared: SharedPose,
}

/// A running session, as the API sees it.
#[derive(Clone)]
pub struct SessionHandle {
    /// Robot name.
    pub name: String,
    requests: mpsc::Sender<Request>,
    status: watch::Receiver<RobotStatus>,
    poses: watch::Receiver<Option<PoseSample>>,
    mission: watch::Receiver<Option<Arc<StoredMission>>>,
    events: broadcast::Sender<Arc<SessionEvent>>,
    /// The in-process robot, for an `emulator:` address.
    #[cfg(feature = "emulator")]
    emulated: Option<RobotHandle>,
}

impl SessionHandle {
    /// Where an in-process emulated robot really is (its wheels' pose, what a tape measure
    /// gives); `None` for any other robot.
    pub fn true_pose(&self) -> Option<waylink_firmware::Pose> {
        #[cfg(feature = "emulator")]
        return self.emulated.as_ref().map(RobotHandle::true_pose);
        #[cfg(not(feature = "emulator"))]
        None
    }

    /// The mission the robot holds, if this daemon uploaded it.
    pub fn mission(&self) -> Option<Arc<StoredMission>> {
        self.mission.borrow().clone()
    }

    /// The current status.
    pub fn status(&self) -> RobotStatus {
        self.status.borrow().clone()
    }

    /// A receiver of status changes.
    pub fn status_watch(&self) -> watch::Receiver<RobotStatus> {
        self.status.clone()
    }

    /// A receiver of the newest pose (newest wins).
    pub fn poses(&self) -> watch::Receiver<Option<PoseSample>> {
        self.poses.clone()
    }

    /// A receiver of events (bounded; a lagging receiver is told how many it missed).
    pub fn events(&self) -> broadcast::Receiver<Arc<SessionEvent>> {
        self.events.subscribe()
    }

    /// Sends a request; false if the session has ended.
    pub async fn request(&self, request: Request) -> bool {
        self.requests.send(request).await.is_ok()
    }
}

/// How a session reaches its robot.
enum Connector {
    Serial {
        path: String,
        baud: u32,
    },
    Tcp {
        target: String,
    },
    /// An in-process robot, which runs until `_stop` is dropped with the connector: after
    /// the session has stopped it at shutdown.
    #[cfg(feature = "emulator")]
    Emulator {
        robot: RobotHandle,
        _stop: watch::Sender<bool>,
    },
    Replay {
        rx: Arc<Vec<(u64, Vec<u8>)>>,
        speed: f64,
    },
}

impl Connector {
    /// The connector for `address`, and the mission a replayed recording drove.
    fn new(address: &Address) -> Result<(Self, Option<StoredMission>), SessionError> {
        let mut mission = None;
        let connector = match address {
            Address::Serial { path, baud } => Self::Serial {
                path: path.clone(),
                baud: *baud,
            },
            Address::Tcp { target } => Self::Tcp {
                target: target.clone(),
            },
            #[cfg(feature = "emulator")]
            Address::Emulator(options) => {
                let (firmware, link) = options.boot()?;
                let (stop, stopped) = watch::channel(false);
                let (robot, _task) = spawn_robot(firmware, link, stopped);
                Self::Emulator { robot, _stop: stop }
            }
            Address::Replay { file, speed } => {
                let replay = crate::recording::read_replay(file)?;
                mission = replay.mission;
                Self::Replay {
                    rx: Arc::new(replay.rx),
                    speed: *speed,
                }
            }
        };
        Ok((connector, mission))
    }

    async fn open(&self) -> io::Result<Box<dyn Stream>> {
        match self {
            Self::Serial { path, baud } => {
                let port = tokio_serial::new(path, *baud)
                    .open_native_async()
                    .map_err(io::Error::other)?;
                Ok(Box::new(port))
            }
            Self::Tcp { target } => {
                let stream = tokio::net::TcpStream::connect(target).await?;
                stream.set_nodelay(true)?;
                Ok(Box::new(stream))
            }
            #[cfg(feature = "emulator")]
            Self::Emulator { robot, .. } => {
                let (ours, theirs) = tokio::io::duplex(64 * 1024);
                if !robot.connect(theirs).await {
                    return Err(io::Error::other("the emulated robot has stopped"));
                }
                Ok(Box::new(ours))
            }
            Self::Replay { rx, speed } => {
                let (ours, theirs) = tokio::io::duplex(64 * 1024);
                tokio::spawn(play(theirs, rx.clone(), *speed));
                Ok(Box::new(ours))
            }
        }
    }
}

/// Writes the recorded bytes into `stream` at the recorded pace (divided by `speed`),
/// discarding what the session sends; then holds the stream open, silent, as a robot that
/// stopped talking.
async fn play(stream: tokio::io::DuplexStream, rx: Arc<Vec<(u64, Vec<u8>)>>, speed: f64) {
    let (mut reader, mut writer) = tokio::io::split(stream);
    let drain = tokio::spawn(async move {
        let mut sink = vec![0u8; 4096];
        while matches!(reader.read(&mut sink).await, Ok(n) if n > 0) {}
    });
    let start = Instant::now();
    let first = rx.first().map_or(0, |(t, _)| *t);
    for (t, bytes) in rx.iter() {
        // Float to integer saturates, so no recorded time or speed can overflow the wait.
        let wait = Duration::from_nanos((t.saturating_sub(first) as f64 / speed) as u64);
        let Some(at) = start.checked_add(wait) else {
            break;
        };
        tokio::time::sleep_until(at).await;
        if writer.write_all(bytes).await.is_err() {
            return;
        }
    }
    let _ = drain.await;
}

/// Spawns the session of robot `name` at `address`. It runs until `shutdown` turns true.
pub fn spawn_session(
    name: &str,
    address: &Address,
    config: SessionConfig,
    store: Store,
    shutdown: watch::Receiver<bool>,
) -> Result<(SessionHandle, tokio::task::JoinHandle<()>), SessionError> {
    let (connector, replayed) = Connector::new(address)?;
    #[cfg(feature = "emulator")]
    let config = match address {
        Address::Emulator(options) => SessionConfig {
            failsafe_timeout_ms: options.failsafe_timeout,
            ..config
        },
        _ => config,
    };
    let mut core = SessionCore::new(
        name,
        &address.to_string(),
        config,
        unix_time().as_millis() as u64,
        Box::new(RandomIds::from_os()),
    );
    if let Some(mission) = replayed {
        core.add_mission(mission);
    }
    if let Some((run, mission)) = store.left_at_shutdown(name) {
        core.left_at_shutdown(run, mission);
    }
    let (requests_tx, requests_rx) = mpsc::channel(64);
    let (status_tx, status_rx) = watch::channel(core.status());
    let (poses_tx, poses_rx) = watch::channel(None);
    let (mission_tx, mission_rx) = watch::channel(None);
    let (events_tx, _) = broadcast::channel(EVENT_BACKLOG);
    let (loaded_tx, loaded_rx) = mpsc::channel(4);
    let handle = SessionHandle {
        name: name.to_string(),
        requests: requests_tx,
        status: status_rx,
        poses: poses_rx,
        mission: mission_rx,
        events: events_tx.clone(),
        #[cfg(feature = "emulator")]
        emulated: match &connector {
            Connector::Emulator { robot, .. } => Some(robot.clone()),
            _ => None,
        },
    };
    let shell = Shell {
        core,
        address: address.to_string(),
        start: Instant::now(),
        requests: requests_rx,
        status: status_tx,
        poses: poses_tx,
        mission: mission_tx,
        outbox: Outbox::new(store, events_tx),
        loaded_tx,
        loaded: loaded_rx,
        pending: HashMap::new(),
        published_seq: 0,
        shutdown,
        stopping: None,
        stopped: None,
    };
    let task = tokio::spawn(shell.run(connector));
    Ok((handle, task))
}

struct Shell {
    core: SessionCore,
    address: String,
    start: Instant,
    requests: mpsc::Receiver<Request>,
    status: watch::Sender<RobotStatus>,
    poses: watch::Sender<Option<PoseSample>>,
    mission: watch::Sender<Option<Arc<StoredMission>>>,
    outbox: Outbox,
    loaded_tx: mpsc::Sender<(MissionId, Result<Option<StoredMission>, StoreError>)>,
    loaded: mpsc::Receiver<(MissionId, Result<Option<StoredMission>, StoreError>)>,
    /// Who waits for each command's outcome (several wait on a stop that others joined).
    pending: HashMap<u16, Vec<oneshot::Sender<Result<CommandOutcome, Refusal>>>>,
    published_seq: u64,
    shutdown: watch::Receiver<bool>,
    /// At shutdown: the stop sent to the robot and when waiting for its acknowledgement ends.
    stopping: Option<(u16, Instant)>,
    /// The outcome of that stop, once it came.
    stopped: Option<CommandOutcome>,
}

enum Ended {
    Link(String),
    Shutdown,
}

impl Shell {
    fn now(&self) -> Millis {
        self.start.elapsed().as_millis() as Millis
    }

    /// Carries out the core's effects, then publishes what it shows: effects first, so a
    /// client that reads the store after an event finds what the event announced.
    fn publish(&mut self) {
        for effect in self.core.take_effects() {
            match effect {
                Effect::Persist(write) => self.outbox.push(write),
                Effect::LoadMission(id) => {
                    let store = self.outbox.store().clone();
                    let loaded = self.loaded_tx.clone();
                    tokio::spawn(async move {
                        let _ = loaded.send((id, store.mission(id).await)).await;
                    });
                }
            }
        }
        for event in self.core.take_events() {
            self.outbox.publish(event);
        }
        let mission = self.core.mission();
        let changed = match (&*self.mission.borrow(), &mission) {
            (Some(a), Some(b)) => !Arc::ptr_eq(a, b),
            (a, b) => a.is_some() != b.is_some(),
        };
        if changed {
            self.mission.send_replace(mission);
        }
        for (id, _, outcome) in self.core.take_outcomes() {
            if self.stopping.is_some_and(|(stop, _)| stop == id) {
                self.stopped = Some(outcome);
            }
            for reply in self.pending.remove(&id).into_iter().flatten() {
                let _ = reply.send(Ok(outcome));
            }
        }
        let status = self.core.status();
        if self.core.pose_seq() != self.published_seq {
            self.published_seq = self.core.pose_seq();
            if let Some(pose) = status.pose {
                self.poses.send_replace(Some(PoseSample {
                    seq: self.published_seq,
                    pose,
                    received_at_us: unix_time().as_micros() as u64,
                    shared: SharedPose::default(),
                }));
            }
        }
        self.status.send_replace(status);
    }

    fn on_loaded(&mut self, id: MissionId, answer: Result<Option<StoredMission>, StoreError>) {
        let now = self.now();
        match answer {
            Ok(mission) => self.core.on_mission_loaded(now, id, mission),
            Err(error) => {
                tracing::warn!(mission = %id, %error, "cannot look the mission up; asking again later");
                self.core.on_mission_lookup_failed(now, id);
            }
        }
    }

    fn handle(&mut self, request: Request) {
        let now = self.now();
        match request {
            Request::Upload {
                points,
                from_robot,
                reply,
            } => {
                // A mission the history cannot keep is not sent (its runs could not be
                // scored after a restart); the check reads memory, never the disk.
                let points = if let Some(reason) = self.outbox.store().refusing_uploads() {
                    Err(Refusal::Unstorable(reason))
                } else if from_robot {
                    self.core.begin_at_robot(points)
                } else {
                    Ok((points, false))
                };
                let uploaded = points.and_then(|(points, start_added)| {
                    let id = self.core.upload(now, &points, start_added)?;
                    Ok((id, points.len()))
                });
                let _ = reply.send(uploaded);
            }
            Request::Command { command, reply } => match self.core.command(now, command) {
                Ok(id) => self.pending.entry(id).or_default().push(reply),
                Err(refusal) => {
                    let _ = reply.send(Err(refusal));
                }
            },
        }
    }

    /// Runs the session until shutdown (which stops a driving robot and ends its run), then
    /// hands the store what it still holds.
    async fn run(mut self, connector: Connector) {
        self.run_until_shutdown(&connector).await;
        drop(connector);
        self.publish();
        self.outbox.drain().await;
    }

    /// At shutdown: stops the robot if it drives, and ends its run as interrupted. Returns
    /// when the robot's acknowledgement is to be awaited until, or `None` if there is none
    /// to wait for (nothing to stop, or no stop could be sent, which is logged).
    fn begin_shutdown(&mut self) -> Option<Instant> {
        let now = self.now();
        let stop = self.core.shut_down(now);
        self.publish();
        let robot = self.core.name.clone();
        match stop {
            Ok(Some(id)) => {
                let until = Instant::now() + STOP_ACK_WAIT;
                tracing::info!(%robot, "shutting down: stop sent to the driving robot");
                self.stopping = Some((id, until));
                Some(until)
            }
            Ok(None) => None,
            Err(refusal) => {
                tracing::error!(%robot, %refusal, "shutting down: no stop could be sent; the robot may drive on until its failsafe stops it");
                None
            }
        }
    }

    /// Logs how the shutdown's stop ended: `outcome`, or `None` if none came (`why`).
    fn end_shutdown(&self, outcome: Option<CommandOutcome>, why: &str) -> Ended {
        let robot = &self.core.name;
        match outcome {
            Some(CommandOutcome::Answered(_)) => {
                tracing::info!(%robot, "shutting down: the robot acknowledged the stop");
            }
            Some(other) => {
                tracing::error!(%robot, outcome = ?other, "shutting down: the robot did not acknowledge the stop; it may drive on until its failsafe stops it");
            }
            None => {
                tracing::error!(%robot, "shutting down: the robot did not acknowledge the stop ({why}); it may drive on until its failsafe stops it");
            }
        }
        Ended::Shutdown
    }

    async fn run_until_shutdown(&mut self, connector: &Connector) {
        let mut backoff = BACKOFF_START;
        loop {
            self.publish();
            let opened = tokio::select! {
                opened = tokio::time::timeout(IO_TIMEOUT, connector.open()) => opened,
                _ = self.shutdown.changed() => {
                    self.begin_shutdown();
                    return;
                }
            };
            let reason = match opened {
                Ok(Ok(stream)) => {
                    backoff = BACKOFF_START;
                    tracing::info!(address = %self.address, "link open");
                    let now = self.now();
                    self.core.on_connected(now);
                    match self.serve(stream).await {
                        Ended::Shutdown => return,
                        Ended::Link(reason) if self.stopping.is_some() => {
                            self.end_shutdown(None, &reason);
                            return;
                        }
                        Ended::Link(reason) => reason,
                    }
                }
                Ok(Err(error)) => format!("cannot open {}: {error}", self.address),
                Err(_) => format!("cannot open {}: timed out", self.address),
            };
            let now = self.now();
            self.core.on_disconnected(
                now,
                format!("{reason}; retrying in {:.2} s", backoff.as_secs_f64()),
            );
            self.publish();
            let retry_at = Instant::now() + backoff;
            backoff = (backoff * 2).min(BACKOFF_CAP);
            loop {
                let deadline = self
                    .core
                    .next_deadline()
                    .map(|at| self.start + Duration::from_millis(at));
                tokio::select! {
                    _ = tokio::time::sleep_until(retry_at) => break,
                    () = sleep_until_or_never(deadline) => {
                        let now = self.now();
                        self.core.poll(now);
                    }
                    Some(request) = self.requests.recv() => self.handle(request),
                    Some((id, answer)) = self.loaded.recv() => self.on_loaded(id, answer),
                    Some(permit) = self.outbox.room(), if self.outbox.is_waiting() => {
                        self.outbox.send_held(permit);
                    }
                    _ = self.shutdown.changed() => {
                        self.begin_shutdown();
                        return;
                    }
                }
                self.publish();
            }
        }
    }

    async fn serve(&mut self, stream: Box<dyn Stream>) -> Ended {
        let (mut reader, mut writer) = tokio::io::split(stream);
        let mut buf = vec![0u8; 4096];
        loop {
            let out = self.core.take_output();
            if !out.is_empty() {
                match tokio::time::timeout(IO_TIMEOUT, async {
                    writer.write_all(&out).await?;
                    writer.flush().await
                })
                .await
                {
                    Ok(Ok(())) => {}
                    Ok(Err(error)) => return Ended::Link(format!("write failed: {error}")),
                    Err(_) => return Ended::Link("write timed out".into()),
                }
            }
            self.publish();
            if let Some(outcome) = self.stopped.take() {
                return self.end_shutdown(Some(outcome), "");
            }
            let deadline = self
                .core
                .next_deadline()
                .map(|at| self.start + Duration::from_millis(at));
            let stop_wait = self.stopping.map(|(_, until)| until);
            tokio::select! {
                // A shutdown comes first; the robot's bytes come last, so a chatty robot
                // starves nothing else.
                biased;
                _ = self.shutdown.changed(), if stop_wait.is_none() => {
                    if self.begin_shutdown().is_none() {
                        return Ended::Shutdown;
                    }
                }
                () = sleep_until_or_never(stop_wait) => {
                    return self.end_shutdown(None, &format!("no answer within {} s", STOP_ACK_WAIT.as_secs()));
                }
                Some((id, answer)) = self.loaded.recv() => self.on_loaded(id, answer),
                Some(permit) = self.outbox.room(), if self.outbox.is_waiting() => {
                    self.outbox.send_held(permit);
                }
                Some(request) = self.requests.recv() => self.handle(request),
                () = sleep_until_or_never(deadline) => {
                    let now = self.now();
                    self.core.poll(now);
                }
                read = reader.read(&mut buf) => match read {
                    Ok(0) => return Ended::Link("link closed by the robot side".into()),
                    Ok(n) => {
                        let now = self.now();
                        self.core.on_bytes(now, &buf[..n]);
                    }
                    Err(error) => return Ended::Link(format!("read failed: {error}")),
                },
            }
        }
    }
}
