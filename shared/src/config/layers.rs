//! The layers of a configuration: the embedded defaults, the user's file and the `--set`
//! overrides, each a TOML table checked against the defaults' keys and types before they are
//! merged.

use super::ConfigError;

pub(super) fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax {
            origin: origin.to_string(),
            message: e.to_string(),
        })
}

/// Whether `layer` sets the dotted `key` (`dqn.gamma`).
pub(super) fn sets_key(layer: &toml::Table, key: &str) -> bool {
    let mut table = layer;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        // `worlds[3].pedestrians`: the layer that sets the array sets everything in it.
        let (name, indexed) = part
            .split_once('[')
            .map_or((part, false), |(n, _)| (n, true));
        match table.get(name) {
            None => return false,
            Some(toml::Value::Array(_)) if indexed => return true,
            Some(toml::Value::Table(inner)) if parts.peek().is_some() => table = inner,
            Some(_) => return parts.peek().is_none(),
        }
    }
    false
}

/// Turns `a.b.c=value` into the table `{a = {b = {c = value}}}`. A value that is not TOML but a
/// bare word (`ablation.epsilon_schedule=linear`) is taken as that string.
pub(super) fn parse_override(item: &str) -> Result<toml::Table, ConfigError> {
    let origin = format!("--set {item}");
    let Some((key, value)) = item.split_once('=') else {
        return Err(ConfigError::Syntax {
            origin,
            message: "expected key=value".to_string(),
        });
    };
    let value = value.trim();
    let bare_word = !value.is_empty()
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/'));
    let value = match parse_table(&format!("v = {value}"), &origin) {
        Ok(mut table) => table.remove("v").ok_or_else(|| ConfigError::Syntax {
            origin: origin.clone(),
            message: "missing value".to_string(),
        })?,
        Err(_) if bare_word => toml::Value::String(value.to_string()),
        Err(e) => return Err(e),
    };
    let mut path: Vec<&str> = key.trim().split('.').collect();
    let Some(last) = path.pop() else {
        unreachable!("split always yields at least one piece")
    };
    let mut table = toml::Table::new();
    table.insert(last.to_string(), value);
    while let Some(part) = path.pop() {
        let mut outer = toml::Table::new();
        outer.insert(part.to_string(), toml::Value::Table(table));
        table = outer;
    }
    Ok(table)
}

/// Refuses keys of `layer` that the defaults do not have, and values whose TOML type differs
/// from the default's (an integer where a float is expected is fine).
pub(super) fn check_keys(
    layer: &toml::Table,
    defaults: &toml::Table,
    prefix: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (key, value) in layer {
        let dotted = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        let Some(default) = defaults.get(key) else {
            let mut known: Vec<&str> = defaults.keys().map(String::as_str).collect();
            known.sort_unstable();
            return Err(ConfigError::Key {
                origin: origin.to_string(),
                key: dotted,
                message: format!("unknown key; expected one of: {}", known.join(", ")),
            });
        };
        match (default, value) {
            (toml::Value::Table(d), toml::Value::Table(v)) => check_keys(v, d, &dotted, origin)?,
            (toml::Value::Float(_), toml::Value::Integer(_)) => {}
            (d, v) if d.type_str() == v.type_str() => {}
            (d, v) => {
                return Err(ConfigError::Key {
                    origin: origin.to_string(),
                    key: dotted,
                    message: format!("expected {}, found {} `{v}`", d.type_str(), v.type_str()),
                });
            }
        }
    }
    Ok(())
}

/// Lays `layer` over `base`: tables merge key by key, everything else is replaced.
pub(super) fn merge(base: &mut toml::Table, layer: toml::Table) {
    for (key, value) in layer {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(v)) => merge(b, v),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}
