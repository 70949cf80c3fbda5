//! The x86-64 micro-kernels of [`super::gemm`]: AVX-512 and AVX2 + FMA register tiles.
use super::{Panel, KC};
use std::arch::x86_64::*;

/// Calls the micro-kernel `body` specialised for a full or an edge tile (`full`) and for the
/// A panel's layout.
macro_rules! by_tile {
    ($body:ident, $mr:ident, $full:expr, $p:ident, $c:ident, $ldc:ident, $acc:ident) => {
        match ($full, $p.depth_major) {
            (true, false) => $body::<$mr, true, false>($p, $c, $ldc, $acc),
            (false, false) => $body::<$mr, false, false>($p, $c, $ldc, $acc),
            (true, true) => $body::<$mr, true, true>($p, $c, $ldc, $acc),
            (false, true) => $body::<$mr, false, true>($p, $c, $ldc, $acc),
        }
    };
}

pub const MR512: usize = 12;
pub const MR512_SHORT: usize = 4;
pub const NR512: usize = 32;
pub const MR256: usize = 6;
pub const MR256_SHORT: usize = 2;
pub const NR256: usize = 16;

/// # Safety
/// AVX-512F must be available; see [`super::Isa::kernel`] for the bounds.
#[target_feature(enable = "avx512f")]
pub unsafe fn kernel512<const MR: usize>(p: &Panel, c: &mut [f32], ldc: usize, acc: bool) {
    // SAFETY: the caller's contract.
    unsafe { by_tile!(kernel512_body, MR, p.nn == NR512, p, c, ldc, acc) }
}

/// [`kernel512`] for a full (`FULL`) or a masked edge tile, on row-major or depth-major
/// (`DM`) A panels.
///
/// # Safety
/// As [`kernel512`].
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn kernel512_body<const MR: usize, const FULL: bool, const DM: bool>(
    p: &Panel,
    c: &mut [f32],
    ldc: usize,
    acc: bool,
) {
    let (kc, mm, nn, ldb) = p.tile(MR, NR512);
    let m0: __mmask16 = if nn >= 16 {
        0xffff
    } else {
        ((1u32 << nn) - 1) as u16
    };
    let m1: __mmask16 = if nn >= 32 {
        0xffff
    } else if nn > 16 {
        ((1u32 << (nn - 16)) - 1) as u16
    } else {
        0
    };
    let cp = c.as_mut_ptr();
    let mut t = [[_mm512_setzero_ps(); 2]; MR];
    if acc {
        for (i, row) in t.iter_mut().enumerate().take(mm) {
            // SAFETY: row i < mm, columns masked to < nn: inside `c` by the contract.
            unsafe {
                row[0] = _mm512_maskz_loadu_ps(m0, cp.add(i * ldc));
                row[1] = _mm512_maskz_loadu_ps(m1, cp.add(i * ldc + 16));
            }
        }
    }
    let (ap, bp) = (p.a.as_ptr(), p.b.as_ptr());
    for d in 0..kc {
        // SAFETY: d < kc <= KC and i < MR, so i * KC + d and d * MR + i < MR * KC; B row
        // d holds nn values from d * ldb (asserted above), and a FULL tile has nn = 32.
        unsafe {
            let (b0, b1) = if FULL {
                (
                    _mm512_loadu_ps(bp.add(d * ldb)),
                    _mm512_loadu_ps(bp.add(d * ldb + 16)),
                )
            } else {
                (
                    _mm512_maskz_loadu_ps(m0, bp.add(d * ldb)),
                    _mm512_maskz_loadu_ps(m1, bp.add(d * ldb + 16)),
                )
            };
            for (i, row) in t.iter_mut().enumerate() {
                let av = _mm512_set1_ps(*ap.add(if DM { d * MR + i } else { i * KC + d }));
                row[0] = _mm512_fmadd_ps(av, b0, row[0]);
                row[1] = _mm512_fmadd_ps(av, b1, row[1]);
            }
        }
    }
    for (i, row) in t.iter().enumerate().take(mm) {
        // SAFETY: as for the loads.
        unsafe {
            _mm512_mask_storeu_ps(cp.add(i * ldc), m0, row[0]);
            _mm512_mask_storeu_ps(cp.add(i * ldc + 16), m1, row[1]);
        }
    }
}

/// An AVX2 lane mask of the first `n` (0..=8) lanes.
#[inline(always)]
fn mask256(n: usize) -> __m256i {
    const ALL: [i32; 16] = [-1, -1, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0];
    let n = n.min(8);
    // SAFETY: 8 - n + 8 <= 16 values read from ALL.
    unsafe { _mm256_loadu_si256(ALL.as_ptr().add(8 - n) as *const __m256i) }
}

/// # Safety
/// AVX2 and FMA must be available; see [`super::Isa::kernel`] for the bounds.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn kernel256<const MR: usize>(p: &Panel, c: &mut [f32], ldc: usize, acc: bool) {
    // SAFETY: the caller's contract.
    unsafe { by_tile!(kernel256_body, MR, p.nn == NR256, p, c, ldc, acc) }
}

/// [`kernel256`] for a full (`FULL`) or a masked edge tile, on row-major or depth-major
/// (`DM`) A panels.
///
/// # Safety
/// As [`kernel256`].
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn kernel256_body<const MR: usize, const FULL: bool, const DM: bool>(
    p: &Panel,
    c: &mut [f32],
    ldc: usize,
    acc: bool,
) {
    let (kc, mm, nn, ldb) = p.tile(MR, NR256);
    let m0 = mask256(nn);
    let m1 = mask256(nn.saturating_sub(8));
    let cp = c.as_mut_ptr();
    let mut t = [[_mm256_setzero_ps(); 2]; MR];
    if acc {
        for (i, row) in t.iter_mut().enumerate().take(mm) {
            // SAFETY: row i < mm, columns masked to < nn: inside `c` by the contract.
            unsafe {
                row[0] = _mm256_maskload_ps(cp.add(i * ldc), m0);
                row[1] = _mm256_maskload_ps(cp.add(i * ldc + 8), m1);
            }
        }
    }
    let (ap, bp) = (p.a.as_ptr(), p.b.as_ptr());
    for d in 0..kc {
        // SAFETY: d < kc <= KC and i < MR, so i * KC + d and d * MR + i < MR * KC; B row
        // d holds nn values from d * ldb (asserted above), and a FULL tile has nn = 16.
        unsafe {
            let (b0, b1) = if FULL {
                (
                    _mm256_loadu_ps(bp.add(d * ldb)),
                    _mm256_loadu_ps(bp.add(d * ldb + 8)),
                )
            } else {
                (
                    _mm256_maskload_ps(bp.add(d * ldb), m0),
                    _mm256_maskload_ps(bp.add(d * ldb + 8), m1),
                )
            };
            for (i, row) in t.iter_mut().enumerate() {
                let av = _mm256_set1_ps(*ap.add(if DM { d * MR + i } else { i * KC + d }));
                row[0] = _mm256_fmadd_ps(av, b0, row[0]);
                row[1] = _mm256_fmadd_ps(av, b1, row[1]);
            }
        }
    }
    for (i, row) in t.iter().enumerate().take(mm) {
        // SAFETY: as for the loads.
        unsafe {
            _mm256_maskstore_ps(cp.add(i * ldc), m0, row[0]);
            _mm256_maskstore_ps(cp.add(i * ldc + 8), m1, row[1]);
        }
    }
}
