//! Tiny dense linear algebra for inverse kinematics: row-major matrices as slices, sizes known
//! at the call site (at most 6×7 here), so no dependency is needed.

/// Solves `a · x = b` for symmetric positive-definite `a` (n×n, row-major) by Cholesky
/// decomposition. Returns `None` if `a` is not positive definite.
pub fn solve_spd(a: &[f64], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    assert_eq!(a.len(), n * n, "matrix must be n×n for a right-hand side of length n");
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut sum = a[i * n + j];
            for k in 0..j {
                sum -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if sum <= 0.0 {
                    return None;
                }
                l[i * n + i] = sum.sqrt();
            } else {
                l[i * n + j] = sum / l[j * n + j];
            }
        }
    }
    // Forward substitution L y = b, then back substitution Lᵀ x = y.
    let mut y = vec![0.0; n];
    for i in 0..n {
        let s: f64 = (0..i).map(|k| l[i * n + k] * y[k]).sum();
        y[i] = (b[i] - s) / l[i * n + i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|k| l[k * n + i] * x[k]).sum();
        x[i] = (y[i] - s) / l[i * n + i];
    }
    Some(x)
}

/// Damped least squares: `Jᵀ (J Jᵀ + λ² I)⁻¹ e` for `j` of `rows × cols` (row-major).
/// Returns `None` only if the damped system is singular (λ = 0 and J rank-deficient).
pub fn damped_least_squares(j: &[f64], rows: usize, cols: usize, e: &[f64], lambda: f64) -> Option<Vec<f64>> {
    assert_eq!(j.len(), rows * cols);
    assert_eq!(e.len(), rows);
    let mut jjt = vec![0.0; rows * rows];
    for r in 0..rows {
        for c in 0..rows {
            jjt[r * rows + c] = (0..cols).map(|k| j[r * cols + k] * j[c * cols + k]).sum();
        }
        jjt[r * rows + r] += lambda * lambda;
    }
    let y = solve_spd(&jjt, e)?;
    Some((0..cols).map(|k| (0..rows).map(|r| j[r * cols + k] * y[r]).sum()).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_hand_worked_system() {
        // [4 2; 2 3] x = [2; 1]  =>  x = [0.5, 0]
        let x = solve_spd(&[4.0, 2.0, 2.0, 3.0], &[2.0, 1.0]).unwrap();
        assert!((x[0] - 0.5).abs() < 1e-12 && x[1].abs() < 1e-12, "{x:?}");
        assert!(solve_spd(&[1.0, 2.0, 2.0, 1.0], &[1.0, 1.0]).is_none(), "indefinite");
    }

    #[test]
    fn damped_least_squares_by_hand() {
        // J = [1 1] (1×2), e = [2], λ = 0: minimum-norm solution [1, 1].
        let dq = damped_least_squares(&[1.0, 1.0], 1, 2, &[2.0], 0.0).unwrap();
        assert!((dq[0] - 1.0).abs() < 1e-12 && (dq[1] - 1.0).abs() < 1e-12);
        // λ = 1: Jᵀ (2 + 1)⁻¹ 2 = [2/3, 2/3].
        let dq = damped_least_squares(&[1.0, 1.0], 1, 2, &[2.0], 1.0).unwrap();
        assert!((dq[0] - 2.0 / 3.0).abs() < 1e-12);
    }
}
