//! Log output for both binaries: text for people, coloured only on a terminal, or one JSON
//! object per line for journald and log shippers. `RUST_LOG` chooses what is logged, as a
//! default level and `target=level` pairs (`info,waylinkd::session=debug`); `info` when it is
//! unset, empty or invalid.

use std::ffi::OsStr;
use std::io::IsTerminal;

use tracing_subscriber::filter::LevelFilter;
use tracing_subscriber::filter::Targets;
use tracing_subscriber::prelude::*;

/// How log lines are written to standard error (`--log-format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LogFormat {
    /// One line per event for a person to read. ANSI colours only when standard error is a
    /// terminal and `NO_COLOR` is unset or empty.
    #[default]
    Text,
    /// One JSON object per line: `timestamp`, `level`, `target`, `fields` (the event's fields,
    /// its text under `message`) and the spans it happened in.
    Json,
}

/// The process-wide logger could not be installed (one already is).
#[derive(Debug, thiserror::Error)]
#[error("cannot install the logger: {0}")]
pub struct LoggingError(Box<dyn std::error::Error + Send + Sync>);

/// Installs the process-wide logger: standard error in `format`, filtered by `RUST_LOG`
/// (default `info`). Call once, first thing in `main`.
pub fn init(format: LogFormat) -> Result<(), LoggingError> {
    let filter = filter(std::env::var("RUST_LOG").ok().as_deref());
    let builder = tracing_subscriber::fmt().with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder
            .with_ansi(colours(
                std::io::stderr().is_terminal(),
                std::env::var_os("NO_COLOR").as_deref(),
            ))
            .finish()
            .with(filter)
            .try_init(),
        LogFormat::Json => builder.json().finish().with(filter).try_init(),
    }
    .map_err(|e| LoggingError(Box::new(e)))
}

/// What `RUST_LOG` (`directives`) lets through: `info` when it is unset, empty or invalid.
fn filter(directives: Option<&str>) -> Targets {
    directives
        .filter(|d| !d.trim().is_empty())
        .and_then(|d| d.parse().ok())
        .unwrap_or_else(|| Targets::new().with_default(LevelFilter::INFO))
}

/// Whether text logs get ANSI colours: only on a terminal, and not when `NO_COLOR` is set to
/// anything but the empty string.
fn colours(terminal: bool, no_color: Option<&OsStr>) -> bool {
    terminal && no_color.is_none_or(OsStr::is_empty)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rust_log_sets_the_default_level_and_levels_by_target_and_falls_back_to_info() {
        use tracing::Level;
        let mixed = filter(Some("warn,waylinkd::session=debug"));
        assert!(mixed.would_enable("waylinkd::session::core", &Level::DEBUG));
        assert!(!mixed.would_enable("waylinkd::api", &Level::INFO));
        assert!(mixed.would_enable("waylinkd::api", &Level::WARN));
        for fallback in [None, Some(""), Some("  "), Some("waylinkd=loud")] {
            let info = filter(fallback);
            assert!(info.would_enable("waylinkd", &Level::INFO), "{fallback:?}");
            assert!(
                !info.would_enable("waylinkd", &Level::DEBUG),
                "{fallback:?}"
            );
        }
    }

    #[test]
    fn colours_only_on_a_terminal_without_no_color() {
        assert!(colours(true, None));
        assert!(colours(true, Some(OsStr::new(""))));
        assert!(!colours(true, Some(OsStr::new("1"))));
        assert!(!colours(false, None));
        assert!(!colours(false, Some(OsStr::new(""))));
    }
}
