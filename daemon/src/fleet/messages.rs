//! The VDA 5050 2.1.0 messages (and what 2.0.0 leaves out of them), as serde types named after the specification's objects and
//! fields (camelCase on the wire, enumerations in upper case). Incoming messages (`order`,
//! `instantActions`) ignore fields the specification does not define; every optional field
//! the specification does define is read, so that an order using one Waylink cannot honour
//! is refused rather than silently half-done. Units are the wire's: metres, radians, seconds.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The protocol version a vehicle speaks: every message it publishes carries it and follows
/// its schemas.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Version {
    /// 2.0.0: no `errorHint`, no `vehicleConfig` in the factsheet, and a node position in the
    /// state with a `theta` (so the state leaves node positions out; they are optional).
    V2_0,
    /// 2.1.0.
    #[default]
    V2_1,
}

impl Version {
    /// Every version, oldest first.
    pub const ALL: [Version; 2] = [Version::V2_0, Version::V2_1];

    /// As the header's `version` writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Version::V2_0 => "2.0.0",
            Version::V2_1 => "2.1.0",
        }
    }
}

impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Version {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        Version::ALL
            .into_iter()
            .find(|v| v.as_str() == text)
            .ok_or_else(|| {
                format!("`{text}` is not a VDA 5050 version Waylink speaks (2.0.0 or 2.1.0)")
            })
    }
}
/// The interface name, the first level of every topic.
pub const INTERFACE: &str = "uagv";
/// The major version level of every topic.
pub const MAJOR_VERSION: &str = "v2";

/// The header every message starts with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Header {
    /// Counted per topic by the sender, from 0.
    pub header_id: u32,
    /// ISO 8601, UTC.
    pub timestamp: String,
    /// Protocol version, `2.1.0` or `2.0.0`.
    pub version: String,
    /// The vehicle's manufacturer.
    pub manufacturer: String,
    /// The vehicle's serial number.
    pub serial_number: String,
}

/// `order`: nodes and edges to traverse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Order {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Order identification.
    pub order_id: String,
    /// Update of the order, unique per `orderId`.
    pub order_update_id: u32,
    /// Zone set to use.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zone_set_id: Option<String>,
    /// Nodes in traversal order.
    pub nodes: Vec<Node>,
    /// Edges in traversal order (one fewer than the nodes).
    pub edges: Vec<Edge>,
}

/// A node of an order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Node {
    /// Node identification.
    pub node_id: String,
    /// Place in the order's sequence of nodes and edges.
    pub sequence_id: u32,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node_description: Option<String>,
    /// Part of the base (true) or of the horizon.
    pub released: bool,
    /// Where the node is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node_position: Option<NodePosition>,
    /// Actions on the node.
    pub actions: Vec<Action>,
}

/// A node's position on a map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct NodePosition {
    /// X, m.
    pub x: f64,
    /// Y, m.
    pub y: f64,
    /// Heading the vehicle must take on the node, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// Radius within which the node counts as traversed, m (0: the vehicle's own tolerance).
    #[serde(
        default,
        rename = "allowedDeviationXY",
        skip_serializing_if = "Option::is_none"
    )]
    pub allowed_deviation_xy: Option<f64>,
    /// Tolerance of `theta`, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub allowed_deviation_theta: Option<f64>,
    /// The map the position is on.
    pub map_id: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_description: Option<String>,
}

/// An edge of an order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Edge {
    /// Edge identification.
    pub edge_id: String,
    /// Place in the order's sequence of nodes and edges.
    pub sequence_id: u32,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge_description: Option<String>,
    /// Part of the base (true) or of the horizon.
    pub released: bool,
    /// The node it leaves.
    pub start_node_id: String,
    /// The node it reaches.
    pub end_node_id: String,
    /// Highest speed allowed on it, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<f64>,
    /// Highest vehicle height allowed on it, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_height: Option<f64>,
    /// Lowest height of the load handling device on it, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_height: Option<f64>,
    /// Heading the vehicle must keep on it, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<f64>,
    /// `GLOBAL` or `TANGENTIAL`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_type: Option<String>,
    /// Direction at junctions for line-guided vehicles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<String>,
    /// Whether the vehicle may rotate on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_allowed: Option<bool>,
    /// Highest rotation speed allowed on it, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rotation_speed: Option<f64>,
    /// A NURBS trajectory (read only to refuse it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Value>,
    /// Length of the path, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<f64>,
    /// Corridor the vehicle may deviate into (read only to refuse it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corridor: Option<Value>,
    /// Actions on the edge.
    pub actions: Vec<Action>,
}

/// An action, on a node or an edge or sent as an instant action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Action {
    /// What to do.
    pub action_type: String,
    /// Its identification, reported back in `actionStates`.
    pub action_id: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_description: Option<String>,
    /// What else may happen while it runs.
    pub blocking_type: BlockingType,
    /// Its parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_parameters: Option<Vec<ActionParameter>>,
}

/// What may run beside an action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum BlockingType {
    /// Driving and other actions.
    None,
    /// Other actions, no driving.
    Soft,
    /// Nothing else.
    Hard,
}

/// A parameter of an action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionParameter {
    /// Its name.
    pub key: String,
    /// Its value, any JSON type.
    pub value: Value,
}

/// `instantActions`: actions to carry out now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct InstantActions {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// The actions: `actions` in the published 2.0.0 and 2.1.0 schemas, `instantActions` in the
    /// drafts before 2.0.0, which some masters still send (docs/FLEET.md).
    #[serde(alias = "instantActions")]
    pub actions: Vec<Action>,
}

/// `state`: everything about the vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct State {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Current or last order, `""` if none.
    pub order_id: String,
    /// Its latest accepted update, 0 if none.
    pub order_update_id: u32,
    /// Last node traversed, `""` if none.
    pub last_node_id: String,
    /// Its sequence id, 0 if none.
    pub last_node_sequence_id: u32,
    /// Nodes still to traverse.
    pub node_states: Vec<NodeState>,
    /// Edges still to traverse.
    pub edge_states: Vec<EdgeState>,
    /// Where the vehicle is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agv_position: Option<AgvPosition>,
    /// How fast it moves, in its own frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Velocity>,
    /// Driving or rotating.
    pub driving: bool,
    /// Paused by an instant action or on the vehicle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paused: Option<bool>,
    /// Near the end of the base: send more.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub new_base_request: Option<bool>,
    /// States of the order's and the instant actions.
    pub action_states: Vec<ActionState>,
    /// Battery.
    pub battery_state: BatteryState,
    /// Who is in control.
    pub operating_mode: OperatingMode,
    /// Active errors.
    pub errors: Vec<Error>,
    /// Information for visualisation and debugging.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub information: Option<Vec<Info>>,
    /// Safety.
    pub safety_state: SafetyState,
}

/// A node still to traverse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct NodeState {
    /// Node identification.
    pub node_id: String,
    /// Its sequence id.
    pub sequence_id: u32,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node_description: Option<String>,
    /// Base (true) or horizon.
    pub released: bool,
    /// Where it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node_position: Option<NodePosition>,
}

/// An edge still to traverse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct EdgeState {
    /// Edge identification.
    pub edge_id: String,
    /// Its sequence id.
    pub sequence_id: u32,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge_description: Option<String>,
    /// Base (true) or horizon.
    pub released: bool,
}

/// The vehicle's position on a map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct AgvPosition {
    /// X, m.
    pub x: f64,
    /// Y, m.
    pub y: f64,
    /// Heading, rad, in [-π, π].
    pub theta: f64,
    /// The map.
    pub map_id: String,
    /// True once the position is known.
    pub position_initialized: bool,
}

/// The vehicle's velocity in its own frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Velocity {
    /// Forward, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vx: Option<f64>,
    /// Sideways, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vy: Option<f64>,
    /// Turning, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
}

/// Where an action stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ActionState {
    /// The action's identification.
    pub action_id: String,
    /// Its type.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_type: Option<String>,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_description: Option<String>,
    /// Its status.
    pub action_status: ActionStatus,
    /// Its result, or why it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result_description: Option<String>,
}

/// The life cycle of an action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ActionStatus {
    /// Received, not started.
    Waiting,
    /// Preparing.
    Initializing,
    /// Running.
    Running,
    /// Done.
    Finished,
    /// Could not be done.
    Failed,
}

impl State {
    /// The state as `version` defines it: 2.0.0 has no `errorHint`, and its schema requires a
    /// `theta` in a node state's position, which nodes without an orientation lack, so the
    /// (optional) positions are left out.
    pub fn in_version(mut self, version: Version) -> Self {
        if version == Version::V2_0 {
            for error in &mut self.errors {
                error.error_hint = None;
            }
            for node in &mut self.node_states {
                node.node_position = None;
            }
        }
        self
    }
}

impl Factsheet {
    /// The factsheet as `version` defines it: 2.0.0 has no `vehicleConfig`.
    pub fn in_version(mut self, version: Version) -> Self {
        if version == Version::V2_0 {
            self.vehicle_config = None;
        }
        self
    }
}

impl ActionStatus {
    /// True once the action has ended, one way or the other.
    pub fn is_final(self) -> bool {
        matches!(self, Self::Finished | Self::Failed)
    }
}

/// The battery.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct BatteryState {
    /// State of charge, %.
    pub battery_charge: f64,
    /// Voltage, V.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_voltage: Option<f64>,
    /// Health, %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_health: Option<f64>,
    /// Charging.
    pub charging: bool,
    /// Reach on the current charge, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach: Option<u32>,
}

/// Who is in control of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum OperatingMode {
    /// Master control.
    Automatic,
    /// Master control, speed from the vehicle's HMI.
    Semiautomatic,
    /// The vehicle's HMI.
    Manual,
    /// Being reconfigured.
    Service,
    /// Being taught.
    Teachin,
}

/// An active error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Error {
    /// Its type, e.g. `validationError`.
    pub error_type: String,
    /// What it concerns.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub error_references: Vec<ErrorReference>,
    /// What happened.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_description: Option<String>,
    /// What to do about it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_hint: Option<String>,
    /// How bad it is.
    pub error_level: ErrorLevel,
}

/// What an error concerns.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ErrorReference {
    /// `orderId`, `nodeId`, `actionId`, `headerId`, `topic`, a field's path…
    pub reference_key: String,
    /// Its value.
    pub reference_value: String,
}

impl ErrorReference {
    /// A reference `key` = `value`.
    pub fn new(key: impl Into<String>, value: impl Into<String>) -> Self {
        Self {
            reference_key: key.into(),
            reference_value: value.into(),
        }
    }
}

/// How bad an error is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ErrorLevel {
    /// Resolves itself, or by a new order; the vehicle can take orders.
    Warning,
    /// Needs a person.
    Fatal,
}

/// Information for visualisation and debugging.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Info {
    /// Its type.
    pub info_type: String,
    /// What it concerns.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub info_references: Vec<InfoReference>,
    /// The information.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info_description: Option<String>,
    /// `INFO` or `DEBUG`.
    pub info_level: InfoLevel,
}

/// What an information concerns.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct InfoReference {
    /// The kind of reference.
    pub reference_key: String,
    /// Its value.
    pub reference_value: String,
}

/// The level of an information.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum InfoLevel {
    /// For visualisation.
    Info,
    /// For debugging.
    Debug,
}

/// Safety.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct SafetyState {
    /// The emergency stop and how it is acknowledged.
    #[serde(rename = "eStop")]
    pub e_stop: EStop,
    /// A protective field is violated.
    pub field_violation: bool,
}

/// Emergency stop acknowledgement type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum EStop {
    /// Acknowledges itself.
    Autoack,
    /// Acknowledged on the vehicle.
    Manual,
    /// Acknowledged remotely.
    Remote,
    /// No emergency stop active.
    None,
}

/// `connection`: the vehicle's connection to the broker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Connection {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// The connection's state.
    pub connection_state: ConnectionState,
}

/// The state of the connection to the broker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ConnectionState {
    /// Connected.
    Online,
    /// Disconnected in a coordinated way.
    Offline,
    /// Ended unexpectedly (the last will).
    Connectionbroken,
}

/// `visualization`: position and velocity, often.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Visualization {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Where the vehicle is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agv_position: Option<AgvPosition>,
    /// How fast it moves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Velocity>,
}

/// `factsheet`: what the vehicle is and can do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Factsheet {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Class and capabilities.
    pub type_specification: TypeSpecification,
    /// Physical properties.
    pub physical_parameters: PhysicalParameters,
    /// Limits of the messages it takes.
    pub protocol_limits: ProtocolLimits,
    /// The optional fields and actions it supports.
    pub protocol_features: ProtocolFeatures,
    /// Geometry (none given).
    pub agv_geometry: AgvGeometry,
    /// Load handling (none).
    pub load_specification: LoadSpecification,
    /// Software versions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle_config: Option<VehicleConfig>,
}

/// A factsheet's type specification.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct TypeSpecification {
    /// Series name.
    pub series_name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series_description: Option<String>,
    /// `DIFF`, `OMNI` or `THREEWHEEL`.
    pub agv_kinematic: String,
    /// `FORKLIFT`, `CONVEYOR`, `TUGGER` or `CARRIER`.
    pub agv_class: String,
    /// Largest load, kg.
    pub max_load_mass: f64,
    /// How it localises itself (from the specification's list).
    pub localization_types: Vec<String>,
    /// How it plans paths, by priority.
    pub navigation_types: Vec<String>,
}

/// A factsheet's physical parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct PhysicalParameters {
    /// Lowest controlled speed, m/s.
    pub speed_min: f64,
    /// Highest speed, m/s.
    pub speed_max: f64,
    /// Lowest controlled rotation speed, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_speed_min: Option<f64>,
    /// Highest rotation speed, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_speed_max: Option<f64>,
    /// Highest acceleration, m/s².
    pub acceleration_max: f64,
    /// Highest deceleration, m/s².
    pub deceleration_max: f64,
    /// Lowest height, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_min: Option<f64>,
    /// Highest height, m.
    pub height_max: f64,
    /// Width, m.
    pub width: f64,
    /// Length, m.
    pub length: f64,
}

/// A factsheet's protocol limits (0: no limit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ProtocolLimits {
    /// String lengths.
    pub max_string_lens: MaxStringLens,
    /// Array lengths.
    pub max_array_lens: MaxArrayLens,
    /// Timing.
    pub timing: Timing,
}

/// Longest strings taken.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct MaxStringLens {
    /// Longest MQTT message, bytes.
    pub msg_len: u32,
    /// Longest serial number in a topic.
    pub topic_serial_len: u32,
    /// Longest other topic level.
    pub topic_elem_len: u32,
    /// Longest id.
    pub id_len: u32,
    /// Ids must be numbers.
    pub id_numerical_only: bool,
    /// Longest enumeration or key.
    pub enum_len: u32,
}

/// Longest arrays taken or sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaxArrayLens {
    /// Nodes per order.
    #[serde(rename = "order.nodes")]
    pub order_nodes: u32,
    /// Edges per order.
    #[serde(rename = "order.edges")]
    pub order_edges: u32,
    /// Actions per node.
    #[serde(rename = "node.actions")]
    pub node_actions: u32,
    /// Actions per edge.
    #[serde(rename = "edge.actions")]
    pub edge_actions: u32,
    /// Parameters per action.
    #[serde(rename = "actions.actionsParameters")]
    pub action_parameters: u32,
    /// Instant actions per message.
    #[serde(rename = "instantActions")]
    pub instant_actions: u32,
    /// Node states sent; nodes in the vehicle's base.
    #[serde(rename = "state.nodeStates")]
    pub node_states: u32,
    /// Edge states sent.
    #[serde(rename = "state.edgeStates")]
    pub edge_states: u32,
    /// Action states sent.
    #[serde(rename = "state.actionStates")]
    pub action_states: u32,
    /// Errors sent.
    #[serde(rename = "state.errors")]
    pub errors: u32,
}

/// Timing of the messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Timing {
    /// Shortest interval between orders, s.
    pub min_order_interval: f64,
    /// Shortest interval between states, s.
    pub min_state_interval: f64,
    /// Longest interval between states, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default_state_interval: Option<f64>,
    /// Interval of visualization messages, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visualization_interval: Option<f64>,
}

/// Optional fields and actions supported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ProtocolFeatures {
    /// Optional fields supported or required.
    pub optional_parameters: Vec<OptionalParameter>,
    /// Actions supported.
    pub agv_actions: Vec<AgvAction>,
}

/// An optional field and how it is supported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptionalParameter {
    /// Its full name, e.g. `order.nodes.nodePosition`.
    pub parameter: String,
    /// `SUPPORTED` or `REQUIRED`.
    pub support: String,
    /// How.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
}

/// An action supported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct AgvAction {
    /// Its type.
    pub action_type: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_description: Option<String>,
    /// `INSTANT`, `NODE`, `EDGE`.
    pub action_scopes: Vec<String>,
    /// Its parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_parameters: Option<Vec<AgvActionParameter>>,
    /// What its result says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result_description: Option<String>,
    /// Blocking types it takes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blocking_types: Option<Vec<BlockingType>>,
}

/// A parameter of a supported action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct AgvActionParameter {
    /// Its key.
    pub key: String,
    /// `BOOL`, `NUMBER`, `INTEGER`, `FLOAT`, `STRING`, `OBJECT` or `ARRAY`.
    pub value_data_type: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// May be left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub is_optional: Option<bool>,
}

/// Geometry: Waylink gives none (the robot reports no outline or wheels).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AgvGeometry {}

/// Load handling: none.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LoadSpecification {}

/// Software and hardware versions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleConfig {
    /// Key and value pairs.
    pub versions: Vec<VersionInfo>,
}

/// A version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VersionInfo {
    /// What it is the version of.
    pub key: String,
    /// The version.
    pub value: String,
}

/// One vehicle's topics, `uagv/v2/{manufacturer}/{serialNumber}/…`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    prefix: String,
}

/// The six topics of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// From master control: orders.
    Order,
    /// From master control: instant actions.
    InstantActions,
    /// To master control: the state.
    State,
    /// To visualisation: position and velocity.
    Visualization,
    /// To master control: the connection (retained).
    Connection,
    /// To master control: the factsheet (retained).
    Factsheet,
}

impl Topic {
    /// The topic's last level.
    pub fn name(self) -> &'static str {
        match self {
            Self::Order => "order",
            Self::InstantActions => "instantActions",
            Self::State => "state",
            Self::Visualization => "visualization",
            Self::Connection => "connection",
            Self::Factsheet => "factsheet",
        }
    }
}

impl Topics {
    /// The topics of vehicle `serial_number` of `manufacturer`.
    pub fn new(manufacturer: &str, serial_number: &str) -> Self {
        Self {
            prefix: format!("{INTERFACE}/{MAJOR_VERSION}/{manufacturer}/{serial_number}"),
        }
    }

    /// The full name of `topic`.
    pub fn of(&self, topic: Topic) -> String {
        format!("{}/{}", self.prefix, topic.name())
    }

    /// Which of the two incoming topics `name` is, if either.
    pub fn incoming(&self, name: &str) -> Option<Topic> {
        let last = name.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        [Topic::Order, Topic::InstantActions]
            .into_iter()
            .find(|topic| topic.name() == last)
    }
}

/// `unix_ms` as the header's timestamp: ISO 8601 in UTC with milliseconds,
/// `2017-04-15T11:40:03.120Z`.
pub fn timestamp(unix_ms: u64) -> String {
    let days = unix_ms / 86_400_000;
    let ms_of_day = unix_ms % 86_400_000;
    let (year, month, day) = civil_from_days(days as i64);
    let (h, m, s, ms) = (
        ms_of_day / 3_600_000,
        ms_of_day / 60_000 % 60,
        ms_of_day / 1000 % 60,
        ms_of_day % 1000,
    );
    format!("{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}.{ms:03}Z")
}

/// The proleptic Gregorian date of day `days` since 1970-01-01 (Howard Hinnant's
/// days-to-civil algorithm).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_iso_8601_utc_with_milliseconds() {
        assert_eq!(timestamp(0), "1970-01-01T00:00:00.000Z");
        // 2017-04-15T11:40:03.12Z, the specification's example.
        assert_eq!(timestamp(1_492_256_403_120), "2017-04-15T11:40:03.120Z");
        // A leap day and the last millisecond of a year.
        assert_eq!(timestamp(951_782_400_000), "2000-02-29T00:00:00.000Z");
        assert_eq!(timestamp(1_704_067_199_999), "2023-12-31T23:59:59.999Z");
    }

    #[test]
    fn topics_are_the_specifications_levels() {
        let topics = Topics::new("waylink", "emu1");
        assert_eq!(topics.of(Topic::State), "uagv/v2/waylink/emu1/state");
        assert_eq!(
            topics.incoming("uagv/v2/waylink/emu1/instantActions"),
            Some(Topic::InstantActions)
        );
        assert_eq!(topics.incoming("uagv/v2/waylink/emu1/state"), None);
        assert_eq!(topics.incoming("uagv/v2/waylink/emu10/order"), None);
    }

    #[test]
    fn enumerations_are_upper_case_on_the_wire() {
        let json = serde_json::to_value(ConnectionState::Connectionbroken).unwrap();
        assert_eq!(json, "CONNECTIONBROKEN");
        let json = serde_json::to_value(SafetyState {
            e_stop: EStop::None,
            field_violation: false,
        })
        .unwrap();
        assert_eq!(
            json,
            serde_json::json!({"eStop": "NONE", "fieldViolation": false})
        );
    }
}
