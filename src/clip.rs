//! Quoting user input in messages: at most a line's worth, so an error about a 10 MB field
//! or a binary file stays a line on the terminal.

use std::borrow::Cow;

/// The most characters of a user's input that a message quotes.
pub const QUOTE_MAX: usize = 60;

/// `text` as a message quotes it: its first line, at most [`QUOTE_MAX`] characters, with
/// `…` and the full length when anything was cut.
pub fn line(text: &str) -> Cow<'_, str> {
    let first = text.split(['\n', '\r']).next().unwrap_or("");
    match first.char_indices().nth(QUOTE_MAX) {
        None if first.len() == text.len() => Cow::Borrowed(text),
        cut => {
            let end = cut.map_or(first.len(), |(at, _)| at);
            Cow::Owned(format!(
                "{}… ({} characters)",
                &first[..end],
                text.chars().count()
            ))
        }
    }
}

/// The longest line of a message built around user input (a parser's report that quotes
/// the line it failed on).
pub const MESSAGE_LINE_MAX: usize = 200;

/// `text` with every line longer than [`MESSAGE_LINE_MAX`] characters cut, with `…`.
pub fn message(text: &str) -> Cow<'_, str> {
    if text.lines().all(|l| l.len() <= MESSAGE_LINE_MAX) {
        return Cow::Borrowed(text);
    }
    let lines: Vec<String> = text
        .split('\n')
        .map(|l| match l.char_indices().nth(MESSAGE_LINE_MAX) {
            Some((at, _)) => format!("{}…", &l[..at]),
            None => l.to_string(),
        })
        .collect();
    Cow::Owned(lines.join("\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_text_is_quoted_whole_and_long_text_is_cut() {
        assert_eq!(line("withers"), "withers");
        assert_eq!(line("ab\ncd"), "ab… (5 characters)");
        let long = "x".repeat(10_000_000);
        let q = line(&long);
        assert!(q.len() < 100, "{}", q.len());
        assert!(q.ends_with("… (10000000 characters)"));
        assert_eq!(
            line("é".repeat(61).as_str()).chars().count(),
            60 + "… (61 characters)".chars().count()
        );
    }
}
