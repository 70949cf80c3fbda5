use super::*;
use crate::rng::Rng;

fn random(n: usize, rng: &mut Rng) -> Vec<f32> {
    (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect()
}

/// The reference: one f64 dot product per element.
fn reference(a: View, b: View, c0: Option<&[f32]>) -> Vec<f64> {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let mut c = vec![0.0f64; m * n];
    for i in 0..m {
        for j in 0..n {
            let mut s = c0.map_or(0.0, |c0| c0[i * n + j] as f64);
            for p in 0..k {
                s += a.at(i, p) as f64 * b.at(p, j) as f64;
            }
            c[i * n + j] = s;
        }
    }
    c
}

/// The shapes the networks use (batch x in x out in all three products of a layer), the
/// edges of every tile and depth block, and transposed operands.
const SHAPES: [(usize, usize, usize); 11] = [
    (3, 64, 40),
    (5, 20, 33),
    (256, 256, 256),
    (256, 21, 256),
    (256, 256, 1),
    (256, 1, 256),
    (1, 18, 64),
    (13, 129, 33),
    (7, 300, 17),
    (64, 64, 12),
    (255, 42, 6),
];

#[test]
fn every_kernel_gives_the_same_bits_and_the_f64_products_to_rounding() {
    let mut rng = Rng::seeded(3);
    let isas = Isa::available();
    for (m, k, n) in SHAPES {
        for (ta, tb) in [(false, false), (true, false), (false, true)] {
            let ad = random(m * k, &mut rng);
            let bd = random(k * n, &mut rng);
            let a = if ta {
                View::transposed(&ad, k, m)
            } else {
                View::rows(&ad, m, k)
            };
            let b = if tb {
                View::transposed(&bd, n, k)
            } else {
                View::rows(&bd, k, n)
            };
            let c0 = random(m * n, &mut rng);
            for accumulate in [false, true] {
                let want = reference(a, b, accumulate.then_some(&c0[..]));
                let mut first: Option<Vec<f32>> = None;
                for &isa in &isas {
                    let mut c = c0.clone();
                    gemm_with(isa, &mut c, n, a, b, accumulate);
                    for (i, (got, want)) in c.iter().zip(&want).enumerate() {
                        // k roundings of terms below 1 each, plus the start value.
                        let tol = 2.0 * (k as f64 + 2.0) * f32::EPSILON as f64;
                        assert!(
                            (*got as f64 - want).abs() <= tol,
                            "{isa:?} {m}x{k}x{n} ({ta}, {tb}, {accumulate}) [{i}]: {got} vs {want}"
                        );
                    }
                    match &first {
                        None => first = Some(c),
                        Some(f) => assert!(
                            f.iter().zip(&c).all(|(x, y)| x.to_bits() == y.to_bits()),
                            "{isa:?} differs from {:?} at {m}x{k}x{n} ({ta}, {tb}, {accumulate})",
                            isas[0]
                        ),
                    }
                }
            }
        }
    }
}

/// Splitting a product into row blocks or column blocks (what two threads do) gives the
/// bits of the whole product.
#[test]
fn a_product_split_by_rows_or_columns_gives_the_same_bits() {
    let mut rng = Rng::seeded(5);
    let (m, k, n) = (256, 200, 96);
    let ad = random(m * k, &mut rng);
    let bd = random(k * n, &mut rng);
    let (a, b) = (View::rows(&ad, m, k), View::rows(&bd, k, n));
    let mut whole = vec![0.0f32; m * n];
    gemm(&mut whole, n, a, b, false);
    let mut by_rows = vec![0.0f32; m * n];
    let (top, bottom) = by_rows.split_at_mut(100 * n);
    gemm(top, n, View::rows(&ad[..100 * k], 100, k), b, false);
    gemm(bottom, n, View::rows(&ad[100 * k..], m - 100, k), b, false);
    assert_eq!(whole, by_rows);
    let mut by_cols = vec![0.0f32; m * n];
    let left = View { cols: 40, ..b };
    let right = View {
        data: &bd[40..],
        cols: n - 40,
        ..b
    };
    gemm(&mut by_cols, n, a, left, false);
    gemm(&mut by_cols[40..], n, a, right, false);
    assert_eq!(whole, by_cols);
}
