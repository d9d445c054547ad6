//! The daemon's settings: command-line flags over an optional TOML file (see
//! `waylink.example.toml`), with the defaults a laptop wants.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::access::{AllowedHost, InvalidHost};
use crate::address::Address;
use crate::fleet::messages::Version;
use crate::fleet::mqtt::{BrokerError, BrokerUrl};

/// Default HTTP listen address.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8080";
/// Environment variable holding the API bearer token.
pub const TOKEN_ENV: &str = "WAYLINK_TOKEN";
/// Environment variable holding the MQTT broker password.
pub const MQTT_PASSWORD_ENV: &str = "WAYLINK_MQTT_PASSWORD";
/// Default VDA 5050 manufacturer.
pub const DEFAULT_MANUFACTURER: &str = "waylink";
/// Default VDA 5050 map id of the robots' positions.
pub const DEFAULT_MAP_ID: &str = "arena";
/// Default rate of VDA 5050 visualization messages, Hz.
pub const DEFAULT_VISUALIZATION_HZ: f64 = 10.0;

/// Why the settings do not hold. Each message names the file, flag or value at fault.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The configuration file could not be read.
    #[error("cannot read {}: {cause}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Cause (part of the message, not a separate source, so that it is said once).
        cause: std::io::Error,
    },
    /// The configuration file is not valid TOML for these settings.
    #[error("{}: {cause}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Cause (part of the message).
        cause: Box<toml::de::Error>,
    },
    /// A `--robot` flag is not `NAME=ADDRESS`.
    #[error("--robot `{0}` is not NAME=ADDRESS")]
    RobotFlag(String),
    /// Two `--robot` flags name the same robot.
    #[error("--robot `{0}` is given twice: each robot needs a name of its own")]
    DuplicateRobot(String),
    /// A robot name breaks the naming rule.
    #[error("robot name `{0}` must be 1 to 64 letters, digits, - or _")]
    RobotName(String),
    /// A robot address does not parse.
    #[error("robot `{name}`: {cause}")]
    Address {
        /// Robot name.
        name: String,
        /// Cause (part of the message).
        cause: crate::address::AddressError,
    },
    /// The Foxglove server was asked of a build without it.
    #[error(
        "the Foxglove server on {0}: this waylinkd was built without it; build it with `--features foxglove`"
    )]
    NoFoxglove(SocketAddr),
    /// A non-loopback address without a token.
    #[error(
        "{what} on {address}, which is not a loopback address, needs a bearer token: set --token, `token` in the config file, or {TOKEN_ENV}"
    )]
    NeedsToken {
        /// What listens there.
        what: &'static str,
        /// The address.
        address: SocketAddr,
    },
    /// The broker URL does not parse.
    #[error(transparent)]
    Broker(#[from] BrokerError),
    /// An MQTT password without a user name.
    #[error("an MQTT password needs a user name: set --mqtt-username or `username` in [mqtt]")]
    PasswordWithoutUser,
    /// A VDA 5050 name (manufacturer, serial number, map id) breaks the naming rule.
    #[error("VDA 5050 {what} `{value}` must be 1 to 64 letters, digits, _ - . or :")]
    Vda5050Name {
        /// Which name.
        what: &'static str,
        /// The value given.
        value: String,
    },
    /// The VDA 5050 version asked for is not one Waylink speaks.
    #[error("--vda5050-version or [vda5050] version: {0}")]
    Vda5050Version(String),
    /// A serial number is given for a robot that is not configured.
    #[error("[vda5050.serial_numbers] names robot `{0}`, which is not configured")]
    UnknownSerialRobot(String),
    /// Two robots would be the same VDA 5050 vehicle.
    #[error("robots `{0}` and `{1}` have the same VDA 5050 serial number `{2}`")]
    SameSerial(String, String, String),
    /// The visualization rate is out of range.
    #[error("VDA 5050 visualization rate {0} Hz is outside 0.1 Hz to 50 Hz")]
    VisualizationRate(f64),
    /// The link timeout is out of range.
    #[error("link timeout {0} ms is outside 100 ms to 10 min")]
    LinkTimeout(u32),
    /// The start distance is out of range.
    #[error("start distance {0} mm is outside 1 mm to {MAX_START_DISTANCE_MM} mm")]
    StartDistance(f32),
    /// An `--allowed-host` (or `allowed_hosts` entry) is not a host name.
    #[error("allowed host {0}")]
    AllowedHost(InvalidHost),
    /// A connection limit or timeout is out of range.
    #[error("{name} = {value} is outside {min} to {max}")]
    Limit {
        /// The setting.
        name: &'static str,
        /// The value given.
        value: u64,
        /// Smallest allowed.
        min: u64,
        /// Largest allowed.
        max: u64,
    },
}

/// Largest start distance the settings accept, mm.
pub const MAX_START_DISTANCE_MM: f32 = 10_000.0;

/// Default `max_connections`: HTTP connections served at once.
pub const DEFAULT_MAX_CONNECTIONS: usize = 512;
/// Default `header_timeout_ms`: time to send a request head (and to wait between requests).
pub const DEFAULT_HEADER_TIMEOUT_MS: u64 = 10_000;
/// Default `idle_timeout_ms`: a connection that moves no byte for this long is closed.
pub const DEFAULT_IDLE_TIMEOUT_MS: u64 = 60_000;
/// Default `body_timeout_ms`: time for a request body to arrive whole, from its head (1 MiB,
/// the largest body, at 35 KiB/s).
pub const DEFAULT_BODY_TIMEOUT_MS: u64 = 30_000;

/// The configuration file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileConfig {
    /// HTTP listen address.
    pub listen: Option<SocketAddr>,
    /// Data directory.
    pub data_dir: Option<PathBuf>,
    /// API bearer token.
    pub token: Option<String>,
    /// Link-lost timeout, ms.
    pub link_timeout_ms: Option<u32>,
    /// Live Foxglove WebSocket server address (feature `foxglove`).
    pub foxglove: Option<SocketAddr>,
    /// Farthest a robot may stand from a mission's first waypoint for `start`, mm.
    pub start_distance_mm: Option<f32>,
    /// Largest size of the run history database, MiB.
    pub database_max_mib: Option<u64>,
    /// Extra names (`NAME` or `NAME:PORT`) the daemon answers to.
    #[serde(default)]
    pub allowed_hosts: Vec<String>,
    /// HTTP connections served at once.
    pub max_connections: Option<usize>,
    /// Time a client has to send a request head, ms.
    pub header_timeout_ms: Option<u64>,
    /// Time a connection may move no byte, ms.
    pub idle_timeout_ms: Option<u64>,
    /// Time a request body has to arrive whole, from its head, ms.
    pub body_timeout_ms: Option<u64>,
    /// Robots by name: address strings.
    #[serde(default)]
    pub robots: BTreeMap<String, String>,
    /// The MQTT broker of the VDA 5050 gateway.
    pub mqtt: Option<MqttFile>,
    /// The VDA 5050 names and rates.
    pub vda5050: Option<Vda5050File>,
}

/// `[mqtt]` of the configuration file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MqttFile {
    /// `mqtt://HOST:PORT` or `mqtts://HOST:PORT`.
    pub url: Option<String>,
    /// User name.
    pub username: Option<String>,
    /// Password.
    pub password: Option<String>,
    /// CA certificates (PEM) that verify an `mqtts://` broker, instead of the system's.
    pub ca_file: Option<PathBuf>,
}

/// `[vda5050]` of the configuration file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vda5050File {
    /// The `manufacturer` of topics and headers.
    pub manufacturer: Option<String>,
    /// The map the robots' positions are on.
    pub map_id: Option<String>,
    /// Rate of `visualization` messages, Hz.
    pub visualization_hz: Option<f64>,
    /// The protocol version published, `2.0.0` or `2.1.0`.
    pub version: Option<String>,
    /// Serial numbers by robot name (default: the robot's name).
    #[serde(default)]
    pub serial_numbers: BTreeMap<String, String>,
}

/// The VDA 5050 gateway's settings in effect.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetSettings {
    /// The broker.
    pub url: BrokerUrl,
    /// User name and password, if any.
    pub credentials: Option<(String, String)>,
    /// CA certificates of an `mqtts://` broker.
    pub ca_file: Option<PathBuf>,
    /// `manufacturer`.
    pub manufacturer: String,
    /// The map id of positions.
    pub map_id: String,
    /// Rate of `visualization` messages, Hz.
    pub visualization_hz: f64,
    /// The protocol version published.
    pub version: Version,
    /// Serial number of every robot, by robot name.
    pub serial_numbers: BTreeMap<String, String>,
}

impl FileConfig {
    /// Reads and parses `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        toml::from_str(&text).map_err(|cause| ConfigError::Parse {
            path: path.to_path_buf(),
            cause: Box::new(cause),
        })
    }
}

/// The settings in effect.
#[derive(Debug)]
pub struct Settings {
    /// HTTP listen address.
    pub listen: SocketAddr,
    /// Data directory.
    pub data_dir: PathBuf,
    /// API bearer token, if any.
    pub token: Option<String>,
    /// Link-lost timeout, ms.
    pub link_timeout_ms: u32,
    /// Live Foxglove WebSocket server address, if it is to run.
    pub foxglove: Option<SocketAddr>,
    /// Farthest a robot may stand from a mission's first waypoint for `start`, mm; `None`:
    /// the controller's d_T.
    pub start_distance_mm: Option<f32>,
    /// Largest size of the run history database, bytes: past it a write fails as on a full
    /// disk (finished runs are then kept in memory and retried).
    pub database_max_bytes: Option<u64>,
    /// Extra names the daemon answers to (besides the loopback names or the listen address).
    pub allowed_hosts: Vec<AllowedHost>,
    /// HTTP connections served at once; more are answered 503 and closed.
    pub max_connections: usize,
    /// Time a client has to send a request head (also the keep-alive wait), ms.
    pub header_timeout_ms: u64,
    /// Time a connection (a WebSocket too) may move no byte before it is closed, ms.
    pub idle_timeout_ms: u64,
    /// Time a request body has to arrive whole, counted from its head, ms; past it the
    /// request is answered `408` and the connection closed.
    pub body_timeout_ms: u64,
    /// Robots: name and address.
    pub robots: Vec<(String, Address)>,
    /// The VDA 5050 gateway, with `--mqtt`.
    pub fleet: Option<FleetSettings>,
}

/// The default data directory: `$XDG_DATA_HOME/waylink`, else `~/.local/share/waylink`,
/// else `./waylink-data`.
pub fn default_data_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("XDG_DATA_HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(dir).join("waylink");
    }
    match std::env::var_os("HOME").filter(|d| !d.is_empty()) {
        Some(home) => PathBuf::from(home).join(".local/share/waylink"),
        None => PathBuf::from("waylink-data"),
    }
}

/// Flags that override the file.
#[derive(Debug, Default)]
pub struct Overrides {
    /// `--listen`.
    pub listen: Option<SocketAddr>,
    /// `--data-dir`.
    pub data_dir: Option<PathBuf>,
    /// `--token`.
    pub token: Option<String>,
    /// `--link-timeout`.
    pub link_timeout_ms: Option<u32>,
    /// `--foxglove`.
    pub foxglove: Option<SocketAddr>,
    /// `--start-distance`.
    pub start_distance_mm: Option<f32>,
    /// `--database-max-mib`.
    pub database_max_mib: Option<u64>,
    /// `--allowed-host NAME`, added to the file's.
    pub allowed_hosts: Vec<String>,
    /// `--robot NAME=ADDRESS`, in order.
    pub robots: Vec<String>,
    /// `--mqtt URL`.
    pub mqtt: Option<String>,
    /// `--mqtt-username`.
    pub mqtt_username: Option<String>,
    /// The MQTT password from [`MQTT_PASSWORD_ENV`] (there is no flag: a flag shows in `ps`).
    pub mqtt_password: Option<String>,
    /// `--mqtt-ca FILE`.
    pub mqtt_ca: Option<PathBuf>,
    /// `--vda5050-manufacturer`.
    pub vda5050_manufacturer: Option<String>,
    /// `--vda5050-map-id`.
    pub vda5050_map_id: Option<String>,
    /// `--vda5050-visualization-hz`.
    pub vda5050_visualization_hz: Option<f64>,
    /// `--vda5050-version`.
    pub vda5050_version: Option<String>,
}

fn limit(name: &'static str, value: u64, min: u64, max: u64) -> Result<u64, ConfigError> {
    if (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(ConfigError::Limit {
            name,
            value,
            min,
            max,
        })
    }
}

/// A VDA 5050 identifier: 1 to 64 of the characters the specification recommends (no `/`,
/// `$`, `+` or `#`, which MQTT topics reserve).
fn vda5050_name(what: &'static str, value: String) -> Result<String, ConfigError> {
    let valid = !value.is_empty()
        && value.len() <= 64
        && value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.' | b':'));
    if valid {
        Ok(value)
    } else {
        Err(ConfigError::Vda5050Name { what, value })
    }
}

/// The gateway's settings, if `--mqtt` (or `[mqtt] url`) asks for it.
fn resolve_fleet(
    file_mqtt: Option<MqttFile>,
    file_vda: Option<Vda5050File>,
    flags: &Overrides,
    robots: &[(String, Address)],
) -> Result<Option<FleetSettings>, ConfigError> {
    let mqtt = file_mqtt.unwrap_or_default();
    let vda = file_vda.unwrap_or_default();
    let Some(url) = flags.mqtt.clone().or(mqtt.url) else {
        return Ok(None);
    };
    let url: BrokerUrl = url.parse()?;
    let username = flags.mqtt_username.clone().or(mqtt.username);
    let password = flags.mqtt_password.clone().or(mqtt.password);
    let credentials = match (username, password) {
        (Some(user), password) => Some((user, password.unwrap_or_default())),
        (None, Some(_)) => return Err(ConfigError::PasswordWithoutUser),
        (None, None) => None,
    };
    let manufacturer = vda5050_name(
        "manufacturer",
        flags
            .vda5050_manufacturer
            .clone()
            .or(vda.manufacturer)
            .unwrap_or_else(|| DEFAULT_MANUFACTURER.into()),
    )?;
    let map_id = vda5050_name(
        "map id",
        flags
            .vda5050_map_id
            .clone()
            .or(vda.map_id)
            .unwrap_or_else(|| DEFAULT_MAP_ID.into()),
    )?;
    let visualization_hz = flags
        .vda5050_visualization_hz
        .or(vda.visualization_hz)
        .unwrap_or(DEFAULT_VISUALIZATION_HZ);
    if !(0.1..=50.0).contains(&visualization_hz) {
        return Err(ConfigError::VisualizationRate(visualization_hz));
    }
    let version = match flags.vda5050_version.clone().or(vda.version) {
        Some(text) => text.parse().map_err(ConfigError::Vda5050Version)?,
        None => Version::default(),
    };
    if let Some(unknown) = vda
        .serial_numbers
        .keys()
        .find(|name| !robots.iter().any(|(robot, _)| robot == *name))
    {
        return Err(ConfigError::UnknownSerialRobot(unknown.clone()));
    }
    let mut serial_numbers = BTreeMap::new();
    let mut owners: BTreeMap<String, String> = BTreeMap::new();
    for (name, _) in robots {
        let serial = vda
            .serial_numbers
            .get(name)
            .cloned()
            .unwrap_or_else(|| name.clone());
        let serial = vda5050_name("serial number", serial)?;
        if let Some(other) = owners.insert(serial.clone(), name.clone()) {
            return Err(ConfigError::SameSerial(other, name.clone(), serial));
        }
        serial_numbers.insert(name.clone(), serial);
    }
    Ok(Some(FleetSettings {
        url,
        credentials,
        ca_file: flags.mqtt_ca.clone().or(mqtt.ca_file),
        manufacturer,
        map_id,
        visualization_hz,
        version,
        serial_numbers,
    }))
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

impl Settings {
    /// Merges flags over the file over the defaults, and checks the result.
    pub fn resolve(
        file: FileConfig,
        flags: Overrides,
        env_token: Option<String>,
    ) -> Result<Self, ConfigError> {
        let mut robots: BTreeMap<String, String> = file.robots;
        let mut flagged = std::collections::BTreeSet::new();
        for item in &flags.robots {
            let (name, address) = item
                .split_once('=')
                .ok_or_else(|| ConfigError::RobotFlag(item.clone()))?;
            if !flagged.insert(name) {
                return Err(ConfigError::DuplicateRobot(name.to_string()));
            }
            robots.insert(name.to_string(), address.to_string());
        }
        if robots.is_empty() && cfg!(feature = "emulator") {
            robots.insert("emu".into(), "emulator:".into());
        }
        let robots = robots
            .into_iter()
            .map(|(name, address)| {
                if !valid_name(&name) {
                    return Err(ConfigError::RobotName(name));
                }
                match Address::parse(&address) {
                    Ok(address) => Ok((name, address)),
                    Err(cause) => Err(ConfigError::Address { name, cause }),
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        let fleet = resolve_fleet(file.mqtt, file.vda5050, &flags, &robots)?;
        let listen = match flags.listen.or(file.listen) {
            Some(listen) => listen,
            None => DEFAULT_LISTEN.parse().expect("default listen address"),
        };
        let token = flags
            .token
            .or(file.token)
            .or(env_token)
            .filter(|t| !t.is_empty());
        let foxglove = flags.foxglove.or(file.foxglove);
        if let Some(address) = foxglove
            && !cfg!(feature = "foxglove")
        {
            return Err(ConfigError::NoFoxglove(address));
        }
        for (what, address) in [
            ("listening", Some(listen)),
            ("the Foxglove server", foxglove),
        ] {
            if let Some(address) = address
                && !address.ip().is_loopback()
                && token.is_none()
            {
                return Err(ConfigError::NeedsToken { what, address });
            }
        }
        let link_timeout_ms = flags
            .link_timeout_ms
            .or(file.link_timeout_ms)
            .unwrap_or(waylink_protocol::liveness::DEFAULT_LINK_TIMEOUT_MS);
        if !(100..=600_000).contains(&link_timeout_ms) {
            return Err(ConfigError::LinkTimeout(link_timeout_ms));
        }
        let start_distance_mm = flags.start_distance_mm.or(file.start_distance_mm);
        if let Some(mm) = start_distance_mm
            && !(1.0..=MAX_START_DISTANCE_MM).contains(&mm)
        {
            return Err(ConfigError::StartDistance(mm));
        }
        let database_max_mib = flags
            .database_max_mib
            .or(file.database_max_mib)
            .map(|mib| limit("database_max_mib", mib, 1, 1 << 20))
            .transpose()?;
        let allowed_hosts = file
            .allowed_hosts
            .iter()
            .chain(&flags.allowed_hosts)
            .map(|host| host.parse().map_err(ConfigError::AllowedHost))
            .collect::<Result<Vec<AllowedHost>, _>>()?;
        let max_connections = limit(
            "max_connections",
            file.max_connections.unwrap_or(DEFAULT_MAX_CONNECTIONS) as u64,
            1,
            65_536,
        )? as usize;
        let header_timeout_ms = limit(
            "header_timeout_ms",
            file.header_timeout_ms.unwrap_or(DEFAULT_HEADER_TIMEOUT_MS),
            10,
            600_000,
        )?;
        let idle_timeout_ms = limit(
            "idle_timeout_ms",
            file.idle_timeout_ms.unwrap_or(DEFAULT_IDLE_TIMEOUT_MS),
            10,
            3_600_000,
        )?;
        let body_timeout_ms = limit(
            "body_timeout_ms",
            file.body_timeout_ms.unwrap_or(DEFAULT_BODY_TIMEOUT_MS),
            10,
            600_000,
        )?;
        Ok(Self {
            listen,
            data_dir: flags
                .data_dir
                .or(file.data_dir)
                .unwrap_or_else(default_data_dir),
            token,
            link_timeout_ms,
            foxglove,
            start_distance_mm,
            database_max_bytes: database_max_mib.map(|mib| mib << 20),
            allowed_hosts,
            max_connections,
            header_timeout_ms,
            idle_timeout_ms,
            body_timeout_ms,
            robots,
            fleet,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(feature = "emulator")]
    #[test]
    fn defaults_give_one_emulated_robot_on_loopback() {
        let s = Settings::resolve(FileConfig::default(), Overrides::default(), None).unwrap();
        assert_eq!(s.listen.to_string(), DEFAULT_LISTEN);
        assert_eq!(s.robots.len(), 1);
        assert_eq!(s.robots[0].0, "emu");
        assert!(matches!(s.robots[0].1, Address::Emulator(_)));
    }

    #[cfg(not(feature = "emulator"))]
    #[test]
    fn without_the_emulator_no_robot_is_started_by_default() {
        let s = Settings::resolve(FileConfig::default(), Overrides::default(), None).unwrap();
        assert!(s.robots.is_empty());
    }

    #[test]
    fn robots_from_flags_replace_the_default_and_merge_with_the_file() {
        let file: FileConfig = toml::from_str("[robots]\nr1 = \"serial:/dev/ttyUSB0\"\n").unwrap();
        let flags = Overrides {
            robots: vec!["r2=tcp:127.0.0.1:7000".into()],
            ..Overrides::default()
        };
        let s = Settings::resolve(file, flags, None).unwrap();
        let names: Vec<_> = s.robots.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["r1", "r2"]);
    }

    #[test]
    fn the_start_distance_comes_from_the_flag_or_the_file_and_is_bounded() {
        let file: FileConfig = toml::from_str("start_distance_mm = 50\n").unwrap();
        let s = Settings::resolve(file, Overrides::default(), None).unwrap();
        assert_eq!(s.start_distance_mm, Some(50.0));
        for bad in [0.0, -5.0, f32::NAN, 1e6] {
            let flags = Overrides {
                start_distance_mm: Some(bad),
                ..Overrides::default()
            };
            let error = Settings::resolve(FileConfig::default(), flags, None).unwrap_err();
            assert!(matches!(error, ConfigError::StartDistance(_)), "{error}");
            assert!(error.to_string().contains("1 mm to 10000 mm"), "{error}");
        }
    }

    #[test]
    fn a_public_listen_address_needs_a_token() {
        let flags = Overrides {
            listen: Some("0.0.0.0:8080".parse().unwrap()),
            ..Overrides::default()
        };
        assert!(
            Settings::resolve(FileConfig::default(), flags, None)
                .unwrap_err()
                .to_string()
                .contains("bearer token")
        );
        let flags = Overrides {
            listen: Some("0.0.0.0:8080".parse().unwrap()),
            ..Overrides::default()
        };
        assert!(Settings::resolve(FileConfig::default(), flags, Some("secret".into())).is_ok());
    }

    #[test]
    #[cfg(not(feature = "foxglove"))]
    fn the_foxglove_server_needs_the_feature() {
        let flags = Overrides {
            foxglove: Some("127.0.0.1:8765".parse().unwrap()),
            ..Overrides::default()
        };
        let error = Settings::resolve(FileConfig::default(), flags, None)
            .unwrap_err()
            .to_string();
        assert!(error.contains("--features foxglove"), "{error}");
    }

    #[test]
    #[cfg(feature = "foxglove")]
    fn a_public_foxglove_address_needs_a_token_too() {
        let file: FileConfig = toml::from_str("foxglove = \"0.0.0.0:8765\"\n").unwrap();
        let error = Settings::resolve(file, Overrides::default(), None)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("the Foxglove server on 0.0.0.0:8765") && error.contains("bearer token"),
            "{error}"
        );
        let flags = Overrides {
            foxglove: Some("127.0.0.1:8765".parse().unwrap()),
            ..Overrides::default()
        };
        let s = Settings::resolve(FileConfig::default(), flags, None).unwrap();
        assert_eq!(s.foxglove, Some("127.0.0.1:8765".parse().unwrap()));
        let file: FileConfig = toml::from_str("foxglove = \"0.0.0.0:8765\"\n").unwrap();
        assert!(Settings::resolve(file, Overrides::default(), Some("secret".into())).is_ok());
    }

    #[test]
    fn bad_settings_say_what_is_wrong() {
        let flags = Overrides {
            robots: vec!["bad name=emulator:".into()],
            ..Overrides::default()
        };
        assert!(
            Settings::resolve(FileConfig::default(), flags, None)
                .unwrap_err()
                .to_string()
                .contains("robot name")
        );
        let flags = Overrides {
            robots: vec!["r1".into()],
            ..Overrides::default()
        };
        assert!(
            Settings::resolve(FileConfig::default(), flags, None)
                .unwrap_err()
                .to_string()
                .contains("NAME=ADDRESS")
        );
        assert!(toml::from_str::<FileConfig>("lisen = 1").is_err());
        let flags = Overrides {
            robots: vec!["r1=emulator:".into(), "r1=tcp:127.0.0.1:7000".into()],
            ..Overrides::default()
        };
        let error = Settings::resolve(FileConfig::default(), flags, None)
            .unwrap_err()
            .to_string();
        assert_eq!(
            error,
            "--robot `r1` is given twice: each robot needs a name of its own"
        );
        let flags = Overrides {
            allowed_hosts: vec!["robot.lan/x".into()],
            ..Overrides::default()
        };
        let error = Settings::resolve(FileConfig::default(), flags, None)
            .unwrap_err()
            .to_string();
        assert!(error.contains("`robot.lan/x` is not NAME"), "{error}");
        let file: FileConfig = toml::from_str("max_connections = 0").unwrap();
        let error = Settings::resolve(file, Overrides::default(), None)
            .unwrap_err()
            .to_string();
        assert_eq!(error, "max_connections = 0 is outside 1 to 65536");
    }

    #[test]
    fn without_mqtt_there_is_no_gateway() {
        let file: FileConfig = toml::from_str("[vda5050]\nmanufacturer = \"acme\"\n").unwrap();
        let s = Settings::resolve(file, Overrides::default(), None).unwrap();
        assert_eq!(s.fleet, None);
    }

    #[test]
    fn the_gateway_takes_flags_over_the_file_and_the_password_from_the_environment() {
        let file: FileConfig = toml::from_str(concat!(
            "[robots]\nr1 = \"emulator:\"\nr2 = \"emulator:\"\n",
            "[mqtt]\nurl = \"mqtt://broker.lan\"\nusername = \"lab1\"\npassword = \"from-file\"\n",
            "[vda5050]\nmanufacturer = \"acme\"\nvisualization_hz = 2\nversion = \"2.1.0\"\n",
            "[vda5050.serial_numbers]\nr2 = \"SN-0002\"\n",
        ))
        .unwrap();
        let flags = Overrides {
            mqtt: Some("mqtts://broker.lan:8884".into()),
            mqtt_password: Some("from-env".into()),
            vda5050_map_id: Some("hall.2".into()),
            vda5050_version: Some("2.0.0".into()),
            ..Overrides::default()
        };
        let fleet = Settings::resolve(file, flags, None).unwrap().fleet.unwrap();
        assert_eq!(fleet.version, Version::V2_0);
        assert_eq!(fleet.url.to_string(), "mqtts://broker.lan:8884");
        assert_eq!(fleet.credentials, Some(("lab1".into(), "from-env".into())));
        assert_eq!(fleet.manufacturer, "acme");
        assert_eq!(fleet.map_id, "hall.2");
        assert_eq!(fleet.visualization_hz, 2.0);
        assert_eq!(fleet.serial_numbers["r1"], "r1");
        assert_eq!(fleet.serial_numbers["r2"], "SN-0002");
    }

    #[test]
    fn bad_gateway_settings_say_what_is_wrong() {
        let resolve = |text: &str, flags: Overrides| {
            let file: FileConfig = toml::from_str(text).unwrap();
            Settings::resolve(file, flags, None)
                .unwrap_err()
                .to_string()
        };
        let mqtt = |url: &str| Overrides {
            mqtt: Some(url.into()),
            robots: vec!["r1=emulator:".into(), "r2=emulator:".into()],
            ..Overrides::default()
        };
        assert!(resolve("", mqtt("http://x")).contains("mqtt://HOST[:PORT]"));
        let error = resolve("[vda5050]\nmanufacturer = \"a/b\"\n", mqtt("mqtt://x"));
        assert_eq!(
            error,
            "VDA 5050 manufacturer `a/b` must be 1 to 64 letters, digits, _ - . or :"
        );
        let error = resolve("[vda5050.serial_numbers]\nr3 = \"x\"\n", mqtt("mqtt://x"));
        assert!(error.contains("names robot `r3`"), "{error}");
        let error = resolve("[vda5050.serial_numbers]\nr1 = \"r2\"\n", mqtt("mqtt://x"));
        assert_eq!(
            error,
            "robots `r1` and `r2` have the same VDA 5050 serial number `r2`"
        );
        let error = resolve("[vda5050]\nvisualization_hz = 100\n", mqtt("mqtt://x"));
        assert!(error.contains("0.1 Hz to 50 Hz"), "{error}");
        let error = resolve("[vda5050]\nversion = \"2.1\"\n", mqtt("mqtt://x"));
        assert_eq!(
            error,
            "--vda5050-version or [vda5050] version: `2.1` is not a VDA 5050 version Waylink speaks (2.0.0 or 2.1.0)"
        );
        let error = resolve("[mqtt]\npassword = \"p\"\n", mqtt("mqtt://x"));
        assert!(error.contains("needs a user name"), "{error}");
        assert!(toml::from_str::<FileConfig>("[mqtt]\npasword = \"p\"\n").is_err());
    }

    #[test]
    fn allowed_hosts_come_from_the_file_and_the_flags() {
        let file: FileConfig = toml::from_str("allowed_hosts = [\"robot.lan\"]").unwrap();
        let flags = Overrides {
            allowed_hosts: vec!["proxy.example:443".into()],
            ..Overrides::default()
        };
        let s = Settings::resolve(file, flags, None).unwrap();
        assert_eq!(
            s.allowed_hosts,
            [
                "robot.lan".parse().unwrap(),
                "proxy.example:443".parse().unwrap()
            ]
        );
        assert_eq!(s.max_connections, DEFAULT_MAX_CONNECTIONS);
    }
}
