//! How much of the true front a guided search finds against evaluations
//! spent, on problems small enough to enumerate: the synthetic DTLZ2 grid
//! of `table::dtlz2_grid` (its front known) and, when its table has been
//! built (`cargo bench -p seeker --bench exhaustive_table`), the 100k FMTV
//! space evaluated exhaustively. For each it runs this crate's NSGA-II and
//! `refine`, and pymoo's NSGA-II on the same table with the same budget and
//! population (`bench/pymoo/run.sh`), and prints for each, at 0.5, 1, 2, 5, 10 and 20 %
//! of the space's evaluations: the hypervolume of the front found relative
//! to the exhaustive front's, the share of the true front recovered, and
//! the IGD, all in objectives normalised by the true front's ideal and
//! nadir with the reference point at 1.1. Means and worst over seeds.
//!
//! `cargo bench -p seeker-search --bench front_recovery [-- --seeds N] [-- --no-pymoo]`
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use seeker_search::indicators::{Normalizer, hypervolume, igd, nondominated, recovered_share};
use seeker_search::table::{Table, dtlz2_grid};
use seeker_search::{Config, Evaluated, Search, Strategy};

const POPULATION: usize = 100;
const FRACTIONS: [f64; 6] = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2];

/// What one run found at one checkpoint.
#[derive(Debug, Clone, Copy)]
struct Point {
    hv_ratio: f64,
    share: f64,
    igd: f64,
}

struct Truth {
    front: Vec<Vec<f64>>,
    norm: Normalizer,
    reference: Vec<f64>,
    hv: f64,
}

impl Truth {
    fn of(table: &Table) -> Truth {
        let front = table.true_front();
        let norm = Normalizer::of_front(&front).expect("a feasible point");
        let reference = vec![1.1; front[0].len()];
        let hv = hypervolume(&norm.apply_all(&front), &reference);
        Truth {
            front,
            norm,
            reference,
            hv,
        }
    }

    /// The indicators of the first `n` evaluations of a run.
    fn judge(&self, log: &[Evaluated], n: usize) -> Point {
        let feasible: Vec<Vec<f64>> = log[..n.min(log.len())]
            .iter()
            .filter(|e| e.violation == 0.0 && e.objectives.iter().all(|f| f.is_finite()))
            .map(|e| e.objectives.clone())
            .collect();
        let found = nondominated(&feasible);
        let found_n = self.norm.apply_all(&found);
        Point {
            hv_ratio: hypervolume(&found_n, &self.reference) / self.hv,
            share: recovered_share(&found, &self.front),
            igd: igd(&found_n, &self.norm.apply_all(&self.front)),
        }
    }
}

fn run_ours(table: &Table, strategy: Strategy, budget: usize, seed: u64) -> Vec<Evaluated> {
    let cfg = Config {
        strategy,
        population: POPULATION,
        budget,
        seed,
    };
    let mut search = Search::new(cfg, table).expect("a valid configuration");
    let mut log = vec![];
    loop {
        let proposals = search.propose();
        if proposals.is_empty() {
            break;
        }
        let results: Vec<Evaluated> = proposals
            .iter()
            .map(|x| table.lookup(x).expect("proposals are table rows").clone())
            .collect();
        search.tell(&results).expect("results of the proposals");
        log.extend(results);
    }
    log
}

/// A level vector pymoo evaluated, looked up as its script did: directly,
/// else with the variables of branch arms set to 0, else infeasible.
fn lookup_like_pymoo(table: &Table, x: &[u32]) -> Evaluated {
    if let Some(e) = table.lookup(x) {
        return e.clone();
    }
    let y: Vec<u32> = x
        .iter()
        .zip(&table.names)
        .map(|(l, n)| if n.contains('[') { 0 } else { *l })
        .collect();
    table.lookup(&y).cloned().unwrap_or(Evaluated {
        x: x.to_vec(),
        objectives: vec![f64::INFINITY; table.objective_names.len()],
        violation: f64::INFINITY,
    })
}

fn run_pymoo(
    root: &Path,
    table_path: &Path,
    table: &Table,
    budget: usize,
    seeds: &[u64],
) -> Result<Vec<Vec<Evaluated>>, String> {
    let out = table_path.with_extension("pymoo.csv");
    let mut cmd = Command::new(root.join("bench/pymoo/run.sh"));
    cmd.arg(table_path)
        .arg(budget.to_string())
        .arg(POPULATION.to_string())
        .arg(&out);
    for s in seeds {
        cmd.arg(s.to_string());
    }
    let status = cmd.status().map_err(|e| format!("cannot run it: {e}"))?;
    if !status.success() {
        return Err(format!("it exited with {status}"));
    }
    let text = std::fs::read_to_string(&out).map_err(|e| e.to_string())?;
    let mut logs: Vec<Vec<Evaluated>> = vec![vec![]; seeds.len()];
    for line in text.lines() {
        let cells: Vec<u64> = line
            .split(',')
            .map(|c| c.parse::<u64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("its output: {e}"))?;
        let Some(k) = seeds.iter().position(|s| *s == cells[0]) else {
            continue;
        };
        let x: Vec<u32> = cells[1..].iter().map(|&l| l as u32).collect();
        logs[k].push(lookup_like_pymoo(table, &x));
    }
    Ok(logs)
}

fn report(name: &str, checkpoints: &[usize], runs: &[Vec<Point>]) {
    for (c, &evals) in checkpoints.iter().enumerate() {
        let at: Vec<Point> = runs.iter().map(|r| r[c]).collect();
        let n = at.len() as f64;
        let mean = |f: fn(&Point) -> f64| at.iter().map(f).sum::<f64>() / n;
        let worst_hv = at.iter().map(|p| p.hv_ratio).fold(f64::INFINITY, f64::min);
        println!(
            "  {name:<14} {evals:>7}  {:>8.4} ({:.4})  {:>7.3}  {:>8.4}",
            mean(|p| p.hv_ratio),
            worst_hv,
            mean(|p| p.share),
            mean(|p| p.igd),
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds_n: u64 = args
        .iter()
        .position(|a| a == "--seeds")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let with_pymoo = !args.iter().any(|a| a == "--no-pymoo");
    let seeds: Vec<u64> = (1..=seeds_n).collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = root.join("target/search");
    std::fs::create_dir_all(&dir).expect("target/search");

    let synthetic = dir.join("dtlz2-grid.table.csv");
    std::fs::write(&synthetic, dtlz2_grid().to_csv()).expect("the synthetic table");
    let mut tables: Vec<PathBuf> = vec![synthetic];
    let fmtv = dir.join("fmtv-study-100k.table.csv");
    if fmtv.exists() {
        tables.push(fmtv);
    } else {
        println!(
            "{} is missing: `cargo bench -p seeker --bench exhaustive_table` builds it",
            fmtv.display()
        );
    }

    for path in &tables {
        let text = std::fs::read_to_string(path).expect("the table");
        let table = Table::parse(&text).expect("a table");
        let started = Instant::now();
        let truth = Truth::of(&table);
        println!();
        println!(
            "{}: {} points, {} objectives, true front {} points (its hypervolume in {:.1} s)",
            path.file_name().and_then(|n| n.to_str()).unwrap_or("table"),
            table.rows.len(),
            table.objective_names.len(),
            truth.front.len(),
            started.elapsed().as_secs_f64()
        );
        let checkpoints: Vec<usize> = FRACTIONS
            .iter()
            .map(|f| (f * table.rows.len() as f64).ceil() as usize)
            .collect();
        let budget = *checkpoints.last().expect("checkpoints");
        println!(
            "  {:<14} {:>7}  {:>8} {:>8}  {:>7}  {:>8}",
            "method", "evals", "HV ratio", "(worst)", "share", "IGD"
        );
        for strategy in [Strategy::Nsga2, Strategy::Refine] {
            let started = Instant::now();
            let runs: Vec<Vec<Point>> = seeds
                .iter()
                .map(|&seed| {
                    let log = run_ours(&table, strategy, budget, seed);
                    checkpoints.iter().map(|&c| truth.judge(&log, c)).collect()
                })
                .collect();
            report(&format!("seeker {}", strategy.name()), &checkpoints, &runs);
            eprintln!(
                "  ({} runs and their indicators in {:.1} s)",
                strategy.name(),
                started.elapsed().as_secs_f64()
            );
        }
        if with_pymoo {
            match run_pymoo(&root, path, &table, budget, &seeds) {
                Ok(logs) => {
                    let n = logs.len().max(1) as f64;
                    let distinct: f64 = logs
                        .iter()
                        .map(|log| {
                            let mut xs: Vec<&Vec<u32>> = log.iter().map(|e| &e.x).collect();
                            xs.sort();
                            xs.dedup();
                            xs.len() as f64
                        })
                        .sum::<f64>()
                        / n;
                    let invalid: f64 = logs
                        .iter()
                        .map(|log| log.iter().filter(|e| e.violation.is_infinite()).count() as f64)
                        .sum::<f64>()
                        / n;
                    println!(
                        "  (pymoo's {budget} evaluations: {distinct:.0} distinct points on average, \
                         {invalid:.0} of them not points of the space)"
                    );
                    let runs: Vec<Vec<Point>> = logs
                        .iter()
                        .map(|log| checkpoints.iter().map(|&c| truth.judge(log, c)).collect())
                        .collect();
                    report("pymoo nsga2", &checkpoints, &runs);
                }
                Err(e) => {
                    println!("  pymoo nsga2: not run: bench/pymoo/run.sh: {e}");
                    if std::env::var("CI").is_ok_and(|v| v == "true") {
                        panic!("pymoo must run under CI");
                    }
                }
            }
        }
    }
}
