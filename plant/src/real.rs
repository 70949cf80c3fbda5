//! The number the plant's equations are written over: one plant in `f64`, or four lanes of
//! plants in [`F4`] (see [`crate::lanes`]).
//!
//! [`crate::dynamics`] and [`crate::integrate`] write Eqs. (1), (2) and (6) and
//! RK4 once, generic over [`Real`]. An `F4` lane computes what `f64` computes: the same
//! operations in the same order, each one element-wise, and a branch of the scalar plant is a
//! select of the same values ([`Real::taut`], [`Real::select`]). Rust never fuses a multiply-add,
//! so a lane equals the scalar plant bit for bit (`lanes.rs` pins it with a test).
// Loops over lane indices of fixed-width arrays are how a chunk's arithmetic is written for
// the vectoriser.
#![allow(clippy::needless_range_loop)]

use core::ops::{Add, Div, Index, IndexMut, Mul, Neg, Sub};

use crate::trig;

/// Lanes in an [`F4`]: four f64 fill one 256-bit AVX2 register.
pub const WIDTH: usize = 4;

/// A number of the plant: `f64`, or [`WIDTH`] lanes at once.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// A switch or a comparison: `bool`, or one per lane ([`lane_mask`]).
    type Mask: Copy;
    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    /// The plant's own sine ([`trig::sin`]).
    fn sin(self) -> Self;
    /// `dist > l && dist > 0`: a tether of natural length `l` between satellites `dist` apart
    /// is taut.
    fn taut(dist: Self, l: Self) -> Self::Mask;
    /// `on ? v : 0`.
    fn select(on: Self::Mask, v: Self) -> Self;
}

impl Real for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn sin(self) -> f64 {
        trig::sin(self)
    }
    #[inline(always)]
    fn taut(dist: f64, l: f64) -> bool {
        // Both comparisons, no early exit: four lanes of them are two `vcmppd` and an and.
        (dist > l) & (dist > 0.0)
    }
    #[inline(always)]
    fn select(on: bool, v: f64) -> f64 {
        if on {
            v
        } else {
            0.0
        }
    }
}

/// [`WIDTH`] lanes of `f64`, operated on element by element (the compiler turns a chunk's
/// sequence of them into AVX2 f64x4 instructions: `vaddpd`, `vmulpd`, `vdivpd`, `vsqrtpd`).
/// Aligned to its 32 bytes, so that no load or store of one straddles two cache lines.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C, align(32))]
pub struct F4(pub [f64; WIDTH]);

impl F4 {
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> F4 {
        let mut o = [0.0; WIDTH];
        for l in 0..WIDTH {
            o[l] = f(self.0[l]);
        }
        F4(o)
    }

    #[inline(always)]
    fn zip(self, b: F4, f: impl Fn(f64, f64) -> f64) -> F4 {
        let mut o = [0.0; WIDTH];
        for l in 0..WIDTH {
            o[l] = f(self.0[l], b.0[l]);
        }
        F4(o)
    }
}

impl Index<usize> for F4 {
    type Output = f64;
    #[inline(always)]
    fn index(&self, l: usize) -> &f64 {
        &self.0[l]
    }
}

impl IndexMut<usize> for F4 {
    #[inline(always)]
    fn index_mut(&mut self, l: usize) -> &mut f64 {
        &mut self.0[l]
    }
}

macro_rules! lane_op {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F4 {
            type Output = F4;
            #[inline(always)]
            fn $method(self, b: F4) -> F4 {
                self.zip(b, |x, y| x $op y)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl Neg for F4 {
    type Output = F4;
    #[inline(always)]
    fn neg(self) -> F4 {
        self.map(|x| -x)
    }
}

/// A lane's switch in a [`F4`] mask: all ones where on, zero where off, so that a select is a
/// bitwise and (`vandpd`) and a comparison of four lanes is one `vcmppd`.
#[inline(always)]
pub fn lane_mask(on: bool) -> u64 {
    0u64.wrapping_sub(on as u64)
}

impl Real for F4 {
    type Mask = [u64; WIDTH];
    #[inline(always)]
    fn splat(x: f64) -> F4 {
        F4([x; WIDTH])
    }
    #[inline(always)]
    fn sqrt(self) -> F4 {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn sin(self) -> F4 {
        F4(trig::sin4(&self.0))
    }
    #[inline(always)]
    fn taut(dist: F4, l: F4) -> [u64; WIDTH] {
        let mut m = [0; WIDTH];
        for k in 0..WIDTH {
            m[k] = lane_mask(<f64 as Real>::taut(dist.0[k], l.0[k]));
        }
        m
    }
    /// `v` where the lane's mask is all ones, `+0.0` (the scalar select's `0.0`) where zero.
    #[inline(always)]
    fn select(on: [u64; WIDTH], v: F4) -> F4 {
        let mut o = [0.0; WIDTH];
        for k in 0..WIDTH {
            o[k] = f64::from_bits(v.0[k].to_bits() & on[k]);
        }
        F4(o)
    }
}
