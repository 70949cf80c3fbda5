//! The plant's own sine, written so that four of them run as AVX2 f64x4 arithmetic in the
//! lanes ([`sin4`]) and give what the scalar plant's [`sin`] gives, bit for bit.
//!
//! The reel disturbance `delta = ldot sin(l)` takes a sine of each tether length in every RK4
//! stage: twelve a substep per plant. The C library's `sin` is one call each, scalar, and saves
//! and restores the rounding mode around it; here it is the classic argument reduction and
//! polynomials (fdlibm's kernels, as in musl):
//! - `n = round(x 2/pi)`, by adding and removing 1.5 * 2^52 (round to nearest, no branch);
//! - `y = x - n pi/2` with pi/2 in three parts (33 + 33 + 53 bits), exact for `|x| < 1e5`;
//! - `sin y` and `cos y` on `|y| <= pi/4` by fdlibm's minimax polynomials, the quadrant
//!   `n mod 4` choosing which and its sign.
//!
//! The satellite disturbance `0.1 [sin t, cos t]` takes [`sin_cos`] of the time.
//!
//! Within 2 ulps of the C library's `sin` and `cos` for `|x| < 1e5` (a test below checks a million
//! arguments); outside that range, and for non-finite arguments, it is the C library's `sin`.
//! The operations are the same in both forms and Rust never fuses a multiply-add, so [`sin4`]
//! equals four [`sin`] bit for bit (also checked below).
// The constants are written with fdlibm's published digits (more than a double holds), so that
// each can be checked against its source; each rounds to the double fdlibm uses.
#![allow(clippy::excessive_precision)]

/// Beyond this `|x|` (or a NaN) the reduction is not exact: the C library's `sin` is used.
const REDUCED_MAX: f64 = 1.0e5;
/// 1.5 * 2^52: `(v + SHIFT) - SHIFT` rounds `v` to the nearest integer (ties to even) for
/// `|v| < 2^51`, and the low bits of `v + SHIFT` hold that integer.
const SHIFT: f64 = 6_755_399_441_055_744.0;
const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
/// pi/2 = P1 + P2 + P3: the first 33 bits, the next 33, the next 53.
const P1: f64 = 1.570_796_326_734_125_614_17e0;
const P2: f64 = 6.077_100_506_303_965_976_60e-11;
const P3: f64 = 2.022_266_248_795_950_631_54e-21;
// fdlibm __kernel_sin / __kernel_cos on [-pi/4, pi/4].
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// (sin x, cos x) for `|x| < REDUCED_MAX`, branch-free (a NaN or a larger `|x|` gives
/// garbage, which the public functions replace).
#[inline(always)]
fn reduced(x: f64) -> (f64, f64) {
    let shifted = x * TWO_OVER_PI + SHIFT;
    let n = shifted - SHIFT;
    let quadrant = shifted.to_bits() & 3;
    let y = ((x - n * P1) - n * P2) - n * P3;
    let z = y * y;
    let w = z * z;
    // sin y
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let s = y + z * y * (S1 + z * r);
    // cos y
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_minus = 1.0 - hz;
    let c = one_minus + (((1.0 - one_minus) - hz) + z * r);
    // x = n pi/2 + y: by n mod 4, sin x is sin y, cos y, -sin y, -cos y and cos x is
    // cos y, -sin y, -cos y, sin y. The choice and the signs are bit operations (a negation
    // flips the sign bit), so that four lanes of them run as f64x4 arithmetic too.
    let odd = 0u64.wrapping_sub(quadrant & 1);
    let (s, c) = (s.to_bits(), c.to_bits());
    let a = (c & odd) | (s & !odd);
    let b = (s & odd) | (c & !odd);
    let sin_sign = (quadrant & 2) << 62;
    let cos_sign = ((quadrant + 1) & 2) << 62;
    (f64::from_bits(a ^ sin_sign), f64::from_bits(b ^ cos_sign))
}

/// Whether all four arguments lie in the exactly reduced range (one test of the four, no
/// early exit, so that it runs as one f64x4 comparison).
#[inline(always)]
fn all_reduced(x: &[f64; 4]) -> bool {
    x.iter().fold(true, |ok, v| ok & (v.abs() < REDUCED_MAX))
}

/// The plant's sine of `x`.
#[inline]
pub fn sin(x: f64) -> f64 {
    if x.abs() < REDUCED_MAX {
        reduced(x).0
    } else {
        x.sin()
    }
}

/// The plant's sine and cosine of `x`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() < REDUCED_MAX {
        reduced(x)
    } else {
        (x.sin(), x.cos())
    }
}

/// [`sin`] of four arguments at once, bit for bit.
#[inline(always)]
pub fn sin4(x: &[f64; 4]) -> [f64; 4] {
    // One test for the four (the common case, every tether shorter than 1e5 m), so that the
    // arithmetic runs as one f64x4 stream; the C library's call stays out of it.
    if !all_reduced(x) {
        return x.map(sin_each);
    }
    let mut out = [0.0; 4];
    for l in 0..4 {
        out[l] = reduced(x[l]).0;
    }
    out
}

/// [`sin_cos`] of four arguments at once, bit for bit: `(sines, cosines)`.
#[inline(always)]
pub fn sin_cos4(x: &[f64; 4]) -> ([f64; 4], [f64; 4]) {
    if !all_reduced(x) {
        let each = x.map(sin_cos_each);
        return (each.map(|sc| sc.0), each.map(|sc| sc.1));
    }
    let (mut s, mut c) = ([0.0; 4], [0.0; 4]);
    for l in 0..4 {
        (s[l], c[l]) = reduced(x[l]);
    }
    (s, c)
}

/// [`sin`] of a lane of [`sin4`] outside the reduced range, out of the f64x4 stream.
#[cold]
#[inline(never)]
fn sin_each(x: f64) -> f64 {
    sin(x)
}

/// [`sin_cos`] of a lane of [`sin_cos4`] outside the reduced range.
#[cold]
#[inline(never)]
fn sin_cos_each(x: f64) -> (f64, f64) {
    sin_cos(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Units in the last place between `a` and `b` (same sign assumed).
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    fn arguments() -> impl Iterator<Item = f64> {
        // A fixed xorshift stream over |x| < 1e5, denser near the tether lengths flown.
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        (0..1_000_000).map(move |k| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            let span = if k % 4 == 0 { 1.0e5 } else { 200.0 };
            (2.0 * u - 1.0) * span
        })
    }

    #[test]
    fn within_two_ulps_of_the_c_library_sine_and_cosine() {
        for (x, (ours, libm)) in arguments().flat_map(|x| {
            let (s, c) = sin_cos(x);
            assert_eq!(s.to_bits(), sin(x).to_bits(), "sin_cos({x:e}).0 is sin");
            [(x, (s, x.sin())), (x, (c, x.cos()))]
        }) {
            let u = if ours.signum() == libm.signum() {
                ulps(ours, libm)
            } else {
                u64::MAX
            };
            // Right at a zero of the sine the last bits are the reduction's: there the absolute
            // error is what is bounded.
            let close = (ours - libm).abs() <= 1e-25;
            assert!(
                u <= 2 || close,
                "at {x:e}: {ours:e} against {libm:e} ({u} ulps)"
            );
        }
        for x in [0.0, -0.0, 1e-300, 5e-324, 1.0, 100.0, -100.0] {
            assert!(ulps(sin(x), x.sin()) <= 1, "sin({x:e})");
        }
    }

    #[test]
    fn outside_the_reduced_range_it_is_the_c_library_sine() {
        for x in [
            1.0e5,
            -1.0e5,
            3.0e7,
            1.0e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(sin(x).to_bits(), x.sin().to_bits(), "sin({x:e})");
            assert_eq!(sin_cos(x).1.to_bits(), x.cos().to_bits(), "cos({x:e})");
        }
        assert!(sin(f64::NAN).is_nan());
    }

    #[test]
    fn four_at_once_equal_four_alone_bit_for_bit() {
        let xs: Vec<f64> = arguments()
            .take(40_000)
            .chain([f64::NAN, 2.0e5, -0.0, 0.0])
            .collect();
        for c in xs.chunks_exact(4) {
            let x = [c[0], c[1], c[2], c[3]];
            let four = sin4(&x);
            let (s4, c4) = sin_cos4(&x);
            for l in 0..4 {
                assert_eq!(four[l].to_bits(), sin(c[l]).to_bits(), "sin({:e})", c[l]);
                let (s, co) = sin_cos(c[l]);
                assert_eq!(s4[l].to_bits(), s.to_bits(), "sin_cos({:e}).0", c[l]);
                assert_eq!(c4[l].to_bits(), co.to_bits(), "sin_cos({:e}).1", c[l]);
            }
        }
    }
}
