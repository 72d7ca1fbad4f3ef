//! dm_control's soft indicator `rewards.tolerance`: 1 inside `bounds`, falling off outside them
//! by one of eight sigmoids, so that the value at distance `margin` from the nearest bound is
//! `value_at_margin` (dm_control `utils/rewards.py`). Every suite reward is built from it.
//!
//! ```
//! use sa_envs::dmc::rewards::{Sigmoid, Tolerance};
//!
//! // cartpole's "centered" term: 1 within 2 of the centre, 0.1 at 2 beyond it.
//! let centered = Tolerance::new((-2.0, 2.0), 2.0, Sigmoid::Gaussian, 0.1).unwrap();
//! assert_eq!(centered.eval(1.5), 1.0);
//! assert!((centered.eval(4.0) - 0.1).abs() < 1e-12);
//! ```

use std::f64::consts::PI;

/// How the value falls off with the distance `d` (in margins) from the nearest bound; each is 1 at
/// `d = 0` and `value_at_margin` at `d = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sigmoid {
    /// `exp(-(d s)^2 / 2)`.
    Gaussian,
    /// `1 / cosh(d s)`.
    Hyperbolic,
    /// `1 / ((d s)^2 + 1)`.
    LongTail,
    /// `1 / (|d| s + 1)`.
    Reciprocal,
    /// `(1 + cos(pi d s)) / 2` while `|d s| < 1`, else 0.
    Cosine,
    /// `1 - d s` while `|d s| < 1`, else 0.
    Linear,
    /// `1 - (d s)^2` while `|d s| < 1`, else 0.
    Quadratic,
    /// `1 - tanh(d s)^2`.
    TanhSquared,
}

/// Why a tolerance cannot be built (dm_control raises `ValueError` for the same).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ToleranceError {
    #[error("lower bound {0} is above the upper bound {1}")]
    Bounds(f64, f64),
    #[error("margin {0} is negative")]
    Margin(f64),
    #[error(
        "value_at_margin {value} is outside {range} for the {sigmoid:?} sigmoid (0 is allowed only for cosine, linear and quadratic)"
    )]
    ValueAtMargin {
        value: f64,
        sigmoid: Sigmoid,
        range: &'static str,
    },
}

/// `rewards.tolerance(x, bounds, margin, sigmoid, value_at_margin)` with its parameters fixed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    lower: f64,
    upper: f64,
    margin: f64,
    sigmoid: Sigmoid,
    /// The sigmoid's scale `s`, from `value_at_margin`.
    scale: f64,
}

/// dm_control's default `value_at_margin`.
pub const DEFAULT_VALUE_AT_MARGIN: f64 = 0.1;

impl Tolerance {
    /// Checked as dm_control checks them (the sigmoid's value is checked even when the margin
    /// is 0, where it is not used).
    pub fn new(
        (lower, upper): (f64, f64),
        margin: f64,
        sigmoid: Sigmoid,
        value_at_margin: f64,
    ) -> Result<Tolerance, ToleranceError> {
        if lower > upper {
            return Err(ToleranceError::Bounds(lower, upper));
        }
        if margin < 0.0 {
            return Err(ToleranceError::Margin(margin));
        }
        let v = value_at_margin;
        let zero_allowed = matches!(
            sigmoid,
            Sigmoid::Cosine | Sigmoid::Linear | Sigmoid::Quadratic
        );
        let ok = if zero_allowed {
            (0.0..1.0).contains(&v)
        } else {
            v > 0.0 && v < 1.0
        };
        if !ok {
            let range = if zero_allowed { "[0, 1)" } else { "(0, 1)" };
            return Err(ToleranceError::ValueAtMargin {
                value: v,
                sigmoid,
                range,
            });
        }
        let scale = match sigmoid {
            Sigmoid::Gaussian => (-2.0 * v.ln()).sqrt(),
            Sigmoid::Hyperbolic => (1.0 / v).acosh(),
            Sigmoid::LongTail => (1.0 / v - 1.0).sqrt(),
            Sigmoid::Reciprocal => 1.0 / v - 1.0,
            Sigmoid::Cosine => (2.0 * v - 1.0).acos() / PI,
            Sigmoid::Linear => 1.0 - v,
            Sigmoid::Quadratic => (1.0 - v).sqrt(),
            Sigmoid::TanhSquared => (1.0 - v).sqrt().atanh(),
        };
        Ok(Tolerance {
            lower,
            upper,
            margin,
            sigmoid,
            scale,
        })
    }

    /// The value at `x`, in `[0, 1]`, as `tolerance(x, ...)` gives it for a scalar `x` (a Python
    /// float or a numpy scalar such as `physics.named.data.xpos['torso', 'z']`). numpy squares a
    /// scalar with `**2`, which is the C library's `pow(t, 2)`; that differs from `t * t` in the
    /// last bit for about one argument in a thousand, so this squares with `pow` too.
    pub fn eval(&self, x: f64) -> f64 {
        self.value(x, |t| t.powf(std::hint::black_box(2.0)))
    }

    /// The value at `x` as one element of `tolerance(array, ...)` (cartpole's control and
    /// angular-velocity terms): numpy squares array elements by multiplication, `t * t`.
    pub fn eval_array(&self, x: f64) -> f64 {
        self.value(x, |t| t * t)
    }

    /// The value with `square` as numpy's `**2`.
    fn value(&self, x: f64, square: impl Fn(f64) -> f64) -> f64 {
        if self.lower <= x && x <= self.upper {
            return 1.0;
        }
        if self.margin == 0.0 {
            return 0.0;
        }
        let d = if x < self.lower {
            self.lower - x
        } else {
            x - self.upper
        } / self.margin;
        let sx = d * self.scale;
        match self.sigmoid {
            Sigmoid::Gaussian => (-0.5 * square(sx)).exp(),
            Sigmoid::Hyperbolic => 1.0 / sx.cosh(),
            Sigmoid::LongTail => 1.0 / (square(sx) + 1.0),
            Sigmoid::Reciprocal => 1.0 / (sx.abs() + 1.0),
            Sigmoid::Cosine if sx.abs() < 1.0 => (1.0 + (PI * sx).cos()) / 2.0,
            Sigmoid::Linear if sx.abs() < 1.0 => 1.0 - sx,
            Sigmoid::Quadratic if sx.abs() < 1.0 => 1.0 - square(sx),
            Sigmoid::Cosine | Sigmoid::Linear | Sigmoid::Quadratic => 0.0,
            Sigmoid::TanhSquared => 1.0 - square(sx.tanh()),
        }
    }

    /// dm_control's name of the sigmoid.
    pub fn sigmoid_name(sigmoid: Sigmoid) -> &'static str {
        match sigmoid {
            Sigmoid::Gaussian => "gaussian",
            Sigmoid::Hyperbolic => "hyperbolic",
            Sigmoid::LongTail => "long_tail",
            Sigmoid::Reciprocal => "reciprocal",
            Sigmoid::Cosine => "cosine",
            Sigmoid::Linear => "linear",
            Sigmoid::Quadratic => "quadratic",
            Sigmoid::TanhSquared => "tanh_squared",
        }
    }
}

/// Every sigmoid, in dm_control's order.
pub const SIGMOIDS: [Sigmoid; 8] = [
    Sigmoid::Gaussian,
    Sigmoid::Hyperbolic,
    Sigmoid::LongTail,
    Sigmoid::Reciprocal,
    Sigmoid::Cosine,
    Sigmoid::Linear,
    Sigmoid::Quadratic,
    Sigmoid::TanhSquared,
];
