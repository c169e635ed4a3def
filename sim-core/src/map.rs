//! Validated lookup tables: one- and two-dimensional linear interpolation.
//!
//! Component maps (engine fuel, machine losses, storage voltage against state
//! of charge) are tables over strictly increasing grids. They are checked once
//! when built, so that a lookup inside the step loop is branch-light and cannot
//! fail. Lookups outside the grid clamp to the edge: a quasi-static model must
//! return a number at every operating point, and the limits that keep the
//! operating point inside the map are applied by the components themselves.

use crate::error::ParamError;

/// Checks that a grid has at least two points, all finite and strictly
/// increasing; names the first offending index.
pub fn check_grid(field: &str, grid: &[f64]) -> Result<(), ParamError> {
    if grid.len() < 2 {
        return Err(ParamError::new(
            field,
            format!("needs at least 2 points, got {}", grid.len()),
        ));
    }
    for (i, v) in grid.iter().enumerate() {
        if !v.is_finite() {
            return Err(ParamError::new(
                format!("{field}[{i}]"),
                format!("must be finite, got {v}"),
            ));
        }
        if i > 0 && *v <= grid[i - 1] {
            return Err(ParamError::new(
                format!("{field}[{i}]"),
                format!(
                    "grid must be strictly increasing, but {v} follows {}",
                    grid[i - 1]
                ),
            ));
        }
    }
    Ok(())
}

/// Bins of the uniform partition of an axis that [`Axis::locate`] jumps
/// through; with grids of tens of points a bin holds about one node, so
/// the lookup is O(1) instead of a binary search.
const BINS: usize = 64;

/// A strictly increasing grid with a bin table for constant-time location.
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    grid: Vec<f64>,
    /// Bins per unit of the axis: `BINS / (last - first)`.
    bins_per_unit: f64,
    /// `cell[k]`: the cell holding the left edge of bin `k` (the largest
    /// `i` with `grid[i] <= edge`, at most `n - 2`).
    cell: Vec<u32>,
}

impl Axis {
    /// `grid` must have passed [`check_grid`].
    fn new(grid: Vec<f64>) -> Self {
        let n = grid.len();
        let span = grid[n - 1] - grid[0];
        let bins_per_unit = BINS as f64 / span;
        let cell = (0..BINS)
            .map(|k| {
                let edge = grid[0] + k as f64 / bins_per_unit;
                let i = grid.partition_point(|g| *g <= edge).saturating_sub(1);
                i.min(n - 2) as u32
            })
            .collect();
        Self {
            grid,
            bins_per_unit,
            cell,
        }
    }

    /// Index of the cell `[grid[i], grid[i+1]]` holding `x` and the
    /// fraction of the way across it, clamped to the grid: the same cell a
    /// binary search finds, started from the bin's cell.
    #[inline]
    fn locate(&self, x: f64) -> (usize, f64) {
        let grid = &self.grid;
        let n = grid.len();
        // A NaN clamps to the first node rather than indexing below the grid.
        if x.is_nan() || x <= grid[0] {
            return (0, 0.0);
        }
        if x >= grid[n - 1] {
            return (n - 2, 1.0);
        }
        let k = (((x - grid[0]) * self.bins_per_unit) as usize).min(BINS - 1);
        let mut i = self.cell[k] as usize;
        // The bin's edge is at or below x, so x lies in this cell or one
        // to its right; rounding of the edge can put it one cell left.
        while i > 0 && grid[i] > x {
            i -= 1;
        }
        while i < n - 2 && grid[i + 1] <= x {
            i += 1;
        }
        (i, (x - grid[i]) / (grid[i + 1] - grid[i]))
    }
}

/// y(x) by linear interpolation over a strictly increasing grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1d {
    x: Axis,
    y: Vec<f64>,
}

impl Table1d {
    pub fn new(field: &str, x: Vec<f64>, y: Vec<f64>) -> Result<Self, ParamError> {
        check_grid(&format!("{field}.x"), &x)?;
        if y.len() != x.len() {
            return Err(ParamError::new(
                format!("{field}.y"),
                format!("has {} values for a grid of {}", y.len(), x.len()),
            ));
        }
        if let Some((i, v)) = y.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ParamError::new(
                format!("{field}.y[{i}]"),
                format!("must be finite, got {v}"),
            ));
        }
        Ok(Self { x: Axis::new(x), y })
    }

    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        let (i, t) = self.x.locate(x);
        self.y[i] + t * (self.y[i + 1] - self.y[i])
    }

    pub fn x(&self) -> &[f64] {
        &self.x.grid
    }

    pub fn y(&self) -> &[f64] {
        &self.y
    }

    /// The same table with every value multiplied by `factor`.
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            x: self.x.clone(),
            y: self.y.iter().map(|v| v * factor).collect(),
        }
    }
}

/// z(x, y) by bilinear interpolation; `z[i][j]` is the value at `(x[i], y[j])`.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2d {
    x: Axis,
    y: Axis,
    /// Row-major: `z[i * ny + j]`.
    z: Vec<f64>,
}

impl Table2d {
    pub fn new(
        field: &str,
        x: Vec<f64>,
        y: Vec<f64>,
        z: Vec<Vec<f64>>,
    ) -> Result<Self, ParamError> {
        check_grid(&format!("{field}.x"), &x)?;
        check_grid(&format!("{field}.y"), &y)?;
        if z.len() != x.len() {
            return Err(ParamError::new(
                format!("{field}.z"),
                format!("has {} rows for an x grid of {}", z.len(), x.len()),
            ));
        }
        let mut flat = Vec::with_capacity(x.len() * y.len());
        for (i, row) in z.iter().enumerate() {
            if row.len() != y.len() {
                return Err(ParamError::new(
                    format!("{field}.z[{i}]"),
                    format!("has {} values for a y grid of {}", row.len(), y.len()),
                ));
            }
            for (j, v) in row.iter().enumerate() {
                if !v.is_finite() {
                    return Err(ParamError::new(
                        format!("{field}.z[{i}][{j}]"),
                        format!("must be finite, got {v}"),
                    ));
                }
                flat.push(*v);
            }
        }
        Ok(Self {
            x: Axis::new(x),
            y: Axis::new(y),
            z: flat,
        })
    }

    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        let ny = self.y.grid.len();
        let (i, tx) = self.x.locate(x);
        let (j, ty) = self.y.locate(y);
        let z00 = self.z[i * ny + j];
        let z01 = self.z[i * ny + j + 1];
        let z10 = self.z[(i + 1) * ny + j];
        let z11 = self.z[(i + 1) * ny + j + 1];
        let a = z00 + ty * (z01 - z00);
        let b = z10 + ty * (z11 - z10);
        a + tx * (b - a)
    }

    pub fn x(&self) -> &[f64] {
        &self.x.grid
    }

    pub fn y(&self) -> &[f64] {
        &self.y.grid
    }

    /// The value at grid node `(i, j)`.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.z[i * self.y.grid.len() + j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_interpolation_is_exact_on_a_line() {
        let t = Table1d::new("t", vec![0.0, 1.0, 3.0], vec![1.0, 3.0, 7.0]).unwrap();
        // y = 2x + 1 on every cell.
        for x in [0.0, 0.25, 1.0, 2.2, 3.0] {
            assert!((t.eval(x) - (2.0 * x + 1.0)).abs() < 1e-12);
        }
        // Clamped outside, and a NaN lookup clamps instead of panicking.
        assert_eq!(t.eval(-1.0), 1.0);
        assert_eq!(t.eval(10.0), 7.0);
        assert_eq!(t.eval(f64::NAN), 1.0);
    }

    #[test]
    fn bilinear_interpolation_is_exact_on_a_bilinear_function() {
        let x = vec![0.0, 1.0, 2.0];
        let y = vec![0.0, 2.0];
        let f = |x: f64, y: f64| 1.0 + 2.0 * x + 3.0 * y + 0.5 * x * y;
        let z = x
            .iter()
            .map(|&xi| y.iter().map(|&yj| f(xi, yj)).collect())
            .collect();
        let t = Table2d::new("t", x, y, z).unwrap();
        for (xi, yi) in [(0.5, 0.5), (1.7, 1.9), (0.0, 2.0), (2.0, 0.0)] {
            assert!((t.eval(xi, yi) - f(xi, yi)).abs() < 1e-12);
        }
    }

    proptest::proptest! {
        #[test]
        fn the_bin_lookup_finds_the_cell_a_binary_search_finds(
            steps in proptest::collection::vec(1e-3f64..50.0, 1..40),
            x0 in -100.0f64..100.0,
            u in -0.1f64..1.1,
        ) {
            let mut grid = vec![x0];
            for d in &steps {
                grid.push(grid[grid.len() - 1] + d);
            }
            let n = grid.len();
            let x = grid[0] + u * (grid[n - 1] - grid[0]);
            let axis = Axis::new(grid.clone());
            let (i, t) = axis.locate(x);
            if x > grid[0] && x < grid[n - 1] {
                let want = (grid.partition_point(|g| *g <= x) - 1).min(n - 2);
                proptest::prop_assert_eq!(i, want);
            }
            proptest::prop_assert!((0.0..=1.0).contains(&t));
            // Every node itself is found exactly.
            for (k, g) in grid.iter().enumerate() {
                let (i, t) = axis.locate(*g);
                proptest::prop_assert!(grid[i] + t * (grid[i + 1] - grid[i]) == *g || k == n - 1 && t == 1.0);
            }
        }
    }

    #[test]
    fn a_grid_that_is_not_increasing_is_refused_with_its_index() {
        let e = Table1d::new("engine.speed", vec![0.0, 2.0, 2.0], vec![0.0; 3]).unwrap_err();
        assert_eq!(e.field, "engine.speed.x[2]");
        assert!(e.reason.contains("strictly increasing"));
        let e = Table2d::new(
            "m",
            vec![0.0, 1.0],
            vec![0.0, 1.0],
            vec![vec![0.0, f64::NAN], vec![0.0, 0.0]],
        )
        .unwrap_err();
        assert_eq!(e.field, "m.z[0][1]");
    }
}
