//! Error messages in plain words: serde's texts without the Rust type names it puts in them.

/// A serde message without the Rust type names serde puts in it (`expected struct StepInput with 8
/// elements` becomes `expected an object with 8 fields`).
pub fn plain_serde_message(text: &str) -> String {
    let mut out = replace_type_names(text, "struct ", "an object");
    if out != text {
        out = out.replace(" elements", " fields");
    }
    out = replace_type_names(&out, "enum ", "a name");
    for (rust, plain) in PRIMITIVE_NAMES {
        out = replace_word(&out, &format!("expected {rust}"), &format!("expected {plain}"));
    }
    shorten_long_numbers(&out)
}

/// Replaces every `from` that is not followed by a letter, digit or `_` with `to`.
fn replace_word(text: &str, from: &str, to: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(from) {
        let after = &rest[i + from.len()..];
        out.push_str(&rest[..i]);
        let whole = !after.starts_with(|c: char| c.is_alphanumeric() || c == '_');
        out.push_str(if whole { to } else { from });
        rest = after;
    }
    out.push_str(rest);
    out
}

/// Serde's names of primitive types and what they are called in messages.
const PRIMITIVE_NAMES: [(&str, &str); 10] = [
    ("u8", "a whole number from 0 to 255"),
    ("u16", "a whole number from 0 to 65535"),
    ("u32", "a whole number from 0 to 4294967295"),
    ("u64", "a whole number from 0 to 18446744073709551615"),
    ("usize", "a whole number from 0 to 18446744073709551615"),
    ("i32", "a whole number from -2147483648 to 2147483647"),
    ("i64", "a whole number"),
    ("f32", "a number"),
    ("f64", "a number"),
    ("bool", "true or false"),
];

/// Numbers of more than 24 characters between backticks (serde prints `1e308` with all its digits) are
/// shown in exponent form.
fn shorten_long_numbers(text: &str) -> String {
    let parts: Vec<&str> = text.split('`').collect();
    let mut out = String::with_capacity(text.len());
    for (i, part) in parts.iter().enumerate() {
        if i > 0 {
            out.push('`');
        }
        match part.parse::<f64>() {
            Ok(v) if i % 2 == 1 && part.len() > 24 => out.push_str(&format!("{v:e}")),
            _ => out.push_str(part),
        }
    }
    out
}

/// Replaces every `keyword Name` (a Rust type name after `keyword`) with `phrase`.
fn replace_type_names(text: &str, keyword: &str, phrase: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(keyword) {
        let after = &rest[i + keyword.len()..];
        let len = after.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(after.len());
        out.push_str(&rest[..i]);
        if len > 0 && after.starts_with(|c: char| c.is_ascii_uppercase()) {
            out.push_str(phrase);
        } else {
            out.push_str(&rest[i..i + keyword.len() + len]);
        }
        rest = &after[len..];
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serde_messages_lose_their_type_names() {
        let m = plain_serde_message("invalid length 2, expected struct StepInput with 8 elements at line 1");
        assert_eq!(m, "invalid length 2, expected an object with 8 fields at line 1");
        assert_eq!(plain_serde_message("missing field `fx`"), "missing field `fx`");
        let big = format!("invalid type: floating point `1{}.0`, expected u32", "0".repeat(308));
        assert_eq!(
            plain_serde_message(&big),
            "invalid type: floating point `1e308`, expected a whole number from 0 to 4294967295"
        );
        assert_eq!(
            plain_serde_message("invalid type: string \"x\", expected f64 at line 1"),
            "invalid type: string \"x\", expected a number at line 1"
        );
        assert_eq!(
            plain_serde_message("expected u8, got `-1`"),
            "expected a whole number from 0 to 255, got `-1`"
        );
        assert_eq!(
            plain_serde_message("invalid type: null, expected f64; expected [x, y, z]"),
            "invalid type: null, expected a number; expected [x, y, z]"
        );
        assert_eq!(plain_serde_message("expected u8x or u32_t"), "expected u8x or u32_t");
    }
}
