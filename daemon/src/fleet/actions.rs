//! Instant actions: the six a Waylink vehicle carries out ([`InstantAction::parse`]) and the
//! `actionStates` the state reports for them ([`ActionStates`]), each going WAITING → RUNNING
//! → FINISHED or FAILED.

use waylink_firmware::path::MAX_COORDINATE_MM;

use super::messages::{Action, ActionState, ActionStatus};
use super::order::{MAX_ID_LEN, MAX_TEXT_LEN};

/// Most actions an `instantActions` message may carry.
pub const MAX_INSTANT_ACTIONS: usize = 32;
/// Most parameters an action may carry.
pub const MAX_ACTION_PARAMETERS: usize = 16;
/// Most action states the state reports; past it the oldest ended ones are dropped.
pub const MAX_ACTION_STATES: usize = 64;

/// The instant actions Waylink carries out, as the factsheet lists them.
pub const SUPPORTED: [&str; 6] = [
    "startPause",
    "stopPause",
    "cancelOrder",
    "initPosition",
    "stateRequest",
    "factsheetRequest",
];

/// An instant action Waylink carries out.
#[derive(Debug, Clone, PartialEq)]
pub enum InstantAction {
    /// Pause the robot (its mission, or the start of the next one).
    StartPause,
    /// Resume.
    StopPause,
    /// Stop and drop the order.
    CancelOrder,
    /// Set the robot's pose.
    InitPosition {
        /// X, mm.
        x_mm: f64,
        /// Y, mm.
        y_mm: f64,
        /// Heading, rad, in [-π, π].
        theta: f64,
        /// The node the robot now stands on, if given.
        last_node_id: Option<String>,
    },
    /// Publish the state now.
    StateRequest,
    /// Publish the factsheet now.
    FactsheetRequest,
}

impl InstantAction {
    /// The action `action` asks for, or why it cannot be carried out (its
    /// `resultDescription`). `map_id` is the only map the vehicle knows.
    pub fn parse(action: &Action, map_id: &str) -> Result<Self, String> {
        let parameters = action.action_parameters.as_deref().unwrap_or_default();
        let find = |key: &str| parameters.iter().find(|p| p.key == key).map(|p| &p.value);
        let number = |key: &str| {
            find(key)
                .ok_or_else(|| format!("parameter {key} is missing"))?
                .as_f64()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("parameter {key} is not a finite number"))
        };
        Ok(match action.action_type.as_str() {
            "startPause" => Self::StartPause,
            "stopPause" => Self::StopPause,
            "cancelOrder" => Self::CancelOrder,
            "stateRequest" => Self::StateRequest,
            "factsheetRequest" => Self::FactsheetRequest,
            "initPosition" => {
                let (x, y, theta) = (number("x")?, number("y")?, number("theta")?);
                let limit = MAX_COORDINATE_MM / 1000.0;
                if x.abs() > limit || y.abs() > limit {
                    return Err(format!(
                        "position ({x}, {y}) m is outside the robot's range of ±{limit} m"
                    ));
                }
                if theta.abs() > std::f64::consts::PI + 1e-9 {
                    return Err(format!("theta {theta} rad is outside [-π, π]"));
                }
                let map = find("mapId")
                    .ok_or("parameter mapId is missing")?
                    .as_str()
                    .ok_or("parameter mapId is not a string")?;
                if map != map_id {
                    return Err(format!(
                        "map {map} is unknown: this vehicle knows only map {map_id}"
                    ));
                }
                let last_node_id = match find("lastNodeId") {
                    None => None,
                    Some(value) => {
                        let id = value
                            .as_str()
                            .ok_or("parameter lastNodeId is not a string")?;
                        if id.len() > MAX_ID_LEN {
                            return Err(format!("lastNodeId is longer than {MAX_ID_LEN} bytes"));
                        }
                        Some(id.to_string())
                    }
                };
                Self::InitPosition {
                    x_mm: x * 1000.0,
                    y_mm: y * 1000.0,
                    theta: waylink_firmware::control::wrap_angle(theta),
                    last_node_id,
                }
            }
            other => {
                return Err(format!(
                    "Waylink does not carry out {other} (it does {})",
                    SUPPORTED.join(", ")
                ));
            }
        })
    }
}

/// Checks an action against the limits of an incoming message (the lengths of its ids and
/// texts, the number of its parameters), for a `validationError` if it is over one.
pub fn check_action_limits(action: &Action) -> Result<(), String> {
    let parameters = action.action_parameters.as_deref().unwrap_or_default();
    if parameters.len() > MAX_ACTION_PARAMETERS {
        return Err(format!(
            "action {} has {} parameters, more than the {MAX_ACTION_PARAMETERS} taken",
            action.action_id,
            parameters.len()
        ));
    }
    for (what, value) in [
        ("actionId", &action.action_id),
        ("actionType", &action.action_type),
    ] {
        if value.len() > MAX_ID_LEN {
            return Err(format!("{what} is longer than {MAX_ID_LEN} bytes"));
        }
    }
    if action
        .action_description
        .as_ref()
        .is_some_and(|d| d.len() > MAX_TEXT_LEN)
    {
        return Err(format!(
            "actionDescription is longer than {MAX_TEXT_LEN} bytes"
        ));
    }
    Ok(())
}

/// The action states a vehicle reports, oldest first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ActionStates {
    states: Vec<ActionState>,
}

impl ActionStates {
    /// Adds `action` as WAITING; false (and nothing changes) if an action with its id is
    /// already reported.
    pub fn add(&mut self, action: &Action) -> bool {
        if self.states.iter().any(|s| s.action_id == action.action_id) {
            return false;
        }
        if self.states.len() >= MAX_ACTION_STATES
            && let Some(oldest) = self.states.iter().position(|s| s.action_status.is_final())
        {
            self.states.remove(oldest);
        }
        self.states.push(ActionState {
            action_id: action.action_id.clone(),
            action_type: Some(action.action_type.clone()),
            action_description: action.action_description.clone(),
            action_status: ActionStatus::Waiting,
            result_description: None,
        });
        true
    }

    /// Sets the status of action `id` (and its result, if given); false if it is not reported
    /// or has already ended.
    pub fn set(&mut self, id: &str, status: ActionStatus, result: Option<String>) -> bool {
        match self
            .states
            .iter_mut()
            .find(|s| s.action_id == id && !s.action_status.is_final())
        {
            Some(state) => {
                state.action_status = status;
                if result.is_some() {
                    state.result_description = result;
                }
                true
            }
            None => false,
        }
    }

    /// The status of action `id`.
    pub fn status(&self, id: &str) -> Option<ActionStatus> {
        self.states
            .iter()
            .find(|s| s.action_id == id)
            .map(|s| s.action_status)
    }

    /// What a new order does to the action states: only instant actions still under way stay.
    pub fn on_new_order(&mut self) {
        self.states.retain(|s| !s.action_status.is_final());
    }

    /// The states, as the state message reports them.
    pub fn list(&self) -> Vec<ActionState> {
        self.states.clone()
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn action(value: serde_json::Value) -> Action {
        serde_json::from_value(value).unwrap()
    }

    #[test]
    fn init_position_takes_metres_and_the_known_map() {
        let init = action(json!({
            "actionType": "initPosition", "actionId": "i1", "blockingType": "HARD",
            "actionParameters": [
                {"key": "x", "value": 0.25}, {"key": "y", "value": -0.5},
                {"key": "theta", "value": 1.5}, {"key": "mapId", "value": "arena"},
                {"key": "lastNodeId", "value": "n7"}
            ]
        }));
        assert_eq!(
            InstantAction::parse(&init, "arena"),
            Ok(InstantAction::InitPosition {
                x_mm: 250.0,
                y_mm: -500.0,
                theta: 1.5,
                last_node_id: Some("n7".into())
            })
        );
        let error = InstantAction::parse(&init, "floor2").unwrap_err();
        assert!(error.contains("map arena is unknown"), "{error}");
        let bad = action(json!({
            "actionType": "initPosition", "actionId": "i2", "blockingType": "HARD",
            "actionParameters": [{"key": "x", "value": "near"}]
        }));
        assert_eq!(
            InstantAction::parse(&bad, "arena").unwrap_err(),
            "parameter x is not a finite number"
        );
    }

    #[test]
    fn an_unknown_action_says_what_is_supported() {
        let pick = action(json!({"actionType": "pick", "actionId": "p", "blockingType": "HARD"}));
        let error = InstantAction::parse(&pick, "arena").unwrap_err();
        assert!(
            error.starts_with("Waylink does not carry out pick (it does startPause"),
            "{error}"
        );
    }

    #[test]
    fn action_states_keep_their_order_end_once_and_are_bounded() {
        let mut states = ActionStates::default();
        let a =
            action(json!({"actionType": "stateRequest", "actionId": "a", "blockingType": "NONE"}));
        assert!(states.add(&a));
        assert!(!states.add(&a), "a resent action is not added twice");
        assert_eq!(states.status("a"), Some(ActionStatus::Waiting));
        assert!(states.set("a", ActionStatus::Running, None));
        assert!(states.set("a", ActionStatus::Finished, Some("sent".into())));
        assert!(
            !states.set("a", ActionStatus::Failed, None),
            "an ended action stays ended"
        );
        for i in 0..MAX_ACTION_STATES {
            let b = action(
                json!({"actionType": "stopPause", "actionId": format!("b{i}"), "blockingType": "HARD"}),
            );
            states.add(&b);
        }
        assert_eq!(states.list().len(), MAX_ACTION_STATES);
        assert_eq!(states.status("a"), None, "the oldest ended state made room");
        states.set("b0", ActionStatus::Finished, None);
        states.on_new_order();
        assert_eq!(states.list().len(), MAX_ACTION_STATES - 1);
        assert_eq!(states.status("b0"), None);
    }
}
