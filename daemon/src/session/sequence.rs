//! The robot's own order of its frames, so that a frame the link delayed, reordered or
//! repeated never changes what the session believes about the mission and its runs.
//!
//! The robot numbers every frame it sends (the header's `seq`, one counter for all kinds,
//! in the order the robot decided them: see docs/PROTOCOL.md). A frame numbered behind the
//! newest one taken was sent before it, so what it says about the robot's state is history:
//! the newer frame already said what holds now. The number wraps at 256, so "behind" is read
//! in serial-number arithmetic (RFC 1982): up to 127 behind is older, anything else newer.
//! That reading is only sound while fewer than 128 frames can be sent between a frame and
//! one that overtakes it, so it holds for [`REORDER_HORIZON_MS`] after the newest frame
//! taken; a frame arriving later than that (after an outage, or a burst of loss) is taken as
//! newer whatever its number.

use waylink_protocol::Millis;

/// How long after the newest frame taken an older one can still arrive, ms. A link that
/// delays one frame more than this behind a later one is not told apart from a fresh start.
pub const REORDER_HORIZON_MS: Millis = 250;

/// The newest robot frame taken so far.
#[derive(Debug, Default, Clone, Copy)]
pub struct RobotSequence {
    newest: Option<(u8, Millis)>,
}

impl RobotSequence {
    /// Forgets the frames taken (a new connection, or a robot that rebooted).
    pub fn reset(&mut self) {
        self.newest = None;
    }

    /// Takes frame `seq`, arriving at `now`: true if the robot sent it after every frame taken
    /// so far (it is now the newest), false if it is older or a repeat (history).
    pub fn take(&mut self, seq: u8, now: Millis) -> bool {
        if let Some((newest, at)) = self.newest {
            let behind = newest.wrapping_sub(seq);
            if now.saturating_sub(at) <= REORDER_HORIZON_MS && behind < 128 {
                return false;
            }
        }
        self.newest = Some((seq, now));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_behind_the_newest_or_a_repeat_is_history() {
        let mut order = RobotSequence::default();
        assert!(order.take(10, 0));
        assert!(order.take(12, 1));
        assert!(!order.take(11, 2));
        assert!(!order.take(12, 3));
        assert!(order.take(13, 4));
    }

    #[test]
    fn numbers_wrap_at_256() {
        let mut order = RobotSequence::default();
        assert!(order.take(254, 0));
        assert!(order.take(1, 1));
        assert!(!order.take(255, 2));
        assert!(order.take(2, 3));
        // 127 behind is older; 128 behind reads as newer.
        assert!(!order.take(2u8.wrapping_sub(127), 4));
        assert!(order.take(2u8.wrapping_sub(128), 5));
    }

    #[test]
    fn past_the_horizon_any_frame_is_taken() {
        let mut order = RobotSequence::default();
        assert!(order.take(100, 0));
        assert!(!order.take(99, REORDER_HORIZON_MS));
        assert!(order.take(60, REORDER_HORIZON_MS + 1));
        assert!(!order.take(60, REORDER_HORIZON_MS + 2));
        order.reset();
        assert!(order.take(0, REORDER_HORIZON_MS + 3));
    }
}
