//! How a command ended, in the words the operator sees: shared by the HTTP answer of a
//! command route and the `command` event every viewer (and every recording) gets.

use waylink_firmware::params::CONTROLLER_PARAMS;
use waylink_protocol::{AckResult, Command, CommandOutcome, CommandRefusal};

/// The kind of ending, which the API maps to an HTTP status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Carried out.
    Done,
    /// Refused in the robot's state (no mission, wrong mission state, other).
    Refused,
    /// Refused: a parameter out of range.
    OutOfRange,
    /// Never acknowledged.
    TimedOut,
}

/// How a command ended, as viewers see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandResult {
    /// Carried out.
    Done,
    /// Refused by the robot.
    Refused,
    /// Never acknowledged.
    TimedOut,
}

impl Ending {
    /// The result viewers see.
    pub fn result(self) -> CommandResult {
        match self {
            Ending::Done => CommandResult::Done,
            Ending::Refused | Ending::OutOfRange => CommandResult::Refused,
            Ending::TimedOut => CommandResult::TimedOut,
        }
    }
}

/// The command's name in the API (`start`, `set_params`, ...).
pub fn command_name(command: &Command) -> &'static str {
    match command {
        Command::Start => "start",
        Command::Stop => "stop",
        Command::Pause => "pause",
        Command::Resume => "resume",
        Command::SetPose(_) => "set_pose",
        Command::SetParams(_) => "set_params",
        Command::SetTelemetryRate { .. } => "set_telemetry_rate",
        Command::ClearMission => "clear_mission",
        _ => "command",
    }
}

/// How `command` ended, and why in a sentence unless it was done.
pub fn describe(command: &Command, outcome: CommandOutcome) -> (Ending, Option<String>) {
    match outcome {
        CommandOutcome::Answered(AckResult::Done) => (Ending::Done, None),
        CommandOutcome::Answered(AckResult::Refused(refusal)) => match refusal {
            CommandRefusal::NoMission => (
                Ending::Refused,
                Some("the robot has no mission: upload one first".into()),
            ),
            CommandRefusal::WrongState(_) => (Ending::Refused, Some(refusal.to_string())),
            CommandRefusal::OutOfRange(index) => {
                let field = match command {
                    Command::SetParams(_) => CONTROLLER_PARAMS
                        .get(usize::from(index))
                        .map_or("?", |param| param.name),
                    Command::SetPose(_) => ["x", "y", "theta"]
                        .get(usize::from(index))
                        .copied()
                        .unwrap_or("value"),
                    _ => "value",
                };
                (
                    Ending::OutOfRange,
                    Some(format!("the robot refused {field}: out of range")),
                )
            }
            _ => (
                Ending::Refused,
                Some(format!("the robot refused: {refusal}")),
            ),
        },
        CommandOutcome::Cancelled { by } => (
            Ending::Refused,
            Some(format!(
                "cancelled by a stop (command {by}) before the robot answered"
            )),
        ),
        CommandOutcome::TimedOut { attempts } if *command == Command::Stop => (
            Ending::TimedOut,
            Some(format!(
                "the robot did not acknowledge the stop after {attempts} attempts; nothing else was sent to it for longer than its failsafe timeout, so its failsafe has stopped it if it was driving"
            )),
        ),
        CommandOutcome::TimedOut { attempts } => (
            Ending::TimedOut,
            Some(format!(
                "the robot did not acknowledge the command after {attempts} attempts"
            )),
        ),
    }
}
