//! The e-puck2's two steppers, driven coil by coil from port E: each motor's four bridge
//! inputs follow an 8-state half-step sequence, two states per Waylink step. The motors are
//! mirror-mounted, so the robot moving forward runs the sequence one way on the right motor
//! and the other way on the left one.

use stm32f4xx_hal::gpio::{Output, PartiallyErasedPin, PinState};
use waylink_board_runner::firmware::{Direction, Steppers, Wheel};

/// A motor's bridge inputs in the order IN1, IN2, IN3, IN4.
pub type Inputs = [PartiallyErasedPin<'E', Output>; 4];

/// The half-step sequence: which inputs (IN1, IN2, IN3, IN4) are high in each state. Even
/// states energise both coils, odd states one.
const HALF_STEPS: [[bool; 4]; 8] = [
    [true, false, true, false],
    [false, false, true, false],
    [false, true, true, false],
    [false, true, false, false],
    [false, true, false, true],
    [false, false, false, true],
    [true, false, false, true],
    [true, false, false, false],
];

/// Half-step states per Waylink step.
const STATES_PER_STEP: usize = 2;

/// One motor: its inputs, its state in the sequence and which way through it is forward.
struct Motor {
    inputs: Inputs,
    state: usize,
    forward_up: bool,
}

impl Motor {
    fn step(&mut self, direction: Direction) {
        let up = (direction == Direction::Forward) == self.forward_up;
        let len = HALF_STEPS.len();
        self.state = if up {
            (self.state + STATES_PER_STEP) % len
        } else {
            (self.state + len - STATES_PER_STEP) % len
        };
        for (input, high) in self.inputs.iter_mut().zip(HALF_STEPS[self.state]) {
            input.set_state(PinState::from(high));
        }
    }
}

/// Both motors, the board's [`Steppers`].
pub struct Motors {
    right: Motor,
    left: Motor,
}

impl Motors {
    /// The motors on their inputs, coils unpowered until the first step.
    pub fn new(left: Inputs, right: Inputs) -> Self {
        Self {
            // The manufacturer's library runs the right motor down the sequence and the left
            // one up it for forward.
            right: Motor {
                inputs: right,
                state: 0,
                forward_up: false,
            },
            left: Motor {
                inputs: left,
                state: 0,
                forward_up: true,
            },
        }
    }
}

impl Steppers for Motors {
    fn step(&mut self, wheel: Wheel, direction: Direction) {
        match wheel {
            Wheel::Right => self.right.step(direction),
            Wheel::Left => self.left.step(direction),
        }
    }
}
