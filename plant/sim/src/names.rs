//! The closed sets of the configuration (parameter set, beta mode, surge model, controller,
//! precision) by name: each enum's `name`/`from_name` is the one place its names live, and
//! this module reads and writes them in scenario files (serde) and on the command line
//! (the `plant` tool's clap parsers), with an error that lists the valid names, never a silent fallback.

use crate::precision::Precision;
use controller::{BetaMode, ControllerKind, ParamSet, SurgeModelForm};

/// An enum with a fixed set of names.
pub trait Named: Copy + Send + Sync + 'static {
    /// Every value, in documentation order.
    const ALL: &'static [Self];
    /// What the value is called in files and on the command line.
    fn name(self) -> &'static str;

    /// The value called `s`, or an error listing the valid names.
    fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .iter()
            .copied()
            .find(|v| v.name() == s)
            .ok_or_else(|| format!("must be one of {}, got \"{s}\"", Self::names().join(", ")))
    }

    /// Every name, in documentation order.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|v| v.name()).collect()
    }
}

macro_rules! named {
    ($($t:ty),*) => {$(
        impl Named for $t {
            const ALL: &'static [Self] = &<$t>::ALL;
            fn name(self) -> &'static str {
                <$t>::name(self)
            }
        }
    )*};
}

named!(ParamSet, BetaMode, SurgeModelForm, ControllerKind, Precision);

/// serde for a [`Named`] field: `#[serde(with = "crate::names::serde_named")]`.
pub mod serde_named {
    use super::Named;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the value's name.
    pub fn serialize<E: Named, S: Serializer>(v: &E, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(v.name())
    }

    /// Reads a name; an unknown one is an error that lists the valid names.
    pub fn deserialize<'de, E: Named, D: Deserializer<'de>>(d: D) -> Result<E, D::Error> {
        let s = String::deserialize(d)?;
        E::parse(&s).map_err(serde::de::Error::custom)
    }
}

/// serde for an optional [`Named`] field.
pub mod serde_named_opt {
    use super::Named;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the value's name (`None` is skipped by the field's `skip_serializing_if`).
    pub fn serialize<E: Named, S: Serializer>(v: &Option<E>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => s.serialize_str(v.name()),
            None => s.serialize_none(),
        }
    }

    /// Reads a name; an unknown one is an error that lists the valid names.
    pub fn deserialize<'de, E: Named, D: Deserializer<'de>>(d: D) -> Result<Option<E>, D::Error> {
        let s = String::deserialize(d)?;
        E::parse(&s).map(Some).map_err(serde::de::Error::custom)
    }
}
