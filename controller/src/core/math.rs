//! The concrete numeric types of the control core, so the rest reads like the paper.
pub use nalgebra::Vector2;

/// The real type of the controller and the plant.
pub type Real = f64;
/// A planar vector in the orbit frame [m], [m/s] or [m/s^2].
pub type Vec2 = Vector2<Real>;

pub const SQRT_3: Real = 1.732_050_807_568_877_2;
pub const TAU: Real = core::f64::consts::TAU;

/// sin and cos of `x` without std (libm through nalgebra's `ComplexField`).
#[inline]
pub fn sin_cos(x: Real) -> (Real, Real) {
    use nalgebra::ComplexField;
    (ComplexField::sin(x), ComplexField::cos(x))
}
