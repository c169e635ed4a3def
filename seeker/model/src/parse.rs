//! The text formats every input file shares: TOML, small CSV tables (a
//! header, then rows of numbers each checked against its column's physical
//! range), and the error that names the file and, where it can, the line
//! and field. CSV is split by the `csv` crate, so quoted fields, CRLF line
//! ends and the byte-order mark a spreadsheet writes read as they should.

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
        message: toml_message(&e),
    })
}

/// The longest line of a parse error quoted back, in characters: the toml
/// crate quotes the offending line whole, and one line of a file can be
/// megabytes long.
pub const MAX_QUOTED_LINE_CHARS: usize = 160;

/// The toml crate's message for `e` with each line cut to
/// [`MAX_QUOTED_LINE_CHARS`]: the line and column it names still say where
/// the fault is.
pub fn toml_message(e: &toml::de::Error) -> String {
    clip_lines(e.to_string().trim_end(), MAX_QUOTED_LINE_CHARS)
}

fn clip_lines(text: &str, max: usize) -> String {
    text.lines()
        .map(|line| match line.char_indices().nth(max) {
            Some((cut, _)) => format!(
                "{}... ({} more characters)",
                &line[..cut],
                line[cut..].chars().count()
            ),
            None => line.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// One data row of a small CSV file: its line number and trimmed fields.
pub(crate) struct CsvRow<'a> {
    path: &'a Path,
    cols: &'a [&'a str],
    pub line: usize,
    pub fields: csv::StringRecord,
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
        let field = &self.fields[k];
        let x: f64 = field
            .parse()
            .map_err(|_| err(format!("{} is not a number: {field:?}", self.cols[k])))?;
        if !x.is_finite() {
            return Err(err(format!("{} must be finite, got {field}", self.cols[k])));
        }
        match crate::ranges::cycle_column(self.cols[k]) {
            Some(range) => range
                .check(x)
                .map_err(|m| err(format!("{} {m}", self.cols[k]))),
            None => Ok(x),
        }
    }
}

/// The records of a CSV table after the header [`csv_header`] read, with
/// what numbers their lines.
pub(crate) struct CsvRecords<'a> {
    records: csv::StringRecordsIntoIter<&'a [u8]>,
    lines: LineCounter<'a>,
}

/// Line numbers from byte offsets. The csv crate's own line count leaves
/// out the blank lines it drops and the second half of a CRLF, so a file
/// written by a spreadsheet would name the wrong line; counting the line
/// ends before a record's first byte is right for LF, CRLF and CR. Offsets
/// only grow, so the count is kept.
struct LineCounter<'a> {
    text: &'a [u8],
    at: usize,
    line: usize,
}

impl LineCounter<'_> {
    /// The 1-based line of the byte at `offset`.
    fn line_at(&mut self, offset: u64) -> usize {
        let mut offset = usize::try_from(offset)
            .unwrap_or(usize::MAX)
            .min(self.text.len());
        // The crate's offset of a record after a blank line or a CRLF is
        // that of the line ends before it: the record begins past them.
        while matches!(self.text.get(offset), Some(b'\r' | b'\n')) {
            offset += 1;
        }
        if offset < self.at {
            // A record before the last one counted: count afresh.
            self.at = 0;
            self.line = 1;
        }
        for i in self.at..offset {
            // A LF ends a line, and so does a CR that no LF follows.
            let ends = match self.text[i] {
                b'\n' => true,
                b'\r' => self.text.get(i + 1).copied() != Some(b'\n'),
                _ => false,
            };
            if ends {
                self.line += 1;
            }
        }
        self.at = offset;
        self.line
    }
}

fn is_blank(record: &csv::StringRecord) -> bool {
    record.iter().all(str::is_empty)
}

fn record_line(lines: &mut LineCounter<'_>, record: &csv::StringRecord) -> usize {
    record.position().map_or(0, |p| lines.line_at(p.byte()))
}

fn csv_error(path: &Path, lines: &mut LineCounter<'_>, error: &csv::Error) -> InputError {
    InputError::Line {
        path: path.to_path_buf(),
        line: error.position().map_or(0, |p| lines.line_at(p.byte())),
        message: error.to_string(),
    }
}

/// The first non-blank line of a CSV table as its trimmed column names,
/// with its line number and the records after it; `None` for a file with
/// no line that is not blank. A byte-order mark before it is dropped.
pub(crate) fn csv_header<'a>(
    path: &Path,
    text: &'a str,
) -> Result<Option<(usize, Vec<String>, CsvRecords<'a>)>, InputError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut records = CsvRecords {
        records: csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes())
            .into_records(),
        lines: LineCounter {
            text: text.as_bytes(),
            at: 0,
            line: 1,
        },
    };
    while let Some(record) = records.records.next() {
        let record = record.map_err(|e| csv_error(path, &mut records.lines, &e))?;
        if !is_blank(&record) {
            let cols = record.iter().map(str::to_string).collect();
            let line = record_line(&mut records.lines, &record);
            return Ok(Some((line, cols, records)));
        }
    }
    Ok(None)
}

/// The data rows after the header, skipping blank lines and refusing a row
/// whose field count differs from the header's.
pub(crate) fn csv_rows<'a>(
    path: &'a Path,
    records: CsvRecords<'a>,
    cols: &'a [&'a str],
) -> impl Iterator<Item = Result<CsvRow<'a>, InputError>> + 'a {
    let CsvRecords { records, mut lines } = records;
    records.filter_map(move |record| {
        let record = match record {
            Ok(r) => r,
            Err(e) => return Some(Err(csv_error(path, &mut lines, &e))),
        };
        if is_blank(&record) {
            return None;
        }
        let line = record_line(&mut lines, &record);
        if record.len() != cols.len() {
            return Some(Err(InputError::Line {
                path: path.to_path_buf(),
                line,
                message: format!("expected {} fields, got {}", cols.len(), record.len()),
            }));
        }
        Some(Ok(CsvRow {
            path,
            cols,
            line,
            fields: record,
        }))
    })
}
