//! The design space: `space.toml`, written by hand by an engineer, parsed,
//! checked and enumerated lazily into candidate designs.
//!
//! A space names the base vehicle file and powertrain, the design variables
//! (lists, or ranges `{ start, stop, step }`), variables that vary together
//! (`[[coupled]]`: the i-th values go together, not a product), variables
//! that only apply to one value of another (`[branch.storage_type.ultracapacitor]`:
//! they multiply that branch only), exclusions, the tests every candidate
//! runs, and the criteria and constraints the filter applies.
//!
//! Candidates are numbered: candidate `i` is decoded from `i` in a mixed
//! radix over the space's axes, so the seeker can enumerate a million
//! candidates in chunks without holding them, and a restart finds candidate
//! `i` again. Exclusions are skipped during enumeration.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::design::{self, VARIABLES, Value};

mod search;
pub use search::{SearchEncoding, SearchSettings};

/// A space file that cannot be used; always names the file, and the line
/// and field where it can.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpaceError {
    #[error("cannot read {path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}, line {line}: {field}: {message}")]
    Field {
        path: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
}

/// How a variable's values are written.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum ValuesSpec {
    Numbers(Vec<f64>),
    Names(Vec<String>),
    Range { start: f64, stop: f64, step: f64 },
    Number(f64),
    Name(String),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TestSpecFile {
    name: String,
    kind: String,
    #[serde(default)]
    grade_pct: Option<f64>,
    #[serde(default)]
    terrain: Option<String>,
    #[serde(default)]
    cycle: Option<String>,
    #[serde(default)]
    mission: Option<String>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    distance_m: Option<f64>,
    #[serde(default)]
    micro_trips: Option<String>,
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    inflation_kpa: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectivesFile {
    criteria: Vec<String>,
    #[serde(default)]
    constraints: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpaceFile {
    vehicle: String,
    powertrain: String,
    #[serde(default)]
    controller: Option<String>,
    #[serde(default)]
    variables: BTreeMap<String, ValuesSpec>,
    #[serde(default)]
    coupled: Vec<BTreeMap<String, ValuesSpec>>,
    #[serde(default)]
    branch: BTreeMap<String, BTreeMap<String, BTreeMap<String, ValuesSpec>>>,
    #[serde(default)]
    exclude: Vec<BTreeMap<String, toml::Value>>,
    tests: Vec<TestSpecFile>,
    objectives: ObjectivesFile,
    #[serde(default)]
    search: Option<search::SearchFile>,
}

/// One test every candidate runs.
#[derive(Debug, Clone, PartialEq)]
pub enum TestKind {
    Accel {
        grade_pct: f64,
        terrain: String,
    },
    /// A cycle file, resolved against the space file's folder.
    Cycle {
        path: PathBuf,
        terrain: String,
    },
    /// A cycle built once from a mission profile for the base vehicle's
    /// stock conventional truck, so that every candidate drives the same
    /// cycle (the paper's way out of its "chicken and egg": a baseline
    /// powertrain bounds the demands). Real-world cycles draw micro-trips
    /// from `micro_trips`; linear-mode ones need none.
    Mission {
        mission: PathBuf,
        target: sim_core::mission::Target,
        micro_trips: Option<PathBuf>,
        seed: u64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct TestDef {
    pub name: String,
    pub kind: TestKind,
    /// Tire pressure for this test (central tire inflation), if not the
    /// vehicle file's.
    pub inflation_pressure_pa: Option<f64>,
}

/// Minimize or maximize.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    Min,
    Max,
}

/// A criterion: a test's metric, as `test.metric`, and its sense.
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    pub metric: String,
    pub sense: Sense,
}

/// A hard constraint `test.metric op value`, checked before dominance: the
/// Filter's own type, so that the space and `seeker filter` read constraints
/// the same way.
pub use seeker_filter::Constraint;

/// One axis of the mixed radix: a list of assignments, each setting one or
/// more variables (more for a coupled group).
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    choices: Vec<Vec<(&'static str, Value)>>,
}

/// A branching variable: each of its values brings its own extra axes.
#[derive(Debug, Clone, PartialEq)]
struct Branching {
    name: &'static str,
    /// (value, extra axes, candidates in this branch).
    arms: Vec<(Value, Vec<Axis>, u64)>,
    total: u64,
}

/// A validated design space.
#[derive(Debug, Clone, PartialEq)]
pub struct Space {
    pub path: PathBuf,
    pub vehicle: PathBuf,
    pub powertrain: crate::simulate::PowertrainKind,
    pub controller: sim_core::spec::ControllerKind,
    pub tests: Vec<TestDef>,
    pub criteria: Vec<Criterion>,
    pub constraints: Vec<Constraint>,
    /// How the run explores the space: every candidate, or a guided search.
    pub search: search::SearchSettings,
    axes: Vec<Axis>,
    branchings: Vec<Branching>,
    exclusions: Vec<Vec<(&'static str, Value)>>,
    size: u64,
}

/// A candidate design: its number in the space and its assignments, in the
/// order of [`design::VARIABLES`].
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub index: u64,
    pub design: Vec<(&'static str, Value)>,
}

/// The line of `key` in the text, searching from the `[section]` header
/// (or `[[section]]`) when one is given; 1 when nothing better is found.
fn line_of(text: &str, section: Option<&str>, key: &str) -> usize {
    let mut in_section = section.is_none();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('[') {
            let header = line.trim_start_matches('[').trim_end_matches(']').trim();
            in_section = section.is_some_and(|s| header == s);
            continue;
        }
        if in_section {
            let k = line
                .split('=')
                .next()
                .unwrap_or("")
                .trim()
                .trim_matches('"');
            if k == key && line.contains('=') {
                return i + 1;
            }
        }
    }
    1
}

/// Values a range spans, inclusive of `stop` up to rounding.
fn range_values(start: f64, stop: f64, step: f64) -> Result<Vec<f64>, String> {
    if !(start.is_finite() && stop.is_finite() && step.is_finite()) {
        return Err("range bounds and step must be finite numbers".into());
    }
    if step == 0.0 {
        return Err("range step must not be zero".into());
    }
    if (stop - start) * step < 0.0 {
        return Err(format!(
            "a step of {step} never goes from {start} to {stop}"
        ));
    }
    let n = ((stop - start) / step + 1e-9).floor() as u64 + 1;
    if n > 1_000_000 {
        return Err(format!(
            "range has {n} values; more than a million on one axis is surely a typo"
        ));
    }
    // Round to 12 significant digits so that 9.0 + 3 * 0.4 is 10.2, not
    // 10.200000000000001, in tables and in the design a worker rebuilds.
    Ok((0..n)
        .map(|k| {
            let x = start + k as f64 * step;
            let scale = 10f64.powi(11 - x.abs().log10().floor().max(-300.0) as i32);
            if x == 0.0 {
                0.0
            } else {
                (x * scale).round() / scale
            }
        })
        .collect())
}

impl Space {
    /// Reads and validates a space file.
    pub fn load(path: &Path) -> Result<Space, SpaceError> {
        use crate::inputs::InputError;
        let text = crate::files::read_bounded(path, crate::files::Kind::SPACE).map_err(|e| {
            let path = path.to_path_buf();
            match e {
                InputError::Read { error, .. } => SpaceError::Read {
                    path,
                    message: error.to_string(),
                },
                other => SpaceError::Syntax {
                    path,
                    message: match other {
                        InputError::Parse { message, .. } => message,
                        other => other.to_string(),
                    },
                },
            }
        })?;
        Space::parse(path, &text)
    }

    pub fn parse(path: &Path, text: &str) -> Result<Space, SpaceError> {
        let file: SpaceFile = toml::from_str(text).map_err(|e| SpaceError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let err =
            |section: Option<&str>, key: &str, field: String, message: String| SpaceError::Field {
                path: path.to_path_buf(),
                line: line_of(text, section, key),
                field,
                message,
            };
        let dir = path.parent().unwrap_or(Path::new("."));

        let powertrain = match file.powertrain.as_str() {
            "series" => crate::simulate::PowertrainKind::Series,
            "conventional" => crate::simulate::PowertrainKind::Conventional,
            other => {
                return Err(err(
                    None,
                    "powertrain",
                    "powertrain".into(),
                    format!("must be series or conventional, got {other:?}"),
                ));
            }
        };
        let controller = match file.controller.as_deref().unwrap_or("ecms") {
            "ecms" => sim_core::spec::ControllerKind::Ecms,
            "thermostat" => sim_core::spec::ControllerKind::Thermostat,
            other => {
                return Err(err(
                    None,
                    "controller",
                    "controller".into(),
                    format!("must be ecms or thermostat, got {other:?}"),
                ));
            }
        };

        let known_var = |name: &str,
                         field: String,
                         section: Option<&str>|
         -> Result<&'static str, SpaceError> {
            design::variable(name).map(|v| v.name).ok_or_else(|| {
                err(
                    section,
                    name,
                    field,
                    format!(
                        "unknown design variable; known: {}",
                        VARIABLES
                            .iter()
                            .map(|v| v.name)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })
        };
        // Every variable is set in one place only (a variable may appear in
        // several arms of a branch, since only one arm applies at a time).
        let mut seen: BTreeMap<&'static str, String> = BTreeMap::new();
        let taken = |seen: &BTreeMap<&'static str, String>,
                     var: &'static str,
                     field: &str,
                     section: Option<&str>| {
            match seen.get(var) {
                Some(prev) => Err(err(
                    section,
                    var,
                    field.to_string(),
                    format!("is already set in {prev}"),
                )),
                None => Ok(()),
            }
        };
        let values = |spec: &ValuesSpec,
                      var: &'static str,
                      field: &str,
                      section: Option<&str>|
         -> Result<Vec<Value>, SpaceError> {
            let textual = design::variable(var).is_some_and(|v| v.textual);
            let vals: Vec<Value> = match spec {
                ValuesSpec::Numbers(xs) if !textual => {
                    xs.iter().map(|x| Value::Number(*x)).collect()
                }
                ValuesSpec::Number(x) if !textual => vec![Value::Number(*x)],
                ValuesSpec::Names(xs) if textual => {
                    xs.iter().map(|x| Value::Text(x.clone())).collect()
                }
                ValuesSpec::Name(x) if textual => vec![Value::Text(x.clone())],
                ValuesSpec::Range { start, stop, step } if !textual => {
                    range_values(*start, *stop, *step)
                        .map_err(|m| err(section, var, field.to_string(), m))?
                        .into_iter()
                        .map(Value::Number)
                        .collect()
                }
                _ => {
                    return Err(err(
                        section,
                        var,
                        field.to_string(),
                        if textual {
                            "takes names, e.g. [\"ultracapacitor\", \"nimh\"]".into()
                        } else {
                            "takes numbers: a list [a, b, ...] or a range { start, stop, step }"
                                .into()
                        },
                    ));
                }
            };
            if vals.is_empty() {
                return Err(err(section, var, field.to_string(), "has no values".into()));
            }
            for v in &vals {
                design::check(var, v)
                    .map_err(|e| err(section, var, field.to_string(), e.to_string()))?;
            }
            Ok(vals)
        };

        let mut axes = vec![];
        let mut branch_values: BTreeMap<&'static str, Vec<Value>> = BTreeMap::new();
        for (name, spec) in &file.variables {
            let var = known_var(name, format!("variables.{name}"), Some("variables"))?;
            seen.insert(var, "variables".into());
            let vals = values(spec, var, &format!("variables.{name}"), Some("variables"))?;
            if file.branch.contains_key(name) {
                branch_values.insert(var, vals);
            } else {
                axes.push(Axis {
                    choices: vals.into_iter().map(|v| vec![(var, v)]).collect(),
                });
            }
        }
        for (k, group) in file.coupled.iter().enumerate() {
            let mut columns: Vec<(&'static str, Vec<Value>)> = vec![];
            for (name, spec) in group {
                let field = format!("coupled[{k}].{name}");
                let var = known_var(name, field.clone(), Some("coupled"))?;
                taken(&seen, var, &field, Some("coupled"))?;
                seen.insert(var, format!("coupled[{k}]"));
                columns.push((
                    var,
                    values(spec, var, &format!("coupled[{k}].{name}"), Some("coupled"))?,
                ));
            }
            let len = columns.first().map_or(0, |c| c.1.len());
            if columns.len() < 2 {
                return Err(err(
                    Some("coupled"),
                    columns.first().map_or("", |c| c.0),
                    format!("coupled[{k}]"),
                    "a coupled group needs at least two variables".into(),
                ));
            }
            if let Some((name, c)) = columns.iter().find(|c| c.1.len() != len) {
                return Err(err(
                    Some("coupled"),
                    name,
                    format!("coupled[{k}].{name}"),
                    format!(
                        "has {} values but the group's first variable has {len}",
                        c.len()
                    ),
                ));
            }
            axes.push(Axis {
                choices: (0..len)
                    .map(|i| columns.iter().map(|(n, c)| (*n, c[i].clone())).collect())
                    .collect(),
            });
        }
        let mut branchings = vec![];
        let common = seen.clone();
        for (name, arms) in &file.branch {
            let section = format!("branch.{name}");
            let var = design::variable(name).map(|v| v.name).ok_or_else(|| {
                err(
                    None,
                    name,
                    section.clone(),
                    "unknown design variable".into(),
                )
            })?;
            let vals = branch_values.remove(var).ok_or_else(|| {
                err(
                    None,
                    name,
                    section.clone(),
                    format!("branches on {name}, which [variables] does not list"),
                )
            })?;
            let mut out_arms = vec![];
            for v in &vals {
                let key = v.to_string();
                let mut extra = vec![];
                if let Some(arm) = arms.get(&key) {
                    let arm_section = format!("branch.{name}.{key}");
                    for (n, spec) in arm {
                        let field = format!("{arm_section}.{n}");
                        let var2 = known_var(n, field.clone(), Some(&arm_section))?;
                        taken(&common, var2, &field, Some(&arm_section))?;
                        let vals2 = values(
                            spec,
                            var2,
                            &format!("{arm_section}.{n}"),
                            Some(&arm_section),
                        )?;
                        extra.push(Axis {
                            choices: vals2.into_iter().map(|x| vec![(var2, x)]).collect(),
                        });
                    }
                }
                let count = extra
                    .iter()
                    .map(|a| a.choices.len() as u64)
                    .product::<u64>();
                out_arms.push((v.clone(), extra, count));
            }
            // An arm must name one of the branching variable's values.
            if let Some(k) = arms
                .keys()
                .find(|k| !vals.iter().any(|v| &v.to_string() == *k))
            {
                return Err(err(
                    Some(&format!("branch.{name}.{k}")),
                    k,
                    format!("branch.{name}.{k}"),
                    format!("{k:?} is not one of the values of {name}"),
                ));
            }
            let total = out_arms.iter().map(|a| a.2).sum();
            branchings.push(Branching {
                name: var,
                arms: out_arms,
                total,
            });
        }

        let mut exclusions = vec![];
        for (k, ex) in file.exclude.iter().enumerate() {
            let mut rule = vec![];
            for (name, v) in ex {
                let var = design::variable(name).ok_or_else(|| {
                    err(
                        Some("exclude"),
                        name,
                        format!("exclude[{k}].{name}"),
                        "unknown design variable".into(),
                    )
                })?;
                let value = match v {
                    toml::Value::Float(x) => Value::Number(*x),
                    toml::Value::Integer(x) => Value::Number(*x as f64),
                    toml::Value::String(s) => Value::Text(s.clone()),
                    _ => {
                        return Err(err(
                            Some("exclude"),
                            name,
                            format!("exclude[{k}].{name}"),
                            "takes one number or name".into(),
                        ));
                    }
                };
                rule.push((var.name, value));
            }
            if rule.is_empty() {
                return Err(err(
                    Some("exclude"),
                    "",
                    format!("exclude[{k}]"),
                    "an exclusion needs a variable".into(),
                ));
            }
            exclusions.push(rule);
        }

        let mut tests = vec![];
        for (k, t) in file.tests.iter().enumerate() {
            let field = format!("tests[{k}]");
            if t.name.is_empty()
                || !t
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_')
            {
                return Err(err(
                    Some("tests"),
                    "name",
                    format!("{field}.name"),
                    "must be a snake_case word".into(),
                ));
            }
            if tests.iter().any(|x: &TestDef| x.name == t.name) {
                return Err(err(
                    Some("tests"),
                    "name",
                    format!("{field}.name"),
                    format!("{:?} is used twice", t.name),
                ));
            }
            let terrain = t.terrain.clone().unwrap_or_else(|| "hard_road".into());
            if sim_core::terrain::terrain_by_name(&terrain).is_none() {
                return Err(err(
                    Some("tests"),
                    "terrain",
                    format!("{field}.terrain"),
                    format!("unknown terrain {terrain:?}"),
                ));
            }
            // Every number of the test within its physical range, so that a
            // `grade_pct = nan` is refused here and not by every job.
            for (key, value) in [
                ("grade_pct", t.grade_pct),
                ("duration_s", t.duration_s),
                ("distance_m", t.distance_m),
                ("inflation_kpa", t.inflation_kpa),
            ] {
                let Some(x) = value else { continue };
                let range = crate::ranges::SPACE_TEST
                    .iter()
                    .find(|(k, _)| *k == key)
                    .map(|(_, r)| *r);
                if let Some(range) = range {
                    range
                        .check(x)
                        .map_err(|m| err(Some("tests"), key, format!("{field}.{key}"), m))?;
                }
            }
            let kind = match t.kind.as_str() {
                "accel" => TestKind::Accel {
                    grade_pct: t.grade_pct.unwrap_or(0.0),
                    terrain,
                },
                "cycle" => TestKind::Cycle {
                    path: dir.join(t.cycle.as_deref().ok_or_else(|| {
                        err(
                            Some("tests"),
                            "kind",
                            format!("{field}.cycle"),
                            "a cycle test needs cycle = \"FILE.csv\"".into(),
                        )
                    })?),
                    terrain,
                },
                "mission" => {
                    let mission = t.mission.as_deref().ok_or_else(|| {
                        err(
                            Some("tests"),
                            "kind",
                            format!("{field}.mission"),
                            "a mission test needs mission = \"FILE.toml\"".into(),
                        )
                    })?;
                    let target = match (t.duration_s, t.distance_m) {
                        (Some(d), None) if d.is_finite() && d > 0.0 => {
                            sim_core::mission::Target::DurationS(d)
                        }
                        (None, Some(d)) if d.is_finite() && d > 0.0 => {
                            sim_core::mission::Target::DistanceM(d)
                        }
                        _ => {
                            return Err(err(
                                Some("tests"),
                                "mission",
                                format!("{field}.duration_s"),
                                "a mission test needs one positive duration_s or distance_m".into(),
                            ));
                        }
                    };
                    TestKind::Mission {
                        mission: dir.join(mission),
                        target,
                        micro_trips: t.micro_trips.as_deref().map(|m| dir.join(m)),
                        seed: t.seed.unwrap_or(1),
                    }
                }
                other => {
                    return Err(err(
                        Some("tests"),
                        "kind",
                        format!("{field}.kind"),
                        format!("must be accel, cycle or mission, got {other:?}"),
                    ));
                }
            };
            let inflation_pressure_pa = match t.inflation_kpa {
                None => None,
                Some(p) if p.is_finite() && p > 0.0 => Some(p * 1e3),
                Some(p) => {
                    return Err(err(
                        Some("tests"),
                        "inflation_kpa",
                        format!("{field}.inflation_kpa"),
                        format!("must be a positive pressure, got {p}"),
                    ));
                }
            };
            tests.push(TestDef {
                name: t.name.clone(),
                kind,
                inflation_pressure_pa,
            });
        }
        if tests.is_empty() {
            return Err(err(
                None,
                "tests",
                "tests".into(),
                "a space needs at least one test".into(),
            ));
        }

        let produced = |metric: &str| -> bool {
            let Some((test, name)) = metric.split_once('.') else {
                return false;
            };
            tests.iter().any(|t| {
                t.name == test
                    && crate::metrics::metric_names(
                        matches!(t.kind, TestKind::Accel { .. }),
                        powertrain == crate::simulate::PowertrainKind::Series,
                    )
                    .contains(&name)
            })
        };
        let mut criteria = vec![];
        for c in &file.objectives.criteria {
            let (metric, sense) = c.rsplit_once(':').unwrap_or((c.as_str(), ""));
            let sense = match sense {
                "min" => Sense::Min,
                "max" => Sense::Max,
                _ => {
                    return Err(err(
                        Some("objectives"),
                        "criteria",
                        "objectives.criteria".into(),
                        format!("{c:?} must end in :min or :max"),
                    ));
                }
            };
            if !produced(metric) {
                return Err(err(
                    Some("objectives"),
                    "criteria",
                    "objectives.criteria".into(),
                    format!(
                        "{metric:?} is not a metric any test of this space produces (write test.metric)"
                    ),
                ));
            }
            criteria.push(Criterion {
                metric: metric.to_string(),
                sense,
            });
        }
        if criteria.is_empty() {
            return Err(err(
                Some("objectives"),
                "criteria",
                "objectives.criteria".into(),
                "needs at least one criterion".into(),
            ));
        }
        let mut constraints = vec![];
        for c in &file.objectives.constraints {
            let parsed: Constraint = c.parse().map_err(|e: seeker_filter::ConstraintError| {
                err(
                    Some("objectives"),
                    "constraints",
                    "objectives.constraints".into(),
                    format!("{e} (write test.metric OP number, OP one of == != < <= > >=)"),
                )
            })?;
            if !produced(&parsed.metric) {
                return Err(err(
                    Some("objectives"),
                    "constraints",
                    "objectives.constraints".into(),
                    format!(
                        "{:?} is not a metric any test of this space produces",
                        parsed.metric
                    ),
                ));
            }
            constraints.push(parsed);
        }

        let size = axes
            .iter()
            .map(|a| a.choices.len() as u64)
            .chain(branchings.iter().map(|b| b.total))
            .try_fold(1u64, |acc, n| acc.checked_mul(n))
            .ok_or_else(|| {
                err(
                    Some("variables"),
                    "",
                    "variables".into(),
                    "the space has more than 2^64 candidates".into(),
                )
            })?;
        let search = search::settings(file.search.as_ref())
            .map_err(|(key, m)| err(Some("search"), key, format!("search.{key}"), m))?;
        Ok(Space {
            path: path.to_path_buf(),
            vehicle: dir.join(&file.vehicle),
            powertrain,
            controller,
            tests,
            criteria,
            constraints,
            search,
            axes,
            branchings,
            exclusions,
            size,
        })
    }

    /// The design variables some candidate of the space sets.
    pub fn variables(&self) -> BTreeSet<&'static str> {
        let axis_names = |a: &Axis| {
            a.choices
                .iter()
                .flatten()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
        };
        let mut names: BTreeSet<&'static str> = self.axes.iter().flat_map(axis_names).collect();
        for b in &self.branchings {
            names.insert(b.name);
            for (_, extra, _) in &b.arms {
                names.extend(extra.iter().flat_map(axis_names));
            }
        }
        names
    }

    /// Number of candidates before exclusions.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// Candidate `index`, or `None` if it is excluded or out of range.
    pub fn candidate(&self, index: u64) -> Option<Candidate> {
        if index >= self.size {
            return None;
        }
        let mut rest = index;
        let mut design: Vec<(&'static str, Value)> = vec![];
        for axis in &self.axes {
            let n = axis.choices.len() as u64;
            design.extend(axis.choices[(rest % n) as usize].iter().cloned());
            rest /= n;
        }
        for b in &self.branchings {
            let mut k = rest % b.total;
            rest /= b.total;
            for (value, extra, count) in &b.arms {
                if k < *count {
                    design.push((b.name, value.clone()));
                    for axis in extra {
                        let n = axis.choices.len() as u64;
                        design.extend(axis.choices[(k % n) as usize].iter().cloned());
                        k /= n;
                    }
                    break;
                }
                k -= count;
            }
        }
        let excluded = self.exclusions.iter().any(|rule| {
            rule.iter()
                .all(|(n, v)| design.iter().any(|(dn, dv)| dn == n && dv == v))
        });
        if excluded {
            return None;
        }
        design.sort_by_key(|(n, _)| VARIABLES.iter().position(|v| v.name == *n));
        Some(Candidate { index, design })
    }

    /// Every candidate, lazily, in index order.
    pub fn candidates(&self) -> impl Iterator<Item = Candidate> + '_ {
        (0..self.size).filter_map(|i| self.candidate(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FMTV: &str = r#"
vehicle = "fmtv.toml"
powertrain = "series"

[variables]
axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }
motor_peak_torque_nm = [748, 844, 941]
storage_parallel = { start = 1, stop = 3, step = 1 }
storage_type = ["ultracapacitor", "nimh"]

[[coupled]]
engine_hp = [305, 330, 355]
generator_kw = [265, 285, 305]

[branch.storage_type.ultracapacitor]
cell_resistance_ohm = [7e-4, 1e-3]

[[tests]]
name = "grade60"
kind = "accel"
grade_pct = 60

[[tests]]
name = "accel"
kind = "accel"

[objectives]
criteria = ["accel.top_speed_mph:max", "accel.time_0_30mph_s:min"]
constraints = ["grade60.can_move == 1"]
"#;

    fn parse(text: &str) -> Result<Space, SpaceError> {
        Space::parse(Path::new("space.toml"), text)
    }

    fn field_error(text: &str) -> (usize, String, String) {
        match parse(text).unwrap_err() {
            SpaceError::Field {
                line,
                field,
                message,
                ..
            } => (line, field, message),
            other => panic!("expected a field error, got {other}"),
        }
    }

    #[test]
    fn the_paper_space_has_the_right_size_and_coupled_and_branch_variables() {
        let s = parse(FMTV).unwrap();
        // 5 axle ratios x 3 motors x 3 strings x 3 engine/generator pairs x
        // (2 ultracapacitor resistances + 1 NiMH) = 405.
        assert_eq!(s.size(), 405);
        assert_eq!(s.variables().len(), 7, "{:?}", s.variables());
        let all: Vec<Candidate> = s.candidates().collect();
        assert_eq!(all.len(), 405);
        // Coupled: every engine goes with its own generator only.
        for c in &all {
            let get = |n: &str| {
                c.design
                    .iter()
                    .find(|(k, _)| *k == n)
                    .map(|(_, v)| v.clone())
            };
            let pair = (get("engine_hp"), get("generator_kw"));
            assert!(
                [(305.0, 265.0), (330.0, 285.0), (355.0, 305.0)]
                    .iter()
                    .any(|(e, g)| pair == (Some(Value::Number(*e)), Some(Value::Number(*g)))),
                "{pair:?}"
            );
            // Per-branch: NiMH candidates carry no cell resistance.
            let nimh = get("storage_type") == Some(Value::Text("nimh".into()));
            assert_eq!(get("cell_resistance_ohm").is_some(), !nimh);
        }
        // Ranges land on round numbers.
        let ratios: Vec<f64> = all
            .iter()
            .filter_map(|c| match &c.design[0] {
                ("axle_ratio", Value::Number(x)) => Some(*x),
                _ => None,
            })
            .take(5)
            .collect();
        assert_eq!(ratios, vec![9.0, 9.4, 9.8, 10.2, 10.6]);
        // Candidate i decodes the same every time: enumeration can restart.
        assert_eq!(s.candidate(123), Some(all[123].clone()));
    }

    #[test]
    fn exclusions_remove_their_candidates() {
        let text = FMTV.replace(
            "[[tests]]\nname = \"grade60\"",
            "[[exclude]]\nstorage_type = \"nimh\"\nstorage_parallel = 1\n\n[[tests]]\nname = \"grade60\"",
        );
        let s = parse(&text).unwrap();
        // 5 x 3 x 3 NiMH candidates with one string go: 405 - 45.
        assert_eq!(s.candidates().count(), 360);
    }

    #[test]
    fn malformed_spaces_are_refused_with_line_and_field() {
        let (line, field, msg) = field_error(&FMTV.replace(
            "motor_peak_torque_nm = [748, 844, 941]",
            "motor_torque = [748]",
        ));
        assert_eq!((line, field.as_str()), (7, "variables.motor_torque"));
        assert!(msg.contains("unknown design variable"), "{msg}");

        let (line, field, msg) = field_error(&FMTV.replace("[748, 844, 941]", "[]"));
        assert_eq!(
            (line, field.as_str(), msg.as_str()),
            (7, "variables.motor_peak_torque_nm", "has no values")
        );

        let (line, field, msg) = field_error(&FMTV.replace("step = 0.4", "step = 0.0"));
        assert_eq!((line, field.as_str()), (6, "variables.axle_ratio"));
        assert!(msg.contains("step must not be zero"), "{msg}");

        let (_, field, msg) =
            field_error(&FMTV.replace("accel.top_speed_mph:max", "accel.fuel_gal:min"));
        assert_eq!(field, "objectives.criteria");
        assert!(msg.contains("\"accel.fuel_gal\" is not a metric"), "{msg}");

        let (line, field, _) = field_error(&FMTV.replace(
            "generator_kw = [265, 285, 305]",
            "generator_kw = [265, 285]",
        ));
        assert_eq!((line, field.as_str()), (13, "coupled[0].generator_kw"));

        let (_, field, msg) =
            field_error(&FMTV.replace("grade60.can_move == 1", "grade60.can_move = 1"));
        assert_eq!(field, "objectives.constraints");
        assert!(msg.contains("write test.metric OP number"), "{msg}");

        // A syntax error gets the toml parser's line and column.
        let e = parse(&FMTV.replace("powertrain = \"series\"", "powertrain = series")).unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
    }

    /// The issue's examples of a test grade that cannot be (#15): each is
    /// refused naming the file, the line and the field.
    fn grade_error(grade: &str) -> String {
        parse(&FMTV.replace("grade_pct = 60", &format!("grade_pct = {grade}")))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_nan_grade_is_refused_naming_file_and_field() {
        assert_eq!(
            grade_error("nan"),
            "space.toml, line 21: tests[0].grade_pct: must be a finite number, got NaN"
        );
    }

    #[test]
    fn a_grade_of_1e308_is_refused_naming_file_and_field() {
        assert_eq!(
            grade_error("1e308"),
            "space.toml, line 21: tests[0].grade_pct: must be between -100 and 100 %, got 1e308"
        );
    }

    #[test]
    fn a_grade_of_minus_1e6_is_refused_naming_file_and_field() {
        assert_eq!(
            grade_error("-1e6"),
            "space.toml, line 21: tests[0].grade_pct: must be between -100 and 100 %, got -1000000"
        );
    }

    #[test]
    fn an_axle_ratio_of_0_in_a_space_is_refused_naming_file_and_field() {
        let e = parse(&FMTV.replace(
            "axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }",
            "axle_ratio = [0, 9.8]",
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "space.toml, line 6: variables.axle_ratio: \
             design variable axle_ratio must be between 0.5 and 50, got 0"
        );
    }

    #[test]
    fn four_billion_storage_strings_in_a_space_are_refused() {
        let e = parse(&FMTV.replace(
            "storage_parallel = { start = 1, stop = 3, step = 1 }",
            "storage_parallel = [4000000000]",
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "space.toml, line 8: variables.storage_parallel: \
             design variable storage_parallel must be between 1 and 1000, got 4e9"
        );
    }

    #[test]
    fn dev_zero_as_a_space_file_ends_at_the_limit() {
        let e = Space::load(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: larger than the 4 MiB a space file may be"
        );
    }
}
