//! The dotted path of the RON field at a parser error's position, so that a
//! type error names its field ("17:10-17:11: Expected integer" becomes
//! "… field `seed`: …").

/// The parser's message with the dotted path of the field at the error
/// position: RON's own message names the field only for unknown and missing
/// keys ("17:10-17:11: Expected integer" for `seed: "zero"`).
pub(super) fn parse_message(text: &str, e: &ron::error::SpannedError) -> String {
    let path = field_path_at(text, e.span.start.line, e.span.start.col);
    if path.is_empty() {
        format!("{}: {}", e.span, e.code)
    } else {
        format!("{}: field `{path}`: {}", e.span, e.code)
    }
}

/// The dotted path of the RON field whose value contains the position `line`,
/// `col` (1-based, columns in characters): the keys (`name:`) of the enclosing
/// brackets plus the key being read. Comments and strings are skipped; enum
/// variant and struct names (identifiers not followed by `:`) are not keys.
pub(super) fn field_path_at(text: &str, line: usize, col: usize) -> String {
    let b = &text.as_bytes()[..byte_offset(text, line, col)];
    let mut stack: Vec<Option<String>> = Vec::new();
    let mut pending: Option<String> = None;
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => i = skip_line_comment(b, i),
            b'/' if b.get(i + 1) == Some(&b'*') => i = skip_block_comment(b, i),
            b'"' => i = skip_string(b, i),
            b'(' | b'[' | b'{' => stack.push(pending.take()),
            b')' | b']' | b'}' => {
                stack.pop();
                pending = None;
            }
            b',' => pending = None,
            c if c.is_ascii_alphabetic() || c == b'_' => {
                let (key, next) = identifier(b, i);
                if key.is_none() {
                    // not a key: continue at the character after the name
                    i = next;
                    continue;
                }
                pending = key;
                i = next;
            }
            _ => {}
        }
        i += 1;
    }
    stack
        .into_iter()
        .flatten()
        .chain(pending)
        .collect::<Vec<_>>()
        .join(".")
}

/// Byte offset of the 1-based (`line`, `col`) position, columns counted in
/// characters; the end of the text when the position is beyond it.
fn byte_offset(text: &str, line: usize, col: usize) -> usize {
    let mut cur = 1;
    let mut line_start = 0;
    for (i, c) in text.char_indices() {
        if cur == line {
            line_start = i;
            break;
        }
        if c == '\n' {
            cur += 1;
            line_start = i + 1;
        }
    }
    if cur != line {
        return text.len();
    }
    text[line_start..]
        .char_indices()
        .nth(col.saturating_sub(1))
        .map_or(text.len(), |(i, _)| line_start + i)
}

/// From the `//` at `i`: the index of the ending newline (or the end).
fn skip_line_comment(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && b[i] != b'\n' {
        i += 1;
    }
    i
}

/// From the `/*` at `i`: the index of the closing `/`.
fn skip_block_comment(b: &[u8], mut i: usize) -> usize {
    i += 2;
    while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
        i += 1;
    }
    i + 1
}

/// From the opening `"` at `i`: the index of the closing `"` (escapes skipped).
fn skip_string(b: &[u8], mut i: usize) -> usize {
    i += 1;
    while i < b.len() && b[i] != b'"' {
        if b[i] == b'\\' {
            i += 1;
        }
        i += 1;
    }
    i
}

/// The identifier starting at `s`: `(Some(name), index of the ':')` when it
/// is a key (followed by `:` after optional white space), else `(None,
/// index just past the name)`.
fn identifier(b: &[u8], s: usize) -> (Option<String>, usize) {
    let mut i = s;
    while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
        i += 1;
    }
    let mut j = i;
    while j < b.len() && b[j].is_ascii_whitespace() {
        j += 1;
    }
    if b.get(j) == Some(&b':') {
        (Some(String::from_utf8_lossy(&b[s..i]).into_owned()), j)
    } else {
        (None, i)
    }
}

#[cfg(test)]
mod tests {
    use super::field_path_at;

    #[test]
    fn the_path_names_the_keys_of_the_enclosing_brackets() {
        let text = "(\n  a: 1,\n  b: Foo(\n    c: \"x:(\", // d: (\n    e: [1, 2],\n  ),\n)";
        // line 5 `    e: [1, 2],`: column 9 is inside the list
        assert_eq!(field_path_at(text, 5, 9), "b.e");
        // line 4, the value of c (a string with brackets and a colon)
        assert_eq!(field_path_at(text, 4, 8), "b.c");
        assert_eq!(field_path_at(text, 2, 6), "a");
        // after the struct closes nothing is pending
        assert_eq!(field_path_at(text, 7, 1), "");
        // beyond the text: the whole text is scanned
        assert_eq!(field_path_at(text, 99, 1), "");
    }
}
