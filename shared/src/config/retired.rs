//! Keys the configuration no longer has, and where each went: a user's file or `--set` that
//! names one is refused with its new name, and a configuration an earlier build wrote (the one
//! embedded in a policy file or an evaluation record) is carried over to today's keys.

use super::ConfigError;
use super::layers::sets_key;

/// What became of a retired key.
enum Fate {
    /// It is now this key, with the same meaning and value.
    Moved(&'static str),
    /// Its branch is gone: a saved value that selected today's behaviour is dropped.
    Removed(Holds),
}

/// Which saved values of a removed key today's code still reproduces.
enum Holds {
    /// This TOML value.
    Value(&'static str),
    /// The value of this (today's) key in the same file.
    Same(&'static str),
    /// Any: the key did nothing on today's path.
    Any,
}

/// Every retired key (dotted) and its fate, with the reason in the notebook
/// (docs/notebook/2026-12-22-crowds.md, "The configuration's cleanup").
const RETIRED: &[(&str, Fate)] = &[
    ("dqn.double", Fate::Moved("ablation.double_dqn")),
    ("network.dueling", Fate::Moved("ablation.dueling")),
    (
        "ddpg.target_smoothing",
        Fate::Moved("ablation.ddpg_target_smoothing"),
    ),
    ("ddpg.return_cap", Fate::Moved("ablation.return_cap")),
    ("replay.table", Fate::Moved("ablation.replay_table")),
    (
        "actor.initial_priorities",
        Fate::Moved("ablation.initial_priorities"),
    ),
    (
        "exploration.schedule",
        Fate::Moved("ablation.epsilon_schedule"),
    ),
    (
        "exploration.linear_start",
        Fate::Moved("ablation.linear_epsilon_start"),
    ),
    (
        "exploration.linear_end",
        Fate::Moved("ablation.linear_epsilon_end"),
    ),
    (
        "exploration.linear_steps",
        Fate::Moved("ablation.linear_epsilon_steps"),
    ),
    ("robot.actions.stop", Fate::Moved("ablation.stop_action")),
    ("robot.actions.turn_rate", Fate::Moved("ablation.turn_rate")),
    ("ddpg.n_step", Fate::Moved("actor_critic.n_step")),
    ("ddpg.batch_size", Fate::Moved("actor_critic.batch_size")),
    (
        "ddpg.grad_clip_norm",
        Fate::Moved("actor_critic.grad_clip_norm"),
    ),
    ("ddpg.output_init", Fate::Moved("actor_critic.output_init")),
    ("ddpg.noise_sigma", Fate::Moved("actor_critic.noise_sigma")),
    (
        "ddpg.demonstrations",
        Fate::Moved("actor_critic.demonstrations"),
    ),
    (
        "ddpg.pre_activation_weight",
        Fate::Moved("actor_critic.pre_activation_weight"),
    ),
    ("ddpg.noise", Fate::Removed(Holds::Value("\"gaussian\""))),
    ("ddpg.ou_theta", Fate::Removed(Holds::Any)),
    // After ddpg.noise_sigma's move above.
    (
        "ddpg.noise_sigma_min",
        Fate::Removed(Holds::Same("actor_critic.noise_sigma")),
    ),
    ("ddpg.noise_decay_steps", Fate::Removed(Holds::Any)),
];

/// TD3's own discount, learning rates and τ, which it read from `[ddpg]` until they were split.
const TD3_OWN: [&str; 4] = [
    "gamma",
    "actor_learning_rate",
    "critic_learning_rate",
    "tau",
];

/// Refuses a user's `layer` (from `origin`) that sets a retired key, naming today's key; and,
/// when the run is TD3's (`td3`), one that sets DDPG's discount, learning rates or τ without
/// TD3's own (a TD3 file written when TD3 read them from `[ddpg]`).
pub(super) fn refuse_retired(
    layer: &toml::Table,
    origin: &str,
    td3: bool,
) -> Result<(), ConfigError> {
    let refuse = |key: &str, message: String| ConfigError::Key {
        origin: origin.to_string(),
        key: key.to_string(),
        message,
    };
    for (key, fate) in RETIRED {
        if sets_key(layer, key) {
            return Err(refuse(
                key,
                match fate {
                    Fate::Moved(new) => format!("no longer a key: it is now `{new}`"),
                    Fate::Removed(_) => {
                        "no longer a key: its branch was removed (exploration noise is \
                         Gaussian with a fixed actor_critic.noise_sigma)"
                            .to_string()
                    }
                },
            ));
        }
    }
    if td3 {
        for own in TD3_OWN {
            let key = format!("ddpg.{own}");
            if sets_key(layer, &key) && !sets_key(layer, &format!("td3.{own}")) {
                return Err(refuse(
                    &key,
                    format!("TD3 reads `td3.{own}`; `{key}` is DDPG's"),
                ));
            }
        }
    }
    Ok(())
}

/// Carries a configuration an earlier build wrote (`table`, from `origin`) over to today's
/// keys: moved keys to their place, removed ones dropped where they selected today's behaviour
/// (refused otherwise, since today's code cannot reproduce it), and a TD3 run's `[ddpg]`
/// discount, learning rates and τ into `[td3]`.
pub(super) fn carry_over(table: &mut toml::Table, origin: &str) -> Result<(), ConfigError> {
    let td3 = get(table, "run.algorithm").and_then(toml::Value::as_str) == Some("td3");
    if td3 && get(table, "td3.gamma").is_none() {
        for own in TD3_OWN {
            if let Some(value) = get(table, &format!("ddpg.{own}")).cloned() {
                put(table, &format!("td3.{own}"), value);
            }
        }
    }
    for (key, fate) in RETIRED {
        let Some(value) = take(table, key) else {
            continue;
        };
        match fate {
            Fate::Moved(new) => put(table, new, value),
            Fate::Removed(holds) => {
                let kept = match holds {
                    Holds::Any => true,
                    Holds::Value(text) => text.parse::<toml::Value>().ok() == Some(value.clone()),
                    Holds::Same(other) => get(table, other) == Some(&value),
                };
                if !kept {
                    return Err(ConfigError::Key {
                        origin: origin.to_string(),
                        key: key.to_string(),
                        message: format!(
                            "was {value}, a branch this build no longer has (it reproduces only \
                             today's behaviour)"
                        ),
                    });
                }
            }
        }
    }
    Ok(())
}

/// The value at dotted `key`.
pub(super) fn get<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let (parent, last) = key.rsplit_once('.').unwrap_or(("", key));
    let mut t = table;
    for part in parent.split('.').filter(|p| !p.is_empty()) {
        t = t.get(part)?.as_table()?;
    }
    t.get(last)
}

/// Removes and returns the value at dotted `key`.
fn take(table: &mut toml::Table, key: &str) -> Option<toml::Value> {
    let (parent, last) = key.rsplit_once('.').unwrap_or(("", key));
    let mut t = table;
    for part in parent.split('.').filter(|p| !p.is_empty()) {
        t = t.get_mut(part)?.as_table_mut()?;
    }
    t.remove(last)
}

/// Sets dotted `key` to `value`, making the tables on the way (nothing where one of them is not
/// a table: deserializing the file refuses it then).
fn put(table: &mut toml::Table, key: &str, value: toml::Value) {
    let (parent, last) = key.rsplit_once('.').unwrap_or(("", key));
    let mut t = table;
    for part in parent.split('.').filter(|p| !p.is_empty()) {
        let entry = t
            .entry(part)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(inner) = entry.as_table_mut() else {
            return;
        };
        t = inner;
    }
    t.insert(last.to_string(), value);
}
