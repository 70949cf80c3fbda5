//! The matrix products of the trainer's networks: `C += A B` (or `C = A B`) for the small,
//! dense f32 shapes of SAC (batch 256, layers of up to a few hundred units).
//!
//! Every element of `C` is one fused multiply-add chain over `k` in ascending order, started
//! from `C` (or from 0): `c = fma(a[i][k], b[k][j], c)` for k = 0, 1, .. Blocking, the tile an
//! element falls in and the instruction set only decide how many of these chains run at once,
//! never their order, so the AVX-512, AVX2 + FMA and portable kernels give the same bits, and
//! splitting a product by rows or columns (what the two-thread update does) changes nothing.
//! `tests::every_kernel_gives_the_same_bits_and_the_f64_products_to_rounding` checks it.
//!
//! The kernels are the GotoBLAS scheme: `k` in blocks of [`KC`]; `A` packed into panels of
//! `MR` rows by plain copies (`[MR][KC]`, each row a copy of the matrix row at a stride the
//! kernel knows at compile time, or `[k][MR]` for a transposed matrix); `B` read in place when its rows are contiguous, else packed into panels of
//! `NR` columns (`[k][NR]`, zero past the edge); a register-tiled micro-kernel per `MR x NR`
//! tile of `C` (masked at the edges), a `B` panel (16 KB) staying in L1 while the `A` panels
//! stream past it. The packing buffers are per thread and reused, so a product allocates
//! nothing once warm.
use std::cell::RefCell;

/// A read-only strided view of a `rows x cols` f32 matrix: element (i, j) is
/// `data[i * rs + j * cs]`.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
    pub cs: usize,
}

impl<'a> View<'a> {
    /// A row-major `rows x cols` matrix.
    pub fn rows(data: &'a [f32], rows: usize, cols: usize) -> View<'a> {
        View {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose of a row-major `rows x cols` matrix (a `cols x rows` view).
    pub fn transposed(data: &'a [f32], rows: usize, cols: usize) -> View<'a> {
        View {
            data,
            rows: cols,
            cols: rows,
            rs: 1,
            cs: cols,
        }
    }

    /// Checks that every element lies inside `data`.
    fn check(&self, what: &str) {
        if self.rows > 0 && self.cols > 0 {
            let last = (self.rows - 1) * self.rs + (self.cols - 1) * self.cs;
            assert!(
                last < self.data.len(),
                "gemm: {what} view {}x{} (strides {}, {}) runs past its {} values",
                self.rows,
                self.cols,
                self.rs,
                self.cs,
                self.data.len()
            );
        }
    }

    #[inline(always)]
    fn at(&self, i: usize, j: usize) -> f32 {
        self.data[i * self.rs + j * self.cs]
    }
}

/// Depth of one block: a `KC x NR` panel of `B` is 16 KB with AVX-512 (half of L1), and the
/// row stride of the packed `A` panels.
pub const KC: usize = 128;

/// `C[m x n] (row-major, row stride ldc) = (accumulate ? C : 0) + A B`, `A` m x k, `B` k x n.
pub fn gemm(c: &mut [f32], ldc: usize, a: View, b: View, accumulate: bool) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(b.rows, k, "gemm: A is {m}x{k} but B has {} rows", b.rows);
    assert!(ldc >= n, "gemm: row stride {ldc} below {n} columns");
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        c.len() >= (m - 1) * ldc + n,
        "gemm: C of {} values cannot hold {m}x{n} at row stride {ldc}",
        c.len()
    );
    a.check("A");
    b.check("B");
    if k == 0 {
        if !accumulate {
            for row in c.chunks_mut(ldc).take(m) {
                row[..n].fill(0.0);
            }
        }
        return;
    }
    let isa = FORCE.with(|f| f.get()).unwrap_or_else(Isa::detect);
    let (mr, nr) = isa.tile(m);
    PACKS.with(|p| {
        let mut p = p.borrow_mut();
        let Packs { a: pa, b: pb } = &mut *p;
        let mut k0 = 0;
        while k0 < k {
            let kc = KC.min(k - k0);
            // Later depth blocks continue the chains the earlier ones left in C.
            let acc = accumulate || k0 > 0;
            // A row-major B is read in place; any other is packed into row-major panels.
            let direct = b.cs == 1;
            if !direct {
                pack_b(pb, b, k0, kc, nr);
            }
            let depth_major = pack_a(pa, a, k0, kc, mr);
            for jp in 0..n.div_ceil(nr) {
                let j0 = jp * nr;
                let nn = nr.min(n - j0);
                let (bp, ldb) = if direct {
                    (&b.data[k0 * b.rs + j0..], b.rs)
                } else {
                    (&pb[jp * kc * nr..(jp + 1) * kc * nr], nr)
                };
                for ip in 0..m.div_ceil(mr) {
                    let i0 = ip * mr;
                    let mm = mr.min(m - i0);
                    let ap = &pa[ip * mr * KC..(ip + 1) * mr * KC];
                    let tile = &mut c[i0 * ldc + j0..];
                    let panel = Panel {
                        depth_major,
                        kc,
                        mr,
                        a: ap,
                        b: bp,
                        ldb,
                        mm,
                        nn,
                    };
                    // SAFETY: `isa` was detected on this CPU (or forced by a test on it); `ap`
                    // holds mr rows of KC for the tile of `isa.tile(m)`; `bp` holds kc rows of
                    // nn values at stride ldb (B's own rows, inside it by `b.check`, or a packed
                    // panel); `tile` starts at (i0, j0) and the kernel touches only rows < mm and
                    // columns < nn of it at stride ldc, inside `c` by the assert above.
                    unsafe { isa.kernel(&panel, tile, ldc, acc) };
                }
            }
            k0 += kc;
        }
    });
}

/// The packing buffers of one thread.
struct Packs {
    a: Vec<f32>,
    b: Vec<f32>,
}

thread_local! {
    static PACKS: RefCell<Packs> = const { RefCell::new(Packs { a: Vec::new(), b: Vec::new() }) };
}

/// `dst[c * ds + r] = src[r * ss + c]` for r < rows, c < cols, in 4 x 4 blocks.
fn transpose(src: &[f32], ss: usize, rows: usize, cols: usize, dst: &mut [f32], ds: usize) {
    if rows == 0 || cols == 0 {
        return;
    }
    assert!(
        (rows - 1) * ss + cols <= src.len(),
        "transpose: source too short"
    );
    assert!(
        (cols - 1) * ds + rows <= dst.len(),
        "transpose: destination too short"
    );
    let (r4, c4) = (rows / 4 * 4, cols / 4 * 4);
    for r in (0..r4).step_by(4) {
        for c in (0..c4).step_by(4) {
            // SAFETY: r + 3 < rows and c + 3 < cols, so every read is at most
            // (rows - 1) * ss + cols - 1 and every write at most (cols - 1) * ds + rows - 1,
            // inside the slices by the asserts above.
            unsafe {
                transpose4(
                    src.as_ptr().add(r * ss + c),
                    ss,
                    dst.as_mut_ptr().add(c * ds + r),
                    ds,
                )
            };
        }
    }
    for r in 0..rows {
        let c_from = if r < r4 { c4 } else { 0 };
        for c in c_from..cols {
            dst[c * ds + r] = src[r * ss + c];
        }
    }
}

/// One 4 x 4 block of [`transpose`].
///
/// # Safety
/// `src + i * ss + j` and `dst + j * ds + i` must be valid for i, j < 4.
#[inline(always)]
unsafe fn transpose4(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of x86-64; the pointers are valid by the contract.
    unsafe {
        use std::arch::x86_64::*;
        let r0 = _mm_loadu_ps(src);
        let r1 = _mm_loadu_ps(src.add(ss));
        let r2 = _mm_loadu_ps(src.add(2 * ss));
        let r3 = _mm_loadu_ps(src.add(3 * ss));
        let t0 = _mm_unpacklo_ps(r0, r1);
        let t1 = _mm_unpacklo_ps(r2, r3);
        let t2 = _mm_unpackhi_ps(r0, r1);
        let t3 = _mm_unpackhi_ps(r2, r3);
        _mm_storeu_ps(dst, _mm_movelh_ps(t0, t1));
        _mm_storeu_ps(dst.add(ds), _mm_movehl_ps(t1, t0));
        _mm_storeu_ps(dst.add(2 * ds), _mm_movelh_ps(t2, t3));
        _mm_storeu_ps(dst.add(3 * ds), _mm_movehl_ps(t3, t2));
    }
    #[cfg(not(target_arch = "x86_64"))]
    for j in 0..4 {
        for i in 0..4 {
            // SAFETY: as above.
            unsafe { *dst.add(j * ds + i) = *src.add(i * ss + j) };
        }
    }
}

/// `dst.copy_from_slice(src)` for the short runs of packing, without a call to memcpy.
#[inline(always)]
fn copy_run(dst: &mut [f32], src: &[f32]) {
    let (d8, s8) = (dst.chunks_exact_mut(8), src.chunks_exact(8));
    let (dr, sr) = (d8.len() * 8, s8.len() * 8);
    for (d, s) in d8.zip(s8) {
        let s: &[f32; 8] = s.try_into().expect("chunks of 8");
        d.copy_from_slice(s);
    }
    for (d, s) in dst[dr..].iter_mut().zip(&src[sr..]) {
        *d = *s;
    }
}

/// Packs depth rows `k0..k0 + kc` of `B` into panels of `nr` columns: panel `jp` holds, for each
/// depth index, `nr` consecutive values (zero past the matrix edge).
fn pack_b(buf: &mut Vec<f32>, b: View, k0: usize, kc: usize, nr: usize) {
    let n = b.cols;
    let panels = n.div_ceil(nr);
    let len = panels * kc * nr;
    if buf.len() < len {
        buf.resize(len, 0.0);
    }
    for jp in 0..panels {
        let j0 = jp * nr;
        let nn = nr.min(n - j0);
        let dst = &mut buf[jp * kc * nr..(jp + 1) * kc * nr];
        if nn < nr {
            dst.fill(0.0);
        }
        if b.cs == 1 {
            for (d, row) in dst.chunks_exact_mut(nr).enumerate() {
                let s = (k0 + d) * b.rs + j0;
                copy_run(&mut row[..nn], &b.data[s..s + nn]);
            }
        } else if b.rs == 1 {
            // Column j of B is a contiguous run over the depth (B is a transposed matrix).
            transpose(&b.data[j0 * b.cs + k0..], b.cs, nn, kc, dst, nr);
        } else {
            for (d, row) in dst.chunks_exact_mut(nr).enumerate() {
                for (j, slot) in row[..nn].iter_mut().enumerate() {
                    *slot = b.at(k0 + d, j0 + j);
                }
            }
        }
    }
}

/// `dst[d * N..(d + 1) * N] = data[src(d)..src(d) + N]` for d < kc: a depth-major panel of
/// full columns, copied N values at a time without a call to memcpy.
#[inline(always)]
fn copy_columns<const N: usize>(
    dst: &mut [f32],
    data: &[f32],
    kc: usize,
    src: impl Fn(usize) -> usize,
) {
    for (d, col) in dst.chunks_exact_mut(N).take(kc).enumerate() {
        let s = src(d);
        let from: &[f32; N] = data[s..s + N].try_into().expect("N values");
        let to: &mut [f32; N] = col.try_into().expect("N values");
        *to = *from;
    }
}

/// Packs depth columns `k0..k0 + kc` of `A` into panels of `mr` rows (zero past the matrix
/// edge), each a plain copy of A's contiguous runs: row by row at stride [`KC`] when A's rows
/// are contiguous (`[mr][KC]`), depth index by depth index (`[kc][mr]`, "depth-major") when
/// its columns are (a transposed matrix). Returns whether the panels are depth-major.
fn pack_a(buf: &mut Vec<f32>, a: View, k0: usize, kc: usize, mr: usize) -> bool {
    let m = a.rows;
    let panels = m.div_ceil(mr);
    let len = panels * mr * KC;
    if buf.len() < len {
        buf.resize(len, 0.0);
    }
    let depth_major = a.cs != 1 && a.rs == 1;
    for ip in 0..panels {
        let i0 = ip * mr;
        let mm = mr.min(m - i0);
        let dst = &mut buf[ip * mr * KC..(ip + 1) * mr * KC];
        if depth_major {
            let src = |d: usize| (k0 + d) * a.cs + i0;
            match (mm == mr, mr) {
                (true, 12) => copy_columns::<12>(dst, a.data, kc, src),
                (true, 6) => copy_columns::<6>(dst, a.data, kc, src),
                (true, 4) => copy_columns::<4>(dst, a.data, kc, src),
                _ => {
                    for (d, col) in dst.chunks_exact_mut(mr).take(kc).enumerate() {
                        let s = src(d);
                        col[..mm].copy_from_slice(&a.data[s..s + mm]);
                        col[mm..].fill(0.0);
                    }
                }
            }
            continue;
        }
        for row in dst.chunks_exact_mut(KC).skip(mm) {
            row[..kc].fill(0.0);
        }
        for (i, row) in dst.chunks_exact_mut(KC).take(mm).enumerate() {
            if a.cs == 1 {
                let s = (i0 + i) * a.rs + k0;
                row[..kc].copy_from_slice(&a.data[s..s + kc]);
            } else {
                for (d, slot) in row[..kc].iter_mut().enumerate() {
                    *slot = a.at(i0 + i, k0 + d);
                }
            }
        }
    }
    depth_major
}

/// The instruction set the kernels run with, detected once per call (cheap: a cached cpuid).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    #[cfg(target_arch = "x86_64")]
    Avx512,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    Portable,
}

impl Isa {
    pub fn detect() -> Isa {
        Isa::available()[0]
    }

    /// Every instruction set this CPU runs, the fastest first.
    pub fn available() -> Vec<Isa> {
        let mut v = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                v.push(Isa::Avx512);
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                v.push(Isa::Avx2);
            }
        }
        v.push(Isa::Portable);
        v
    }

    /// (MR, NR): the register tile for a product of `m` rows (a short tile for one or a few
    /// observations, whose extra rows would be wasted work).
    fn tile(self, m: usize) -> (usize, usize) {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if m <= x86::MR512_SHORT => (x86::MR512_SHORT, x86::NR512),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => (x86::MR512, x86::NR512),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if m <= x86::MR256_SHORT => (x86::MR256_SHORT, x86::NR256),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => (x86::MR256, x86::NR256),
            Isa::Portable => (portable::MR, portable::NR),
        }
    }

    /// One tile: `C[mm x nn] = (acc ? C : 0) + A_panel B_panel` (see [`Panel`]).
    ///
    /// # Safety
    /// `self` must be supported by this CPU and `p.mr` be a tile height of [`Isa::tile`] for
    /// it; `p.a` holds `mr * KC` values, `kc <= KC`; `p.b[d * ldb + j]` is in bounds for
    /// d < kc, j < nn (nn <= NR); `c[i * ldc + j]` is in bounds for i < mm, j < nn.
    #[inline]
    unsafe fn kernel(self, p: &Panel, c: &mut [f32], ldc: usize, acc: bool) {
        // SAFETY (every arm): the caller's contract is the kernels'; `mr` selects the kernel
        // of the tile height the panel was packed with.
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if p.mr == x86::MR512_SHORT => unsafe {
                x86::kernel512::<{ x86::MR512_SHORT }>(p, c, ldc, acc)
            },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { x86::kernel512::<{ x86::MR512 }>(p, c, ldc, acc) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if p.mr == x86::MR256_SHORT => unsafe {
                x86::kernel256::<{ x86::MR256_SHORT }>(p, c, ldc, acc)
            },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { x86::kernel256::<{ x86::MR256 }>(p, c, ldc, acc) },
            Isa::Portable => portable::kernel(p, c, ldc, acc),
        }
    }
}

/// The operands of one tile: `mm` (of `mr`) packed rows of `A` (`a[i * KC + d]`, or
/// `a[d * mr + i]` when `depth_major`), `kc` rows of `nn` (at most NR) columns of `B` at
/// stride `ldb` (`b[d * ldb + j]`).
struct Panel<'a> {
    depth_major: bool,
    kc: usize,
    mr: usize,
    a: &'a [f32],
    b: &'a [f32],
    ldb: usize,
    mm: usize,
    nn: usize,
}

impl Panel<'_> {
    /// The tile's depth, rows, columns and B stride, checked against a micro-kernel of `mr`
    /// rows and `nr` columns: the bounds its unchecked loads rely on (panics otherwise).
    fn tile(&self, mr: usize, nr: usize) -> (usize, usize, usize, usize) {
        let (kc, mm, nn, ldb) = (self.kc, self.mm, self.nn, self.ldb);
        assert!(kc <= KC && mm <= mr && nn <= nr && self.a.len() >= mr * KC);
        assert!(kc == 0 || self.b.len() >= (kc - 1) * ldb + nn);
        (kc, mm, nn, ldb)
    }
}

/// [`gemm`] forced onto one instruction set (the tests compare them).
pub fn gemm_with(isa: Isa, c: &mut [f32], ldc: usize, a: View, b: View, accumulate: bool) {
    FORCE.with(|f| f.set(Some(isa)));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        gemm(c, ldc, a, b, accumulate)
    }));
    FORCE.with(|f| f.set(None));
    if let Err(e) = r {
        std::panic::resume_unwind(e);
    }
}

thread_local! {
    static FORCE: std::cell::Cell<Option<Isa>> = const { std::cell::Cell::new(None) };
}

mod portable {
    use super::KC;

    pub const MR: usize = 4;
    pub const NR: usize = 8;

    pub fn kernel(p: &super::Panel, c: &mut [f32], ldc: usize, acc: bool) {
        let (mm, nn) = (p.mm, p.nn);
        let mut t = [[0.0f32; NR]; MR];
        if acc {
            for (i, row) in t.iter_mut().enumerate().take(mm) {
                row[..nn].copy_from_slice(&c[i * ldc..i * ldc + nn]);
            }
        }
        for d in 0..p.kc {
            let bp = &p.b[d * p.ldb..d * p.ldb + nn];
            for (i, row) in t.iter_mut().enumerate() {
                let av = if p.depth_major {
                    p.a[d * p.mr + i]
                } else {
                    p.a[i * KC + d]
                };
                for (x, bv) in row.iter_mut().zip(bp) {
                    *x = av.mul_add(*bv, *x);
                }
            }
        }
        for (i, row) in t.iter().enumerate().take(mm) {
            c[i * ldc..i * ldc + nn].copy_from_slice(&row[..nn]);
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86;

#[cfg(test)]
mod tests;
