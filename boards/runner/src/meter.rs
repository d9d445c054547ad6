//! On-target measurements (feature `measure`): the cost of every tick by kind, of every
//! control period (the ticks' and the main loop's work in it) and of every main-loop pass,
//! counted on a board clock ([`install`]), and reported with the costliest period's ticks
//! and passes and the stack's high-water mark through the board's report sink when a run
//! ends, then counted afresh.
//!
//! The board's clock decides the unit: in QEMU with `-icount shift=0` a 1 GHz timer of
//! virtual time counts instructions; on a real STM32F4, the DWT cycle counter counts cycles.
//! The counting itself costs a few instructions per call (two reads of the clock).

use core::cell::{Cell, RefCell};
use core::fmt::Write;

use critical_section::Mutex;
use waylink_firmware::{Direction, Steppers, Wheel};

/// What a board gives the meter: its clock and where reports go.
#[derive(Clone, Copy)]
pub struct Probe {
    /// A free-running counter (instructions or cycles), wrapping at 2³².
    pub now: fn() -> u32,
    /// Writes report text (a second UART, semihosting).
    pub write: fn(&str),
}

/// Count, total, minimum and maximum of one kind of cost.
#[derive(Clone, Copy)]
struct Stat {
    count: u32,
    total: u64,
    min: u32,
    max: u32,
}

impl Default for Stat {
    fn default() -> Self {
        Self {
            count: 0,
            total: 0,
            min: u32::MAX,
            max: 0,
        }
    }
}

impl Stat {
    fn add(&mut self, cost: u32) {
        self.count += 1;
        self.total += u64::from(cost);
        self.min = self.min.min(cost);
        self.max = self.max.max(cost);
    }
}

/// The kinds of tick, by what the firmware did in it.
#[derive(Clone, Copy)]
enum TickKind {
    /// No mission running: the clock only.
    Idle,
    /// A period's first tick: the control law, and its steps.
    Control,
    /// A tick in mid-period with a step of at least one wheel.
    Stepping,
    /// A tick in mid-period with no step.
    Plain,
    /// A period's last tick: its steps, the metrics sample and the stall check.
    Metrics,
}

const KINDS: [(TickKind, &str); 5] = [
    (TickKind::Idle, "tick.idle"),
    (TickKind::Control, "tick.control"),
    (TickKind::Stepping, "tick.stepping"),
    (TickKind::Plain, "tick.plain"),
    (TickKind::Metrics, "tick.metrics"),
];

/// The costs of one period's ticks and main-loop passes, in order (the first 32).
#[derive(Clone, Copy, Default)]
struct PeriodParts {
    /// Each cost, and whether it was a tick (else a pass).
    parts: [(bool, u32); 32],
    len: usize,
}

impl PeriodParts {
    fn push(&mut self, tick: bool, cost: u32) {
        if let Some(part) = self.parts.get_mut(self.len) {
            *part = (tick, cost);
            self.len += 1;
        }
    }
}

#[derive(Default)]
struct Meter {
    ticks: [Stat; 5],
    /// From one tick's start to the next: the clock's count per millisecond, its calibration.
    intervals: Stat,
    /// The previous tick's start.
    last_tick: Option<u32>,
    periods: Stat,
    passes: Stat,
    /// The running tick's index in its control period, `None` while no mission runs.
    phase: Option<u32>,
    /// The work counted so far in the current period.
    period_cost: u32,
    /// The current period's parts, and those of the costliest period so far.
    current: PeriodParts,
    worst: PeriodParts,
    /// A run ended: the main loop writes the report.
    report_due: bool,
}

static PROBE: Mutex<Cell<Option<Probe>>> = Mutex::new(Cell::new(None));
static METER: Mutex<RefCell<Option<Meter>>> = Mutex::new(RefCell::new(None));

/// Starts measuring with the board's probe.
pub fn install(probe: Probe) {
    critical_section::with(|cs| {
        PROBE.borrow(cs).set(Some(probe));
        METER.borrow(cs).replace(Some(Meter::default()));
    });
}

fn probe() -> Option<Probe> {
    critical_section::with(|cs| PROBE.borrow(cs).get())
}

/// The clock now, 0 without a probe.
pub fn start() -> u32 {
    probe().map_or(0, |probe| (probe.now)())
}

fn elapsed(started: u32) -> u32 {
    start().wrapping_sub(started)
}

/// A tick begun at `started` ended: `running` if a mission ran when it began, `stepped` if a
/// wheel stepped in it, `ticks_per_period` the control period in ticks.
pub fn ticked(started: u32, running: bool, stepped: bool, ticks_per_period: u32) {
    let cost = elapsed(started);
    critical_section::with(|cs| {
        let mut meter = METER.borrow_ref_mut(cs);
        let Some(meter) = meter.as_mut() else { return };
        if let Some(last) = meter.last_tick.replace(started) {
            meter.intervals.add(started.wrapping_sub(last));
        }
        if !running {
            meter.report_due |= meter.phase.take().is_some();
            meter.ticks[TickKind::Idle as usize].add(cost);
            return;
        }
        let phase = meter
            .phase
            .map_or(0, |phase| (phase + 1) % ticks_per_period);
        if phase == 0 {
            if meter.phase.is_some() {
                let period = meter.period_cost;
                if period > meter.periods.max {
                    meter.worst = meter.current;
                }
                meter.periods.add(period);
            }
            meter.period_cost = 0;
            meter.current = PeriodParts::default();
        }
        meter.phase = Some(phase);
        meter.period_cost += cost;
        meter.current.push(true, cost);
        let kind = match phase {
            0 => TickKind::Control,
            p if p + 1 == ticks_per_period => TickKind::Metrics,
            _ if stepped => TickKind::Stepping,
            _ => TickKind::Plain,
        };
        meter.ticks[kind as usize].add(cost);
    });
}

/// A main-loop pass begun at `started` ended (counted while a mission runs); writes the
/// report if a run has ended.
pub fn passed(started: u32) {
    let cost = elapsed(started);
    let report = critical_section::with(|cs| {
        let mut meter = METER.borrow_ref_mut(cs);
        let meter = meter.as_mut()?;
        if meter.phase.is_some() {
            meter.passes.add(cost);
            meter.period_cost += cost;
            meter.current.push(false, cost);
        }
        meter.report_due.then(|| {
            let last_tick = meter.last_tick;
            let report = core::mem::take(meter);
            meter.last_tick = last_tick;
            report
        })
    });
    if let (Some(report), Some(probe)) = (report, probe()) {
        write_report(&report, probe.write);
    }
}

/// One line per figure: `measure NAME count=… min=… mean=… max=…`, then the costliest
/// period's ticks and passes in order (`measure worst_period tick=… pass=… …`), then the
/// stack's high-water mark in bytes.
fn write_report(meter: &Meter, write: fn(&str)) {
    let mut out = Sink(write);
    let stats = KINDS
        .iter()
        .map(|(kind, name)| (*name, meter.ticks[*kind as usize]))
        .chain([
            ("period", meter.periods),
            ("pass", meter.passes),
            ("tick_interval", meter.intervals),
        ]);
    for (name, stat) in stats {
        let mean = stat.total.checked_div(u64::from(stat.count)).unwrap_or(0);
        let min = if stat.count == 0 { 0 } else { stat.min };
        let _ = writeln!(
            out,
            "measure {name} count={} min={min} mean={mean} max={}",
            stat.count, stat.max
        );
    }
    let _ = write!(out, "measure worst_period");
    for &(tick, cost) in &meter.worst.parts[..meter.worst.len] {
        let _ = write!(out, " {}={cost}", if tick { "tick" } else { "pass" });
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "measure stack high_water={}",
        crate::stack::high_water()
    );
}

struct Sink(fn(&str));

impl Write for Sink {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        (self.0)(s);
        Ok(())
    }
}

/// A board's steppers, noting whether a wheel stepped.
pub struct CountingSteppers<'a, S> {
    inner: &'a mut S,
    stepped: bool,
}

impl<'a, S: Steppers> CountingSteppers<'a, S> {
    /// Wraps `inner`.
    pub fn new(inner: &'a mut S) -> Self {
        Self {
            inner,
            stepped: false,
        }
    }

    /// Whether a wheel stepped.
    pub fn stepped(&self) -> bool {
        self.stepped
    }
}

impl<S: Steppers> Steppers for CountingSteppers<'_, S> {
    fn step(&mut self, wheel: Wheel, direction: Direction) {
        self.stepped = true;
        self.inner.step(wheel, direction);
    }
}
