//! Stamps: the wall clock, strictly increasing within a process, so that "the first
//! image stamped at or after the primitive's end" is well defined even when two events
//! fall in one clock tick.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use unbolt_schemas::TimeMsg;

static LAST_NANOS: AtomicU64 = AtomicU64::new(0);

/// Now, as nanoseconds since the Unix epoch, later than every stamp made before.
pub fn now_nanos() -> u64 {
    let wall = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
    let mut last = LAST_NANOS.load(Ordering::Relaxed);
    loop {
        let next = wall.max(last + 1);
        match LAST_NANOS.compare_exchange_weak(last, next, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => return next,
            Err(seen) => last = seen,
        }
    }
}

/// Now, as a ROS 2 time.
pub fn now() -> TimeMsg {
    TimeMsg::from_nanos(now_nanos())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_strictly_increase() {
        let stamps: Vec<u64> = (0..1000).map(|_| now_nanos()).collect();
        assert!(stamps.windows(2).all(|w| w[0] < w[1]));
    }
}
