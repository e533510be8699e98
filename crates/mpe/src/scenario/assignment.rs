//! Minimum-cost perfect matching of an n × n cost matrix (the Hungarian method with
//! potentials and shortest augmenting paths, O(n³)), which simple_formation and
//! simple_line use where mpe2 calls `scipy.optimize.linear_sum_assignment`. The optimal
//! matching of continuous random distances is unique with probability 1, so any exact solver
//! gives scipy's answer.

/// Reusable buffers of the solver (no allocation once sized).
#[derive(Clone, Debug, Default)]
pub struct Solver {
    /// Row potentials (1-based, index 0 is the virtual row).
    u: Vec<f64>,
    /// Column potentials.
    v: Vec<f64>,
    /// The row matched to each column (0 = none).
    col_row: Vec<usize>,
    /// The previous column on the shortest path.
    way: Vec<usize>,
    /// Shortest reduced distance to each column.
    min_to: Vec<f64>,
    /// Whether each column is in the tree.
    used: Vec<bool>,
    /// The row-major n × n cost matrix to solve (filled by the caller).
    pub cost: Vec<f64>,
    /// After [`Solver::solve`], the column matched to each row.
    pub row_col: Vec<usize>,
}

impl Solver {
    /// For each row of the row-major `n × n` matrix [`Solver::cost`], the column it is
    /// matched to in a minimum-cost perfect matching, written into [`Solver::row_col`].
    pub fn solve(&mut self, n: usize) {
        debug_assert_eq!(self.cost.len(), n * n);
        let cost = std::mem::take(&mut self.cost);
        let c = |i: usize, j: usize| cost[(i - 1) * n + (j - 1)];
        self.u.clear();
        self.u.resize(n + 1, 0.0);
        self.v.clear();
        self.v.resize(n + 1, 0.0);
        self.col_row.clear();
        self.col_row.resize(n + 1, 0);
        self.way.clear();
        self.way.resize(n + 1, 0);
        for i in 1..=n {
            self.col_row[0] = i;
            let mut j0 = 0;
            self.min_to.clear();
            self.min_to.resize(n + 1, f64::INFINITY);
            self.used.clear();
            self.used.resize(n + 1, false);
            loop {
                self.used[j0] = true;
                let i0 = self.col_row[j0];
                let mut delta = f64::INFINITY;
                let mut j1 = 0;
                for j in 1..=n {
                    if !self.used[j] {
                        let reduced = c(i0, j) - self.u[i0] - self.v[j];
                        if reduced < self.min_to[j] {
                            self.min_to[j] = reduced;
                            self.way[j] = j0;
                        }
                        if self.min_to[j] < delta {
                            delta = self.min_to[j];
                            j1 = j;
                        }
                    }
                }
                for j in 0..=n {
                    if self.used[j] {
                        self.u[self.col_row[j]] += delta;
                        self.v[j] -= delta;
                    } else {
                        self.min_to[j] -= delta;
                    }
                }
                j0 = j1;
                if self.col_row[j0] == 0 {
                    break;
                }
            }
            // augment along the path back to the virtual column
            loop {
                let j1 = self.way[j0];
                self.col_row[j0] = self.col_row[j1];
                j0 = j1;
                if j0 == 0 {
                    break;
                }
            }
        }
        self.row_col.clear();
        self.row_col.resize(n, 0);
        for j in 1..=n {
            if self.col_row[j] > 0 {
                self.row_col[self.col_row[j] - 1] = j - 1;
            }
        }
        self.cost = cost;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The minimum over all permutations, by brute force.
    fn brute(cost: &[f64], n: usize) -> f64 {
        fn go(cost: &[f64], n: usize, row: usize, used: &mut Vec<bool>) -> f64 {
            if row == n {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..n {
                if !used[j] {
                    used[j] = true;
                    best = best.min(cost[row * n + j] + go(cost, n, row + 1, used));
                    used[j] = false;
                }
            }
            best
        }
        go(cost, n, 0, &mut vec![false; n])
    }

    #[test]
    fn matches_brute_force_on_random_matrices() {
        let mut solver = Solver::default();
        let mut state = 0x1234_5678_u64;
        for n in 1..=6 {
            for _ in 0..50 {
                let cost: Vec<f64> = (0..n * n)
                    .map(|_| {
                        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                        (state >> 11) as f64 / (1u64 << 53) as f64
                    })
                    .collect();
                solver.cost.clone_from(&cost);
                solver.solve(n);
                let out = solver.row_col.clone();
                let mut seen = vec![false; n];
                for &j in &out {
                    assert!(!seen[j], "a column matched twice");
                    seen[j] = true;
                }
                let total: f64 = (0..n).map(|i| cost[i * n + out[i]]).sum();
                assert!((total - brute(&cost, n)).abs() < 1e-12, "n = {n}: {total} is not the minimum");
            }
        }
    }
}
