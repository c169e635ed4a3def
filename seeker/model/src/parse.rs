//! The text formats every input file shares: TOML, small CSV tables (a
//! header, then rows of numbers each checked against its column's physical
//! range), and the error that names the file and, where it can, the line
//! and field.

use std::path::{Path, PathBuf};

/// An input file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}, line {line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {error}")]
    Param {
        path: PathBuf,
        error: sim_core::ParamError,
    },
}

/// Parses TOML into `T`; the toml crate's message already carries the line,
/// column and key.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<T, InputError> {
    toml::from_str(text).map_err(|e| InputError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// One data row of a small CSV file: its line number and trimmed fields.
pub(crate) struct CsvRow<'a> {
    path: &'a Path,
    cols: &'a [&'a str],
    pub line: usize,
    pub fields: Vec<&'a str>,
}

impl CsvRow<'_> {
    /// Field `k` as a finite number within its column's physical range
    /// ([`crate::ranges::cycle_column`]); the error names the line and
    /// column.
    pub fn number(&self, k: usize) -> Result<f64, InputError> {
        let err = |message: String| InputError::Line {
            path: self.path.to_path_buf(),
            line: self.line,
            message,
        };
        let x: f64 = self.fields[k].parse().map_err(|_| {
            err(format!(
                "{} is not a number: {:?}",
                self.cols[k], self.fields[k]
            ))
        })?;
        if !x.is_finite() {
            return Err(err(format!(
                "{} must be finite, got {}",
                self.cols[k], self.fields[k]
            )));
        }
        match crate::ranges::cycle_column(self.cols[k]) {
            Some(range) => range
                .check(x)
                .map_err(|m| err(format!("{} {m}", self.cols[k]))),
            None => Ok(x),
        }
    }
}

/// The data rows after the header (`lines` numbered from 0), skipping blank
/// lines and refusing a row whose field count differs from the header's.
pub(crate) fn csv_rows<'a>(
    path: &'a Path,
    lines: impl Iterator<Item = (usize, &'a str)> + 'a,
    cols: &'a [&'a str],
) -> impl Iterator<Item = Result<CsvRow<'a>, InputError>> + 'a {
    lines.filter_map(move |(i, raw)| {
        let raw = raw.trim();
        if raw.is_empty() {
            return None;
        }
        let line = i + 1;
        let fields: Vec<&str> = raw.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Some(Err(InputError::Line {
                path: path.to_path_buf(),
                line,
                message: format!("expected {} fields, got {}", cols.len(), fields.len()),
            }));
        }
        Some(Ok(CsvRow {
            path,
            cols,
            line,
            fields,
        }))
    })
}
