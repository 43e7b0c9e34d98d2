//! Planners by CLI name, with optional parameter tables (TOML) — the one place the CLI, the
//! experiment runner and the demo turn a name into a [`Planner`].

use serde::Deserialize;

use super::apf::{Apf, ApfParams};
use super::dijkstra::{Dijkstra, DijkstraParams, DijkstraValley};
use super::trrt::{Trrt, TrrtParams};
use super::{HybridAStar, Planner};

/// Every planner name, in the order of the comparison tables.
pub const PLANNERS: &[&str] = &[
    "hybrid-astar",
    "dijkstra",
    "dijkstra-valley",
    "apf",
    "trrt",
    "trrt-shortcut",
    "trrt-opt",
];

/// An unknown planner name or a bad parameter table.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistryError {
    /// The name is not one of [`PLANNERS`].
    #[error("unknown planner '{0}'; known planners: {list}", list = PLANNERS.join(", "))]
    Unknown(String),
    /// The parameter table does not fit the planner's parameter struct.
    #[error("parameters of planner '{name}': {reason}")]
    Params {
        /// The planner.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

fn parse<T: for<'de> Deserialize<'de> + Default>(
    name: &str,
    params: Option<&toml::Table>,
) -> Result<T, RegistryError> {
    match params {
        None => Ok(T::default()),
        Some(t) => {
            T::deserialize(toml::Value::Table(t.clone())).map_err(|e| RegistryError::Params {
                name: name.to_string(),
                reason: e.to_string(),
            })
        }
    }
}

/// Sets the Hybrid A\* parameters of the quality level called `name` (`fast`, `balanced`,
/// `best`: [`super::hybrid_astar::Quality`]) in `params`, replacing their `anytime` and
/// `optimize` tables (as `thalweg plan --quality` and the server's `"quality"` do). Errors
/// name the level given (at most 40 characters of it) and the three allowed.
pub fn set_quality(params: &mut toml::Table, name: &str) -> Result<(), String> {
    let Some(quality) = super::hybrid_astar::Quality::from_name(name) else {
        return Err(format!(
            "must be fast, balanced or best, got '{}'",
            name.chars().take(40).collect::<String>()
        ));
    };
    let preset = HybridAStar::with_quality(quality);
    let anytime = toml::Value::try_from(preset.anytime).map_err(|e| e.to_string())?;
    let optimize = toml::Value::try_from(preset.optimize).map_err(|e| e.to_string())?;
    params.insert("anytime".into(), anytime);
    params.insert("optimize".into(), optimize);
    Ok(())
}

/// The planner called `name`, configured from `params` (fields of its parameter struct; missing
/// fields take their defaults).
pub fn by_name(
    name: &str,
    params: Option<&toml::Table>,
) -> Result<Box<dyn Planner>, RegistryError> {
    Ok(match name {
        "hybrid-astar" => Box::new(parse::<HybridAStar>(name, params)?),
        "dijkstra" => Box::new(Dijkstra {
            params: parse::<DijkstraParams>(name, params)?,
        }),
        "dijkstra-valley" => Box::new(DijkstraValley {
            params: parse::<DijkstraParams>(name, params)?,
        }),
        "apf" => Box::new(Apf {
            params: parse::<ApfParams>(name, params)?,
        }),
        "trrt" => Box::new(Trrt {
            params: parse::<TrrtParams>(name, params)?,
        }),
        "trrt-shortcut" => Box::new(Trrt {
            params: TrrtParams {
                shortcut: true,
                ..parse::<TrrtParams>(name, params)?
            },
        }),
        "trrt-opt" => Box::new(super::optimize::Optimized {
            inner: Box::new(Trrt {
                params: parse::<TrrtParams>(name, params)?,
            }),
            name: "trrt-opt",
            params: super::optimize::OptimizeParams::default(),
        }),
        other => return Err(RegistryError::Unknown(other.to_string())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_resolves_to_itself() {
        for &n in PLANNERS {
            assert_eq!(by_name(n, None).unwrap().name(), n);
        }
        let e = by_name("astar", None).err().unwrap().to_string();
        assert!(e.contains("astar") && e.contains("hybrid-astar"), "{e}");
        let mut t = toml::Table::new();
        t.insert("no_such_field".into(), toml::Value::Integer(1));
        assert!(matches!(
            by_name("hybrid-astar", Some(&t)),
            Err(RegistryError::Params { .. })
        ));
    }
}
