//! One robot as a VDA 5050 vehicle, sans-IO: MQTT messages, the robot session's status,
//! replies to the requests it made of the session, the broker connection and the time go in;
//! publishes (topic, QoS, retain, payload) and requests for the session come out of
//! [`Vehicle::take_outputs`]. The shell (`mqtt.rs`) does the IO; the time is the shell's
//! monotonic milliseconds, the wall clock its value at time 0.
//!
//! An order's life: checked and accepted (or refused with an entry in `errors`, nothing sent
//! to the robot), then for each segment of its base an upload, the robot holding the mission,
//! a start, and driving, its progress read off the robot's target waypoint. A cancel goes
//! straight to the session's stop; a pause holds the robot (or the start of its next mission).

use std::collections::HashMap;

use waylink_firmware::Point;
use waylink_protocol::{Command, Pose};

use super::actions::{ActionStates, InstantAction, MAX_INSTANT_ACTIONS, check_action_limits};
use super::messages::{
    self, ActionStatus, Connection, ConnectionState, Error, ErrorLevel, ErrorReference, Header,
    InstantActions, NodeState, OperatingMode, Order, State, Topic, Topics, Version, Visualization,
};
use super::order::{
    ActiveOrder, Capabilities, NO_ROUTE_ERROR, ORDER_ERROR, ORDER_UPDATE_ERROR, Refusal, Segment,
    VALIDATION_ERROR, check_header, check_order, parse,
};
use super::state::{
    self, MAX_ERRORS, ROBOT_HEIGHT_M, RobotView, STATE_INTERVAL_MS, agv_position, link_error,
};
use crate::ids::MissionId;
use crate::session::outcome::Ending;
use crate::session::status::{LinkState, MissionStateView, UploadState};

/// A vehicle's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleConfig {
    /// `manufacturer` of the topics and headers.
    pub manufacturer: String,
    /// `serialNumber` of the topics and headers.
    pub serial_number: String,
    /// The map the robot's positions are on.
    pub map_id: String,
    /// Interval of `visualization` messages, ms.
    pub visualization_ms: u64,
    /// Farthest the robot may stand from an order's first node, mm, when the node allows no
    /// larger deviation; `None`: the robot's d_T.
    pub start_distance_mm: Option<f32>,
    /// The protocol version of what it publishes.
    pub version: Version,
}

/// MQTT quality of service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Qos {
    /// At most once (0): `order`, `instantActions`, `state`, `visualization`, `factsheet`.
    AtMostOnce,
    /// At least once (1): `connection`.
    AtLeastOnce,
}

/// A message to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Publish {
    /// Which of the vehicle's topics.
    pub topic: Topic,
    /// The full topic name.
    pub name: String,
    /// Quality of service.
    pub qos: Qos,
    /// Retained by the broker.
    pub retain: bool,
    /// JSON.
    pub payload: Vec<u8>,
}

/// A request for the robot's session.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionRequest {
    /// Upload these waypoints (mm; the robot's position first).
    Upload(Vec<Point>),
    /// Send this command.
    Command(Command),
}

/// The session's answer to a [`SessionRequest`].
#[derive(Debug, Clone, PartialEq)]
pub enum SessionReply {
    /// The upload started, with this mission id, or why not.
    Uploaded(Result<MissionId, String>),
    /// How the command ended (and why, unless done), or why it was not sent.
    Commanded(Result<(Ending, Option<String>), String>),
}

/// What the vehicle decided.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Publish a message.
    Publish(Publish),
    /// Hand a request to the session; its reply comes back with `token`.
    Session {
        /// Matches the reply to the request.
        token: u64,
        /// The request.
        request: SessionRequest,
    },
}

/// Where the current segment of the order stands.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Nothing to drive, or waiting for the robot.
    Idle,
    /// Upload requested.
    Uploading { token: u64, segment: Segment },
    /// Upload running; the robot will hold `mission`.
    Loading {
        mission: MissionId,
        segment: Segment,
    },
    /// Start requested.
    Starting {
        mission: MissionId,
        token: u64,
        segment: Segment,
    },
    /// The robot drives `mission`; `traversed` of the segment's nodes are behind it.
    Driving {
        mission: MissionId,
        segment: Segment,
        traversed: usize,
    },
}

/// What a command the vehicle sent is for.
#[derive(Debug, Clone, PartialEq)]
enum Pending {
    /// The start of the current segment.
    Start,
    /// An instant action's command.
    Action { action_id: String, kind: ActionKind },
    /// A pause the vehicle sent by itself (a start that raced a `startPause`).
    Hold,
}

#[derive(Debug, Clone, PartialEq)]
enum ActionKind {
    Pause,
    Resume,
    Cancel,
    SetPose { last_node_id: Option<String> },
}

/// What of the robot's status matters beyond its pose.
#[derive(Debug, Clone, PartialEq)]
struct Relevant {
    link: LinkState,
    connected: bool,
    positioned: bool,
    mission_id: Option<MissionId>,
    state: MissionStateView,
    reason: Option<String>,
    target: Option<u16>,
    upload: Option<(MissionId, UploadState)>,
    capacity: Option<u16>,
    params: waylink_protocol::ControllerParams,
}

impl Relevant {
    fn of(view: &RobotView) -> Self {
        Self {
            link: view.link,
            connected: view.connected(),
            positioned: view.pose.is_some(),
            mission_id: view.mission_id,
            state: view.mission_state,
            reason: view.mission_reason.clone(),
            target: view.target,
            upload: view.upload.as_ref().map(|(id, state, _)| (*id, *state)),
            capacity: view.capacity,
            params: view.params,
        }
    }
}

/// Counters of the `headerId` of each topic published but `connection`, whose ids follow the
/// broker connections ([`connection_header_id`]).
#[derive(Debug, Default)]
struct HeaderIds {
    state: u32,
    visualization: u32,
    factsheet: u32,
}

impl HeaderIds {
    fn next(&mut self, topic: Topic) -> u32 {
        let counter = match topic {
            Topic::State => &mut self.state,
            Topic::Visualization => &mut self.visualization,
            _ => &mut self.factsheet,
        };
        let id = *counter;
        *counter = counter.wrapping_add(1);
        id
    }
}

/// The `headerId` of a `connection` message in `state` during broker connection `connection`
/// (counted from 0): ONLINE 2c, the will (CONNECTIONBROKEN, fixed when the connection is made)
/// 2c + 1, OFFLINE 2c + 2. The will so follows the ONLINE it stands for, and an OFFLINE or the
/// next connection's ONLINE follows the will, whether the broker published it or not (a headerId
/// counts messages sent, "not necessarily received").
fn connection_header_id(connection: u32, state: ConnectionState) -> u32 {
    let offset = match state {
        ConnectionState::Online => 0,
        ConnectionState::Connectionbroken => 1,
        ConnectionState::Offline => 2,
    };
    connection.wrapping_mul(2).wrapping_add(offset)
}

/// The `connection` message in `state` of broker connection `connection` at `now` (the
/// shell's milliseconds; `epoch_unix_ms` the wall clock at 0), as published or set as the will.
pub fn connection_message(
    config: &VehicleConfig,
    epoch_unix_ms: u64,
    now: u64,
    connection: u32,
    state: ConnectionState,
) -> Publish {
    let message = Connection {
        header: Header {
            header_id: connection_header_id(connection, state),
            timestamp: messages::timestamp(epoch_unix_ms + now),
            version: config.version.as_str().into(),
            manufacturer: config.manufacturer.clone(),
            serial_number: config.serial_number.clone(),
        },
        connection_state: state,
    };
    let topics = Topics::new(&config.manufacturer, &config.serial_number);
    Publish {
        topic: Topic::Connection,
        name: topics.of(Topic::Connection),
        qos: Qos::AtLeastOnce,
        retain: true,
        payload: serde_json::to_vec(&message).unwrap_or_default(),
    }
}

/// One robot's gateway state machine.
pub struct Vehicle {
    config: VehicleConfig,
    topics: Topics,
    epoch_unix_ms: u64,
    now: u64,
    view: RobotView,
    relevant: Relevant,
    broker: bool,
    order: Option<ActiveOrder>,
    /// lastNodeId and lastNodeSequenceId without an order (set by `initPosition`).
    last_node: (String, u32),
    phase: Phase,
    paused: bool,
    /// A pause came while the start was under way: pause the robot once it runs.
    hold_after_start: bool,
    actions: ActionStates,
    errors: Vec<Error>,
    pending: HashMap<u64, Pending>,
    next_token: u64,
    header_ids: HeaderIds,
    /// Broker connections made so far.
    connections: u32,
    state_due: bool,
    factsheet_due: bool,
    next_state_at: u64,
    next_visualization_at: u64,
    outputs: Vec<Output>,
}

impl Vehicle {
    /// A vehicle with `config`; `epoch_unix_ms` is the wall clock at time 0.
    pub fn new(config: VehicleConfig, epoch_unix_ms: u64) -> Self {
        let view = RobotView::unknown();
        Self {
            topics: Topics::new(&config.manufacturer, &config.serial_number),
            config,
            epoch_unix_ms,
            now: 0,
            relevant: Relevant::of(&view),
            view,
            broker: false,
            order: None,
            last_node: (String::new(), 0),
            phase: Phase::Idle,
            paused: false,
            hold_after_start: false,
            actions: ActionStates::default(),
            errors: Vec::new(),
            pending: HashMap::new(),
            next_token: 1,
            header_ids: HeaderIds::default(),
            connections: 0,
            state_due: false,
            factsheet_due: false,
            next_state_at: 0,
            next_visualization_at: 0,
            outputs: Vec::new(),
        }
    }

    /// The vehicle's topics.
    pub fn topics(&self) -> &Topics {
        &self.topics
    }

    /// The topics to subscribe to: this vehicle's `order` and `instantActions`, nothing else.
    pub fn subscriptions(&self) -> [String; 2] {
        [
            self.topics.of(Topic::Order),
            self.topics.of(Topic::InstantActions),
        ]
    }

    fn header(&mut self, topic: Topic) -> Header {
        Header {
            header_id: self.header_ids.next(topic),
            timestamp: messages::timestamp(self.epoch_unix_ms + self.now),
            version: self.config.version.as_str().into(),
            manufacturer: self.config.manufacturer.clone(),
            serial_number: self.config.serial_number.clone(),
        }
    }

    fn publish(&mut self, topic: Topic, payload: &impl serde::Serialize) {
        let (qos, retain) = match topic {
            Topic::Connection => (Qos::AtLeastOnce, true),
            Topic::Factsheet => (Qos::AtMostOnce, true),
            _ => (Qos::AtMostOnce, false),
        };
        match serde_json::to_vec(payload) {
            Ok(payload) => self.outputs.push(Output::Publish(Publish {
                topic,
                name: self.topics.of(topic),
                qos,
                retain,
                payload,
            })),
            Err(error) => tracing::error!(%error, topic = topic.name(), "cannot encode"),
        }
    }

    /// The `connection` message in `state` of the current broker connection at `now`.
    pub fn connection(&mut self, now: u64, state: ConnectionState) -> Publish {
        self.now = now;
        let connection = self.connections.saturating_sub(1);
        connection_message(&self.config, self.epoch_unix_ms, now, connection, state)
    }

    /// The broker accepted the connection at `now`: ONLINE, the factsheet and the state are
    /// published again.
    pub fn on_connected(&mut self, now: u64) {
        self.now = now;
        self.broker = true;
        self.connections = self.connections.wrapping_add(1);
        let online = self.connection(now, ConnectionState::Online);
        self.outputs.push(Output::Publish(online));
        self.factsheet_due = true;
        self.state_due = true;
        self.next_visualization_at = now;
    }

    /// The broker connection was lost: nothing is published until it is back.
    pub fn on_disconnected(&mut self) {
        self.broker = false;
    }

    /// A publish the shell could not hand to the MQTT client (its queue was full): the state
    /// and the factsheet are published again with the next outputs.
    pub fn on_publish_dropped(&mut self, topic: Topic) {
        match topic {
            Topic::State => self.state_due = true,
            Topic::Factsheet => self.factsheet_due = true,
            _ => {}
        }
    }

    /// True while connected to the broker.
    pub fn broker_connected(&self) -> bool {
        self.broker
    }

    /// A message arrived at `now` on topic `name`.
    pub fn on_message(&mut self, now: u64, name: &str, payload: &[u8]) {
        self.now = now;
        match self.topics.incoming(name) {
            Some(Topic::Order) => self.on_order(payload),
            Some(Topic::InstantActions) => self.on_instant_actions(payload),
            _ => tracing::debug!(topic = name, "message on a topic not subscribed to"),
        }
        self.advance();
        self.state_due = true;
    }

    /// The robot's session status at `now`.
    pub fn on_status(&mut self, now: u64, view: RobotView) {
        self.now = now;
        let relevant = Relevant::of(&view);
        let changed = relevant != self.relevant;
        if relevant.params != self.relevant.params || relevant.capacity != self.relevant.capacity {
            self.factsheet_due = true;
        }
        self.view = view;
        if changed {
            self.relevant = relevant;
            self.advance();
            self.state_due = true;
        }
    }

    /// The session's reply to request `token`, at `now`.
    pub fn on_reply(&mut self, now: u64, token: u64, reply: SessionReply) {
        self.now = now;
        match reply {
            SessionReply::Uploaded(result) => self.on_uploaded(token, result),
            SessionReply::Commanded(result) => {
                if let Some(pending) = self.pending.remove(&token) {
                    self.on_commanded(pending, result);
                }
            }
        }
        self.advance();
        self.state_due = true;
    }

    /// The timers at `now`: visualization at its rate, the state at least every 30 s.
    pub fn on_tick(&mut self, now: u64) {
        self.now = now;
        if !self.broker {
            return;
        }
        if now >= self.next_visualization_at {
            let message = Visualization {
                header: self.header(Topic::Visualization),
                agv_position: Some(agv_position(&self.view, &self.config.map_id)),
                velocity: Some(state::velocity(&self.view)),
            };
            self.publish(Topic::Visualization, &message);
            self.next_visualization_at = (self.next_visualization_at
                + self.config.visualization_ms)
                .max(now + self.config.visualization_ms / 2);
        }
        if now >= self.next_state_at {
            self.state_due = true;
        }
    }

    /// When [`on_tick`](Self::on_tick) must run next, if nothing arrives before.
    pub fn next_deadline(&self) -> Option<u64> {
        self.broker
            .then(|| self.next_visualization_at.min(self.next_state_at))
    }

    /// What was decided since the last call: the state and factsheet, if due, come last.
    pub fn take_outputs(&mut self) -> Vec<Output> {
        if self.broker && self.factsheet_due {
            self.factsheet_due = false;
            let header = self.header(Topic::Factsheet);
            let sheet = state::factsheet(
                header,
                &self.view.params,
                self.view.capacity,
                self.config.visualization_ms as f64 / 1000.0,
            )
            .in_version(self.config.version);
            self.publish(Topic::Factsheet, &sheet);
        }
        if self.broker && self.state_due {
            self.state_due = false;
            self.next_state_at = self.now + STATE_INTERVAL_MS;
            let state = self.state();
            self.publish(Topic::State, &state);
        }
        std::mem::take(&mut self.outputs)
    }

    /// The state message now (taking a header id).
    pub fn state(&mut self) -> State {
        let header = self.header(Topic::State);
        let (order_id, order_update_id, last, node_states, edge_states) = match &self.order {
            Some(order) => (
                order.order_id.clone(),
                order.order_update_id,
                (order.last.node_id.clone(), order.last.sequence_id),
                order.node_states(),
                order.edge_states(),
            ),
            None => (
                String::new(),
                0,
                self.last_node.clone(),
                Vec::new(),
                Vec::new(),
            ),
        };
        let mut errors: Vec<Error> = link_error(&self.view).into_iter().collect();
        errors.extend(self.errors.iter().cloned());
        State {
            header,
            order_id,
            order_update_id,
            last_node_id: last.0,
            last_node_sequence_id: last.1,
            node_states,
            edge_states,
            agv_position: Some(agv_position(&self.view, &self.config.map_id)),
            velocity: Some(state::velocity(&self.view)),
            driving: self.view.driving(),
            paused: Some(self.paused || self.view.mission_state == MissionStateView::Paused),
            new_base_request: None,
            action_states: self.actions.list(),
            battery_state: state::battery(),
            operating_mode: OperatingMode::Automatic,
            errors,
            information: Some(state::information(&self.view)),
            safety_state: state::safety(),
        }
        .in_version(self.config.version)
    }

    fn push_error(&mut self, error: Error) {
        tracing::info!(
            robot = %self.config.serial_number,
            error = %error.error_type,
            description = error.error_description.as_deref().unwrap_or(""),
            "VDA 5050 error"
        );
        if self.errors.len() >= MAX_ERRORS - 1 {
            self.errors.remove(0);
        }
        self.errors.push(error);
    }

    fn refuse(&mut self, refusal: Refusal) {
        self.push_error(refusal.into_error());
    }

    fn request(&mut self, request: SessionRequest) -> u64 {
        let token = self.next_token;
        self.next_token += 1;
        self.outputs.push(Output::Session { token, request });
        token
    }

    fn command(&mut self, command: Command, pending: Pending) {
        let token = self.request(SessionRequest::Command(command));
        self.pending.insert(token, pending);
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            map_id: self.config.map_id.clone(),
            d_t_mm: f64::from(self.view.params.d_t),
            v_max_mm_s: f64::from(self.view.params.v_max),
            omega_max: f64::from(self.view.params.omega_max),
            height_m: ROBOT_HEIGHT_M,
        }
    }

    fn on_order(&mut self, payload: &[u8]) {
        let order: Order = match parse("order", payload) {
            Ok(order) => order,
            Err(refusal) => return self.refuse(refusal),
        };
        let checked = check_header(
            &order.header,
            &self.config.manufacturer,
            &self.config.serial_number,
            self.config.version,
        )
        .and_then(|()| check_order(&order, &self.capabilities()));
        let checked = match checked {
            Ok(checked) => checked,
            Err(refusal) => return self.refuse(refusal.with("topic", "order")),
        };
        let refs = |r: Refusal| {
            r.with("topic", "order")
                .with("orderId", order.order_id.clone())
                .with("orderUpdateId", order.order_update_id.to_string())
        };
        if let Some(current) = self
            .order
            .as_mut()
            .filter(|o| o.order_id == checked.order_id)
        {
            if checked.order_update_id < current.order_update_id {
                let text = format!(
                    "update {} of order {} is older than update {}, which the vehicle holds",
                    checked.order_update_id, current.order_id, current.order_update_id
                );
                return self.refuse(refs(Refusal::new(ORDER_UPDATE_ERROR, text)));
            }
            if checked.order_update_id == current.order_update_id {
                tracing::debug!(order = %current.order_id, "order update received twice: ignored");
                return;
            }
            let capacity = self.view.capacity.map_or(usize::MAX, usize::from);
            let base = current.base_len + checked.base_len;
            if base > capacity {
                let text = format!(
                    "the base would hold {base} nodes ahead of the robot, more than the {capacity} waypoints it holds"
                );
                return self.refuse(refs(Refusal::new(ORDER_UPDATE_ERROR, text)));
            }
            match current.stitch(checked) {
                Ok(()) => {
                    tracing::info!(robot = %self.config.serial_number, order = %order.order_id, update = order.order_update_id, "order update accepted")
                }
                Err(refusal) => self.refuse(refusal.with("topic", "order")),
            }
            return;
        }
        if let Err(refusal) = self.can_begin(&checked) {
            return self.refuse(refs(refusal));
        }
        tracing::info!(robot = %self.config.serial_number, order = %checked.order_id, nodes = checked.nodes.len(), "order accepted");
        self.errors.clear();
        self.actions.on_new_order();
        self.order = Some(ActiveOrder::new(checked));
        self.phase = Phase::Idle;
    }

    /// Whether a new order can begin: nothing else running, the robot there and able.
    fn can_begin(&self, order: &super::order::CheckedOrder) -> Result<(), Refusal> {
        if let Some(current) = self.order.as_ref().filter(|o| o.is_open() && !o.cancelled) {
            return Err(Refusal::new(
                ORDER_ERROR,
                format!(
                    "order {} is still being executed: cancel it (cancelOrder) or update it with orderId {}",
                    current.order_id, current.order_id
                ),
            ));
        }
        if self.phase != Phase::Idle
            || self.pending.values().any(|p| {
                matches!(
                    p,
                    Pending::Action {
                        kind: ActionKind::Cancel,
                        ..
                    }
                )
            })
        {
            return Err(Refusal::new(
                ORDER_ERROR,
                "the vehicle is still stopping its previous order: try again when cancelOrder has finished",
            ));
        }
        if !self.view.connected() {
            return Err(Refusal::new(
                ORDER_ERROR,
                format!(
                    "the robot is not connected ({}): nothing was sent to it",
                    self.view
                        .link_reason
                        .as_deref()
                        .unwrap_or(self.view.link.as_str())
                ),
            ));
        }
        if matches!(
            self.view.mission_state,
            MissionStateView::Running | MissionStateView::Paused | MissionStateView::Uploading
        ) {
            return Err(Refusal::new(
                ORDER_ERROR,
                "the robot is busy with a mission given outside VDA 5050: stop it first",
            ));
        }
        let Some((x, y, _)) = self.view.pose else {
            return Err(Refusal::new(
                NO_ROUTE_ERROR,
                "the robot has not reported its position yet, so the first node cannot be checked",
            ));
        };
        let first = order.first();
        let at = first
            .at_mm
            .expect("the first node is released and has a position");
        let distance = (at.x - x).hypot(at.y - y);
        let start = self
            .config
            .start_distance_mm
            .map_or(f64::from(self.view.params.d_t), f64::from);
        let limit = first.deviation_mm.unwrap_or(0.0).max(start);
        if distance > limit {
            return Err(Refusal::new(
                NO_ROUTE_ERROR,
                format!(
                    "the robot stands {:.3} m from the first node {}, farther than the {:.3} m it may: the first node must be where the vehicle is",
                    distance / 1000.0,
                    first.state.node_id,
                    limit / 1000.0
                ),
            )
            .with("nodeId", first.state.node_id.clone()));
        }
        let capacity = usize::from(self.view.capacity.unwrap_or(0));
        if order.base_len > capacity {
            return Err(Refusal::new(
                ORDER_ERROR,
                format!(
                    "the base has {} nodes, more than the {capacity} waypoints the robot holds",
                    order.base_len
                ),
            ));
        }
        Ok(())
    }

    fn on_instant_actions(&mut self, payload: &[u8]) {
        let message: InstantActions = match parse("instantActions", payload) {
            Ok(message) => message,
            Err(refusal) => return self.refuse(refusal),
        };
        if let Err(refusal) = check_header(
            &message.header,
            &self.config.manufacturer,
            &self.config.serial_number,
            self.config.version,
        ) {
            return self.refuse(refusal.with("topic", "instantActions"));
        }
        if message.actions.len() > MAX_INSTANT_ACTIONS {
            let text = format!(
                "{} instant actions in one message, more than the {MAX_INSTANT_ACTIONS} taken: none was carried out",
                message.actions.len()
            );
            return self.refuse(
                Refusal::new(VALIDATION_ERROR, text)
                    .with("topic", "instantActions")
                    .with("headerId", message.header.header_id.to_string()),
            );
        }
        for action in &message.actions {
            if let Err(text) = check_action_limits(action) {
                self.refuse(
                    Refusal::new(VALIDATION_ERROR, text)
                        .with("topic", "instantActions")
                        .with("headerId", message.header.header_id.to_string()),
                );
                continue;
            }
            if !self.actions.add(action) {
                continue;
            }
            match InstantAction::parse(action, &self.config.map_id) {
                Ok(instant) => self.carry_out(&action.action_id, instant),
                Err(reason) => {
                    self.actions
                        .set(&action.action_id, ActionStatus::Failed, Some(reason));
                }
            }
        }
    }

    fn finish(&mut self, action_id: &str, result: Option<String>) {
        self.actions.set(action_id, ActionStatus::Finished, result);
    }

    fn fail(&mut self, action_id: &str, reason: String) {
        self.actions
            .set(action_id, ActionStatus::Failed, Some(reason));
    }

    fn run_command(&mut self, action_id: &str, command: Command, kind: ActionKind) {
        self.actions.set(action_id, ActionStatus::Running, None);
        let pending = Pending::Action {
            action_id: action_id.to_string(),
            kind,
        };
        self.command(command, pending);
    }

    fn carry_out(&mut self, action_id: &str, action: InstantAction) {
        match action {
            InstantAction::StartPause => {
                self.paused = true;
                if self.view.mission_state == MissionStateView::Running {
                    self.run_command(action_id, Command::Pause, ActionKind::Pause);
                } else {
                    self.hold_after_start = matches!(self.phase, Phase::Starting { .. });
                    self.finish(action_id, None);
                }
            }
            InstantAction::StopPause => {
                self.paused = false;
                if self.view.mission_state == MissionStateView::Paused {
                    self.run_command(action_id, Command::Resume, ActionKind::Resume);
                } else {
                    self.finish(action_id, None);
                }
            }
            InstantAction::CancelOrder => {
                let Some(order) = self.order.as_mut().filter(|o| !o.cancelled && o.is_open())
                else {
                    let reason = "no order to cancel".to_string();
                    self.fail(action_id, reason.clone());
                    let error = Error {
                        error_type: "noOrderToCancel".into(),
                        error_references: vec![ErrorReference::new("actionId", action_id)],
                        error_description: Some(reason),
                        error_hint: None,
                        error_level: ErrorLevel::Warning,
                    };
                    self.push_error(error);
                    return;
                };
                tracing::info!(robot = %self.config.serial_number, order = %order.order_id, "order cancelled");
                // What is left of the order is dropped once the robot stands (the stop's
                // answer): the specification deletes the order after the vehicle has stopped,
                // and a master takes empty nodeStates for the order's end.
                order.cancelled = true;
                self.phase = Phase::Idle;
                self.hold_after_start = false;
                self.pending.retain(|_, p| *p != Pending::Start);
                self.run_command(action_id, Command::Stop, ActionKind::Cancel);
            }
            InstantAction::InitPosition {
                x_mm,
                y_mm,
                theta,
                last_node_id,
            } => {
                if self.order.as_ref().is_some_and(ActiveOrder::is_open) || self.view.driving() {
                    self.fail(
                        action_id,
                        "the vehicle executes an order: cancel it before setting its position"
                            .into(),
                    );
                    return;
                }
                let pose = Pose {
                    x: x_mm as f32,
                    y: y_mm as f32,
                    theta: theta as f32,
                };
                self.run_command(
                    action_id,
                    Command::SetPose(pose),
                    ActionKind::SetPose { last_node_id },
                );
            }
            InstantAction::StateRequest => {
                self.finish(action_id, None);
                self.state_due = true;
            }
            InstantAction::FactsheetRequest => {
                self.finish(action_id, None);
                self.factsheet_due = true;
            }
        }
    }

    fn on_commanded(&mut self, pending: Pending, result: Result<(Ending, Option<String>), String>) {
        match pending {
            Pending::Start => {
                if let Phase::Starting { .. } = self.phase {
                    match result {
                        Ok((Ending::Done, _)) => {}
                        Ok((_, detail)) => self.fail_order(
                            "orderStartFailed",
                            format!("the robot did not start: {}", detail.unwrap_or_default()),
                        ),
                        Err(reason) => self.fail_order(
                            "orderStartFailed",
                            format!("the start was not sent: {reason}"),
                        ),
                    }
                }
            }
            Pending::Hold => {}
            Pending::Action { action_id, kind } => {
                if kind == ActionKind::Cancel
                    && let Some(order) = self.order.as_mut()
                {
                    order.abandon();
                }
                let ended = match (&kind, result) {
                    (_, Ok((Ending::Done, _))) => Ok(()),
                    // A stop or a pause the robot refuses leaves it standing: what was asked.
                    (ActionKind::Cancel | ActionKind::Pause, Ok((Ending::Refused, _))) => Ok(()),
                    (_, Ok((_, detail))) => Err(detail.unwrap_or_else(|| "refused".into())),
                    (_, Err(reason)) => Err(reason),
                };
                match ended {
                    Ok(()) => {
                        if let ActionKind::SetPose { last_node_id } = kind {
                            self.set_last_node(last_node_id);
                        }
                        self.finish(&action_id, None);
                    }
                    Err(reason) => {
                        let reason = match kind {
                            ActionKind::Cancel => format!(
                                "{reason}; the robot's failsafe stops it once the link is silent"
                            ),
                            ActionKind::Pause => {
                                self.paused = false;
                                reason
                            }
                            _ => reason,
                        };
                        self.fail(&action_id, reason);
                    }
                }
            }
        }
    }

    fn set_last_node(&mut self, id: Option<String>) {
        let Some(id) = id else { return };
        match self.order.as_mut() {
            Some(order) => {
                order.last = NodeState {
                    node_id: id,
                    sequence_id: 0,
                    node_description: None,
                    released: true,
                    node_position: None,
                }
            }
            None => self.last_node = (id, 0),
        }
    }

    fn on_uploaded(&mut self, token: u64, result: Result<MissionId, String>) {
        let Phase::Uploading {
            token: expected,
            segment,
        } = &self.phase
        else {
            return;
        };
        if *expected != token {
            return;
        }
        match result {
            Ok(mission) => {
                self.phase = Phase::Loading {
                    mission,
                    segment: segment.clone(),
                };
            }
            Err(reason) => self.fail_order(
                "orderUploadFailed",
                format!("the mission could not be uploaded: {reason}"),
            ),
        }
    }

    /// The order cannot go on: what is left is dropped, with an error saying why.
    fn fail_order(&mut self, error_type: &str, description: String) {
        let mut references = Vec::new();
        if let Some(order) = self.order.as_mut() {
            references.push(ErrorReference::new("orderId", order.order_id.clone()));
            if let Some(next) = order.nodes.front() {
                references.push(ErrorReference::new("nodeId", next.state.node_id.clone()));
            }
            order.abandon();
        }
        tracing::warn!(robot = %self.config.serial_number, error = error_type, %description, "order failed");
        self.phase = Phase::Idle;
        self.push_error(Error {
            error_type: error_type.to_string(),
            error_references: references,
            error_description: Some(description),
            error_hint: Some("send a new order from where the robot stands".into()),
            error_level: ErrorLevel::Warning,
        });
    }

    fn traverse(&mut self, count: usize) {
        if let Some(order) = self.order.as_mut() {
            order.traverse(count);
        }
    }

    /// Moves the order on as far as the robot's status allows.
    fn advance(&mut self) {
        loop {
            let before = self.phase.clone();
            self.step();
            if self.phase == before {
                break;
            }
        }
        if self.hold_after_start
            && matches!(self.phase, Phase::Driving { .. })
            && self.view.mission_state == MissionStateView::Running
        {
            self.hold_after_start = false;
            if self.paused {
                self.command(Command::Pause, Pending::Hold);
            }
        }
    }

    fn step(&mut self) {
        let view = &self.view;
        match self.phase.clone() {
            Phase::Idle => {
                let Some(order) = self.order.as_ref() else {
                    return;
                };
                if order.base_len == 0
                    || order.cancelled
                    || !view.connected()
                    || matches!(
                        view.mission_state,
                        MissionStateView::Running
                            | MissionStateView::Paused
                            | MissionStateView::Uploading
                    )
                {
                    return;
                }
                let Some((x, y, _)) = view.pose else { return };
                let Some(segment) = order.next_segment(Point { x, y }) else {
                    return;
                };
                self.traverse(segment.traversed_at[0]);
                if segment.points.len() < 2 {
                    return;
                }
                let points = segment.points.clone();
                let token = self.request(SessionRequest::Upload(points));
                let traversed = segment.traversed_at[0];
                let mut segment = segment;
                for reached in &mut segment.traversed_at {
                    *reached -= traversed;
                }
                self.phase = Phase::Uploading { token, segment };
            }
            Phase::Uploading { .. } => {}
            Phase::Loading { mission, segment } => {
                let Some((id, state, error)) = view.upload.clone() else {
                    return;
                };
                if id != mission {
                    return;
                }
                match state {
                    UploadState::Uploading => {}
                    UploadState::Failed => self.fail_order(
                        "orderUploadFailed",
                        format!(
                            "the upload of mission {mission} failed: {}",
                            error.unwrap_or_default()
                        ),
                    ),
                    UploadState::Completed => {
                        if view.mission_id == Some(mission) && !self.paused {
                            let token = self.request(SessionRequest::Command(Command::Start));
                            self.pending.insert(token, Pending::Start);
                            self.phase = Phase::Starting {
                                mission,
                                token,
                                segment,
                            };
                        }
                    }
                }
            }
            Phase::Starting {
                mission, segment, ..
            } => {
                // The robot holds the fresh mission Ready until it starts; any later state
                // (even Completed, for a short one whose run the status did not show) means it
                // did.
                if view.mission_id == Some(mission)
                    && !matches!(
                        view.mission_state,
                        MissionStateView::Ready
                            | MissionStateView::Uploading
                            | MissionStateView::None
                    )
                {
                    self.phase = Phase::Driving {
                        mission,
                        segment,
                        traversed: 0,
                    };
                }
            }
            Phase::Driving {
                mission,
                segment,
                traversed,
            } => self.drive(mission, segment, traversed),
        }
    }

    fn drive(&mut self, mission: MissionId, segment: Segment, traversed: usize) {
        let view = &self.view;
        if !view.connected() {
            return;
        }
        if view.mission_id != Some(mission) {
            let text = format!(
                "the robot no longer holds mission {mission}: another mission was given to it outside VDA 5050"
            );
            return self.fail_order("robotMissionReplaced", text);
        }
        let last = segment.traversed_at.len() - 1;
        let reached = match view.mission_state {
            // The last node is traversed when the robot says the mission completed: its
            // last frame while driving, with the pose it stopped at, already names no target.
            MissionStateView::Running | MissionStateView::Paused => {
                let target = usize::from(view.target.unwrap_or(1)).clamp(1, last);
                segment.traversed_at[target - 1]
            }
            MissionStateView::Completed => segment.traversed_at[last],
            state => {
                let reason = view.mission_reason.clone().unwrap_or_default();
                let (error_type, text) = match state {
                    MissionStateView::Aborted if reason.starts_with("failsafe") => {
                        ("robotFailsafe", reason)
                    }
                    MissionStateView::Stalled => ("robotStalled", reason),
                    MissionStateView::Interrupted => ("robotInterrupted", reason),
                    _ => (
                        "robotStopped",
                        format!("the robot stopped driving the order outside VDA 5050 ({reason})"),
                    ),
                };
                return self.fail_order(error_type, text);
            }
        };
        let completed = view.mission_state == MissionStateView::Completed;
        if reached > traversed {
            self.traverse(reached - traversed);
        }
        self.phase = if completed {
            Phase::Idle
        } else {
            Phase::Driving {
                mission,
                segment,
                traversed: reached.max(traversed),
            }
        };
    }
}
