//! Where the kernels' time goes: an opt-in accumulator of seconds per (operation, shape,
//! pass), for the benches' per-layer tables (`side_by_side --profile`, `scripts/bench` with
//! `PROFILE=1`). Off, a kernel pays one relaxed atomic load per call; on, two clock reads and a
//! lock per call (a few hundred calls per training step).

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Which pass of an operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Pass {
    /// The forward pass (with its fused epilogue).
    Forward,
    /// The input gradient.
    BackwardData,
    /// The weight gradient (and the bias's).
    BackwardWeights,
}

impl Pass {
    /// `forward`, `backward-data`, `backward-weights`.
    pub fn name(self) -> &'static str {
        match self {
            Pass::Forward => "forward",
            Pass::BackwardData => "backward-data",
            Pass::BackwardWeights => "backward-weights",
        }
    }
}

/// What was timed: an operation and its shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Key {
    /// `conv`, `roi_align`.
    pub op: &'static str,
    /// Which kernel ran it (`taps`, `winograd-f4`, `burn`, `loops`…).
    pub kernel: &'static str,
    /// Input `[N, C, H, W]`.
    pub input: [usize; 4],
    /// Convolutions: `[O, KH, KW, stride]`; RoIAlign: `[boxes, out_h, out_w, 0]`.
    pub shape: [usize; 4],
    /// The pass.
    pub pass: Pass,
}

/// Calls and seconds of one key.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Total {
    /// Calls timed.
    pub calls: u64,
    /// Seconds in them.
    pub seconds: f64,
}

static ON: AtomicBool = AtomicBool::new(false);
static TOTALS: Mutex<BTreeMap<Key, Total>> = Mutex::new(BTreeMap::new());

/// Starts (or restarts) recording, forgetting what was recorded.
pub fn start() {
    TOTALS.lock().unwrap_or_else(|e| e.into_inner()).clear();
    ON.store(true, Ordering::Relaxed);
}

/// Stops recording and returns what was recorded, by key.
pub fn stop() -> BTreeMap<Key, Total> {
    ON.store(false, Ordering::Relaxed);
    std::mem::take(&mut *TOTALS.lock().unwrap_or_else(|e| e.into_inner()))
}

/// Runs `f`, adding its wall time to `key` while recording.
pub(crate) fn timed<T>(key: impl FnOnce() -> Key, f: impl FnOnce() -> T) -> T {
    if !ON.load(Ordering::Relaxed) {
        return f();
    }
    let t = Instant::now();
    let out = f();
    let seconds = t.elapsed().as_secs_f64();
    let mut totals = TOTALS.lock().unwrap_or_else(|e| e.into_inner());
    let total = totals.entry(key()).or_default();
    total.calls += 1;
    total.seconds += seconds;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_only_between_start_and_stop() {
        let key = |pass| Key {
            op: "test-op",
            kernel: "k",
            input: [1, 2, 3, 4],
            shape: [5, 3, 3, 1],
            pass,
        };
        // Other tests of the crate may record at the same time: only this op's keys count.
        let ours = |m: BTreeMap<Key, Total>| -> Vec<(Key, u64)> {
            m.into_iter()
                .filter(|(k, _)| k.op == "test-op")
                .map(|(k, t)| (k, t.calls))
                .collect()
        };
        timed(|| key(Pass::Forward), || ());
        start();
        assert_eq!(timed(|| key(Pass::Forward), || 7), 7);
        timed(|| key(Pass::Forward), || ());
        timed(|| key(Pass::BackwardData), || ());
        let got = ours(stop());
        assert_eq!(
            got,
            vec![(key(Pass::Forward), 2), (key(Pass::BackwardData), 1)]
        );
        timed(|| key(Pass::Forward), || ());
        start();
        assert!(ours(stop()).is_empty());
    }
}
