//! Errors as one line.
//!
//! lpnn's errors follow the Rust API guidelines: an error's `Display` says what failed, and
//! its `source()` says why, so each cause is printed once. Where an error becomes text (a
//! warning, a message field of another error), [`chain`] writes the whole chain the way
//! anyhow's `{:#}` does: `outer: inner: innermost`.

use std::error::Error;

/// `error` and its sources, joined by `": "`.
pub fn chain(error: &(dyn Error + 'static)) -> String {
    let mut out = error.to_string();
    let mut next = error.source();
    while let Some(e) = next {
        out.push_str(": ");
        out.push_str(&e.to_string());
        next = e.source();
    }
    out
}

#[cfg(test)]
mod tests {
    #[derive(Debug, thiserror::Error)]
    #[error("outer")]
    struct Outer(#[source] Inner);
    #[derive(Debug, thiserror::Error)]
    #[error("inner")]
    struct Inner(#[source] std::io::Error);

    #[test]
    fn each_cause_appears_once_in_order() {
        let e = Outer(Inner(std::io::Error::other("disk")));
        assert_eq!(super::chain(&e), "outer: inner: disk");
    }
}
