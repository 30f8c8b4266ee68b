//! Forward-mode dual numbers for exact directional derivatives.
//!
//! The contact kinematics are written once, generic over [`Real`]; evaluated
//! with `f64` they give values, with [`Dual`] seeded along the state velocity
//! they give the exact time derivatives needed by the acceleration-level
//! constraint (20) (the `Ġ_Aᵀ q̇ − J̇_A θ̇` terms) — no finite differences.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The scalar operations the kinematics need.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Mul<f64, Output = Self>
    + Add<f64, Output = Self>
{
    /// A constant.
    fn cst(v: f64) -> Self;
    /// The real part.
    fn re(self) -> f64;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Sine.
    fn sin(self) -> Self;
    /// Cosine.
    fn cos(self) -> Self;
}

impl Real for f64 {
    fn cst(v: f64) -> Self {
        v
    }
    fn re(self) -> f64 {
        self
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
}

/// A dual number `re + du·ε` with `ε² = 0`: `f(x + ẋε) = f(x) + (∇f·ẋ)ε`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual {
    /// Value.
    pub re: f64,
    /// Directional derivative.
    pub du: f64,
}

impl Dual {
    /// `re + du·ε`.
    pub fn new(re: f64, du: f64) -> Self {
        Self { re, du }
    }
}

impl Add for Dual {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.du + o.du)
    }
}
impl Sub for Dual {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.du - o.du)
    }
}
impl Mul for Dual {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self::new(self.re * o.re, self.re * o.du + self.du * o.re)
    }
}
impl Div for Dual {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        Self::new(self.re / o.re, (self.du * o.re - self.re * o.du) / (o.re * o.re))
    }
}
impl Neg for Dual {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.re, -self.du)
    }
}
impl Mul<f64> for Dual {
    type Output = Self;
    fn mul(self, o: f64) -> Self {
        Self::new(self.re * o, self.du * o)
    }
}
impl Add<f64> for Dual {
    type Output = Self;
    fn add(self, o: f64) -> Self {
        Self::new(self.re + o, self.du)
    }
}

impl Real for Dual {
    fn cst(v: f64) -> Self {
        Self::new(v, 0.0)
    }
    fn re(self) -> f64 {
        self.re
    }
    fn sqrt(self) -> Self {
        let s = self.re.sqrt();
        Self::new(s, self.du / (2.0 * s))
    }
    fn sin(self) -> Self {
        Self::new(self.re.sin(), self.du * self.re.cos())
    }
    fn cos(self) -> Self {
        Self::new(self.re.cos(), -self.du * self.re.sin())
    }
}

/// A planar vector `(x, z)` over any [`Real`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct V2<T> {
    /// x component.
    pub x: T,
    /// z component.
    pub z: T,
}

impl<T: Real> V2<T> {
    /// `(x, z)`.
    pub fn new(x: T, z: T) -> Self {
        Self { x, z }
    }
    /// From constants.
    pub fn cst(v: [f64; 2]) -> Self {
        Self::new(T::cst(v[0]), T::cst(v[1]))
    }
    /// Unit vector at angle `a` from `+x` toward `+z`.
    pub fn unit(a: T) -> Self {
        Self::new(a.cos(), a.sin())
    }
    /// Dot product.
    pub fn dot(self, o: Self) -> T {
        self.x * o.x + self.z * o.z
    }
    /// 2D cross product `self × o = x·o_z − z·o_x`.
    pub fn cross(self, o: Self) -> T {
        self.x * o.z - self.z * o.x
    }
    /// Rotation by +90°: `(x, z) ↦ (−z, x)`.
    pub fn perp(self) -> Self {
        Self::new(-self.z, self.x)
    }
    /// Scaled by `s`.
    pub fn scale(self, s: T) -> Self {
        Self::new(self.x * s, self.z * s)
    }
    /// Real parts.
    pub fn re(self) -> [f64; 2] {
        [self.x.re(), self.z.re()]
    }
}

impl V2<Dual> {
    /// The value part, as a vector of `f64` (bit-identical to the same
    /// computation done in `f64`: every real part of a [`Dual`] operation is
    /// the `f64` operation on the real parts).
    pub fn value(self) -> V2<f64> {
        V2::new(self.x.re, self.z.re)
    }
}

impl<T: Real> Add for V2<T> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.z + o.z)
    }
}
impl<T: Real> Sub for V2<T> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.z - o.z)
    }
}
impl<T: Real> Neg for V2<T> {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.x, -self.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dual_derivatives_match_calculus() {
        let x = Dual::new(0.7, 1.0);
        let f = x.sin() * x.cos() + (x * x + 1.0).sqrt() / x;
        let fx = |x: f64| x.sin() * x.cos() + (x * x + 1.0).sqrt() / x;
        let h = 1e-6;
        let fd = (fx(0.7 + h) - fx(0.7 - h)) / (2.0 * h);
        assert!((f.re - fx(0.7)).abs() < 1e-15);
        assert!((f.du - fd).abs() < 1e-8, "{} vs {}", f.du, fd);
    }
}
