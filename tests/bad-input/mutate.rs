//! Text mutations for the property tests of the parsers (`crates/io/tests/prop_parsers.rs`)
//! and of the binary (`crates/cli/tests/prop_inputs.rs`), which include this file with
//! `#[path]`: a mutation is a short sequence of edits at random places — deleting characters,
//! inserting one of the caller's tokens, duplicating, dropping or swapping lines, truncating.
//! Positions count characters, so a mutated text stays UTF-8.

use proptest::prelude::*;

/// One edit; positions and line numbers are taken modulo the text's length.
#[derive(Clone, Debug)]
pub enum Edit {
    /// Delete `len` characters at `at`.
    Delete { at: usize, len: usize },
    /// Insert token number `token` at `at`.
    Insert { at: usize, token: usize },
    /// Repeat a line.
    DuplicateLine { line: usize },
    /// Remove a line.
    DropLine { line: usize },
    /// Exchange two lines.
    SwapLines { a: usize, b: usize },
    /// Cut the text at `at`.
    Truncate { at: usize },
}

/// Edits with deletions of 1 to `max_delete − 1` characters and insertions from `tokens`
/// tokens.
pub fn edit(tokens: usize, max_delete: usize) -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1usize..max_delete).prop_map(|(at, len)| Edit::Delete { at, len }),
        (any::<usize>(), 0..tokens).prop_map(|(at, token)| Edit::Insert { at, token }),
        any::<usize>().prop_map(|line| Edit::DuplicateLine { line }),
        any::<usize>().prop_map(|line| Edit::DropLine { line }),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::SwapLines { a, b }),
        any::<usize>().prop_map(|at| Edit::Truncate { at }),
    ]
}

/// Apply `edits` to `text`, inserting from `tokens`.
pub fn mutate(text: &str, edits: &[Edit], tokens: &[&str]) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    let lines_of = |chars: &[char]| -> Vec<String> {
        let s: String = chars.iter().collect();
        s.split('\n').map(str::to_owned).collect()
    };
    for e in edits {
        match *e {
            Edit::Delete { at, len } if !chars.is_empty() => {
                let at = at % chars.len();
                let end = (at + len).min(chars.len());
                chars.drain(at..end);
            }
            Edit::Delete { .. } => {}
            Edit::Insert { at, token } => {
                let at = at % (chars.len() + 1);
                chars.splice(at..at, tokens[token % tokens.len()].chars());
            }
            Edit::DuplicateLine { line } | Edit::DropLine { line } => {
                let mut lines = lines_of(&chars);
                let k = line % lines.len();
                if matches!(e, Edit::DropLine { .. }) {
                    lines.remove(k);
                } else {
                    lines.insert(k, lines[k].clone());
                }
                chars = lines.join("\n").chars().collect();
            }
            Edit::SwapLines { a, b } => {
                let mut lines = lines_of(&chars);
                let n = lines.len();
                lines.swap(a % n, b % n);
                chars = lines.join("\n").chars().collect();
            }
            Edit::Truncate { at } => {
                let at = at % (chars.len() + 1);
                chars.truncate(at);
            }
        }
    }
    chars.into_iter().collect()
}
