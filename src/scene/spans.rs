//! Locations of the fields of a RON file, from the parser: a serde deserializer that wraps ron's
//! and follows the path of every value (`controller.primary.damping`, `variants[2].tank`),
//! recording where each path starts in the input and which path an error occurred at.
//!
//! ron hands every identifier (field names, enum variants) and every plain string to the
//! visitor as a slice of the input, so the slice's address is the parser's own position of the
//! token; a path is located at the first such token inside it (a field at its name, a list
//! element at its first field or string). No text search: a comment, a description or a string
//! that contains `dt:` cannot move a location. (No crate provides spans for RON fields:
//! `serde_path_to_error` gives the path of an error only, and ron's own spans cover errors only.)

use serde::de::{self, DeserializeSeed, Deserializer, EnumAccess, MapAccess, SeqAccess, VariantAccess, Visitor};
use std::cell::RefCell;
use std::collections::HashMap;
use std::fmt;

/// Where each field path starts (a byte offset into the source), and the path of the error.
#[derive(Clone, Debug, Default)]
pub struct Spans {
    offsets: HashMap<String, usize>,
    error_path: Option<String>,
}

impl Spans {
    /// The byte offset of `path`, or of its nearest located ancestor.
    pub fn offset_of(&self, path: &str) -> Option<usize> {
        let mut p = path;
        loop {
            if let Some(&o) = self.offsets.get(p) {
                return Some(o);
            }
            p = parent_path(p)?;
        }
    }

    /// The path at which deserialization failed (the innermost one).
    pub fn error_path(&self) -> Option<&str> {
        self.error_path.as_deref()
    }
}

/// `a.b[2].c` → `a.b[2]` → `a.b` → `a` → `` → none.
fn parent_path(p: &str) -> Option<&str> {
    if p.is_empty() {
        return None;
    }
    match p.rfind(['.', '[']) {
        Some(i) => Some(&p[..i]),
        None => Some(""),
    }
}

fn child(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

struct Tracker {
    start: usize,
    len: usize,
    spans: RefCell<Spans>,
    /// The key most recently read by a map, for the path of its value.
    last_key: RefCell<Option<String>>,
}

impl Tracker {
    /// Records `s` as the position of `path` if it is a slice of the source and `path` has none.
    fn note(&self, path: &str, s: &str) {
        let p = s.as_ptr() as usize;
        if p >= self.start && p <= self.start + self.len {
            self.spans.borrow_mut().offsets.entry(path.to_string()).or_insert(p - self.start);
        }
    }
    fn fail<E>(&self, path: &str, e: E) -> E {
        let mut s = self.spans.borrow_mut();
        if s.error_path.is_none() {
            s.error_path = Some(path.to_string());
        }
        e
    }
}

/// Deserializes `T` from ron's deserializer over `src`, returning the spans of its fields (also
/// when it fails).
pub fn deserialize<'de, T: de::Deserialize<'de>>(src: &'de str, de: &mut ron::de::Deserializer<'de>) -> (Result<T, ron::Error>, Spans) {
    let tracker = Tracker {
        start: src.as_ptr() as usize,
        len: src.len(),
        spans: RefCell::default(),
        last_key: RefCell::default(),
    };
    let result = T::deserialize(Wrap {
        inner: de,
        t: &tracker,
        path: String::new(),
    });
    (result, tracker.spans.into_inner())
}

/// A deserializer, visitor or access object of the inner format, following `path`.
struct Wrap<'t, X> {
    inner: X,
    t: &'t Tracker,
    path: String,
}

impl<'t, X> Wrap<'t, X> {
    fn with<Y>(&self, inner: Y, path: String) -> Wrap<'t, Y> {
        Wrap { inner, t: self.t, path }
    }
}

macro_rules! forward_deserialize {
    ($($method:ident($($arg:ident: $ty:ty),*)),* $(,)?) => {
        $(
            fn $method<V: Visitor<'de>>(self, $($arg: $ty,)* visitor: V) -> Result<V::Value, D::Error> {
                let (t, path) = (self.t, self.path.clone());
                let v = Wrap { inner: visitor, t, path: path.clone() };
                self.inner.$method($($arg,)* v).map_err(|e| t.fail(&path, e))
            }
        )*
    };
}

impl<'de, D: Deserializer<'de>> Deserializer<'de> for Wrap<'_, D> {
    type Error = D::Error;

    forward_deserialize! {
        deserialize_any(), deserialize_bool(), deserialize_i8(), deserialize_i16(), deserialize_i32(), deserialize_i64(),
        deserialize_i128(), deserialize_u8(), deserialize_u16(), deserialize_u32(), deserialize_u64(), deserialize_u128(),
        deserialize_f32(), deserialize_f64(), deserialize_char(), deserialize_str(), deserialize_string(), deserialize_bytes(),
        deserialize_byte_buf(), deserialize_option(), deserialize_unit(), deserialize_unit_struct(name: &'static str),
        deserialize_newtype_struct(name: &'static str), deserialize_seq(), deserialize_tuple(len: usize),
        deserialize_tuple_struct(name: &'static str, len: usize), deserialize_map(),
        deserialize_struct(name: &'static str, fields: &'static [&'static str]),
        deserialize_enum(name: &'static str, variants: &'static [&'static str]), deserialize_identifier(),
        deserialize_ignored_any(),
    }

    fn is_human_readable(&self) -> bool {
        self.inner.is_human_readable()
    }
}

macro_rules! forward_visit {
    ($($method:ident($ty:ty)),* $(,)?) => {
        $(
            fn $method<E: de::Error>(self, v: $ty) -> Result<Self::Value, E> {
                self.inner.$method(v)
            }
        )*
    };
}

impl<'de, V: Visitor<'de>> Visitor<'de> for Wrap<'_, V> {
    type Value = V::Value;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        self.inner.expecting(f)
    }

    forward_visit! {
        visit_bool(bool), visit_i8(i8), visit_i16(i16), visit_i32(i32), visit_i64(i64), visit_i128(i128),
        visit_u8(u8), visit_u16(u16), visit_u32(u32), visit_u64(u64), visit_u128(u128), visit_f32(f32), visit_f64(f64),
        visit_char(char), visit_str(&str), visit_string(String), visit_bytes(&[u8]), visit_byte_buf(Vec<u8>),
    }

    fn visit_borrowed_str<E: de::Error>(self, v: &'de str) -> Result<Self::Value, E> {
        self.t.note(&self.path, v);
        self.inner.visit_borrowed_str(v)
    }
    fn visit_borrowed_bytes<E: de::Error>(self, v: &'de [u8]) -> Result<Self::Value, E> {
        self.inner.visit_borrowed_bytes(v)
    }
    fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
        self.inner.visit_none()
    }
    fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
        self.inner.visit_unit()
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        let w = self.with(d, self.path.clone());
        self.inner.visit_some(w)
    }
    fn visit_newtype_struct<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        let w = self.with(d, self.path.clone());
        self.inner.visit_newtype_struct(w)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Self::Value, A::Error> {
        let w = Seq {
            inner: seq,
            t: self.t,
            path: self.path.clone(),
            index: 0,
        };
        self.inner.visit_seq(w)
    }
    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
        let w = self.with(map, self.path.clone());
        self.inner.visit_map(w)
    }
    fn visit_enum<A: EnumAccess<'de>>(self, data: A) -> Result<Self::Value, A::Error> {
        let w = self.with(data, self.path.clone());
        self.inner.visit_enum(w)
    }
}

/// A sequence, numbering its elements.
struct Seq<'t, A> {
    inner: A,
    t: &'t Tracker,
    path: String,
    index: usize,
}

impl<'de, A: SeqAccess<'de>> SeqAccess<'de> for Seq<'_, A> {
    type Error = A::Error;
    fn next_element_seed<T: DeserializeSeed<'de>>(&mut self, seed: T) -> Result<Option<T::Value>, A::Error> {
        let path = format!("{}[{}]", self.path, self.index);
        self.index += 1;
        let t = self.t;
        let seed = Wrap {
            inner: seed,
            t,
            path: path.clone(),
        };
        self.inner.next_element_seed(seed).map_err(|e| t.fail(&path, e))
    }
    fn size_hint(&self) -> Option<usize> {
        self.inner.size_hint()
    }
}

impl<'de, S: DeserializeSeed<'de>> DeserializeSeed<'de> for Wrap<'_, S> {
    type Value = S::Value;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<S::Value, D::Error> {
        let w = self.with(d, self.path.clone());
        self.inner.deserialize(w)
    }
}

/// A map's key: deserialized through a deserializer that remembers the key (for the path of
/// its value) and where it stands.
struct Key<'t, S> {
    inner: S,
    t: &'t Tracker,
    parent: String,
}

impl<'de, S: DeserializeSeed<'de>> DeserializeSeed<'de> for Key<'_, S> {
    type Value = S::Value;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<S::Value, D::Error> {
        let t = self.t;
        let parent = self.parent.clone();
        self.inner
            .deserialize(KeyDeserializer {
                inner: d,
                t,
                parent: parent.clone(),
            })
            .map_err(|e| t.fail(&key_path(t, &parent), e))
    }
}

fn key_path(t: &Tracker, parent: &str) -> String {
    match t.last_key.borrow().as_deref() {
        Some(k) => child(parent, k),
        None => parent.to_string(),
    }
}

struct KeyDeserializer<'t, D> {
    inner: D,
    t: &'t Tracker,
    parent: String,
}

macro_rules! forward_key {
    ($($method:ident($($arg:ident: $ty:ty),*)),* $(,)?) => {
        $(
            fn $method<V: Visitor<'de>>(self, $($arg: $ty,)* visitor: V) -> Result<V::Value, D::Error> {
                self.inner.$method($($arg,)* KeyVisitor { inner: visitor, t: self.t, parent: self.parent })
            }
        )*
    };
}

impl<'de, D: Deserializer<'de>> Deserializer<'de> for KeyDeserializer<'_, D> {
    type Error = D::Error;
    forward_key! {
        deserialize_any(), deserialize_str(), deserialize_string(), deserialize_identifier(), deserialize_ignored_any(),
    }
    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char bytes byte_buf option unit unit_struct newtype_struct seq
        tuple tuple_struct map struct enum
    }
}

struct KeyVisitor<'t, V> {
    inner: V,
    t: &'t Tracker,
    parent: String,
}

impl<'de, V: Visitor<'de>> KeyVisitor<'_, V> {
    fn remember(&self, k: &str) {
        *self.t.last_key.borrow_mut() = Some(k.to_string());
    }
}

impl<'de, V: Visitor<'de>> Visitor<'de> for KeyVisitor<'_, V> {
    type Value = V::Value;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        self.inner.expecting(f)
    }
    fn visit_borrowed_str<E: de::Error>(self, v: &'de str) -> Result<Self::Value, E> {
        self.remember(v);
        // A struct is located at its first field, and each field at its name.
        self.t.note(&self.parent, v);
        self.t.note(&child(&self.parent, v), v);
        self.inner.visit_borrowed_str(v)
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
        self.remember(v);
        self.inner.visit_str(v)
    }
    fn visit_string<E: de::Error>(self, v: String) -> Result<Self::Value, E> {
        self.remember(&v);
        self.inner.visit_string(v)
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
        self.inner.visit_u64(v)
    }
}

impl<'de, A: MapAccess<'de>> MapAccess<'de> for Wrap<'_, A> {
    type Error = A::Error;
    fn next_key_seed<K: DeserializeSeed<'de>>(&mut self, seed: K) -> Result<Option<K::Value>, A::Error> {
        *self.t.last_key.borrow_mut() = None;
        let key = Key {
            inner: seed,
            t: self.t,
            parent: self.path.clone(),
        };
        self.inner.next_key_seed(key)
    }
    fn next_value_seed<S: DeserializeSeed<'de>>(&mut self, seed: S) -> Result<S::Value, A::Error> {
        let t = self.t;
        let path = key_path(t, &self.path);
        let seed = Wrap {
            inner: seed,
            t,
            path: path.clone(),
        };
        self.inner.next_value_seed(seed).map_err(|e| t.fail(&path, e))
    }
    fn size_hint(&self) -> Option<usize> {
        self.inner.size_hint()
    }
}

impl<'t, 'de, A: EnumAccess<'de>> EnumAccess<'de> for Wrap<'t, A> {
    type Error = A::Error;
    type Variant = Wrap<'t, A::Variant>;
    fn variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<(S::Value, Self::Variant), A::Error> {
        let (t, path) = (self.t, self.path);
        let seed = Wrap {
            inner: seed,
            t,
            path: path.clone(),
        };
        let (value, variant) = self.inner.variant_seed(seed).map_err(|e| t.fail(&path, e))?;
        Ok((value, Wrap { inner: variant, t, path }))
    }
}

impl<'de, A: VariantAccess<'de>> VariantAccess<'de> for Wrap<'_, A> {
    type Error = A::Error;
    fn unit_variant(self) -> Result<(), A::Error> {
        let (t, path) = (self.t, self.path);
        self.inner.unit_variant().map_err(|e| t.fail(&path, e))
    }
    fn newtype_variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<S::Value, A::Error> {
        let (t, path) = (self.t, self.path);
        let seed = Wrap {
            inner: seed,
            t,
            path: path.clone(),
        };
        self.inner.newtype_variant_seed(seed).map_err(|e| t.fail(&path, e))
    }
    fn tuple_variant<V: Visitor<'de>>(self, len: usize, visitor: V) -> Result<V::Value, A::Error> {
        let (t, path) = (self.t, self.path);
        let v = Wrap {
            inner: visitor,
            t,
            path: path.clone(),
        };
        self.inner.tuple_variant(len, v).map_err(|e| t.fail(&path, e))
    }
    fn struct_variant<V: Visitor<'de>>(self, fields: &'static [&'static str], visitor: V) -> Result<V::Value, A::Error> {
        let (t, path) = (self.t, self.path);
        let v = Wrap {
            inner: visitor,
            t,
            path: path.clone(),
        };
        self.inner.struct_variant(fields, v).map_err(|e| t.fail(&path, e))
    }
}
