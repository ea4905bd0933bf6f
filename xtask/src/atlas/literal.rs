//! A RON literal (`TrunkTop`, `true`, `Flat(heel: 0.05, toe: 0.15)`,
//! `Some(0.1)`, `[1, 2]`) in the JSON form serde gives the scenario's types,
//! for the non-numeric overrides of `walk --set` and the categorical atlas
//! axes (`values: Ron([...])`). Serde's JSON form of an externally tagged
//! enum is `"Variant"` for a unit variant and `{"Variant": …}` otherwise; a
//! RON struct `Name(a: 1)` is `{"a": 1}`. Which of the two `Name(…)` is,
//! is read from the value it replaces (a struct has lower-case keys). The
//! result is checked by deserializing the whole scenario, which names a
//! wrong variant or field.

use serde_json::{Map, Value};

/// `text` as JSON, shaped like `old` where RON is ambiguous.
pub fn to_json(text: &str, old: &Value) -> Result<Value, String> {
    let mut p = Parser {
        s: text.as_bytes(),
        i: 0,
    };
    let v = p.value(Some(old))?;
    p.ws();
    if p.i < p.s.len() {
        return Err(p.err("unexpected text after the value"));
    }
    Ok(v)
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

/// Whether `old` is a struct's JSON form (not an enum's `{"Variant": …}`).
fn is_struct(old: Option<&Value>) -> bool {
    matches!(old, Some(Value::Object(m))
        if m.keys().all(|k| k.starts_with(|c: char| c.is_ascii_lowercase() || c == '_')))
}

impl Parser<'_> {
    fn err(&self, what: &str) -> String {
        let text = String::from_utf8_lossy(self.s);
        format!("RON literal `{text}`: {what} (at character {})", self.i + 1)
    }
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }
    fn eat(&mut self, c: u8) -> bool {
        if self.peek() == Some(c) {
            self.i += 1;
            true
        } else {
            false
        }
    }
    fn ident(&mut self) -> String {
        let start = self.i;
        while self.i < self.s.len()
            && (self.s[self.i].is_ascii_alphanumeric() || self.s[self.i] == b'_')
        {
            self.i += 1;
        }
        String::from_utf8_lossy(&self.s[start..self.i]).into_owned()
    }

    fn value(&mut self, old: Option<&Value>) -> Result<Value, String> {
        match self.peek() {
            None => Err(self.err("no value")),
            Some(b'"') => self.string(),
            Some(b'[') => {
                self.i += 1;
                let inner = match old {
                    Some(Value::Array(a)) => a.first(),
                    _ => None,
                };
                Ok(Value::Array(self.list(b']', inner)?))
            }
            Some(b'(') => {
                self.i += 1;
                self.group(old)
            }
            Some(c) if c == b'-' || c == b'+' || c == b'.' || c.is_ascii_digit() => self.number(),
            Some(c) if c.is_ascii_alphabetic() || c == b'_' => self.named(old),
            Some(_) => Err(self.err("not a RON value")),
        }
    }

    /// `ident`, `ident(…)`, `true`, `None`, `Some(x)`.
    fn named(&mut self, old: Option<&Value>) -> Result<Value, String> {
        let name = self.ident();
        if self.peek() != Some(b'(') {
            return Ok(match name.as_str() {
                "true" => Value::Bool(true),
                "false" => Value::Bool(false),
                "None" => Value::Null,
                "inf" | "NaN" => return Err(self.err("not a finite number")),
                _ => Value::String(name),
            });
        }
        self.i += 1;
        if name == "Some" {
            let v = self.value(old)?;
            return if self.eat(b')') {
                Ok(v)
            } else {
                Err(self.err("expected `)`"))
            };
        }
        if is_struct(old) {
            return self.group(old);
        }
        let inner = match old {
            Some(Value::Object(m)) => m.get(&name),
            _ => None,
        };
        let v = self.group(inner)?;
        Ok(Value::Object(Map::from_iter([(name, v)])))
    }

    /// After `(`: named fields (an object), one value (a newtype), or a
    /// tuple (an array).
    fn group(&mut self, old: Option<&Value>) -> Result<Value, String> {
        let save = self.i;
        self.ws();
        let key = self.ident();
        let named = !key.is_empty() && self.peek() == Some(b':');
        self.i = save;
        if !named {
            let mut items = self.list(b')', None)?;
            return Ok(if items.len() == 1 {
                items.remove(0)
            } else {
                Value::Array(items)
            });
        }
        let mut m = Map::new();
        loop {
            if self.eat(b')') {
                return Ok(Value::Object(m));
            }
            self.ws();
            let k = self.ident();
            if k.is_empty() || !self.eat(b':') {
                return Err(self.err("expected `field: value`"));
            }
            let sub = old.and_then(|o| o.get(&k));
            let v = self.value(sub)?;
            m.insert(k, v);
            if !self.eat(b',') && self.peek() != Some(b')') {
                return Err(self.err("expected `,` or `)`"));
            }
        }
    }

    fn list(&mut self, close: u8, old: Option<&Value>) -> Result<Vec<Value>, String> {
        let mut out = Vec::new();
        loop {
            if self.eat(close) {
                return Ok(out);
            }
            out.push(self.value(old)?);
            if !self.eat(b',') && self.peek() != Some(close) {
                return Err(self.err(&format!("expected `,` or `{}`", close as char)));
            }
        }
    }

    fn string(&mut self) -> Result<Value, String> {
        self.i += 1;
        let mut out = String::new();
        let mut chars = std::str::from_utf8(&self.s[self.i..])
            .map_err(|_| self.err("not UTF-8"))?
            .char_indices();
        while let Some((k, c)) = chars.next() {
            match c {
                '"' => {
                    self.i += k + 1;
                    return Ok(Value::String(out));
                }
                '\\' => match chars.next() {
                    Some((_, 'n')) => out.push('\n'),
                    Some((_, 't')) => out.push('\t'),
                    Some((_, e @ ('"' | '\\'))) => out.push(e),
                    _ => return Err(self.err("unknown escape in a string")),
                },
                c => out.push(c),
            }
        }
        Err(self.err("unterminated string"))
    }

    fn number(&mut self) -> Result<Value, String> {
        let start = self.i;
        while self.i < self.s.len()
            && (self.s[self.i].is_ascii_alphanumeric() || b"+-._".contains(&self.s[self.i]))
        {
            self.i += 1;
        }
        let t: String = String::from_utf8_lossy(&self.s[start..self.i]).replace('_', "");
        if let Ok(n) = t.parse::<u64>() {
            return Ok(Value::from(n));
        }
        if let Ok(n) = t.parse::<i64>() {
            return Ok(Value::from(n));
        }
        t.parse::<f64>()
            .ok()
            .and_then(serde_json::Number::from_f64)
            .map(Value::Number)
            .ok_or_else(|| self.err(&format!("`{t}` is not a finite number")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn literals_take_serdes_json_form() {
        let t = |s: &str, old: Value| to_json(s, &old).unwrap();
        assert_eq!(t("TrunkTop", json!("Hip")), json!("TrunkTop"));
        assert_eq!(t(" false ", json!(true)), json!(false));
        assert_eq!(t("\"a \\\"b\\\"\"", json!("x")), json!("a \"b\""));
        assert_eq!(t("-2.5e1", json!(1.0)), json!(-25.0));
        assert_eq!(t("[1, 2,]", json!([0, 0])), json!([1, 2]));
        assert_eq!(t("Some(0.1)", json!(null)), json!(0.1));
        assert_eq!(t("None", json!(0.1)), json!(null));
        // an enum's struct variant, replacing a unit variant or another struct variant
        let flat = json!({"Flat": {"heel": 0.05, "toe": 0.15}});
        assert_eq!(t("Flat(heel: 0.05, toe: 0.15)", json!("Point")), flat);
        assert_eq!(t("Flat(heel: 0.05, toe: 0.15)", flat.clone()), flat);
        // a named struct replacing a struct: the name is dropped
        let c = json!({"tolerance": 0.002, "end_run": true});
        assert_eq!(
            t(
                "ContactSettings(tolerance: 0.01, end_run: false)",
                c.clone()
            ),
            json!({"tolerance": 0.01, "end_run": false})
        );
        assert_eq!(
            t("(tolerance: 0.01, end_run: false)", c),
            json!({"tolerance": 0.01, "end_run": false})
        );
        assert_eq!(t("(1.0, 2.0)", json!([0.0, 0.0])), json!([1.0, 2.0]));
    }

    #[test]
    fn bad_literals_say_where() {
        let e = |s: &str| to_json(s, &json!("Hip")).unwrap_err();
        assert!(e("Hip Top").contains("after the value"), "{}", e("Hip Top"));
        assert!(e("Flat(heel 1)").contains("expected `,` or `)`"));
        assert!(e("Flat(heel: 1, 2)").contains("field: value"));
        assert!(e("\"open").contains("unterminated"));
        assert!(e("1.2.3").contains("not a finite number"));
        assert!(e("NaN").contains("finite"));
        assert!(e("").contains("no value"));
        assert!(e("[1, 2").contains("expected"));
    }
}
