//! The truth a guided search is measured against: every candidate of a space
//! evaluated once, written as a table the front-recovery benchmark
//! (`cargo bench -p seeker-search --bench front_recovery`) and the pymoo
//! script (`bench/pymoo/run.sh`) both read, so that the search and pymoo
//! are judged on exactly the same problem.
//!
//! The table has one row per candidate of the space (excluded ones are left
//! out): the candidate's search levels (one column per search variable of
//! `seeker_model::space::search`), its criteria as minimised objectives (max
//! criteria negated), and its constraint violation (the number of the
//! space's constraints it breaks, 0 = feasible). Evaluating the 100k FMTV
//! space takes minutes, so the table is cached under `target/search/` and
//! only rebuilt when it is missing.
//!
//! `cargo bench -p seeker --bench exhaustive_table -- [SPACE]` (the default
//! space is `examples/fmtv-study-100k.toml`).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use seeker_model::evaluate::Evaluator;
use seeker_model::space::{Sense, Space};

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let space_path = args
        .first()
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("examples/fmtv-study-100k.toml"));
    let stem = space_path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("space")
        .to_string();
    let out_dir = root.join("target/search");
    std::fs::create_dir_all(&out_dir).expect("target/search");
    let out = out_dir.join(format!("{stem}.table.csv"));
    if out.exists() {
        println!("{} exists; delete it to evaluate again", out.display());
        return;
    }
    let space = Space::load(&space_path).expect("the space");
    let encoding = space.search_encoding();
    let evaluator = Evaluator::new(&space).expect("the evaluator");
    let candidates: Vec<_> = space.candidates().collect();
    let n = candidates.len();
    let threads = std::thread::available_parallelism().map_or(1, |p| p.get());
    println!(
        "evaluating {n} candidates of {} on {threads} threads",
        space_path.display()
    );
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let mut rows: Vec<Option<String>> = vec![None; n];
    let chunks: Vec<Vec<(usize, String)>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = vec![];
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break;
                        }
                        let c = &candidates[i];
                        let levels = encoding.levels_of(c.index).expect("a candidate's levels");
                        let mut row: Vec<String> = levels.iter().map(|l| l.to_string()).collect();
                        match evaluator.evaluate(&c.design) {
                            Ok(m) => {
                                for crit in &space.criteria {
                                    let v = m.get(&crit.metric).copied().unwrap_or(f64::NAN);
                                    let v = match crit.sense {
                                        Sense::Minimize => v,
                                        Sense::Maximize => -v,
                                    };
                                    row.push(format!("{v:e}"));
                                }
                                let broken = space
                                    .constraints
                                    .iter()
                                    .filter(|k| !m.get(&k.metric).is_some_and(|v| k.holds(*v)))
                                    .count();
                                row.push(broken.to_string());
                            }
                            // A candidate the models refuse counts as
                            // breaking every constraint and one more.
                            Err(_) => {
                                for _ in &space.criteria {
                                    row.push("inf".into());
                                }
                                row.push((space.constraints.len() + 1).to_string());
                            }
                        }
                        mine.push((i, row.join(",")));
                        if i.is_multiple_of(5000) {
                            eprintln!("  {i}/{n} after {:.0} s", started.elapsed().as_secs_f64());
                        }
                    }
                    mine
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().expect("an evaluation thread"))
            .collect()
    });
    for (i, row) in chunks.into_iter().flatten() {
        rows[i] = Some(row);
    }
    let tmp = out.with_extension("csv.tmp");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp).expect("the table"));
    let mut header: Vec<String> = encoding.names().to_vec();
    header.extend(space.criteria.iter().map(|c| {
        format!(
            "obj:{}:{}",
            c.metric,
            if c.sense == Sense::Minimize {
                "min"
            } else {
                "max"
            }
        )
    }));
    header.push("violation".into());
    writeln!(f, "{}", header.join(",")).expect("write");
    writeln!(
        f,
        "# levels,{}",
        encoding
            .level_counts()
            .iter()
            .map(|l| l.to_string())
            .collect::<Vec<_>>()
            .join(",")
    )
    .expect("write");
    for row in rows.into_iter().flatten() {
        writeln!(f, "{row}").expect("write");
    }
    f.flush().expect("write");
    drop(f);
    std::fs::rename(&tmp, &out).expect("the table");
    let s = started.elapsed().as_secs_f64();
    println!(
        "{n} candidates in {s:.1} s ({:.2} ms each, wall), table {}",
        1e3 * s / n as f64,
        out.display()
    );
}
