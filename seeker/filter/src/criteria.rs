//! The criteria of a design space: each has a name, a direction (minimize or maximize) and an
//! optional ε tolerance; parsed from `name:min` / `name:max` strings so the CLI and space files
//! share one syntax.

use std::fmt;
use std::str::FromStr;

use crate::error::CriteriaError;

/// Whether a criterion is better when smaller or when larger.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    Minimize,
    Maximize,
}

/// One criterion (objective) of the design space.
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    /// The metric name, e.g. `fuel_gal`.
    pub name: String,
    pub sense: Sense,
    /// The ε of ε-dominance in this criterion's own unit; 0 means exact Pareto dominance.
    pub tolerance: f64,
}

impl Criterion {
    pub fn minimize(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            sense: Sense::Minimize,
            tolerance: 0.0,
        }
    }

    pub fn maximize(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            sense: Sense::Maximize,
            tolerance: 0.0,
        }
    }

    /// The same criterion with an ε tolerance (validated when the [`Criteria`] are built).
    pub fn with_tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }
}

/// Names are restricted so they can stand in CSV headers, constraint strings and file keys.
pub(crate) fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))
}

impl FromStr for Criterion {
    type Err = CriteriaError;

    /// Parses `fuel_gal:min` or `top_speed_mph:max` (also `minimize` / `maximize`).
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let (name, direction) = text
            .trim()
            .split_once(':')
            .ok_or_else(|| CriteriaError::BadSyntax(text.to_string()))?;
        let name = name.trim();
        if !valid_name(name) {
            return Err(CriteriaError::BadName(name.to_string()));
        }
        let sense = match direction.trim().to_ascii_lowercase().as_str() {
            "min" | "minimize" => Sense::Minimize,
            "max" | "maximize" => Sense::Maximize,
            other => {
                return Err(CriteriaError::BadDirection {
                    name: name.to_string(),
                    direction: other.to_string(),
                });
            }
        };
        Ok(Self {
            name: name.to_string(),
            sense,
            tolerance: 0.0,
        })
    }
}

impl fmt::Display for Criterion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let dir = match self.sense {
            Sense::Minimize => "min",
            Sense::Maximize => "max",
        };
        write!(f, "{}:{}", self.name, dir)
    }
}

/// A validated, non-empty list of distinct criteria.
#[derive(Debug, Clone, PartialEq)]
pub struct Criteria {
    list: Vec<Criterion>,
}

impl Criteria {
    /// Validates names (non-empty, distinct) and tolerances (finite, non-negative).
    pub fn new(list: Vec<Criterion>) -> Result<Self, CriteriaError> {
        if list.is_empty() {
            return Err(CriteriaError::Empty);
        }
        for (i, c) in list.iter().enumerate() {
            if !valid_name(&c.name) {
                return Err(CriteriaError::BadName(c.name.clone()));
            }
            if !(c.tolerance.is_finite() && c.tolerance >= 0.0) {
                return Err(CriteriaError::BadTolerance {
                    name: c.name.clone(),
                    value: c.tolerance,
                });
            }
            if list[..i].iter().any(|d| d.name == c.name) {
                return Err(CriteriaError::Duplicate(c.name.clone()));
            }
        }
        Ok(Self { list })
    }

    /// Parses a comma-separated list such as `fuel_gal:min,top_speed_mph:max`.
    pub fn parse_list(text: &str) -> Result<Self, CriteriaError> {
        let list = text
            .split(',')
            .filter(|s| !s.trim().is_empty())
            .map(str::parse)
            .collect::<Result<Vec<Criterion>, _>>()?;
        Self::new(list)
    }

    /// Sets the ε tolerance of the named criterion.
    pub fn set_tolerance(&mut self, name: &str, tolerance: f64) -> Result<(), CriteriaError> {
        let c = self
            .list
            .iter_mut()
            .find(|c| c.name == name)
            .ok_or_else(|| CriteriaError::UnknownTolerance(name.to_string()))?;
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(CriteriaError::BadTolerance {
                name: name.to_string(),
                value: tolerance,
            });
        }
        c.tolerance = tolerance;
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// Always false: criteria are validated non-empty; present for API symmetry with `len`.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    pub fn iter(&self) -> std::slice::Iter<'_, Criterion> {
        self.list.iter()
    }

    pub fn as_slice(&self) -> &[Criterion] {
        &self.list
    }

    /// The tolerances in criterion order (all zero unless ε-dominance was asked for).
    pub(crate) fn tolerances(&self) -> Vec<f64> {
        self.list.iter().map(|c| c.tolerance).collect()
    }

    /// Validates a raw objective vector and writes it in minimization form into `out`:
    /// maximized criteria are negated (exact in floating point) and −0 becomes +0, so that
    /// every comparison and sum later sees one representation of zero.
    pub(crate) fn to_min_form(
        &self,
        id: u64,
        objectives: &[f64],
        out: &mut [f64],
    ) -> Result<(), crate::FilterError> {
        if objectives.len() != self.list.len() {
            return Err(crate::FilterError::WrongArity {
                id,
                expected: self.list.len(),
                got: objectives.len(),
            });
        }
        for ((c, &v), o) in self.list.iter().zip(objectives).zip(out.iter_mut()) {
            if !v.is_finite() {
                return Err(crate::FilterError::NonFinite {
                    id,
                    criterion: c.name.clone(),
                    value: v,
                });
            }
            let m = match c.sense {
                Sense::Minimize => v,
                Sense::Maximize => -v,
            };
            *o = m + 0.0;
        }
        Ok(())
    }

    /// Inverse of [`Criteria::to_min_form`] (up to the sign of zero).
    pub(crate) fn to_caller_form(&self, min_form: &[f64]) -> Vec<f64> {
        self.list
            .iter()
            .zip(min_form)
            .map(|(c, &m)| match c.sense {
                Sense::Minimize => m,
                Sense::Maximize => -m + 0.0,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_list_and_rejects_bad_entries() {
        let c = Criteria::parse_list("fuel_gal:min, top_speed_mph:max").unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c.as_slice()[1].sense, Sense::Maximize);
        assert_eq!(c.as_slice()[0].to_string(), "fuel_gal:min");
        assert!(matches!(
            Criteria::parse_list("fuel_gal"),
            Err(CriteriaError::BadSyntax(_))
        ));
        assert!(matches!(
            Criteria::parse_list("fuel_gal:less"),
            Err(CriteriaError::BadDirection { .. })
        ));
        assert!(matches!(
            Criteria::parse_list("a:min,a:max"),
            Err(CriteriaError::Duplicate(_))
        ));
        assert_eq!(Criteria::parse_list(""), Err(CriteriaError::Empty));
    }

    #[test]
    fn tolerances_are_validated() {
        let mut c = Criteria::parse_list("a:min,b:max").unwrap();
        assert!(c.set_tolerance("b", 0.5).is_ok());
        assert_eq!(c.tolerances(), vec![0.0, 0.5]);
        assert!(c.set_tolerance("b", -1.0).is_err());
        assert!(c.set_tolerance("b", f64::NAN).is_err());
        assert!(c.set_tolerance("z", 1.0).is_err());
    }

    #[test]
    fn min_form_negates_maximized_and_names_non_finite_values() {
        let c = Criteria::parse_list("fuel_gal:min,top_speed_mph:max").unwrap();
        let mut out = [0.0; 2];
        c.to_min_form(7, &[3.0, 60.0], &mut out).unwrap();
        assert_eq!(out, [3.0, -60.0]);
        assert_eq!(c.to_caller_form(&out), vec![3.0, 60.0]);
        let err = c.to_min_form(7, &[3.0, f64::NAN], &mut out).unwrap_err();
        assert_eq!(
            err.to_string(),
            "candidate 7: top_speed_mph is NaN, not a finite number"
        );
        assert!(matches!(
            c.to_min_form(7, &[1.0], &mut out),
            Err(crate::FilterError::WrongArity { .. })
        ));
    }
}
