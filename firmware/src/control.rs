//! The control loop of docs/CONTROL.md, equation by equation: pure, deterministic, no IO, no
//! clock and no allocation. Beyond `core` arithmetic only `sqrt`, `sin`/`cos` and `atan2`
//! are used, from `libm`, so the host and a microcontroller compute the same bits.
//!
//! At the first tick of every control period ([`Drive::begin_period`]): waypoint selector
//! (eq 8), pose error (eqs 5–6), Kanayama law (eq 7), user limits (eqs 9–16), motor limit
//! (eqs 17–24), wheel increments (eqs 4, 26), pipelined by the command delay. At every tick
//! ([`Drive::tick`]): stepper accumulators (eqs 27–30) and dead reckoning (eqs 3, 31).
//! A board runs them as such, one tick at a time, to emit each step's pulse.
//! [`Drive::run_period`] runs a whole period at once for the simulator, in work per step
//! rather than per tick ([`Drive::run_period_stepped`]), with the same results bit for bit.

use core::f64::consts::PI;

use crate::metrics::Segment;
use crate::params::{IncrementMode, MAX_COMMAND_DELAY, RobotParams};

/// A point of the path, mm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Point {
    /// X, mm.
    pub x: f64,
    /// Y, mm.
    pub y: f64,
}

/// Pose of the axle midpoint (eq 1): mm, mm, rad.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// X, mm.
    pub x: f64,
    /// Y, mm.
    pub y: f64,
    /// Heading, rad, counter-clockwise from +x.
    pub theta: f64,
}

/// A waypoint list the controller reads: the simulator's `f64` points or the `f32` points of
/// the mission the robot received, widened exactly.
pub trait Waypoints {
    /// Number of waypoints.
    fn count(&self) -> usize;
    /// Waypoint `index`, if there is one.
    fn waypoint(&self, index: usize) -> Option<Point>;
    /// The segments from each waypoint to the next, `count() − 1` of them, if the list keeps
    /// them ready (the simulator's does, for the metrics of every period); `None` by default,
    /// and the metrics compute each from its two waypoints.
    #[inline]
    fn kept_segments(&self) -> Option<&[Segment]> {
        None
    }
}

impl Waypoints for [Point] {
    fn count(&self) -> usize {
        self.len()
    }

    fn waypoint(&self, index: usize) -> Option<Point> {
        self.get(index).copied()
    }
}

impl<const N: usize> Waypoints for [Point; N] {
    fn count(&self) -> usize {
        N
    }

    fn waypoint(&self, index: usize) -> Option<Point> {
        self.get(index).copied()
    }
}

impl Waypoints for [waylink_protocol::Point] {
    fn count(&self) -> usize {
        self.len()
    }

    fn waypoint(&self, index: usize) -> Option<Point> {
        self.get(index).map(|p| Point {
            x: f64::from(p.x),
            y: f64::from(p.y),
        })
    }
}

/// `(sin θ, cos θ)`.
#[inline]
pub fn sin_cos(theta: f64) -> (f64, f64) {
    libm::sincos(theta)
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_angle(angle: f64) -> f64 {
    // Already in range: `%` would return the angle unchanged (|angle| < 2π) and neither
    // correction applies, so this is the same result without the remainder's cost.
    if angle > -PI && angle <= PI {
        return angle;
    }
    let mut a = angle % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// Eq 8: advances `target` past every waypoint within `d_t` of `pose`. Returns the new target;
/// a value of `path.count()` means the last waypoint was reached (mission complete).
pub fn select_target<W: Waypoints + ?Sized>(
    pose: &Pose,
    path: &W,
    target: usize,
    d_t: f64,
) -> usize {
    select(pose, path, target, d_t * d_t).0
}

/// [`select_target`] with d_T² given, returning the offset to the new target too (`None`
/// once the last waypoint is reached), which the pose error reuses.
#[inline]
fn select<W: Waypoints + ?Sized>(
    pose: &Pose,
    path: &W,
    mut target: usize,
    d_t_squared: f64,
) -> (usize, Option<Offset>) {
    while let Some(p) = path.waypoint(target) {
        let offset = Offset::between(pose, p);
        if offset.squared > d_t_squared {
            return (target, Some(offset));
        }
        target += 1;
    }
    (target, None)
}

/// The offset from the robot to a target, mm, and its square, mm².
#[derive(Debug, Clone, Copy)]
struct Offset {
    dx: f64,
    dy: f64,
    squared: f64,
}

impl Offset {
    #[inline]
    fn between(pose: &Pose, target: Point) -> Self {
        let (dx, dy) = (target.x - pose.x, target.y - pose.y);
        Self {
            dx,
            dy,
            squared: dx * dx + dy * dy,
        }
    }
}

/// Tracking error in the robot frame (eqs 5–6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    /// Longitudinal error x_e, mm.
    pub x: f64,
    /// Lateral error y_e, mm.
    pub y: f64,
    /// Distance to the target, mm.
    pub distance: f64,
}

impl PoseError {
    /// Heading error θ_e = atan2(Δy, Δx) − θ wrapped to (−π, π]; equal to atan2(y_e, x_e),
    /// since (x_e, y_e) is the error vector rotated by −θ.
    #[inline]
    pub fn theta(&self) -> f64 {
        libm::atan2(self.y, self.x)
    }

    /// (cos θ_e, sin θ_e) = (x_e, y_e) / distance, exactly, without trigonometry (1, 0 at
    /// zero distance).
    #[inline]
    pub fn cos_sin_theta(&self) -> (f64, f64) {
        if self.distance > 0.0 {
            (self.x / self.distance, self.y / self.distance)
        } else {
            (1.0, 0.0)
        }
    }
}

/// Eqs 5–6, with `cos θ` and `sin θ` of the pose given (the caller keeps them cached).
#[inline]
pub fn pose_error(pose: &Pose, cos_theta: f64, sin_theta: f64, target: Point) -> PoseError {
    error_at(cos_theta, sin_theta, Offset::between(pose, target))
}

/// Eqs 5–6 for the offset to the target.
#[inline]
fn error_at(cos_theta: f64, sin_theta: f64, offset: Offset) -> PoseError {
    let Offset { dx, dy, squared } = offset;
    PoseError {
        x: cos_theta * dx + sin_theta * dy,
        y: -sin_theta * dx + cos_theta * dy,
        distance: libm::sqrt(squared),
    }
}

/// The parameters as steps 1–6 of a period use them, with the products of parameters they
/// need computed once: the same bits as computing each product every period, without its
/// cost (a software `f64` multiplication is about 90 instructions on a Cortex-M4F).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Law {
    /// The parameters.
    pub params: RobotParams,
    /// d_T², mm² (eq 8).
    d_t_squared: f64,
    /// k2·v_r and k3·v_r (eq 7).
    k2_v_r: f64,
    k3_v_r: f64,
    /// w_T/2, mm: (w_T/2)·ω is w_T·ω/2 bit for bit (halving is exact).
    half_track_width: f64,
    /// The motor-limited rim speed a, mm/s (eq 17).
    motor_speed_limit: f64,
    /// T_lag, s.
    period: f64,
}

impl Law {
    /// The law of `params`.
    pub fn new(params: RobotParams) -> Self {
        Self {
            params,
            d_t_squared: params.d_t * params.d_t,
            k2_v_r: params.k2 * params.v_r,
            k3_v_r: params.k3 * params.v_r,
            half_track_width: params.track_width / 2.0,
            motor_speed_limit: params.motor_speed_limit(),
            period: params.period(),
        }
    }
}

/// Eq 7, the Kanayama tracking law, errors in mm: returns (v_c, ω_c).
#[inline]
pub fn kanayama(error: &PoseError, law: &Law) -> (f64, f64) {
    let p = &law.params;
    let (cos_e, sin_e) = error.cos_sin_theta();
    let v = p.v_r * cos_e + p.k1 * error.x;
    let omega = p.omega_r + law.k2_v_r * error.y + law.k3_v_r * sin_e;
    (v, omega)
}

/// Eqs 9–16, the user limits: clamps of v and of |ω| keeping ω's sign.
#[inline]
pub fn user_limits(v: f64, omega: f64, p: &RobotParams) -> (f64, f64) {
    let v = v.clamp(p.v_min, p.v_max);
    let omega = if omega == 0.0 {
        0.0
    } else {
        // signum(ω)·x is x with ω's sign, exactly: copysign, without the multiplication.
        omega.abs().clamp(p.omega_min, p.omega_max).copysign(omega)
    };
    (v, omega)
}

/// Eqs 17–24, the motor limit: if v + |w_T ω / 2| exceeds a, scales both by a/S, which keeps
/// the curvature (eq 23 with "− v_im").
#[inline]
pub fn motor_limit(v: f64, omega: f64, law: &Law) -> (f64, f64) {
    let a = law.motor_speed_limit;
    let s = v + (law.half_track_width * omega).abs();
    if s > a {
        scale_to_limit(v, omega, a, s)
    } else {
        (v, omega)
    }
}

/// The scaling of [`motor_limit`], apart: the limit is rarely reached (never with the
/// paper's limits), and out of line the divisions stay off the path of every other period.
#[cold]
#[inline(never)]
fn scale_to_limit(v: f64, omega: f64, a: f64, s: f64) -> (f64, f64) {
    (v * a / s, omega * a / s)
}

/// Eq 4: body velocities to wheel angular velocities (ω1 right, ω2 left), rad/s, each wheel
/// with its effective diameter.
#[inline]
pub fn wheel_speeds(v: f64, omega: f64, p: &RobotParams) -> (f64, f64) {
    let w1 = (2.0 * v + p.track_width * omega) / p.right_wheel_diameter;
    let w2 = (2.0 * v - p.track_width * omega) / p.left_wheel_diameter;
    (w1, w2)
}

/// Eq 3: wheel angular velocities to body velocities (v, ω), each wheel with its effective
/// diameter.
pub fn body_velocity(w1: f64, w2: f64, p: &RobotParams) -> (f64, f64) {
    let (rim1, rim2) = (p.right_wheel_diameter * w1, p.left_wheel_diameter * w2);
    let v = (rim1 + rim2) / 4.0;
    let omega = (rim1 - rim2) / (2.0 * p.track_width);
    (v, omega)
}

/// Eqs 28–29, both ways: a wheel steps forward when its accumulator reaches β, backward when
/// it reaches −β, at most once per tick. Returns the step (−1, 0, +1).
///
/// One comparison decides most ticks (no step): |θ_j| ≥ β, with β > 0, is θ_j ≥ β or
/// θ_j ≤ −β, and then the sign tells which (a comparison costs about 40 instructions in
/// software `f64`, the absolute value and the sign a bit each).
#[inline]
pub fn stepper_tick(accumulator: &mut f64, beta: f64) -> i32 {
    if accumulator.abs() >= beta {
        if accumulator.is_sign_positive() {
            *accumulator -= beta;
            1
        } else {
            *accumulator += beta;
            -1
        }
    } else {
        0
    }
}

/// The command of one control period: body velocities after the limits and the wheel-angle
/// increments for the period (eq 26).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelCommand {
    /// Commanded linear velocity, mm/s.
    pub v: f64,
    /// Commanded angular velocity, rad/s.
    pub omega: f64,
    /// Right-wheel increment Δθ1 = ω1·T_lag, rad.
    pub dtheta_right: f64,
    /// Left-wheel increment Δθ2 = ω2·T_lag, rad.
    pub dtheta_left: f64,
}

/// Steps 2–6 of a control period for a given target: eqs 5–7, 9–24, 4 and 26. Returns the
/// command and the tracking error it answers.
#[inline]
pub fn command_for(
    pose: &Pose,
    cos_theta: f64,
    sin_theta: f64,
    target: Point,
    law: &Law,
) -> (WheelCommand, PoseError) {
    command_at(cos_theta, sin_theta, Offset::between(pose, target), law)
}

/// [`command_for`] for the offset to the target.
#[inline(always)]
fn command_at(
    cos_theta: f64,
    sin_theta: f64,
    offset: Offset,
    law: &Law,
) -> (WheelCommand, PoseError) {
    let p = &law.params;
    let error = error_at(cos_theta, sin_theta, offset);
    let (v, omega) = kanayama(&error, law);
    let (v, omega) = user_limits(v, omega, p);
    let (v, omega) = motor_limit(v, omega, law);
    let (w1, w2) = wheel_speeds(v, omega, p);
    let period = law.period;
    let command = WheelCommand {
        v,
        omega,
        dtheta_right: w1 * period,
        dtheta_left: w2 * period,
    };
    (command, error)
}

/// What one control period did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodReport {
    /// Pose sampled at the start of the period (the controller's input).
    pub pose: Pose,
    /// Target index after this period's selector update (`path.count()` once complete).
    pub target: usize,
    /// Target index before the update: waypoints `previous_target..target` were reached.
    pub previous_target: usize,
    /// The command computed this period (output of the motor limit), or zero once complete.
    pub command: WheelCommand,
    /// The tracking error toward the target (eqs 5–6) the command answers, from the pose at
    /// the period's start; `None` once complete.
    pub error: Option<PoseError>,
    /// The command driving the motors this period: the one computed `command_delay` periods
    /// earlier (zero once complete).
    pub applied: WheelCommand,
    /// Steps taken this period, right and left (those of the ticks run so far).
    pub steps: [i32; 2],
    /// True if the last waypoint was reached this period; the robot has stopped.
    pub completed: bool,
}

/// The drive: controller, command pipeline, stepper accumulators and dead-reckoned pose.
#[derive(Debug, Clone)]
pub struct Drive {
    law: Law,
    beta: f64,
    odometry: Odometry,
    target: usize,
    accumulators: [f64; 2],
    per_tick: [f64; 2],
    pipeline: [WheelCommand; MAX_COMMAND_DELAY as usize + 1],
    pipeline_head: usize,
    steps: [i64; 2],
}

impl Drive {
    /// A drive at `pose` (its heading wrapped to (−π, π]) with the first target P_w1.
    pub fn new(params: RobotParams, pose: Pose) -> Self {
        Self {
            law: Law::new(params),
            beta: params.step_angle(),
            odometry: Odometry::new(&params, wrapped(pose)),
            target: 1,
            accumulators: [0.0; 2],
            per_tick: [0.0; 2],
            pipeline: [WheelCommand::default(); MAX_COMMAND_DELAY as usize + 1],
            pipeline_head: 0,
            steps: [0; 2],
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> &RobotParams {
        &self.law.params
    }

    /// Replaces the parameters (between missions); pending motion is discarded.
    pub fn set_params(&mut self, params: RobotParams) {
        let (pose, steps, target) = (self.pose(), self.steps, self.target);
        *self = Self::new(params, pose);
        self.steps = steps;
        self.target = target;
    }

    /// The dead-reckoned pose.
    pub fn pose(&self) -> Pose {
        self.odometry.pose()
    }

    /// Overwrites the dead-reckoned pose (its heading wrapped to (−π, π]).
    pub fn set_pose(&mut self, pose: Pose) {
        self.odometry.set_pose(wrapped(pose));
    }

    /// The current target index.
    pub fn target(&self) -> usize {
        self.target
    }

    /// Cumulative steps since creation, right and left.
    pub fn steps(&self) -> [i64; 2] {
        self.steps
    }

    /// Starts over at the first target P_w1, with the heading's sine and cosine computed
    /// afresh from it (they are carried by rotation from turn to turn, see [`Odometry`]), so a
    /// run from a pose drives the same whatever the runs before it turned.
    pub fn restart(&mut self) {
        self.target = 1;
        self.set_pose(self.pose());
        self.halt();
    }

    /// Discards pending motion: accumulators and the command pipeline (the robot stands still).
    pub fn halt(&mut self) {
        self.accumulators = [0.0; 2];
        self.per_tick = [0.0; 2];
        self.pipeline = [WheelCommand::default(); MAX_COMMAND_DELAY as usize + 1];
    }

    /// The controller's part of a control period along `path` (P_w0 is the start, the first
    /// target P_w1), run at its first tick: eqs 8, 5–7, 9–24, 4 and 26, and the command delay.
    /// The period's [`tick`](Self::tick)s follow; none do once the report says `completed`.
    #[inline(always)]
    pub fn begin_period<W: Waypoints + ?Sized>(&mut self, path: &W) -> PeriodReport {
        let pose = self.pose();
        let previous_target = self.target;
        let (target, offset) = select(&pose, path, self.target, self.law.d_t_squared);
        self.target = target;
        let Some(offset) = offset else {
            self.halt();
            return PeriodReport {
                pose,
                target: self.target,
                previous_target,
                command: WheelCommand::default(),
                error: None,
                applied: WheelCommand::default(),
                steps: [0; 2],
                completed: true,
            };
        };
        let (sin_theta, cos_theta) = self.odometry.sin_cos;
        let (command, error) = command_at(cos_theta, sin_theta, offset, &self.law);
        let params = &self.law.params;
        let slots = params.command_delay as usize + 1;
        self.pipeline[self.pipeline_head] = command;
        // The next slot of the ring, without a division: pipeline_head < slots.
        let next = if self.pipeline_head + 1 == slots {
            0
        } else {
            self.pipeline_head + 1
        };
        let applied = self.pipeline[next];
        self.pipeline_head = next;
        match params.increment {
            IncrementMode::PerPeriod => {
                self.accumulators[0] += applied.dtheta_right;
                self.accumulators[1] += applied.dtheta_left;
                self.per_tick = [0.0; 2];
            }
            IncrementMode::PerTick => {
                let n = f64::from(params.ticks_per_period);
                self.per_tick = [applied.dtheta_right / n, applied.dtheta_left / n];
            }
        }
        PeriodReport {
            pose,
            target: self.target,
            previous_target,
            command,
            error: Some(error),
            applied,
            steps: [0; 2],
            completed: false,
        }
    }

    /// One stepper tick of the period begun last: eqs 27–31. Returns the steps taken, right
    /// and left (−1, 0 or +1 each). With [`IncrementMode::PerPeriod`] the per-tick increment
    /// is +0.0 and is not added: adding it would leave every accumulator as it is (they are
    /// never −0.0, see [`run_period_stepped`](Self::run_period_stepped)).
    #[inline]
    pub fn tick(&mut self) -> [i32; 2] {
        if self.law.params.increment == IncrementMode::PerTick {
            self.accumulators[0] += self.per_tick[0];
            self.accumulators[1] += self.per_tick[1];
        }
        let steps = self.stepper_ticks();
        if steps != [0, 0] {
            self.take_steps(steps);
        }
        steps
    }

    /// Eqs 28–29 for both wheels.
    #[inline]
    fn stepper_ticks(&mut self) -> [i32; 2] {
        [
            stepper_tick(&mut self.accumulators[0], self.beta),
            stepper_tick(&mut self.accumulators[1], self.beta),
        ]
    }

    /// The rest of a tick with a step: the step counts and the dead reckoning.
    #[inline]
    fn take_steps(&mut self, [right, left]: [i32; 2]) {
        self.steps[0] += i64::from(right);
        self.steps[1] += i64::from(left);
        self.odometry.step(right, left);
    }

    /// Runs one whole control period along `path`: [`begin_period`](Self::begin_period) and
    /// its ticks, in work per step ([`run_period_stepped`](Self::run_period_stepped)).
    pub fn run_period<W: Waypoints + ?Sized>(&mut self, path: &W) -> PeriodReport {
        self.run_period_stepped(path, |_, _| {})
    }

    /// Runs one whole control period along `path` tick by tick, as a board runs it
    /// ([`begin_period`](Self::begin_period), then [`tick`](Self::tick) after tick), calling
    /// `on_tick(right, left)` with every tick's steps (for a true-pose model beside the
    /// dead-reckoned one).
    pub fn run_period_observed<W: Waypoints + ?Sized>(
        &mut self,
        path: &W,
        mut on_tick: impl FnMut(i32, i32),
    ) -> PeriodReport {
        let mut report = self.begin_period(path);
        if report.completed {
            return report;
        }
        for _ in 0..self.law.params.ticks_per_period {
            let [right, left] = self.tick();
            report.steps[0] += right;
            report.steps[1] += left;
            on_tick(right, left);
        }
        report
    }

    /// The period of [`run_period_observed`](Self::run_period_observed), bit for bit, in work
    /// per step instead of per tick: `on_step(right, left)` is called for the ticks with a
    /// step only, in order (a tick without one changes nothing but the accumulators).
    ///
    /// With [`IncrementMode::PerPeriod`] a wheel's accumulator changes only when the wheel
    /// steps (the per-tick increment is +0.0, and adding +0.0 leaves every accumulator value
    /// as it is: they are never −0.0), so the first tick at which neither wheel steps is
    /// followed by no step until the next period, and the ticks from there are skipped. With
    /// [`IncrementMode::PerTick`] the accumulators are summed tick by tick exactly as
    /// [`tick`](Self::tick) sums them, and only a tick at which one reaches ±β does the rest
    /// of a tick's work.
    pub fn run_period_stepped<W: Waypoints + ?Sized>(
        &mut self,
        path: &W,
        mut on_step: impl FnMut(i32, i32),
    ) -> PeriodReport {
        let mut report = self.begin_period(path);
        if report.completed {
            return report;
        }
        let per_period = self.law.params.increment == IncrementMode::PerPeriod;
        for _ in 0..self.law.params.ticks_per_period {
            if !per_period {
                self.accumulators[0] += self.per_tick[0];
                self.accumulators[1] += self.per_tick[1];
            }
            let steps = self.stepper_ticks();
            if steps == [0, 0] {
                if per_period {
                    break;
                }
                continue;
            }
            self.take_steps(steps);
            report.steps[0] += steps[0];
            report.steps[1] += steps[1];
            on_step(steps[0], steps[1]);
        }
        report
    }
}

/// The pose with its heading wrapped to (−π, π].
fn wrapped(pose: Pose) -> Pose {
    Pose {
        theta: wrap_angle(pose.theta),
        ..pose
    }
}

/// What one tick's steps move the axle midpoint (eqs 3 and 31), for one pair of steps.
#[derive(Debug, Clone, Copy, Default)]
struct StepMotion {
    /// v·Δt, mm.
    advance: f64,
    /// ω·Δt, rad.
    turn: f64,
    /// sin and cos of `turn`, which rotate the heading's sine and cosine by it.
    sin_turn: f64,
    cos_turn: f64,
}

/// The dead reckoning's geometry: the motion of each of the nine pairs of steps a tick can
/// take (−1, 0 or +1 a wheel), computed once.
#[derive(Debug, Clone, Copy)]
struct WheelSteps {
    /// Indexed by `(right + 1) · 3 + (left + 1)`.
    motions: [StepMotion; 9],
}

impl WheelSteps {
    /// v·Δt = (s_1·n_1 + s_2·n_2)/2, ω·Δt = (s_1·n_1 − s_2·n_2)/w_T with s_j a wheel's rim
    /// travel per step, for steps n_1, n_2 (right, left); for equal wheels step/2·(n_1+n_2)
    /// and step·(n_1−n_2)/w_T bit for bit, since every product is ±s or 0 and the sums exact.
    fn new(params: &RobotParams) -> Self {
        let [right, left] = params.wheel_steps();
        let half = [right / 2.0, left / 2.0];
        let turn = [right / params.track_width, left / params.track_width];
        Self {
            motions: core::array::from_fn(|index| {
                let right = f64::from(index as i32 / 3 - 1);
                let left = f64::from(index as i32 % 3 - 1);
                let turn = turn[0] * right - turn[1] * left;
                let (sin_turn, cos_turn) = sin_cos(turn);
                StepMotion {
                    advance: half[0] * right + half[1] * left,
                    turn,
                    sin_turn,
                    cos_turn,
                }
            }),
        }
    }

    /// The motion of one tick's steps, −1, 0 or +1 each.
    #[inline]
    fn motion(&self, right: i32, left: i32) -> &StepMotion {
        &self.motions[((right + 1) * 3 + left + 1) as usize]
    }
}

/// Dead reckoning from steps (eqs 3, 31): the drive's own pose, and one kept beside it such
/// as the true pose of a slipping robot.
///
/// The Euler step of eq 31 needs cos θ and sin θ of the heading at every tick with a step.
/// They are kept with the pose and, when a tick turns the robot by ω·Δt, rotated by that
/// angle, whose sine and cosine are computed once with the geometry, for each of the nine
/// pairs of steps a tick can take: four multiplications and two additions instead of a
/// `sincos` (in software `f64` on a Cortex-M4F, about 600 instructions against 4 800). The
/// rotated pair follows θ to within rounding (a test finds 1.2·10⁻¹² after 355 000 turns);
/// [`set_pose`](Self::set_pose) computes it afresh from θ.
#[derive(Debug, Clone, Copy)]
pub struct Odometry {
    pose: Pose,
    wheels: WheelSteps,
    /// (sin θ, cos θ), carried by rotation from the last [`set_pose`](Self::set_pose).
    sin_cos: (f64, f64),
}

impl Odometry {
    /// Odometry at `pose` for the geometry in `params`.
    pub fn new(params: &RobotParams, pose: Pose) -> Self {
        Self {
            pose,
            wheels: WheelSteps::new(params),
            sin_cos: sin_cos(pose.theta),
        }
    }

    /// The integrated pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Overwrites the pose; the heading's sine and cosine are computed from it.
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
        self.sin_cos = sin_cos(pose.theta);
    }

    /// One tick with the given wheel steps (−1, 0 or +1 each): the position advanced along
    /// the heading at the tick's start, then the heading turned.
    #[inline]
    pub fn step(&mut self, right: i32, left: i32) {
        if right == 0 && left == 0 {
            return;
        }
        let motion = self.wheels.motion(right, left);
        let (sin, cos) = self.sin_cos;
        self.pose.x += motion.advance * cos;
        self.pose.y += motion.advance * sin;
        if motion.turn != 0.0 {
            self.pose.theta = wrap_angle(self.pose.theta + motion.turn);
            self.sin_cos = (
                sin * motion.cos_turn + cos * motion.sin_turn,
                cos * motion.cos_turn - sin * motion.sin_turn,
            );
        }
    }
}

/// Progress toward the target that counts, mm: less is noise (a step is 0.13 mm).
pub const STALL_PROGRESS_MM: f64 = 1.0;
/// Turning toward the target that counts as progress, rad (a pivot keeps the distance).
pub const STALL_PROGRESS_RAD: f64 = 0.01;

/// A stall: no progress toward a target for the detector's timeout.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stall {
    /// Index of the target.
    pub target: usize,
    /// Distance to it, mm.
    pub distance: f64,
    /// Time without progress, ms.
    pub stalled_ms: u64,
}

/// Watches the distance and the heading error to the target: a stall is neither
/// [`STALL_PROGRESS_MM`] closer nor [`STALL_PROGRESS_RAD`] better aimed within `timeout_ms`.
/// A new target counts as progress.
///
/// This catches the law's singular case (docs/CONTROL.md, "Stalls"): a target exactly behind
/// the robot gives ω = 0 and, with v_min = 0, v = 0, so the robot stands still for ever.
///
/// "Better aimed" compares |θ_e| = |atan2(y_e, x_e)| with the best so far, less 0.01 rad, as
/// computed. Its decisions are made with a few products of the two errors' vectors wherever
/// they are sure (everywhere but within about 10⁻⁹ rad of a bound), and with the arctangents
/// only there: the same decisions as comparing the arctangents every time, without their cost
/// (about 3 300 instructions in software `f64` on a Cortex-M4F).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StallDetector {
    timeout_ms: u64,
    target: usize,
    best_distance: f64,
    /// The best aimed error toward this target, `None` before its first observation.
    best: Option<BestAim>,
    since_ms: u64,
}

/// tan [`STALL_PROGRESS_RAD`].
const TAN_STALL_PROGRESS: f64 = 0.010_000_333_346_667_207;

/// A heading error (x_e, |y_e|), whose angle in [0, π] is |θ_e|, and a margin for comparing
/// angles with it, 10⁻⁹ of its length.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Aim {
    x: f64,
    y: f64,
    margin: f64,
}

/// What the vectors tell of an angle against a bound.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Side {
    /// Surely above the bound, as computed.
    Above,
    /// Surely below it.
    Below,
    /// Within about 10⁻⁹ rad of it: the arctangents decide.
    Unsure,
}

impl Aim {
    fn of(error: &PoseError) -> Self {
        Self {
            x: error.x,
            y: error.y.abs(),
            margin: 1e-9 * error.distance,
        }
    }

    /// |θ_e|, as `atan2(y_e, x_e).abs()` computes it (`atan2` is odd in y, bit for bit).
    fn heading(&self) -> f64 {
        libm::atan2(self.y, self.x)
    }

    /// The side of |θ_e| of `error`, computed with `atan2`, against this aim's |θ_e| less
    /// [`STALL_PROGRESS_RAD`], as computed. With δ the angle from this aim `a` to the error's
    /// `e` = (x_e, |y_e|), both in the upper half-plane, `cross + tan(0.01)·dot` is
    /// |a||e|·sin(δ + 0.01 rad)/cos(0.01 rad) up to rounding (a few 10⁻¹⁶ of |a||e|). Beyond
    /// 10⁻⁹ |a||e| either way, δ is beyond −0.01 rad by about 10⁻⁹ rad, far more than the
    /// arctangents' and the subtraction's errors (a few 10⁻¹⁶ rad), provided δ + 0.01 stays
    /// in (−π, π]: so it does when this aim's |θ_e| is at least 0.01 rad (the caller's
    /// [`BestAim::improvable`]), since δ ≥ −π and |θ_e| ≤ π. Closer to the bound, or at zero
    /// length, the answer is [`Side::Unsure`].
    #[inline]
    fn side_of(&self, error: &PoseError) -> Side {
        let (x, y) = (error.x, error.y.abs());
        let cross = self.x * y - self.y * x;
        let dot = self.x * x + self.y * y;
        let sine = cross + TAN_STALL_PROGRESS * dot;
        let margin = self.margin * error.distance;
        if sine > margin {
            Side::Above
        } else if sine < -margin {
            Side::Below
        } else {
            Side::Unsure
        }
    }

    /// The side of this aim's |θ_e| against [`STALL_PROGRESS_RAD`]: `y − tan(0.01)·x` is
    /// |a|·sin(|θ_e| − 0.01 rad)/cos(0.01 rad) up to rounding, positive for |θ_e| in
    /// (0.01, π], negative below; sure beyond 10⁻⁹ |a|, as in [`side_of`](Self::side_of).
    #[inline]
    fn side_of_progress(&self) -> Side {
        let sine = self.y - TAN_STALL_PROGRESS * self.x;
        if sine > self.margin {
            Side::Above
        } else if sine < -self.margin {
            Side::Below
        } else {
            Side::Unsure
        }
    }
}

/// The best aimed error so far.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BestAim {
    aim: Aim,
    /// Its |θ_e| from `atan2`, once computed (only near a bound is it needed).
    heading: Option<f64>,
    /// Whether its |θ_e| is at least [`STALL_PROGRESS_RAD`]: below, the bound it sets is
    /// negative and no error can be better aimed.
    improvable: bool,
}

impl BestAim {
    /// `error` as the best aim, with its |θ_e| if already computed.
    fn of(error: &PoseError, heading: Option<f64>) -> Self {
        let aim = Aim::of(error);
        let mut best = Self {
            aim,
            heading,
            improvable: false,
        };
        best.improvable = match (heading, aim.side_of_progress()) {
            (Some(heading), _) => heading >= STALL_PROGRESS_RAD,
            (None, Side::Above) => true,
            (None, Side::Below) => false,
            (None, Side::Unsure) => best.heading() >= STALL_PROGRESS_RAD,
        };
        best
    }

    /// Its |θ_e|, computed once.
    fn heading(&mut self) -> f64 {
        *self.heading.get_or_insert_with(|| self.aim.heading())
    }

    /// Whether `error` is better aimed by [`STALL_PROGRESS_RAD`] (|θ_e| at most this one's
    /// less that, as computed), and its |θ_e| if that took computing.
    #[inline]
    fn bettered_by(&mut self, error: &PoseError) -> (bool, Option<f64>) {
        if !self.improvable {
            return (false, None);
        }
        match self.aim.side_of(error) {
            Side::Above => (false, None),
            Side::Below => (true, None),
            Side::Unsure => {
                let heading = Aim::of(error).heading();
                (
                    heading <= self.heading() - STALL_PROGRESS_RAD,
                    Some(heading),
                )
            }
        }
    }
}

impl StallDetector {
    /// A detector with `timeout_ms` of patience; 0 never reports a stall.
    pub fn new(timeout_ms: u64) -> Self {
        Self {
            timeout_ms,
            target: usize::MAX,
            best_distance: f64::INFINITY,
            best: None,
            since_ms: 0,
        }
    }

    /// Starts watching afresh (a start or resume): the next observation is progress.
    pub fn reset(&mut self) {
        *self = Self::new(self.timeout_ms);
    }

    /// Observes `error` (eqs 5–6) toward `target` at `now_ms`; the stall, once progress has
    /// been missing for the timeout.
    #[inline]
    pub fn observe(&mut self, now_ms: u64, target: usize, error: &PoseError) -> Option<Stall> {
        if target != self.target {
            self.reset();
            self.target = target;
        }
        let closer = error.distance <= self.best_distance - STALL_PROGRESS_MM;
        if closer {
            self.best_distance = error.distance;
        }
        // The first observation is the best aim so far (the bound was +∞).
        let (aimed, heading) = self
            .best
            .as_mut()
            .map_or((true, None), |best| best.bettered_by(error));
        if aimed {
            self.best = Some(BestAim::of(error, heading));
        }
        if closer || aimed {
            self.since_ms = now_ms;
            return None;
        }
        let stalled_ms = now_ms.saturating_sub(self.since_ms);
        (self.timeout_ms > 0 && stalled_ms >= self.timeout_ms).then_some(Stall {
            target,
            distance: error.distance,
            stalled_ms,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> RobotParams {
        RobotParams::default()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn wrap_angle_maps_to_minus_pi_exclusive_pi_inclusive() {
        assert!(close(wrap_angle(3.0 * PI), PI));
        assert!(close(wrap_angle(-PI), PI));
        assert!(close(wrap_angle(-3.0 * PI / 2.0), PI / 2.0));
        assert!(close(wrap_angle(0.5), 0.5));
        assert!(close(wrap_angle(3.0 * PI / 2.0), -PI / 2.0));
        assert!(close(wrap_angle(7.0), 7.0 - 2.0 * PI));
        assert!(close(wrap_angle(-7.0), 2.0 * PI - 7.0));
    }

    #[test]
    fn an_angle_in_range_is_returned_as_it_is() {
        let mut angle = -PI;
        while angle <= PI {
            let wrapped = wrap_angle(angle);
            if angle == -PI {
                assert_eq!(wrapped, PI);
            } else {
                assert_eq!(wrapped.to_bits(), angle.to_bits(), "{angle}");
                // The remainder the fast path skips would give the same bits.
                assert_eq!((angle % (2.0 * PI)).to_bits(), angle.to_bits());
            }
            angle += 0.001_234_567;
        }
        assert_eq!(wrap_angle(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(wrap_angle(PI), PI);
        // Just past π the remainder and its correction run.
        let above = f64::from_bits(PI.to_bits() + 1);
        assert_eq!(wrap_angle(above), above % (2.0 * PI) - 2.0 * PI);
        assert!(wrap_angle(above) < -PI + 1e-15);
    }

    #[test]
    fn waypoint_lists_of_every_kind_read_the_same() {
        let points = [Point { x: 1.0, y: 2.0 }, Point { x: 3.5, y: -4.0 }];
        let wire = points.map(|p| waylink_protocol::Point {
            x: p.x as f32,
            y: p.y as f32,
        });
        fn reads<W: Waypoints + ?Sized>(list: &W, points: &[Point]) {
            assert_eq!(list.count(), points.len());
            for (index, point) in points.iter().enumerate() {
                assert_eq!(list.waypoint(index), Some(*point));
            }
            assert_eq!(list.waypoint(points.len()), None);
        }
        reads(&points, &points);
        reads(&points[..], &points);
        reads(&wire[..], &points);
    }

    #[test]
    fn a_target_at_the_robot_has_heading_error_zero() {
        let e = pose_error(&Pose::default(), 1.0, 0.0, Point { x: 0.0, y: 0.0 });
        assert_eq!(e.cos_sin_theta(), (1.0, 0.0));
    }

    #[test]
    fn the_drive_keeps_its_heading_wrapped() {
        let turned = Pose {
            x: 1.0,
            y: 2.0,
            theta: 3.0 * PI / 2.0,
        };
        let mut drive = Drive::new(p(), turned);
        assert!(close(drive.pose().theta, -PI / 2.0));
        assert_eq!((drive.pose().x, drive.pose().y), (1.0, 2.0));
        drive.set_pose(Pose {
            theta: -7.0,
            ..turned
        });
        assert!(close(drive.pose().theta, 2.0 * PI - 7.0));
    }

    #[test]
    fn halt_discards_pending_motion_and_restart_the_progress() {
        let path = [
            Point { x: 0.0, y: 0.0 },
            Point { x: 100.0, y: 0.0 },
            Point { x: 200.0, y: 0.0 },
        ];
        let mut drive = Drive::new(p(), Pose::default());
        for _ in 0..10 {
            drive.run_period(&path);
        }
        drive.halt();
        let pose = drive.pose();
        assert_eq!(
            drive.run_period(&path).steps,
            [0, 0],
            "nothing left to apply"
        );
        assert_eq!(drive.pose(), pose);
        assert_eq!(drive.run_period(&path).steps, [1, 1]);
        assert!((0..2000).any(|_| drive.run_period(&path).completed));
        assert_eq!(drive.target(), 3);
        let end = drive.pose();
        drive.restart();
        assert_eq!(drive.target(), 1);
        // About 73 mm past (100, 0), the first target is far again: the mission drives.
        let report = drive.run_period(&path);
        assert!(!report.completed);
        assert_eq!((report.previous_target, report.target), (1, 1));
        assert_eq!(report.steps, [0, 0]);
        assert_eq!(drive.pose(), end);
    }

    #[test]
    fn odometry_integrates_the_steps_as_the_drive_does() {
        // A pivot toward a target behind, then an arc: single-wheel and backward steps.
        let path = [Point { x: 5.0, y: 5.0 }, Point { x: -300.0, y: 10.0 }];
        let start = Pose {
            x: 5.0,
            y: 5.0,
            theta: 0.3,
        };
        let mut drive = Drive::new(p(), start);
        let mut odometry = Odometry::new(&p(), start);
        assert_eq!(odometry.pose(), start);
        let (mut single, mut backward) = (false, false);
        for _ in 0..1500 {
            drive.run_period_observed(&path, |right, left| {
                odometry.step(right, left);
                single |= (right == 0) != (left == 0);
                backward |= right < 0 || left < 0;
            });
            assert_eq!(odometry.pose(), drive.pose());
        }
        assert!(single && backward);
        assert!(drive.pose().x < -100.0, "{:?}", drive.pose());
    }

    #[test]
    fn eq8_selector_skips_every_waypoint_within_dt() {
        let path = [
            Point { x: 0.0, y: 0.0 },
            Point { x: 10.0, y: 0.0 },
            Point { x: 20.0, y: 0.0 },
            Point { x: 100.0, y: 0.0 },
        ];
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        };
        // 10 and 20 mm are within d_T = 27 mm: both skipped in one period.
        assert_eq!(select_target(&pose, &path, 1, 27.0), 3);
        // Exactly d_T counts as reached (≤).
        assert_eq!(select_target(&pose, &path[..2], 1, 10.0), 2);
        assert_eq!(select_target(&pose, &path, 3, 27.0), 3);
    }

    #[test]
    fn eqs5_6_rotate_the_error_into_the_robot_frame() {
        // Robot at the origin facing +y; target 10 mm ahead and 5 mm to its right.
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: PI / 2.0,
        };
        let e = pose_error(&pose, 0.0, 1.0, Point { x: 5.0, y: 10.0 });
        assert!(close(e.x, 10.0));
        assert!(close(e.y, -5.0));
        assert!(close(
            e.theta(),
            wrap_angle((10.0f64).atan2(5.0) - PI / 2.0)
        ));
        let (c, s) = e.cos_sin_theta();
        assert!(close(c, e.theta().cos()) && close(s, e.theta().sin()));
        // θ_e wraps to π for a target straight behind.
        let e = pose_error(&Pose::default(), 1.0, 0.0, Point { x: -1.0, y: 0.0 });
        assert!(close(e.theta(), PI));
        // Wrapping across ±π: facing 170°, target at −170° is 20° to the left.
        let theta = 170f64.to_radians();
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta,
        };
        let target = Point {
            x: (-170f64).to_radians().cos(),
            y: (-170f64).to_radians().sin(),
        };
        let e = pose_error(&pose, theta.cos(), theta.sin(), target);
        assert!(close(e.theta(), 20f64.to_radians()));
    }

    #[test]
    fn eq7_kanayama_in_millimetres() {
        let theta_e = 0.1f64;
        let e = PoseError {
            x: 10.0,
            y: 10.0 * theta_e.tan(),
            distance: 10.0 / theta_e.cos(),
        };
        let (v, w) = kanayama(&e, &Law::new(p()));
        // x_e = 10, y_e = 10 tan 0.1 = 1.00335, θ_e = 0.1:
        // v = 40 cos 0.1 + 0.0247·10 = 39.800 + 0.247 = 40.047
        assert!(close(v, 40.0 * 0.1f64.cos() + 0.247));
        assert!((v - 40.047).abs() < 1e-3);
        // ω = 0 + 2.9671·40·1.00335 + 0.552·40·sin 0.1 = 119.082 + 2.204 = 121.286
        assert!(close(
            w,
            2.9671 * 40.0 * 10.0 * 0.1f64.tan() + 0.552 * 40.0 * 0.1f64.sin()
        ));
        assert!((w - 121.286).abs() < 1e-3);
    }

    #[test]
    fn eqs9_16_user_limits_are_clamps_keeping_the_sign() {
        let params = p();
        assert_eq!(user_limits(50.0, 118.0, &params), (41.0, 0.747));
        assert_eq!(user_limits(-3.0, -118.0, &params), (0.0, -0.747));
        assert_eq!(user_limits(20.0, 0.5, &params), (20.0, 0.5));
        let floor = RobotParams {
            omega_min: 0.1,
            ..params
        };
        assert_eq!(user_limits(20.0, -0.01, &floor), (20.0, -0.1));
        assert_eq!(user_limits(20.0, 0.0, &floor), (20.0, 0.0));
    }

    #[test]
    fn eqs17_24_motor_limit_scales_both_and_keeps_curvature() {
        let params = p();
        // Paper's numbers: S = 41 + 27·0.747 = 61.17 < 65, no change.
        assert_eq!(motor_limit(41.0, 0.747, &Law::new(params)), (41.0, 0.747));
        // S = 60 + 27·1 = 87 > 65: scale by 65/87.
        let (v, w) = motor_limit(60.0, -1.0, &Law::new(params));
        assert!(close(v, 60.0 * 65.0 / 87.0));
        assert!(close(w, -65.0 / 87.0));
        assert!(close(v / w, -60.0));
        assert!(close(v + (27.0 * w).abs(), 65.0));
    }

    #[test]
    fn eqs3_4_wheel_and_body_velocities_are_inverse() {
        let params = p();
        let (w1, w2) = wheel_speeds(40.0, 0.5, &params);
        // ω1 = (80 + 27)/40 = 2.675, ω2 = (80 − 27)/40 = 1.325
        assert!(close(w1, 2.675));
        assert!(close(w2, 1.325));
        let (v, w) = body_velocity(w1, w2, &params);
        assert!(close(v, 40.0) && close(w, 0.5));
    }

    #[test]
    fn each_wheel_converts_and_integrates_with_its_own_diameter() {
        let params = RobotParams {
            right_wheel_diameter: 40.4,
            ..p()
        };
        // Straight ahead, the larger right wheel turns slower for the same rim speed.
        let (w1, w2) = wheel_speeds(40.0, 0.0, &params);
        assert!(close(w1 * 40.4, w2 * 40.0) && w1 < w2);
        let (v, w) = body_velocity(w1, w2, &params);
        assert!(close(v, 40.0) && close(w, 0.0));
        // Equal step counts: its rim goes 1 % further per step and the robot turns left.
        let mut drive = Drive::new(params, Pose::default());
        let mut odometry = Odometry::new(&params, Pose::default());
        for _ in 0..1000 {
            drive.odometry.step(1, 1);
            odometry.step(1, 1);
        }
        let turn = 1000.0 * 0.13 * 0.01 / 54.0;
        assert!(close(drive.pose().theta, turn), "{:?}", drive.pose());
        assert_eq!(odometry.pose(), drive.pose());
        // The axle midpoint goes the mean of the two: 0.13 · 1.005 mm a step.
        let driven = drive.pose().x.hypot(drive.pose().y);
        assert!((driven - 130.65).abs() < 0.01, "{driven}");
    }

    #[test]
    fn eqs28_29_steppers_step_both_ways_at_most_once_per_tick() {
        let beta = 0.0065;
        let mut acc = 0.016;
        assert_eq!(stepper_tick(&mut acc, beta), 1);
        assert_eq!(stepper_tick(&mut acc, beta), 1);
        assert_eq!(stepper_tick(&mut acc, beta), 0);
        assert!(close(acc, 0.016 - 2.0 * beta));
        let mut acc = -0.007;
        assert_eq!(stepper_tick(&mut acc, beta), -1);
        assert!(close(acc, -0.0005));
    }

    #[test]
    fn eq26_27_a_period_turns_velocity_into_steps() {
        // Straight ahead: ω1 = ω2 = 2v/d_w; at 41 mm/s Δθ = 0.01025 rad = 1.58 β per period.
        let params = RobotParams {
            command_delay: 0,
            ..p()
        };
        let mut drive = Drive::new(params, Pose::default());
        let path = [Point { x: 0.0, y: 0.0 }, Point { x: 1000.0, y: 0.0 }];
        let mut total = [0; 2];
        for _ in 0..200 {
            let report = drive.run_period(&path);
            // v clamps at v_max = 41 (v_r + k1·x_e > 41): Δθ = 2v/d_w·T_lag on both wheels.
            assert!(close(
                report.command.dtheta_right,
                2.0 * report.command.v / 40.0 * 0.005
            ));
            assert_eq!(report.command.dtheta_right, report.command.dtheta_left);
            total[0] += report.steps[0];
            total[1] += report.steps[1];
        }
        // 1 s at 41 mm/s, one period of delay: at most 41/0.13 = 315 steps.
        assert!((300..=316).contains(&total[0]), "{total:?}");
        assert_eq!(total[0], total[1]);
        // Eq 31: 0.13 mm per wheel step, straight ahead.
        assert!(close(drive.pose().x, 0.13 * f64::from(total[0])));
        assert!(close(drive.pose().y, 0.0));
    }

    #[test]
    fn eq31_one_wheel_step_turns_and_advances_half_a_step() {
        let mut drive = Drive::new(p(), Pose::default());
        drive.odometry.step(1, 0);
        assert!(close(drive.pose().x, 0.065));
        assert!(close(drive.pose().theta, 0.13 / 54.0));
        // θ from the start of the tick: the next advance uses the new heading.
        drive.odometry.step(1, 1);
        assert!(close(drive.pose().y, 0.13 * (0.13f64 / 54.0).sin()));
    }

    #[test]
    fn command_delay_applies_each_command_one_period_later() {
        let path = [Point { x: 0.0, y: 0.0 }, Point { x: 1000.0, y: 0.0 }];
        let mut drive = Drive::new(p(), Pose::default());
        let first = drive.run_period(&path);
        assert_eq!(
            first.steps,
            [0, 0],
            "first period drives the empty pipeline"
        );
        let second = drive.run_period(&path);
        assert_eq!(
            second.steps,
            [1, 1],
            "1.54 β from the first command gives one step"
        );
        let mut immediate = Drive::new(
            RobotParams {
                command_delay: 0,
                ..p()
            },
            Pose::default(),
        );
        assert_eq!(immediate.run_period(&path).steps, [1, 1]);
    }

    #[test]
    fn per_tick_increment_mode_feeds_the_same_total() {
        let path = [Point { x: 0.0, y: 0.0 }, Point { x: 1000.0, y: 0.0 }];
        let params = RobotParams {
            increment: IncrementMode::PerTick,
            ..p()
        };
        let mut drive = Drive::new(params, Pose::default());
        let total = (0..200).fold([0, 0], |total, _| {
            let steps = drive.run_period(&path).steps;
            [total[0] + steps[0], total[1] + steps[1]]
        });
        assert!((300..=316).contains(&total[0]), "{total:?}");
        assert_eq!(total[0], total[1]);
    }

    #[test]
    fn no_progress_for_the_timeout_is_a_stall_and_a_new_target_is_progress() {
        // Straight ahead at `distance`, or off by `angle` at 100 mm.
        let ahead = |distance: f64| PoseError {
            x: distance,
            y: 0.0,
            distance,
        };
        let off = |angle: f64| PoseError {
            x: 100.0 * angle.cos(),
            y: 100.0 * angle.sin(),
            distance: 100.0,
        };
        let mut stall = StallDetector::new(5000);
        assert_eq!(stall.observe(0, 1, &ahead(100.0)), None);
        assert_eq!(stall.observe(3000, 1, &ahead(99.5)), None);
        assert_eq!(
            stall.observe(4000, 1, &ahead(98.9)),
            None,
            "1.1 mm closer: progress"
        );
        assert_eq!(stall.observe(8999, 1, &ahead(98.5)), None);
        let found = stall.observe(9000, 1, &ahead(98.5)).unwrap();
        assert_eq!((found.target, found.stalled_ms), (1, 5000));
        assert_eq!(stall.observe(9001, 2, &off(PI)), None, "a new target");
        assert_eq!(
            stall.observe(13_000, 2, &off(PI - 0.02)),
            None,
            "turning toward it"
        );
        assert_eq!(stall.observe(17_999, 2, &off(PI - 0.02)), None);
        let found = stall.observe(18_000, 2, &off(PI - 0.02)).unwrap();
        assert_eq!((found.target, found.stalled_ms), (2, 5000));
        assert_eq!(found.distance, 100.0);
        stall.reset();
        assert_eq!(stall.observe(20_000, 2, &off(PI)), None);
        let mut never = StallDetector::new(0);
        assert!(never.observe(0, 1, &ahead(1.0)).is_none());
        assert!(never.observe(1 << 40, 1, &ahead(1.0)).is_none());
    }

    #[test]
    fn completing_the_last_waypoint_stops_at_once() {
        let path = [Point { x: 0.0, y: 0.0 }, Point { x: 20.0, y: 0.0 }];
        let mut drive = Drive::new(p(), Pose::default());
        let report = drive.run_period(&path);
        assert!(report.completed);
        assert_eq!(report.steps, [0, 0]);
        assert_eq!(report.target, 2);
        assert_eq!(report.error, None);
    }

    #[test]
    fn a_period_reports_the_pose_error_at_its_start() {
        let path = [
            Point { x: 0.0, y: 0.0 },
            Point { x: 300.0, y: 40.0 },
            Point { x: 300.0, y: 300.0 },
        ];
        let mut drive = Drive::new(p(), Pose::default());
        for _ in 0..3000 {
            let (sin, cos) = drive.odometry.sin_cos;
            let report = drive.run_period(&path);
            if report.completed {
                return;
            }
            let expected = pose_error(&report.pose, cos, sin, path[report.target]);
            assert_eq!(report.error, Some(expected));
        }
        panic!("the path was not completed");
    }

    #[test]
    fn pivoting_reverses_the_inner_wheel() {
        // Target straight behind: ω saturates, v = v_r cos π + ... clamps to 0: pure rotation.
        let path = [Point { x: 0.0, y: 0.0 }, Point { x: -500.0, y: 1.0 }];
        let mut drive = Drive::new(
            RobotParams {
                command_delay: 0,
                ..p()
            },
            Pose::default(),
        );
        let report = drive.run_period(&path);
        assert_eq!(report.command.v, 0.0);
        assert!(close(report.command.omega, 0.747));
        let total: std::vec::Vec<[i32; 2]> =
            (0..20).map(|_| drive.run_period(&path).steps).collect();
        assert!(
            total.iter().any(|s| s[1] < 0),
            "left wheel steps backward: {total:?}"
        );
    }

    /// The bits of a pose, for comparisons that tell −0.0 from 0.0.
    fn bits(pose: Pose) -> [u64; 3] {
        [pose.x.to_bits(), pose.y.to_bits(), pose.theta.to_bits()]
    }

    #[test]
    fn the_stepped_period_is_the_tick_by_tick_period_bit_for_bit() {
        let points = |list: &[(f64, f64)]| -> std::vec::Vec<Point> {
            list.iter().map(|&(x, y)| Point { x, y }).collect()
        };
        let paths = [
            // Straight ahead, then a corner.
            points(&[(0.0, 0.0), (300.0, 0.0), (300.0, 200.0)]),
            // A target behind: a pivot, single-wheel and backward steps.
            points(&[(0.0, 0.0), (-300.0, 10.0), (-300.0, -200.0)]),
            // A zigzag of short legs.
            points(&[
                (0.0, 0.0),
                (60.0, 40.0),
                (120.0, -40.0),
                (180.0, 40.0),
                (240.0, -40.0),
            ]),
        ];
        let base = p();
        let fast = RobotParams {
            v_r: 90.0,
            v_max: 100.0,
            omega_max: 3.0,
            max_motor_speed: 6.0,
            ..base
        };
        let mut compared = 0;
        for increment in [IncrementMode::PerPeriod, IncrementMode::PerTick] {
            for (ticks_per_period, command_delay) in [(5, 1), (1, 0), (10, 3)] {
                for robot in [base, fast] {
                    let params = RobotParams {
                        increment,
                        ticks_per_period,
                        command_delay,
                        ..robot
                    };
                    for path in &paths {
                        let start = Pose {
                            x: 0.0,
                            y: 0.0,
                            theta: 0.2,
                        };
                        let mut by_tick = Drive::new(params, start);
                        let mut by_step = Drive::new(params, start);
                        for _ in 0..20_000 / ticks_per_period {
                            let mut ticked = std::vec::Vec::new();
                            let a = by_tick.run_period_observed(&path[..], |right, left| {
                                if (right, left) != (0, 0) {
                                    ticked.push((right, left));
                                }
                            });
                            let mut stepped = std::vec::Vec::new();
                            let b = by_step.run_period_stepped(&path[..], |right, left| {
                                stepped.push((right, left));
                            });
                            assert_eq!(a, b);
                            assert_eq!(ticked, stepped);
                            assert_eq!(bits(by_tick.pose()), bits(by_step.pose()));
                            assert_eq!(by_tick.odometry.sin_cos, by_step.odometry.sin_cos);
                            assert_eq!(by_tick.steps(), by_step.steps());
                            compared += 1;
                            if a.completed {
                                break;
                            }
                        }
                        assert!(by_tick.target() > 1, "{params:?} got nowhere");
                    }
                }
            }
        }
        assert!(compared > 20_000, "{compared} periods");
    }

    #[test]
    fn each_pair_of_steps_moves_as_the_formula_says() {
        // Unequal wheels, so that no two pairs share a motion by symmetry.
        let params = RobotParams {
            right_wheel_diameter: 41.3,
            left_wheel_diameter: 40.9,
            ..p()
        };
        let wheels = WheelSteps::new(&params);
        let [right_step, left_step] = params.wheel_steps();
        for right in -1..=1 {
            for left in -1..=1 {
                let (r, l) = (f64::from(right), f64::from(left));
                let motion = wheels.motion(right, left);
                let turn = right_step / params.track_width * r - left_step / params.track_width * l;
                assert_eq!(motion.advance, right_step / 2.0 * r + left_step / 2.0 * l);
                assert_eq!(motion.turn, turn);
                assert_eq!((motion.sin_turn, motion.cos_turn), sin_cos(turn));
            }
        }
        assert!(wheels.motion(1, 1).turn > 0.0 && wheels.motion(1, 0).advance > 0.0);
    }

    #[test]
    fn the_rotated_heading_stays_with_the_pose_and_a_restart_computes_it_afresh() {
        // 400 000 ticks of steps drawn at random (pivots, single wheels, unequal wheels so
        // that straight steps turn too): the rotated pair and θ's sum drift apart by their
        // rounding alone (1.2·10⁻¹² after 355 000 turns), far below anything the control law
        // could tell (10⁻⁹ mm a metre away).
        let params = RobotParams {
            right_wheel_diameter: 41.3,
            left_wheel_diameter: 40.9,
            ..p()
        };
        let mut odometry = Odometry::new(&params, Pose::default());
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let (mut worst, mut turns) = (0.0f64, 0);
        for tick in 0..400_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let (right, left) = ((state % 3) as i32 - 1, ((state >> 8) % 3) as i32 - 1);
            let theta = odometry.pose().theta;
            odometry.step(right, left);
            turns += usize::from(odometry.pose().theta != theta);
            if tick % 1000 == 0 {
                let (sin, cos) = sin_cos(odometry.pose().theta);
                let (kept_sin, kept_cos) = odometry.sin_cos;
                worst = worst
                    .max((kept_sin - sin).abs())
                    .max((kept_cos - cos).abs());
            }
        }
        assert!(turns > 300_000, "{turns} turns");
        assert!(worst > 0.0 && worst < 1e-11, "drift {worst:e}");
        let mut drive = Drive::new(params, odometry.pose());
        drive.odometry = odometry;
        drive.restart();
        assert_eq!(drive.odometry.sin_cos, sin_cos(odometry.pose().theta));
        assert_eq!(drive.pose(), odometry.pose());
    }

    /// The stall detector's test as written before the arctangent was skipped, for comparison.
    struct PlainStallDetector {
        target: usize,
        best_distance: f64,
        best_heading: f64,
        since_ms: u64,
    }

    impl PlainStallDetector {
        fn new() -> Self {
            Self {
                target: usize::MAX,
                best_distance: f64::INFINITY,
                best_heading: f64::INFINITY,
                since_ms: 0,
            }
        }

        fn observe(&mut self, now_ms: u64, target: usize, error: &PoseError) -> Option<u64> {
            let heading = error.theta().abs();
            if target != self.target {
                *self = Self {
                    target,
                    best_distance: f64::INFINITY,
                    best_heading: f64::INFINITY,
                    since_ms: 0,
                };
            }
            let closer = error.distance <= self.best_distance - STALL_PROGRESS_MM;
            let aimed = heading <= self.best_heading - STALL_PROGRESS_RAD;
            if closer {
                self.best_distance = error.distance;
            }
            if aimed {
                self.best_heading = heading;
            }
            if closer || aimed {
                self.since_ms = now_ms;
                return None;
            }
            let stalled_ms = now_ms.saturating_sub(self.since_ms);
            (stalled_ms >= 500).then_some(stalled_ms)
        }
    }

    /// The detector's best |θ_e| (+∞ before the first observation).
    fn best_heading(detector: &StallDetector) -> f64 {
        detector
            .best
            .map_or(f64::INFINITY, |mut best| best.heading())
    }

    #[test]
    fn a_best_aim_near_the_progress_bound_decides_as_its_arctangent() {
        // Best aims at 0.01 rad give or take from 10⁻¹⁸ to 10⁻³ rad, or well under it, then
        // errors dead ahead, just off it, or nearly behind (where the vectors' test would
        // mistake the angle for one beyond −π from a best under 0.01 rad): better aimed
        // exactly when the best's |θ_e| is 0.01 rad or more and the error is ahead.
        let error = |angle: f64, distance: f64| PoseError {
            x: distance * angle.cos(),
            y: distance * angle.sin(),
            distance,
        };
        let (mut compared, mut aimed) = (0, 0);
        for exponent in 3..=18 {
            let offset = 10f64.powi(-exponent);
            for best_angle in [
                0.01,
                0.01 + offset,
                0.01 - offset,
                0.01 + 3.0 * offset,
                0.002,
            ] {
                for distance in [300.0, 0.4, 1e4] {
                    for angle in [0.0, 1e-15, -1e-12, PI - 0.004] {
                        let mut detector = StallDetector::new(500);
                        let mut plain = PlainStallDetector::new();
                        for (now, e) in [
                            (0, error(best_angle, distance)),
                            (1000, error(angle, distance)),
                        ] {
                            assert_eq!(
                                detector.observe(now, 1, &e).map(|s| s.stalled_ms),
                                plain.observe(now, 1, &e)
                            );
                            assert_eq!(
                                best_heading(&detector).to_bits(),
                                plain.best_heading.to_bits(),
                                "best {best_angle}, angle {angle}"
                            );
                        }
                        compared += 1;
                        aimed += usize::from(detector.since_ms == 1000);
                    }
                }
            }
        }
        assert!(
            aimed > compared / 4 && aimed < compared * 3 / 4,
            "{aimed} of {compared}"
        );
    }

    #[test]
    fn the_arctangent_skipped_near_the_bound_changes_no_decision() {
        // A best aim at each of many angles, then errors aimed at that angle less 0.01 rad,
        // give or take from 10⁻¹⁸ to 10⁻³ rad, on either side of the x axis, near and far.
        let error = |angle: f64, distance: f64, side: f64| PoseError {
            x: distance * angle.cos(),
            y: side * distance * angle.sin(),
            distance,
        };
        let mut offsets = std::vec![0.0];
        for exponent in 3..=18 {
            let offset = 10f64.powi(-exponent);
            offsets.extend([offset, -offset, 3.0 * offset, -3.0 * offset]);
        }
        let (mut compared, mut aimed) = (0, 0);
        for i in 0..400 {
            let best_angle = 0.011 + (PI - 0.011) * f64::from(i) / 400.0;
            for (distance, side) in [(300.0, 1.0), (0.4, -1.0), (55.5, -1.0), (1e4, 1.0)] {
                let best = error(best_angle, distance, side);
                for &offset in &offsets {
                    let angle = best_angle - STALL_PROGRESS_RAD + offset;
                    let candidate = error(angle, distance, -side);
                    let mut detector = StallDetector::new(500);
                    let mut plain = PlainStallDetector::new();
                    for (now, e) in [(0, &best), (1000, &candidate)] {
                        assert_eq!(
                            detector.observe(now, 1, e).map(|s| s.stalled_ms),
                            plain.observe(now, 1, e)
                        );
                        assert_eq!(
                            best_heading(&detector).to_bits(),
                            plain.best_heading.to_bits(),
                            "best {best_angle}, offset {offset}"
                        );
                        assert_eq!(detector.since_ms, plain.since_ms);
                    }
                    compared += 1;
                    aimed += usize::from(detector.since_ms == 1000);
                }
            }
        }
        assert!(
            aimed > compared / 3 && aimed < compared * 2 / 3,
            "{aimed} of {compared}"
        );
    }

    #[test]
    fn skipping_the_arctangent_changes_no_stall_decision() {
        let mut detector = StallDetector::new(500);
        let mut plain = PlainStallDetector::new();
        // A heading that swings toward the target and away, across 0.01 rad and 0, and a
        // distance that creeps, with a new target now and then; a xorshift draws the noise.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut noise = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (mut target, mut stalls, mut updates) = (1, 0, 0);
        for tick in 0..200_000u64 {
            if tick % 7000 == 0 {
                target += 1;
            }
            let phase = (tick % 7000) as f64;
            let heading =
                0.6 * libm::exp(-phase / 800.0) * libm::cos(phase / 300.0) + 0.004 * noise();
            let distance = 300.0 - phase * 0.001 + noise();
            let error = PoseError {
                x: distance * libm::cos(heading),
                y: distance * libm::sin(heading),
                distance,
            };
            let before = best_heading(&detector);
            let found = detector.observe(tick, target, &error);
            assert_eq!(
                found.map(|s| s.stalled_ms),
                plain.observe(tick, target, &error)
            );
            assert_eq!(
                best_heading(&detector).to_bits(),
                plain.best_heading.to_bits()
            );
            assert_eq!(detector.since_ms, plain.since_ms);
            stalls += usize::from(found.is_some());
            updates += usize::from(best_heading(&detector) != before);
        }
        assert!(
            stalls > 100 && updates > 100,
            "{stalls} stalls, {updates} updates"
        );
    }
}
