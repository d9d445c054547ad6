//! The test broker itself: it starts on its own loopback port, keeps retained messages across
//! a restart (which the fleet tests rely on), and enforces users and their topic ACLs; and a
//! daemon reaching it over TLS (`mqtts://`), its certificate checked against a private CA.

use std::process::Command;

use waylink_e2e::broker::{Broker, User};
use waylink_e2e::{Daemon, DaemonOptions, TempDir, bin, wait_until};

/// `mosquitto_pub` of one retained message; whether the broker accepted the connection.
fn publish(broker: &Broker, user: Option<(&str, &str)>, topic: &str, message: &str) -> bool {
    let mut command = Command::new("mosquitto_pub");
    command.args([
        "-h",
        "127.0.0.1",
        "-p",
        &broker.port().to_string(),
        "-q",
        "1",
        "-r",
    ]);
    command.args(["-t", topic, "-m", message]);
    if let Some((name, password)) = user {
        command.args(["-u", name, "-P", password]);
    }
    command.output().expect("mosquitto_pub").status.success()
}

/// The retained message on `topic`, if any, read with `mosquitto_sub` (gives up after 2 s).
fn retained(broker: &Broker, user: Option<(&str, &str)>, topic: &str) -> Option<String> {
    let mut command = Command::new("mosquitto_sub");
    command.args([
        "-h",
        "127.0.0.1",
        "-p",
        &broker.port().to_string(),
        "-C",
        "1",
        "-W",
        "2",
    ]);
    command.args(["-t", topic]);
    if let Some((name, password)) = user {
        command.args(["-u", name, "-P", password]);
    }
    let output = command.output().expect("mosquitto_sub");
    let text = String::from_utf8_lossy(&output.stdout).trim().to_string();
    (!text.is_empty()).then_some(text)
}

#[test]
fn retained_messages_survive_a_restart() {
    let Some(mut broker) = Broker::start("restart") else {
        return;
    };
    assert!(publish(
        &broker,
        None,
        "uagv/v2/waylink/a/connection",
        "ONLINE"
    ));
    broker.restart();
    assert_eq!(
        retained(&broker, None, "uagv/v2/waylink/a/connection").as_deref(),
        Some("ONLINE")
    );
}

#[test]
fn users_are_held_to_their_topics() {
    let users = [
        User {
            name: "master",
            password: "m-secret",
            acl: &["topic readwrite uagv/#"],
        },
        User {
            name: "robot-a",
            password: "a-secret",
            acl: &[
                "topic write uagv/v2/waylink/a/state",
                "topic read uagv/v2/waylink/a/order",
            ],
        },
    ];
    let Some(broker) = Broker::start_with_users("acl", &users) else {
        return;
    };
    let master = Some(("master", "m-secret"));
    assert!(!publish(
        &broker,
        None,
        "uagv/v2/waylink/a/order",
        "anonymous"
    ));
    assert!(!publish(
        &broker,
        Some(("master", "wrong")),
        "uagv/v2/waylink/a/order",
        "guess"
    ));
    // Mosquitto accepts a publish the ACL forbids and drops it.
    assert!(publish(
        &broker,
        Some(("robot-a", "a-secret")),
        "uagv/v2/waylink/b/order",
        "forged"
    ));
    assert_eq!(retained(&broker, master, "uagv/v2/waylink/b/order"), None);
    assert!(publish(&broker, master, "uagv/v2/waylink/a/order", "drive"));
    assert_eq!(
        retained(
            &broker,
            Some(("robot-a", "a-secret")),
            "uagv/v2/waylink/a/order"
        )
        .as_deref(),
        Some("drive")
    );
}

#[test]
fn a_daemon_connects_over_tls_and_verifies_the_broker_with_its_ca() {
    let Some(broker) = Broker::start_tls("tls") else {
        return;
    };
    bin("waylinkd");
    let dir = TempDir::new("tls");
    let ca = broker.ca_file().display().to_string();
    let url = broker.tls_url();
    let options = DaemonOptions {
        mqtt: Some(&url),
        args: &["--mqtt-ca", &ca],
        ..DaemonOptions::default()
    };
    let _daemon = Daemon::start_with(&dir.0, &["r1=emulator:".to_string()], options);
    // Read on the plain listener: the daemon's ONLINE came in over TLS.
    let online = wait_until(
        std::time::Duration::from_secs(20),
        "ONLINE over TLS",
        || {
            retained(&broker, None, "uagv/v2/waylink/r1/connection")
                .filter(|m| m.contains("\"ONLINE\""))
        },
    );
    assert!(online.contains("\"serialNumber\":\"r1\""), "{online}");
}
