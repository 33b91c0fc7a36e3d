//! One string field of any ROS 2 message, read from its CDR bytes with the message's
//! own ros2msg definition (the schema text rosbag2 and the other writers store): the
//! fields before it are skipped by type, so a controller's own message type
//! (`my_cell/msg/PrimitiveDone` with `string name` after a header) can carry the
//! primitive names for `[ingest.source] kind = "string-topic"`.
//!
//! Supported before the field: every primitive type, `string` (bounded or not), nested
//! messages (from the definition's `MSG:` sections, `Header` and `builtin_interfaces`
//! types included when their sections are there), fixed arrays and sequences of any of
//! those. The field itself is a `string`, at a dotted path (`name`, `result.label`).

use std::collections::HashMap;

/// A field's type, without its array part.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Base {
    /// A primitive of this many bytes (also its alignment).
    Primitive(usize),
    String,
    /// A nested message, by its full name.
    Message(String),
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Array {
    None,
    Fixed(usize),
    Sequence,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    base: Base,
    array: Array,
}

/// Reads the string at `path` of messages of one type.
#[derive(Debug, Clone)]
pub struct FieldReader {
    root: String,
    types: HashMap<String, Vec<Field>>,
    path: Vec<String>,
}

fn primitive_size(ty: &str) -> Option<usize> {
    Some(match ty {
        "bool" | "byte" | "char" | "int8" | "uint8" => 1,
        "int16" | "uint16" => 2,
        "int32" | "uint32" | "float32" => 4,
        "int64" | "uint64" | "float64" => 8,
        _ => return None,
    })
}

/// `pkg/Type` and `pkg/msg/Type` as one name; a bare `Type` is of `package`.
fn full_name(ty: &str, package: &str) -> String {
    let parts: Vec<&str> = ty.split('/').collect();
    match parts.as_slice() {
        [t] if *t == "Header" => "std_msgs/msg/Header".into(),
        [t] => format!("{package}/msg/{t}"),
        [p, t] => format!("{p}/msg/{t}"),
        _ => ty.to_owned(),
    }
}

fn package_of(name: &str) -> String {
    name.split('/').next().unwrap_or_default().to_owned()
}

/// The fields of one definition section.
fn parse_fields(text: &str, package: &str) -> Result<Vec<Field>, String> {
    let mut fields = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        let (Some(ty), Some(name)) = (words.next(), words.next()) else {
            return Err(format!("cannot read the definition line `{line}`"));
        };
        if name.contains('=') || words.next().is_some_and(|w| w.starts_with('=')) {
            continue; // a constant
        }
        let (ty, array) = match ty.split_once('[') {
            None => (ty, Array::None),
            Some((t, rest)) => {
                let inner = rest.trim_end_matches(']');
                if inner.is_empty() || inner.starts_with("<=") {
                    (t, Array::Sequence)
                } else {
                    let n = inner
                        .parse()
                        .map_err(|_| format!("cannot read the array size in `{line}`"))?;
                    (t, Array::Fixed(n))
                }
            }
        };
        let ty = ty.split("<=").next().unwrap_or(ty); // string<=10
        let base = if let Some(size) = primitive_size(ty) {
            Base::Primitive(size)
        } else if ty == "string" {
            Base::String
        } else if ty == "wstring" {
            return Err(format!("wstring fields are not supported (`{line}`)"));
        } else {
            Base::Message(full_name(ty, package))
        };
        fields.push(Field {
            name: name.to_owned(),
            base,
            array,
        });
    }
    Ok(fields)
}

impl FieldReader {
    /// The reader of `field` (dotted) for messages of `type_name` defined by `schema`.
    pub fn new(type_name: &str, schema: &str, field: &str) -> Result<Self, String> {
        let root = full_name(type_name, &package_of(type_name));
        let mut types = HashMap::new();
        let mut sections = schema.split(
            "\n================================================================================\n",
        );
        let first = sections.next().unwrap_or("");
        types.insert(root.clone(), parse_fields(first, &package_of(&root))?);
        for section in sections {
            let section = section.trim_start_matches('\n');
            let Some((head, body)) = section.split_once('\n') else {
                continue;
            };
            let Some(name) = head.strip_prefix("MSG: ") else {
                continue;
            };
            let name = full_name(name.trim(), &package_of(name.trim()));
            let fields = parse_fields(body, &package_of(&name))?;
            types.insert(name, fields);
        }
        let reader = Self {
            root,
            types,
            path: field.split('.').map(str::to_owned).collect(),
        };
        reader.check_path()?;
        Ok(reader)
    }

    /// The whole definition of `type_name`, to check payloads with
    /// [`Self::check_lengths`] (no field is read).
    pub fn definition(type_name: &str, schema: &str) -> Result<Self, String> {
        let mut reader = Self::new(type_name, schema, "")?;
        reader.path.clear();
        Ok(reader)
    }

    /// Walks a whole message, checking that every string, sequence and field lies inside
    /// the payload, without allocating anything: a decoder that allocates a stated length
    /// before checking it (the `cdr` crate does) is then never handed a forged one.
    pub fn check_lengths(&self, data: &[u8]) -> Result<(), String> {
        let mut cursor = Cursor::after_header(data)?;
        for field in self.fields(&self.root)? {
            self.skip(&mut cursor, field, 0)?;
        }
        Ok(())
    }

    /// The path must lead through messages to a string.
    fn check_path(&self) -> Result<(), String> {
        if self.path.iter().all(String::is_empty) {
            return Ok(());
        }
        let mut ty = self.root.clone();
        for (i, part) in self.path.iter().enumerate() {
            let fields = self
                .types
                .get(&ty)
                .ok_or_else(|| format!("the schema does not define {ty}"))?;
            let field = fields
                .iter()
                .find(|f| &f.name == part)
                .ok_or_else(|| format!("{ty} has no field `{part}`"))?;
            let last = i + 1 == self.path.len();
            match (&field.base, &field.array, last) {
                (Base::String, Array::None, true) => {}
                (Base::Message(inner), Array::None, false) => ty = inner.clone(),
                _ => {
                    return Err(format!(
                        "field `{}` is not a string (or a message on the way to one)",
                        self.path[..=i].join(".")
                    ));
                }
            }
        }
        Ok(())
    }

    /// The string, from a message's CDR bytes (with its 4-byte encapsulation header).
    pub fn read(&self, data: &[u8]) -> Result<String, String> {
        let mut cursor = Cursor::after_header(data)?;
        let mut ty = self.root.clone();
        for (i, part) in self.path.iter().enumerate() {
            let fields = self.fields(&ty)?;
            for field in fields {
                if &field.name == part {
                    if i + 1 == self.path.len() {
                        return cursor.string();
                    }
                    if let Base::Message(inner) = &field.base {
                        ty = inner.clone();
                    }
                    break;
                }
                self.skip(&mut cursor, field, 0)?;
            }
        }
        Err("the field was not reached".into())
    }

    fn fields(&self, ty: &str) -> Result<&[Field], String> {
        self.types
            .get(ty)
            .map(Vec::as_slice)
            .ok_or_else(|| format!("the schema does not define {ty}"))
    }

    fn skip(&self, c: &mut Cursor<'_>, field: &Field, depth: usize) -> Result<(), String> {
        if depth > 32 {
            return Err("nested messages deeper than 32".into());
        }
        let count = match field.array {
            Array::None => 1,
            Array::Fixed(n) => n,
            Array::Sequence => c.u32()? as usize,
        };
        // A count no payload could hold is an error before any loop over it.
        if count > c.body.len().saturating_sub(c.at) && !matches!(field.base, Base::Message(_)) {
            return Err("a sequence is longer than the payload".into());
        }
        match &field.base {
            Base::Primitive(size) => {
                if count > 0 {
                    c.align(*size);
                    c.advance(size.checked_mul(count).ok_or("a sequence too long")?)?;
                }
            }
            Base::String => {
                for _ in 0..count {
                    let len = c.u32()? as usize;
                    c.advance(len)?;
                }
            }
            Base::Message(inner) => {
                let fields = self.fields(inner)?;
                for _ in 0..count {
                    for f in fields {
                        self.skip(c, f, depth + 1)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// CDR reading position: alignment is relative to the body after the header.
struct Cursor<'a> {
    body: &'a [u8],
    at: usize,
    little: bool,
}

impl<'a> Cursor<'a> {
    /// The body of a CDR payload, after its encapsulation header (which gives the byte
    /// order).
    fn after_header(data: &'a [u8]) -> Result<Self, String> {
        let little = match data.get(..2) {
            Some([0, 1]) => true,
            Some([0, 0]) => false,
            _ => return Err("not a CDR payload (no encapsulation header)".into()),
        };
        Ok(Self {
            body: data.get(4..).unwrap_or_default(),
            at: 0,
            little,
        })
    }

    fn align(&mut self, n: usize) {
        self.at = self.at.div_ceil(n) * n;
    }

    fn advance(&mut self, n: usize) -> Result<(), String> {
        self.at = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.body.len())
            .ok_or("the payload ends inside the message")?;
        Ok(())
    }

    fn u32(&mut self) -> Result<u32, String> {
        self.align(4);
        let start = self.at;
        self.advance(4)?;
        let b: [u8; 4] = self.body[start..start + 4]
            .try_into()
            .map_err(|_| "the payload ends inside the message")?;
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn string(&mut self) -> Result<String, String> {
        let len = self.u32()? as usize;
        let start = self.at;
        self.advance(len)?;
        let bytes = &self.body[start..start + len];
        let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(bytes.to_vec()).map_err(|_| "the string is not UTF-8".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEFINITION: &str = "std_msgs/Header header\nfloat64[3] force # N\nuint8[] blob\nint32 ID=7\nstring note\nResult result\n================================================================================\nMSG: my_cell/Result\nbool ok\nstring label\n================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec";

    /// CDR of the message above, as a ROS 2 writer lays it out.
    fn payload() -> Vec<u8> {
        let mut b = vec![0, 1, 0, 0];
        let mut body: Vec<u8> = Vec::new();
        let align = |body: &mut Vec<u8>, n: usize| {
            while !body.len().is_multiple_of(n) {
                body.push(0);
            }
        };
        let string = |body: &mut Vec<u8>, s: &str| {
            while !body.len().is_multiple_of(4) {
                body.push(0);
            }
            body.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
            body.extend_from_slice(s.as_bytes());
            body.push(0);
        };
        body.extend_from_slice(&5i32.to_le_bytes()); // sec
        body.extend_from_slice(&6u32.to_le_bytes()); // nanosec
        string(&mut body, "tool0");
        align(&mut body, 8);
        for f in [1.0f64, 2.0, 3.0] {
            body.extend_from_slice(&f.to_le_bytes());
        }
        align(&mut body, 4);
        body.extend_from_slice(&3u32.to_le_bytes());
        body.extend_from_slice(&[9, 9, 9]);
        string(&mut body, "approach_bolt");
        body.push(1); // ok
        string(&mut body, "done");
        b.extend(body);
        b
    }

    #[test]
    fn a_string_after_headers_arrays_and_sequences_is_read() {
        let r = FieldReader::new("my_cell/msg/Step", DEFINITION, "note").unwrap();
        assert_eq!(r.read(&payload()).unwrap(), "approach_bolt");
        let r = FieldReader::new("my_cell/Step", DEFINITION, "result.label").unwrap();
        assert_eq!(r.read(&payload()).unwrap(), "done");
        let r = FieldReader::new("my_cell/msg/Step", DEFINITION, "header.frame_id").unwrap();
        assert_eq!(r.read(&payload()).unwrap(), "tool0");
        let string = FieldReader::new("std_msgs/msg/String", "string data", "data").unwrap();
        assert_eq!(
            string
                .read(&[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0])
                .unwrap(),
            "hi"
        );
    }

    #[test]
    fn a_path_that_leads_nowhere_or_a_short_payload_is_named() {
        let err = FieldReader::new("my_cell/msg/Step", DEFINITION, "missing").unwrap_err();
        assert!(err.contains("no field `missing`"), "{err}");
        let err = FieldReader::new("my_cell/msg/Step", DEFINITION, "force").unwrap_err();
        assert!(err.contains("not a string"), "{err}");
        let r = FieldReader::new("my_cell/msg/Step", DEFINITION, "result.label").unwrap();
        let mut short = payload();
        short.truncate(40);
        assert!(r.read(&short).unwrap_err().contains("ends inside"));
        assert!(r.read(b"xx").unwrap_err().contains("not a CDR payload"));
    }
}
