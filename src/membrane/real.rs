//! The numbers the force formulas run on: one cell's `f64`, or [`V4`], the same value of four
//! cells side by side. Formulas written once over [`Real`] do the same operations in the same
//! order in either, so a cell computed in a group of four gets the bits it gets alone.

use super::mesh::fma;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Arithmetic the membrane formulas need; every operation is lane by lane and IEEE-rounded.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// `v` in every lane.
    fn splat(v: f64) -> Self;
    /// a b + c as `mesh::fma` (fused where the target has FMA).
    fn fma(a: Self, b: Self, c: Self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// The larger of the two (`f64::max`).
    fn max(self, o: Self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn fma(a: Self, b: Self, c: Self) -> Self {
        fma(a, b, c)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        f64::max(self, o)
    }
}

/// Four cells' values of one quantity, lane k for cell k (32-byte aligned: one AVX register).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub struct V4(pub [f64; 4]);

impl V4 {
    /// Lane k from `f(k)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f64) -> V4 {
        V4(std::array::from_fn(f))
    }
    /// `f` applied lane by lane.
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> V4 {
        V4(self.0.map(f))
    }
}

macro_rules! lanewise {
    ($tr:ident, $m:ident, $op:tt) => {
        impl $tr for V4 {
            type Output = V4;
            #[inline(always)]
            fn $m(self, o: V4) -> V4 {
                let (a, b) = (self.0, o.0);
                V4([a[0] $op b[0], a[1] $op b[1], a[2] $op b[2], a[3] $op b[3]])
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl Neg for V4 {
    type Output = V4;
    #[inline(always)]
    fn neg(self) -> V4 {
        self.map(|v| -v)
    }
}

impl Real for V4 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        V4([v; 4])
    }
    #[inline(always)]
    fn fma(a: Self, b: Self, c: Self) -> Self {
        let (a, b, c) = (a.0, b.0, c.0);
        V4([
            fma(a[0], b[0], c[0]),
            fma(a[1], b[1], c[1]),
            fma(a[2], b[2], c[2]),
            fma(a[3], b[3], c[3]),
        ])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        V4::from_fn(|k| self.0[k].max(o.0[k]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_are_the_scalar_operations() {
        // Every V4 operation must give, lane by lane, the bits of the f64 one: the batched
        // membrane kernel relies on it to match cells computed alone exactly.
        let a = V4([1.5, -2.25e-7, 3.0e12, 0.1]);
        let b = V4([0.3, 7.0, -1.0e-3, 1.0 / 3.0]);
        let c = V4([-4.0, 0.5, 2.0, 1e-300]);
        let bits = |v: V4| v.0.map(f64::to_bits);
        let lane = |f: &dyn Fn(f64, f64, f64) -> f64| V4::from_fn(|k| f(a.0[k], b.0[k], c.0[k]));
        assert_eq!(bits(a + b), bits(lane(&|x, y, _| x + y)));
        assert_eq!(bits(a - b), bits(lane(&|x, y, _| x - y)));
        assert_eq!(bits(a * b), bits(lane(&|x, y, _| x * y)));
        assert_eq!(bits(a / b), bits(lane(&|x, y, _| x / y)));
        assert_eq!(bits(-a), bits(lane(&|x, _, _| -x)));
        assert_eq!(bits(V4::fma(a, b, c)), bits(lane(&|x, y, z| fma(x, y, z))));
        assert_eq!(
            bits(b.map(f64::abs).sqrt()),
            bits(lane(&|_, y, _| y.abs().sqrt()))
        );
    }
}
