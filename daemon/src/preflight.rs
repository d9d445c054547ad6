//! The checks a start makes before it opens the store or a link: each robot's address as its
//! session will open it (an emulated robot booted with its parameters, a recording to replay
//! read), and the broker's TLS certificates. `--check-config` runs this same function, so that
//! it says "valid" exactly when a start gets past its settings.

use crate::address::Address;
use crate::config::Settings;
use crate::fleet::mqtt::Broker;
use crate::server::ServerError;
use crate::session::task::SessionError;

/// What the checks built that a start goes on with.
pub struct Preflight {
    /// The broker of the VDA 5050 gateway, with its TLS configuration, if `--mqtt` is set.
    pub broker: Option<Broker>,
}

/// Checks `settings` as a start does; opens no database, binds no port, starts no robot.
pub fn check(settings: &Settings) -> Result<Preflight, ServerError> {
    for (name, address) in &settings.robots {
        check_address(address).map_err(|cause| ServerError::Session {
            name: name.clone(),
            cause,
        })?;
    }
    let broker = settings
        .fleet
        .as_ref()
        .map(|fleet| {
            Broker::new(
                fleet.url.clone(),
                fleet.credentials.clone(),
                fleet.ca_file.as_deref(),
            )
        })
        .transpose()?;
    Ok(Preflight { broker })
}

/// What a session's start would refuse in `address`: an emulated robot that does not boot
/// (its parameters break a rule), a recording that cannot be replayed. A serial port or TCP
/// robot that is not there yet is no error: the session waits for it.
fn check_address(address: &Address) -> Result<(), SessionError> {
    match address {
        #[cfg(feature = "emulator")]
        Address::Emulator(options) => {
            options.boot()?;
        }
        Address::Replay { file, .. } => {
            crate::recording::read_replay(file)?;
        }
        Address::Serial { .. } | Address::Tcp { .. } => {}
    }
    Ok(())
}
