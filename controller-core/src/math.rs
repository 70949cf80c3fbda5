//! The concrete numeric types of the control core, so the rest reads like the paper.
pub use nalgebra::Vector2;

/// The real type of the controller and the plant.
pub type Real = f64;
/// A planar vector in the orbit frame [m], [m/s] or [m/s^2].
pub type Vec2 = Vector2<Real>;

/// The precision of the arithmetic after the state's deviation from the reference is formed
/// ([`super::reference::Deviation`]): the PD laws, the learned terms' laws and observations,
/// the envelope and the thrust limit. f64 on the host, so these are the f64 laws of the paper;
/// f32 with the `f32-fpu` feature (the Cortex-M4F, whose FPU is single precision and where f64
/// is software), where every value is a difference of about a metre or less, a gain or a
/// command, so f32's 6e-8 relative rounding is far below the controller's resolution.
/// docs/model.md, "Precision on the target", states the rule.
#[cfg(not(feature = "f32-fpu"))]
pub type Fast = f64;
/// See the host's definition.
#[cfg(feature = "f32-fpu")]
pub type Fast = f32;

pub const SQRT_3: Real = 1.732_050_807_568_877_2;
/// 1 / sqrt(3), correctly rounded.
pub const INV_SQRT_3: Real = 0.577_350_269_189_625_7;
/// sin(2 pi / 3) = sqrt(3) / 2 (cos(2 pi / 3) = -1/2 exactly).
pub const SIN_120: Real = 0.866_025_403_784_438_6;
pub const TAU: Real = core::f64::consts::TAU;

/// sin and cos of `x`: the platform's through nalgebra's `ComplexField` with std (glibc's on
/// the host); without std libm's `sincos`, which gives the bits of libm's `sin` and `cos`
/// (what nalgebra calls there) with one shared argument reduction instead of two: on the
/// Cortex-M4F, where f64 is software, that halves the reference's cost (a test pins the
/// equality).
#[inline]
pub fn sin_cos(x: Real) -> (Real, Real) {
    #[cfg(feature = "std")]
    {
        use nalgebra::ComplexField;
        (ComplexField::sin(x), ComplexField::cos(x))
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sincos(x)
    }
}

#[cfg(test)]
mod tests {
    /// The no_std build's `sincos` is libm's `sin` and `cos` bit for bit, over the reference's
    /// angles (omega0 t + 2 pi i / 3 for 0 <= t <= 1000 s) and far beyond: so the firmware's
    /// reference is what libm's two calls give.
    #[test]
    fn libm_sincos_is_libm_sin_and_cos_bit_for_bit() {
        let mut x = -50.0f64;
        let mut n = 0;
        while x < 50.0 {
            let (s, c) = libm::sincos(x);
            assert_eq!(s.to_bits(), libm::sin(x).to_bits(), "sin {x:e}");
            assert_eq!(c.to_bits(), libm::cos(x).to_bits(), "cos {x:e}");
            x += 0.000_731_3;
            n += 1;
        }
        assert!(n > 100_000);
        for i in 0..3 {
            for k in 0..=100_000 {
                let th = 0.003 * (k as f64 * 0.01) + core::f64::consts::TAU * (i as f64) / 3.0;
                assert_eq!(libm::sincos(th), (libm::sin(th), libm::cos(th)), "{th:e}");
            }
        }
    }
}
