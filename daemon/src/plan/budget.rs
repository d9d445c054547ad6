//! The planner's CPU budget: an estimate of a request's work, refused before planning when
//! it is over [`MAX_WORK`], and a [`Stop`] (a deadline and a cancel flag) checked while it
//! plans, so that a plan ends when its time is up or its client has gone.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::geometry::Obstacle;
use super::{NEIGHBOURS, PlanError, PlanRequest};

/// Most work units (one segment tested against one obstacle edge, or one distance between
/// two roadmap nodes) a request may cost: about 2.6 s of one core (26 ns a unit, measured on
/// a 1000-sample request with 32 64-gons; docs/BENCHMARKS.md).
pub const MAX_WORK: u64 = 100_000_000;

/// Longest a plan may run before it is stopped, whatever its estimate said.
pub const PLAN_TIME: Duration = Duration::from_secs(10);

/// The work units a request costs at most, before any rejected sample or shortcut: each
/// node (samples, start and goal) is tested once when sampled and against its
/// 12 nearest nodes (the roadmap's neighbours), each test visiting every obstacle edge and the walls; and
/// each node measures its distance to every other node.
pub fn work(request: &PlanRequest) -> u64 {
    let nodes = request.samples as u64 + 2;
    let edges: u64 = request
        .obstacles
        .iter()
        .map(|o| match o {
            Obstacle::Circle { .. } => 1,
            Obstacle::Rect { .. } => 4,
            Obstacle::Polygon { points } => points.len() as u64,
        })
        .sum::<u64>()
        + 1;
    nodes * (NEIGHBOURS as u64 + 1) * edges + nodes * nodes
}

/// When a plan must stop: at its deadline, or once cancelled. Clones share the cancel flag.
#[derive(Debug, Clone)]
pub struct Stop {
    deadline: Instant,
    time: Duration,
    cancelled: Arc<AtomicBool>,
}

impl Stop {
    /// A stop `time` from now, not cancelled.
    pub fn after(time: Duration) -> Self {
        Self {
            deadline: Instant::now() + time,
            time,
            cancelled: Arc::default(),
        }
    }

    /// Makes every plan that checks this stop (or a clone of it) end with
    /// [`PlanError::Cancelled`].
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }

    /// A guard that cancels this stop when dropped (with the request that asked for the plan).
    pub fn cancel_on_drop(&self) -> CancelOnDrop {
        CancelOnDrop(self.clone())
    }

    /// `Err` once the plan must stop.
    pub(super) fn check(&self) -> Result<(), PlanError> {
        if self.cancelled.load(Ordering::Relaxed) {
            Err(PlanError::Cancelled)
        } else if Instant::now() >= self.deadline {
            Err(PlanError::TimedOut {
                seconds: self.time.as_secs_f64(),
            })
        } else {
            Ok(())
        }
    }
}

/// Cancels its [`Stop`] when dropped.
#[derive(Debug)]
pub struct CancelOnDrop(Stop);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}
