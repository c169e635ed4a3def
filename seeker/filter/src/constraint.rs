//! Hard constraints, checked before dominance: a small `metric op value` expression
//! (op one of `==`, `!=`, `<`, `<=`, `>`, `>=`) parsed from text such as `can_move_60pct==1`,
//! and the [`Violation`] that records why a candidate was rejected.

use std::fmt;
use std::str::FromStr;

use crate::criteria::valid_name;
use crate::error::ConstraintError;

/// A comparison operator of a constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CmpOp {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

impl CmpOp {
    pub fn symbol(self) -> &'static str {
        match self {
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
        }
    }
}

/// `metric op value`: a candidate passes when its metric compares true against the value.
///
/// Comparisons are exact floating-point comparisons; flags such as "can move on the 60 %
/// grade" are 0/1 metrics, so `==` on them is exact.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    pub metric: String,
    pub op: CmpOp,
    pub value: f64,
}

impl Constraint {
    /// Whether a (finite) metric value satisfies the constraint.
    pub fn holds(&self, actual: f64) -> bool {
        match self.op {
            CmpOp::Eq => actual == self.value,
            CmpOp::Ne => actual != self.value,
            CmpOp::Lt => actual < self.value,
            CmpOp::Le => actual <= self.value,
            CmpOp::Gt => actual > self.value,
            CmpOp::Ge => actual >= self.value,
        }
    }

    /// `Ok(())` when the value satisfies the constraint, otherwise the violation to record.
    pub fn check(&self, actual: f64) -> Result<(), Violation> {
        if self.holds(actual) {
            Ok(())
        } else {
            Err(Violation {
                constraint: self.clone(),
                actual,
            })
        }
    }
}

impl FromStr for Constraint {
    type Err = ConstraintError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let start = text
            .find(['=', '!', '<', '>'])
            .ok_or_else(|| ConstraintError::NoOperator(text.to_string()))?;
        let rest = &text[start..];
        let op_len = rest
            .find(|c: char| !matches!(c, '=' | '!' | '<' | '>'))
            .unwrap_or(rest.len());
        let op_text = &rest[..op_len];
        let op = match op_text {
            "==" => CmpOp::Eq,
            "!=" => CmpOp::Ne,
            "<" => CmpOp::Lt,
            "<=" => CmpOp::Le,
            ">" => CmpOp::Gt,
            ">=" => CmpOp::Ge,
            _ => {
                return Err(ConstraintError::BadOperator {
                    text: text.to_string(),
                    op: op_text.to_string(),
                });
            }
        };
        let metric = text[..start].trim();
        if metric.is_empty() {
            return Err(ConstraintError::NoMetric(text.to_string()));
        }
        if !valid_name(metric) {
            return Err(ConstraintError::BadMetric {
                text: text.to_string(),
                metric: metric.to_string(),
            });
        }
        let value_text = rest[op_len..].trim();
        let value = value_text
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| ConstraintError::BadValue {
                text: text.to_string(),
                value: value_text.to_string(),
            })?;
        Ok(Self {
            metric: metric.to_string(),
            op,
            value,
        })
    }
}

impl fmt::Display for Constraint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {} {}", self.metric, self.op.symbol(), self.value)
    }
}

/// Why a candidate was rejected before dominance: the constraint and the value it had.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub constraint: Constraint,
    pub actual: f64,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} is {}, the constraint is {}",
            self.constraint.metric, self.actual, self.constraint
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(text: &str) -> Constraint {
        text.parse().unwrap()
    }

    #[test]
    fn parses_every_operator() {
        assert_eq!(c("can_move_60pct==1").op, CmpOp::Eq);
        assert_eq!(c("a != 0").op, CmpOp::Ne);
        assert_eq!(c("a<2").op, CmpOp::Lt);
        assert_eq!(c("a <= 2").op, CmpOp::Le);
        assert_eq!(c("a>2").op, CmpOp::Gt);
        let ge = c(" velocity_error_mph >= -1.5e0 ");
        assert_eq!(ge.op, CmpOp::Ge);
        assert_eq!(ge.metric, "velocity_error_mph");
        assert_eq!(ge.value, -1.5);
    }

    #[test]
    fn evaluates_with_exact_comparisons() {
        assert!(c("a==1").holds(1.0));
        assert!(!c("a==1").holds(0.0));
        assert!(c("a!=1").holds(0.0));
        assert!(c("a<1").holds(0.5) && !c("a<1").holds(1.0));
        assert!(c("a<=1").holds(1.0) && !c("a<=1").holds(1.5));
        assert!(c("a>1").holds(1.5) && !c("a>1").holds(1.0));
        assert!(c("a>=1").holds(1.0) && !c("a>=1").holds(0.5));
        let v = c("can_move_60pct==1").check(0.0).unwrap_err();
        assert_eq!(
            v.to_string(),
            "can_move_60pct is 0, the constraint is can_move_60pct == 1"
        );
    }

    #[test]
    fn rejects_malformed_text_with_the_reason() {
        assert!(matches!(
            "a 1".parse::<Constraint>(),
            Err(ConstraintError::NoOperator(_))
        ));
        assert!(matches!(
            "a => 1".parse::<Constraint>(),
            Err(ConstraintError::BadOperator { .. })
        ));
        assert!(matches!(
            "a = 1".parse::<Constraint>(),
            Err(ConstraintError::BadOperator { .. })
        ));
        assert!(matches!(
            "== 1".parse::<Constraint>(),
            Err(ConstraintError::NoMetric(_))
        ));
        assert!(matches!(
            "a b == 1".parse::<Constraint>(),
            Err(ConstraintError::BadMetric { .. })
        ));
        assert!(matches!(
            "a == one".parse::<Constraint>(),
            Err(ConstraintError::BadValue { .. })
        ));
        assert!(matches!(
            "a == nan".parse::<Constraint>(),
            Err(ConstraintError::BadValue { .. })
        ));
    }
}
