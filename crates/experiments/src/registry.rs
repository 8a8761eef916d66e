//! The agents the command line knows, in one list ([`AGENTS`]), and the views of it that the
//! rest of the crate reads: [`find`] by name, each domain's rows in run order ([`rows_of`])
//! and in legend order ([`legend`]), and the listing `experiments agents --json` prints for
//! `cargo xtask reproduce-figures` ([`listing`]).
//!
//! This is the top of the agent layers: it imports the contract ([`crate::contract`]) and the
//! agent modules that define the entries, and nothing imports it from below. Adding an agent
//! is one [`Entry`] in its module and one line here; its configs are one JSON file per config
//! set (`docs/extending.md`). Nothing here is written per agent: counts, legend places and
//! styles follow from the list.

use anyhow::{Context, Result};

use crate::contract::{Agent, Domain, Row};
use crate::{baselines, dagger, experts, finger, pomdp_file, rocksample};

#[cfg(doc)]
use crate::contract::Entry;

/// Every agent the command line can train, by name. The order is the run order (an expert
/// before the agents that imitate it; a test checks) and each domain's legend order: first
/// every agent's own row in this order, then the full-history rows in this order.
pub static AGENTS: &[&dyn Agent] = &[
    &experts::POMDP_EXPERT,
    &experts::MDP_EXPERT,
    &dagger::DAGGER_POMDP,
    &baselines::ASYM_BELIEF,
    &baselines::ASYM_STATE,
    &baselines::ASYM_HISTORY_STATE,
    &baselines::DRQN,
    &dagger::DAGGER_MDP,
    &dagger::BC_POMDP,
    &rocksample::POMDP_EXPERT,
    &rocksample::MDP_EXPERT,
    &rocksample::DAGGER_POMDP,
    &rocksample::DAGGER_MDP,
    &rocksample::BC_POMDP,
    &pomdp_file::POMDP_EXPERT,
    &pomdp_file::MDP_EXPERT,
    &pomdp_file::DAGGER_POMDP,
    &pomdp_file::DAGGER_MDP,
    &pomdp_file::BC_POMDP,
];

/// Every domain, by name: the first is the default of `--domain`.
pub static DOMAINS: &[&dyn Domain] = &[&finger::FINGER, &rocksample::ROCKSAMPLE, &pomdp_file::POMDP_FILES];

/// The domain called `name`: where a name from outside (the command line, a results file)
/// becomes a domain.
pub fn find_domain(name: &str) -> Result<&'static dyn Domain> {
    DOMAINS.iter().copied().find(|d| d.name() == name).with_context(|| {
        let names: Vec<&str> = DOMAINS.iter().map(|d| d.name()).collect();
        format!("unknown domain {name:?}; the domains are {}", names.join(", "))
    })
}

/// The agent called `name`: where a name from outside (the command line, a manifest) becomes
/// an agent.
pub fn find(name: &str) -> Result<&'static dyn Agent> {
    AGENTS.iter().copied().find(|a| a.name() == name).with_context(|| {
        let names: Vec<&str> = AGENTS.iter().map(|a| a.name()).collect();
        format!("unknown agent {name:?}; the agents are {}", names.join(", "))
    })
}

/// The agents of one domain, in run order.
pub fn agents_of(domain: &dyn Domain) -> impl Iterator<Item = &'static dyn Agent> + '_ {
    AGENTS.iter().copied().filter(move |a| a.domain() == domain)
}

/// Every row with its agent, in run order (the agents' order, each agent's rows in turn),
/// of every domain.
pub fn rows() -> impl Iterator<Item = (&'static dyn Agent, &'static Row)> {
    AGENTS.iter().copied().flat_map(|a| a.rows().iter().map(move |r| (a, r)))
}

/// The rows of one domain with their agents, in run order.
pub fn rows_of(domain: &dyn Domain) -> impl Iterator<Item = (&'static dyn Agent, &'static Row)> + '_ {
    rows().filter(move |(a, _)| a.domain() == domain)
}

/// The rows of one domain in the order of its legend and results table (Finger: Fig. 2's):
/// every agent's own row in run order, then the full-history rows in run order.
pub fn legend(domain: &dyn Domain) -> Vec<&'static Row> {
    let (full, own): (Vec<&Row>, Vec<&Row>) = rows_of(domain).map(|(_, r)| r).partition(|r| r.full_history);
    own.into_iter().chain(full).collect()
}

/// The place of `row` in its domain's legend (0 first), if the registry lists it.
pub fn legend_place(row: &str) -> Option<usize> {
    let (agent, _) = self::row(row)?;
    legend(agent.domain()).iter().position(|r| r.name == row)
}

/// The row called `name`, with its agent.
pub fn row(name: &str) -> Option<(&'static dyn Agent, &'static Row)> {
    rows().find(|(_, r)| r.name == name)
}

/// Whether some agent imitates runs of `agent` (an expert's final level is a reference line
/// of Fig. 2; RockSample's figure draws the solvers' values instead).
pub fn is_expert(agent: &dyn Agent) -> bool {
    AGENTS.iter().any(|a| a.expert().is_some_and(|e| e == agent))
}

/// The POMDP expert of `domain`: its first expert in run order, the one its tables measure the
/// other rows against (`% of POMDP expert`).
pub fn pomdp_expert(domain: &dyn Domain) -> Option<&'static dyn Agent> {
    agents_of(domain).find(|a| is_expert(*a))
}

/// The expert whose belief Fig. 4 draws for `domain`: its POMDP expert, where that expert's
/// policy reads the belief a Finger policy tracks (`PolicyKind::Belief`; other domains'
/// beliefs have no such figure).
pub fn belief_figure_expert(domain: &dyn Domain) -> Option<&'static dyn Agent> {
    pomdp_expert(domain).filter(|a| a.policy_kind() == crate::contract::PolicyKind::Belief)
}

/// The table as `experiments agents --json [--domain D]` prints it: every agent (name, about,
/// domain, expert, rows) and every row in run order with the agent that trains it and the
/// expert run it needs first (`cargo xtask reproduce-figures --domain D` schedules these);
/// with `domain`, only that domain's agents and rows.
pub fn listing(domain: Option<&dyn Domain>) -> serde_json::Value {
    let wanted = |a: &dyn Agent| domain.is_none_or(|d| a.domain() == d);
    let agents: Vec<serde_json::Value> = AGENTS
        .iter()
        .filter(|a| wanted(**a))
        .map(|a| {
            serde_json::json!({
                "name": a.name(),
                "about": a.about(),
                "domain": a.domain(),
                "expert": a.expert().map(|e| e.name()),
                "policy": a.policy_kind(),
                "rows": a.rows().iter().map(|r| r.name).collect::<Vec<_>>(),
            })
        })
        .collect();
    let rows: Vec<serde_json::Value> = rows()
        .filter(|(a, _)| wanted(*a))
        .map(|(a, r)| {
            serde_json::json!({
                "row": r.name,
                "agent": a.name(),
                "domain": a.domain(),
                "expert": a.expert().map(|e| e.name()),
                "full_history": r.full_history,
                "legend": legend_place(r.name),
            })
        })
        .collect();
    let domains: Vec<serde_json::Value> = DOMAINS
        .iter()
        .filter(|d| domain.is_none_or(|w| **d == w))
        .map(|d| {
            serde_json::json!({
                "name": d.name(),
                "about": d.about(),
                "measure": d.measure(),
                "recipes": d.recipes(),
                "quick_recipes": d.quick_recipes(),
                "model_files": d.model_files(),
                "figure": d.figure(),
                "belief_figure_expert": belief_figure_expert(*d).map(|a| a.name()),
            })
        })
        .collect();
    serde_json::json!({ "domains": domains, "agents": agents, "rows": rows })
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use agents::history::{HistoryLen, step_width};
    use finger_sim::{N_ACTIONS, OBS_DIM};

    use super::*;
    use crate::contract::{FULL_HISTORY, Overrides, PolicyKind, PolicySpec};

    /// Each domain's behaviour cloning and its DAgger from the POMDP expert.
    fn bc_and_dagger() -> [(&'static dyn Agent, &'static dyn Agent); 3] {
        [
            (&dagger::BC_POMDP, &dagger::DAGGER_POMDP),
            (&rocksample::BC_POMDP, &rocksample::DAGGER_POMDP),
            (&pomdp_file::BC_POMDP, &pomdp_file::DAGGER_POMDP),
        ]
    }

    #[test]
    fn behaviour_cloning_is_dagger_from_the_pomdp_expert_with_the_expert_always_acting() {
        for (bc, dagger) in bc_and_dagger() {
            let b = bc.resolve(None, "defaults", None).unwrap().json;
            let d = dagger.resolve(None, "defaults", None).unwrap().json;
            assert_eq!(
                b["dagger"]["beta"],
                serde_json::json!({"kind": "exponential", "p": 1.0}),
                "{}",
                bc.name()
            );
            assert_ne!(d["dagger"]["beta"], b["dagger"]["beta"], "{}", dagger.name());
            // Everything else is DAgger's: the same learner, schedule and budget.
            let (mut b_rest, mut d_rest) = (b.clone(), d.clone());
            b_rest["dagger"]["beta"] = serde_json::Value::Null;
            d_rest["dagger"]["beta"] = serde_json::Value::Null;
            assert_eq!(b_rest, d_rest, "{}", bc.name());
            assert_eq!(bc.expert(), dagger.expert());
            assert_eq!(bc.domain(), dagger.domain());
            assert_eq!(bc.policy(&b).unwrap(), dagger.policy(&d).unwrap());
        }
        for i in 0..20 {
            assert_eq!(crate::imitation::EXPERT_ALWAYS.beta(i), 1.0);
        }
    }

    #[test]
    fn behaviour_cloning_refuses_a_beta_schedule_by_name() {
        let text = r#"{"dagger": {"beta": {"kind": "first_only"}}}"#;
        for (bc, dagger) in bc_and_dagger() {
            let err = bc.resolve(Some(text), "bc.json", None).unwrap_err();
            assert!(format!("{err:#}").contains("dagger.beta"), "{err:#}");
            assert!(dagger.resolve(Some(text), "dagger.json", None).is_ok(), "{}", dagger.name());
        }
    }

    fn configs(set: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(set)
    }

    #[test]
    fn every_agent_defaults_to_its_validated_recipe() {
        // A regression test: `train --agent pomdp-expert` without `--config` trained the authors'
        // schedule, which does not solve the task. The defaults are now the recipe that
        // `configs/full/<agent>.json` spells out, field for field.
        for agent in AGENTS {
            let path = configs(agent.domain().recipes()).join(format!("{}.json", agent.name()));
            let text = std::fs::read_to_string(&path).unwrap();
            let from_file = agent.resolve(Some(&text), &path.display().to_string(), None).unwrap();
            let defaults = agent.resolve(None, "the defaults", None).unwrap();
            assert_eq!(
                defaults.json,
                from_file.json,
                "{}: the defaults are not {}",
                agent.name(),
                path.display()
            );
        }
    }

    #[test]
    fn every_row_of_every_domain_has_its_recipe_and_the_recipe_is_of_that_row() {
        // `cargo xtask reproduce-figures --domain D` reads `<recipes>/<row>.json` for every row.
        for &domain in DOMAINS {
            let sets = std::iter::once(domain.recipes()).chain(domain.quick_recipes());
            for set in sets {
                for (agent, row) in rows_of(domain) {
                    let path = configs(set).join(format!("{}.json", row.name));
                    let text = std::fs::read_to_string(&path)
                        .unwrap_or_else(|e| panic!("{domain:?}: {}: {e}", path.display()));
                    let json = agent.resolve(Some(&text), &path.display().to_string(), None).unwrap().json;
                    assert_eq!(crate::results::row_of(agent.name(), &json), row.name, "{}", path.display());
                }
            }
            // A model file's own recipes (`<set>/<file stem>/<row>.json`, which `cargo xtask
            // reproduce-figures --files` prefers) are rows of the domain too, and resolve.
            for sub in std::fs::read_dir(configs(domain.recipes())).unwrap() {
                let sub = sub.unwrap().path();
                if !sub.is_dir() {
                    continue;
                }
                for f in std::fs::read_dir(&sub).unwrap() {
                    let path = f.unwrap().path();
                    let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
                    let (agent, row) = rows_of(domain)
                        .find(|(_, r)| r.name == stem)
                        .unwrap_or_else(|| panic!("{} names no row of {domain:?}", path.display()));
                    let text = std::fs::read_to_string(&path).unwrap();
                    let json = agent.resolve(Some(&text), &path.display().to_string(), None).unwrap().json;
                    assert_eq!(crate::results::row_of(agent.name(), &json), row.name, "{}", path.display());
                }
            }
        }
    }

    #[test]
    fn the_authors_expert_stays_an_ablation_and_differs_from_the_defaults() {
        let path = configs("ablations").join("pomdp-expert-authors.json");
        let text = std::fs::read_to_string(&path).unwrap();
        let agent = find("pomdp-expert").unwrap();
        let authors = agent.resolve(Some(&text), "authors", None).unwrap().json;
        let defaults = agent.resolve(None, "the defaults", None).unwrap().json;
        assert_eq!(authors["a3c"]["rollout_len"], 5);
        assert_eq!(authors["a3c"]["lr_anneal"], false);
        assert_eq!(authors["a3c"]["entropy_anneal"], false);
        assert_eq!(authors["belief_scale"], "probability");
        assert_eq!(authors["obs_encoding"], "scaled");
        assert_eq!(authors["cart_offsets"], false);
        assert_eq!(defaults["a3c"]["rollout_len"], 20);
        assert_eq!(defaults["a3c"]["entropy_anneal"], true);
    }

    #[test]
    fn every_shipped_config_still_parses() {
        // The actor-critic fields moved into a flattened core; the files keep
        // their flat form.
        for set in ["full", "quick", "ablations", "extensions", "rocksample"] {
            for entry in std::fs::read_dir(configs(set)).unwrap() {
                let path = entry.unwrap().path();
                let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
                let name = AGENTS
                    .iter()
                    .map(|a| a.name())
                    .filter(|n| stem.starts_with(n))
                    .max_by_key(|n| n.len())
                    .unwrap_or_else(|| panic!("{} names no agent", path.display()));
                let text = std::fs::read_to_string(&path).unwrap();
                find(name).unwrap().resolve(Some(&text), &path.display().to_string(), None).unwrap();
            }
        }
    }

    #[test]
    fn an_unknown_actor_critic_field_is_still_refused() {
        let err = find("asym-a2c-state")
            .unwrap()
            .resolve(Some(r#"{"asym_a2c": {"entropy_coeff": 0.1}}"#), "typo", None)
            .unwrap_err();
        assert!(format!("{err:#}").contains("entropy_coeff"), "{err:#}");
        let err = find("mdp-expert")
            .unwrap()
            .resolve(Some(r#"{"a3c": {"lr_annealing": true}}"#), "typo", None)
            .unwrap_err();
        assert!(format!("{err:#}").contains("lr_annealing"), "{err:#}");
    }

    #[test]
    fn every_agent_of_the_table_is_one_consistent_entry() {
        let names: std::collections::BTreeSet<&str> = AGENTS.iter().map(|a| a.name()).collect();
        assert_eq!(names.len(), AGENTS.len(), "agent names are not unique");
        let rows: Vec<&Row> = rows().map(|(_, r)| r).collect();
        let row_names: std::collections::BTreeSet<&str> = rows.iter().map(|r| r.name).collect();
        assert_eq!(row_names.len(), rows.len(), "row names are not unique");
        let domains: std::collections::BTreeSet<&str> = DOMAINS.iter().map(|d| d.name()).collect();
        assert_eq!(domains.len(), DOMAINS.len(), "domain names are not unique");
        for &domain in DOMAINS {
            assert!(find_domain(domain.name()).is_ok_and(|d| d == domain));
            assert!(configs(domain.recipes()).is_dir(), "{domain:?}: no config set {}", domain.recipes());
            let rows: Vec<&Row> = rows_of(domain).map(|(_, r)| r).collect();
            assert!(!rows.is_empty(), "{domain:?} has no rows");
            let mut places: Vec<usize> = rows.iter().filter_map(|r| legend_place(r.name)).collect();
            places.sort_unstable();
            assert_eq!(places, (0..rows.len()).collect::<Vec<_>>(), "{domain:?}: legend places not 0..n");
        }
        for (position, agent) in AGENTS.iter().enumerate() {
            let name = agent.name();
            // Its default config serialises and parses back to itself.
            let defaults = agent.resolve(None, "the defaults", None).unwrap();
            let text = serde_json::to_string_pretty(&defaults.json).unwrap();
            let again = agent.resolve(Some(&text), "the defaults, printed", None).unwrap();
            assert_eq!(defaults.json, again.json, "{name}");
            assert_eq!(defaults.hash().unwrap(), again.hash().unwrap(), "{name}");
            // Its policy is described for the defaults.
            let policy = agent.policy(&defaults.json).unwrap();
            assert_eq!(policy.kind(), agent.policy_kind(), "{name}");
            if let PolicySpec::History { net, .. } = &policy {
                assert_eq!(net.d_in, step_width(OBS_DIM, N_ACTIONS), "{name}");
                assert_eq!(net.heads.len(), 1, "{name}");
            }
            // Its expert is an agent earlier in the table (run order) with an expert policy.
            if let Some(e) = agent.expert() {
                let at = AGENTS.iter().position(|a| *a == e);
                assert!(at.is_some_and(|i| i < position), "{name} imitates {e:?}, not an earlier agent");
                assert!(e.policy_kind() != PolicyKind::History, "{name} imitates {e:?}, which is no expert");
                assert!(is_expert(e));
                assert!(find(e.name()).is_ok_and(|found| found == e), "{name}'s expert is not listed");
            }
            // Another domain's agents are not Finger policies, and their experts are of the
            // same domain; every agent has exactly one row named after it, and full-history
            // rows named by the suffix.
            let other = agent.policy_kind() == PolicyKind::OtherDomain;
            assert_eq!(other, agent.domain() != &crate::finger::FINGER as &dyn Domain, "{name}");
            if let Some(e) = agent.expert() {
                assert_eq!(e.domain(), agent.domain(), "{name}");
            }
            let own: Vec<&Row> = agent.rows().iter().filter(|r| !r.full_history).collect();
            assert_eq!(own.len(), 1, "{name}");
            assert_eq!(own[0].name, name);
            for r in agent.rows().iter().filter(|r| r.full_history) {
                assert_eq!(r.name, format!("{name}{FULL_HISTORY}"));
                let full = Overrides { history: Some(HistoryLen::Full), ..Overrides::default() };
                let json = agent.resolve_with(None, "defaults", &full).unwrap().json;
                assert_eq!(crate::results::row_of(name, &json), r.name);
                assert!(
                    other
                        || matches!(
                            agent.policy(&json).unwrap(),
                            PolicySpec::History { len: HistoryLen::Full, .. }
                        ),
                    "{name}"
                );
            }
            assert_eq!(crate::results::row_of(name, &defaults.json), name);
        }
    }

    #[test]
    fn the_listing_names_every_row_with_its_agent_and_expert() {
        let l = listing(None);
        let rows = l["rows"].as_array().unwrap();
        assert_eq!(rows.len(), super::rows().count());
        // Each domain's listing holds its own agents and rows only: a Finger sweep never
        // schedules a RockSample row, nor the other way round.
        let (f, r): (&dyn Domain, &dyn Domain) = (&crate::finger::FINGER, &rocksample::ROCKSAMPLE);
        let finger = listing(Some(f));
        let rock = listing(Some(r));
        for (l, domain) in [(&finger, f), (&rock, r)] {
            let d = domain.name();
            assert_eq!(l["agents"].as_array().unwrap().len(), agents_of(domain).count(), "{d}");
            assert_eq!(l["rows"].as_array().unwrap().len(), rows_of(domain).count(), "{d}");
            assert!(l["rows"].as_array().unwrap().iter().all(|r| r["domain"] == d), "{d}");
            assert_eq!(l["domains"].as_array().unwrap().len(), 1, "{d}");
            assert_eq!(l["domains"][0]["name"], d);
            assert_eq!(l["domains"][0]["recipes"], domain.recipes());
            // Fig. 4 is Finger's: the belief of its POMDP expert.
            let fig4 = l["domains"][0]["belief_figure_expert"].as_str();
            assert_eq!(fig4, (domain == f).then_some(experts::POMDP_EXPERT.name), "{d}");
            // The legend places are 0..n, the order of `legend`.
            let mut places: Vec<u64> =
                l["rows"].as_array().unwrap().iter().map(|r| r["legend"].as_u64().unwrap()).collect();
            places.sort_unstable();
            assert_eq!(places, (0..rows_of(domain).count() as u64).collect::<Vec<_>>(), "{d}");
        }
        let rock_rows: Vec<&str> =
            rock["rows"].as_array().unwrap().iter().map(|r| r["row"].as_str().unwrap()).collect();
        assert_eq!(
            rock_rows,
            [
                "rocksample-pomdp-expert",
                "rocksample-mdp-expert",
                "rocksample-dagger-pomdp",
                "rocksample-dagger-pomdp-full-history",
                "rocksample-dagger-mdp",
                "rocksample-dagger-mdp-full-history",
                "rocksample-bc-pomdp"
            ]
        );
        assert!(legend(f).iter().all(|r| row(r.name).is_some_and(|(a, _)| a.domain() == f)));
        let dagger = rows.iter().find(|r| r["row"] == "dagger-mdp-full-history").unwrap();
        assert_eq!(dagger["agent"], "dagger-mdp");
        assert_eq!(dagger["expert"], "mdp-expert");
        assert_eq!(dagger["full_history"], true);
        let drqn = rows.iter().find(|r| r["row"] == "drqn").unwrap();
        assert_eq!(drqn["expert"], serde_json::Value::Null);
        assert_eq!(l["agents"].as_array().unwrap().len(), AGENTS.len());
    }
}
