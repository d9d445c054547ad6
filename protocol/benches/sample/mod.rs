//! The telemetry sample both protocol benches encode.

use waylink_protocol::{MissionState, Pose, RobotMessage, Telemetry};

/// A running robot's telemetry at robot time `time_ms`, with the given mission and steps.
pub fn telemetry(time_ms: u32, mission_id: u32, steps: i32) -> RobotMessage {
    RobotMessage::Telemetry(Telemetry {
        time_ms,
        pose: Pose {
            x: 412.5,
            y: 288.25,
            theta: 1.25,
        },
        v_cmd: 40.0,
        omega_cmd: -0.747,
        v_meas: 39.0,
        omega_meas: -0.72,
        target_index: 17,
        mission_id,
        state: MissionState::Running,
        steps_right: steps,
        steps_left: -steps,
    })
}
