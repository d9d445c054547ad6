//! A real MQTT broker for the tests: Debian's `mosquitto` on a free 127.0.0.1 port, with a
//! generated configuration in its own directory, stopped when dropped. Without mosquitto a
//! test says so loudly and passes, except in CI (`CI=true`), where that is a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::{Process, TempDir, free_port, wait_until};

/// Where mosquitto may be: `$MOSQUITTO`, then the `PATH`, then the `sbin` folders Debian
/// installs it to (often not on a user's `PATH`).
fn mosquitto_binary() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("MOSQUITTO") {
        return Some(PathBuf::from(path));
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/usr/local/sbin"].map(PathBuf::from))
        .map(|dir| dir.join("mosquitto"))
        .find(|candidate| candidate.is_file())
}

/// A user the broker knows, and the topics it may use.
pub struct User<'a> {
    /// User name.
    pub name: &'a str,
    /// Password.
    pub password: &'a str,
    /// Mosquitto ACL lines for this user (`topic read …`, `topic write …`, `topic readwrite …`).
    pub acl: &'a [&'a str],
}

/// A running mosquitto.
pub struct Broker {
    binary: PathBuf,
    dir: TempDir,
    port: u16,
    /// The port of its TLS listener, if it has one.
    tls_port: Option<u16>,
    process: Option<Process>,
    starts: u32,
}

impl Broker {
    /// Starts a broker open to anonymous clients, or `None` (after a loud message) when
    /// mosquitto is not installed.
    pub fn start(tag: &str) -> Option<Self> {
        Self::start_with_users(tag, &[])
    }

    /// Starts a broker that admits only `users` (none: anonymous clients are admitted), each
    /// limited to its ACL; `None` when mosquitto is not installed.
    pub fn start_with_users(tag: &str, users: &[User]) -> Option<Self> {
        let Some(binary) = mosquitto_binary() else {
            crate::missing(
                "mosquitto is missing (run scripts/install-test-deps.sh): MQTT tests NOT RUN",
            );
            return None;
        };
        let dir = TempDir::new(&format!("mqtt-{tag}"));
        let port = free_port();
        write_config(&dir.0, port, users);
        let mut broker = Self {
            binary,
            dir,
            port,
            tls_port: None,
            process: None,
            starts: 0,
        };
        broker.launch();
        Some(broker)
    }

    /// Starts an anonymous broker with a TLS listener too, its certificate (for `localhost` and
    /// 127.0.0.1) signed by a CA made for it with `openssl` ([`Self::ca_file`]); `None` when
    /// mosquitto or openssl is missing.
    pub fn start_tls(tag: &str) -> Option<Self> {
        if Command::new("openssl").arg("version").output().is_err() {
            crate::missing(
                "openssl is missing (run scripts/install-test-deps.sh): TLS tests NOT RUN",
            );
            return None;
        }
        let mut broker = Self::start(tag)?;
        broker.stop();
        make_certificates(&broker.dir.0);
        let tls_port = free_port();
        let dir = broker.dir.0.display().to_string();
        let listener = format!(
            "listener {tls_port} 127.0.0.1\ncertfile {dir}/server.pem\nkeyfile {dir}/server.key\n"
        );
        let config = broker.dir.0.join("mosquitto.conf");
        let text = std::fs::read_to_string(&config).unwrap();
        std::fs::write(&config, text + &listener).unwrap();
        broker.tls_port = Some(tls_port);
        broker.launch();
        Some(broker)
    }

    /// `mqtts://localhost:PORT` of the TLS listener.
    pub fn tls_url(&self) -> String {
        format!(
            "mqtts://localhost:{}",
            self.tls_port.expect("a TLS listener")
        )
    }

    /// The PEM file of the CA that signed the TLS listener's certificate.
    pub fn ca_file(&self) -> PathBuf {
        self.dir.0.join("ca.pem")
    }

    /// `mqtt://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("mqtt://127.0.0.1:{}", self.port)
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// The broker's process id, while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.process.as_ref().map(|p| p.0.id())
    }

    /// Stops it the way a service manager does (SIGTERM), so that it saves its retained
    /// messages and persistent sessions, and waits until it has exited.
    pub fn stop(&mut self) {
        if let Some(mut process) = self.process.take() {
            process.signal(15);
            wait_until(Duration::from_secs(10), "mosquitto to exit", || {
                process.0.try_wait().ok().flatten().map(|_| ())
            });
        }
    }

    /// Stops it and starts it again on the same port with the same saved state.
    pub fn restart(&mut self) {
        self.stop();
        self.launch();
    }

    fn launch(&mut self) {
        self.starts += 1;
        let log = std::fs::File::create(self.dir.0.join(format!("mosquitto-{}.log", self.starts)))
            .unwrap();
        let child = Command::new(&self.binary)
            .arg("-c")
            .arg(self.dir.0.join("mosquitto.conf"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", self.binary.display()));
        let mut process = Process(child);
        let port = self.port;
        wait_until(
            Duration::from_secs(10),
            "mosquitto to accept connections",
            || {
                if let Ok(Some(status)) = process.0.try_wait() {
                    panic!(
                        "mosquitto exited at start ({status}); see its log in the test's directory"
                    );
                }
                std::net::TcpStream::connect(("127.0.0.1", port))
                    .ok()
                    .map(|_| ())
            },
        );
        self.process = Some(process);
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        if let Some(mut process) = self.process.take() {
            process.kill();
        }
    }
}

/// Runs `openssl ARGS` in `dir`.
fn openssl(dir: &Path, args: &[&str]) {
    let output = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("openssl");
    assert!(
        output.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// A CA (`ca.pem`) and a server certificate it signed for `localhost` and 127.0.0.1
/// (`server.pem`, `server.key`), P-256, valid for two days.
fn make_certificates(dir: &Path) {
    let ec = [
        "-newkey",
        "ec",
        "-pkeyopt",
        "ec_paramgen_curve:P-256",
        "-nodes",
    ];
    let mut ca = vec!["req", "-x509"];
    ca.extend(ec);
    ca.extend([
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=Waylink test CA",
    ]);
    ca.extend([
        "-addext",
        "basicConstraints=critical,CA:TRUE",
        "-addext",
        "keyUsage=critical,keyCertSign",
    ]);
    openssl(dir, &ca);
    let mut request = vec!["req"];
    request.extend(ec);
    request.extend([
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=localhost",
    ]);
    openssl(dir, &request);
    std::fs::write(
        dir.join("server.ext"),
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n",
    )
    .unwrap();
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            "server.csr",
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-out",
            "server.pem",
            "-days",
            "2",
            "-extfile",
            "server.ext",
        ],
    );
}

fn write_config(dir: &Path, port: u16, users: &[User]) {
    let mut config = format!(
        "listener {port} 127.0.0.1\n\
         persistence true\n\
         persistence_location {}/\n\
         log_dest stderr\n\
         log_type error\n\
         log_type warning\n\
         log_type notice\n\
         max_queued_messages 10000\n",
        dir.display()
    );
    // Started as root, mosquitto would switch to its own user, which cannot use this folder.
    if running_as_root() {
        config.push_str("user root\n");
    }
    if users.is_empty() {
        config.push_str("allow_anonymous true\n");
    } else {
        let passwords = dir.join("passwords");
        let mut acl = String::new();
        for user in users {
            let mut command = Command::new("mosquitto_passwd");
            if !passwords.exists() {
                command.arg("-c");
            }
            let status = command
                .arg("-b")
                .arg(&passwords)
                .args([user.name, user.password])
                .stdout(Stdio::null())
                .status()
                .expect("mosquitto_passwd (Debian's mosquitto package)");
            assert!(
                status.success(),
                "mosquitto_passwd failed for {}",
                user.name
            );
            acl.push_str(&format!("user {}\n", user.name));
            for line in user.acl {
                acl.push_str(line);
                acl.push('\n');
            }
        }
        std::fs::write(dir.join("acl"), acl).unwrap();
        config.push_str(&format!(
            "allow_anonymous false\npassword_file {}\nacl_file {}\n",
            passwords.display(),
            dir.join("acl").display()
        ));
    }
    std::fs::write(dir.join("mosquitto.conf"), config).unwrap();
}

fn running_as_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|status| {
            let uids = status.lines().find(|l| l.starts_with("Uid:"))?.to_string();
            Some(uids.split_whitespace().nth(2) == Some("0"))
        })
        .unwrap_or(false)
}

/// What a [`listen`]ing client hears from the broker.
pub enum Heard<'a> {
    /// The broker accepted a (re)connection; the subscription has been asked for again.
    Connected,
    /// A message on a subscribed topic.
    Message(&'a rumqttc::Publish),
}

/// A client named `name` of the broker on loopback `port` (packets up to `max_packet` bytes
/// both ways, `queue` requests queued), which subscribes to `filter` at `qos` after every
/// (re)connection (its sessions are clean) and hands what it hears to `heard`, on a thread of
/// its own. While the broker is away (restarting) it tries again every 100 ms.
pub fn listen(
    name: &str,
    port: u16,
    max_packet: usize,
    queue: usize,
    filter: &str,
    qos: rumqttc::QoS,
    mut heard: impl FnMut(Heard<'_>) + Send + 'static,
) -> rumqttc::Client {
    use rumqttc::{Event, Packet};
    let mut options = rumqttc::MqttOptions::new(name, "127.0.0.1", port);
    options
        .set_keep_alive(Duration::from_secs(5))
        .set_max_packet_size(max_packet, max_packet);
    let (client, mut connection) = rumqttc::Client::new(options, queue);
    let (subscriber, filter) = (client.clone(), filter.to_string());
    std::thread::spawn(move || {
        for event in connection.iter() {
            match event {
                Ok(Event::Incoming(Packet::ConnAck(_))) => {
                    let _ = subscriber.try_subscribe(filter.clone(), qos);
                    heard(Heard::Connected);
                }
                Ok(Event::Incoming(Packet::Publish(publish))) => heard(Heard::Message(&publish)),
                Ok(_) => {}
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        }
    });
    client
}
