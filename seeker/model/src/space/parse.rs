//! Reading a `space.toml` into a [`Space`]: one method of [`Parser`] per
//! part of the file (the plain variables, the coupled groups, the branches,
//! the exclusions, the tests, the criteria and constraints), each checking
//! its part and naming the line and field of what it refuses.
//!
//! The parts are read in the file's order of meaning, not its text order:
//! variables first, since coupled groups and branches refer to them, tests
//! before objectives, since a criterion must name a metric a test produces.
//! The first error found is the one reported, so this order is part of the
//! behaviour the tests pin down.

use std::collections::BTreeMap;
use std::path::Path;

use super::{
    Axis, Branching, Constraint, Criterion, Sense, Space, SpaceError, SpaceFile, TestDef, TestKind,
    TestSpecFile, ValuesSpec,
};
use crate::design::{self, PowertrainKind, VARIABLES, Value};

/// Parses and validates `text`, read from `path`.
pub(super) fn parse(path: &Path, text: &str) -> Result<Space, SpaceError> {
    let file: SpaceFile = toml::from_str(text).map_err(|e| SpaceError::Syntax {
        path: path.to_path_buf(),
        message: crate::parse::toml_message(&e),
    })?;
    let p = Parser { path, text };
    let dir = path.parent().unwrap_or(Path::new("."));
    let powertrain = p.powertrain(&file.powertrain)?;
    let controller = p.controller(file.controller.as_deref())?;

    let mut layout = Layout::default();
    p.plain_variables(&file, &mut layout)?;
    p.coupled_groups(&file.coupled, &mut layout)?;
    let branchings = p.branchings(&file.branch, &mut layout)?;
    let exclusions = p.exclusions(&file.exclude)?;
    let tests = p.tests(&file.tests, dir)?;
    let produced = |metric: &str| produces(&tests, powertrain, metric);
    let criteria = p.criteria(&file.objectives.criteria, &produced)?;
    let constraints = p.constraints(&file.objectives.constraints, &produced)?;
    let size = p.size(&layout.axes, &branchings)?;
    let search = super::search::settings(file.search.as_ref())
        .map_err(|(key, m)| p.error(Some("search"), key, format!("search.{key}"), m))?;
    let mut space = Space {
        path: path.to_path_buf(),
        vehicle: dir.join(&file.vehicle),
        powertrain,
        controller,
        tests,
        criteria,
        constraints,
        search,
        axes: layout.axes,
        branchings,
        exclusions,
        size,
        admitted: None,
    };
    p.count_exclusions(&mut space, &file.exclude)?;
    Ok(space)
}

/// The file being parsed, for the errors: every error names the file and
/// finds its line in the text.
struct Parser<'a> {
    path: &'a Path,
    text: &'a str,
}

/// The axes read so far, the values of the variables a branch splits on
/// (which are arms, not an axis), and where each variable was set: every
/// variable is set in one place only.
#[derive(Default)]
struct Layout {
    axes: Vec<Axis>,
    branch_values: BTreeMap<&'static str, Vec<Value>>,
    seen: BTreeMap<&'static str, String>,
}

/// A design assignment: the variables a choice or an exclusion sets.
type Assignment = Vec<(&'static str, Value)>;

impl Parser<'_> {
    /// A field error at the line of `key` (searched under `section` when
    /// given).
    fn error(
        &self,
        section: Option<&str>,
        key: &str,
        field: String,
        message: String,
    ) -> SpaceError {
        SpaceError::Field {
            path: self.path.to_path_buf(),
            line: line_of(self.text, section, key),
            field,
            message,
        }
    }

    fn powertrain(&self, name: &str) -> Result<PowertrainKind, SpaceError> {
        match name {
            "series" => Ok(PowertrainKind::Series),
            "conventional" => Ok(PowertrainKind::Conventional),
            other => Err(self.error(
                None,
                "powertrain",
                "powertrain".into(),
                format!("must be series or conventional, got {other:?}"),
            )),
        }
    }

    fn controller(&self, name: Option<&str>) -> Result<sim_core::spec::ControllerKind, SpaceError> {
        match name.unwrap_or("ecms") {
            "ecms" => Ok(sim_core::spec::ControllerKind::Ecms),
            "thermostat" => Ok(sim_core::spec::ControllerKind::Thermostat),
            other => Err(self.error(
                None,
                "controller",
                "controller".into(),
                format!("must be ecms or thermostat, got {other:?}"),
            )),
        }
    }

    /// The design variable `name`, refused with the list of known ones.
    fn known_var(
        &self,
        name: &str,
        field: String,
        section: Option<&str>,
    ) -> Result<&'static str, SpaceError> {
        design::variable(name).map(|v| v.name).ok_or_else(|| {
            let known = VARIABLES
                .iter()
                .map(|v| v.name)
                .collect::<Vec<_>>()
                .join(", ");
            self.error(
                section,
                name,
                field,
                format!("unknown design variable; known: {known}"),
            )
        })
    }

    /// Refuses `var` if `seen` says where it is already set.
    fn not_taken(
        &self,
        seen: &BTreeMap<&'static str, String>,
        var: &'static str,
        field: &str,
        section: Option<&str>,
    ) -> Result<(), SpaceError> {
        match seen.get(var) {
            Some(prev) => Err(self.error(
                section,
                var,
                field.to_string(),
                format!("is already set in {prev}"),
            )),
            None => Ok(()),
        }
    }

    /// The values `spec` gives `var`: of its kind (names or numbers), at
    /// least one, each within the variable's range.
    fn values(
        &self,
        spec: &ValuesSpec,
        var: &'static str,
        field: &str,
        section: Option<&str>,
    ) -> Result<Vec<Value>, SpaceError> {
        let err = |message: String| self.error(section, var, field.to_string(), message);
        let textual = design::variable(var).is_some_and(|v| v.textual);
        let vals: Vec<Value> = match spec {
            ValuesSpec::Numbers(xs) if !textual => xs.iter().map(|x| Value::Number(*x)).collect(),
            ValuesSpec::Number(x) if !textual => vec![Value::Number(*x)],
            ValuesSpec::Names(xs) if textual => xs.iter().map(|x| Value::Text(x.clone())).collect(),
            ValuesSpec::Name(x) if textual => vec![Value::Text(x.clone())],
            ValuesSpec::Range { start, stop, step } if !textual => {
                range_values(*start, *stop, *step)
                    .map_err(err)?
                    .into_iter()
                    .map(Value::Number)
                    .collect()
            }
            _ if textual => {
                return Err(err(
                    "takes names, e.g. [\"ultracapacitor\", \"nimh\"]".into()
                ));
            }
            _ => {
                return Err(err(
                    "takes numbers: a list [a, b, ...] or a range { start, stop, step }".into(),
                ));
            }
        };
        if vals.is_empty() {
            return Err(err("has no values".into()));
        }
        for v in &vals {
            design::check(var, v).map_err(|e| err(e.to_string()))?;
        }
        Ok(vals)
    }

    /// Refuses a value listed twice for one axis: every candidate with it
    /// would be enumerated, evaluated and stored twice (`[250, 250]` made
    /// 810 jobs of 405 designs). A coupled group may repeat a variable's
    /// value, since its other variables tell the choices apart.
    fn once_each(
        &self,
        vals: &[Value],
        var: &'static str,
        field: &str,
        section: Option<&str>,
    ) -> Result<(), SpaceError> {
        for (i, v) in vals.iter().enumerate() {
            if vals[..i].contains(v) {
                return Err(self.error(
                    section,
                    var,
                    field.to_string(),
                    format!(
                        "lists {v} twice; list each value once (every candidate with it would be evaluated twice)"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// `[variables]`: each an axis of its own, or the arms of a branch when
    /// `[branch.NAME]` splits on it.
    fn plain_variables(&self, file: &SpaceFile, layout: &mut Layout) -> Result<(), SpaceError> {
        let section = Some("variables");
        for (name, spec) in &file.variables {
            let field = format!("variables.{name}");
            let var = self.known_var(name, field.clone(), section)?;
            layout.seen.insert(var, "variables".into());
            let vals = self.values(spec, var, &field, section)?;
            self.once_each(&vals, var, &field, section)?;
            if file.branch.contains_key(name) {
                layout.branch_values.insert(var, vals);
            } else {
                layout.axes.push(Axis {
                    choices: vals.into_iter().map(|v| vec![(var, v)]).collect(),
                });
            }
        }
        Ok(())
    }

    /// `[[coupled]]`: each group one axis whose i-th choice sets the i-th
    /// value of every variable of the group.
    fn coupled_groups(
        &self,
        groups: &[BTreeMap<String, ValuesSpec>],
        layout: &mut Layout,
    ) -> Result<(), SpaceError> {
        for (k, group) in groups.iter().enumerate() {
            let axis = self.coupled_group(k, group, &mut layout.seen)?;
            layout.axes.push(axis);
        }
        Ok(())
    }

    fn coupled_group(
        &self,
        k: usize,
        group: &BTreeMap<String, ValuesSpec>,
        seen: &mut BTreeMap<&'static str, String>,
    ) -> Result<Axis, SpaceError> {
        let section = Some("coupled");
        let mut columns: Vec<(&'static str, Vec<Value>)> = vec![];
        for (name, spec) in group {
            let field = format!("coupled[{k}].{name}");
            let var = self.known_var(name, field.clone(), section)?;
            self.not_taken(seen, var, &field, section)?;
            seen.insert(var, format!("coupled[{k}]"));
            columns.push((var, self.values(spec, var, &field, section)?));
        }
        let len = columns.first().map_or(0, |c| c.1.len());
        if columns.len() < 2 {
            return Err(self.error(
                section,
                columns.first().map_or("", |c| c.0),
                format!("coupled[{k}]"),
                "a coupled group needs at least two variables".into(),
            ));
        }
        if let Some((name, c)) = columns.iter().find(|c| c.1.len() != len) {
            return Err(self.error(
                section,
                name,
                format!("coupled[{k}].{name}"),
                format!(
                    "has {} values but the group's first variable has {len}",
                    c.len()
                ),
            ));
        }
        Ok(Axis {
            choices: (0..len)
                .map(|i| columns.iter().map(|(n, c)| (*n, c[i].clone())).collect())
                .collect(),
        })
    }

    /// `[branch.NAME.VALUE]`: for each variable split on, the extra axes
    /// each of its values brings. A variable may appear in several arms,
    /// since one arm applies at a time, but not also outside the branch.
    fn branchings(
        &self,
        branch: &BTreeMap<String, BTreeMap<String, BTreeMap<String, ValuesSpec>>>,
        layout: &mut Layout,
    ) -> Result<Vec<Branching>, SpaceError> {
        let mut branchings = vec![];
        for (name, arms) in branch {
            let section = format!("branch.{name}");
            let var = design::variable(name).map(|v| v.name).ok_or_else(|| {
                self.error(
                    None,
                    name,
                    section.clone(),
                    "unknown design variable".into(),
                )
            })?;
            let vals = layout.branch_values.remove(var).ok_or_else(|| {
                self.error(
                    None,
                    name,
                    section.clone(),
                    format!("branches on {name}, which [variables] does not list"),
                )
            })?;
            branchings.push(self.branching(name, var, &vals, arms, &layout.seen)?);
        }
        Ok(branchings)
    }

    /// One branching variable `var` with values `vals`: an arm per value, in
    /// the order of the values, and every arm of the file naming a value.
    fn branching(
        &self,
        name: &str,
        var: &'static str,
        vals: &[Value],
        arms: &BTreeMap<String, BTreeMap<String, ValuesSpec>>,
        common: &BTreeMap<&'static str, String>,
    ) -> Result<Branching, SpaceError> {
        let mut out_arms = vec![];
        for v in vals {
            let key = v.to_string();
            let extra = match arms.get(&key) {
                Some(arm) => self.arm_axes(&format!("branch.{name}.{key}"), arm, common)?,
                None => vec![],
            };
            let count = extra
                .iter()
                .map(|a| a.choices.len() as u64)
                .product::<u64>();
            out_arms.push((v.clone(), extra, count));
        }
        if let Some(k) = arms
            .keys()
            .find(|k| !vals.iter().any(|v| &v.to_string() == *k))
        {
            return Err(self.error(
                Some(&format!("branch.{name}.{k}")),
                k,
                format!("branch.{name}.{k}"),
                format!("{k:?} is not one of the values of {name}"),
            ));
        }
        let total = out_arms.iter().map(|a| a.2).sum();
        Ok(Branching {
            name: var,
            arms: out_arms,
            total,
        })
    }

    /// The axes one arm adds: one per variable it lists.
    fn arm_axes(
        &self,
        arm_section: &str,
        arm: &BTreeMap<String, ValuesSpec>,
        common: &BTreeMap<&'static str, String>,
    ) -> Result<Vec<Axis>, SpaceError> {
        let section = Some(arm_section);
        let mut extra = vec![];
        for (n, spec) in arm {
            let field = format!("{arm_section}.{n}");
            let var = self.known_var(n, field.clone(), section)?;
            self.not_taken(common, var, &field, section)?;
            let vals = self.values(spec, var, &field, section)?;
            self.once_each(&vals, var, &field, section)?;
            extra.push(Axis {
                choices: vals.into_iter().map(|x| vec![(var, x)]).collect(),
            });
        }
        Ok(extra)
    }

    /// Counts what the exclusions leave of a space small enough
    /// ([`super::COUNT_EXCLUSIONS_UP_TO`]), refusing one they leave empty
    /// with the rule after which nothing is left.
    fn count_exclusions(
        &self,
        space: &mut Space,
        exclude: &[BTreeMap<String, toml::Value>],
    ) -> Result<(), SpaceError> {
        if space.exclusions.is_empty() || space.size > super::COUNT_EXCLUSIONS_UP_TO {
            return Ok(());
        }
        let left = space.count_admitted_by(&space.exclusions);
        space.admitted = Some(left);
        if left > 0 {
            return Ok(());
        }
        // The first rule with which the rules up to it leave nothing.
        let k = (0..space.exclusions.len())
            .find(|&k| space.count_admitted_by(&space.exclusions[..=k]) == 0)
            .unwrap_or(space.exclusions.len() - 1);
        let key = exclude
            .get(k)
            .and_then(|rule| rule.keys().next())
            .map_or("", String::as_str);
        Err(self.error(
            Some("exclude"),
            key,
            format!("exclude[{k}]"),
            format!(
                "leaves no candidate: with the rules before it, it excludes all {} candidates of the space; narrow or remove it",
                space.size
            ),
        ))
    }

    /// `[[exclude]]`: each rule the assignments a skipped candidate has.
    fn exclusions(
        &self,
        exclude: &[BTreeMap<String, toml::Value>],
    ) -> Result<Vec<Assignment>, SpaceError> {
        exclude
            .iter()
            .enumerate()
            .map(|(k, ex)| self.exclusion(k, ex))
            .collect()
    }

    fn exclusion(
        &self,
        k: usize,
        ex: &BTreeMap<String, toml::Value>,
    ) -> Result<Assignment, SpaceError> {
        let section = Some("exclude");
        let mut rule = vec![];
        for (name, v) in ex {
            let field = || format!("exclude[{k}].{name}");
            let var = design::variable(name).ok_or_else(|| {
                self.error(section, name, field(), "unknown design variable".into())
            })?;
            let value = match v {
                toml::Value::Float(x) => Value::Number(*x),
                toml::Value::Integer(x) => Value::Number(*x as f64),
                toml::Value::String(s) => Value::Text(s.clone()),
                _ => {
                    return Err(self.error(
                        section,
                        name,
                        field(),
                        "takes one number or name".into(),
                    ));
                }
            };
            rule.push((var.name, value));
        }
        if rule.is_empty() {
            return Err(self.error(
                section,
                "",
                format!("exclude[{k}]"),
                "an exclusion needs a variable".into(),
            ));
        }
        Ok(rule)
    }

    /// `[[tests]]`: at least one, each named once.
    fn tests(&self, specs: &[TestSpecFile], dir: &Path) -> Result<Vec<TestDef>, SpaceError> {
        let mut tests: Vec<TestDef> = vec![];
        for (k, t) in specs.iter().enumerate() {
            let field = format!("tests[{k}]");
            self.test_name(&field, &t.name, &tests)?;
            tests.push(self.test(&field, t, dir)?);
        }
        if tests.is_empty() {
            return Err(self.error(
                None,
                "tests",
                "tests".into(),
                "a space needs at least one test".into(),
            ));
        }
        Ok(tests)
    }

    /// A test's name: a snake_case word no earlier test has.
    fn test_name(&self, field: &str, name: &str, earlier: &[TestDef]) -> Result<(), SpaceError> {
        let err = |message| self.error(Some("tests"), "name", format!("{field}.name"), message);
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(err("must be a snake_case word".into()));
        }
        if earlier.iter().any(|x| x.name == name) {
            return Err(err(format!("{name:?} is used twice")));
        }
        Ok(())
    }

    /// One test, its name already checked.
    fn test(&self, field: &str, t: &TestSpecFile, dir: &Path) -> Result<TestDef, SpaceError> {
        let terrain = t.terrain.clone().unwrap_or_else(|| "hard_road".into());
        if sim_core::terrain::terrain_by_name(&terrain).is_none() {
            return Err(self.error(
                Some("tests"),
                "terrain",
                format!("{field}.terrain"),
                format!("unknown terrain {terrain:?}"),
            ));
        }
        self.test_numbers(field, t)?;
        let kind = self.test_kind(field, t, terrain, dir)?;
        let inflation_pressure_pa = match t.inflation_kpa {
            None => None,
            Some(p) if p.is_finite() && p > 0.0 => Some(p * 1e3),
            Some(p) => {
                return Err(self.error(
                    Some("tests"),
                    "inflation_kpa",
                    format!("{field}.inflation_kpa"),
                    format!("must be a positive pressure, got {p}"),
                ));
            }
        };
        Ok(TestDef {
            name: t.name.clone(),
            kind,
            inflation_pressure_pa,
        })
    }

    /// Every number of a test within its physical range, so that a
    /// `grade_pct = nan` is refused here and not by every job.
    fn test_numbers(&self, field: &str, t: &TestSpecFile) -> Result<(), SpaceError> {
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
                    .map_err(|m| self.error(Some("tests"), key, format!("{field}.{key}"), m))?;
            }
        }
        Ok(())
    }

    /// What a test drives: an acceleration, a cycle file or a mission.
    fn test_kind(
        &self,
        field: &str,
        t: &TestSpecFile,
        terrain: String,
        dir: &Path,
    ) -> Result<TestKind, SpaceError> {
        match t.kind.as_str() {
            "accel" => Ok(TestKind::Accel {
                grade_pct: t.grade_pct.unwrap_or(0.0),
                terrain,
            }),
            "cycle" => {
                let cycle = t.cycle.as_deref().ok_or_else(|| {
                    self.error(
                        Some("tests"),
                        "kind",
                        format!("{field}.cycle"),
                        "a cycle test needs cycle = \"FILE.csv\"".into(),
                    )
                })?;
                Ok(TestKind::Cycle {
                    path: dir.join(cycle),
                    terrain,
                })
            }
            "mission" => self.mission(field, t, dir),
            other => Err(self.error(
                Some("tests"),
                "kind",
                format!("{field}.kind"),
                format!("must be accel, cycle or mission, got {other:?}"),
            )),
        }
    }

    /// A mission test: its profile and one positive length to build.
    fn mission(&self, field: &str, t: &TestSpecFile, dir: &Path) -> Result<TestKind, SpaceError> {
        let mission = t.mission.as_deref().ok_or_else(|| {
            self.error(
                Some("tests"),
                "kind",
                format!("{field}.mission"),
                "a mission test needs mission = \"FILE.toml\"".into(),
            )
        })?;
        let target = match (t.duration_s, t.distance_m) {
            (Some(d), None) if d.is_finite() && d > 0.0 => sim_core::mission::Target::DurationS(d),
            (None, Some(d)) if d.is_finite() && d > 0.0 => sim_core::mission::Target::DistanceM(d),
            _ => {
                return Err(self.error(
                    Some("tests"),
                    "mission",
                    format!("{field}.duration_s"),
                    "a mission test needs one positive duration_s or distance_m".into(),
                ));
            }
        };
        Ok(TestKind::Mission {
            mission: dir.join(mission),
            target,
            micro_trips: t.micro_trips.as_deref().map(|m| dir.join(m)),
            seed: t.seed.unwrap_or(1),
        })
    }

    /// `objectives.criteria`: at least one `test.metric:min|max`, each a
    /// metric a test produces.
    fn criteria(
        &self,
        written: &[String],
        produced: &dyn Fn(&str) -> bool,
    ) -> Result<Vec<Criterion>, SpaceError> {
        let err = |message| {
            self.error(
                Some("objectives"),
                "criteria",
                "objectives.criteria".into(),
                message,
            )
        };
        let mut criteria = vec![];
        for c in written {
            let (metric, sense) = c.rsplit_once(':').unwrap_or((c.as_str(), ""));
            let sense = match sense {
                "min" => Sense::Minimize,
                "max" => Sense::Maximize,
                _ => return Err(err(format!("{c:?} must end in :min or :max"))),
            };
            if !produced(metric) {
                return Err(err(format!(
                    "{metric:?} is not a metric any test of this space produces (write test.metric)"
                )));
            }
            criteria.push(Criterion {
                metric: metric.to_string(),
                sense,
            });
        }
        if criteria.is_empty() {
            return Err(err("needs at least one criterion".into()));
        }
        Ok(criteria)
    }

    /// `objectives.constraints`: each `test.metric OP number` on a metric a
    /// test produces.
    fn constraints(
        &self,
        written: &[String],
        produced: &dyn Fn(&str) -> bool,
    ) -> Result<Vec<Constraint>, SpaceError> {
        let err = |message| {
            self.error(
                Some("objectives"),
                "constraints",
                "objectives.constraints".into(),
                message,
            )
        };
        let mut constraints = vec![];
        for c in written {
            let parsed: Constraint = c.parse().map_err(|e: seeker_filter::ConstraintError| {
                err(format!(
                    "{e} (write test.metric OP number, OP one of == != < <= > >=)"
                ))
            })?;
            if !produced(&parsed.metric) {
                return Err(err(format!(
                    "{:?} is not a metric any test of this space produces",
                    parsed.metric
                )));
            }
            constraints.push(parsed);
        }
        Ok(constraints)
    }

    /// The number of candidates before exclusions: the product of every
    /// axis's and every branching's count, refused past 2^64.
    fn size(&self, axes: &[Axis], branchings: &[Branching]) -> Result<u64, SpaceError> {
        axes.iter()
            .map(|a| a.choices.len() as u64)
            .chain(branchings.iter().map(|b| b.total))
            .try_fold(1u64, |acc, n| acc.checked_mul(n))
            .ok_or_else(|| {
                self.error(
                    Some("variables"),
                    "",
                    "variables".into(),
                    "the space has more than 2^64 candidates".into(),
                )
            })
    }
}

/// Whether some test of the space produces `metric`, written `test.metric`.
fn produces(tests: &[TestDef], powertrain: PowertrainKind, metric: &str) -> bool {
    let Some((test, name)) = metric.split_once('.') else {
        return false;
    };
    tests.iter().any(|t| {
        t.name == test
            && crate::metrics::metric_names(
                matches!(t.kind, TestKind::Accel { .. }),
                powertrain == PowertrainKind::Series,
            )
            .contains(&name)
    })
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
