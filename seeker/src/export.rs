//! Writing a run's rows page by page: the survivors, or every result, of a
//! run in its database or on a running seeker, as CSV, JSON or an aligned
//! table, holding one page of rows at a time, so that `seeker export --all`
//! of a 100k study or `seeker survivors --seeker` of a large front takes
//! the memory of a page, not of the run (issue #27). The columns come from
//! the spec recorded with the run: its design variables and every metric
//! its tests give, the same for every page.

use std::collections::BTreeSet;
use std::io::Write;

use seeker_client::control::ControlClient;
use seeker_model::space::Space;
use seeker_store::{AnyStore, JobState, Paging, Store};
use unicode_width::UnicodeWidthStr;

use crate::results::{Opened, ResultsError, Row, RunSource, open};

/// Which rows a read command writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    Survivors,
    /// Every stored result, each with whether it survives.
    All,
}

/// How the rows are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Aligned columns for a terminal: read twice, once for the widths.
    Table,
    Csv,
    /// One array of objects, written an object at a time.
    Json,
}

/// Rows a page: about 10 KB each with a study's hundred metrics, so a page
/// is about 10 MB however large the run.
const PAGE_ROWS: u32 = 1_000;

/// The columns of a run's rows: its design variables, in the order tables
/// show them, and every metric its results carry, sorted.
#[derive(Debug, Clone, PartialEq)]
pub struct Columns {
    pub vars: Vec<String>,
    pub metrics: Vec<String>,
}

impl Columns {
    /// The columns of the run `space` describes.
    pub fn of(space: &Space) -> Self {
        Self {
            vars: space
                .variables_in_order()
                .into_iter()
                .map(|v| v.name.to_string())
                .collect(),
            metrics: seeker_model::spec::result_metric_names(space),
        }
    }
}

/// Where the pages come from: the run's database, or a running seeker.
enum Reader {
    Store(AnyStore),
    Seeker(Box<ControlClient>),
}

/// The rows of a run, a page at a time, in job order.
struct Pager {
    reader: Reader,
    which: Which,
    /// For [`Which::All`], the survivors' ids (8 bytes each), read first.
    survivors: BTreeSet<u64>,
    after: Option<u64>,
    done: bool,
}

impl Pager {
    /// Opens `source` for `which`; returns the pager and the run's spec
    /// with where it came from.
    async fn open(
        source: &RunSource,
        which: Which,
    ) -> Result<(Self, String, String), ResultsError> {
        let (reader, spec, origin) = match open(source).await? {
            Opened::Store(store, url) => {
                let info = store
                    .run_info()
                    .await?
                    .ok_or_else(|| ResultsError::NoRun(url.clone()))?;
                (Reader::Store(store), info.meta.spec, url)
            }
            Opened::Seeker { url, token, tls } => {
                let client = ControlClient::connect_with(url, token, tls).await?;
                let spec = client.spec().await?;
                (Reader::Seeker(Box::new(client)), spec, url.to_string())
            }
        };
        let mut pager = Self {
            reader,
            which,
            survivors: BTreeSet::new(),
            after: None,
            done: false,
        };
        if which == Which::All {
            let mut ids = BTreeSet::new();
            let mut survivors = Self {
                which: Which::Survivors,
                ..pager
            };
            while let Some(page) = survivors.next_page().await? {
                ids.extend(page.iter().map(|r| r.job_id));
            }
            pager = Self {
                which: Which::All,
                survivors: ids,
                after: None,
                done: false,
                ..survivors
            };
        }
        Ok((pager, spec, origin))
    }

    /// The next page, or `None` past the last.
    async fn next_page(&mut self) -> Result<Option<Vec<Row>>, ResultsError> {
        if self.done {
            return Ok(None);
        }
        let rows: Vec<Row> = match (&self.reader, self.which) {
            (Reader::Store(store), Which::Survivors) => store
                .survivors_page(self.after, PAGE_ROWS)
                .await?
                .into_iter()
                .map(|r| Row {
                    job_id: r.job_id,
                    state: "survivor".into(),
                    design: r.design,
                    metrics: r.metrics,
                })
                .collect(),
            (Reader::Store(store), Which::All) => store
                .results_page(self.after, PAGE_ROWS)
                .await?
                .into_iter()
                .map(|r| Row {
                    job_id: r.job_id,
                    state: if self.survivors.contains(&r.job_id) {
                        "survivor".into()
                    } else if r.state == JobState::Rejected {
                        "rejected".into()
                    } else {
                        "done".into()
                    },
                    design: r.design,
                    metrics: r.metrics,
                })
                .collect(),
            (Reader::Seeker(client), Which::Survivors) => {
                let page = client.survivors_page(self.after).await?;
                // A seeker without paging sends every survivor in one page
                // without `more`.
                if !page.more {
                    self.done = true;
                }
                page.survivors
                    .into_iter()
                    .map(|s| {
                        Ok(Row {
                            job_id: s.job_id,
                            state: "survivor".into(),
                            design: seeker_model::job::design_from_proto(&s.design)
                                .map_err(ResultsError::Malformed)?,
                            metrics: s.metrics.into_iter().collect(),
                        })
                    })
                    .collect::<Result<_, ResultsError>>()?
            }
            (Reader::Seeker(client), Which::All) => client
                .results_page(self.after, PAGE_ROWS)
                .await?
                .results
                .into_iter()
                .map(|r| {
                    Ok(Row {
                        job_id: r.job_id,
                        state: if self.survivors.contains(&r.job_id) {
                            "survivor".into()
                        } else {
                            r.state
                        },
                        design: seeker_model::job::design_from_proto(&r.design)
                            .map_err(ResultsError::Malformed)?,
                        metrics: r.metrics.into_iter().collect(),
                    })
                })
                .collect::<Result<_, ResultsError>>()?,
        };
        match rows.last() {
            // Pages follow job order; one that does not move on would be
            // asked for again and again.
            Some(last) if self.after.is_none_or(|a| last.job_id > a) => {
                self.after = Some(last.job_id);
                Ok(Some(rows))
            }
            _ => {
                self.done = true;
                Ok(None)
            }
        }
    }
}

/// Writes the rows `which` of the run at `source` to `out` as `format`;
/// a table shows the design variables and `table_metrics` (every metric
/// when it is empty). Returns how many rows were written.
pub async fn write_rows(
    source: &RunSource,
    which: Which,
    format: Format,
    table_metrics: &[String],
    out: &mut dyn Write,
) -> Result<u64, ResultsError> {
    let (mut pager, spec, origin) = Pager::open(source, which).await?;
    let space = seeker_model::spec::space_from_spec(&spec, &origin)
        .map_err(|e| ResultsError::Spec(e.to_string()))?;
    let cols = Columns::of(&space);
    let mut n = 0;
    match format {
        Format::Csv => {
            write_csv_record(out, &csv_header(&cols))?;
            while let Some(page) = pager.next_page().await? {
                for r in &page {
                    write_csv_record(out, &csv_cells(r, &cols))?;
                    n += 1;
                }
            }
        }
        Format::Json => {
            out.write_all(b"[")?;
            while let Some(page) = pager.next_page().await? {
                for r in &page {
                    if n > 0 {
                        out.write_all(b",")?;
                    }
                    out.write_all(json_object(r).as_bytes())?;
                    n += 1;
                }
            }
            out.write_all(b"]\n")?;
        }
        Format::Table => {
            let metrics = if table_metrics.is_empty() {
                cols.metrics.clone()
            } else {
                table_metrics.to_vec()
            };
            // The widths first, from every row, then the rows again: two
            // reads of the run rather than the run in memory. On a running
            // seeker a row may change between the two; it is then written
            // as it is the second time, wider if need be.
            let header = table_header(&cols, &metrics);
            let mut widths: Vec<usize> = header.iter().map(|c| c.width()).collect();
            while let Some(page) = pager.next_page().await? {
                for r in &page {
                    widen(&mut widths, &table_cells(r, &cols, &metrics));
                }
            }
            out.write_all(table_line(&header, &widths).as_bytes())?;
            let (mut again, _, _) = Pager::open(source, which).await?;
            while let Some(page) = again.next_page().await? {
                for r in &page {
                    out.write_all(
                        table_line(&table_cells(r, &cols, &metrics), &widths).as_bytes(),
                    )?;
                    n += 1;
                }
            }
        }
    }
    out.flush()?;
    Ok(n)
}

fn csv_header(cols: &Columns) -> Vec<String> {
    let mut header = vec!["job_id".to_string(), "state".to_string()];
    header.extend(cols.vars.iter().cloned());
    header.extend(cols.metrics.iter().cloned());
    header
}

/// A CSV row: `job_id,state,<design variables>,<metrics>`; a variable the
/// candidate does not set, or a metric it lacks, is left empty.
fn csv_cells(r: &Row, cols: &Columns) -> Vec<String> {
    let mut rec = vec![r.job_id.to_string(), r.state.clone()];
    rec.extend(
        cols.vars
            .iter()
            .map(|v| r.design.get(v).map_or(String::new(), |v| v.to_string())),
    );
    rec.extend(
        cols.metrics
            .iter()
            .map(|m| r.metrics.get(m).map_or(String::new(), |x| x.to_string())),
    );
    rec
}

/// One record, quoted as CSV needs, written at once.
fn write_csv_record(out: &mut dyn Write, cells: &[String]) -> Result<(), ResultsError> {
    let mut w = csv::Writer::from_writer(vec![]);
    // Into a Vec a record cannot fail to be written.
    let _ = w.write_record(cells);
    out.write_all(&w.into_inner().unwrap_or_default())?;
    Ok(())
}

fn json_object(r: &Row) -> String {
    serde_json::json!({
        "job_id": r.job_id,
        "state": r.state,
        "design": r.design,
        "metrics": r.metrics,
    })
    .to_string()
}

fn table_header(cols: &Columns, metrics: &[String]) -> Vec<String> {
    let mut header = vec!["job".to_string()];
    header.extend(cols.vars.iter().cloned());
    header.extend(metrics.iter().cloned());
    header
}

fn table_cells(r: &Row, cols: &Columns, metrics: &[String]) -> Vec<String> {
    let mut row = vec![r.job_id.to_string()];
    row.extend(cols.vars.iter().map(|v| {
        r.design
            .get(v)
            .map_or_else(|| "-".to_string(), |v| v.to_string())
    }));
    row.extend(
        metrics
            .iter()
            .map(|m| r.metrics.get(m).map_or("-".into(), |x| format!("{x:.4}"))),
    );
    row
}

fn widen(widths: &mut [usize], cells: &[String]) {
    for (w, c) in widths.iter_mut().zip(cells) {
        *w = (*w).max(c.width());
    }
}

/// A table line, each cell right-aligned to its column by display width:
/// a byte count misaligns `µ` or `Ä`, a char count wide (CJK) characters.
fn table_line(cells: &[String], widths: &[usize]) -> String {
    let line: Vec<String> = cells
        .iter()
        .zip(widths)
        .map(|(c, w)| format!("{}{c}", " ".repeat(w.saturating_sub(c.width()))))
        .collect();
    let mut text = line.join("  ").trim_end().to_string();
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_model::job::{Design, DesignValue, Metrics};

    fn row(job_id: u64, storage: &str, fuel: f64) -> Row {
        Row {
            job_id,
            state: "survivor".into(),
            design: Design::from([("storage".into(), DesignValue::Text(storage.into()))]),
            metrics: Metrics::from([("fuel_gal".into(), fuel)]),
        }
    }

    #[test]
    fn a_table_aligns_non_ascii_values_by_display_width() {
        // `µcap` is 5 bytes and 4 columns wide, `超级电容` 12 bytes and 8.
        let rows = [
            row(1, "µcap", 5.41),
            row(2, "nimh", 5.86),
            row(3, "超级电容", 5.5),
        ];
        let cols = Columns {
            vars: vec!["storage".into()],
            metrics: vec!["fuel_gal".into()],
        };
        let header = table_header(&cols, &cols.metrics);
        let mut widths: Vec<usize> = header.iter().map(|c| c.width()).collect();
        for r in &rows {
            widen(&mut widths, &table_cells(r, &cols, &cols.metrics));
        }
        let mut table = table_line(&header, &widths);
        for r in &rows {
            table.push_str(&table_line(&table_cells(r, &cols, &cols.metrics), &widths));
        }
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines.len(), 4, "{table}");
        // Every line ends at the same column, the fuel's last digit.
        let ends: Vec<usize> = lines.iter().map(|l| l.width()).collect();
        assert!(ends.iter().all(|&w| w == ends[0]), "{ends:?}\n{table}");
        // And the storage column's right edge is the same on every row.
        let edge = |l: &str| l[..l.find(" 5.").unwrap_or(l.len())].width();
        assert_eq!(edge(lines[1]), edge(lines[2]), "{table}");
        assert_eq!(edge(lines[1]), edge(lines[3]), "{table}");
    }

    #[test]
    fn csv_leaves_what_a_row_lacks_empty_and_quotes_what_needs_it() {
        let cols = Columns {
            vars: vec!["storage".into(), "cell_resistance_ohm".into()],
            metrics: vec!["a.x".into(), "fuel_gal".into()],
        };
        let mut out = vec![];
        write_csv_record(&mut out, &csv_cells(&row(7, "a,b", 5.5), &cols)).unwrap();
        assert_eq!(
            String::from_utf8(out).unwrap(),
            "7,survivor,\"a,b\",,,5.5\n"
        );
    }
}
