//! Helpers shared by the typed configs: `key=value` overrides through a TOML round trip,
//! and range checks that name the field and value.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{AgentsError, Result, invalid};

/// Sets the dotted `key` (e.g. `"learning_rate"` or `"policy.hidden"`) of `config` to
/// `value`, parsed as a TOML value (`3e-4`, `true`, `[64, 64]`, `"tanh"`; a bare word that
/// is not valid TOML is taken as a string). The config is re-deserialised, so unknown keys
/// and wrong types are errors and `config` is unchanged on error.
pub fn set_field<T: Serialize + DeserializeOwned>(
    config: &mut T,
    key: &str,
    value: &str,
) -> Result<()> {
    let err = |message: String| AgentsError::Override {
        key: key.to_owned(),
        value: value.to_owned(),
        message,
    };
    let mut root = toml::Value::try_from(&*config).map_err(|e| err(e.to_string()))?;
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(value.to_owned())),
        Err(_) => toml::Value::String(value.to_owned()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = &mut root;
    for (i, part) in parts.iter().enumerate() {
        let table = cur
            .as_table_mut()
            .ok_or_else(|| err(format!("{} is not a table", parts[..i].join("."))))?;
        if i + 1 == parts.len() {
            // Optional fields that are unset are absent from the table: allow adding them
            // and let deserialisation reject truly unknown keys.
            table.insert((*part).to_owned(), parsed.clone());
            break;
        }
        cur = table
            .get_mut(*part)
            .ok_or_else(|| err(format!("unknown table {part:?}")))?;
    }
    let text = toml::to_string(&root).map_err(|e| err(e.to_string()))?;
    let new: T = toml::from_str(&text).map_err(|e| err(e.message().to_owned()))?;
    *config = new;
    Ok(())
}

/// `value > 0` and finite.
pub fn check_positive(field: &str, value: f64) -> Result<()> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, value, "a finite value > 0"))
    }
}

/// `value >= 0` and finite.
pub fn check_non_negative(field: &str, value: f64) -> Result<()> {
    if value >= 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, value, "a finite value >= 0"))
    }
}

/// `value` in `[0, 1]`.
pub fn check_unit(field: &str, value: f64) -> Result<()> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(invalid(field, value, "a value in [0, 1]"))
    }
}

/// `value >= 1`.
pub fn check_at_least_one(field: &str, value: u64) -> Result<()> {
    if value >= 1 {
        Ok(())
    } else {
        Err(invalid(field, value, "at least 1"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        hidden: Vec<usize>,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        lr: f64,
        name: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        kl: Option<f64>,
        inner: Inner,
    }

    #[test]
    fn overrides_round_trip_through_toml() {
        let mut c = Cfg {
            lr: 1.0,
            name: "a".into(),
            kl: None,
            inner: Inner { hidden: vec![1] },
        };
        set_field(&mut c, "lr", "3e-4").unwrap();
        set_field(&mut c, "name", "CartPole-v1").unwrap();
        set_field(&mut c, "kl", "0.02").unwrap();
        set_field(&mut c, "inner.hidden", "[64, 32]").unwrap();
        assert_eq!(c.lr, 3e-4);
        assert_eq!(c.name, "CartPole-v1");
        assert_eq!(c.kl, Some(0.02));
        assert_eq!(c.inner.hidden, vec![64, 32]);
        let before = c.clone();
        let e = set_field(&mut c, "nope", "1").unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
        assert!(set_field(&mut c, "lr", "fast").is_err());
        assert!(set_field(&mut c, "missing.x", "1").is_err());
        assert_eq!(c, before);
    }
}
