//! Pieces shared by the classic-control `Env` implementations.

use rlforge_core::error::check_len;
use rlforge_core::{ActionRef, CoreError, Space, ValueSource};

use crate::error::EnvsError;

/// Seed of the stream an env uses before its first seeded reset.
pub(crate) const DEFAULT_SEED: u64 = 0;

/// Copies an observation into the caller's buffer after checking its length.
#[inline]
pub(crate) fn write_obs<const N: usize>(obs: &mut [f32], src: [f32; N]) -> Result<(), CoreError> {
    check_len("observation", obs.len(), N)?;
    obs.copy_from_slice(&src);
    Ok(())
}

/// The one element of a continuous action.
///
/// Like Gymnasium's MountainCarContinuous and Pendulum, values outside the action bounds are
/// accepted and clipped by the dynamics (the reference traces contain such actions); the
/// action must still be continuous, of length 1, and not NaN.
#[inline]
pub(crate) fn scalar_action(space: &Space, action: ActionRef<'_>) -> Result<f32, CoreError> {
    let a = action.continuous()?;
    if a.len() != 1 {
        return Err(CoreError::ActionOutOfSpace {
            action: format!("{a:?}"),
            space: space.to_string(),
        });
    }
    if a[0].is_nan() {
        return Err(CoreError::NonFinite {
            what: ValueSource::Action,
            index: 0,
            value: f64::NAN,
        });
    }
    Ok(a[0])
}

/// The discrete action after checking it against the space.
#[inline]
pub(crate) fn discrete_action(space: &Space, action: ActionRef<'_>) -> Result<i64, CoreError> {
    space.check_action(action)?;
    action.discrete()
}

/// Validates Gymnasium-style reset bounds (`utils.maybe_parse_reset_bounds`).
pub(crate) fn check_reset_bounds(env: &str, low: f64, high: f64) -> Result<(), EnvsError> {
    if !(low.is_finite() && high.is_finite()) || low > high {
        return Err(EnvsError::InvalidParam {
            id: env.to_owned(),
            field: "reset bounds (low, high)".to_owned(),
            value: format!("({low}, {high})"),
            expected: "finite numbers with low <= high".to_owned(),
        });
    }
    Ok(())
}

/// A finite-value check for physical parameters.
pub(crate) fn check_finite(env: &str, field: &str, value: f64) -> Result<(), EnvsError> {
    if !value.is_finite() {
        return Err(EnvsError::InvalidParam {
            id: env.to_owned(),
            field: field.to_owned(),
            value: value.to_string(),
            expected: "a finite number".to_owned(),
        });
    }
    Ok(())
}

/// Renders through `f`, mapping render errors into the core error type.
pub(crate) fn render_rgb(
    env: &str,
    mode: rlforge_core::RenderMode,
    f: impl FnOnce() -> Result<crate::render::RgbFrame, EnvsError>,
) -> Result<rlforge_core::Render, CoreError> {
    match mode {
        rlforge_core::RenderMode::RgbArray => f().map(Into::into).map_err(|e| CoreError::Env {
            env: env.to_owned(),
            reason: e.to_string(),
        }),
        other => Err(rlforge_core::env::unsupported_render_mode(
            other,
            &[rlforge_core::RenderMode::RgbArray],
        )),
    }
}

/// The render modes of every classic-control env.
pub(crate) const RGB_ONLY: &[rlforge_core::RenderMode] = &[rlforge_core::RenderMode::RgbArray];
