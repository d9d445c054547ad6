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
