//! A fleet over a real broker: two `waylinkd` with three emulated robots each on one mosquitto,
//! and a fleet master (an MQTT client) that sends every robot a VDA 5050 order and watches it
//! finish through the state messages, cancels one mid-run, sees a `kill -9` of a daemon turn its
//! robots' connection to CONNECTIONBROKEN and its restart bring them ONLINE, and sees orders
//! driven across a broker restart finish. Every message captured on the broker is checked
//! against the VDA 5050 2.1.0 test schemas.

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rumqttc::{Client, QoS};
use serde_json::{Value, json};
use waylink_e2e::broker::{Broker, Heard, listen};
use waylink_e2e::vda5050::{Version, validate_published};
use waylink_e2e::{Daemon, DaemonOptions, TempDir, bin, wait_seeing, wait_until};

/// Robot time per wall time of the emulated robots.
const SPEED: &str = "20";
/// Longest wait for any one step.
const STEP: Duration = Duration::from_secs(20);

/// What the master has seen: the latest state and connection of each vehicle, every
/// connection state in order, and what broke the schemas.
#[derive(Default)]
struct Seen {
    states: HashMap<String, Value>,
    /// Every state, in order.
    history: Vec<Value>,
    connections: HashMap<String, Vec<String>>,
    messages: usize,
    violations: Vec<String>,
    connects: usize,
}

impl Seen {
    /// Fails unless every message captured conformed to `version`'s schemas.
    fn assert_conform(&self, version: Version) {
        assert!(
            self.violations.is_empty(),
            "{} of {} messages break the {} schemas, first: {}",
            self.violations.len(),
            self.messages,
            version.as_str(),
            self.violations[0]
        );
    }
}

/// A fleet master: one MQTT connection to the broker, subscribed to every vehicle's topics,
/// speaking `version`.
struct Master {
    client: Client,
    seen: Arc<Mutex<Seen>>,
    version: Version,
}

impl Master {
    fn connect(port: u16, version: Version) -> Self {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let record = seen.clone();
        let client = listen(
            "fleet-master",
            port,
            1 << 20,
            256,
            "uagv/v2/waylink/+/+",
            QoS::AtLeastOnce,
            move |heard| {
                let mut seen = record.lock().unwrap();
                let publish = match heard {
                    Heard::Connected => {
                        seen.connects += 1;
                        return;
                    }
                    Heard::Message(publish) => publish,
                };
                seen.messages += 1;
                // In 2.0 this master names its instant actions' array as 2.0's drafts (and
                // masters written to them) did, which the daemon accepts and the published
                // 2.0.0 schema does not: only what the daemon sends is held to the schemas
                // then.
                if version == Version::V2_0 && publish.topic.ends_with("/instantActions") {
                    return;
                }
                if let Err(violation) =
                    validate_published(version, &publish.topic, &publish.payload)
                {
                    seen.violations.push(violation);
                }
                let parts: Vec<&str> = publish.topic.split('/').collect();
                let Ok(message) = serde_json::from_slice::<Value>(&publish.payload) else {
                    return;
                };
                let serial = parts[3].to_string();
                match parts[4] {
                    "state" => {
                        seen.history.push(message.clone());
                        seen.states.insert(serial, message);
                    }
                    "connection" => {
                        let state = message["connectionState"].as_str().unwrap_or("");
                        seen.connections
                            .entry(serial)
                            .or_default()
                            .push(state.to_string());
                    }
                    _ => {}
                }
            },
        );
        Self {
            client,
            seen,
            version,
        }
    }

    fn send(&self, serial: &str, topic: &str, mut message: Value) {
        let header = json!({
            "headerId": 1, "timestamp": "2026-12-15T10:00:00.00Z", "version": self.version.as_str(),
            "manufacturer": "waylink", "serialNumber": serial
        });
        message
            .as_object_mut()
            .unwrap()
            .extend(header.as_object().unwrap().clone());
        self.client
            .publish(
                format!("uagv/v2/waylink/{serial}/{topic}"),
                QoS::AtMostOnce,
                false,
                message.to_string(),
            )
            .unwrap();
    }

    fn order(&self, serial: &str, order_id: &str, points: &[(f64, f64)]) {
        let nodes: Vec<Value> = points
            .iter()
            .enumerate()
            .map(|(i, (x, y))| {
                json!({
                    "nodeId": format!("n{i}"), "sequenceId": 2 * i, "released": true, "actions": [],
                    "nodePosition": {"x": x, "y": y, "mapId": "arena", "allowedDeviationXY": 0.05}
                })
            })
            .collect();
        let edges: Vec<Value> = (1..points.len())
            .map(|i| {
                json!({
                    "edgeId": format!("e{i}"), "sequenceId": 2 * i - 1, "released": true,
                    "startNodeId": format!("n{}", i - 1), "endNodeId": format!("n{i}"),
                    "actions": []
                })
            })
            .collect();
        let order =
            json!({"orderId": order_id, "orderUpdateId": 0, "nodes": nodes, "edges": edges});
        self.send(serial, "order", order);
    }

    /// Sends one instant action; a 2.0 master names the array `instantActions`, as the drafts
    /// before 2.0.0 (and masters built on them) do.
    fn instant(&self, serial: &str, action_type: &str, action_id: &str) {
        let field = match self.version {
            Version::V2_0 => "instantActions",
            Version::V2_1 => "actions",
        };
        let actions = json!({field: [
            {"actionType": action_type, "actionId": action_id, "blockingType": "HARD"}
        ]});
        self.send(serial, "instantActions", actions);
    }

    /// Waits until the latest state of `serial` satisfies `condition`.
    fn wait_state(&self, serial: &str, what: &str, condition: impl Fn(&Value) -> bool) -> Value {
        wait_seeing(STEP, &format!("{serial}: {what}"), || {
            let seen = self.seen.lock().unwrap();
            match seen.states.get(serial) {
                Some(state) if condition(state) => Ok(state.clone()),
                Some(state) => Err(state.to_string()),
                None => Err("no state".to_string()),
            }
        })
    }

    /// Waits until the latest connection state of `serial` is `state`.
    fn wait_connection(&self, serial: &str, state: &str) {
        wait_until(STEP, &format!("{serial} {state}"), || {
            let seen = self.seen.lock().unwrap();
            let latest = seen.connections.get(serial)?.last()?;
            (latest == state).then_some(())
        });
    }

    fn connects(&self) -> usize {
        self.seen.lock().unwrap().connects
    }
}

/// Starts a `waylinkd` on the broker with emulated `robots` (names).
fn fleet_daemon(dir: &Path, broker: &str, robots: &[&str]) -> Daemon {
    let robots: Vec<String> = robots
        .iter()
        .map(|robot| format!("{robot}=emulator:speed={SPEED}"))
        .collect();
    let options = DaemonOptions {
        mqtt: Some(broker),
        ready_within: STEP,
        ..DaemonOptions::default()
    };
    Daemon::start_with(dir, &robots, options)
}

fn finished(order_id: &str, last: &str) -> impl Fn(&Value) -> bool {
    let (order_id, last) = (order_id.to_string(), last.to_string());
    move |s| {
        s["orderId"] == order_id.as_str()
            && s["nodeStates"].as_array().is_some_and(Vec::is_empty)
            && s["lastNodeId"] == last.as_str()
            && s["driving"] == false
    }
}

/// Where the emulated robots start, m.
const HOME: (f64, f64) = (0.2, 0.2);

#[test]
fn a_fleet_of_two_daemons_takes_orders_cancels_survives_a_kill_and_a_broker_restart() {
    let Some(mut broker) = Broker::start("fleet") else {
        return;
    };
    // Bring the binaries up to date before the broker's clients and their deadlines start (a
    // build of its own when this test runs alone).
    bin("waylinkd");
    let started = Instant::now();
    let master = Master::connect(broker.port(), Version::V2_1);
    wait_until(STEP, "the master to connect", || {
        (master.connects() >= 1).then_some(())
    });
    let (dir_a, dir_b) = (TempDir::new("fleet-a"), TempDir::new("fleet-b"));
    let robots_a = ["a1", "a2", "a3"];
    let robots_b = ["b1", "b2", "b3"];
    let mut daemon_a = fleet_daemon(&dir_a.0, &broker.url(), &robots_a);
    let daemon_b = fleet_daemon(&dir_b.0, &broker.url(), &robots_b);
    let all: Vec<&str> = robots_a.iter().chain(&robots_b).copied().collect();
    for serial in &all {
        master.wait_connection(serial, "ONLINE");
        master.wait_state(serial, "its position", |s| {
            s["agvPosition"]["positionInitialized"] == true
        });
    }

    // Every robot but b3 gets a short order; b3 a long one, cancelled once it drives.
    let short = [HOME, (0.5, 0.2), (0.5, 0.4)];
    for serial in all.iter().filter(|s| **s != "b3") {
        master.order(serial, &format!("{serial}-1"), &short);
    }
    master.order("b3", "b3-long", &[HOME, (2.2, 0.2), (2.2, 2.2)]);
    master.wait_state("b3", "driving its long order", |s| s["driving"] == true);
    master.instant("b3", "cancelOrder", "cancel-b3");
    for serial in all.iter().filter(|s| **s != "b3") {
        let state = master.wait_state(
            serial,
            "its order finished",
            finished(&format!("{serial}-1"), "n2"),
        );
        assert_eq!(state["lastNodeSequenceId"], 4, "{state}");
        assert!(state["errors"].as_array().unwrap().is_empty(), "{state}");
    }
    let cancelled = master.wait_state("b3", "the cancel finished", |s| {
        s["actionStates"]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a["actionId"] == "cancel-b3" && a["actionStatus"] == "FINISHED")
    });
    assert_eq!(cancelled["orderId"], "b3-long");
    assert!(
        cancelled["nodeStates"].as_array().unwrap().is_empty(),
        "{cancelled}"
    );
    assert_ne!(
        cancelled["lastNodeId"], "n2",
        "stopped mid-run: {cancelled}"
    );
    assert_eq!(cancelled["driving"], false);
    assert_eq!(daemon_b.robot("b3")["mission"]["state"], "aborted");

    // kill -9 of daemon A: the broker publishes its robots' wills; a restart brings them back.
    daemon_a.process.kill();
    for serial in &robots_a {
        master.wait_connection(serial, "CONNECTIONBROKEN");
    }
    assert!(
        robots_b
            .iter()
            .all(|s| master.seen.lock().unwrap().connections[*s].last().unwrap() == "ONLINE"),
        "daemon B's robots stay online"
    );
    daemon_a = fleet_daemon(&dir_a.0, &broker.url(), &robots_a);
    for serial in &robots_a {
        master.wait_connection(serial, "ONLINE");
        // An order before the new robot's first pose is refused (its first node cannot be
        // checked), so a master waits for the position, as at the start: in a state of the
        // new daemon, which knows no order yet (the one kept may be from before the kill).
        master.wait_state(serial, "its position after the restart", |s| {
            s["orderId"] == "" && s["agvPosition"]["positionInitialized"] == true
        });
    }

    // Orders under way across a broker restart: the outcome reaches the master afterwards.
    let long = [HOME, (1.2, 0.2), (1.2, 0.9), (0.5, 0.9)];
    let across = ["a1", "b1", "b2"];
    for serial in across {
        let last = master.wait_state(serial, "a state", |_| true)["lastNodeId"].clone();
        let from = if last == "n2" { (0.5, 0.4) } else { HOME };
        let mut points = long.to_vec();
        points[0] = from;
        master.order(serial, &format!("{serial}-2"), &points);
        master.wait_state(serial, "driving its second order", |s| s["driving"] == true);
    }
    let connects = master.connects();
    broker.restart();
    wait_until(STEP, "the master to reconnect", || {
        (master.connects() > connects).then_some(())
    });
    for serial in across {
        // A master asks for the state after its own reconnection (an order that finished while
        // the daemon was away is republished on the daemon's reconnection too).
        wait_until(
            STEP,
            &format!("{serial}: its second order finished"),
            || {
                master.instant(
                    serial,
                    "stateRequest",
                    &format!("state-{serial}-{}", rand_tag()),
                );
                let deadline = Instant::now() + Duration::from_millis(500);
                while Instant::now() < deadline {
                    let done = {
                        let seen = master.seen.lock().unwrap();
                        seen.states
                            .get(serial)
                            .is_some_and(finished(&format!("{serial}-2"), "n3"))
                    };
                    if done {
                        return Some(());
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                None
            },
        );
    }

    let seen = master.seen.lock().unwrap();
    seen.assert_conform(Version::V2_1);
    assert!(seen.messages > 100, "{} messages", seen.messages);
    eprintln!(
        "fleet test: {} messages checked in {:.1} s",
        seen.messages,
        started.elapsed().as_secs_f64()
    );
    drop(daemon_a);
}

/// How far along `path` (m) the point nearest to `p` lies, m.
fn along(path: &[(f64, f64)], p: (f64, f64)) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    let mut start = 0.0;
    for leg in path.windows(2) {
        let ((ax, ay), (bx, by)) = (leg[0], leg[1]);
        let length = (bx - ax).hypot(by - ay);
        let t =
            (((p.0 - ax) * (bx - ax) + (p.1 - ay) * (by - ay)) / (length * length)).clamp(0.0, 1.0);
        let distance = (ax + t * (bx - ax) - p.0).hypot(ay + t * (by - ay) - p.1);
        if distance < best.0 {
            best = (distance, start + t * length);
        }
        start += length;
    }
    best.1
}

/// Three orders in a row on one robot, each beginning at the node the one before ended on, from
/// a master that speaks 2.0 (and names the instant actions' array `instantActions`): no state
/// reports a node traversed while the robot is still farther from it along the path than the
/// node's allowed deviation (the previous mission's last target is no progress of the next),
/// and every message follows the 2.0.0 schemas.
#[test]
fn orders_in_a_row_report_no_node_before_the_robot_reaches_it_to_a_2_0_master() {
    let Some(broker) = Broker::start("fleet-row") else {
        return;
    };
    bin("waylinkd");
    let master = Master::connect(broker.port(), Version::V2_0);
    wait_until(STEP, "the master to connect", || {
        (master.connects() >= 1).then_some(())
    });
    let dir = TempDir::new("fleet-row");
    // Telemetry at 5 Hz: the previous mission's last telemetry is the latest for up to 200 ms
    // after the next one starts.
    let robots = ["r1=emulator:speed=5,telemetry_hz=5".to_string()];
    let options = DaemonOptions {
        mqtt: Some(&broker.url()),
        ready_within: STEP,
        args: &["--vda5050-version", "2.0.0"],
        ..DaemonOptions::default()
    };
    let daemon = Daemon::start_with(&dir.0, &robots, options);
    master.wait_connection("r1", "ONLINE");
    master.wait_state("r1", "its position", |s| {
        s["agvPosition"]["positionInitialized"] == true
    });
    let path = [
        HOME,
        (0.5, 0.2),
        (0.5, 0.4),
        (0.2, 0.4),
        (0.2, 0.6),
        (0.5, 0.6),
        (0.5, 0.8),
    ];
    let deviation = 0.05;
    for (index, nodes) in path.windows(3).step_by(2).enumerate() {
        let order_id = format!("row-{index}");
        master.order("r1", &order_id, nodes);
        // The state that says the order finished has the pose the robot stopped at, within
        // d_T of the last node (the robot sends that pose before it says the mission ended),
        // so the next order, which starts at that node, is taken at once.
        let state = master.wait_state(
            "r1",
            &format!("{order_id} finished"),
            finished(&order_id, "n2"),
        );
        let off = distance_to(&state, nodes[2]);
        assert!(
            off <= deviation,
            "{order_id} finished with the robot reported {off:.3} m from its last node: {state}"
        );
    }
    let seen = master.seen.lock().unwrap();
    for state in seen.history.iter().filter(|s| s["serialNumber"] == "r1") {
        let Some(index) = state["orderId"]
            .as_str()
            .and_then(|o| o.strip_prefix("row-"))
        else {
            continue;
        };
        let first = 2 * index.parse::<usize>().unwrap();
        // A finished order's states show the robot where it stopped, at the last node.
        let finished =
            state["nodeStates"].as_array().is_some_and(Vec::is_empty) && state["driving"] == false;
        if finished {
            let off = distance_to(state, path[first + 2]);
            assert!(
                off <= deviation,
                "finished {off:.3} m from the last node: {state}"
            );
            continue;
        }
        let node: usize = state["lastNodeId"].as_str().unwrap()[1..].parse().unwrap();
        let node_at = path[first + node];
        let position = &state["agvPosition"];
        let robot = (
            position["x"].as_f64().unwrap(),
            position["y"].as_f64().unwrap(),
        );
        let ahead = along(&path, node_at) - along(&path, robot);
        assert!(
            ahead <= deviation + 1e-3,
            "{} of row-{index} reported traversed {ahead:.3} m ahead of the robot: {state}",
            state["lastNodeId"]
        );
    }
    seen.assert_conform(Version::V2_0);
    drop(daemon);
}

/// How far from `point` a state's `agvPosition` is, m.
fn distance_to(state: &Value, point: (f64, f64)) -> f64 {
    let position = &state["agvPosition"];
    (position["x"].as_f64().unwrap() - point.0).hypot(position["y"].as_f64().unwrap() - point.1)
}

/// A short tag that makes an action id unique.
fn rand_tag() -> u32 {
    rand::random::<u32>()
}
