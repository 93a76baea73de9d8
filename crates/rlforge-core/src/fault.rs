//! A test hook for numerical faults: a run arms one *site* (a name such as `"advantage"` or
//! `"parameters"`) at one update, and the code that computes that quantity calls
//! [`poison`] on it, which writes a NaN into its first element at that update only. The
//! check downstream of the site must then report it, naming the site and the update.
//!
//! The hook is per thread (the training loop's; A3C arms each worker thread) and costs one
//! thread-local read per call when nothing is armed. Training sets it only from
//! `RunOptions::fault` (the CLI's hidden `--inject-fault SITE@UPDATE`).

use std::cell::Cell;

thread_local! {
    /// The armed site and update, if any.
    static ARMED: Cell<Option<(&'static str, u64)>> = const { Cell::new(None) };
    /// The update this thread is computing.
    static CURRENT: Cell<u64> = const { Cell::new(0) };
}

/// The sites a fault can be injected at, in the order a training update reaches them.
pub const SITES: [&str; 6] = [
    "value target",
    "advantage",
    "loss",
    "gradient",
    "parameters",
    "optimizer state",
];

/// Arms `site` at `update` on this thread (`None`: disarms).
pub fn arm(fault: Option<(&'static str, u64)>) {
    ARMED.with(|a| a.set(fault));
}

/// Records that this thread now computes `update`.
pub fn set_update(update: u64) {
    CURRENT.with(|c| c.set(update));
}

/// Whether `site` is armed for the current update.
fn fires(site: &str) -> bool {
    ARMED.with(|a| match a.get() {
        Some((s, u)) => s == site && CURRENT.with(|c| c.get()) == u,
        None => false,
    })
}

/// Writes a NaN into `data[0]` if `site` is armed for the current update; returns whether
/// it did.
pub fn poison(site: &str, data: &mut [f32]) -> bool {
    match data.first_mut() {
        Some(x) if fires(site) => {
            *x = f32::NAN;
            true
        }
        _ => false,
    }
}

/// [`poison`] for one `f64`.
pub fn poison_f64(site: &str, x: &mut f64) -> bool {
    let hit = fires(site);
    if hit {
        *x = f64::NAN;
    }
    hit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisons_only_the_armed_site_at_its_update() {
        let mut v = [1.0f32, 2.0];
        arm(Some(("loss", 3)));
        set_update(2);
        assert!(!poison("loss", &mut v));
        set_update(3);
        assert!(!poison("gradient", &mut v));
        assert!(poison("loss", &mut v));
        assert!(v[0].is_nan() && v[1] == 2.0);
        let mut x = 1.0;
        assert!(poison_f64("loss", &mut x) && x.is_nan());
        assert!(!poison("loss", &mut []));
        arm(None);
        let mut w = [1.0f32];
        assert!(!poison("loss", &mut w));
        // Another thread is not armed.
        arm(Some(("loss", 3)));
        let other = std::thread::spawn(|| {
            set_update(3);
            let mut w = [1.0f32];
            poison("loss", &mut w)
        });
        assert!(!other.join().unwrap());
        arm(None);
    }
}
