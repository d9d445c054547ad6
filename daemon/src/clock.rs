//! Time: the wall clock for timestamps that leave the process (run reports, recordings,
//! records), and a sleep to an optional monotonic deadline for event loops.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use tokio::time::Instant;

/// Time since the Unix epoch (zero if the system clock is set before it).
pub fn unix_time() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// Sleeps until `deadline`, or forever when there is none.
///
/// For a `select!` arm of a loop whose next timer may be absent: with `None` the arm never
/// fires and the other arms decide.
pub async fn sleep_until_or_never(deadline: Option<Instant>) {
    match deadline {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(start_paused = true)]
    async fn fires_at_the_deadline_and_not_before() {
        let start = Instant::now();
        let deadline = start + Duration::from_millis(250);
        let sleep = sleep_until_or_never(Some(deadline));
        tokio::pin!(sleep);
        tokio::select! {
            () = &mut sleep => panic!("fired before the deadline"),
            () = tokio::time::sleep_until(deadline - Duration::from_millis(1)) => {}
        }
        sleep.await;
        assert!(Instant::now() >= deadline);
    }

    #[tokio::test(start_paused = true)]
    async fn without_a_deadline_never_fires() {
        let later = Instant::now() + Duration::from_secs(3600);
        tokio::select! {
            () = sleep_until_or_never(None) => panic!("fired without a deadline"),
            () = tokio::time::sleep_until(later) => {}
        }
        assert_eq!(Instant::now(), later);
    }
}
