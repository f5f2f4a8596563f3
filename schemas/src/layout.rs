//! A machine-readable description of the wire format, traced from the message types themselves: every
//! struct's fields in order with their types, every enum's variants in order, the envelope, and which
//! type travels on which topic. `python/atp_mcap/layout.json` is this description (`atp layout` prints
//! it); a unit test below fails when the two differ, so the Python reader cannot drift from the Rust
//! schemas.
//!
//! The tracer is a serde `Deserializer` that answers every request with a zero value and writes down what
//! was requested: `deserialize_struct` names the fields, `deserialize_enum` the variants, a sequence is
//! asked for one element to learn its type. Types the format cannot describe (options, maps, tuples,
//! enums with data) are refused, so adding one to a message fails the test instead of tracing wrongly.
//!
//! Type expressions: `bool`, `u8` (one raw byte), `u16`, `u32`, `u64` (varint), `i64` (zigzag varint),
//! `f64` (8 bytes little endian), `str` (varint length + UTF-8), `seq<T>` (varint length + elements), or
//! the name of a struct or enum of the description (enum: variant index as a varint u32).

use crate::codec::{Envelope, SCHEMA_VERSION};
use crate::messages::*;
use crate::topics::{Role, Topic};
use serde::de::{self, DeserializeSeed, Visitor};
use serde::Deserialize;
use std::collections::BTreeMap;

/// One named type of the description.
#[derive(Debug, Clone, PartialEq)]
pub enum TypeDef {
    /// Fields in wire order: (name, type expression).
    Struct(Vec<(String, String)>),
    /// Unit variants in index order.
    Enum(Vec<String>),
}

/// Traced types by name.
pub type Registry = BTreeMap<String, TypeDef>;

#[derive(Debug)]
struct TraceError(String);

impl std::fmt::Display for TraceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for TraceError {}
impl de::Error for TraceError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        TraceError(msg.to_string())
    }
}

struct Tracer<'a> {
    reg: &'a mut Registry,
    ty: &'a mut String,
}

macro_rules! prim {
    ($method:ident, $visit:ident, $name:literal, $zero:expr) => {
        fn $method<V: Visitor<'de>>(self, v: V) -> Result<V::Value, TraceError> {
            *self.ty = $name.into();
            v.$visit($zero)
        }
    };
}

macro_rules! refuse {
    ($($method:ident),*) => {$(
        fn $method<V: Visitor<'de>>(self, _v: V) -> Result<V::Value, TraceError> {
            Err(TraceError(format!("the layout tracer does not describe `{}`", stringify!($method))))
        }
    )*};
}

impl<'de> de::Deserializer<'de> for Tracer<'_> {
    type Error = TraceError;
    prim!(deserialize_bool, visit_bool, "bool", false);
    prim!(deserialize_u8, visit_u8, "u8", 0);
    prim!(deserialize_u16, visit_u16, "u16", 0);
    prim!(deserialize_u32, visit_u32, "u32", 0);
    prim!(deserialize_u64, visit_u64, "u64", 0);
    prim!(deserialize_i64, visit_i64, "i64", 0);
    prim!(deserialize_f64, visit_f64, "f64", 0.0);
    prim!(deserialize_string, visit_string, "str", String::new());
    prim!(deserialize_str, visit_string, "str", String::new());
    refuse!(
        deserialize_any,
        deserialize_i8,
        deserialize_i16,
        deserialize_i32,
        deserialize_i128,
        deserialize_u128,
        deserialize_f32,
        deserialize_char,
        deserialize_bytes,
        deserialize_byte_buf,
        deserialize_option,
        deserialize_unit,
        deserialize_map,
        deserialize_identifier,
        deserialize_ignored_any
    );
    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _n: &'static str,
        _v: V,
    ) -> Result<V::Value, TraceError> {
        Err(TraceError("unit structs are not described".into()))
    }
    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _n: &'static str,
        _v: V,
    ) -> Result<V::Value, TraceError> {
        Err(TraceError("newtype structs are not described".into()))
    }
    fn deserialize_tuple<V: Visitor<'de>>(self, _l: usize, _v: V) -> Result<V::Value, TraceError> {
        Err(TraceError("tuples are not described".into()))
    }
    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _n: &'static str,
        _l: usize,
        _v: V,
    ) -> Result<V::Value, TraceError> {
        Err(TraceError("tuple structs are not described".into()))
    }
    fn deserialize_seq<V: Visitor<'de>>(self, v: V) -> Result<V::Value, TraceError> {
        let mut elem = String::new();
        let value = v.visit_seq(OneElement {
            reg: self.reg,
            ty: &mut elem,
            done: false,
        })?;
        *self.ty = format!("seq<{elem}>");
        Ok(value)
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, TraceError> {
        let mut acc = Fields {
            reg: self.reg,
            names: fields,
            types: Vec::new(),
        };
        let value = v.visit_seq(&mut acc)?;
        let def = TypeDef::Struct(
            fields
                .iter()
                .map(|f| f.to_string())
                .zip(std::mem::take(&mut acc.types))
                .collect(),
        );
        if let Some(old) = acc.reg.insert(name.into(), def.clone()) {
            if old != def {
                return Err(TraceError(format!("two different types are named {name}")));
            }
        }
        *self.ty = name.into();
        Ok(value)
    }
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        name: &'static str,
        variants: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, TraceError> {
        self.reg.insert(
            name.into(),
            TypeDef::Enum(variants.iter().map(|s| s.to_string()).collect()),
        );
        *self.ty = name.into();
        v.visit_enum(FirstVariant)
    }
}

struct OneElement<'a> {
    reg: &'a mut Registry,
    ty: &'a mut String,
    done: bool,
}

impl<'de> de::SeqAccess<'de> for OneElement<'_> {
    type Error = TraceError;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, TraceError> {
        if self.done {
            return Ok(None);
        }
        self.done = true;
        seed.deserialize(Tracer {
            reg: self.reg,
            ty: self.ty,
        })
        .map(Some)
    }
}

struct Fields<'a> {
    reg: &'a mut Registry,
    names: &'static [&'static str],
    types: Vec<String>,
}

impl<'de> de::SeqAccess<'de> for Fields<'_> {
    type Error = TraceError;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, TraceError> {
        if self.types.len() == self.names.len() {
            return Ok(None);
        }
        let mut ty = String::new();
        let v = seed.deserialize(Tracer {
            reg: self.reg,
            ty: &mut ty,
        })?;
        self.types.push(ty);
        Ok(Some(v))
    }
}

struct FirstVariant;

impl<'de> de::EnumAccess<'de> for FirstVariant {
    type Error = TraceError;
    type Variant = FirstVariant;
    fn variant_seed<V: DeserializeSeed<'de>>(
        self,
        seed: V,
    ) -> Result<(V::Value, FirstVariant), TraceError> {
        let v = seed.deserialize(de::value::U32Deserializer::<TraceError>::new(0))?;
        Ok((v, FirstVariant))
    }
}

impl<'de> de::VariantAccess<'de> for FirstVariant {
    type Error = TraceError;
    fn unit_variant(self) -> Result<(), TraceError> {
        Ok(())
    }
    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, _s: T) -> Result<T::Value, TraceError> {
        Err(TraceError(
            "enum variants with data are not described".into(),
        ))
    }
    fn tuple_variant<V: Visitor<'de>>(self, _l: usize, _v: V) -> Result<V::Value, TraceError> {
        Err(TraceError(
            "enum variants with data are not described".into(),
        ))
    }
    fn struct_variant<V: Visitor<'de>>(
        self,
        _f: &'static [&'static str],
        _v: V,
    ) -> Result<V::Value, TraceError> {
        Err(TraceError(
            "enum variants with data are not described".into(),
        ))
    }
}

fn trace<T: for<'de> Deserialize<'de>>(reg: &mut Registry) -> Result<String, String> {
    let mut ty = String::new();
    T::deserialize(Tracer { reg, ty: &mut ty }).map_err(|e| e.0)?;
    Ok(ty)
}

/// Every topic a recording can hold, in a fixed order.
pub fn all_topics() -> Vec<Topic> {
    let mut t = Topic::DATA.to_vec();
    t.extend(Role::ALL.map(Topic::Diag));
    t.extend([Topic::CtlDone, Topic::CtlFinish]);
    t.extend(Topic::SNAPSHOT_ROLES.map(Topic::Snapshot));
    t
}

/// The body type of a topic: its schema name without the `atp.` prefix.
pub fn body_type(t: Topic) -> &'static str {
    t.schema_name().trim_start_matches("atp.")
}

/// Traces the envelope and every message body.
pub fn registry() -> Result<Registry, String> {
    let mut reg = Registry::new();
    trace::<Envelope>(&mut reg)?;
    trace::<SetupContinuum>(&mut reg)?;
    trace::<SetupMd>(&mut reg)?;
    trace::<SetupBridge>(&mut reg)?;
    trace::<Coarse>(&mut reg)?;
    trace::<MdBc>(&mut reg)?;
    trace::<MdOut>(&mut reg)?;
    trace::<Correction>(&mut reg)?;
    trace::<Diag>(&mut reg)?;
    trace::<Done>(&mut reg)?;
    trace::<Finish>(&mut reg)?;
    trace::<Snapshot>(&mut reg)?;
    for t in all_topics() {
        if !reg.contains_key(body_type(t)) {
            return Err(format!(
                "topic {t}: body type {} is not traced",
                body_type(t)
            ));
        }
    }
    Ok(reg)
}

fn q(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

/// The description as JSON text (stable: types sorted by name, one field per line).
pub fn layout_json() -> Result<String, String> {
    let reg = registry()?;
    let mut s = String::from("{\n");
    s += &format!("  \"schema_version\": {SCHEMA_VERSION},\n");
    s += "  \"codec\": \"bincode 2.0.1 serde, standard config: little endian, varint integers, (envelope, body) concatenated\",\n";
    s += "  \"envelope\": \"Envelope\",\n";
    s += "  \"topics\": {\n";
    let topics: Vec<String> = all_topics()
        .into_iter()
        .map(|t| {
            format!(
                "    {}: {{\"type\": {}, \"schema_id\": {}, \"schema_name\": {}}}",
                q(&t.path()),
                q(body_type(t)),
                t.schema_id(),
                q(t.schema_name())
            )
        })
        .collect();
    s += &topics.join(",\n");
    s += "\n  },\n  \"types\": {\n";
    let types: Vec<String> = reg
        .iter()
        .map(|(name, def)| match def {
            TypeDef::Struct(f) => {
                let fields: Vec<String> = f
                    .iter()
                    .map(|(n, t)| format!("      [{}, {}]", q(n), q(t)))
                    .collect();
                if fields.is_empty() {
                    format!("    {}: {{\"struct\": []}}", q(name))
                } else {
                    format!(
                        "    {}: {{\"struct\": [\n{}\n    ]}}",
                        q(name),
                        fields.join(",\n")
                    )
                }
            }
            TypeDef::Enum(v) => format!(
                "    {}: {{\"enum\": [{}]}}",
                q(name),
                v.iter().map(|x| q(x)).collect::<Vec<_>>().join(", ")
            ),
        })
        .collect();
    s += &types.join(",\n");
    s += "\n  }\n}\n";
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traces_fields_in_order_with_their_types() {
        let reg = registry().unwrap();
        let TypeDef::Struct(env) = &reg["Envelope"] else {
            panic!("Envelope is not a struct")
        };
        let names: Vec<&str> = env.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            ["schema", "version", "run_id", "step", "time", "sender"]
        );
        assert_eq!(env[0].1, "u16");
        assert_eq!(env[2].1, "str");
        assert_eq!(env[5].1, "Role");
        assert_eq!(
            reg["Role"],
            TypeDef::Enum(
                ["Continuum", "Md", "Bridge", "Record", "Supervisor"]
                    .map(String::from)
                    .to_vec()
            )
        );
        let TypeDef::Struct(md) = &reg["SetupMd"] else {
            panic!()
        };
        assert!(md.contains(&("atom_id".into(), "seq<i64>".into())));
        assert!(md.contains(&("energy0".into(), "MdEnergy".into())));
        assert_eq!(reg["Finish"], TypeDef::Struct(vec![]));
    }

    /// The Python package reads this file; regenerate it with
    /// `target/release/atp layout > python/atp_mcap/layout.json` after changing a message type.
    #[test]
    fn the_python_layout_is_the_traced_one() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../python/atp_mcap/layout.json"
        );
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            committed == layout_json().unwrap(),
            "{path} differs from the Rust schemas: regenerate it with \
             `atp layout > python/atp_mcap/layout.json`"
        );
    }
}
