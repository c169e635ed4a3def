//! A space seen by a guided search (`seeker-search`): its mixed radix as a
//! list of variables, each a finite ordered list of levels, and the way back
//! from levels to a candidate number.
//!
//! Every axis of the space (a variable, or a coupled group moving as one) is
//! a search variable; a branching variable is one more, whose level picks the
//! arm, and each arm's own axes are variables too, at level 0 whenever their
//! arm is not picked. So every level vector the search holds decodes to one
//! candidate number, coupled groups stay together by construction, branch
//! variables only matter in their arm, and exclusions are what
//! [`SearchEncoding::index_of`] refuses.
//!
//! It also reads the space file's `[search]` section: `strategy = "grid"`
//! (every candidate, the default) or a guided search (`"nsga2"`, `"refine"`)
//! with its `budget` of evaluations, `seed` and `population`.

use serde::Deserialize;

use super::{Space, VARIABLES};

/// The `[search]` section as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SearchFile {
    strategy: String,
    #[serde(default)]
    budget: Option<i64>,
    #[serde(default)]
    seed: Option<i64>,
    #[serde(default)]
    population: Option<i64>,
}

/// How a run explores its space.
#[derive(Debug, Clone, PartialEq)]
pub enum SearchSettings {
    /// Every candidate, enumerated into the job table.
    Grid,
    /// A guided search proposing generations of candidates.
    Guided(seeker_search::Config),
}

/// A guided search's population when the space names none.
pub const DEFAULT_POPULATION: usize = 100;

/// Reads `[search]`; an error names the key at fault.
pub(super) fn settings(
    file: Option<&SearchFile>,
) -> Result<SearchSettings, (&'static str, String)> {
    let Some(f) = file else {
        return Ok(SearchSettings::Grid);
    };
    let strategy = match f.strategy.as_str() {
        "grid" => {
            if let Some((key, _)) = [
                ("budget", f.budget),
                ("seed", f.seed),
                ("population", f.population),
            ]
            .into_iter()
            .find(|(_, v)| v.is_some())
            {
                return Err((
                    key,
                    "only a guided strategy (nsga2, refine) takes it".into(),
                ));
            }
            return Ok(SearchSettings::Grid);
        }
        other => seeker_search::Strategy::from_name(other).ok_or((
            "strategy",
            format!("must be grid, nsga2 or refine, got {other:?}"),
        ))?,
    };
    let budget = f.budget.ok_or((
        "budget",
        format!("a {} search needs a budget of evaluations", strategy.name()),
    ))?;
    let max = seeker_search::search::MAX_BUDGET as i64;
    if !(1..=max).contains(&budget) {
        return Err((
            "budget",
            format!("must be between 1 and {max}, got {budget}"),
        ));
    }
    let population = f.population.unwrap_or(DEFAULT_POPULATION as i64);
    let max = seeker_search::search::MAX_POPULATION as i64;
    if !(4..=max).contains(&population) {
        return Err((
            "population",
            format!("must be between 4 and {max}, got {population}"),
        ));
    }
    let seed = f.seed.unwrap_or(1);
    if seed < 0 {
        return Err(("seed", format!("must be a number >= 0, got {seed}")));
    }
    Ok(SearchSettings::Guided(seeker_search::Config {
        strategy,
        population: population as usize,
        budget: budget as usize,
        seed: seed as u64,
    }))
}

/// One search variable: the space's names it sets and its level count.
#[derive(Debug, Clone, PartialEq)]
struct Var {
    name: String,
    levels: u32,
    /// False for a categorical variable (names, such as the storage type).
    ordered: bool,
}

/// Where a branching sits among the search variables.
#[derive(Debug, Clone, PartialEq)]
struct BranchVars {
    /// The variable that picks the arm.
    arm: usize,
    /// For each arm: its first own variable, and how many it has.
    arms: Vec<(usize, usize)>,
}

/// The search view of one [`Space`].
#[derive(Debug, Clone)]
pub struct SearchEncoding<'a> {
    space: &'a Space,
    vars: Vec<Var>,
    branches: Vec<BranchVars>,
    names: Vec<String>,
    counts: Vec<u32>,
}

fn axis_name(axis: &super::Axis) -> String {
    let mut names: Vec<&str> = axis
        .choices
        .first()
        .map(|c| c.iter().map(|(n, _)| *n).collect())
        .unwrap_or_default();
    names.sort_by_key(|n| VARIABLES.iter().position(|v| v.name == *n));
    names.join("+")
}

/// An axis is ordered unless one of its variables takes names.
fn ordered(axis: &super::Axis) -> bool {
    !axis
        .choices
        .iter()
        .flatten()
        .any(|(_, v)| matches!(v, super::Value::Text(_)))
}

impl Space {
    /// The space as a guided search sees it.
    pub fn search_encoding(&self) -> SearchEncoding<'_> {
        let mut vars: Vec<Var> = self
            .axes
            .iter()
            .map(|a| Var {
                name: axis_name(a),
                levels: a.choices.len() as u32,
                ordered: ordered(a),
            })
            .collect();
        let mut branches = vec![];
        for b in &self.branchings {
            let arm = vars.len();
            vars.push(Var {
                name: b.name.to_string(),
                levels: b.arms.len() as u32,
                ordered: !matches!(b.arms.first(), Some((super::Value::Text(_), _, _))),
            });
            let mut arms = vec![];
            for (value, extra, _) in &b.arms {
                arms.push((vars.len(), extra.len()));
                for axis in extra {
                    vars.push(Var {
                        name: format!("{}[{}={value}]", axis_name(axis), b.name),
                        levels: axis.choices.len() as u32,
                        ordered: ordered(axis),
                    });
                }
            }
            branches.push(BranchVars { arm, arms });
        }
        SearchEncoding {
            space: self,
            names: vars.iter().map(|v| v.name.clone()).collect(),
            counts: vars.iter().map(|v| v.levels).collect(),
            vars,
            branches,
        }
    }
}

impl SearchEncoding<'_> {
    /// The search variables' names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// How many levels each search variable has.
    pub fn level_counts(&self) -> &[u32] {
        &self.counts
    }

    /// Whether search variable `j`'s levels are ordered numbers.
    pub fn ordered(&self, j: usize) -> bool {
        self.vars.get(j).is_some_and(|v| v.ordered)
    }

    /// Sets the variables of every arm not picked to level 0, so that two
    /// level vectors of the same candidate are equal.
    pub fn canonicalize(&self, levels: &mut [u32]) {
        if levels.len() != self.vars.len() {
            return;
        }
        for b in &self.branches {
            let picked = levels[b.arm] as usize;
            for (k, (first, len)) in b.arms.iter().enumerate() {
                if k != picked {
                    for l in &mut levels[*first..first + len] {
                        *l = 0;
                    }
                }
            }
        }
    }

    /// The candidate number of a level vector, or `None` when a level is out
    /// of its range or the candidate is excluded. Variables of arms not
    /// picked are ignored.
    pub fn index_of(&self, levels: &[u32]) -> Option<u64> {
        if levels.len() != self.vars.len() || levels.iter().zip(&self.counts).any(|(l, n)| l >= n) {
            return None;
        }
        let mut index = 0u64;
        let mut radix = 1u64;
        for (k, axis) in self.space.axes.iter().enumerate() {
            index += levels[k] as u64 * radix;
            radix *= axis.choices.len() as u64;
        }
        for (b, vars) in self.space.branchings.iter().zip(&self.branches) {
            let picked = levels[vars.arm] as usize;
            let offset: u64 = b.arms[..picked].iter().map(|a| a.2).sum();
            let (first, _) = vars.arms[picked];
            let mut inner = 0u64;
            let mut inner_radix = 1u64;
            for (j, axis) in b.arms[picked].1.iter().enumerate() {
                inner += levels[first + j] as u64 * inner_radix;
                inner_radix *= axis.choices.len() as u64;
            }
            index += (offset + inner) * radix;
            radix *= b.total;
        }
        self.space.candidate(index).map(|c| c.index)
    }

    /// The canonical level vector of candidate `index` (excluded ones too:
    /// the levels say where it would be), or `None` past the space's end.
    pub fn levels_of(&self, index: u64) -> Option<Vec<u32>> {
        if index >= self.space.size {
            return None;
        }
        let mut levels = vec![0u32; self.vars.len()];
        let mut rest = index;
        for (k, axis) in self.space.axes.iter().enumerate() {
            let n = axis.choices.len() as u64;
            levels[k] = (rest % n) as u32;
            rest /= n;
        }
        for (b, vars) in self.space.branchings.iter().zip(&self.branches) {
            let mut k = rest % b.total;
            rest /= b.total;
            for (arm, (_, extra, count)) in b.arms.iter().enumerate() {
                if k < *count {
                    levels[vars.arm] = arm as u32;
                    let (first, _) = vars.arms[arm];
                    for (j, axis) in extra.iter().enumerate() {
                        let n = axis.choices.len() as u64;
                        levels[first + j] = (k % n) as u32;
                        k /= n;
                    }
                    break;
                }
                k -= count;
            }
        }
        Some(levels)
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    const SPACE: &str = r#"
vehicle = "fmtv.toml"
powertrain = "series"
[variables]
axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }
storage_parallel = { start = 1, stop = 3, step = 1 }
storage_type = ["ultracapacitor", "nimh"]
[[coupled]]
engine_hp = [305, 330, 355]
generator_kw = [265, 285, 305]
[branch.storage_type.ultracapacitor]
cell_resistance_ohm = [7e-4, 1e-3]
[[exclude]]
storage_type = "nimh"
storage_parallel = 1
[[tests]]
name = "accel"
kind = "accel"
[objectives]
criteria = ["accel.time_0_30mph_s:min"]
"#;

    #[test]
    fn every_candidate_round_trips_through_its_levels_and_exclusions_are_refused() {
        let space = Space::parse(Path::new("space.toml"), SPACE).unwrap();
        let enc = space.search_encoding();
        assert_eq!(
            enc.names(),
            [
                "axle_ratio",
                "storage_parallel",
                "engine_hp+generator_kw",
                "storage_type",
                "cell_resistance_ohm[storage_type=ultracapacitor]"
            ]
        );
        assert_eq!(enc.level_counts(), [5, 3, 3, 2, 2]);
        let ordered: Vec<bool> = (0..5).map(|j| enc.ordered(j)).collect();
        assert_eq!(ordered, [true, true, true, false, true]);
        let mut valid = 0;
        for i in 0..space.size() {
            let levels = enc.levels_of(i).unwrap();
            let mut canon = levels.clone();
            enc.canonicalize(&mut canon);
            assert_eq!(canon, levels, "levels_of gives canonical levels");
            match space.candidate(i) {
                Some(_) => {
                    valid += 1;
                    assert_eq!(enc.index_of(&levels), Some(i));
                }
                None => assert_eq!(enc.index_of(&levels), None),
            }
        }
        // 5 x 3 x 3 x (2 + 1) = 135, less 5 x 3 NiMH with one string.
        assert_eq!(valid, 120);
        // A NiMH candidate ignores the ultracapacitor's resistance level.
        let nimh = [0, 1, 0, 1, 1];
        let mut canon = nimh;
        enc.canonicalize(&mut canon);
        assert_eq!(canon, [0, 1, 0, 1, 0]);
        assert_eq!(enc.index_of(&nimh), enc.index_of(&canon));
        assert!(enc.index_of(&nimh).is_some());
        // Out of range and wrong length are refused.
        assert_eq!(enc.index_of(&[5, 0, 0, 0, 0]), None);
        assert_eq!(enc.index_of(&[0, 0, 0, 0]), None);
        assert_eq!(enc.levels_of(space.size()), None);
    }

    fn with_search(section: &str) -> Result<Space, String> {
        Space::parse(
            Path::new("space.toml"),
            &format!("{SPACE}\n[search]\n{section}\n"),
        )
        .map_err(|e| e.to_string())
    }

    #[test]
    fn the_search_section_is_read_and_checked() {
        let plain = Space::parse(Path::new("space.toml"), SPACE).unwrap();
        assert_eq!(plain.search, SearchSettings::Grid);
        assert_eq!(
            with_search("strategy = \"grid\"").unwrap().search,
            SearchSettings::Grid
        );
        assert_eq!(
            with_search("strategy = \"refine\"\nbudget = 60\nseed = 7")
                .unwrap()
                .search,
            SearchSettings::Guided(seeker_search::Config {
                strategy: seeker_search::Strategy::Refine,
                population: DEFAULT_POPULATION,
                budget: 60,
                seed: 7,
            })
        );
        let e = with_search("strategy = \"nsga2\"").unwrap_err();
        assert!(
            e.ends_with("search.budget: a nsga2 search needs a budget of evaluations"),
            "{e}"
        );
        let e = with_search("strategy = \"annealing\"\nbudget = 5").unwrap_err();
        assert!(
            e.ends_with("search.strategy: must be grid, nsga2 or refine, got \"annealing\""),
            "{e}"
        );
        let e = with_search("strategy = \"nsga2\"\nbudget = 50\npopulation = 2").unwrap_err();
        assert!(
            e.ends_with("search.population: must be between 4 and 100000, got 2"),
            "{e}"
        );
        let e = with_search("strategy = \"nsga2\"\nbudget = -1").unwrap_err();
        assert!(
            e.ends_with("search.budget: must be between 1 and 100000000, got -1"),
            "{e}"
        );
        let e = with_search("strategy = \"grid\"\nbudget = 10").unwrap_err();
        assert!(
            e.ends_with("search.budget: only a guided strategy (nsga2, refine) takes it"),
            "{e}"
        );
        assert!(with_search("strategy = \"nsga2\"\nbudget = 10\nrate = 1").is_err());
    }
}
