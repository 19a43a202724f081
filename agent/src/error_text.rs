//! How every binary of the project prints an error: the error and its causes on one line.
//!
//! Many errors print their source inside their own message (`grid world: {0}` with the grid
//! error as `#[source]`), so printing the whole chain (`{:#}`) says the same text twice.
//! [`describe`] walks the chain and leaves out a cause the text before it already says.
//! [`number`] is how a number a user gave shows in a message.

use std::error::Error;

/// `e` and its causes, `: `-separated, each cause left out when the text before it already
/// contains it. Takes any error (`anyhow::Error` derefs to one: `describe(e.as_ref())`).
pub fn describe(e: &(dyn Error + 'static)) -> String {
    let mut out = String::new();
    let mut next = Some(e);
    while let Some(cause) = next {
        let text = cause.to_string();
        if !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
        next = cause.source();
    }
    out
}

/// `v` as a message quotes it: as Rust writes it for ordinary magnitudes (`0.5`, `450`,
/// `100000000`), in scientific notation where that would print hundreds of digits or
/// zeros (`1e300`, `1e-300`, which once showed as a 301-digit number and as `0.000`).
pub fn number(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e9).contains(&a) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::{describe, number};

    #[test]
    fn numbers_print_short_at_any_magnitude() {
        assert_eq!(number(0.5), "0.5");
        assert_eq!(number(1e8), "100000000");
        assert_eq!(number(1e9), "1e9");
        assert_eq!(number(1e300), "1e300");
        assert_eq!(number(-1e308), "-1e308");
        assert_eq!(number(1e-300), "1e-300");
        assert_eq!(number(0.0), "0");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(number(f64::INFINITY), "inf");
    }

    #[derive(Debug)]
    struct Outer(std::io::Error);

    impl std::fmt::Display for Outer {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "grid world: {}", self.0)
        }
    }

    impl std::error::Error for Outer {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }

    #[derive(Debug)]
    struct Context(&'static str, Outer);

    impl std::fmt::Display for Context {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }

    impl std::error::Error for Context {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.1)
        }
    }

    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        let io = std::io::Error::other("node 3 lies outside the grid");
        let e = Context("loading map `x`", Outer(io));
        assert_eq!(
            describe(&e),
            "loading map `x`: grid world: node 3 lies outside the grid"
        );
    }

    #[test]
    fn a_cause_not_in_the_message_is_appended() {
        let io = std::io::Error::other("permission denied");
        let e = Context("reading trial.toml", Outer(io));
        let text = describe(&e.1);
        assert_eq!(text, "grid world: permission denied");
        assert_eq!(
            describe(&Context("opening", Outer(std::io::Error::other("x")))),
            "opening: grid world: x"
        );
    }
}
