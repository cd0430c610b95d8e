//! The `.npy` header: a Python dict literal such as
//! `{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }` padded with spaces and a
//! newline. Parsed as a literal (strings, True / False / None, integers, tuples, lists, dicts),
//! so key order, quoting, spacing and trailing commas are all as numpy may write them, and
//! anything else (a missing, repeated or unknown key, a structured or complex dtype) is a
//! one-line error.

/// Why a header was refused (the message `npy::Error::Header` carries).
#[derive(Debug)]
pub(super) struct Malformed(pub String);

impl From<&str> for Malformed {
    fn from(s: &str) -> Self {
        Malformed(s.to_string())
    }
}

impl From<String> for Malformed {
    fn from(s: String) -> Self {
        Malformed(s)
    }
}

/// Nesting depth accepted in a header value (numpy's own headers use 2: a tuple in the dict).
const MAX_DEPTH: usize = 16;

/// Element kinds las-vk reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Kind {
    Float,
    Signed,
    Unsigned,
    Bool,
}

/// A simple dtype: byte order, kind and width.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Dtype {
    pub descr: String,
    pub kind: Kind,
    pub width: usize,
    pub little_endian: bool,
}

/// The three entries of a header.
#[derive(Debug, PartialEq)]
pub(super) struct Header {
    pub dtype: Dtype,
    pub fortran_order: bool,
    pub shape: Vec<usize>,
}

/// A Python literal.
#[derive(Debug, PartialEq)]
enum Literal {
    Str(String),
    Bool(bool),
    None,
    Int(u128),
    /// Tuples and lists.
    Seq(Vec<Literal>),
    Dict(Vec<(Literal, Literal)>),
}

/// Parses the header text (everything between the length field and the data).
pub(super) fn parse(text: &str) -> Result<Header, Malformed> {
    let mut p = Parser { s: text.as_bytes(), at: 0 };
    let Literal::Dict(entries) = p.value(0)? else { return Err("header is not a dict".into()) };
    p.skip_space();
    if p.at != p.s.len() {
        return Err(format!("unexpected text after the header dict at byte {}", p.at).into());
    }
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    for (key, value) in entries {
        let Literal::Str(key) = key else { return Err("header key is not a string".into()) };
        let slot = match key.as_str() {
            "descr" => &mut descr,
            "fortran_order" => &mut fortran,
            "shape" => &mut shape,
            other => return Err(format!("unknown header key '{other}'").into()),
        };
        if slot.replace(value).is_some() {
            return Err(format!("header key '{key}' appears twice").into());
        }
    }
    let dtype = match descr.ok_or("header has no 'descr'")? {
        Literal::Str(d) => dtype(&d)?,
        _ => return Err("unsupported dtype: structured arrays are not read (save one plain array)".into()),
    };
    let fortran_order = match fortran.ok_or("header has no 'fortran_order'")? {
        Literal::Bool(b) => b,
        other => return Err(format!("'fortran_order' is {other:?}, not True or False").into()),
    };
    let shape = match shape.ok_or("header has no 'shape'")? {
        Literal::Seq(dims) => dims
            .into_iter()
            .map(|d| match d {
                Literal::Int(v) => {
                    usize::try_from(v).map_err(|_| Malformed(format!("shape dimension {v} is too large")))
                }
                other => Err(Malformed(format!("shape dimension {other:?} is not a non-negative integer"))),
            })
            .collect::<Result<Vec<_>, _>>()?,
        other => return Err(format!("'shape' is {other:?}, not a tuple").into()),
    };
    Ok(Header { dtype, fortran_order, shape })
}

/// `<f4`, `>i8`, `|u1`, `|b1`, ...
fn dtype(descr: &str) -> Result<Dtype, Malformed> {
    let unsupported = || format!("unsupported dtype {descr} (float, int, uint or bool arrays are read)");
    let mut chars = descr.chars();
    let little_endian = match chars.next() {
        Some('<' | '|') => true,
        Some('>') => false,
        _ => return Err(unsupported().into()),
    };
    let rest = chars.as_str();
    let (kind, width) = match rest {
        "f2" => (Kind::Float, 2),
        "f4" => (Kind::Float, 4),
        "f8" => (Kind::Float, 8),
        "i1" | "i2" | "i4" | "i8" => (Kind::Signed, rest[1..].parse().unwrap()),
        "u1" | "u2" | "u4" | "u8" => (Kind::Unsigned, rest[1..].parse().unwrap()),
        "b1" => (Kind::Bool, 1),
        _ => return Err(unsupported().into()),
    };
    if descr.starts_with('|') && width != 1 {
        return Err(unsupported().into());
    }
    Ok(Dtype { descr: descr.to_string(), kind, width, little_endian })
}

struct Parser<'a> {
    s: &'a [u8],
    at: usize,
}

impl Parser<'_> {
    fn skip_space(&mut self) {
        while self.at < self.s.len() && self.s[self.at].is_ascii_whitespace() {
            self.at += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_space();
        self.s.get(self.at).copied()
    }

    fn error(&self, what: &str) -> Malformed {
        Malformed(format!("bad header: {what} at byte {}", self.at))
    }

    fn value(&mut self, depth: usize) -> Result<Literal, Malformed> {
        if depth > MAX_DEPTH {
            return Err(self.error("nesting too deep"));
        }
        match self.peek().ok_or_else(|| self.error("unexpected end"))? {
            b'{' => {
                self.at += 1;
                let mut entries = Vec::new();
                while self.peek() != Some(b'}') {
                    let key = self.value(depth + 1)?;
                    if self.peek() != Some(b':') {
                        return Err(self.error("expected ':'"));
                    }
                    self.at += 1;
                    entries.push((key, self.value(depth + 1)?));
                    if !self.comma_or(b'}')? {
                        break;
                    }
                }
                self.at += 1;
                Ok(Literal::Dict(entries))
            }
            open @ (b'(' | b'[') => {
                let close = if open == b'(' { b')' } else { b']' };
                self.at += 1;
                let mut items = Vec::new();
                while self.peek() != Some(close) {
                    items.push(self.value(depth + 1)?);
                    if !self.comma_or(close)? {
                        break;
                    }
                }
                self.at += 1;
                Ok(Literal::Seq(items))
            }
            quote @ (b'\'' | b'"') => {
                self.at += 1;
                let start = self.at;
                while self.at < self.s.len() && self.s[self.at] != quote {
                    if self.s[self.at] == b'\\' {
                        return Err(self.error("escapes in header strings are not supported"));
                    }
                    self.at += 1;
                }
                if self.at == self.s.len() {
                    return Err(self.error("unterminated string"));
                }
                let text = String::from_utf8_lossy(&self.s[start..self.at]).into_owned();
                self.at += 1;
                Ok(Literal::Str(text))
            }
            b'0'..=b'9' => {
                let start = self.at;
                while self.at < self.s.len() && self.s[self.at].is_ascii_digit() {
                    self.at += 1;
                }
                let digits = std::str::from_utf8(&self.s[start..self.at]).unwrap();
                // Python 2 wrote long integers with an `L` suffix.
                if self.s.get(self.at) == Some(&b'L') {
                    self.at += 1;
                }
                digits.parse().map(Literal::Int).map_err(|_| self.error("integer too large"))
            }
            _ => {
                for (word, literal) in
                    [("True", Literal::Bool(true)), ("False", Literal::Bool(false)), ("None", Literal::None)]
                {
                    if self.s[self.at..].starts_with(word.as_bytes()) {
                        self.at += word.len();
                        return Ok(literal);
                    }
                }
                let c = self.s[self.at] as char;
                Err(self.error(&format!("unexpected character {c:?}")))
            }
        }
    }

    /// After an item: true on a comma (another item may follow), false when `close` is next.
    fn comma_or(&mut self, close: u8) -> Result<bool, Malformed> {
        match self.peek() {
            Some(b',') => {
                self.at += 1;
                Ok(true)
            }
            Some(c) if c == close => Ok(false),
            _ => Err(self.error(&format!("expected ',' or '{}'", close as char))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numpy_headers_and_variants() {
        let h = parse("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }          \n").unwrap();
        assert_eq!((h.dtype.kind, h.dtype.width, h.fortran_order, h.shape), (Kind::Float, 4, false, vec![2, 3]));
        let h = parse(r#"{"shape": (5,), "fortran_order": True, "descr": ">i8"}"#).unwrap();
        assert_eq!((h.dtype.little_endian, h.fortran_order, h.shape), (false, true, vec![5]));
        assert_eq!(parse("{'descr': '|u1', 'fortran_order': False, 'shape': ()}").unwrap().shape, Vec::<usize>::new());
        assert_eq!(parse("{'descr': '<i2', 'fortran_order': False, 'shape': (3L, 4L)}").unwrap().shape, vec![3, 4]);
    }

    #[test]
    fn malformed_headers_are_named() {
        for (text, want) in [
            ("{'descr': '<f4', 'shape': (2,)}", "no 'fortran_order'"),
            ("{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (2,)}", "twice"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), 'x': 1}", "unknown header key 'x'"),
            ("{'descr': '<c8', 'fortran_order': False, 'shape': (2,)}", "unsupported dtype <c8"),
            ("{'descr': '|f4', 'fortran_order': False, 'shape': (2,)}", "unsupported dtype |f4"),
            ("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (2,)}", "structured"),
            ("{'descr': '<f4', 'fortran_order': 0, 'shape': (2,)}", "not True or False"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2, -1)}", "unexpected character"),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999999999999999999999,)}",
                "too large",
            ),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2,)} x", "after the header dict"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (2,)", "expected ','"),
            ("{'descr: '<f4'}", "expected ':'"),
            ("[1, 2]", "not a dict"),
            (&format!("{}{}", "(".repeat(40), ")".repeat(40)), "nesting too deep"),
        ] {
            let e = parse(text).unwrap_err().0;
            assert!(e.contains(want), "{text}: {e}");
        }
    }
}
