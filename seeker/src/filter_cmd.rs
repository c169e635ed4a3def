//! The `seeker filter` command: reads a CSV of candidates (an id column, criterion columns and
//! any others), applies the hard constraints, keeps the non-dominated rows with the
//! `seeker-filter` batch path and writes them, every column kept, in the input's order.

use std::collections::HashSet;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use seeker_filter::{Constraint, ConstraintError, Criteria, CriteriaError, FilterError};

/// Arguments of `seeker filter`.
#[derive(Debug, clap::Args)]
pub struct FilterArgs {
    /// CSV file with a header, an id column and one column per criterion.
    #[arg(long)]
    pub input: PathBuf,
    /// Criteria, comma-separated, each `column:min` or `column:max`
    /// (e.g. `fuel_gal:min,top_speed_mph:max`).
    #[arg(long)]
    pub criteria: String,
    /// A hard constraint `column op value` (op one of ==, !=, <, <=, >, >=), checked before
    /// dominance; may be repeated, a candidate must pass all.
    #[arg(long = "constraint")]
    pub constraints: Vec<String>,
    /// ε-dominance tolerances, comma-separated `column=value` in the column's unit; a
    /// candidate is then discarded only when another beats it by at least that much in every
    /// criterion. Off by default (exact Pareto dominance).
    #[arg(long)]
    pub epsilon: Option<String>,
    /// Name of the id column.
    #[arg(long, default_value = "id")]
    pub id_column: String,
    /// Where to write the non-dominated rows (CSV); standard output when absent.
    #[arg(long)]
    pub output: Option<PathBuf>,
}

/// A validated `seeker filter` invocation.
#[derive(Debug, Clone)]
pub struct FilterConfig {
    pub input: PathBuf,
    pub criteria: Criteria,
    pub constraints: Vec<Constraint>,
    pub id_column: String,
    pub output: Option<PathBuf>,
}

/// What `seeker filter` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FilterSummary {
    /// Candidate rows read.
    pub read: usize,
    /// Rows that failed a constraint.
    pub rejected: usize,
    /// Non-dominated rows written.
    pub kept: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum FilterCmdError {
    #[error(transparent)]
    Criteria(#[from] CriteriaError),
    #[error(transparent)]
    Constraint(#[from] ConstraintError),
    #[error("--epsilon entry {0:?} is not column=value with a number")]
    BadEpsilon(String),
    #[error("cannot open --input {path}: {error}")]
    Open {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("cannot read --input {path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}, line {line}: {message}")]
    Input {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("cannot write {path}: {message}")]
    Write { path: String, message: String },
    #[error(transparent)]
    Filter(#[from] FilterError),
}

impl FilterArgs {
    /// Parses and validates criteria, constraints and tolerances.
    pub fn into_config(self) -> Result<FilterConfig, FilterCmdError> {
        let mut criteria = Criteria::parse_list(&self.criteria)?;
        if let Some(eps) = &self.epsilon {
            for entry in eps.split(',').filter(|s| !s.trim().is_empty()) {
                let (name, value) = entry
                    .split_once('=')
                    .ok_or_else(|| FilterCmdError::BadEpsilon(entry.to_string()))?;
                let value: f64 = value
                    .trim()
                    .parse()
                    .map_err(|_| FilterCmdError::BadEpsilon(entry.to_string()))?;
                criteria.set_tolerance(name.trim(), value)?;
            }
        }
        let constraints = self
            .constraints
            .iter()
            .map(|c| c.parse())
            .collect::<Result<Vec<Constraint>, _>>()?;
        Ok(FilterConfig {
            input: self.input,
            criteria,
            constraints,
            id_column: self.id_column,
            output: self.output,
        })
    }
}

/// The longest line of `--input` read, in bytes: a candidate's row of some
/// hundred columns is a few KiB, so a longer line (or `/dev/zero`, which has
/// none) is not a CSV of candidates and would only grow the record buffer.
const MAX_LINE_BYTES: usize = 1024 * 1024;

/// A reader that fails once a line grows past [`MAX_LINE_BYTES`]: the file
/// is streamed row by row, so this bounds what one row can hold.
struct LineBounded<R> {
    inner: R,
    line: usize,
}

impl<R: std::io::Read> std::io::Read for LineBounded<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            if b == b'\n' {
                self.line = 0;
            } else {
                self.line += 1;
                if self.line > MAX_LINE_BYTES {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        format!("a line longer than {} MiB", MAX_LINE_BYTES >> 20),
                    ));
                }
            }
        }
        Ok(n)
    }
}

fn reader(path: &Path) -> Result<csv::Reader<LineBounded<File>>, FilterCmdError> {
    let file = File::open(path).map_err(|error| FilterCmdError::Open {
        path: path.to_path_buf(),
        error,
    })?;
    Ok(csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(LineBounded {
            inner: file,
            line: 0,
        }))
}

fn csv_error(path: &Path, e: &csv::Error) -> FilterCmdError {
    if let csv::ErrorKind::Io(io) = e.kind() {
        return FilterCmdError::Read {
            path: path.to_path_buf(),
            message: io.to_string(),
        };
    }
    let line = e.position().map_or(0, csv::Position::line);
    let message = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields where the header has {expected_len}"),
        _ => e.to_string(),
    };
    FilterCmdError::Input {
        path: path.to_path_buf(),
        line,
        message,
    }
}

/// Reads one numeric cell; an empty, non-numeric, NaN or infinite cell is an error naming the
/// line, the candidate and the column.
fn number(
    path: &Path,
    line: u64,
    id: &str,
    column: &str,
    cell: Option<&str>,
) -> Result<f64, FilterCmdError> {
    let cell = cell.unwrap_or("").trim();
    let err = |what: &str| FilterCmdError::Input {
        path: path.to_path_buf(),
        line,
        message: format!("candidate {id}: {column} is {what}"),
    };
    let v: f64 = cell
        .parse()
        .map_err(|_| err(&format!("{cell:?}, not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(err(&format!("{cell}, not a finite number")))
    }
}

/// Runs the filter: first pass reads and judges, second pass copies the kept rows.
pub fn run(config: &FilterConfig) -> Result<FilterSummary, FilterCmdError> {
    let path = config.input.as_path();
    let mut rdr = reader(path)?;
    let headers = rdr.headers().map_err(|e| csv_error(path, &e))?.clone();
    let column = |name: &str| -> Result<usize, FilterCmdError> {
        let mut found = headers.iter().enumerate().filter(|(_, h)| h.trim() == name);
        match (found.next(), found.next()) {
            (Some((i, _)), None) => Ok(i),
            (None, _) => Err(FilterCmdError::Input {
                path: path.to_path_buf(),
                line: 1,
                message: format!(
                    "unknown column {name}; the columns are {}",
                    headers.iter().collect::<Vec<_>>().join(", ")
                ),
            }),
            (Some(_), Some(_)) => Err(FilterCmdError::Input {
                path: path.to_path_buf(),
                line: 1,
                message: format!("column {name} appears more than once"),
            }),
        }
    };
    let id_col = column(&config.id_column)?;
    let crit_cols = config
        .criteria
        .iter()
        .map(|c| column(&c.name))
        .collect::<Result<Vec<_>, _>>()?;
    let cons_cols = config
        .constraints
        .iter()
        .map(|c| column(&c.metric))
        .collect::<Result<Vec<_>, _>>()?;

    let mut read = 0usize;
    let mut rejected = 0usize;
    let mut rows: Vec<u64> = Vec::new();
    let mut objectives: Vec<f64> = Vec::new();
    let mut record = csv::StringRecord::new();
    while rdr
        .read_record(&mut record)
        .map_err(|e| csv_error(path, &e))?
    {
        let line = record.position().map_or(0, csv::Position::line);
        let id = record.get(id_col).unwrap_or("").trim();
        let row = read as u64;
        read += 1;
        let mut feasible = true;
        for (c, &col) in config.constraints.iter().zip(&cons_cols) {
            let v = number(path, line, id, &c.metric, record.get(col))?;
            feasible &= c.holds(v);
        }
        let start = objectives.len();
        for (c, &col) in config.criteria.iter().zip(&crit_cols) {
            objectives.push(number(path, line, id, &c.name, record.get(col))?);
        }
        if feasible {
            rows.push(row);
        } else {
            rejected += 1;
            objectives.truncate(start);
        }
    }
    let front = seeker_filter::pareto_front(&config.criteria, &rows, &objectives)?;
    let kept: HashSet<u64> = front.iter().map(|&i| rows[i]).collect();

    let out_name = config.output.as_ref().map_or_else(
        || "standard output".to_string(),
        |p| p.display().to_string(),
    );
    let write_err = |e: &dyn std::fmt::Display| FilterCmdError::Write {
        path: out_name.clone(),
        message: e.to_string(),
    };
    let sink: Box<dyn Write> = match &config.output {
        Some(p) => Box::new(File::create(p).map_err(|e| write_err(&e))?),
        None => Box::new(std::io::stdout().lock()),
    };
    let mut wtr = csv::Writer::from_writer(sink);
    wtr.write_record(&headers).map_err(|e| write_err(&e))?;
    let mut rdr = reader(path)?;
    for (row, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| csv_error(path, &e))?;
        if kept.contains(&(row as u64)) {
            wtr.write_record(&rec).map_err(|e| write_err(&e))?;
        }
    }
    wtr.flush().map_err(|e| write_err(&e))?;
    Ok(FilterSummary {
        read,
        rejected,
        kept: kept.len(),
    })
}

/// The one-line report: on standard output when the front went to a file, else on standard
/// error so it does not mix with the CSV.
pub fn report(config: &FilterConfig, s: &FilterSummary) {
    let line = format!(
        "read {} candidates, {} rejected by constraints, {} kept (non-dominated)",
        s.read, s.rejected, s.kept
    );
    if config.output.is_some() {
        // A reader gone from standard output ends nothing either.
        use std::io::Write;
        let _ = writeln!(std::io::stdout().lock(), "{line}");
    } else {
        crate::say!("{line}");
    }
}
