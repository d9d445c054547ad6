//! The example settings file in the repository parses and resolves.

use waylinkd::config::{FileConfig, Overrides, Settings};

#[test]
fn the_example_config_is_valid() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../waylink.example.toml");
    let file = FileConfig::load(&path).unwrap();
    let settings = Settings::resolve(file, Overrides::default(), None).unwrap();
    assert_eq!(settings.listen.to_string(), "127.0.0.1:8080");
    assert_eq!(settings.robots.len(), 1);
    assert_eq!(settings.robots[0].0, "emu");
}

#[test]
fn the_example_gateway_settings_are_valid_once_uncommented() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../waylink.example.toml");
    let text = std::fs::read_to_string(path).unwrap();
    // Uncomment the settings of the [mqtt] and [vda5050] tables (from `# [mqtt]` up to
    // `# Robots by name.`): tables and `key = value` lines, not the prose.
    let start = text.find("# [mqtt]").unwrap();
    let end = text.find("# Robots by name.").unwrap();
    let uncommented: String = text[start..end]
        .lines()
        .map(|line| match line.strip_prefix("# ") {
            Some(setting) if setting.starts_with('[') || setting.contains(" = ") => setting,
            _ => line,
        })
        .map(|line| format!("{line}\n"))
        .collect();
    let text = format!("{}{uncommented}{}", &text[..start], &text[end..])
        .replace("# epuck = ", "epuck = ");
    let file: FileConfig = toml::from_str(&text).unwrap();
    let settings = Settings::resolve(file, Overrides::default(), None).unwrap();
    let fleet = settings.fleet.unwrap();
    assert_eq!(fleet.url.to_string(), "mqtts://broker.lan:8883");
    assert_eq!(fleet.manufacturer, "waylink");
    assert_eq!(fleet.map_id, "arena");
    assert_eq!(fleet.serial_numbers["epuck"], "EPUCK-0042");
    assert_eq!(fleet.serial_numbers["emu"], "emu");
}
