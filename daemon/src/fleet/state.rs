//! What the vehicle reports: the robot's session status as the gateway reads it
//! ([`RobotView`]), and the parts of the `state`, `visualization` and `factsheet` messages made
//! from it, millimetres turned into metres.

use waylink_firmware::params::RobotParams;
use waylink_protocol::ControllerParams;

use super::actions::{MAX_ACTION_STATES, MAX_INSTANT_ACTIONS, SUPPORTED};
use super::messages::*;
use super::order::{MAX_ID_LEN, MAX_MESSAGE_BYTES, MAX_NODES};
use crate::ids::MissionId;
use crate::session::status::{LinkState, MissionStateView, RobotStatus, UploadState};

/// Most errors the state reports at once; past it the oldest are dropped.
pub const MAX_ERRORS: usize = 16;
/// Longest interval between two state messages, ms (the specification's 30 s).
pub const STATE_INTERVAL_MS: u64 = 30_000;
/// The robot's height, m: the paper's e-puck (the robot protocol carries no body dimensions).
pub const ROBOT_HEIGHT_M: f64 = 0.05;
/// The robot's width and length, m: the e-puck is about 75 mm across.
pub const ROBOT_SIZE_M: f64 = 0.075;
/// The state of charge reported for a robot that does not measure its battery, %: the
/// specification's "good" of a vehicle that only tells good from bad (see docs/FLEET.md).
pub const UNMEASURED_BATTERY_CHARGE: f64 = 80.0;

/// A robot's session status, as much of it as the gateway (and the calibration) uses.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotView {
    /// The link.
    pub link: LinkState,
    /// Why the link is in that state.
    pub link_reason: Option<String>,
    /// Waypoints a mission may hold, once the robot said hello.
    pub capacity: Option<u16>,
    /// Pose, mm and rad, once the robot reported one.
    pub pose: Option<(f64, f64, f64)>,
    /// Measured linear (mm/s) and angular (rad/s) velocity.
    pub velocity: (f64, f64),
    /// The mission the robot holds.
    pub mission_id: Option<MissionId>,
    /// Its state.
    pub mission_state: MissionStateView,
    /// Why, where there is more to say.
    pub mission_reason: Option<String>,
    /// The target waypoint while it runs.
    pub target: Option<u16>,
    /// The latest upload: mission, state, error.
    pub upload: Option<(MissionId, UploadState, Option<String>)>,
    /// Controller parameters.
    pub params: ControllerParams,
}

impl RobotView {
    /// The view of `status`.
    pub fn of(status: &RobotStatus) -> Self {
        Self {
            link: status.link,
            link_reason: status.reason.clone(),
            capacity: status.robot.map(|r| r.waypoint_capacity),
            pose: status.pose.map(|p| (p.x, p.y, p.theta)),
            velocity: status.pose.map_or((0.0, 0.0), |p| (p.v_meas, p.omega_meas)),
            mission_id: status.mission.mission_id,
            mission_state: status.mission.state,
            mission_reason: status.mission.reason.clone(),
            target: status.mission.target,
            upload: status
                .mission
                .upload
                .as_ref()
                .map(|u| (u.mission_id, u.state, u.error.clone())),
            params: status.params,
        }
    }

    /// A robot before its first hello.
    pub fn unknown() -> Self {
        Self {
            link: LinkState::Connecting,
            link_reason: None,
            capacity: None,
            pose: None,
            velocity: (0.0, 0.0),
            mission_id: None,
            mission_state: MissionStateView::None,
            mission_reason: None,
            target: None,
            upload: None,
            params: RobotParams::default().controller(),
        }
    }

    /// True if frames flow both ways.
    pub fn connected(&self) -> bool {
        self.link == LinkState::Connected && self.capacity.is_some()
    }

    /// True if the robot drives (running, not paused).
    pub fn driving(&self) -> bool {
        self.connected() && self.mission_state == MissionStateView::Running
    }
}

fn round(value: f64, scale: f64) -> f64 {
    (value * scale).round() / scale
}

/// The robot's position on `map_id`, m and rad (µm and µrad resolution).
pub fn agv_position(view: &RobotView, map_id: &str) -> AgvPosition {
    let (x, y, theta) = view.pose.unwrap_or((0.0, 0.0, 0.0));
    AgvPosition {
        x: round(x / 1000.0, 1e6),
        y: round(y / 1000.0, 1e6),
        theta: round(
            theta.clamp(-std::f64::consts::PI, std::f64::consts::PI),
            1e6,
        ),
        map_id: map_id.to_string(),
        position_initialized: view.pose.is_some(),
    }
}

/// The robot's velocity in its own frame: forward and turning (a differential drive has no
/// sideways velocity).
pub fn velocity(view: &RobotView) -> Velocity {
    Velocity {
        vx: Some(round(view.velocity.0 / 1000.0, 1e6)),
        vy: Some(0.0),
        omega: Some(round(view.velocity.1, 1e6)),
    }
}

/// The error a link that does not carry frames is, if it does not.
pub fn link_error(view: &RobotView) -> Option<Error> {
    if view.connected() {
        return None;
    }
    let reason = view
        .link_reason
        .clone()
        .unwrap_or_else(|| format!("link {}", view.link.as_str()));
    Some(Error {
        error_type: "robotLinkLost".into(),
        error_references: Vec::new(),
        error_description: Some(format!(
            "the ground station does not reach the robot: {reason}"
        )),
        error_hint: Some(
            "the robot stops by its own failsafe while the link is silent; check its radio".into(),
        ),
        error_level: ErrorLevel::Warning,
    })
}

/// What the state says about the link and the robot's mission, for people.
pub fn information(view: &RobotView) -> Vec<Info> {
    let mut info = vec![Info {
        info_type: "robotLink".into(),
        info_references: Vec::new(),
        info_description: Some(match &view.link_reason {
            Some(reason) => format!("{}: {reason}", view.link.as_str()),
            None => view.link.as_str().to_string(),
        }),
        info_level: InfoLevel::Info,
    }];
    let state = serde_json::to_value(view.mission_state)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    info.push(Info {
        info_type: "robotMission".into(),
        info_references: view
            .mission_id
            .map(|id| InfoReference {
                reference_key: "missionId".into(),
                reference_value: id.to_string(),
            })
            .into_iter()
            .collect(),
        info_description: Some(match &view.mission_reason {
            Some(reason) => format!("{state}: {reason}"),
            None => state,
        }),
        info_level: InfoLevel::Debug,
    });
    info
}

/// The battery, which the robot does not measure: the charge the specification's good/bad
/// convention calls good, not charging, nothing else stated.
pub fn battery() -> BatteryState {
    BatteryState {
        battery_charge: UNMEASURED_BATTERY_CHARGE,
        battery_voltage: None,
        battery_health: None,
        charging: false,
        reach: None,
    }
}

/// No emergency stop, no protective field (the robot has neither).
pub fn safety() -> SafetyState {
    SafetyState {
        e_stop: EStop::None,
        field_violation: false,
    }
}

/// The factsheet of a robot with `params` holding `capacity` waypoints, publishing
/// visualization every `visualization_s` seconds.
pub fn factsheet(
    header: Header,
    params: &ControllerParams,
    capacity: Option<u16>,
    visualization_s: f64,
) -> Factsheet {
    let body = RobotParams::default();
    let period = body.period();
    let speed_max = f64::from(params.v_max) / 1000.0;
    let nodes = capacity.map_or(MAX_NODES as u32, |c| u32::from(c).min(MAX_NODES as u32));
    let optional = |parameter: &str, description: &str| OptionalParameter {
        parameter: parameter.to_string(),
        support: "SUPPORTED".into(),
        description: Some(description.to_string()),
    };
    let mut required = optional(
        "order.nodes.nodePosition",
        "Waylink robots drive to node positions",
    );
    required.support = "REQUIRED".into();
    Factsheet {
        header,
        type_specification: TypeSpecification {
            series_name: "Waylink".into(),
            series_description: Some(
                "stepper-driven differential-drive robot behind a Waylink ground station".into(),
            ),
            agv_kinematic: "DIFF".into(),
            agv_class: "CARRIER".into(),
            max_load_mass: 0.0,
            localization_types: Vec::new(),
            navigation_types: vec!["VIRTUAL_LINE_GUIDED".into()],
        },
        physical_parameters: PhysicalParameters {
            speed_min: f64::from(params.v_min) / 1000.0,
            speed_max,
            angular_speed_min: Some(f64::from(params.omega_min)),
            angular_speed_max: Some(f64::from(params.omega_max)),
            acceleration_max: round(speed_max / period, 1e6),
            deceleration_max: round(speed_max / period, 1e6),
            height_min: Some(ROBOT_HEIGHT_M),
            height_max: ROBOT_HEIGHT_M,
            width: ROBOT_SIZE_M,
            length: ROBOT_SIZE_M,
        },
        protocol_limits: ProtocolLimits {
            max_string_lens: MaxStringLens {
                msg_len: MAX_MESSAGE_BYTES as u32,
                topic_serial_len: 64,
                topic_elem_len: 64,
                id_len: MAX_ID_LEN as u32,
                id_numerical_only: false,
                enum_len: MAX_ID_LEN as u32,
            },
            max_array_lens: MaxArrayLens {
                order_nodes: nodes,
                order_edges: nodes.saturating_sub(1),
                node_actions: 0,
                edge_actions: 0,
                action_parameters: super::actions::MAX_ACTION_PARAMETERS as u32,
                instant_actions: MAX_INSTANT_ACTIONS as u32,
                node_states: MAX_NODES as u32,
                edge_states: MAX_NODES as u32,
                action_states: MAX_ACTION_STATES as u32,
                errors: MAX_ERRORS as u32,
            },
            timing: Timing {
                min_order_interval: 0.0,
                min_state_interval: 0.0,
                default_state_interval: Some(STATE_INTERVAL_MS as f64 / 1000.0),
                visualization_interval: Some(visualization_s),
            },
        },
        protocol_features: ProtocolFeatures {
            optional_parameters: vec![
                required,
                optional(
                    "order.nodes.nodePosition.allowedDeviationXY",
                    "at least the robot's d_T, within which it counts a node traversed",
                ),
                optional(
                    "order.edges.maxSpeed",
                    "taken when not below the robot's v_max",
                ),
                optional(
                    "order.edges.maxRotationSpeed",
                    "taken when not below the robot's omega_max",
                ),
                optional(
                    "order.edges.maxHeight",
                    "taken when not below the robot's height",
                ),
                optional("order.edges.length", "read and not needed"),
            ],
            agv_actions: SUPPORTED
                .iter()
                .map(|action_type| AgvAction {
                    action_type: action_type.to_string(),
                    action_description: None,
                    action_scopes: vec!["INSTANT".into()],
                    action_parameters: (*action_type == "initPosition").then(|| {
                        let parameter =
                            |key: &str, value_data_type: &str, is_optional| AgvActionParameter {
                                key: key.into(),
                                value_data_type: value_data_type.into(),
                                description: None,
                                is_optional: Some(is_optional),
                            };
                        vec![
                            parameter("x", "NUMBER", false),
                            parameter("y", "NUMBER", false),
                            parameter("theta", "NUMBER", false),
                            parameter("mapId", "STRING", false),
                            parameter("lastNodeId", "STRING", true),
                        ]
                    }),
                    result_description: None,
                    blocking_types: None,
                })
                .collect(),
        },
        agv_geometry: AgvGeometry::default(),
        load_specification: LoadSpecification::default(),
        vehicle_config: Some(VehicleConfig {
            versions: vec![
                VersionInfo {
                    key: "waylinkd".into(),
                    value: env!("CARGO_PKG_VERSION").into(),
                },
                VersionInfo {
                    key: "waylinkProtocol".into(),
                    value: waylink_protocol::PROTOCOL_VERSION.to_string(),
                },
            ],
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_and_velocities_are_in_metres() {
        let mut view = RobotView::unknown();
        let position = agv_position(&view, "arena");
        assert!(!position.position_initialized);
        view.pose = Some((1234.5, -20.0, 0.5));
        view.velocity = (40.0, -0.25);
        let position = agv_position(&view, "arena");
        assert_eq!(
            (position.x, position.y, position.theta),
            (1.2345, -0.02, 0.5)
        );
        assert!(position.position_initialized);
        let v = velocity(&view);
        assert_eq!((v.vx, v.vy, v.omega), (Some(0.04), Some(0.0), Some(-0.25)));
    }

    #[test]
    fn a_silent_link_is_a_warning_with_the_sessions_reason() {
        let mut view = RobotView::unknown();
        view.link = LinkState::Lost;
        view.link_reason = Some("no frame from the robot for 3.1 s".into());
        let error = link_error(&view).unwrap();
        assert_eq!(error.error_type, "robotLinkLost");
        assert_eq!(error.error_level, ErrorLevel::Warning);
        assert!(error.error_description.unwrap().ends_with("for 3.1 s"));
        view.link = LinkState::Connected;
        view.capacity = Some(1024);
        assert!(link_error(&view).is_none());
    }

    #[test]
    fn the_factsheet_comes_from_the_robots_parameters() {
        let header = Header {
            header_id: 0,
            timestamp: timestamp(0),
            version: Version::V2_1.as_str().into(),
            manufacturer: "waylink".into(),
            serial_number: "emu".into(),
        };
        let params = RobotParams::default().controller();
        let sheet = factsheet(header, &params, Some(64), 0.1);
        assert_eq!(sheet.type_specification.agv_kinematic, "DIFF");
        assert_eq!(
            sheet.physical_parameters.speed_max,
            f64::from(params.v_max) / 1000.0
        );
        assert_eq!(sheet.protocol_limits.max_array_lens.order_nodes, 64);
        assert_eq!(sheet.protocol_limits.max_array_lens.node_actions, 0);
        let json = serde_json::to_value(&sheet).unwrap();
        assert_eq!(json["protocolLimits"]["maxArrayLens"]["order.nodes"], 64);
        assert_eq!(json["agvGeometry"], serde_json::json!({}));
        assert_eq!(
            json["protocolFeatures"]["agvActions"]
                .as_array()
                .unwrap()
                .len(),
            6
        );
    }
}
