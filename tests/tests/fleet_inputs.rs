//! MQTT inputs that would loop or replay, over a real mosquitto (the behaviour is the
//! broker's): a retained order and instant action left on the broker are not driven again when
//! a daemon (re)starts, a retained message too large for the daemon does not put its connection
//! in a reconnect loop, and a second daemon serving a robot of the same name is said loudly,
//! and the two do not knock each other off the broker for ever.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rumqttc::{Client, QoS};
use serde_json::{Value, json};
use waylink_e2e::broker::{Broker, Heard, listen};
use waylink_e2e::{Daemon, DaemonOptions, TempDir, bin, wait_until};

/// Longest wait for any one step.
const STEP: Duration = Duration::from_secs(20);

/// A message the master saw: topic, payload (JSON, or `null`), and whether it came retained.
type Seen = Vec<(String, Value, bool)>;

/// A fleet master: subscribed to every topic of manufacturer `waylink`, its own included.
struct Master {
    client: Client,
    seen: Arc<Mutex<Seen>>,
}

impl Master {
    fn connect(port: u16) -> Self {
        let seen = Arc::new(Mutex::new(Seen::new()));
        let record = seen.clone();
        let client = listen(
            "inputs-master",
            port,
            4 << 20,
            64,
            "uagv/v2/waylink/+/+",
            QoS::AtLeastOnce,
            move |heard| {
                if let Heard::Message(publish) = heard {
                    let message = serde_json::from_slice(&publish.payload).unwrap_or_default();
                    let topic = publish.topic.clone();
                    record
                        .lock()
                        .unwrap()
                        .push((topic, message, publish.retain));
                }
            },
        );
        let master = Self { client, seen };
        wait_until(STEP, "the master to subscribe", || {
            let probe = "uagv/v2/waylink/master/probe";
            let sent = master
                .client
                .try_publish(probe, QoS::AtMostOnce, false, "{}");
            (sent.is_ok() && master.count(probe) > 0).then_some(())
        });
        master
    }

    /// Publishes `payload` on `topic` of robot `serial` (QoS 1) and waits until the broker
    /// has taken it (the master's own subscription brings it back).
    fn publish(&self, serial: &str, topic: &str, retain: bool, payload: Vec<u8>) {
        let name = format!("uagv/v2/waylink/{serial}/{topic}");
        let before = self.count(&name);
        self.client
            .publish(name.clone(), QoS::AtLeastOnce, retain, payload)
            .unwrap();
        wait_until(STEP, &format!("the broker to take {name}"), || {
            (self.count(&name) > before).then_some(())
        });
    }

    fn count(&self, name: &str) -> usize {
        let seen = self.seen.lock().unwrap();
        seen.iter().filter(|(topic, ..)| topic == name).count()
    }

    /// The `connectionState`s published for `serial`, in order.
    fn connections(&self, serial: &str) -> Vec<String> {
        let name = format!("uagv/v2/waylink/{serial}/connection");
        let seen = self.seen.lock().unwrap();
        seen.iter()
            .filter(|(topic, ..)| *topic == name)
            .map(|(_, message, _)| message["connectionState"].as_str().unwrap_or("").into())
            .collect()
    }

    /// Asks `serial` for its state with a live `stateRequest` (again every 500 ms, as a
    /// request sent while the vehicle is away is lost) and returns the state that answers it.
    fn request_state(&self, serial: &str, action_id: &str) -> Value {
        let name = format!("uagv/v2/waylink/{serial}/state");
        let answers = |state: &Value| {
            state["actionStates"]
                .as_array()
                .is_some_and(|a| a.iter().any(|a| a["actionId"] == action_id))
        };
        wait_until(STEP, &format!("{serial} to answer {action_id}"), || {
            self.publish(
                serial,
                "instantActions",
                false,
                instant_actions(serial, "stateRequest", action_id),
            );
            let deadline = Instant::now() + Duration::from_millis(500);
            while Instant::now() < deadline {
                let seen = self.seen.lock().unwrap();
                let found = seen
                    .iter()
                    .find(|(topic, state, _)| *topic == name && answers(state));
                if let Some((_, state, _)) = found {
                    return Some(state.clone());
                }
                drop(seen);
                std::thread::sleep(Duration::from_millis(20));
            }
            None
        })
    }
}

fn header(serial: &str) -> Value {
    json!({
        "headerId": 1, "timestamp": "2026-12-15T10:00:00.00Z", "version": "2.1.0",
        "manufacturer": "waylink", "serialNumber": serial
    })
}

fn instant_actions(serial: &str, action_type: &str, action_id: &str) -> Vec<u8> {
    let mut message = header(serial);
    message["actions"] = json!([
        {"actionType": action_type, "actionId": action_id, "blockingType": "HARD"}
    ]);
    message.to_string().into_bytes()
}

/// An order from where the emulated robot stands to 0.3 m ahead of it.
fn short_order(serial: &str, order_id: &str) -> Vec<u8> {
    let node = |id: &str, sequence: u32, x: f64| {
        json!({
            "nodeId": id, "sequenceId": sequence, "released": true, "actions": [],
            "nodePosition": {"x": x, "y": 0.2, "mapId": "arena", "allowedDeviationXY": 0.05}
        })
    };
    let mut message = header(serial);
    message["orderId"] = json!(order_id);
    message["orderUpdateId"] = json!(0);
    message["nodes"] = json!([node("n0", 0, 0.2), node("n1", 2, 0.5)]);
    message["edges"] = json!([{
        "edgeId": "e1", "sequenceId": 1, "released": true, "startNodeId": "n0",
        "endNodeId": "n1", "actions": []
    }]);
    message.to_string().into_bytes()
}

/// A daemon with emulated robot `serial` on `broker`.
fn daemon(dir: &Path, broker: &str, serial: &str) -> Daemon {
    let options = DaemonOptions {
        mqtt: Some(broker),
        ready_within: STEP,
        ..DaemonOptions::default()
    };
    Daemon::start_with(dir, &[format!("{serial}=emulator:speed=20")], options)
}

/// What `daemon` logged.
fn log_of(dir: &Path, daemon: &Daemon) -> String {
    let port = daemon.addr.rsplit(':').next().unwrap();
    std::fs::read_to_string(dir.join(format!("waylinkd-{port}.log"))).unwrap_or_default()
}

/// Waits until `serial` has been ONLINE `times` times, and is.
fn wait_online(master: &Master, serial: &str, times: usize) {
    wait_until(STEP, &format!("{serial} ONLINE {times} times"), || {
        let connections = master.connections(serial);
        let onlines = connections.iter().filter(|c| *c == "ONLINE").count();
        (onlines >= times && connections.last().map(String::as_str) == Some("ONLINE")).then_some(())
    });
}

#[test]
fn a_retained_order_and_instant_action_are_not_driven_again() {
    let Some(mut broker) = Broker::start("retained") else {
        return;
    };
    bin("waylinkd");
    let master = Master::connect(broker.port());
    // What a master sent with the retain flag before the daemon (re)started.
    master.publish("r1", "order", true, short_order("r1", "replayed"));
    master.publish(
        "r1",
        "instantActions",
        true,
        instant_actions("r1", "startPause", "replayed-pause"),
    );
    let dir = TempDir::new("inputs-retained");
    let daemon = daemon(&dir.0, &broker.url(), "r1");
    wait_online(&master, "r1", 1);
    wait_until(STEP, "r1 to know where it is", || {
        let state = master.request_state("r1", &format!("probe-{}", rand::random::<u32>()));
        (state["agvPosition"]["positionInitialized"] == true).then_some(())
    });
    // The broker comes back with its retained messages, and the daemon subscribes again with
    // its robot ready to drive: what a daemon restart sees too.
    broker.restart();
    wait_online(&master, "r1", 2);
    let state = master.request_state("r1", "probe-1");
    assert_eq!(
        state["orderId"], "",
        "the retained order was taken: {state}"
    );
    let actions: Vec<&Value> = state["actionStates"].as_array().unwrap().iter().collect();
    assert!(
        actions.iter().all(|a| a["actionId"] != "replayed-pause"),
        "the retained instant action was taken: {state}"
    );
    let log = log_of(&dir.0, &daemon);
    assert_eq!(
        log.matches("retained message ignored").count(),
        4,
        "a warning for each, on each of the two connections:\n{log}"
    );
}

#[test]
fn a_retained_message_too_large_is_dropped_without_a_reconnect() {
    let Some(broker) = Broker::start("too-large") else {
        return;
    };
    bin("waylinkd");
    let master = Master::connect(broker.port());
    master.publish("r1", "order", true, vec![b' '; 2 << 20]);
    let dir = TempDir::new("inputs-too-large");
    let daemon = daemon(&dir.0, &broker.url(), "r1");
    wait_online(&master, "r1", 1);
    for probe in ["probe-1", "probe-2", "probe-3"] {
        master.request_state("r1", probe);
    }
    assert_eq!(
        master.connections("r1"),
        ["ONLINE"],
        "the connection was dropped:\n{}",
        log_of(&dir.0, &daemon)
    );
}

#[test]
fn a_second_daemon_with_the_same_robot_name_is_told_loudly_and_the_loop_ends() {
    let Some(broker) = Broker::start("collision") else {
        return;
    };
    bin("waylinkd");
    let master = Master::connect(broker.port());
    let dirs = [TempDir::new("inputs-a"), TempDir::new("inputs-b")];
    let first = daemon(&dirs[0].0, &broker.url(), "r1");
    wait_online(&master, "r1", 1);
    let daemons = [first, daemon(&dirs[1].0, &broker.url(), "r1")];
    // Each takes the connection over from the other until one of them tells the loop.
    let (gave_up, health) = wait_until(STEP, "a daemon to say it lost r1", || {
        daemons.iter().enumerate().find_map(|(i, daemon)| {
            let (_, health) = daemon.get("/healthz").ok()?;
            (health["status"] == "degraded").then_some((i, health))
        })
    });
    let reason = health["reasons"][0].as_str().unwrap();
    assert!(
        reason.contains("client id waylink/r1") && reason.contains("took over"),
        "{reason}"
    );
    let log = log_of(&dirs[gave_up].0, &daemons[gave_up]);
    assert!(
        log.lines()
            .any(|l| l.contains("ERROR") && l.contains("took over")),
        "not logged as an error:\n{log}"
    );
    // The other keeps the vehicle: it answers, and nobody connects as r1 again.
    let kept = &daemons[1 - gave_up];
    wait_online(&master, "r1", 2);
    master.request_state("r1", "probe-1");
    let connections = master.connections("r1").len();
    master.request_state("r1", "probe-2");
    assert_eq!(
        master.connections("r1").len(),
        connections,
        "{:?}",
        master.connections("r1")
    );
    assert_eq!(kept.get("/healthz").unwrap().1["status"], "ok");
}
