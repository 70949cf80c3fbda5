//! The channels' messages in protobuf: their fields (one list per message, from which both the
//! schema in the file and the order the encoder writes in follow), the `FileDescriptorSet`
//! each schema record carries (Foxglove and the official MCAP readers decode the messages from
//! it), and the writer of the wire format.
//!
//! Every field has explicit presence (proto2 `optional`) and every message sets every field, so
//! a reader can tell a message that lacks a field from one whose field is zero. A number the
//! step did not have (no estimate, no answer) is NaN; a stamp it did not have is time 0.
use prost::encoding::{encode_key, encode_varint, WireType};
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{
    DescriptorProto, EnumDescriptorProto, EnumValueDescriptorProto, FieldDescriptorProto,
    FileDescriptorProto, FileDescriptorSet,
};

use super::channels::{
    state_fields, Topic, COMMAND_FIELDS, FLAG_NAMES, REFERENCE_FIELDS, TETHER_FIELDS,
    TIMING_LATENCIES, TIMING_STAMPS, TRACKING_FIELDS,
};

/// Each channel's message and schema, here beside the messages so that the channel list
/// ([`super::channels`]) needs nothing of the schema.
impl Topic {
    /// The message it carries.
    pub fn message(self) -> Msg {
        match self {
            Topic::State | Topic::Measurement | Topic::Estimate => Msg::State,
            Topic::Command => Msg::Command,
            Topic::Reference => Msg::Reference,
            Topic::Tethers => Msg::Tethers,
            Topic::Tracking => Msg::Tracking,
            Topic::Timing => Msg::Timing,
            Topic::Events => Msg::Log,
            Topic::PolicySwaps => Msg::PolicySwap,
            Topic::Summary => Msg::Summary,
        }
    }

    /// The schema's name: its message's full name.
    pub fn schema_name(self) -> &'static str {
        self.message().full_name()
    }
}

/// What a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Double,
    Uint64,
    Uint32,
    Fixed32,
    Bool,
    String,
    /// A time (`google.protobuf.Timestamp`, Foxglove's `time`).
    Time,
    /// A `foxglove.Log.Level`.
    Level,
    /// A part of a command (`ttfs.CommandPart`).
    Part,
}

/// The messages the channels carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Msg {
    State,
    Command,
    CommandPart,
    Reference,
    Tethers,
    Tracking,
    Timing,
    Log,
    PolicySwap,
    Summary,
}

/// Every message, in the order of the schema file.
pub const MESSAGES: [Msg; 10] = [
    Msg::State,
    Msg::Command,
    Msg::CommandPart,
    Msg::Reference,
    Msg::Tethers,
    Msg::Tracking,
    Msg::Timing,
    Msg::Log,
    Msg::PolicySwap,
    Msg::Summary,
];

/// `names`, each a field of kind `k`.
fn named(names: &'static [&'static str], k: Kind) -> impl Iterator<Item = (&'static str, Kind)> {
    names.iter().map(move |&n| (n, k))
}

/// The levels of `foxglove.Log.Level`, as Foxglove numbers them.
const LEVELS: [&str; 6] = ["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"];

const TIMESTAMP_FILE: &str = "google/protobuf/timestamp.proto";

impl Msg {
    /// Its full name, the schema name of its channels. `/events` is `foxglove.Log` (Foxglove's
    /// fields 1-6, then ours), so that Foxglove's Log panel lists the run's events.
    pub fn full_name(self) -> &'static str {
        match self {
            Msg::State => "ttfs.State",
            Msg::Command => "ttfs.Command",
            Msg::CommandPart => "ttfs.CommandPart",
            Msg::Reference => "ttfs.Reference",
            Msg::Tethers => "ttfs.Tethers",
            Msg::Tracking => "ttfs.Tracking",
            Msg::Timing => "ttfs.Timing",
            Msg::Log => "foxglove.Log",
            Msg::PolicySwap => "ttfs.PolicySwap",
            Msg::Summary => "ttfs.Summary",
        }
    }

    /// Its fields in tag order (the first is tag 1): the order the encoder writes them in.
    pub fn fields(self) -> Vec<(&'static str, Kind)> {
        use Kind::*;
        let numbers = |names: &[&'static str]| -> Vec<(&'static str, Kind)> {
            [("step", Uint64), ("t", Double)]
                .into_iter()
                .chain(names.iter().map(|&n| (n, Double)))
                .collect()
        };
        match self {
            Msg::State => numbers(state_fields()),
            Msg::Command => {
                let mut f = numbers(&COMMAND_FIELDS);
                f.extend([
                    ("pd", Part),
                    ("learned", Part),
                    ("flags", Uint32),
                    ("policy", String),
                ]);
                f.extend(FLAG_NAMES.iter().map(|b| (b.1, Bool)));
                f
            }
            Msg::CommandPart => named(&COMMAND_FIELDS, Double).collect(),
            Msg::Reference => numbers(&REFERENCE_FIELDS),
            Msg::Tethers => numbers(&TETHER_FIELDS),
            Msg::Tracking => numbers(&TRACKING_FIELDS),
            Msg::Timing => {
                let mut f = numbers(&[]);
                f.extend(named(&TIMING_STAMPS, Time));
                f.extend(named(&TIMING_LATENCIES, Double));
                f
            }
            Msg::Log => vec![
                ("timestamp", Time),
                ("level", Level),
                ("message", String),
                ("name", String),
                ("file", String),
                ("line", Fixed32),
                ("step", Uint64),
                ("t", Double),
                ("kind", String),
            ],
            Msg::PolicySwap => vec![
                ("step", Uint64),
                ("t", Double),
                ("landed", Bool),
                ("file", String),
                ("hash", String),
                ("outcome", String),
                ("reason", String),
                ("source", String),
            ],
            Msg::Summary => vec![("t", Double), ("summary", String)],
        }
    }

    fn descriptor(self) -> DescriptorProto {
        let field = |(number, (name, kind)): (usize, (&str, Kind))| {
            let (ty, type_name) = match kind {
                Kind::Double => (Type::Double, None),
                Kind::Uint64 => (Type::Uint64, None),
                Kind::Uint32 => (Type::Uint32, None),
                Kind::Fixed32 => (Type::Fixed32, None),
                Kind::Bool => (Type::Bool, None),
                Kind::String => (Type::String, None),
                Kind::Time => (Type::Message, Some(".google.protobuf.Timestamp")),
                Kind::Level => (Type::Enum, Some(".foxglove.Log.Level")),
                Kind::Part => (Type::Message, Some(".ttfs.CommandPart")),
            };
            FieldDescriptorProto {
                name: Some(name.to_string()),
                number: Some(number as i32 + 1),
                label: Some(Label::Optional as i32),
                r#type: Some(ty as i32),
                type_name: type_name.map(str::to_string),
                json_name: Some(name.to_string()),
                ..FieldDescriptorProto::default()
            }
        };
        let full = self.full_name();
        let mut d = DescriptorProto {
            name: Some(full[full.find('.').map_or(0, |i| i + 1)..].to_string()),
            field: self.fields().into_iter().enumerate().map(field).collect(),
            ..DescriptorProto::default()
        };
        if self == Msg::Log {
            d.enum_type.push(EnumDescriptorProto {
                name: Some("Level".into()),
                value: LEVELS
                    .iter()
                    .enumerate()
                    .map(|(i, n)| EnumValueDescriptorProto {
                        name: Some((*n).into()),
                        number: Some(i as i32),
                        ..EnumValueDescriptorProto::default()
                    })
                    .collect(),
                ..EnumDescriptorProto::default()
            });
        }
        d
    }
}

/// The schema of every channel: `ttfs/log.proto` (package `ttfs`), `foxglove/Log.proto` and the
/// `google/protobuf/timestamp.proto` both use, as protoc would give them (proto2, so that each
/// field has presence; the well-known Timestamp is proto3 as Google defines it).
pub fn descriptor_set() -> FileDescriptorSet {
    let timestamp = FileDescriptorProto {
        name: Some(TIMESTAMP_FILE.into()),
        package: Some("google.protobuf".into()),
        message_type: vec![DescriptorProto {
            name: Some("Timestamp".into()),
            field: [("seconds", Type::Int64), ("nanos", Type::Int32)]
                .into_iter()
                .enumerate()
                .map(|(i, (n, ty))| FieldDescriptorProto {
                    name: Some(n.into()),
                    number: Some(i as i32 + 1),
                    label: Some(Label::Optional as i32),
                    r#type: Some(ty as i32),
                    json_name: Some(n.into()),
                    ..FieldDescriptorProto::default()
                })
                .collect(),
            ..DescriptorProto::default()
        }],
        syntax: Some("proto3".into()),
        ..FileDescriptorProto::default()
    };
    let file = |name: &str, package: &str, messages: Vec<DescriptorProto>| FileDescriptorProto {
        name: Some(name.into()),
        package: Some(package.into()),
        dependency: vec![TIMESTAMP_FILE.into()],
        message_type: messages,
        syntax: Some("proto2".into()),
        ..FileDescriptorProto::default()
    };
    let ours = MESSAGES.iter().filter(|m| **m != Msg::Log);
    FileDescriptorSet {
        file: vec![
            timestamp,
            file(
                "foxglove/Log.proto",
                "foxglove",
                vec![Msg::Log.descriptor()],
            ),
            file(
                "ttfs/log.proto",
                "ttfs",
                ours.map(|m| m.descriptor()).collect(),
            ),
        ],
    }
}

/// [`descriptor_set`] serialized: the data of every schema record (and, in base64, of every
/// channel the live view advertises).
pub fn schema_data() -> Vec<u8> {
    descriptor_set().encode_to_vec()
}

/// Reads `data`, a message of the type `name` (a full name, e.g. `ttfs.State`) of `set`, into
/// JSON by the schema alone, strictly: every field it declares with presence is there once,
/// no other is, and each has its type's wire form (a proto3 field without presence, as in the
/// well-known Timestamp, may be absent: it is then zero). A double is a JSON number (NaN is
/// null), a message an object, an enum its number. What is wrong is named with the field.
pub fn to_json(
    set: &FileDescriptorSet,
    name: &str,
    data: &[u8],
) -> Result<serde_json::Value, String> {
    let mut types = std::collections::HashMap::new();
    for f in &set.file {
        let proto3 = f.syntax() == "proto3";
        let mut stack: Vec<(String, &DescriptorProto)> = f
            .message_type
            .iter()
            .map(|m| (format!("{}.{}", f.package(), m.name()), m))
            .collect();
        while let Some((full, m)) = stack.pop() {
            stack.extend(
                m.nested_type
                    .iter()
                    .map(|n| (format!("{full}.{}", n.name()), n)),
            );
            types.insert(format!(".{full}"), (m, proto3));
        }
    }
    read_message(&types, &format!(".{name}"), data)
}

type Types<'a> = std::collections::HashMap<String, (&'a DescriptorProto, bool)>;

fn read_message(
    types: &Types<'_>,
    name: &str,
    mut data: &[u8],
) -> Result<serde_json::Value, String> {
    use serde_json::Value;
    let (m, proto3) = types
        .get(name)
        .ok_or_else(|| format!("the schema has no message {name}"))?;
    let mut out = serde_json::Map::new();
    let bad = |what: &str, e: prost::DecodeError| format!("{name}: {what}: {e}");
    while !data.is_empty() {
        let (tag, wire) = prost::encoding::decode_key(&mut data).map_err(|e| bad("a key", e))?;
        let f = m
            .field
            .iter()
            .find(|f| f.number() == tag as i32)
            .ok_or_else(|| format!("{name} has no field {tag}"))?;
        let want = match f.r#type() {
            Type::Double | Type::Fixed64 | Type::Sfixed64 => WireType::SixtyFourBit,
            Type::Float | Type::Fixed32 | Type::Sfixed32 => WireType::ThirtyTwoBit,
            Type::String | Type::Bytes | Type::Message => WireType::LengthDelimited,
            _ => WireType::Varint,
        };
        if wire != want {
            return Err(format!(
                "{name}.{}: wire type {wire:?}, not {want:?}",
                f.name()
            ));
        }
        let v = match wire {
            WireType::SixtyFourBit | WireType::ThirtyTwoBit => {
                let n = if wire == WireType::SixtyFourBit { 8 } else { 4 };
                if data.len() < n {
                    return Err(format!("{name}.{}: cut short", f.name()));
                }
                let (b, rest) = data.split_at(n);
                data = rest;
                match f.r#type() {
                    Type::Double => Value::from(f64::from_le_bytes(b.try_into().unwrap())),
                    Type::Fixed32 => Value::from(u32::from_le_bytes(b.try_into().unwrap())),
                    t => return Err(format!("{name}.{}: the reader takes no {t:?}", f.name())),
                }
            }
            WireType::LengthDelimited => {
                let len = prost::encoding::decode_varint(&mut data).map_err(|e| bad(f.name(), e))?
                    as usize;
                if data.len() < len {
                    return Err(format!("{name}.{}: cut short", f.name()));
                }
                let (b, rest) = data.split_at(len);
                data = rest;
                match f.r#type() {
                    Type::Message => read_message(types, f.type_name(), b)?,
                    _ => Value::from(
                        std::str::from_utf8(b).map_err(|e| format!("{name}.{}: {e}", f.name()))?,
                    ),
                }
            }
            _ => {
                let v = prost::encoding::decode_varint(&mut data).map_err(|e| bad(f.name(), e))?;
                match f.r#type() {
                    Type::Bool if v <= 1 => Value::from(v == 1),
                    Type::Bool => return Err(format!("{name}.{}: bool {v}", f.name())),
                    _ => Value::from(v),
                }
            }
        };
        if out.insert(f.name().to_string(), v).is_some() {
            return Err(format!("{name}.{} is set twice", f.name()));
        }
    }
    for f in &m.field {
        if !out.contains_key(f.name()) {
            if !proto3 || f.r#type() == Type::Message {
                return Err(format!("{name} lacks the field {}", f.name()));
            }
            out.insert(f.name().to_string(), Value::from(0));
        }
    }
    Ok(Value::Object(out))
}

/// A writer of one message into a reused buffer: each call writes the next field of the
/// message's [`Msg::fields`], in their order.
pub(super) struct Pb<'a> {
    out: &'a mut Vec<u8>,
    tag: u32,
}

impl<'a> Pb<'a> {
    /// A message in `out` (cleared).
    pub(super) fn new(out: &'a mut Vec<u8>) -> Pb<'a> {
        out.clear();
        Pb { out, tag: 0 }
    }

    /// A message whose first fields are `step` and `t`.
    pub(super) fn stepped(out: &'a mut Vec<u8>, step: u64, t: f64) -> Pb<'a> {
        let mut p = Pb::new(out);
        p.uint64(step);
        p.double(t);
        p
    }

    fn key(&mut self, wire: WireType) {
        self.tag += 1;
        // A field of the first 15 has a key of one byte: written here, not by the varint loop.
        let key = self.tag << 3 | wire as u32;
        if key < 0x80 {
            self.out.push(key as u8);
        } else {
            encode_key(self.tag, wire, self.out);
        }
    }

    pub(super) fn double(&mut self, v: f64) {
        self.key(WireType::SixtyFourBit);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    pub(super) fn doubles(&mut self, vs: &[f64]) {
        for &v in vs {
            self.double(v);
        }
    }

    pub(super) fn uint64(&mut self, v: u64) {
        self.key(WireType::Varint);
        encode_varint(v, self.out);
    }

    pub(super) fn fixed32(&mut self, v: u32) {
        self.key(WireType::ThirtyTwoBit);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    pub(super) fn bool(&mut self, v: bool) {
        self.uint64(v as u64);
    }

    pub(super) fn string(&mut self, s: &str) {
        self.bytes(s.as_bytes());
    }

    fn bytes(&mut self, b: &[u8]) {
        self.key(WireType::LengthDelimited);
        encode_varint(b.len() as u64, self.out);
        self.out.extend_from_slice(b);
    }

    /// A policy hash as its 8 hex digits.
    pub(super) fn hash(&mut self, v: u32) {
        const HEX: &[u8; 16] = b"0123456789abcdef";
        let digits: [u8; 8] = std::array::from_fn(|i| HEX[(v >> (28 - 4 * i)) as usize & 15]);
        self.bytes(&digits);
    }

    /// A time of `ns` nanoseconds (both of its fields written, zero or not).
    pub(super) fn time(&mut self, ns: u64) {
        self.nested(|p| {
            p.uint64(ns / 1_000_000_000);
            p.uint64(ns % 1_000_000_000);
        });
    }

    /// A field that is a message, written by `f`.
    pub(super) fn nested(&mut self, f: impl FnOnce(&mut Pb<'_>)) {
        self.key(WireType::LengthDelimited);
        // One byte for the length, the usual case; more are made room for after.
        let at = self.out.len();
        self.out.push(0);
        f(&mut Pb {
            out: self.out,
            tag: 0,
        });
        let len = self.out.len() - at - 1;
        if len < 0x80 {
            self.out[at] = len as u8;
        } else {
            let mut prefix = Vec::with_capacity(4);
            encode_varint(len as u64, &mut prefix);
            self.out.splice(at..at + 1, prefix);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The schema's file names each message once, in the packages the names say, every
    /// field of each with presence and its place as its tag.
    #[test]
    fn the_schema_holds_every_message_with_numbered_fields_that_have_presence() {
        let set = FileDescriptorSet::decode(&schema_data()[..]).unwrap();
        assert_eq!(set, descriptor_set());
        let mut names = Vec::new();
        for f in &set.file {
            for m in &f.message_type {
                names.push(format!("{}.{}", f.package(), m.name()));
                for (i, field) in m.field.iter().enumerate() {
                    assert_eq!(field.number(), i as i32 + 1, "{}", field.name());
                    assert_eq!(field.label(), Label::Optional);
                }
            }
        }
        for m in MESSAGES {
            assert_eq!(
                names.iter().filter(|n| *n == m.full_name()).count(),
                1,
                "{m:?}"
            );
        }
    }

    /// A nested message longer than 127 bytes gets its longer length prefix.
    #[test]
    fn a_long_nested_message_keeps_its_length() {
        let mut out = Vec::new();
        let mut p = Pb::new(&mut out);
        p.nested(|q| q.string(&"x".repeat(300)));
        p.uint64(5);
        // Tag 1 length-delimited, length 303 in two bytes, tag 1 string of 300 in two bytes.
        assert_eq!(&out[..5], &[0x0a, 0xaf, 0x02, 0x0a, 0xac]);
        assert_eq!(&out[out.len() - 2..], &[0x10, 5]);
    }
}
