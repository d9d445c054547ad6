//! The robot clock and the telemetry schedule, in integer arithmetic where that gives the
//! same values as their `f64` definitions. On a processor without a double-precision FPU
//! (the Cortex-M4F) every `f64` operation is a software routine, and the main loop reads the
//! clock and polls the schedule about once per millisecond: the conversions, the
//! multiplication and the division they would cost there every time are a quarter of a 5 ms
//! control period's work (docs/BENCHMARKS.md, "Firmware on the target").

/// Integers up to this bound convert to `f64` exactly.
const EXACT: u64 = 1 << 53;

/// The robot clock: ticks counted, and their time, ms, `⌊ticks × tick_ms⌋` as computed in
/// `f64` (`tick_ms` is the tick in ms, `params.tick × 1000`).
#[derive(Debug, Clone, Copy)]
pub struct RobotClock {
    ticks: u64,
    tick_ms: f64,
    /// `tick_ms` as an integer, when it is one: then the `f64` product is the integer one
    /// for every count below `whole_until`.
    whole_ms: u64,
    whole_until: u64,
}

impl RobotClock {
    /// A clock at 0 ticks of `tick_ms` milliseconds each.
    pub fn new(tick_ms: f64) -> Self {
        let whole_ms = if tick_ms >= 1.0 && tick_ms < EXACT as f64 {
            tick_ms as u64
        } else {
            0
        };
        let whole = whole_ms != 0 && whole_ms as f64 == tick_ms;
        Self {
            ticks: 0,
            tick_ms,
            whole_ms,
            // Below this count both the count and the product are below 2^53, so the `f64`
            // product is exact and truncates to itself.
            whole_until: if whole { EXACT / whole_ms } else { 0 },
        }
    }

    /// One tick more.
    #[inline]
    pub fn tick(&mut self) {
        self.ticks += 1;
    }

    /// The time, ms: `(ticks as f64 × tick_ms) as u64`, bit for bit.
    #[inline]
    pub fn ms(&self) -> u64 {
        if self.ticks < self.whole_until {
            self.ticks * self.whole_ms
        } else {
            (self.ticks as f64 * self.tick_ms) as u64
        }
    }
}

/// When telemetry is due: every `1000 / hz` ms of link time, never more than once per poll,
/// and never catching up on frames a late poll missed. The due time is kept in `f64` as it
/// is defined, and beside it as the first whole millisecond at or after it, so that a poll
/// before it costs an integer comparison. When the interval is a whole number of
/// milliseconds (50 Hz: 20 ms) every due time below 2^53 is a whole number too, and the next
/// one is found in integers.
#[derive(Debug, Clone, Copy)]
pub struct TelemetrySchedule {
    interval_ms: f64,
    /// `interval_ms` when it is a whole number, else 0.
    whole_ms: u64,
    next_ms: f64,
    /// `⌈next_ms⌉`: for a whole `now` below 2^53, `now as f64 >= next_ms` exactly when
    /// `now >= due_ms`.
    due_ms: u64,
}

impl TelemetrySchedule {
    /// Telemetry at `hz` frames per second (clamped to 1–200), the first frame due at once.
    pub fn new(hz: u16) -> Self {
        let hz = hz.clamp(1, 200);
        Self {
            interval_ms: 1000.0 / f64::from(hz),
            whole_ms: if 1000 % hz == 0 {
                u64::from(1000 / hz)
            } else {
                0
            },
            next_ms: 0.0,
            due_ms: 0,
        }
    }

    /// Whether a frame is due at `now`; if so, the next one is scheduled an interval after
    /// this one's due time, or at `now` if that is later.
    #[inline]
    pub fn poll(&mut self, now: u64) -> bool {
        if now < self.due_ms && now < EXACT {
            return false;
        }
        // A whole interval, and `now` and the next due time below 2^53: `next_ms` is
        // `due_ms` (a whole number, its own ceiling), `now` is not before it, and the `f64`
        // sum and maximum below are exact, so these integer ones are the same.
        if self.whole_ms > 0 && now < EXACT && self.due_ms < EXACT - self.whole_ms {
            self.due_ms = (self.due_ms + self.whole_ms).max(now);
            self.next_ms = self.due_ms as f64;
            return true;
        }
        let now_ms = now as f64;
        if now_ms < self.next_ms {
            return false;
        }
        self.next_ms = (self.next_ms + self.interval_ms).max(now_ms);
        self.due_ms = ceil(self.next_ms);
        true
    }
}

/// The smallest whole number at or above `x`, for `x` ≥ 0 (saturating at `u64::MAX`).
fn ceil(x: f64) -> u64 {
    let whole = x as u64;
    if (whole as f64) < x {
        whole.saturating_add(1)
    } else {
        whole
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_reads_as_the_f64_product() {
        for tick in [
            0.001, 0.002, 0.005, 0.0005, 0.0001, 0.003, 0.007, 0.01, 0.0015,
        ] {
            let tick_ms = tick * 1000.0;
            let mut clock = RobotClock::new(tick_ms);
            for _ in 0..200_000 {
                clock.tick();
                let want = (clock.ticks as f64 * tick_ms) as u64;
                assert_eq!(clock.ms(), want, "tick {tick}, {} ticks", clock.ticks);
            }
            // Far on, where the product in f64 is no longer exact.
            for ticks in [(1u64 << 53) - 3, 1 << 53, (1 << 53) + 1, (1 << 60) + 12_345] {
                clock.ticks = ticks;
                let want = (ticks as f64 * tick_ms) as u64;
                assert_eq!(clock.ms(), want, "tick {tick}, {ticks} ticks");
            }
        }
    }

    /// The schedule as `Firmware::poll` computed it before, in `f64` at every poll.
    struct PlainSchedule {
        hz: u16,
        next_ms: f64,
    }

    impl PlainSchedule {
        fn poll(&mut self, now: u64) -> bool {
            let interval = 1000.0 / f64::from(self.hz.clamp(1, 200));
            if (now as f64) >= self.next_ms {
                self.next_ms = (self.next_ms + interval).max(now as f64);
                return true;
            }
            false
        }
    }

    #[test]
    fn the_schedule_decides_as_the_f64_comparison() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut random = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut frames = 0;
        for hz in [1, 3, 7, 11, 30, 50, 60, 99, 150, 199, 200, 0, 1000] {
            let mut schedule = TelemetrySchedule::new(hz);
            let mut plain = PlainSchedule { hz, next_ms: 0.0 };
            let mut now = random() % 5;
            for _ in 0..100_000 {
                let due = schedule.poll(now);
                assert_eq!(due, plain.poll(now), "{hz} Hz at {now} ms");
                assert_eq!(schedule.next_ms.to_bits(), plain.next_ms.to_bits());
                frames += usize::from(due);
                // Mostly every millisecond, sometimes the same one again or a late poll.
                now += match random() % 10 {
                    0 => 0,
                    1 => random() % 50,
                    _ => 1,
                };
            }
            for now in [(1 << 53) - 1, 1 << 53, (1 << 53) + 7, u64::MAX - 1] {
                assert_eq!(schedule.poll(now), plain.poll(now), "{hz} Hz at {now} ms");
                assert_eq!(schedule.next_ms.to_bits(), plain.next_ms.to_bits());
            }
        }
        assert!(frames > 100_000, "{frames} frames");
    }
}
