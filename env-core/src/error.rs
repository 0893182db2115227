//! Validation errors shared by every configurable part of the simulator, and the JSON reader that
//! reports a malformed document by the dotted path of the offending field.

use std::fmt;

use serde::de::DeserializeOwned;

/// What a [`ConfigError`] reports; it selects the wording of the message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ErrorKind {
    /// A value of the right type outside its allowed range or set:
    /// ``invalid `dt_s` = -1: allowed finite, in (0, 0.1] s``.
    #[default]
    Range,
    /// A value of the wrong JSON type or shape:
    /// ``scenario.friction_scale[0]: expected a number, got "abc"``.
    Type,
    /// A field the document may not have:
    /// ``unknown field `scenario.bogus`: allowed one of: name, nominal, ...``.
    UnknownField,
    /// A required field that is absent: ``missing field `dt_s` (required: it has no default)``.
    MissingField,
    /// Text that is not a JSON document (or a duplicate key):
    /// ``config: invalid JSON: key must be a string at line 1 column 2``.
    Malformed,
}

/// A configuration value outside its allowed range, or a document of the wrong shape.
///
/// Every constructor that takes user input validates it and returns this error, naming the
/// offending field with its full path (e.g. `scenario.inertia_scale.max`), the value it got and
/// what is allowed, so that a Python user sees a precise `ValueError`. Numbers in `value` and
/// `allowed` are printed short: a float whose decimal form would take more than
/// [`LONG_NUMBER_CHARS`] characters (`1e300` prints 301 digits) is written in exponent form.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `trajectory.amplitude_rad[1]`.
    pub field: String,
    /// The rejected value, formatted for humans (empty for a missing field).
    pub value: String,
    /// The allowed range, set or type, e.g. `(0, 0.1] s` or `one of: nominal, uncertain`.
    pub allowed: String,
    /// What went wrong; it selects the wording of the message.
    pub kind: ErrorKind,
}

impl ConfigError {
    /// Builds an error for `field` with its offending `value` and the `allowed` range.
    pub fn new(field: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> Self {
        Self::of_kind(ErrorKind::Range, field.into(), value.to_string(), allowed.into())
    }

    /// A value of the wrong type at `field`: `got` (e.g. `"abc"`) where `expected` (e.g.
    /// `a number`) was allowed.
    pub fn wrong_type(field: impl Into<String>, got: impl fmt::Display, expected: impl Into<String>) -> Self {
        Self::of_kind(ErrorKind::Type, field.into(), got.to_string(), expected.into())
    }

    /// The document has `field`, which is not one of `allowed` (e.g. `one of: a, b`).
    pub fn unknown_field(field: impl Into<String>, allowed: impl Into<String>) -> Self {
        Self::of_kind(ErrorKind::UnknownField, field.into(), String::new(), allowed.into())
    }

    /// The document lacks the required `field`.
    pub fn missing_field(field: impl Into<String>) -> Self {
        Self::of_kind(
            ErrorKind::MissingField,
            field.into(),
            String::new(),
            "required: it has no default".into(),
        )
    }

    /// Text at `field` (the document's name at its top level) that cannot be read, described by
    /// `problem` (e.g. `invalid JSON: EOF while parsing an object at line 1 column 1`).
    pub fn malformed(field: impl Into<String>, problem: impl fmt::Display) -> Self {
        Self::of_kind(ErrorKind::Malformed, field.into(), problem.to_string(), "a JSON document".into())
    }

    fn of_kind(kind: ErrorKind, field: String, value: String, allowed: String) -> Self {
        Self { field, value: shorten_numbers(&value), allowed: shorten_numbers(&allowed), kind }
    }

    /// Prefixes the field path, used when a nested validator reports to its parent.
    pub fn within(mut self, parent: &str) -> Self {
        self.field =
            if self.field.is_empty() { parent.to_string() } else { format!("{parent}.{}", self.field) };
        self
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Self { field, value, allowed, kind } = self;
        match kind {
            ErrorKind::Range => write!(f, "invalid `{field}` = {value}: allowed {allowed}"),
            ErrorKind::Type => write!(f, "{field}: expected {allowed}, got {value}"),
            ErrorKind::UnknownField => write!(f, "unknown field `{field}`: allowed {allowed}"),
            ErrorKind::MissingField => write!(f, "missing field `{field}` ({allowed})"),
            ErrorKind::Malformed => write!(f, "{field}: {value}"),
        }
    }
}

impl std::error::Error for ConfigError {}

/// Checks that `value` is finite and inside `[lo, hi]`.
pub fn check_range(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        let (lo, hi) = (bound(lo), bound(hi));
        Err(ConfigError::new(field, value, format!("finite, in [{lo}, {hi}] {unit}").trim_end().to_string()))
    }
}

/// Checks that `value` is finite and strictly positive and at most `hi`.
pub fn check_positive(field: &str, value: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 && value <= hi {
        Ok(())
    } else {
        let hi = bound(hi);
        Err(ConfigError::new(field, value, format!("finite, in (0, {hi}] {unit}").trim_end().to_string()))
    }
}

/// A range bound as people write it: `0.1`, `1000`, and `1e-6` rather than `0.000001`.
pub fn bound(x: f64) -> String {
    if x != 0.0 && x.abs() < 1e-4 {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// Longest plain decimal number (sign, digits, point) an error message keeps as it is. 21
/// characters hold every `u64` and `i64` exactly, so only floats are ever rewritten.
pub const LONG_NUMBER_CHARS: usize = 21;

/// `text` with every plain decimal number longer than [`LONG_NUMBER_CHARS`] rewritten in the
/// shortest exponent form that reads back as the same `f64` (Rust prints `1e300` as 301 digits
/// and `1e-300` as 302 characters; here they stay `1e300` and `1e-300`). Text inside double
/// quotes (an echoed user string) is left alone.
pub fn shorten_numbers(text: &str) -> String {
    let bytes = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let (mut i, mut copied, mut quoted) = (0, 0, false);
    while i < bytes.len() {
        let b = bytes[i];
        if quoted {
            if b == b'\\' {
                i += 1;
            } else if b == b'"' {
                quoted = false;
            }
            i += 1;
            continue;
        }
        if b == b'"' {
            quoted = true;
            i += 1;
            continue;
        }
        let starts_number =
            b.is_ascii_digit() || (b == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
        let after_word =
            i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || matches!(bytes[i - 1], b'_' | b'.'));
        if !starts_number || after_word {
            i += 1;
            continue;
        }
        let start = i;
        i += 1;
        while i < bytes.len() && bytes[i].is_ascii_digit() {
            i += 1;
        }
        if i + 1 < bytes.len() && bytes[i] == b'.' && bytes[i + 1].is_ascii_digit() {
            i += 1;
            while i < bytes.len() && bytes[i].is_ascii_digit() {
                i += 1;
            }
        }
        let token = &text[start..i];
        if token.len() > LONG_NUMBER_CHARS {
            if let Ok(v) = token.parse::<f64>() {
                out.push_str(&text[copied..start]);
                out.push_str(&format!("{v:e}"));
                copied = i;
            }
        }
    }
    out.push_str(&text[copied..]);
    out
}

/// Deserializes a `T` from the JSON text `json`; every error names the field by its dotted path
/// (`scenario.friction_scale[0]`, via `serde_path_to_error`) and says what was expected and what
/// the document holds, without serde's line and column (kept for text that is not JSON).
///
/// `root` names the document in errors at its top level (e.g. `config`). `integer_range(path)`
/// gives the allowed range of an integer field as its validator states it (e.g. `an integer in
/// [1, 1000]`), used instead of the bare Rust type's range when the JSON holds a negative, huge
/// or fractional number there; `None` falls back to the type's range.
pub fn from_json_with_paths<T: DeserializeOwned>(
    json: &str,
    root: &str,
    integer_range: &dyn Fn(&str) -> Option<String>,
) -> Result<T, ConfigError> {
    let mut de = serde_json::Deserializer::from_str(json);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = dotted(e.path());
        let mut error = describe(json, &path, root, e.inner(), integer_range);
        if error.kind == ErrorKind::Type && !path.is_empty() {
            if let Some(inner) = locate(json, &path, &error.value) {
                error.field = inner;
            }
        }
        error
    })?;
    de.end().map_err(|e| describe(json, "", root, &e, integer_range))?;
    Ok(value)
}

/// The path in the crate's notation: `a.b[2].c`; empty at the top level.
fn dotted(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for segment in path {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            // A key that could not be read: the error belongs to the enclosing object.
            Segment::Unknown => {}
        }
    }
    out
}

/// The value at `path` of the JSON document `json`, written as [`human_value`] writes serde's
/// description of it (`3`, `"x"`, `an array of 2 elements`); `None` if `json` is not JSON.
fn value_at(json: &str, path: &str) -> Option<String> {
    use serde_json::Value;
    let doc: Value = serde_json::from_str(json).ok()?;
    Some(match doc.pointer(&pointer(path))? {
        Value::Array(a) => array_of(a.len()),
        Value::Object(_) => "an object".into(),
        leaf => leaf.to_string(),
    })
}

/// The JSON pointer (`/a/b/2`) of a dotted path (`a.b[2]`).
fn pointer(path: &str) -> String {
    let mut out = String::new();
    for part in path.split('.') {
        let (key, indices) = part.split_once('[').map_or((part, ""), |(k, rest)| (k, rest));
        if !key.is_empty() {
            out.push('/');
            out.push_str(&key.replace('~', "~0").replace('/', "~1"));
        }
        for index in indices.split('[').filter(|i| !i.is_empty()) {
            out.push('/');
            out.push_str(index.trim_end_matches(']'));
        }
    }
    out
}

/// Where inside the object at `path` the value `got` (as [`human_value`] writes it) is, when
/// that object is unique in holding it: serde reads a `kind`-tagged object (such as
/// `trajectory`) into a buffer first, so `serde_path_to_error` stops at the object and a type
/// error inside it would otherwise name only the object.
fn locate(json: &str, path: &str, got: &str) -> Option<String> {
    let doc: serde_json::Value = serde_json::from_str(json).ok()?;
    let object = doc.pointer(&pointer(path)).filter(|v| v.is_object())?;
    let mut found = Vec::new();
    find(object, got, path.to_string(), &mut found);
    match found.as_slice() {
        [only] if only != path => Some(only.clone()),
        _ => None,
    }
}

/// Collects (up to two) paths under `here` whose value reads `got`.
fn find(value: &serde_json::Value, got: &str, here: String, found: &mut Vec<String>) {
    use serde_json::Value;
    if found.len() > 1 {
        return;
    }
    let matches = match value {
        Value::Null => got == "null",
        Value::Bool(b) => got == b.to_string(),
        Value::Number(n) => got.parse::<f64>().ok() == n.as_f64(),
        Value::String(s) => got == format!("{s:?}"),
        Value::Array(a) => got == "an array" || got == array_of(a.len()),
        Value::Object(_) => got == "an object",
    };
    if matches {
        found.push(here.clone());
    }
    match value {
        Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                find(item, got, format!("{here}[{i}]"), found);
            }
        }
        Value::Object(fields) => {
            for (key, item) in fields {
                find(item, got, join(&here, key), found);
            }
        }
        _ => {}
    }
}

/// `an array of N elements`, singular for one.
fn array_of(len: usize) -> String {
    if len == 1 {
        "an array of 1 element".into()
    } else {
        format!("an array of {len} elements")
    }
}

/// `path.child` (or `child` at the top level).
fn join(path: &str, child: &str) -> String {
    if path.is_empty() {
        child.to_string()
    } else {
        format!("{path}.{child}")
    }
}

/// Turns serde_json's message for the value at `path` of the document `json` into a
/// [`ConfigError`].
fn describe(
    json: &str,
    path: &str,
    root: &str,
    e: &serde_json::Error,
    integer_range: &dyn Fn(&str) -> Option<String>,
) -> ConfigError {
    let field = if path.is_empty() { root.to_string() } else { path.to_string() };
    let full = e.to_string();
    let position = format!(" at line {} column {}", e.line(), e.column());
    let message = full.strip_suffix(&position).unwrap_or(&full);
    match e.classify() {
        serde_json::error::Category::Data => {}
        _ if message == "number out of range" => {
            return ConfigError::wrong_type(
                field,
                format!("a number out of range{position}"),
                format!("a finite number, |x| <= {:e}", f64::MAX),
            );
        }
        _ => {
            // serde_json reports a number or array where an enum's name belongs as a syntax error
            // ("expected value"); in a document that is valid JSON it is a wrong type.
            if message == "expected value" && !path.is_empty() {
                if let Some(got) = value_at(json, path) {
                    return ConfigError::wrong_type(field, got, "a string (one of the allowed names)");
                }
            }
            return ConfigError::malformed(field, format!("invalid JSON: {full}"));
        }
    }
    let integer = || integer_range(path);
    if let Some(rest) = message.strip_prefix("invalid type: ") {
        if let Some((got, expected)) = rest.rsplit_once(", expected ") {
            let expected =
                integer().filter(|_| is_integer_type(expected)).unwrap_or_else(|| human_type(expected));
            return ConfigError::wrong_type(field, human_value(got), expected);
        }
    }
    if let Some(rest) = message.strip_prefix("invalid value: ") {
        if let Some((got, expected)) = rest.rsplit_once(", expected ") {
            if let (Some(n), true) =
                (got.strip_prefix("integer `").and_then(|g| g.strip_suffix('`')), is_integer_type(expected))
            {
                return ConfigError::new(field, n, integer().unwrap_or_else(|| human_type(expected)));
            }
            return ConfigError::wrong_type(field, human_value(got), human_type(expected));
        }
    }
    if let Some(rest) = message.strip_prefix("invalid length ") {
        if let Some((len, expected)) = rest.split_once(", expected ") {
            let got = len.parse().map_or_else(|_| format!("an array of {len} elements"), array_of);
            return ConfigError::wrong_type(field, got, human_type(expected));
        }
    }
    if let Some((name, allowed)) = quoted_name(message, "unknown field `") {
        let field = if path.rsplit('.').next() == Some(name) { path.to_string() } else { join(path, name) };
        return ConfigError::unknown_field(field, allowed_names(allowed, "fields"));
    }
    if let Some((name, allowed)) = quoted_name(message, "unknown variant `") {
        return ConfigError::new(field, format!("{name:?}"), allowed_names(allowed, "variants"));
    }
    if let Some((name, _)) = quoted_name(message, "missing field `") {
        return ConfigError::missing_field(join(path, name));
    }
    if let Some((name, _)) = quoted_name(message, "duplicate field `") {
        return ConfigError::malformed(join(path, name), "the field is given twice");
    }
    ConfigError::malformed(field, message)
}

/// For a message `{prefix}{name}`{rest}`, the name and the rest.
fn quoted_name<'a>(message: &'a str, prefix: &str) -> Option<(&'a str, &'a str)> {
    message.strip_prefix(prefix)?.split_once('`')
}

/// serde's list of allowed names (``, expected one of `a`, `b` `` / ``, expected `a` `` / `, there
/// are no fields`) as `one of: a, b`.
fn allowed_names(rest: &str, what: &str) -> String {
    let names: Vec<&str> = rest.split('`').skip(1).step_by(2).collect();
    if names.is_empty() {
        format!("none (there are no {what})")
    } else {
        format!("one of: {}", names.join(", "))
    }
}

/// serde's name of an integer type (`u32`, `i64`, ...).
fn is_integer_type(expected: &str) -> bool {
    matches!(expected, "u8" | "u16" | "u32" | "u64" | "usize" | "i8" | "i16" | "i32" | "i64" | "isize")
}

/// serde's `Expected` description of a Rust type in JSON terms.
fn human_type(expected: &str) -> String {
    let range = |lo: i128, hi: i128| format!("an integer in [{lo}, {hi}]");
    match expected {
        "f64" | "f32" => "a number".into(),
        "u8" => range(0, u8::MAX.into()),
        "u16" => range(0, u16::MAX.into()),
        "u32" => range(0, u32::MAX.into()),
        "u64" | "usize" => range(0, u64::MAX.into()),
        "i8" => range(i8::MIN.into(), i8::MAX.into()),
        "i16" => range(i16::MIN.into(), i16::MAX.into()),
        "i32" => range(i32::MIN.into(), i32::MAX.into()),
        "i64" | "isize" => range(i64::MIN.into(), i64::MAX.into()),
        "a boolean" => "true or false".into(),
        "a sequence" => "an array".into(),
        "tuple struct Interval" => "an interval [min, max] of two numbers".into(),
        "variant identifier" | "field identifier" => "a string".into(),
        other => {
            if let Some(n) = other.strip_prefix("an array of length ") {
                format!("an array of {n} elements")
            } else if other.starts_with("tuple struct Interval") {
                "an interval [min, max] of two numbers".into()
            } else if let Some(n) =
                other.strip_prefix("tuple struct ").and_then(|r| r.split_once(" with ")).map(|(_, n)| n)
            {
                format!("an array of {n}")
            } else if other.starts_with("struct ") || other.starts_with("internally tagged enum ") {
                "an object".into()
            } else {
                other.into()
            }
        }
    }
}

/// serde's `Unexpected` description of a JSON value as the value itself where it has one.
fn human_value(got: &str) -> String {
    let inner = |prefix: &str| got.strip_prefix(prefix).and_then(|r| r.strip_suffix('`')).map(str::to_string);
    if let Some(s) = got.strip_prefix("string ") {
        return s.to_string();
    }
    if let Some(v) = inner("floating point `") {
        // serde writes large floats as `1e+300`; keep the crate's `1e300` style.
        return match v.parse::<f64>() {
            Ok(x) if v.contains(['e', 'E']) => format!("{x:e}"),
            _ => v,
        };
    }
    for prefix in ["integer `", "boolean `"] {
        if let Some(v) = inner(prefix) {
            return v;
        }
    }
    match got {
        "null" | "unit value" => "null".into(),
        "map" => "an object".into(),
        "sequence" => "an array".into(),
        other => other.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_numbers_are_written_in_exponent_form() {
        let long = format!("{}", 1e300);
        assert_eq!(long.len(), 301);
        assert_eq!(shorten_numbers(&long), "1e300");
        assert_eq!(shorten_numbers(&format!("[{}, {}]", -1e-300, 2.0)), "[-1e-300, 2]");
        assert_eq!(shorten_numbers(&format!("{}", f64::MAX)), "1.7976931348623157e308");
        // Every u64 and i64 stays exact; short numbers, words and quoted strings stay as they are.
        for keep in [
            "18446744073709551615",
            "-9223372036854775808",
            "0.001",
            "x10000000000000000000000",
            "\"1000000000000000000000000\"",
        ] {
            assert_eq!(shorten_numbers(keep), keep);
        }
        let e = check_range("a", 1e300, 0.0, 1.0, "m").unwrap_err();
        assert_eq!(e.to_string(), "invalid `a` = 1e300: allowed finite, in [0, 1] m");
    }

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Doc {
        x: f64,
        n: u32,
        pair: [f64; 2],
        list: Vec<Inner>,
    }

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        flag: bool,
    }

    fn parse(json: &str) -> ConfigError {
        let range = |p: &str| (p == "n").then(|| "an integer in [1, 10]".to_string());
        from_json_with_paths::<Doc>(json, "doc", &range).unwrap_err()
    }

    #[test]
    fn json_errors_name_the_dotted_path() {
        let cases = [
            (r#"{"x": "abc"}"#, r#"x: expected a number, got "abc""#),
            (r#"{"x": 1, "n": 2.5}"#, "n: expected an integer in [1, 10], got 2.5"),
            (r#"{"x": 1, "n": -3}"#, "invalid `n` = -3: allowed an integer in [1, 10]"),
            (r#"{"x": 1, "n": 99999999999}"#, "invalid `n` = 99999999999: allowed an integer in [1, 10]"),
            (r#"{"x": 1, "n": 1e300}"#, "n: expected an integer in [1, 10], got 1e300"),
            (r#"{"x": 1, "n": 1, "pair": [1]}"#, "pair: expected an array of 2 elements, got an array of 1 element"),
            (r#"{"x": 1, "n": 1, "pair": [1, null]}"#, "pair[1]: expected a number, got null"),
            (r#"{"x": 1, "n": 1, "pair": [1, 2], "list": [{"flag": true}, {"flag": 3}]}"#, "list[1].flag: expected true or false, got 3"),
            (r#"{"x": 1, "n": 1, "pair": [1, 2], "list": [{"flog": true}]}"#, "unknown field `list[0].flog`: allowed one of: flag"),
            (r#"{"x": 1, "bogus": 1}"#, "unknown field `bogus`: allowed one of: x, n, pair, list"),
            (r#"{"x": 1, "n": 1, "pair": [1, 2]}"#, "missing field `list` (required: it has no default)"),
            (r#"{"x": 1e999}"#, "x: expected a finite number, |x| <= 1.7976931348623157e308, got a number out of range at line 1 column 11"),
            (r#"[1]"#, "doc: expected an object, got an array of 1 element"),
            (r#"{"x": {}}"#, "x: expected a number, got an object"),
            ("{not json", "doc: invalid JSON: key must be a string at line 1 column 2"),
            (r#"{"x": 1, "n": 1, "pair": [1, 2], "list": []} x"#, "doc: invalid JSON: trailing characters at line 1 column 46"),
        ];
        for (json, message) in cases {
            assert_eq!(parse(json).to_string(), message, "{json}");
        }
    }
}
