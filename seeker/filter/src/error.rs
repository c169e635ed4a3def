//! Errors of the filter: bad criteria definitions, bad constraint text and bad candidates.

/// A candidate the filter refuses to judge, or a batch whose shape is wrong.
///
/// A candidate with a NaN or infinite objective is neither kept nor dropped: the filter
/// cannot say whether it dominates anything, so the caller gets this error naming it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// An objective or constraint metric is NaN or infinite.
    #[error("candidate {id}: {criterion} is {value}, not a finite number")]
    NonFinite {
        id: u64,
        criterion: String,
        value: f64,
    },
    /// The objective vector does not have one value per criterion.
    #[error("candidate {id} has {got} objective values, the space has {expected} criteria")]
    WrongArity {
        id: u64,
        expected: usize,
        got: usize,
    },
    /// A constraint or criterion names a metric the candidate does not have.
    #[error("candidate {id} has no metric {metric}")]
    MissingMetric { id: u64, metric: String },
    /// A batch whose flat objective array is not `ids.len() * criteria` long.
    #[error("batch of {ids} candidates and {criteria} criteria needs {expected} values, got {got}")]
    Shape {
        ids: usize,
        criteria: usize,
        expected: usize,
        got: usize,
    },
}

/// A set of criteria that cannot define a design space.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CriteriaError {
    #[error("no criteria given")]
    Empty,
    #[error("criterion {0} is given twice")]
    Duplicate(String),
    #[error(
        "criterion name {0:?} is empty or has characters other than letters, digits, '_', '.', '-'"
    )]
    BadName(String),
    #[error("tolerance of {name} is {value}, it must be finite and non-negative")]
    BadTolerance { name: String, value: f64 },
    #[error("criterion {0:?} is not of the form name:min or name:max")]
    BadSyntax(String),
    #[error("criterion {name}: direction {direction:?} is neither min nor max")]
    BadDirection { name: String, direction: String },
    #[error("tolerance given for {0}, which is not a criterion")]
    UnknownTolerance(String),
}

/// A constraint string that is not `metric op value`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConstraintError {
    #[error("constraint {0:?} has no comparison operator (one of ==, !=, <, <=, >, >=)")]
    NoOperator(String),
    #[error("constraint {text:?}: operator {op:?} is not one of ==, !=, <, <=, >, >=")]
    BadOperator { text: String, op: String },
    #[error("constraint {0:?} has no metric name before its operator")]
    NoMetric(String),
    #[error(
        "constraint {text:?}: metric name {metric:?} has characters other than letters, digits, '_', '.', '-'"
    )]
    BadMetric { text: String, metric: String },
    #[error("constraint {text:?}: {value:?} is not a finite number")]
    BadValue { text: String, value: String },
}
