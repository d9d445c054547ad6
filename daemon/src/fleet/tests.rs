//! The vehicle state machine against messages shaped like the specification's examples, with
//! an injected clock and a scripted robot status.

use std::collections::HashMap;

use serde_json::{Value, json};
use waylink_firmware::{FirmwareConfig, Point};
use waylink_protocol::sim::{LinkModel, SimLink};
use waylink_protocol::{Command, Pose};
use waylink_robot::link::{EmulatedFirmware, Frames, advance, boot};

use super::messages::{
    ActionStatus, Connection, ConnectionState, Factsheet, State, Topic, Version,
};
use super::order::tests::{order_from, order_json, set};
use super::state::RobotView;
use super::vehicle::{
    Output, Publish, Qos, SessionReply, SessionRequest, Vehicle, VehicleConfig, connection_message,
};
use crate::ids::{MissionId, RandomIds};
use crate::session::core::{SessionConfig, SessionCore};
use crate::session::outcome::{Ending, describe};
use crate::session::status::{LinkState, MissionStateView, UploadState};

/// 2026-01-01T00:00:00Z.
const EPOCH: u64 = 1_767_225_600_000;

struct Rig {
    vehicle: Vehicle,
    now: u64,
    view: RobotView,
    publishes: Vec<Publish>,
    requests: Vec<(u64, SessionRequest)>,
}

fn config() -> VehicleConfig {
    VehicleConfig {
        manufacturer: "waylink".into(),
        serial_number: "emu1".into(),
        map_id: "arena".into(),
        visualization_ms: 100,
        start_distance_mm: None,
        version: Version::V2_1,
    }
}

fn standing_robot() -> RobotView {
    let mut view = RobotView::unknown();
    view.link = LinkState::Connected;
    view.capacity = Some(64);
    view.pose = Some((0.0, 0.0, 0.0));
    view
}

impl Rig {
    fn new() -> Self {
        let mut rig = Self {
            vehicle: Vehicle::new(config(), EPOCH),
            now: 0,
            view: standing_robot(),
            publishes: Vec::new(),
            requests: Vec::new(),
        };
        rig.vehicle.on_connected(0);
        rig.vehicle.on_status(0, rig.view.clone());
        rig.collect();
        rig.publishes.clear();
        rig
    }

    fn collect(&mut self) {
        for output in self.vehicle.take_outputs() {
            match output {
                Output::Publish(publish) => self.publishes.push(publish),
                Output::Session { token, request } => self.requests.push((token, request)),
            }
        }
    }

    fn advance(&mut self, ms: u64) {
        self.now += ms;
    }

    fn send(&mut self, topic: &str, message: &Value) {
        self.advance(10);
        let name = format!("uagv/v2/waylink/emu1/{topic}");
        let payload = serde_json::to_vec(message).unwrap();
        self.vehicle.on_message(self.now, &name, &payload);
        self.collect();
    }

    fn order(&mut self, message: Value) {
        self.send("order", &message);
    }

    fn instant(&mut self, actions: Value) {
        let message = json!({
            "headerId": 3, "timestamp": "2026-01-01T12:00:01.00Z", "version": "2.1.0",
            "manufacturer": "waylink", "serialNumber": "emu1", "actions": actions
        });
        self.send("instantActions", &message);
    }

    fn status(&mut self, change: impl FnOnce(&mut RobotView)) {
        self.advance(10);
        change(&mut self.view);
        self.vehicle.on_status(self.now, self.view.clone());
        self.collect();
    }

    fn reply(&mut self, token: u64, reply: SessionReply) {
        self.advance(10);
        self.vehicle.on_reply(self.now, token, reply);
        self.collect();
    }

    /// The latest state published.
    fn state(&self) -> State {
        let publish = self
            .publishes
            .iter()
            .rev()
            .find(|p| p.topic == Topic::State)
            .expect("a state was published");
        serde_json::from_slice(&publish.payload).unwrap()
    }

    fn published(&self, topic: Topic) -> usize {
        self.publishes.iter().filter(|p| p.topic == topic).count()
    }

    /// The requests made since the last call.
    fn take_requests(&mut self) -> Vec<(u64, SessionRequest)> {
        std::mem::take(&mut self.requests)
    }

    /// The only request made since the last call.
    fn only_request(&mut self) -> (u64, SessionRequest) {
        let mut requests = self.take_requests();
        assert_eq!(requests.len(), 1, "{requests:?}");
        requests.remove(0)
    }

    /// Answers the upload request with mission `id`, then the robot reports it loaded: the
    /// vehicle asks for a start, which the robot acknowledges and begins.
    fn load_and_start(&mut self, id: u32) {
        let (token, request) = self.only_request();
        assert!(matches!(request, SessionRequest::Upload(_)), "{request:?}");
        let mission = MissionId::new(id);
        self.reply(token, SessionReply::Uploaded(Ok(mission)));
        assert!(
            self.take_requests().is_empty(),
            "no start before the robot holds it"
        );
        self.status(|v| {
            v.upload = Some((mission, UploadState::Completed, None));
            v.mission_id = Some(mission);
            v.mission_state = MissionStateView::Ready;
        });
        let (token, request) = self.only_request();
        assert_eq!(request, SessionRequest::Command(Command::Start));
        self.reply(token, SessionReply::Commanded(Ok((Ending::Done, None))));
        self.status(|v| {
            v.mission_state = MissionStateView::Running;
            v.target = Some(1);
        });
    }
}

fn node_ids(state: &State) -> Vec<String> {
    state
        .node_states
        .iter()
        .map(|n| n.node_id.clone())
        .collect()
}

fn error_types(state: &State) -> Vec<String> {
    state.errors.iter().map(|e| e.error_type.clone()).collect()
}

fn action_status(state: &State, id: &str) -> Option<ActionStatus> {
    state
        .action_states
        .iter()
        .find(|a| a.action_id == id)
        .map(|a| a.action_status)
}

fn three_nodes() -> Value {
    order_json(
        "order-1",
        0,
        &[
            ("n1", 0.0, 0.0, true),
            ("n2", 0.5, 0.0, true),
            ("n3", 0.5, 0.5, true),
        ],
    )
}

#[test]
fn an_order_is_uploaded_from_the_robot_started_and_tracked_to_its_last_node() {
    let mut rig = Rig::new();
    rig.status(|v| v.pose = Some((3.0, -2.0, 0.0)));
    rig.order(three_nodes());
    let state = rig.state();
    assert_eq!(state.order_id, "order-1");
    assert_eq!(state.last_node_id, "n1");
    assert_eq!(node_ids(&state), ["n2", "n3"]);
    assert_eq!(state.edge_states.len(), 2);
    assert!(state.errors.is_empty(), "{:?}", state.errors);
    let upload = rig.requests[0].1.clone();
    assert_eq!(
        upload,
        SessionRequest::Upload(vec![
            Point { x: 3.0, y: -2.0 },
            Point { x: 500.0, y: 0.0 },
            Point { x: 500.0, y: 500.0 }
        ])
    );
    rig.load_and_start(0xab);
    let state = rig.state();
    assert!(state.driving);
    assert_eq!(node_ids(&state), ["n2", "n3"]);
    rig.status(|v| v.target = Some(2));
    let state = rig.state();
    assert_eq!(
        (state.last_node_id.as_str(), state.last_node_sequence_id),
        ("n2", 2)
    );
    assert_eq!(node_ids(&state), ["n3"]);
    assert_eq!(state.edge_states[0].edge_id, "e-n2-n3");
    // The robot's last frame while driving (the pose it stopped at) names no target: the last
    // node waits for the robot's word that the mission completed.
    rig.status(|v| v.target = Some(3));
    let state = rig.state();
    assert_eq!(node_ids(&state), ["n3"]);
    assert!(state.driving);
    rig.status(|v| {
        v.mission_state = MissionStateView::Completed;
        v.target = None;
    });
    let state = rig.state();
    assert!(state.node_states.is_empty() && state.edge_states.is_empty());
    assert_eq!(
        (state.last_node_id.as_str(), state.last_node_sequence_id),
        ("n3", 4)
    );
    assert!(!state.driving);
    assert!(rig.take_requests().is_empty());
}

#[test]
fn the_first_pose_is_a_relevant_change_but_later_ones_are_not() {
    let mut rig = Rig::new();
    rig.status(|v| v.pose = None);
    let states = rig.published(Topic::State);
    rig.status(|v| v.pose = Some((1.0, 2.0, 0.0)));
    assert_eq!(rig.published(Topic::State), states + 1);
    assert!(rig.state().agv_position.unwrap().position_initialized);
    rig.status(|v| v.pose = Some((3.0, 2.0, 0.0)));
    assert_eq!(
        rig.published(Topic::State),
        states + 1,
        "a pose alone goes to visualization"
    );
}

#[test]
fn a_run_that_completes_before_the_status_shows_it_running_still_finishes() {
    let mut rig = Rig::new();
    rig.order(three_nodes());
    let (token, _) = rig.only_request();
    let mission = MissionId::new(7);
    rig.reply(token, SessionReply::Uploaded(Ok(mission)));
    rig.status(|v| {
        v.upload = Some((mission, UploadState::Completed, None));
        v.mission_id = Some(mission);
        v.mission_state = MissionStateView::Ready;
    });
    let (token, _) = rig.only_request();
    rig.status(|v| v.mission_state = MissionStateView::Completed);
    rig.reply(token, SessionReply::Commanded(Ok((Ending::Done, None))));
    let state = rig.state();
    assert_eq!(state.last_node_id, "n3");
    assert!(state.node_states.is_empty());
}

#[test]
fn an_order_whose_first_node_is_not_where_the_robot_is_is_refused_and_nothing_is_sent() {
    let mut rig = Rig::new();
    rig.status(|v| v.pose = Some((200.0, 0.0, 0.0)));
    rig.order(three_nodes());
    let state = rig.state();
    assert_eq!(error_types(&state), ["noRouteError"]);
    let error = &state.errors[0];
    assert!(
        error
            .error_description
            .as_ref()
            .unwrap()
            .contains("stands 0.200 m from the first node n1, farther than the 0.050 m"),
        "{error:?}"
    );
    assert!(
        error
            .error_references
            .iter()
            .any(|r| r.reference_key == "nodeId" && r.reference_value == "n1")
    );
    assert_eq!(state.order_id, "");
    assert!(rig.take_requests().is_empty());
    // The robot is moved there: the same order is taken, and the error goes.
    rig.status(|v| v.pose = Some((30.0, 0.0, 0.0)));
    rig.order(three_nodes());
    let state = rig.state();
    assert_eq!(state.order_id, "order-1");
    assert!(state.errors.is_empty());
}

#[test]
fn a_new_order_while_one_runs_is_refused_and_the_running_one_goes_on() {
    let mut rig = Rig::new();
    rig.order(three_nodes());
    rig.load_and_start(1);
    let other = order_json(
        "order-2",
        0,
        &[("m1", 0.0, 0.0, true), ("m2", 1.0, 0.0, true)],
    );
    rig.order(other);
    let state = rig.state();
    assert_eq!(state.order_id, "order-1");
    assert_eq!(error_types(&state), ["orderError"]);
    assert!(
        state.errors[0]
            .error_description
            .as_ref()
            .unwrap()
            .contains("order order-1 is still being executed")
    );
    assert!(rig.take_requests().is_empty());
    assert!(state.driving);
}

#[test]
fn refusals_name_the_spec_error_and_change_nothing() {
    let mut rig = Rig::new();
    let mut with_action = three_nodes();
    set(
        &mut with_action,
        "/nodes/1/actions",
        json!([{"actionType": "pick", "actionId": "pick-1", "blockingType": "HARD"}]),
    );
    rig.order(with_action);
    let mut nurbs = three_nodes();
    set(
        &mut nurbs,
        "/edges/0/trajectory",
        json!({"degree": 1, "knotVector": [0, 0, 1, 1], "controlPoints": [{"x": 0, "y": 0}, {"x": 0.5, "y": 0}]}),
    );
    rig.order(nurbs);
    let mut other_map = three_nodes();
    set(
        &mut other_map,
        "/nodes/2/nodePosition/mapId",
        json!("floor2"),
    );
    rig.order(other_map);
    let too_many: Vec<(String, f64, f64, bool)> = (0..65)
        .map(|i| (format!("n{i}"), f64::from(i) * 0.1, 0.0, true))
        .collect();
    let refs: Vec<(&str, f64, f64, bool)> = too_many
        .iter()
        .map(|(id, x, y, r)| (id.as_str(), *x, *y, *r))
        .collect();
    rig.order(order_json("big", 0, &refs));
    rig.send("order", &json!({"orderId": "x"}));
    let mut other_vehicle = three_nodes();
    other_vehicle["serialNumber"] = json!("emu2");
    rig.order(other_vehicle);
    let state = rig.state();
    assert_eq!(
        error_types(&state),
        [
            "orderError",
            "orderError",
            "noRouteError",
            "orderError",
            "validationError",
            "validationError"
        ]
    );
    let describe = |i: usize| state.errors[i].error_description.clone().unwrap();
    assert!(describe(0).contains("action pick-1 (pick)"));
    assert!(describe(3).contains("65 nodes, more than the 64 waypoints"));
    assert!(describe(4).contains("missing field"), "{}", describe(4));
    assert!(describe(5).contains("addressed to waylink/emu2"));
    assert!(rig.take_requests().is_empty());
    assert_eq!(state.order_id, "");
    // Every refusal of an order names the topic, a first node too far as well.
    let mut far = three_nodes();
    set(&mut far, "/nodes/0/nodePosition/x", json!(1.0));
    rig.order(far);
    let state = rig.state();
    assert_eq!(error_types(&state).last().unwrap(), "noRouteError");
    for error in &state.errors {
        assert!(
            error
                .error_references
                .iter()
                .any(|r| r.reference_key == "topic" && r.reference_value == "order"),
            "{error:?}"
        );
    }
}

#[test]
fn an_oversized_or_malformed_message_is_a_validation_error_not_a_panic() {
    let mut rig = Rig::new();
    let huge = vec![b' '; super::order::MAX_MESSAGE_BYTES + 1];
    rig.vehicle
        .on_message(10, "uagv/v2/waylink/emu1/order", &huge);
    rig.vehicle
        .on_message(20, "uagv/v2/waylink/emu1/instantActions", b"\xff\xfe{");
    rig.collect();
    let state = rig.state();
    assert_eq!(error_types(&state), ["validationError", "validationError"]);
    assert!(
        state.errors[0]
            .error_description
            .as_ref()
            .unwrap()
            .contains("more than the 262144 taken")
    );
}

#[test]
fn an_update_extends_the_order_and_is_driven_once_the_base_is_done() {
    let mut rig = Rig::new();
    rig.order(order_json(
        "order-1",
        0,
        &[
            ("n1", 0.0, 0.0, true),
            ("n2", 0.5, 0.0, true),
            ("n3", 0.5, 0.5, false),
        ],
    ));
    let state = rig.state();
    assert_eq!(node_ids(&state), ["n2", "n3"]);
    assert!(!state.node_states[1].released);
    rig.load_and_start(1);
    // The update re-sends the decision point n2 (sequenceId 2) and releases n3 and n4.
    rig.order(order_from(
        "order-1",
        1,
        2,
        &[
            ("n2", 0.5, 0.0, true),
            ("n3", 0.5, 0.5, true),
            ("n4", 0.0, 0.5, true),
        ],
    ));
    let state = rig.state();
    assert_eq!(state.order_update_id, 1);
    assert_eq!(node_ids(&state), ["n2", "n3", "n4"]);
    assert!(state.node_states.iter().all(|n| n.released));
    assert!(
        rig.take_requests().is_empty(),
        "nothing is sent while it drives"
    );
    rig.status(|v| {
        v.mission_state = MissionStateView::Completed;
        v.pose = Some((498.0, 1.0, 0.0));
    });
    let state = rig.state();
    assert_eq!(state.last_node_id, "n2");
    assert_eq!(node_ids(&state), ["n3", "n4"]);
    let (_, upload) = rig.take_requests().remove(0);
    assert_eq!(
        upload,
        SessionRequest::Upload(vec![
            Point { x: 498.0, y: 1.0 },
            Point { x: 500.0, y: 500.0 },
            Point { x: 0.0, y: 500.0 }
        ])
    );
    // An older update is refused; the same one again is ignored.
    rig.order(order_from(
        "order-1",
        0,
        2,
        &[("n2", 0.5, 0.0, true), ("n3", 0.5, 0.5, true)],
    ));
    rig.order(order_from(
        "order-1",
        1,
        2,
        &[
            ("n2", 0.5, 0.0, true),
            ("n3", 0.5, 0.5, true),
            ("n4", 0.0, 0.5, true),
        ],
    ));
    let state = rig.state();
    assert_eq!(error_types(&state), ["orderUpdateError"]);
    assert_eq!(state.order_update_id, 1);
}

#[test]
fn an_update_after_the_order_finished_continues_from_the_last_node() {
    let mut rig = Rig::new();
    rig.order(order_json(
        "order-1",
        0,
        &[("n1", 0.0, 0.0, true), ("n2", 0.5, 0.0, true)],
    ));
    rig.load_and_start(1);
    rig.status(|v| {
        v.mission_state = MissionStateView::Completed;
        v.pose = Some((500.0, 0.0, 0.0));
    });
    assert!(rig.state().node_states.is_empty());
    let wrong = order_from(
        "order-1",
        1,
        0,
        &[("n1", 0.0, 0.0, true), ("n5", 1.0, 0.0, true)],
    );
    rig.order(wrong);
    assert_eq!(error_types(&rig.state()), ["orderUpdateError"]);
    rig.order(order_from(
        "order-1",
        1,
        2,
        &[("n2", 0.5, 0.0, true), ("n5", 1.0, 0.0, true)],
    ));
    let state = rig.state();
    assert_eq!(node_ids(&state), ["n5"]);
    let (_, upload) = rig.only_request();
    assert_eq!(
        upload,
        SessionRequest::Upload(vec![
            Point { x: 500.0, y: 0.0 },
            Point { x: 1000.0, y: 0.0 }
        ])
    );
}

#[test]
fn cancel_order_stops_at_once_and_finishes_when_the_robot_has_stopped() {
    let mut rig = Rig::new();
    rig.order(three_nodes());
    rig.load_and_start(1);
    rig.instant(json!([{"actionType": "cancelOrder", "actionId": "c1", "blockingType": "HARD"}]));
    let (token, request) = rig.only_request();
    assert_eq!(request, SessionRequest::Command(Command::Stop));
    let state = rig.state();
    assert_eq!(action_status(&state, "c1"), Some(ActionStatus::Running));
    assert_eq!(
        node_ids(&state),
        ["n2", "n3"],
        "the order stays until the robot stands"
    );
    assert_eq!(
        state.order_id, "order-1",
        "orderId and orderUpdateId are kept"
    );
    // A new order waits for the stop.
    rig.order(order_json(
        "order-2",
        0,
        &[("m1", 0.0, 0.0, true), ("m2", 1.0, 0.0, true)],
    ));
    assert_eq!(error_types(&rig.state()), ["orderError"]);
    rig.reply(token, SessionReply::Commanded(Ok((Ending::Done, None))));
    rig.status(|v| v.mission_state = MissionStateView::Aborted);
    let state = rig.state();
    assert_eq!(action_status(&state, "c1"), Some(ActionStatus::Finished));
    assert!(state.node_states.is_empty());
    assert!(state.errors.iter().all(|e| e.error_type != "robotStopped"));
    assert!(rig.take_requests().is_empty(), "nothing more is driven");
    // An update of the cancelled order is refused; a new order is taken.
    rig.order(order_from(
        "order-1",
        1,
        0,
        &[("n1", 0.0, 0.0, true), ("n2", 0.5, 0.0, true)],
    ));
    assert!(error_types(&rig.state()).contains(&"orderUpdateError".to_string()));
    rig.order(order_json(
        "order-2",
        0,
        &[("m1", 0.0, 0.0, true), ("m2", 1.0, 0.0, true)],
    ));
    let state = rig.state();
    assert_eq!(state.order_id, "order-2");
    assert!(state.errors.is_empty());
    assert_eq!(
        action_status(&state, "c1"),
        None,
        "a new order clears ended actions"
    );
    assert!(matches!(rig.only_request().1, SessionRequest::Upload(_)));
}

#[test]
fn cancel_order_without_an_order_fails_with_no_order_to_cancel() {
    let mut rig = Rig::new();
    rig.instant(json!([{"actionType": "cancelOrder", "actionId": "c9", "blockingType": "HARD"}]));
    let state = rig.state();
    assert_eq!(action_status(&state, "c9"), Some(ActionStatus::Failed));
    assert_eq!(error_types(&state), ["noOrderToCancel"]);
    assert_eq!(state.errors[0].error_references[0].reference_value, "c9");
    assert!(rig.take_requests().is_empty());
}

#[test]
fn pause_and_resume_go_to_the_robot_while_it_drives() {
    let mut rig = Rig::new();
    rig.order(three_nodes());
    rig.load_and_start(1);
    rig.instant(json!([{"actionType": "startPause", "actionId": "p1", "blockingType": "HARD"}]));
    let (token, request) = rig.only_request();
    assert_eq!(request, SessionRequest::Command(Command::Pause));
    assert_eq!(
        action_status(&rig.state(), "p1"),
        Some(ActionStatus::Running)
    );
    rig.reply(token, SessionReply::Commanded(Ok((Ending::Done, None))));
    rig.status(|v| v.mission_state = MissionStateView::Paused);
    let state = rig.state();
    assert_eq!(action_status(&state, "p1"), Some(ActionStatus::Finished));
    assert_eq!(state.paused, Some(true));
    assert!(!state.driving);
    rig.instant(json!([{"actionType": "stopPause", "actionId": "p2", "blockingType": "HARD"}]));
    let (token, request) = rig.only_request();
    assert_eq!(request, SessionRequest::Command(Command::Resume));
    rig.reply(token, SessionReply::Commanded(Ok((Ending::Done, None))));
    rig.status(|v| v.mission_state = MissionStateView::Running);
    let state = rig.state();
    assert_eq!(action_status(&state, "p2"), Some(ActionStatus::Finished));
    assert_eq!(state.paused, Some(false));
}

#[test]
fn a_pause_before_the_start_holds_the_mission_until_stop_pause() {
    let mut rig = Rig::new();
    rig.instant(json!([{"actionType": "startPause", "actionId": "p1", "blockingType": "HARD"}]));
    assert_eq!(
        action_status(&rig.state(), "p1"),
        Some(ActionStatus::Finished)
    );
    rig.order(three_nodes());
    let (token, _) = rig.only_request();
    let mission = MissionId::new(3);
    rig.reply(token, SessionReply::Uploaded(Ok(mission)));
    rig.status(|v| {
        v.upload = Some((mission, UploadState::Completed, None));
        v.mission_id = Some(mission);
        v.mission_state = MissionStateView::Ready;
    });
    assert!(rig.take_requests().is_empty(), "paused: no start");
    assert_eq!(rig.state().paused, Some(true));
    rig.instant(json!([{"actionType": "stopPause", "actionId": "p2", "blockingType": "HARD"}]));
    assert_eq!(
        rig.only_request().1,
        SessionRequest::Command(Command::Start)
    );
}

#[test]
fn init_position_sets_the_pose_in_millimetres_and_the_last_node() {
    let mut rig = Rig::new();
    rig.instant(json!([{
        "actionType": "initPosition", "actionId": "i1", "blockingType": "HARD",
        "actionParameters": [
            {"key": "x", "value": 1.5}, {"key": "y", "value": -0.25},
            {"key": "theta", "value": 0.5}, {"key": "mapId", "value": "arena"},
            {"key": "lastNodeId", "value": "dock"}
        ]
    }]));
    let (token, request) = rig.only_request();
    assert_eq!(
        request,
        SessionRequest::Command(Command::SetPose(Pose {
            x: 1500.0,
            y: -250.0,
            theta: 0.5
        }))
    );
    rig.reply(token, SessionReply::Commanded(Ok((Ending::Done, None))));
    let state = rig.state();
    assert_eq!(action_status(&state, "i1"), Some(ActionStatus::Finished));
    assert_eq!(state.last_node_id, "dock");
}

#[test]
fn state_and_factsheet_requests_publish_and_unknown_actions_fail_with_a_reason() {
    let mut rig = Rig::new();
    rig.instant(json!([
        {"actionType": "stateRequest", "actionId": "s1", "blockingType": "NONE"},
        {"actionType": "factsheetRequest", "actionId": "f1", "blockingType": "NONE"},
        {"actionType": "startCharging", "actionId": "x1", "blockingType": "NONE"}
    ]));
    let state = rig.state();
    assert_eq!(action_status(&state, "s1"), Some(ActionStatus::Finished));
    assert_eq!(action_status(&state, "f1"), Some(ActionStatus::Finished));
    let failed = state
        .action_states
        .iter()
        .find(|a| a.action_id == "x1")
        .unwrap();
    assert_eq!(failed.action_status, ActionStatus::Failed);
    assert!(
        failed
            .result_description
            .as_ref()
            .unwrap()
            .contains("does not carry out startCharging")
    );
    let sheet = rig
        .publishes
        .iter()
        .find(|p| p.topic == Topic::Factsheet)
        .expect("the factsheet was published");
    assert!(sheet.retain);
    let sheet: Factsheet = serde_json::from_slice(&sheet.payload).unwrap();
    assert_eq!(sheet.protocol_limits.max_array_lens.order_nodes, 64);
}

#[test]
fn robot_faults_become_errors_and_end_the_order() {
    let mut rig = Rig::new();
    rig.order(three_nodes());
    rig.load_and_start(1);
    rig.status(|v| {
        v.link = LinkState::Lost;
        v.link_reason = Some("no frame from the robot for 3.0 s".into());
    });
    let state = rig.state();
    assert_eq!(error_types(&state), ["robotLinkLost"]);
    assert_eq!(
        node_ids(&state),
        ["n2", "n3"],
        "a lost link does not end the order"
    );
    rig.status(|v| {
        v.link = LinkState::Connected;
        v.link_reason = None;
        v.mission_state = MissionStateView::Aborted;
        v.mission_reason =
            Some("failsafe: ground station silent for 3.0 s: the robot stopped".into());
    });
    let state = rig.state();
    assert_eq!(error_types(&state), ["robotFailsafe"]);
    assert!(state.node_states.is_empty());
    assert!(
        state.errors[0]
            .error_references
            .iter()
            .any(|r| r.reference_key == "orderId" && r.reference_value == "order-1")
    );

    let mut rig = Rig::new();
    rig.order(three_nodes());
    let (token, _) = rig.only_request();
    let mission = MissionId::new(9);
    rig.reply(token, SessionReply::Uploaded(Ok(mission)));
    rig.status(|v| v.upload = Some((mission, UploadState::Failed, Some("robot rebooted".into()))));
    let state = rig.state();
    assert_eq!(error_types(&state), ["orderUploadFailed"]);
    assert!(
        state.errors[0]
            .error_description
            .as_ref()
            .unwrap()
            .contains("robot rebooted")
    );
    assert!(state.node_states.is_empty());

    let mut rig = Rig::new();
    rig.order(three_nodes());
    rig.load_and_start(1);
    rig.status(|v| {
        v.mission_state = MissionStateView::Stalled;
        v.mission_reason = Some("stalled: no progress toward waypoint 1".into());
    });
    assert_eq!(error_types(&rig.state()), ["robotStalled"]);
}

#[test]
fn header_ids_count_per_topic_and_timestamps_follow_the_injected_clock() {
    let mut rig = Rig::new();
    rig.publishes.clear();
    // One second of ticks at the vehicle's deadlines: ten visualization messages.
    loop {
        let at = rig.vehicle.next_deadline().unwrap();
        if at >= 1000 {
            break;
        }
        rig.vehicle.on_tick(at);
        rig.collect();
    }
    let visualization: Vec<Value> = rig
        .publishes
        .iter()
        .filter(|p| p.topic == Topic::Visualization)
        .map(|p| serde_json::from_slice(&p.payload).unwrap())
        .collect();
    assert_eq!(visualization.len(), 10);
    for (i, message) in visualization.iter().enumerate() {
        assert_eq!(message["headerId"], i as u64);
        assert_eq!(message["agvPosition"]["mapId"], "arena");
    }
    assert_eq!(visualization[3]["timestamp"], "2026-01-01T00:00:00.300Z");
    // The state comes at least every 30 s even when nothing changes.
    assert_eq!(rig.published(Topic::State), 0);
    rig.vehicle.on_tick(30_000);
    rig.collect();
    assert_eq!(rig.published(Topic::State), 1);
    let state = rig.state();
    assert_eq!(state.header.timestamp, "2026-01-01T00:00:30.000Z");
    // The second state: the first went out on connecting.
    assert_eq!(state.header.header_id, 1);
}

#[test]
fn nothing_is_published_without_the_broker_and_a_reconnect_publishes_what_matters() {
    let mut rig = Rig::new();
    rig.vehicle.on_disconnected();
    rig.order(three_nodes());
    rig.vehicle.on_tick(5_000);
    rig.collect();
    assert!(rig.publishes.is_empty());
    assert_eq!(rig.vehicle.next_deadline(), None);
    assert!(
        matches!(rig.only_request().1, SessionRequest::Upload(_)),
        "the robot is not held up"
    );
    rig.vehicle.on_connected(6_000);
    rig.collect();
    let topics: Vec<Topic> = rig.publishes.iter().map(|p| p.topic).collect();
    assert_eq!(topics, [Topic::Connection, Topic::Factsheet, Topic::State]);
    let online = &rig.publishes[0];
    assert!(online.retain);
    assert_eq!(online.qos, Qos::AtLeastOnce);
    let online: Connection = serde_json::from_slice(&online.payload).unwrap();
    assert_eq!(online.connection_state, ConnectionState::Online);
    assert_eq!(rig.state().order_id, "order-1");
}

#[test]
fn the_last_will_is_connection_broken_retained_on_the_vehicles_topic() {
    let vehicle = Vehicle::new(config(), EPOCH);
    let will = connection_message(&config(), EPOCH, 0, 0, ConnectionState::Connectionbroken);
    assert_eq!(will.name, "uagv/v2/waylink/emu1/connection");
    assert!(will.retain);
    assert_eq!(will.qos, Qos::AtLeastOnce);
    let will: Value = serde_json::from_slice(&will.payload).unwrap();
    assert_eq!(
        will,
        json!({
            "headerId": 1, "timestamp": "2026-01-01T00:00:00.000Z", "version": "2.1.0",
            "manufacturer": "waylink", "serialNumber": "emu1",
            "connectionState": "CONNECTIONBROKEN"
        })
    );
    assert_eq!(
        vehicle.subscriptions(),
        [
            "uagv/v2/waylink/emu1/order",
            "uagv/v2/waylink/emu1/instantActions"
        ]
    );
}

#[test]
fn a_pause_while_the_start_is_under_way_pauses_the_robot_once_it_runs() {
    let mut rig = Rig::new();
    rig.order(three_nodes());
    let (token, _) = rig.only_request();
    let mission = MissionId::new(4);
    rig.reply(token, SessionReply::Uploaded(Ok(mission)));
    rig.status(|v| {
        v.upload = Some((mission, UploadState::Completed, None));
        v.mission_id = Some(mission);
        v.mission_state = MissionStateView::Ready;
    });
    let (start, _) = rig.only_request();
    rig.instant(json!([{"actionType": "startPause", "actionId": "p1", "blockingType": "HARD"}]));
    assert!(rig.take_requests().is_empty());
    rig.reply(start, SessionReply::Commanded(Ok((Ending::Done, None))));
    rig.status(|v| v.mission_state = MissionStateView::Running);
    assert_eq!(
        rig.only_request().1,
        SessionRequest::Command(Command::Pause)
    );
}

#[test]
fn over_a_reordering_link_no_order_the_robot_completed_is_reported_failed() {
    for seed in 0..8 {
        let mut rig = Driven::reordering(seed);
        rig.run_until(2_000, |r| {
            r.core.status().pose.is_some() && r.core.status().link == LinkState::Connected
        });
        for order in 1..=3 {
            // A short triangle from the robot's boot pose (200, 200) mm back to it.
            let id = format!("order-{order}");
            let message = order_json(
                &id,
                0,
                &[
                    ("n1", 0.2, 0.2, true),
                    ("n2", 0.32, 0.2, true),
                    ("n3", 0.26, 0.3, true),
                    ("n4", 0.2, 0.2, true),
                ],
            );
            rig.order(&message);
            let deadline = rig.now + 30_000;
            loop {
                rig.step();
                let state = rig.state();
                assert!(
                    state.errors.is_empty(),
                    "seed {seed}, {id}: {:?}",
                    state.errors
                );
                if state.order_id == id && state.node_states.is_empty() && !state.driving {
                    assert_eq!(state.last_node_id, "n4", "seed {seed}, {id}");
                    break;
                }
                assert!(
                    rig.now < deadline,
                    "seed {seed}, {id} not finished: {state:?}"
                );
            }
            assert_eq!(rig.robot.state(), waylink_protocol::MissionState::Completed);
        }
    }
}

#[test]
fn an_instant_action_over_a_limit_is_a_validation_error_and_not_carried_out() {
    let mut rig = Rig::new();
    let parameters: Vec<Value> = (0..17)
        .map(|i| json!({"key": format!("k{i}"), "value": i}))
        .collect();
    rig.instant(json!([
        {"actionType": "startPause", "actionId": "p17", "blockingType": "HARD",
         "actionParameters": parameters},
        {"actionType": "stateRequest", "actionId": "s1", "blockingType": "NONE"}
    ]));
    let state = rig.state();
    assert_eq!(error_types(&state), ["validationError"]);
    let description = state.errors[0].error_description.clone().unwrap();
    assert!(
        description.contains("action p17 has 17 parameters, more than the 16 taken"),
        "{description}"
    );
    assert_eq!(action_status(&state, "p17"), None, "not carried out");
    assert_eq!(action_status(&state, "s1"), Some(ActionStatus::Finished));
    assert!(rig.take_requests().is_empty(), "nothing sent to the robot");
}

#[test]
fn instant_actions_are_taken_under_the_draft_name_of_their_array_too() {
    let mut rig = Rig::new();
    let header = json!({
        "headerId": 3, "timestamp": "2026-01-01T12:00:01.00Z", "version": "2.0.0",
        "manufacturer": "waylink", "serialNumber": "emu1"
    });
    let action = json!([{"actionType": "stateRequest", "actionId": "s1", "blockingType": "NONE"}]);
    let mut draft = header.clone();
    draft["instantActions"] = action.clone();
    rig.send("instantActions", &draft);
    assert_eq!(
        action_status(&rig.state(), "s1"),
        Some(ActionStatus::Finished)
    );
    let mut both = draft;
    both["actions"] = action;
    rig.send("instantActions", &both);
    let state = rig.state();
    let error = state.errors.last().unwrap();
    assert_eq!(error.error_type, "validationError");
    assert!(
        error
            .error_description
            .as_ref()
            .unwrap()
            .contains("duplicate field"),
        "{error:?}"
    );
}

#[test]
fn in_2_0_every_message_carries_2_0_0_and_leaves_out_what_2_1_added() {
    let mut vehicle = Vehicle::new(
        VehicleConfig {
            version: Version::V2_0,
            ..config()
        },
        EPOCH,
    );
    vehicle.on_connected(0);
    vehicle.on_status(0, standing_robot());
    let order = json!({"headerId": 1, "timestamp": "2026-01-01T12:00:01.00Z", "version": "2.0.0",
        "manufacturer": "waylink", "serialNumber": "emu1", "orderId": "x"});
    vehicle.on_message(
        10,
        "uagv/v2/waylink/emu1/order",
        order.to_string().as_bytes(),
    );
    vehicle.on_message(
        20,
        "uagv/v2/waylink/emu1/order",
        three_nodes().to_string().as_bytes(),
    );
    vehicle.on_tick(100);
    let publishes: Vec<Publish> = vehicle
        .take_outputs()
        .into_iter()
        .filter_map(|o| match o {
            Output::Publish(p) => Some(p),
            Output::Session { .. } => None,
        })
        .collect();
    let mut topics: Vec<Topic> = publishes.iter().map(|p| p.topic).collect();
    topics.sort_by_key(|t| t.name());
    topics.dedup();
    assert_eq!(topics.len(), 4, "{topics:?}");
    for publish in &publishes {
        let message: Value = serde_json::from_slice(&publish.payload).unwrap();
        assert_eq!(message["version"], "2.0.0", "{message}");
        assert!(message.get("vehicleConfig").is_none(), "{message}");
    }
    // The lost link's error has a hint in 2.1.0.
    vehicle.on_status(200, RobotView::unknown());
    let state = vehicle.state();
    assert_eq!(error_types(&state), ["robotLinkLost"]);
    assert!(
        state.errors.iter().all(|e| e.error_hint.is_none()),
        "{:?}",
        state.errors
    );
    assert_eq!(node_ids(&state), ["n2", "n3"]);
    assert!(state.node_states.iter().all(|n| n.node_position.is_none()));
}

/// The header id of a connection message.
fn header_id(publish: &Publish) -> u64 {
    let message: Value = serde_json::from_slice(&publish.payload).unwrap();
    message["headerId"].as_u64().unwrap()
}

#[test]
fn each_will_follows_the_online_of_its_connection_and_is_followed_by_what_comes_next() {
    let mut vehicle = Vehicle::new(config(), EPOCH);
    let will = |connection, now| {
        connection_message(
            &config(),
            EPOCH,
            now,
            connection,
            ConnectionState::Connectionbroken,
        )
    };
    let mut ids = vec![header_id(&will(0, 0))];
    vehicle.on_connected(5);
    let online = vehicle.take_outputs().into_iter().find_map(|o| match o {
        Output::Publish(p) if p.topic == Topic::Connection => Some(p),
        _ => None,
    });
    ids.insert(0, header_id(&online.unwrap()));
    // The broker went away; the next connection, made 60 s later, has a will of its own.
    vehicle.on_disconnected();
    let second = will(1, 60_000);
    let message: Value = serde_json::from_slice(&second.payload).unwrap();
    assert_eq!(message["timestamp"], "2026-01-01T00:01:00.000Z");
    vehicle.on_connected(60_010);
    let online = vehicle.connection(60_010, ConnectionState::Online);
    ids.extend([header_id(&online), header_id(&second)]);
    ids.push(header_id(
        &vehicle.connection(70_000, ConnectionState::Offline),
    ));
    assert_eq!(ids, [0, 1, 2, 3, 4], "ONLINE, will, ONLINE, will, OFFLINE");
}

/// A vehicle over a real session core and the real firmware, millisecond by millisecond: the
/// vehicle's session requests carried out on the core, the robot's true pose at hand. The wire
/// between core and robot is direct, or simulated links that delay and reorder frames both ways.
struct Driven {
    vehicle: Vehicle,
    core: SessionCore,
    robot: Box<EmulatedFirmware>,
    /// The simulated links to the robot and back; none for a direct wire.
    links: Option<(SimLink, SimLink)>,
    carry: f64,
    now: u64,
    /// Command id on the core → the vehicle's token.
    commands: Vec<(u16, u64)>,
    /// The states published, with the time (the index into `poses`).
    states: Vec<(usize, State)>,
    /// Every pose the robot held, mm.
    poses: Vec<(f64, f64)>,
}

impl Driven {
    /// The paper's robot at (200, 200) mm on a direct wire, sending `telemetry_hz` telemetry
    /// frames a second.
    fn new(telemetry_hz: u16) -> Self {
        let firmware = FirmwareConfig {
            telemetry_hz,
            ..FirmwareConfig::default()
        };
        Self::over(firmware, 1, None)
    }

    /// The paper's robot behind the `lossy` robot's links (latency 20 ms, jitter 10 ms), their
    /// delays drawn from `seed`.
    fn reordering(seed: u64) -> Self {
        let model = LinkModel {
            latency_ms: 20,
            jitter_ms: 10,
            ..LinkModel::default()
        };
        let links = (
            SimLink::new(model.clone(), seed * 2),
            SimLink::new(model, seed * 2 + 1),
        );
        Self::over(FirmwareConfig::default(), seed, Some(links))
    }

    fn over(firmware: FirmwareConfig, seed: u64, links: Option<(SimLink, SimLink)>) -> Self {
        let mut core = SessionCore::new(
            "emu1",
            "test",
            SessionConfig::default(),
            EPOCH,
            Box::new(RandomIds::seeded(seed)),
        );
        core.on_connected(0);
        let mut vehicle = Vehicle::new(config(), EPOCH);
        vehicle.on_connected(0);
        Self {
            vehicle,
            core,
            robot: boot(firmware, 1).unwrap(),
            links,
            carry: 0.0,
            now: 0,
            commands: Vec::new(),
            states: Vec::new(),
            poses: Vec::new(),
        }
    }

    /// One millisecond: bytes both ways, the robot's ticks, the session's timers, then the
    /// vehicle sees the status and its requests go to the session.
    fn step(&mut self) {
        let now = self.now;
        let out = self.core.take_output();
        match &mut self.links {
            None => self.robot.receive(now, &out),
            Some((up, _)) => {
                for frame in out.split_inclusive(|&b| b == 0) {
                    up.send(now, frame);
                }
                while let Some(frame) = up.receive(now) {
                    self.robot.receive(now, &frame);
                }
            }
        }
        advance(&mut self.robot, now, 1.0, &mut self.carry);
        let pose = self.robot.pose();
        self.poses.push((pose.x, pose.y));
        let mut frames = Frames::default();
        self.robot.transmit(&mut frames);
        match &mut self.links {
            None => {
                for frame in frames.0 {
                    self.core.on_bytes(now, &frame);
                }
            }
            Some((_, down)) => {
                for frame in frames.0 {
                    down.send(now, &frame);
                }
                while let Some(frame) = down.receive(now) {
                    self.core.on_bytes(now, &frame);
                }
            }
        }
        self.core.poll(now);
        self.core.take_effects();
        for (id, command, outcome) in self.core.take_outcomes() {
            if let Some(at) = self.commands.iter().position(|(c, _)| *c == id) {
                let (_, token) = self.commands.remove(at);
                let reply = SessionReply::Commanded(Ok(describe(&command, outcome)));
                self.vehicle.on_reply(now, token, reply);
            }
        }
        self.vehicle
            .on_status(now, RobotView::of(&self.core.status()));
        self.vehicle.on_tick(now);
        self.collect();
        self.now += 1;
    }

    /// The latest state published.
    fn state(&self) -> State {
        self.states.last().expect("a state was published").1.clone()
    }

    fn collect(&mut self) {
        let now = self.now;
        for output in self.vehicle.take_outputs() {
            match output {
                Output::Publish(p) if p.topic == Topic::State => {
                    let state = serde_json::from_slice(&p.payload).unwrap();
                    self.states.push((self.poses.len() - 1, state));
                }
                Output::Publish(_) => {}
                Output::Session { token, request } => match request {
                    SessionRequest::Upload(points) => {
                        let result = self
                            .core
                            .upload(now, &points, false)
                            .map_err(|e| e.to_string());
                        self.vehicle
                            .on_reply(now, token, SessionReply::Uploaded(result));
                    }
                    SessionRequest::Command(command) => match self.core.command(now, command) {
                        Ok(id) => self.commands.push((id, token)),
                        Err(refusal) => {
                            let reply = SessionReply::Commanded(Err(refusal.to_string()));
                            self.vehicle.on_reply(now, token, reply);
                        }
                    },
                },
            }
        }
    }

    fn run_until(&mut self, limit_ms: u64, mut done: impl FnMut(&Self) -> bool) {
        let deadline = self.now + limit_ms;
        while !done(self) {
            assert!(
                self.now < deadline,
                "not within {limit_ms} ms: {:#?}",
                self.states.last()
            );
            self.step();
        }
    }

    fn order(&mut self, message: &Value) {
        let payload = serde_json::to_vec(message).unwrap();
        self.vehicle
            .on_message(self.now, "uagv/v2/waylink/emu1/order", &payload);
        self.collect();
    }

    fn finished(&self, order_id: &str) -> bool {
        self.states
            .last()
            .is_some_and(|(_, s)| s.order_id == order_id && s.node_states.is_empty() && !s.driving)
    }
}

/// Two orders in a row, the second beginning where the first ended: each node is reported
/// traversed only once the robot has come within the node's deviation of it (the first
/// mission's last target is no progress of the second's).
#[test]
fn a_next_order_progresses_only_with_the_robot_on_its_own_mission() {
    let mut rig = Driven::new(5);
    rig.run_until(2_000, |r| r.core.status().pose.is_some());
    let first = order_json(
        "o-1",
        0,
        &[
            ("n1", 0.2, 0.2, true),
            ("n2", 0.4, 0.2, true),
            ("n3", 0.4, 0.4, true),
        ],
    );
    let second = order_json(
        "o-2",
        0,
        &[
            ("n3", 0.4, 0.4, true),
            ("n4", 0.2, 0.4, true),
            ("n5", 0.3, 0.3, true),
        ],
    );
    let nodes: HashMap<&str, (f64, f64)> = [
        ("n1", (200.0, 200.0)),
        ("n2", (400.0, 200.0)),
        ("n3", (400.0, 400.0)),
        ("n4", (200.0, 400.0)),
        ("n5", (300.0, 300.0)),
    ]
    .into();
    rig.order(&first);
    rig.run_until(60_000, |r| r.finished("o-1"));
    let second_at = rig.poses.len();
    rig.order(&second);
    rig.run_until(60_000, |r| r.finished("o-2"));
    // The orders' allowedDeviationXY, 0.05 m, is above the robot's d_T.
    let deviation_mm = 50.0;
    for (at, state) in rig.states.iter().filter(|(_, s)| !s.order_id.is_empty()) {
        let (x, y) = nodes[state.last_node_id.as_str()];
        let since = if state.order_id == "o-2" {
            second_at
        } else {
            0
        };
        let reached = rig.poses[since.min(*at)..=*at]
            .iter()
            .any(|(px, py)| (px - x).hypot(py - y) <= deviation_mm);
        assert!(
            reached,
            "{} of {} reported traversed at {at} ms before the robot came within {deviation_mm} mm of it",
            state.last_node_id, state.order_id
        );
    }
}

/// A master that sends the next order as soon as a state says the last one finished, from the
/// node it finished at: the robot's standing pose is known by then (the robot sends it before
/// it says the mission ended), so the order is taken even with the robot's own d_T as the
/// allowed deviation and telemetry once a second, 40 mm of driving apart.
#[test]
fn the_next_order_from_the_node_an_order_finished_at_is_taken_at_once() {
    let mut rig = Driven::new(1);
    rig.run_until(2_000, |r| r.core.status().pose.is_some());
    rig.order(&order_json(
        "o-1",
        0,
        &[("n1", 0.2, 0.2, true), ("n2", 0.5, 0.2, true)],
    ));
    rig.run_until(60_000, |r| r.finished("o-1"));
    let mut second = order_json("o-2", 0, &[("n2", 0.5, 0.2, true), ("n3", 0.5, 0.4, true)]);
    second["nodes"][0]["nodePosition"]["allowedDeviationXY"] = json!(0.0);
    rig.order(&second);
    let state = rig.state();
    assert!(state.errors.is_empty(), "{:?}", state.errors);
    assert_eq!(state.order_id, "o-2");
    rig.run_until(60_000, |r| r.finished("o-2"));
}
