//! The Hungarian assignment against brute force over every injective map.

use d3fields_core::assignment::assign;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The least total cost over every injective map of the smaller side into
/// the larger, with forbidden (infinite) pairs left out of a map.
fn brute_force(costs: &[f64], rows: usize, cols: usize) -> (usize, f64) {
    fn go(
        r: usize,
        rows: usize,
        cols: usize,
        costs: &[f64],
        used: &mut Vec<bool>,
        acc: (usize, f64),
        best: &mut (usize, f64),
    ) {
        if r == rows {
            // More pairs matched beats fewer; then the lower cost.
            if acc.0 > best.0 || (acc.0 == best.0 && acc.1 < best.1) {
                *best = acc;
            }
            return;
        }
        let mut any = false;
        for c in 0..cols {
            if !used[c] && costs[r * cols + c].is_finite() {
                any = true;
                used[c] = true;
                go(r + 1, rows, cols, costs, used, (acc.0 + 1, acc.1 + costs[r * cols + c]), best);
                used[c] = false;
            }
        }
        if !any || rows > cols {
            go(r + 1, rows, cols, costs, used, acc, best);
        }
    }
    let mut best = (0, f64::INFINITY);
    go(0, rows, cols, costs, &mut vec![false; cols], (0, 0.0), &mut best);
    best
}

#[test]
fn hungarian_matches_brute_force_on_random_rectangular_costs() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..300 {
        let (rows, cols) = (rng.random_range(1..=5), rng.random_range(1..=5));
        let costs: Vec<f64> = (0..rows * cols)
            .map(|_| if rng.random_bool(0.15) { f64::INFINITY } else { rng.random_range(0.0..10.0) })
            .collect();
        let a = assign(&costs, rows, cols).unwrap();
        let (pairs, best) = brute_force(&costs, rows, cols);
        assert_eq!(a.assigned(), pairs, "{rows}×{cols} {costs:?}");
        assert!((a.total_cost - best).abs() < 1e-6 * best.max(1.0), "{} vs {best}", a.total_cost);
        let mut used: Vec<usize> = a.row_to_column.iter().flatten().copied().collect();
        used.sort_unstable();
        used.dedup();
        assert_eq!(used.len(), a.assigned(), "a column used twice");
    }
}

#[test]
fn the_assignment_follows_the_order_of_rows_and_columns() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (rows, cols) = (4, 4);
    let costs: Vec<f64> = (0..16).map(|_| rng.random_range(0.0..10.0)).collect();
    let a = assign(&costs, rows, cols).unwrap();
    // Reverse the rows and rotate the columns: the pairs are the same pairs.
    let perm_c = [2usize, 3, 0, 1];
    let permuted: Vec<f64> = (0..16).map(|k| costs[(rows - 1 - k / 4) * cols + perm_c[k % 4]]).collect();
    let b = assign(&permuted, rows, cols).unwrap();
    for r in 0..rows {
        let c_b = b.row_to_column[rows - 1 - r].unwrap();
        assert_eq!(a.row_to_column[r], Some(perm_c[c_b]));
    }
    assert!((a.total_cost - b.total_cost).abs() < 1e-9);
}

#[test]
fn bad_costs_are_errors_naming_them() {
    for bad in [f64::NAN, -1.0, f64::NEG_INFINITY] {
        let err = assign(&[bad, 1.0, 1.0, 1.0], 2, 2).unwrap_err();
        assert!(err.to_string().contains("costs"), "{err}");
    }
    assert!(assign(&[1.0; 3], 2, 2).is_err());
    assert!(assign(&[], 2000, 0).is_err());
    assert_eq!(assign(&[], 0, 3).unwrap().row_to_column, Vec::<Option<usize>>::new());
}
