//! Second-order jets: exact first and second time derivatives by forward
//! propagation.
//!
//! A [`Jet`] carries a value and its first and second derivative along one
//! parameter `t`. Evaluating a smooth function on jets seeded with
//! `x(t) = x₀ + ẋ t` (zero acceleration) yields `f`, `ḟ = ∇f·ẋ` and
//! `f̈ = ẋᵀ ∇²f ẋ` exactly (to round-off). The verifier uses this for the
//! velocity-product term of the normal contact acceleration, the
//! `Ġ_Aᵀ q̇ − J̇_A θ̇` part of (20), without hand-derived curvature formulas.
//!
//! [`Real`] abstracts over `f64` and [`Jet`] so that the same geometry code
//! serves values and derivatives.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A scalar usable by the generic geometry: `f64` or [`Jet`].
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// A constant (zero derivatives).
    fn cst(v: f64) -> Self;
    /// The plain value.
    fn val(self) -> f64;
    /// Sine.
    fn sin(self) -> Self;
    /// Cosine.
    fn cos(self) -> Self;
    /// Square root; precondition: value > 0 for jets.
    fn sqrt(self) -> Self;
    /// `(cos, sin)`, the same values as [`Real::cos`] and [`Real::sin`]
    /// (one evaluation of the sine and cosine of the value).
    fn cos_sin(self) -> (Self, Self) {
        (self.cos(), self.sin())
    }
    /// [`Real::cos_sin`] given `c = cos(self.val())`, `s = sin(self.val())`
    /// (exactly those values, e.g. from `f64::sin_cos`): the same result
    /// without evaluating them again.
    fn cos_sin_known(self, c: f64, s: f64) -> (Self, Self);
    /// Product with a plain number.
    fn scale(self, k: f64) -> Self {
        self * Self::cst(k)
    }
}

impl Real for f64 {
    fn cst(v: f64) -> Self {
        v
    }
    fn val(self) -> f64 {
        self
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn scale(self, k: f64) -> Self {
        self * k
    }
    fn cos_sin_known(self, c: f64, s: f64) -> (Self, Self) {
        (c, s)
    }
}

/// Value `v`, first derivative `d` and second derivative `dd` along one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jet {
    /// Value.
    pub v: f64,
    /// First derivative.
    pub d: f64,
    /// Second derivative.
    pub dd: f64,
}

impl Jet {
    /// A jet with the given value and derivatives.
    pub fn new(v: f64, d: f64, dd: f64) -> Self {
        Self { v, d, dd }
    }

    fn recip(self) -> Self {
        let r = 1.0 / self.v;
        Self {
            v: r,
            d: -self.d * r * r,
            dd: 2.0 * self.d * self.d * r * r * r - self.dd * r * r,
        }
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, o: Jet) -> Jet {
        Jet {
            v: self.v + o.v,
            d: self.d + o.d,
            dd: self.dd + o.dd,
        }
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(self, o: Jet) -> Jet {
        Jet {
            v: self.v - o.v,
            d: self.d - o.d,
            dd: self.dd - o.dd,
        }
    }
}

impl Mul for Jet {
    type Output = Jet;
    fn mul(self, o: Jet) -> Jet {
        Jet {
            v: self.v * o.v,
            d: self.d * o.v + self.v * o.d,
            dd: self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd,
        }
    }
}

impl Div for Jet {
    type Output = Jet;
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn div(self, o: Jet) -> Jet {
        self * o.recip()
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        Jet {
            v: -self.v,
            d: -self.d,
            dd: -self.dd,
        }
    }
}

impl Real for Jet {
    fn cst(v: f64) -> Self {
        Jet { v, d: 0.0, dd: 0.0 }
    }
    fn val(self) -> f64 {
        self.v
    }
    fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        Jet {
            v: s,
            d: c * self.d,
            dd: -s * self.d * self.d + c * self.dd,
        }
    }
    fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        Jet {
            v: c,
            d: -s * self.d,
            dd: -c * self.d * self.d - s * self.dd,
        }
    }
    fn cos_sin(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        self.cos_sin_known(c, s)
    }
    fn cos_sin_known(self, c: f64, s: f64) -> (Self, Self) {
        (
            Jet {
                v: c,
                d: -s * self.d,
                dd: -c * self.d * self.d - s * self.dd,
            },
            Jet {
                v: s,
                d: c * self.d,
                dd: -s * self.d * self.d + c * self.dd,
            },
        )
    }
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        Jet {
            v: s,
            d: self.d / (2.0 * s),
            dd: self.dd / (2.0 * s) - self.d * self.d / (4.0 * s * s * s),
        }
    }
    fn scale(self, k: f64) -> Self {
        Jet {
            v: self.v * k,
            d: self.d * k,
            dd: self.dd * k,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jet_matches_closed_form_derivatives() {
        // f(t) = sqrt(1 + t²)·sin(3t) / (2 + cos t) at t = 0.4
        let t = Jet::new(0.4, 1.0, 0.0);
        let f = |t: Jet| (Jet::cst(1.0) + t * t).sqrt() * (t.scale(3.0)).sin() / (Jet::cst(2.0) + t.cos());
        let g = |t: f64| (1.0 + t * t).sqrt() * (3.0 * t).sin() / (2.0 + t.cos());
        let j = f(t);
        let h = 1e-4;
        let d = (g(0.4 + h) - g(0.4 - h)) / (2.0 * h);
        let dd = (g(0.4 + h) - 2.0 * g(0.4) + g(0.4 - h)) / (h * h);
        assert!((j.v - g(0.4)).abs() < 1e-15);
        assert!((j.d - d).abs() < 1e-7, "{} {}", j.d, d);
        assert!((j.dd - dd).abs() < 1e-5, "{} {}", j.dd, dd);
    }
}
