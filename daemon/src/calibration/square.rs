//! Where the UMBmark test square may be driven: both squares (clockwise and
//! counter-clockwise, [`umbmark::square`]) from the start pose must keep the robot's disc
//! inside the arena.

use waylink_firmware::Pose;
use waylink_host::umbmark::{self, Direction};

use crate::plan::Arena;

/// Why the square does not fit: the first corner (of either direction) whose robot disc leaves
/// the arena.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the {side_mm} mm square driven {direction} from the robot's pose ({start_x:.1}, {start_y:.1}) leaves the {width} × {height} mm arena: its corner ({x:.1}, {y:.1}) is closer than the robot's radius ({radius} mm) to a wall; move the robot, turn it, or choose a smaller side"
)]
pub struct DoesNotFit {
    /// The side, mm.
    pub side_mm: f64,
    /// The direction whose corner is outside (`cw`, `ccw`).
    pub direction: &'static str,
    /// The start, mm.
    pub start_x: f64,
    /// The start, mm.
    pub start_y: f64,
    /// The corner outside, mm.
    pub x: f64,
    /// The corner outside, mm.
    pub y: f64,
    /// The arena's width, mm.
    pub width: f64,
    /// The arena's height, mm.
    pub height: f64,
    /// The robot's radius, mm.
    pub radius: f64,
}

/// The direction's name, as the API spells it.
pub fn direction_name(direction: Direction) -> &'static str {
    match direction {
        Direction::Cw => "cw",
        Direction::Ccw => "ccw",
    }
}

/// Checks that both squares of side `side_mm` from `start` keep a disc of `radius` inside
/// `arena` (x in [0, width], y in [0, height]).
pub fn check_fits(start: Pose, side_mm: f64, arena: Arena, radius: f64) -> Result<(), DoesNotFit> {
    for direction in Direction::BOTH {
        let outside = umbmark::square(start, side_mm, direction)
            .into_iter()
            .find(|p| {
                p.x < radius
                    || p.y < radius
                    || p.x > arena.width - radius
                    || p.y > arena.height - radius
            });
        if let Some(corner) = outside {
            return Err(DoesNotFit {
                side_mm,
                direction: direction_name(direction),
                start_x: start.x,
                start_y: start.y,
                x: corner.x,
                y: corner.y,
                width: arena.width,
                height: arena.height,
                radius,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_that_leaves_the_arena_names_the_corner_and_the_direction() {
        let arena = Arena {
            width: 1000.0,
            height: 1600.0,
        };
        let start = Pose {
            x: 200.0,
            y: 200.0,
            theta: 0.0,
        };
        // Counter-clockwise from (200, 200) heading +x fits; clockwise goes to y = −200.
        let error = check_fits(start, 400.0, arena, 37.0).unwrap_err();
        assert_eq!((error.direction, error.y.round()), ("cw", -200.0));
        assert!(
            error
                .to_string()
                .contains("closer than the robot's radius (37 mm)"),
            "{error}"
        );
        let middle = Pose {
            x: 500.0,
            y: 800.0,
            theta: 0.0,
        };
        assert_eq!(check_fits(middle, 400.0, arena, 37.0), Ok(()));
        // A corner at exactly the radius from the wall fits; a hair beyond it does not.
        let edge = Pose {
            x: 37.0,
            y: 437.0,
            theta: 0.0,
        };
        assert_eq!(check_fits(edge, 400.0, arena, 37.0), Ok(()));
        let past = Pose { x: 36.9, ..edge };
        assert_eq!(check_fits(past, 400.0, arena, 37.0).unwrap_err().x, 36.9);
    }
}
