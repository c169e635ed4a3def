//! Design variables: the names an engineer uses for what a design space
//! varies (`axle_ratio`, `engine_hp`, `storage_type`, ...), in the units they
//! think in, and how each one sets the vehicle description.
//!
//! `seeker simulate --design` and the design space of `seeker start` share
//! this one vocabulary, so a design found by the seeker can be re-run by hand.

use sim_core::spec::{StorageType, TruckSpec};

use crate::units::hp_to_w;

/// The value of a design variable: most are numbers, the storage type is a
/// name. The same type travels in jobs, over the wire and in the store.
pub use crate::job::DesignValue as Value;

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Number(x) => write!(f, "{x}"),
            Value::Text(s) => f.write_str(s),
        }
    }
}

/// The powertrain a design is built on: the stock conventional truck or
/// the series hybrid. The space, the evaluator, the run and the `simulate`
/// command all choose by it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PowertrainKind {
    Conventional,
    Series,
}

/// What a design variable is, for validation and for tables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    pub name: &'static str,
    pub unit: &'static str,
    pub description: &'static str,
    /// Names a choice rather than a number.
    pub textual: bool,
    /// The physical range a value must lie in, inclusive, in `unit`; a
    /// space or `--design` value outside it is refused when read, naming
    /// the variable, instead of failing one job at a time. Unused for a
    /// textual variable.
    pub min: f64,
    pub max: f64,
    /// Where the range comes from.
    pub range_source: &'static str,
}

/// Every design variable, in the order tables show them.
pub const VARIABLES: &[Variable] = &[
    Variable {
        name: "axle_ratio",
        unit: "-",
        description: "axle ratio (final drive of the conventional truck)",
        textual: false,
        min: 0.5,
        max: 50.0,
        range_source: "assumption: heavy-truck axle and final-drive ratios lie between 2.5 and 15; a ratio of 0 would disconnect the wheels",
    },
    Variable {
        name: "engine_hp",
        unit: "hp",
        description: "engine maximum power",
        textual: false,
        min: 1.0,
        max: 13_000.0,
        range_source: "assumption: up to the largest mining-truck diesels (about 4,000 hp) with margin; the vehicle file allows 1 kW to 10 MW",
    },
    Variable {
        name: "generator_kw",
        unit: "kW",
        description: "generator continuous rating",
        textual: false,
        min: 1.0,
        max: 10_000.0,
        range_source: "assumption: the vehicle file's range of machine ratings, 1 kW to 10 MW",
    },
    Variable {
        name: "storage_type",
        unit: "",
        description: "ultracapacitor or nimh",
        textual: true,
        min: 0.0,
        max: 0.0,
        range_source: "a name, not a number",
    },
    Variable {
        name: "storage_parallel",
        unit: "-",
        description: "parallel strings of storage cells",
        textual: false,
        min: 1.0,
        max: 1_000.0,
        range_source: "assumption: a thousand parallel strings is far past any vehicle pack",
    },
    Variable {
        name: "storage_series",
        unit: "-",
        description: "storage cells in series per string",
        textual: false,
        min: 1.0,
        max: 10_000.0,
        range_source: "assumption: 10,000 cells in series is about 27 kV of ultracapacitors, past any traction bus",
    },
    Variable {
        name: "cell_resistance_ohm",
        unit: "ohm",
        description: "ultracapacitor cell resistance",
        textual: false,
        min: 1e-6,
        max: 10.0,
        range_source: "assumption: large ultracapacitor cells are about 0.3 mOhm (Maxwell 3000 F), small ones a few ohm",
    },
    Variable {
        name: "motor_peak_torque_nm",
        unit: "N*m",
        description: "traction motor peak torque",
        textual: false,
        min: 1.0,
        max: 1e6,
        range_source: "assumption: the vehicle file's range of motor torques",
    },
    Variable {
        name: "payload_kg",
        unit: "kg",
        description: "payload",
        textual: false,
        min: 0.0,
        max: 500_000.0,
        range_source: "assumption: the vehicle file's range of masses, past the largest mining haul trucks",
    },
];

pub fn variable(name: &str) -> Option<&'static Variable> {
    VARIABLES.iter().find(|v| v.name == name)
}

/// A design variable that cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    #[error("unknown design variable {name:?}; known: {known}")]
    Unknown { name: String, known: String },
    #[error("design variable {name} takes a number, got {value:?}")]
    NotNumber { name: String, value: String },
    #[error("design variable {name} must be {what}, got {value}")]
    Invalid {
        name: String,
        what: String,
        value: String,
    },
    #[error("malformed design assignment {0:?}; expected name=value")]
    Malformed(String),
}

fn known() -> String {
    VARIABLES
        .iter()
        .map(|v| v.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Parses `name=value,name=value` as given to `--design`.
pub fn parse_assignments(text: &str) -> Result<Vec<(String, Value)>, DesignError> {
    let mut out = vec![];
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, value) = part
            .split_once('=')
            .ok_or_else(|| DesignError::Malformed(part.to_string()))?;
        let (name, value) = (name.trim(), value.trim());
        let var = variable(name).ok_or_else(|| DesignError::Unknown {
            name: name.to_string(),
            known: known(),
        })?;
        let value = if var.textual {
            Value::Text(value.to_string())
        } else {
            Value::Number(value.parse().map_err(|_| DesignError::NotNumber {
                name: name.to_string(),
                value: value.to_string(),
            })?)
        };
        out.push((name.to_string(), value));
    }
    Ok(out)
}

fn number(name: &str, value: &Value) -> Result<f64, DesignError> {
    match value {
        Value::Number(x) if x.is_finite() => Ok(*x),
        other => Err(DesignError::NotNumber {
            name: name.to_string(),
            value: other.to_string(),
        }),
    }
}

/// A number within the variable's physical range.
fn in_range(name: &str, value: &Value) -> Result<f64, DesignError> {
    let x = number(name, value)?;
    match variable(name) {
        Some(v) if !v.textual && !(v.min..=v.max).contains(&x) => Err(DesignError::Invalid {
            name: name.to_string(),
            what: match v.unit {
                "" | "-" => format!("between {} and {}", v.min, v.max),
                unit => format!("between {} and {} {unit}", v.min, v.max),
            },
            value: crate::ranges::num_text(x),
        }),
        _ => Ok(x),
    }
}

fn count(name: &str, value: &Value) -> Result<u32, DesignError> {
    let x = number(name, value)?;
    if x >= 1.0 && x.fract() == 0.0 && x <= u32::MAX as f64 {
        Ok(x as u32)
    } else {
        Err(DesignError::Invalid {
            name: name.to_string(),
            what: "a whole number of at least 1".into(),
            value: value.to_string(),
        })
    }
}

fn storage_type(name: &str, value: &Value) -> Result<StorageType, DesignError> {
    match value {
        Value::Text(t) if t == "ultracapacitor" || t == "uc" || t == "caps" => {
            Ok(StorageType::Ultracapacitor)
        }
        Value::Text(t) if t == "nimh" => Ok(StorageType::Nimh),
        other => Err(DesignError::Invalid {
            name: name.into(),
            what: "ultracapacitor or nimh".into(),
            value: other.to_string(),
        }),
    }
}

/// Checks that a value has the type and form its variable takes, without a
/// vehicle to apply it to (design spaces check every listed value).
pub fn check(name: &str, value: &Value) -> Result<(), DesignError> {
    match name {
        "storage_type" => storage_type(name, value).map(|_| ()),
        "storage_parallel" | "storage_series" => {
            count(name, value)?;
            in_range(name, value).map(|_| ())
        }
        n if variable(n).is_some() => in_range(name, value).map(|_| ()),
        _ => Err(DesignError::Unknown {
            name: name.to_string(),
            known: known(),
        }),
    }
}

/// Sets one design variable in a vehicle description, within the
/// variable's physical range; the finer checks (a motor too weak for its
/// gearbox) come when the powertrain is built.
pub fn apply(spec: &mut TruckSpec, name: &str, value: &Value) -> Result<(), DesignError> {
    let s = &mut spec.series;
    match name {
        "axle_ratio" => {
            let x = in_range(name, value)?;
            s.axle_ratio = x;
            spec.conventional.final_drive_ratio = x;
        }
        "engine_hp" => {
            let w = hp_to_w(in_range(name, value)?);
            // The design's engines, conventional and hybrid; `[engine]`
            // stays the stock truck's, the reference of the mass increase.
            s.engine_power_w = w;
            spec.conventional.engine_power_w = Some(w);
        }
        "generator_kw" => s.generator_power_w = in_range(name, value)? * 1e3,
        "storage_type" => {
            s.storage_type = match value {
                Value::Text(t) if t == "ultracapacitor" || t == "uc" || t == "caps" => {
                    StorageType::Ultracapacitor
                }
                Value::Text(t) if t == "nimh" => StorageType::Nimh,
                other => {
                    return Err(DesignError::Invalid {
                        name: name.into(),
                        what: "ultracapacitor or nimh".into(),
                        value: other.to_string(),
                    });
                }
            }
        }
        "storage_parallel" => {
            in_range(name, value)?;
            s.storage_parallel = count(name, value)?
        }
        "storage_series" => {
            in_range(name, value)?;
            s.storage_series = count(name, value)?
        }
        "cell_resistance_ohm" => s.cell_resistance_ohm = in_range(name, value)?,
        "motor_peak_torque_nm" => s.motor_peak_torque_nm = in_range(name, value)?,
        "payload_kg" => spec.vehicle.payload_kg = in_range(name, value)?,
        _ => {
            return Err(DesignError::Unknown {
                name: name.to_string(),
                known: known(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's Figs. 13-15 trade engine power against mass: at 305,
    /// 330 and 355 hp the vehicle and its powertrain mass increase must
    /// grow with the engine, against a stock truck that stays the same.
    #[test]
    fn engine_hp_reaches_the_mass_increase_and_leaves_the_stock_truck_alone() {
        use sim_core::spec::ControllerKind;
        let base: TruckSpec = toml::from_str(include_str!("../../../examples/fmtv.toml")).unwrap();
        let engine = sim_core::Engine::default_diesel();
        let stock = base.vehicle(&engine).unwrap().stock_powertrain_mass_kg();
        let mut last: Option<(f64, f64)> = None;
        for hp in [305.0, 330.0, 355.0] {
            let mut spec = base.clone();
            apply(&mut spec, "engine_hp", &Value::Number(hp)).unwrap();
            let vehicle = spec.vehicle(&engine).unwrap();
            assert_eq!(vehicle.stock_powertrain_mass_kg(), stock);
            let pt = spec
                .series(&engine, &vehicle, ControllerKind::Ecms)
                .unwrap();
            let mass = vehicle.mass_kg(pt.mass_kg());
            let increase = pt.mass_kg() - stock;
            if let Some((m, i)) = last {
                // 25 hp of engine at 4.2 kg/kW: 78.3 kg.
                assert!((mass - m - 78.3).abs() < 0.1, "{hp} hp: {mass} after {m}");
                assert!(increase > i, "{hp} hp: {increase} after {i}");
            }
            last = Some((mass, increase));
        }
    }

    #[test]
    fn assignments_parse_with_types() {
        let a = parse_assignments("axle_ratio=9.8, storage_type=nimh,engine_hp=355").unwrap();
        assert_eq!(a[0], ("axle_ratio".into(), Value::Number(9.8)));
        assert_eq!(a[1], ("storage_type".into(), Value::Text("nimh".into())));
        assert!(matches!(
            parse_assignments("axle=9"),
            Err(DesignError::Unknown { .. })
        ));
        assert!(matches!(
            parse_assignments("axle_ratio=high"),
            Err(DesignError::NotNumber { .. })
        ));
        assert!(matches!(
            parse_assignments("axle_ratio"),
            Err(DesignError::Malformed(_))
        ));
    }

    #[test]
    fn values_outside_a_variables_physical_range_are_refused() {
        let e = check("axle_ratio", &Value::Number(0.0)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "design variable axle_ratio must be between 0.5 and 50, got 0"
        );
        assert!(check("storage_parallel", &Value::Number(4e9)).is_err());
        assert!(check("payload_kg", &Value::Number(f64::NAN)).is_err());
        assert!(check("axle_ratio", &Value::Number(9.8)).is_ok());
        for v in VARIABLES.iter().filter(|v| !v.textual) {
            assert!(
                v.min < v.max && v.min.is_finite() && v.max.is_finite(),
                "{}",
                v.name
            );
        }
    }
}
