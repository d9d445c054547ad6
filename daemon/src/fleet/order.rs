//! Orders: an `order` message checked against what a Waylink robot can do ([`check_order`]),
//! and the order a vehicle is executing ([`ActiveOrder`]): what is left of it, how an update
//! stitches on, and how its base becomes missions ([`Segment`]s) the robot drives.
//!
//! The robot protocol has no "append to the running mission", so an order's base is driven in
//! segments: the base known when driving starts becomes one mission (the robot's position
//! first, then the positions of the base nodes after the one it stands on); base nodes an
//! update adds while it drives become the next mission, uploaded from the robot's pose once the
//! current one is completed. The robot stops at the decision point for that upload (see
//! docs/FLEET.md for its cost).

use std::collections::VecDeque;

use waylink_firmware::Point;
use waylink_firmware::path::MAX_COORDINATE_MM;

use super::messages::{self, Edge, EdgeState, ErrorReference, NodeState, Order};

/// Largest message taken on `order` or `instantActions`, bytes; larger ones are refused with
/// a `validationError`. (The broker sends none past [`MAX_PACKET_BYTES`].)
pub const MAX_MESSAGE_BYTES: usize = 256 * 1024;
/// Largest MQTT packet the client reads at all, bytes: its MQTT 5 Maximum Packet Size, past
/// which the broker drops a message for it.
pub const MAX_PACKET_BYTES: usize = 1024 * 1024;
/// Most nodes an order message may have, and an order may hold at once.
pub const MAX_NODES: usize = 1000;
/// Longest id (orderId, nodeId, edgeId, mapId, actionId, actionType), bytes.
pub const MAX_ID_LEN: usize = 128;
/// Longest free text (descriptions), bytes.
pub const MAX_TEXT_LEN: usize = 1024;

/// Why a message was refused: one entry of the state's `errors`.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    /// `validationError`, `orderError`, `orderUpdateError`, `noRouteError`, …
    pub error_type: &'static str,
    /// What is wrong, in a sentence.
    pub description: String,
    /// What it concerns.
    pub references: Vec<ErrorReference>,
}

impl Refusal {
    /// A refusal of type `error_type`.
    pub fn new(error_type: &'static str, description: impl Into<String>) -> Self {
        Self {
            error_type,
            description: description.into(),
            references: Vec::new(),
        }
    }

    /// Adds the reference `key` = `value`.
    pub fn with(mut self, key: &str, value: impl Into<String>) -> Self {
        self.references.push(ErrorReference::new(key, value));
        self
    }

    /// The refusal as a state `errors` entry (a warning: the vehicle still takes orders).
    pub fn into_error(self) -> messages::Error {
        messages::Error {
            error_type: self.error_type.to_string(),
            error_references: self.references,
            error_description: Some(self.description),
            error_hint: None,
            error_level: messages::ErrorLevel::Warning,
        }
    }
}

/// A malformed message: `validationError`.
pub const VALIDATION_ERROR: &str = "validationError";
/// Something the vehicle cannot do: `orderError`.
pub const ORDER_ERROR: &str = "orderError";
/// An update that does not fit the current order: `orderUpdateError`.
pub const ORDER_UPDATE_ERROR: &str = "orderUpdateError";
/// A route the vehicle cannot take (its start too far, a map it does not know): `noRouteError`.
pub const NO_ROUTE_ERROR: &str = "noRouteError";

/// What the robot can do, for checking an order.
#[derive(Debug, Clone, PartialEq)]
pub struct Capabilities {
    /// The map positions must be on.
    pub map_id: String,
    /// The robot's waypoint transition distance d_T, mm: it counts a node traversed within it.
    pub d_t_mm: f64,
    /// Its highest speed v_max, mm/s.
    pub v_max_mm_s: f64,
    /// Its highest rotation speed ω_max, rad/s.
    pub omega_max: f64,
    /// Its height, m.
    pub height_m: f64,
}

/// A node of an accepted order, with its position in millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderNode {
    /// The node as the state reports it.
    pub state: NodeState,
    /// Position, mm (`None` for a horizon node without one).
    pub at_mm: Option<Point>,
    /// `allowedDeviationXY`, mm, if given and positive.
    pub deviation_mm: Option<f64>,
}

/// A checked order message.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedOrder {
    /// Order id.
    pub order_id: String,
    /// Update id.
    pub order_update_id: u32,
    /// Nodes, base first.
    pub nodes: Vec<OrderNode>,
    /// Edges, base first.
    pub edges: Vec<EdgeState>,
    /// Released nodes.
    pub base_len: usize,
}

impl CheckedOrder {
    /// The first node (the vehicle stands on it, or it is the stitching node).
    pub fn first(&self) -> &OrderNode {
        &self.nodes[0]
    }
}

fn check_len(what: &str, value: &str, limit: usize) -> Result<(), Refusal> {
    if value.len() > limit {
        return Err(Refusal::new(
            VALIDATION_ERROR,
            format!("{what} is {} bytes long, more than {limit}", value.len()),
        )
        .with("field", what));
    }
    Ok(())
}

/// Checks that a message is for this vehicle and in version 2.
pub fn check_header(
    header: &messages::Header,
    manufacturer: &str,
    serial_number: &str,
    speaks: messages::Version,
) -> Result<(), Refusal> {
    if header.manufacturer != manufacturer || header.serial_number != serial_number {
        return Err(Refusal::new(
            VALIDATION_ERROR,
            format!(
                "the message is addressed to {}/{}, this vehicle is {manufacturer}/{serial_number}",
                header.manufacturer, header.serial_number
            ),
        )
        .with("headerId", header.header_id.to_string()));
    }
    if !header.version.starts_with("2.") {
        return Err(Refusal::new(
            VALIDATION_ERROR,
            format!(
                "protocol version {} is not 2.x (this vehicle speaks {speaks})",
                header.version
            ),
        )
        .with("headerId", header.header_id.to_string()));
    }
    Ok(())
}

/// Parses `payload` as JSON of type `T`, within [`MAX_MESSAGE_BYTES`].
pub fn parse<T: serde::de::DeserializeOwned>(topic: &str, payload: &[u8]) -> Result<T, Refusal> {
    if payload.len() > MAX_MESSAGE_BYTES {
        return Err(Refusal::new(
            VALIDATION_ERROR,
            format!(
                "the {topic} message is {} bytes, more than the {MAX_MESSAGE_BYTES} taken",
                payload.len()
            ),
        )
        .with("topic", topic));
    }
    serde_json::from_slice(payload).map_err(|error| {
        Refusal::new(
            VALIDATION_ERROR,
            format!("malformed {topic} message: {error}"),
        )
        .with("topic", topic)
    })
}

/// Checks `order` (already for this vehicle) against the specification's structure and what
/// the robot can do; on success, the order in millimetres.
pub fn check_order(order: &Order, can: &Capabilities) -> Result<CheckedOrder, Refusal> {
    let refs = |r: Refusal| {
        r.with("orderId", order.order_id.clone())
            .with("orderUpdateId", order.order_update_id.to_string())
    };
    check_structure(order).map_err(refs)?;
    check_capabilities(order, can).map_err(refs)?;
    let base_len = order.nodes.iter().take_while(|n| n.released).count();
    let nodes = order
        .nodes
        .iter()
        .map(|node| {
            let at_mm = node.node_position.as_ref().map(|p| Point {
                x: p.x * 1000.0,
                y: p.y * 1000.0,
            });
            let deviation_mm = node
                .node_position
                .as_ref()
                .and_then(|p| p.allowed_deviation_xy)
                .filter(|d| *d > 0.0)
                .map(|d| d * 1000.0);
            OrderNode {
                state: NodeState {
                    node_id: node.node_id.clone(),
                    sequence_id: node.sequence_id,
                    node_description: node.node_description.clone(),
                    released: node.released,
                    node_position: node.node_position.clone(),
                },
                at_mm,
                deviation_mm,
            }
        })
        .collect();
    let edges = order
        .edges
        .iter()
        .map(|edge| EdgeState {
            edge_id: edge.edge_id.clone(),
            sequence_id: edge.sequence_id,
            edge_description: edge.edge_description.clone(),
            released: edge.released,
        })
        .collect();
    Ok(CheckedOrder {
        order_id: order.order_id.clone(),
        order_update_id: order.order_update_id,
        nodes,
        edges,
        base_len,
    })
}

/// The specification's rules of an order's graph: validationError.
fn check_structure(order: &Order) -> Result<(), Refusal> {
    let invalid = |text: String| Refusal::new(VALIDATION_ERROR, text);
    check_len("orderId", &order.order_id, MAX_ID_LEN)?;
    if order.order_id.is_empty() {
        return Err(invalid("orderId is empty".into()));
    }
    if order.nodes.is_empty() {
        return Err(invalid("the order has no node".into()));
    }
    if order.nodes.len() > MAX_NODES {
        return Err(invalid(format!(
            "the order has {} nodes, more than the {MAX_NODES} taken",
            order.nodes.len()
        )));
    }
    if order.edges.len() + 1 != order.nodes.len() {
        return Err(invalid(format!(
            "the order has {} nodes and {} edges: it needs one edge fewer than nodes",
            order.nodes.len(),
            order.edges.len()
        )));
    }
    for node in &order.nodes {
        check_len("nodeId", &node.node_id, MAX_ID_LEN)?;
        if let Some(text) = &node.node_description {
            check_len("nodeDescription", text, MAX_TEXT_LEN)?;
        }
        if let Some(position) = &node.node_position {
            check_len("mapId", &position.map_id, MAX_ID_LEN)?;
            if !position.x.is_finite() || !position.y.is_finite() {
                return Err(invalid(format!(
                    "node {} has a position that is not a finite number",
                    node.node_id
                ))
                .with("nodeId", node.node_id.clone()));
            }
        }
    }
    let mut last_sequence: Option<u32> = None;
    let mut unreleased = false;
    for (index, node) in order.nodes.iter().enumerate() {
        let edge = order.edges.get(index);
        let steps = std::iter::once((node.sequence_id, node.released, "node", &node.node_id))
            .chain(edge.map(|e| (e.sequence_id, e.released, "edge", &e.edge_id)));
        for (sequence_id, released, kind, id) in steps {
            if last_sequence.is_some_and(|last| sequence_id <= last) {
                return Err(invalid(format!(
                    "{kind} {id} has sequenceId {sequence_id}, not above the one before it: nodes and edges alternate with rising sequenceIds"
                ))
                .with(&format!("{kind}Id"), id.clone()));
            }
            last_sequence = Some(sequence_id);
            if released && unreleased {
                return Err(invalid(format!(
                    "{kind} {id} is released after an unreleased node or edge"
                ))
                .with(&format!("{kind}Id"), id.clone()));
            }
            unreleased |= !released;
        }
        if let Some(edge) = edge {
            check_len("edgeId", &edge.edge_id, MAX_ID_LEN)?;
            if let Some(text) = &edge.edge_description {
                check_len("edgeDescription", text, MAX_TEXT_LEN)?;
            }
            let next = &order.nodes[index + 1];
            if edge.start_node_id != node.node_id || edge.end_node_id != next.node_id {
                return Err(invalid(format!(
                    "edge {} joins {} to {}, but it lies between nodes {} and {}",
                    edge.edge_id, edge.start_node_id, edge.end_node_id, node.node_id, next.node_id
                ))
                .with("edgeId", edge.edge_id.clone()));
            }
        }
    }
    if !order.nodes[0].released {
        return Err(invalid("the first node is not released".into())
            .with("nodeId", order.nodes[0].node_id.clone()));
    }
    Ok(())
}

/// What a Waylink robot cannot do: orderError (noRouteError for an unknown map or a position
/// out of its range).
fn check_capabilities(order: &Order, can: &Capabilities) -> Result<(), Refusal> {
    let cannot = |text: String| Refusal::new(ORDER_ERROR, text);
    if let Some(zone_set) = &order.zone_set_id {
        return Err(cannot(format!(
            "zone set {zone_set}: Waylink robots do not use zones"
        ))
        .with("zoneSetId", zone_set.clone()));
    }
    for (index, node) in order.nodes.iter().enumerate() {
        let node_ref = |r: Refusal| r.with("nodeId", node.node_id.clone());
        if let Some(action) = node.actions.first() {
            return Err(node_ref(cannot(format!(
                "node {} has action {} ({}): Waylink robots only drive, they carry out no node actions",
                node.node_id, action.action_id, action.action_type
            )))
            .with("actionId", action.action_id.clone()));
        }
        let Some(position) = &node.node_position else {
            if node.released {
                return Err(node_ref(cannot(format!(
                    "node {} has no nodePosition: Waylink robots drive to positions",
                    node.node_id
                ))));
            }
            continue;
        };
        let field = |name: &str| format!("nodes[{index}].nodePosition.{name}");
        if position.map_id != can.map_id {
            return Err(node_ref(Refusal::new(
                NO_ROUTE_ERROR,
                format!(
                    "node {} is on map {}, this vehicle knows only map {}",
                    node.node_id, position.map_id, can.map_id
                ),
            ))
            .with("mapId", position.map_id.clone()));
        }
        let limit = MAX_COORDINATE_MM / 1000.0;
        if position.x.abs() > limit || position.y.abs() > limit {
            return Err(node_ref(Refusal::new(
                NO_ROUTE_ERROR,
                format!(
                    "node {} at ({}, {}) m is outside the robot's range of ±{limit} m",
                    node.node_id, position.x, position.y
                ),
            )));
        }
        if position.theta.is_some() {
            return Err(node_ref(cannot(format!(
                "node {} asks for a heading (theta): Waylink robots cannot take a heading on a node",
                node.node_id
            )))
            .with("field", field("theta")));
        }
        if let Some(deviation) = position.allowed_deviation_xy
            && deviation > 0.0
            && deviation * 1000.0 < can.d_t_mm
        {
            return Err(node_ref(cannot(format!(
                "node {} allows a deviation of {deviation} m, but the robot counts a node traversed within its d_T of {} m",
                node.node_id,
                can.d_t_mm / 1000.0
            )))
            .with("field", field("allowedDeviationXY")));
        }
    }
    for (index, edge) in order.edges.iter().enumerate() {
        check_edge(index, edge, can)?;
    }
    Ok(())
}

fn check_edge(index: usize, edge: &Edge, can: &Capabilities) -> Result<(), Refusal> {
    let cannot = |what: &str, why: String| {
        Refusal::new(ORDER_ERROR, format!("edge {} {why}", edge.edge_id))
            .with("edgeId", edge.edge_id.clone())
            .with("field", format!("edges[{index}].{what}"))
    };
    if let Some(action) = edge.actions.first() {
        return Err(cannot(
            "actions",
            format!(
                "has action {} ({}): Waylink robots carry out no edge actions",
                action.action_id, action.action_type
            ),
        ));
    }
    if edge.trajectory.is_some() {
        return Err(cannot(
            "trajectory",
            "has a NURBS trajectory: Waylink robots drive straight between nodes".into(),
        ));
    }
    if edge.corridor.is_some() {
        return Err(cannot(
            "corridor",
            "has a corridor: Waylink robots do not avoid obstacles".into(),
        ));
    }
    if edge.orientation.is_some() || edge.orientation_type.is_some() {
        return Err(cannot(
            "orientation",
            "asks for an orientation: Waylink robots always drive forwards along the edge".into(),
        ));
    }
    if edge.direction.is_some() {
        return Err(cannot(
            "direction",
            "gives a junction direction: Waylink robots are not line-guided".into(),
        ));
    }
    if edge.rotation_allowed == Some(false) {
        return Err(cannot(
            "rotationAllowed",
            "forbids rotation: Waylink robots turn while they drive".into(),
        ));
    }
    if let Some(speed) = edge.max_speed
        && speed * 1000.0 < can.v_max_mm_s
    {
        return Err(cannot(
            "maxSpeed",
            format!(
                "allows {speed} m/s, less than the robot's v_max of {} m/s (lower v_max on the robot first)",
                can.v_max_mm_s / 1000.0
            ),
        ));
    }
    if let Some(rate) = edge.max_rotation_speed
        && rate < can.omega_max
    {
        return Err(cannot(
            "maxRotationSpeed",
            format!(
                "allows {rate} rad/s, less than the robot's ω_max of {} rad/s",
                can.omega_max
            ),
        ));
    }
    if let Some(height) = edge.max_height
        && height < can.height_m
    {
        return Err(cannot(
            "maxHeight",
            format!(
                "allows {height} m, less than the robot's height of {} m",
                can.height_m
            ),
        ));
    }
    Ok(())
}

/// The mission that drives part of an order's base.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// The waypoints, mm: the robot's position, then the positions of the nodes.
    pub points: Vec<Point>,
    /// For each waypoint, how many of the order's remaining nodes are traversed once the robot
    /// has reached it (waypoint 0 covers nodes at the robot's position).
    pub traversed_at: Vec<usize>,
}

/// The order a vehicle holds: what is left of it and where it stands.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveOrder {
    /// Order id.
    pub order_id: String,
    /// Latest accepted update.
    pub order_update_id: u32,
    /// The last node traversed.
    pub last: NodeState,
    /// Nodes still to traverse: the rest of the base, then the horizon.
    pub nodes: VecDeque<OrderNode>,
    /// Edges still to traverse (`edges[0]` leads from `last` to `nodes[0]`).
    pub edges: VecDeque<EdgeState>,
    /// Released nodes in `nodes`.
    pub base_len: usize,
    /// Cancelled by `cancelOrder`: no update may follow.
    pub cancelled: bool,
}

impl ActiveOrder {
    /// The order `order` begins, the vehicle standing on its first node.
    pub fn new(order: CheckedOrder) -> Self {
        let mut nodes: VecDeque<OrderNode> = order.nodes.into();
        let first = nodes.pop_front().expect("a checked order has a node");
        Self {
            order_id: order.order_id,
            order_update_id: order.order_update_id,
            last: first.state,
            base_len: order.base_len - 1,
            nodes,
            edges: order.edges.into(),
            cancelled: false,
        }
    }

    /// True while nodes are left to traverse (base or horizon): the vehicle is executing the
    /// order or waiting for an update.
    pub fn is_open(&self) -> bool {
        !self.nodes.is_empty()
    }

    /// The decision point: the last node of the base (the last node traversed if the base is
    /// done).
    pub fn decision_point(&self) -> &NodeState {
        match self.base_len {
            0 => &self.last,
            n => &self.nodes[n - 1].state,
        }
    }

    /// Stitches `update` (same order, higher update id) on: its first node must be the
    /// decision point; the horizon is replaced by what it brings.
    pub fn stitch(&mut self, update: CheckedOrder) -> Result<(), Refusal> {
        let refusal = |text: String| {
            Refusal::new(ORDER_UPDATE_ERROR, text)
                .with("orderId", update.order_id.clone())
                .with("orderUpdateId", update.order_update_id.to_string())
        };
        if self.cancelled {
            return Err(refusal(format!(
                "order {} was cancelled: send a new order",
                self.order_id
            )));
        }
        let decision = self.decision_point();
        let first = &update.first().state;
        if first.node_id != decision.node_id || first.sequence_id != decision.sequence_id {
            return Err(refusal(format!(
                "the update begins at node {} (sequenceId {}), not at the decision point {} (sequenceId {})",
                first.node_id, first.sequence_id, decision.node_id, decision.sequence_id
            ))
            .with("nodeId", first.node_id.clone()));
        }
        let kept = self.base_len + update.nodes.len() - 1;
        if kept > MAX_NODES {
            return Err(refusal(format!(
                "the order would hold {kept} nodes, more than the {MAX_NODES} taken"
            )));
        }
        self.nodes.truncate(self.base_len);
        self.edges.truncate(self.base_len);
        self.nodes.extend(update.nodes.into_iter().skip(1));
        self.edges.extend(update.edges);
        self.base_len += update.base_len - 1;
        self.order_update_id = update.order_update_id;
        Ok(())
    }

    /// Marks the first `count` remaining nodes (and the edges to them) traversed.
    pub fn traverse(&mut self, count: usize) {
        for _ in 0..count.min(self.base_len) {
            if let Some(node) = self.nodes.pop_front() {
                self.last = node.state;
            }
            self.edges.pop_front();
            self.base_len -= 1;
        }
    }

    /// Drops what is left (a cancel, or a run that ended early); the last node stays.
    pub fn abandon(&mut self) {
        self.nodes.clear();
        self.edges.clear();
        self.base_len = 0;
    }

    /// The next mission: from the robot's position `robot` through the rest of the base
    /// (consecutive points the wire cannot tell apart are one waypoint); `None` if no base is
    /// left to drive.
    pub fn next_segment(&self, robot: Point) -> Option<Segment> {
        if self.base_len == 0 {
            return None;
        }
        let mut points = vec![robot];
        let mut traversed_at = vec![0];
        for (index, node) in self.nodes.iter().take(self.base_len).enumerate() {
            let at = node.at_mm.expect("released nodes have positions");
            let last = points[points.len() - 1];
            if (last.x as f32, last.y as f32) == (at.x as f32, at.y as f32) {
                *traversed_at.last_mut().expect("one waypoint at least") = index + 1;
            } else {
                points.push(at);
                traversed_at.push(index + 1);
            }
        }
        Some(Segment {
            points,
            traversed_at,
        })
    }

    /// Remaining nodes as the state reports them.
    pub fn node_states(&self) -> Vec<NodeState> {
        self.nodes.iter().map(|n| n.state.clone()).collect()
    }

    /// Remaining edges as the state reports them.
    pub fn edge_states(&self) -> Vec<EdgeState> {
        self.edges.iter().cloned().collect()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use serde_json::{Value, json};

    use super::*;

    fn can() -> Capabilities {
        Capabilities {
            map_id: "arena".into(),
            d_t_mm: 27.0,
            v_max_mm_s: 41.0,
            omega_max: 0.747,
            height_m: 0.05,
        }
    }

    /// An order shaped as the specification's examples: nodes with positions on a map, edges
    /// between them, released base and unreleased horizon.
    pub(crate) fn order_json(
        order_id: &str,
        update: u32,
        nodes: &[(&str, f64, f64, bool)],
    ) -> Value {
        order_from(order_id, update, 0, nodes)
    }

    /// An order whose first node has sequence id `first_sequence`.
    pub(crate) fn order_from(
        order_id: &str,
        update: u32,
        first_sequence: u32,
        nodes: &[(&str, f64, f64, bool)],
    ) -> Value {
        let node_values: Vec<Value> = nodes
            .iter()
            .enumerate()
            .map(|(i, (id, x, y, released))| {
                json!({
                    "nodeId": id,
                    "sequenceId": first_sequence + 2 * i as u32,
                    "released": released,
                    "nodePosition": {"x": x, "y": y, "mapId": "arena", "allowedDeviationXY": 0.05},
                    "actions": []
                })
            })
            .collect();
        let edge_values: Vec<Value> = nodes
            .windows(2)
            .enumerate()
            .map(|(i, pair)| {
                json!({
                    "edgeId": format!("e-{}-{}", pair[0].0, pair[1].0),
                    "sequenceId": first_sequence + 2 * i as u32 + 1,
                    "released": pair[1].3,
                    "startNodeId": pair[0].0,
                    "endNodeId": pair[1].0,
                    "actions": []
                })
            })
            .collect();
        json!({
            "headerId": 7,
            "timestamp": "2026-01-01T12:00:00.00Z",
            "version": "2.1.0",
            "manufacturer": "waylink",
            "serialNumber": "emu1",
            "orderId": order_id,
            "orderUpdateId": update,
            "nodes": node_values,
            "edges": edge_values
        })
    }

    fn checked(value: Value) -> Result<CheckedOrder, Refusal> {
        let order: Order = serde_json::from_value(value).unwrap();
        check_order(&order, &can())
    }

    #[test]
    fn an_order_becomes_millimetres_with_base_and_horizon() {
        let order = checked(order_json(
            "o1",
            0,
            &[
                ("a", 0.0, 0.0, true),
                ("b", 0.5, 0.0, true),
                ("c", 0.5, 0.25, false),
            ],
        ))
        .unwrap();
        assert_eq!(order.base_len, 2);
        assert_eq!(order.nodes[1].at_mm, Some(Point { x: 500.0, y: 0.0 }));
        assert_eq!(order.nodes[1].deviation_mm, Some(50.0));
        assert!(!order.edges[1].released);
    }

    fn refusal(value: Value) -> Refusal {
        checked(value).unwrap_err()
    }

    #[test]
    fn malformed_graphs_are_validation_errors() {
        let mut value = order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 1.0, 0.0, true)]);
        value["edges"][0]["endNodeId"] = json!("z");
        let error = refusal(value);
        assert_eq!(error.error_type, VALIDATION_ERROR);
        assert!(
            error.description.contains("edge e-a-b joins a to z"),
            "{error:?}"
        );

        let mut value = order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 1.0, 0.0, true)]);
        value["edges"] = json!([]);
        assert!(refusal(value).description.contains("one edge fewer"));

        let mut value = order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 1.0, 0.0, true)]);
        value["nodes"][1]["sequenceId"] = json!(1);
        assert!(refusal(value).description.contains("rising sequenceIds"));

        let value = order_json(
            "o1",
            0,
            &[
                ("a", 0.0, 0.0, true),
                ("b", 1.0, 0.0, false),
                ("c", 2.0, 0.0, true),
            ],
        );
        let error = refusal(value);
        assert!(
            error.description.contains("released after an unreleased"),
            "{error:?}"
        );
        assert_eq!(error.references[0], ErrorReference::new("edgeId", "e-b-c"));

        let mut value = order_json("o1", 0, &[("a", 0.0, 0.0, true)]);
        value["orderId"] = json!("x".repeat(MAX_ID_LEN + 1));
        assert!(
            refusal(value)
                .description
                .contains("orderId is 129 bytes long")
        );
    }

    #[test]
    fn what_a_robot_cannot_do_is_an_order_error_naming_the_field() {
        let base = || order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 1.0, 0.0, true)]);
        let cases: [(&str, Value, &str); 8] = [
            (
                "/nodes/1/actions",
                json!([{"actionType": "pick", "actionId": "p1", "blockingType": "HARD"}]),
                "no node actions",
            ),
            (
                "/edges/0/trajectory",
                json!({"degree": 1, "knotVector": [0, 1], "controlPoints": []}),
                "NURBS",
            ),
            (
                "/edges/0/corridor",
                json!({"leftWidth": 1, "rightWidth": 1}),
                "corridor",
            ),
            ("/edges/0/maxSpeed", json!(0.01), "v_max of 0.041"),
            ("/edges/0/rotationAllowed", json!(false), "forbids rotation"),
            ("/nodes/1/nodePosition/theta", json!(1.0), "heading"),
            (
                "/nodes/1/nodePosition/allowedDeviationXY",
                json!(0.01),
                "d_T of 0.027",
            ),
            ("/edges/0/orientation", json!(0.0), "orientation"),
        ];
        for (pointer, value, words) in cases {
            let mut order = base();
            set(&mut order, pointer, value);
            let error = refusal(order);
            assert_eq!(error.error_type, ORDER_ERROR, "{pointer}: {error:?}");
            assert!(error.description.contains(words), "{pointer}: {error:?}");
        }
    }

    /// Sets the field at JSON pointer `pointer` (its parent must exist).
    pub(crate) fn set(order: &mut Value, pointer: &str, value: Value) {
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        let object = order.pointer_mut(parent).unwrap().as_object_mut().unwrap();
        object.insert(key.to_string(), value);
    }

    #[test]
    fn an_unknown_map_or_a_far_position_is_a_no_route_error() {
        let mut value = order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 1.0, 0.0, true)]);
        value["nodes"][1]["nodePosition"]["mapId"] = json!("floor2");
        let error = refusal(value);
        assert_eq!(error.error_type, NO_ROUTE_ERROR);
        assert!(error.description.contains("knows only map arena"));
        let value = order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 101.0, 0.0, true)]);
        assert_eq!(refusal(value).error_type, NO_ROUTE_ERROR);
    }

    #[test]
    fn a_horizon_node_may_lack_a_position_but_a_released_one_may_not() {
        let mut value = order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 1.0, 0.0, false)]);
        value["nodes"][1]
            .as_object_mut()
            .unwrap()
            .remove("nodePosition");
        assert!(checked(value).is_ok());
        let mut value = order_json("o1", 0, &[("a", 0.0, 0.0, true), ("b", 1.0, 0.0, true)]);
        value["nodes"][1]
            .as_object_mut()
            .unwrap()
            .remove("nodePosition");
        assert!(refusal(value).description.contains("no nodePosition"));
    }

    #[test]
    fn an_update_stitches_on_at_the_decision_point_and_replaces_the_horizon() {
        let first = checked(order_json(
            "o1",
            0,
            &[
                ("a", 0.0, 0.0, true),
                ("b", 1.0, 0.0, true),
                ("c", 2.0, 0.0, false),
                ("d", 3.0, 0.0, false),
            ],
        ))
        .unwrap();
        let mut order = ActiveOrder::new(first);
        assert_eq!(order.decision_point().node_id, "b");
        assert_eq!(order.node_states().len(), 3);
        // The update re-sends b (sequenceId 2, the decision point), releases c and brings a
        // new horizon e.
        let update = order_from(
            "o1",
            1,
            2,
            &[
                ("b", 1.0, 0.0, true),
                ("c", 2.0, 0.0, true),
                ("e", 2.0, 1.0, false),
            ],
        );
        order.stitch(checked(update).unwrap()).unwrap();
        let ids: Vec<_> = order.node_states().into_iter().map(|n| n.node_id).collect();
        assert_eq!(ids, ["b", "c", "e"]);
        assert_eq!(order.base_len, 2);
        assert_eq!(order.order_update_id, 1);
        let edges: Vec<_> = order.edge_states().into_iter().map(|e| e.edge_id).collect();
        assert_eq!(edges, ["e-a-b", "e-b-c", "e-c-e"]);

        let wrong = order_json("o1", 2, &[("x", 1.0, 0.0, true), ("y", 2.0, 0.0, true)]);
        let error = order.stitch(checked(wrong).unwrap()).unwrap_err();
        assert_eq!(error.error_type, ORDER_UPDATE_ERROR);
        assert!(
            error.description.contains("not at the decision point c"),
            "{error:?}"
        );
    }

    #[test]
    fn a_segment_starts_at_the_robot_and_merges_points_the_wire_cannot_tell_apart() {
        let order = ActiveOrder::new(
            checked(order_json(
                "o1",
                0,
                &[
                    ("a", 0.0, 0.0, true),
                    ("b", 0.0, 0.0, true),
                    ("c", 0.5, 0.0, true),
                    ("d", 0.5, 0.0, true),
                    ("e", 0.5, 0.5, true),
                ],
            ))
            .unwrap(),
        );
        let segment = order.next_segment(Point { x: 3.0, y: -2.0 }).unwrap();
        assert_eq!(
            segment.points,
            [
                Point { x: 3.0, y: -2.0 },
                Point { x: 0.0, y: 0.0 },
                Point { x: 500.0, y: 0.0 },
                Point { x: 500.0, y: 500.0 }
            ]
        );
        assert_eq!(segment.traversed_at, [0, 1, 3, 4]);
        let mut order = order;
        order.traverse(3);
        assert_eq!(order.last.node_id, "d");
        assert_eq!(
            order
                .next_segment(Point { x: 500.0, y: 0.0 })
                .unwrap()
                .traversed_at,
            [0, 1]
        );
        order.traverse(1);
        assert!(order.next_segment(Point { x: 0.0, y: 0.0 }).is_none());
        assert!(!order.is_open());
    }
}
