//! An enumerated problem: every point of a finite space with its
//! objectives and violation, as a table. The benchmark searches such a
//! table (a search "evaluates" a point by looking it up) and compares the
//! front it finds with the table's exhaustive front; the pymoo script reads
//! the same table, so both searches meet the same problem.
//!
//! The text form is CSV: a header (the variables' names, then one
//! `obj:...` column per objective, then `violation`), a line
//! `# levels,N1,N2,...` with each variable's level count, then one row per
//! point: its levels, its objectives (minimised) and its violation.

use std::collections::HashMap;

use crate::search::{Domain, Evaluated};

/// A table that cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("the table has no header, or no levels line")]
    Header,
}

/// The largest table [`Table::parse`] reads: ten million points.
pub const MAX_ROWS: usize = 10_000_000;

/// An enumerated problem.
#[derive(Debug, Clone)]
pub struct Table {
    pub names: Vec<String>,
    pub objective_names: Vec<String>,
    pub counts: Vec<u32>,
    pub rows: Vec<Evaluated>,
    index: HashMap<Vec<u32>, usize>,
}

impl Table {
    pub fn new(
        names: Vec<String>,
        objective_names: Vec<String>,
        counts: Vec<u32>,
        rows: Vec<Evaluated>,
    ) -> Self {
        let index = rows
            .iter()
            .enumerate()
            .map(|(i, r)| (r.x.clone(), i))
            .collect();
        Self {
            names,
            objective_names,
            counts,
            rows,
            index,
        }
    }

    /// The row of a point, if the table has it.
    pub fn lookup(&self, x: &[u32]) -> Option<&Evaluated> {
        self.index.get(x).map(|&i| &self.rows[i])
    }

    /// The feasible non-dominated objective vectors of the whole table:
    /// the truth a search is measured against.
    pub fn true_front(&self) -> Vec<Vec<f64>> {
        let mut feasible: Vec<Vec<f64>> = self
            .rows
            .iter()
            .filter(|r| r.violation == 0.0 && r.objectives.iter().all(|f| f.is_finite()))
            .map(|r| r.objectives.clone())
            .collect();
        // Sorting by the first objective first makes the incremental filter
        // meet dominating points early.
        feasible.sort_by(|a, b| {
            a.iter()
                .zip(b)
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        crate::indicators::nondominated(&feasible)
    }

    pub fn to_csv(&self) -> String {
        let mut out = String::new();
        let mut header: Vec<String> = self.names.clone();
        header.extend(self.objective_names.iter().map(|o| format!("obj:{o}")));
        header.push("violation".into());
        out.push_str(&header.join(","));
        out.push('\n');
        out.push_str("# levels");
        for c in &self.counts {
            out.push_str(&format!(",{c}"));
        }
        out.push('\n');
        for r in &self.rows {
            let mut cells: Vec<String> = r.x.iter().map(|l| l.to_string()).collect();
            cells.extend(r.objectives.iter().map(|f| format!("{f:e}")));
            cells.push(r.violation.to_string());
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out
    }

    pub fn parse(text: &str) -> Result<Table, TableError> {
        let mut lines = text.lines().enumerate();
        let (_, header) = lines.next().ok_or(TableError::Header)?;
        let header: Vec<&str> = header.split(',').collect();
        let n_vars = header.iter().take_while(|h| !h.starts_with("obj:")).count();
        let names: Vec<String> = header[..n_vars].iter().map(|s| s.to_string()).collect();
        let objective_names: Vec<String> = header[n_vars..]
            .iter()
            .filter_map(|h| h.strip_prefix("obj:"))
            .map(str::to_string)
            .collect();
        let n_obj = objective_names.len();
        if n_vars == 0 || n_obj == 0 || header.len() != n_vars + n_obj + 1 {
            return Err(TableError::Header);
        }
        let (_, levels) = lines.next().ok_or(TableError::Header)?;
        let counts: Vec<u32> = levels
            .strip_prefix("# levels,")
            .ok_or(TableError::Header)?
            .split(',')
            .map(|c| c.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .map_err(|_| TableError::Header)?;
        if counts.len() != n_vars {
            return Err(TableError::Header);
        }
        let mut rows = vec![];
        for (i, line) in lines {
            if line.trim().is_empty() {
                continue;
            }
            if rows.len() >= MAX_ROWS {
                return Err(TableError::Line {
                    line: i + 1,
                    message: format!("more than {MAX_ROWS} rows"),
                });
            }
            let bad = |message: String| TableError::Line {
                line: i + 1,
                message,
            };
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != n_vars + n_obj + 1 {
                return Err(bad(format!(
                    "{} cells where the header has {}",
                    cells.len(),
                    n_vars + n_obj + 1
                )));
            }
            let x: Vec<u32> = cells[..n_vars]
                .iter()
                .map(|c| c.parse::<u32>())
                .collect::<Result<_, _>>()
                .map_err(|e| bad(e.to_string()))?;
            if x.iter().zip(&counts).any(|(l, n)| l >= n) {
                return Err(bad("a level out of its variable's range".into()));
            }
            let objectives: Vec<f64> = cells[n_vars..n_vars + n_obj]
                .iter()
                .map(|c| c.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| bad(e.to_string()))?;
            let violation: f64 = cells[n_vars + n_obj]
                .parse()
                .map_err(|e: std::num::ParseFloatError| bad(e.to_string()))?;
            rows.push(Evaluated {
                x,
                objectives,
                violation,
            });
        }
        Ok(Table::new(names, objective_names, counts, rows))
    }
}

/// A table is a domain whose points are its rows: a level vector is
/// canonical when the table has it. Tables written by seeker hold
/// canonical vectors only, so a vector of an arm not picked with nonzero
/// levels is simply not a point.
impl Domain for Table {
    fn level_counts(&self) -> &[u32] {
        &self.counts
    }

    fn canonical(&self, x: &[u32]) -> Option<Vec<u32>> {
        self.index.contains_key(x).then(|| x.to_vec())
    }
}

/// A synthetic problem with a known front, enumerated: DTLZ2 with three
/// objectives on a grid, five variables (two position variables of 16
/// levels on [0, 1], three distance variables of 9 levels, 0.5 among them,
/// so that the true front lies on the unit sphere), a constraint cutting
/// off the part of the front with f1 + f2 > 1.2 and an exclusion of every
/// point with both the first and third variables at level 0, in the way a
/// space file excludes combinations. 186,624 level vectors, 185,328 points.
pub fn dtlz2_grid() -> Table {
    let counts = vec![16u32, 16, 9, 9, 9];
    let mut rows = vec![];
    let pos = |l: u32| l as f64 / 15.0;
    let dist = |l: u32| l as f64 / 8.0;
    for a in 0..16 {
        for b in 0..16 {
            for c in 0..9 {
                for d in 0..9 {
                    for e in 0..9 {
                        if a == 0 && c == 0 {
                            continue;
                        }
                        let g: f64 = [c, d, e].iter().map(|&l| (dist(l) - 0.5).powi(2)).sum();
                        let (t1, t2) = (
                            pos(a) * std::f64::consts::FRAC_PI_2,
                            pos(b) * std::f64::consts::FRAC_PI_2,
                        );
                        let f1 = (1.0 + g) * t1.cos() * t2.cos();
                        let f2 = (1.0 + g) * t1.cos() * t2.sin();
                        let f3 = (1.0 + g) * t1.sin();
                        let violation = (f1 + f2 - 1.2).max(0.0);
                        rows.push(Evaluated {
                            x: vec![a, b, c, d, e],
                            objectives: vec![f1, f2, f3],
                            violation,
                        });
                    }
                }
            }
        }
    }
    Table::new(
        ["p1", "p2", "d1", "d2", "d3"].map(String::from).to_vec(),
        ["f1", "f2", "f3"].map(String::from).to_vec(),
        counts,
        rows,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dtlz2_grid_front_lies_on_the_unit_sphere_within_the_constraint() {
        let t = dtlz2_grid();
        assert_eq!(t.rows.len(), 16 * 16 * 729 - 16 * 81);
        let front = t.true_front();
        // Every front point has g = 0: on the unit sphere, and feasible.
        for p in &front {
            let r = p.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!((r - 1.0).abs() < 1e-12, "{p:?}");
            assert!(p[0] + p[1] <= 1.2 + 1e-12);
        }
        // The 16 x 16 position grid less the points the constraint cuts
        // (at a = 15 the cosine is 6e-17, not 0, so its points stay apart
        // and mutually non-dominated).
        let expected = (0..16)
            .flat_map(|a| (0..16).map(move |b| (a, b)))
            .filter(|&(a, b)| {
                let (t1, t2) = (
                    a as f64 / 15.0 * std::f64::consts::FRAC_PI_2,
                    b as f64 / 15.0 * std::f64::consts::FRAC_PI_2,
                );
                t1.cos() * (t2.cos() + t2.sin()) <= 1.2
            })
            .count();
        assert_eq!(front.len(), expected);
    }

    #[test]
    fn a_table_round_trips_through_its_text() {
        let t = Table::new(
            vec!["a".into(), "b".into()],
            vec!["x".into(), "y".into()],
            vec![2, 3],
            vec![
                Evaluated {
                    x: vec![0, 2],
                    objectives: vec![1.5, -2.0],
                    violation: 0.0,
                },
                Evaluated {
                    x: vec![1, 0],
                    objectives: vec![0.25, 1e-7],
                    violation: 2.0,
                },
            ],
        );
        let back = Table::parse(&t.to_csv()).unwrap();
        assert_eq!(back.rows, t.rows);
        assert_eq!(back.counts, t.counts);
        assert_eq!(back.names, t.names);
        assert_eq!(back.objective_names, t.objective_names);
        assert!(back.lookup(&[1, 0]).is_some());
        assert!(back.canonical(&[1, 1]).is_none());
        let e = Table::parse("a,obj:x,violation\n# levels,2\n5,1,0\n").unwrap_err();
        assert_eq!(e.to_string(), "line 3: a level out of its variable's range");
    }
}
