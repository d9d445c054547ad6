//! The VDA 5050 gateway (`--mqtt`): every robot a VDA 5050 2.1.0 vehicle on an MQTT broker,
//! so that a master control (openTCS, a commercial fleet manager) dispatches orders to robots
//! that could never speak VDA 5050 themselves (docs/FLEET.md).
//!
//! ```text
//! broker ◀──MQTT──▶ mqtt.rs (one client connection per robot, its will CONNECTIONBROKEN)
//!                     │ messages, broker up/down, ticks      ▲ publishes
//!                     ▼                                      │
//!                   Vehicle (sans-IO): order → mission, instant actions, state
//!                     │ uploads and commands                 ▲ status (watch: never blocks)
//!                     ▼                                      │
//!                   the robot's session (session::task)  ───┘
//! ```
//!
//! - [`messages`]: the specification's messages as serde types, topics, timestamps.
//! - [`order`]: an order checked against what the robot can do; the order being executed.
//! - [`actions`]: instant actions and their action states.
//! - [`state`]: the robot's status as the gateway reads it; state, visualization and
//!   factsheet contents.
//! - [`vehicle`]: one robot's gateway state machine.
//! - [`mqtt`]: the async shell over `rumqttc`.

pub mod actions;
pub mod messages;
pub mod mqtt;
pub mod order;
pub mod state;
pub mod vehicle;

#[cfg(test)]
mod tests;
