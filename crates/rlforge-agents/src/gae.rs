//! Generalised advantage estimation (Schulman et al. 2016, eq. 16) and n-step returns over
//! time-major `[num_steps, num_envs]` rollouts, with truncation handled as SB3 does since
//! its GitHub issue #633 (`handle_timeout_termination`):
//!
//! * `Terminated` (a terminal state): the value after the step is 0, do not bootstrap;
//! * `Truncated` (cut off by a time limit): bootstrap from `V(final observation)`, the
//!   observation the env returned before its reset (a vector env's `final_observations`);
//! * `Running`: bootstrap from the value of the next observation.
//!
//! Either way the advantage recursion stops at a done step: the next row of that env
//! belongs to a new episode. The caller supplies `next_values[t]`, the value of the
//! observation that followed step `t` (its final observation if truncated, anything if
//! terminated), so this module needs no knowledge of autoreset modes.

use rlforge_core::Status;

use crate::error::{Result, invalid};

fn check_lens(
    num_envs: usize,
    rewards: &[f32],
    values: &[f32],
    next_values: &[f32],
    statuses: &[Status],
    outs: &[usize],
) -> Result<()> {
    let n = rewards.len();
    if num_envs == 0 || n % num_envs != 0 {
        return Err(invalid(
            "gae.num_envs",
            num_envs,
            &format!("a positive divisor of the rollout length {n}"),
        ));
    }
    for (what, len) in [
        ("gae.values", values.len()),
        ("gae.next_values", next_values.len()),
        ("gae.statuses", statuses.len()),
    ]
    .into_iter()
    .chain(outs.iter().map(|&l| ("gae output", l)))
    {
        if len != n {
            return Err(invalid(
                what,
                format!("{len} elements"),
                &format!("{n} elements (n_steps * num_envs)"),
            ));
        }
    }
    Ok(())
}

/// The value bootstrapped after step `t`: `next_value` unless the step terminated.
#[inline]
pub(crate) fn bootstrap(status: Status, next_value: f32) -> f32 {
    if status.is_terminated() {
        0.0
    } else {
        next_value
    }
}

/// GAE(λ): writes `advantages[t] = Σ_k (γλ)^k δ_{t+k}` (the sum stopping at the end of the
/// episode or rollout), with `δ_t = r_t + γ V_next(t) - V(s_t)` and `V_next(t) = 0` on
/// termination, and `returns = advantages + values` (the value targets). All slices are
/// time-major `[num_steps * num_envs]`.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    next_values: &[f32],
    statuses: &[Status],
    num_envs: usize,
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) -> Result<()> {
    check_lens(
        num_envs,
        rewards,
        values,
        next_values,
        statuses,
        &[advantages.len(), returns.len()],
    )?;
    let steps = rewards.len() / num_envs;
    for e in 0..num_envs {
        let mut last = 0.0f32;
        for t in (0..steps).rev() {
            let i = t * num_envs + e;
            let s = statuses[i];
            let delta = rewards[i] + gamma * bootstrap(s, next_values[i]) - values[i];
            // The recursion continues only into the same episode (issue #633: a truncated
            // step bootstraps through `next_values`, not through the next row).
            let cont = if s.is_done() { 0.0 } else { 1.0 };
            last = delta + gamma * lambda * cont * last;
            advantages[i] = last;
            returns[i] = last + values[i];
        }
    }
    Ok(())
}

/// n-step discounted returns bootstrapped at the end of the rollout and at truncations:
/// `G_t = r_t + γ G_{t+1}` within an episode, `G_t = r_t + γ V_next(t)` at the last step or
/// a truncation, `G_t = r_t` at a termination (A2C's targets; equal to
/// `gae(λ = 1) + values`).
pub fn n_step_returns(
    rewards: &[f32],
    next_values: &[f32],
    statuses: &[Status],
    num_envs: usize,
    gamma: f32,
    returns: &mut [f32],
) -> Result<()> {
    check_lens(
        num_envs,
        rewards,
        next_values,
        next_values,
        statuses,
        &[returns.len()],
    )?;
    let steps = rewards.len() / num_envs;
    for e in 0..num_envs {
        let mut g = 0.0f32;
        for t in (0..steps).rev() {
            let i = t * num_envs + e;
            let s = statuses[i];
            let tail = if s.is_done() || t + 1 == steps {
                bootstrap(s, next_values[i])
            } else {
                g
            };
            g = rewards[i] + gamma * tail;
            returns[i] = g;
        }
    }
    Ok(())
}

/// `1 - Var(y - ŷ) / Var(y)` (population variances, NaN when `Var(y) = 0`), the fraction of
/// the return variance the value function explains (CleanRL and SB3 log it).
pub fn explained_variance(y_pred: &[f32], y_true: &[f32]) -> f64 {
    let n = y_true.len().min(y_pred.len());
    if n == 0 {
        return f64::NAN;
    }
    let mean = |f: &dyn Fn(usize) -> f64| (0..n).map(f).sum::<f64>() / n as f64;
    let my = mean(&|i| y_true[i] as f64);
    let vy = mean(&|i| (y_true[i] as f64 - my).powi(2));
    let md = mean(&|i| y_true[i] as f64 - y_pred[i] as f64);
    let vd = mean(&|i| (y_true[i] as f64 - y_pred[i] as f64 - md).powi(2));
    if vy == 0.0 { f64::NAN } else { 1.0 - vd / vy }
}

/// Torch's `(A - A.mean()) / (A.std() + 1e-8)` statistics of `adv` (unbiased std; 0
/// for a single value): `(mean, std + 1e-8)`, summed in f64 in order.
pub fn advantage_stats(adv: impl Iterator<Item = f32> + Clone) -> (f32, f32) {
    let m = adv.clone().count();
    let mean = adv.clone().map(|a| a as f64).sum::<f64>() / m as f64;
    let var = if m > 1 {
        adv.map(|a| (a as f64 - mean).powi(2)).sum::<f64>() / (m - 1) as f64
    } else {
        0.0
    };
    (mean as f32, (var.sqrt() + 1e-8) as f32)
}

/// Normalises advantages in place with `(mean, denom)` from [`advantage_stats`].
pub fn normalize_advantages(adv: &mut [f32], (mean, denom): (f32, f32)) {
    for a in adv {
        *a = (*a - mean) / denom;
    }
}

/// The constants of one minibatch of an advantage-weighted loss, computed over all its
/// rows and shared by its row shards: the advantage statistics (when normalised) and the
/// `1/m` of the minibatch mean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinibatchConsts {
    /// `(mean, std + 1e-8)` of the rows' advantages, if they are normalised.
    pub adv: Option<(f32, f32)>,
    /// `1 / rows`.
    pub inv_m: f32,
}

impl MinibatchConsts {
    /// The constants of the minibatch `rows` of `advantages`.
    pub fn of(advantages: &[f32], rows: &[usize], normalize: bool) -> Self {
        let adv = rows.iter().map(|&i| advantages[i]);
        Self {
            adv: normalize.then(|| advantage_stats(adv)),
            inv_m: 1.0 / rows.len() as f32,
        }
    }
}

/// Normalises `adv` in place by its own statistics ([`advantage_stats`]).
pub fn normalize(adv: &mut [f32]) {
    let stats = advantage_stats(adv.iter().copied());
    normalize_advantages(adv, stats);
}

#[cfg(test)]
mod tests {
    /// Torch's `(A - A.mean()) / (A.std() + 1e-8)` with the unbiased std, by hand; a single
    /// value has std 0.
    #[test]
    fn advantage_normalisation_is_torchs() {
        let a = [1.0f32, 2.0, 4.0, 7.0];
        let mean = 3.5f64;
        let std =
            ((2.5f64.powi(2) + 1.5f64.powi(2) + 0.5f64.powi(2) + 3.5f64.powi(2)) / 3.0).sqrt();
        let (m, d) = advantage_stats(a.iter().copied());
        assert_eq!((m, d), (mean as f32, (std + 1e-8) as f32));
        let mut b = a;
        normalize(&mut b);
        for (x, y) in b.iter().zip(&a) {
            assert!((*x as f64 - (*y as f64 - mean) / (std + 1e-8)).abs() < 1e-6);
        }
        let rows = [3usize, 0];
        let k = MinibatchConsts::of(&a, &rows, true);
        assert_eq!(k.adv, Some(advantage_stats([7.0f32, 1.0].into_iter())));
        assert_eq!(k.inv_m, 0.5);
        assert_eq!(MinibatchConsts::of(&a, &rows, false).adv, None);
        assert_eq!(advantage_stats([5.0f32].into_iter()), (5.0, 1e-8));
    }

    use super::*;
    use proptest::prelude::*;

    fn status_of(k: u8) -> Status {
        match k % 5 {
            3 => Status::Terminated,
            4 => Status::Truncated,
            _ => Status::Running,
        }
    }

    /// Reference: for each step, the discounted sum of rewards to the end of the episode or
    /// rollout, plus the discounted bootstrap there (Monte-Carlo return, by direct sums).
    fn mc_returns(r: &[f32], nv: &[f32], st: &[Status], n: usize, g: f64) -> Vec<f64> {
        let steps = r.len() / n;
        let mut out = vec![0.0; r.len()];
        for e in 0..n {
            for t in 0..steps {
                let mut acc = 0.0f64;
                let mut disc = 1.0f64;
                let mut k = t;
                loop {
                    let i = k * n + e;
                    acc += disc * r[i] as f64;
                    disc *= g;
                    if st[i].is_terminated() {
                        break;
                    }
                    if st[i].is_truncated() || k + 1 == steps {
                        acc += disc * nv[i] as f64;
                        break;
                    }
                    k += 1;
                }
                out[t * n + e] = acc;
            }
        }
        out
    }

    fn rollout() -> impl Strategy<Value = (usize, Vec<(f32, f32, f32, u8)>)> {
        (1usize..4, 1usize..12).prop_flat_map(|(n, steps)| {
            (
                Just(n),
                proptest::collection::vec(
                    (-2.0f32..2.0, -3.0f32..3.0, -3.0f32..3.0, any::<u8>()),
                    n * steps,
                ),
            )
        })
    }

    /// Columns of a random rollout; as the collector does, a running step's next value is
    /// the next row's value (only done and last steps carry their own bootstrap value).
    fn unzip(
        n: usize,
        rows: &[(f32, f32, f32, u8)],
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<Status>) {
        let r: Vec<f32> = rows.iter().map(|r| r.0).collect();
        let v: Vec<f32> = rows.iter().map(|r| r.1).collect();
        let st: Vec<Status> = rows.iter().map(|r| status_of(r.3)).collect();
        let mut nv: Vec<f32> = rows.iter().map(|r| r.2).collect();
        for i in 0..rows.len() {
            if st[i] == Status::Running && i + n < rows.len() {
                nv[i] = v[i + n];
            }
        }
        (r, v, nv, st)
    }

    proptest! {
        /// λ = 1: advantages are Monte-Carlo (bootstrapped) returns minus values.
        #[test]
        fn lambda_one_is_mc_return_minus_value((n, rows) in rollout(), gamma in 0.5f32..1.0) {
            let (r, v, nv, st) = unzip(n, &rows);
            let mut adv = vec![0.0; r.len()];
            let mut ret = vec![0.0; r.len()];
            gae(&r, &v, &nv, &st, n, gamma, 1.0, &mut adv, &mut ret).unwrap();
            let mc = mc_returns(&r, &nv, &st, n, gamma as f64);
            for i in 0..r.len() {
                prop_assert!((adv[i] as f64 - (mc[i] - v[i] as f64)).abs() < 1e-3);
                prop_assert!((ret[i] as f64 - mc[i]).abs() < 1e-3);
            }
            let mut nsr = vec![0.0; r.len()];
            n_step_returns(&r, &nv, &st, n, gamma, &mut nsr).unwrap();
            for i in 0..r.len() {
                prop_assert!((nsr[i] as f64 - mc[i]).abs() < 1e-3);
            }
        }

        /// λ = 0: advantages are the one-step TD errors.
        #[test]
        fn lambda_zero_is_td_error((n, rows) in rollout(), gamma in 0.0f32..1.0) {
            let (r, v, nv, st) = unzip(n, &rows);
            let mut adv = vec![0.0; r.len()];
            let mut ret = vec![0.0; r.len()];
            gae(&r, &v, &nv, &st, n, gamma, 0.0, &mut adv, &mut ret).unwrap();
            for i in 0..r.len() {
                let boot = if st[i].is_terminated() { 0.0 } else { nv[i] };
                let td = r[i] + gamma * boot - v[i];
                prop_assert!((adv[i] - td).abs() < 1e-5);
            }
        }
    }

    /// A hand-worked two-step example: truncation bootstraps, termination does not.
    #[test]
    fn truncation_bootstraps_termination_does_not() {
        let (g, l) = (0.5f32, 0.5f32);
        // One env, 3 steps: Running, Truncated (V(final) = 10), Terminated.
        let r = [1.0, 1.0, 1.0];
        let v = [2.0, 2.0, 2.0];
        let nv = [2.0, 10.0, 99.0];
        let st = [Status::Running, Status::Truncated, Status::Terminated];
        let mut adv = [0.0; 3];
        let mut ret = [0.0; 3];
        gae(&r, &v, &nv, &st, 1, g, l, &mut adv, &mut ret).unwrap();
        let d2 = 1.0 - 2.0; // terminal: no bootstrap
        let d1 = 1.0 + 0.5 * 10.0 - 2.0;
        let d0 = 1.0 + 0.5 * 2.0 - 2.0;
        assert_eq!(adv[2], d2);
        assert_eq!(adv[1], d1);
        assert_eq!(adv[0], d0 + g * l * d1);
    }

    #[test]
    fn mismatched_lengths_are_errors() {
        let mut a = [0.0; 2];
        let mut b = [0.0; 2];
        let err = gae(
            &[0.0; 2],
            &[0.0; 3],
            &[0.0; 2],
            &[Status::Running; 2],
            1,
            0.9,
            0.9,
            &mut a,
            &mut b,
        )
        .unwrap_err();
        assert!(err.to_string().contains("gae.values"), "{err}");
        assert!(
            gae(
                &[0.0; 3],
                &[0.0; 3],
                &[0.0; 3],
                &[Status::Running; 3],
                2,
                0.9,
                0.9,
                &mut [0.0; 3],
                &mut [0.0; 3]
            )
            .is_err()
        );
    }

    #[test]
    fn explained_variance_closed_form() {
        let y = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(explained_variance(&y, &y), 1.0);
        let zero = [2.5; 4];
        assert!((explained_variance(&zero, &y) - 0.0).abs() < 1e-12);
    }
}
