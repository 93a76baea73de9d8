//! Floating-point helpers that reproduce NumPy/CPython scalar arithmetic bit for bit.
//!
//! Gymnasium's classic-control code is scalar NumPy/Python math. Most of it is plain IEEE
//! `+ - * /` on float64, which Rust reproduces exactly when the operations are written in the
//! same order (Rust never contracts `a * b + c` into an FMA). Three things are not plain IEEE
//! and are handled here:
//!
//! * `x ** 2` on a float64 (NumPy scalar or Python float) calls C `pow(x, 2.0)`; glibc's `pow`
//!   is not correctly rounded, so it differs from `x * x` in about 1 case in 1,000 (measured
//!   on NumPy 2.4, glibc 2.36). `np.square(x)` *is* `x * x`. [`pow2`] calls the C `pow`.
//! * `x ** 2` on a NumPy float32 calls `powf(x, 2.0f)`, which likewise differs from the f32
//!   product; see [`pow2_f32`].
//! * `%` on NumPy floats is the floored remainder of `npy_divmod`; see [`np_remainder`].
//!
//! `sin`/`cos`: NumPy's float64 `np.sin`/`np.cos` and `math.sin`/`math.cos` agree with glibc's
//! `sin`/`cos` (checked on 200,000 points on this machine), and Rust's `f64::sin`/`f64::cos`
//! call the same glibc functions, so they are used directly.

use std::hint::black_box;

/// `x ** 2` for a float64, as NumPy scalars and Python floats compute it: C `pow(x, 2.0)`.
///
/// The exponent goes through [`black_box`] so that LLVM cannot rewrite `pow(x, 2.0)` into
/// `x * x` (which it does for a constant exponent), which would change the last bit.
#[inline]
pub fn pow2(x: f64) -> f64 {
    x.powf(black_box(2.0))
}

/// `x ** 2` for a NumPy float32 scalar: C `powf(x, 2.0f)`.
#[inline]
pub fn pow2_f32(x: f32) -> f32 {
    x.powf(black_box(2.0))
}

/// NumPy's float remainder `a % b` (`npy_divmod`): the result has the sign of `b`.
#[inline]
pub fn np_remainder(a: f64, b: f64) -> f64 {
    let m = a % b; // C fmod, exact
    if b == 0.0 {
        return m;
    }
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) { m + b } else { m }
    } else {
        0.0f64.copysign(b)
    }
}

/// NumPy's `np.clip(x, lo, hi)` for scalars: `min(max(x, lo), hi)`, NaN propagates.
#[inline]
pub fn np_clip(x: f64, lo: f64, hi: f64) -> f64 {
    // `_NPY_MIN(_NPY_MAX(x, lo), hi)` with NaN-propagating max/min.
    if x.is_nan() {
        return x;
    }
    let y = if x < lo { lo } else { x };
    if y > hi { hi } else { y }
}

/// A float64 value rounded to float32 and widened back (NumPy `astype(np.float32)`).
#[inline]
pub fn round_f32(x: f64) -> f64 {
    x as f32 as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pow2_is_c_pow_not_product() {
        // A value where glibc's pow(x, 2.0) and x*x differ, recorded from NumPy 2.4:
        // np.float64(-0x1.697735e7539bcp+1) ** 2 == 0x1.fe616d899236ap+2,
        // while x*x == 0x1.fe616d8992369p+2.
        let x = -f64::from_bits(0x4006_9773_5e75_39bc);
        assert_eq!(x * x, f64::from_bits(0x401f_e616_d899_2369));
        assert_eq!(pow2(x), f64::from_bits(0x401f_e616_d899_236a));
    }

    #[test]
    fn pow2_f32_is_c_powf() {
        // np.float32(0x1.06904ep+3) ** 2 == 0x1.0d4bb2p+6 (NumPy 2.4), product is ...b0p+6.
        let x = f32::from_bits(0x4103_4827);
        assert_eq!(x * x, f32::from_bits(0x4286_a5d8));
        assert_eq!(pow2_f32(x), f32::from_bits(0x4286_a5d9));
    }

    #[test]
    fn remainder_has_sign_of_divisor() {
        let tau = 2.0 * std::f64::consts::PI;
        assert_eq!(np_remainder(-1.0, tau), -1.0 + tau);
        assert_eq!(np_remainder(1.0, tau), 1.0);
        assert_eq!(np_remainder(7.0, -3.0), -2.0);
        assert!(np_remainder(-0.0, 3.0).is_sign_positive());
        assert!(np_remainder(0.0, -3.0).is_sign_negative());
        assert!(np_remainder(1.0, 0.0).is_nan());
    }

    #[test]
    fn clip_bounds_and_nan() {
        assert_eq!(np_clip(5.0, -1.0, 1.0), 1.0);
        assert_eq!(np_clip(-5.0, -1.0, 1.0), -1.0);
        assert_eq!(np_clip(0.25, -1.0, 1.0), 0.25);
        assert!(np_clip(f64::NAN, -1.0, 1.0).is_nan());
    }
}
