//! Bounds that are expressions over figures of the same run's summary
//! (`max = "timing.controller_phase_us + 2 * floor.wake_latency_us.p99"`):
//! parsed and checked when the schedule loads, evaluated when the run is judged.
//!
//! ```text
//! sum    = term { ("+" | "-") term }
//! term   = factor { "*" factor | "/" number }
//! factor = number | figure | "(" sum ")"
//! number = digits [ "." digits ]          (no sign: write `0 - x`)
//! figure = a dotted path of a summary, one of `expect::metric_paths()`
//! ```
//!
//! Whitespace is free. Division is by a non-zero number only, so that a bound
//! never divides by a figure that a run measured as zero.

use std::fmt;

use skyloop_core::numbers::{exact, significant};
use skyloop_core::params::echo;

/// Longest expression (characters): a bound a person reads on one line.
pub const MAX_CHARS: usize = 400;
/// Deepest nesting of parentheses.
pub const MAX_DEPTH: usize = 8;
/// Largest number literal, as for a plain `max` or `min`.
const MAX_LITERAL: f64 = 1e15;

/// A summary's figures by path, `None` for one it lacks.
pub type Figures<'a> = &'a dyn Fn(&str) -> Option<f64>;

/// A parsed bound.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// A number literal.
    Number(f64),
    /// A figure of the summary, by dotted path.
    Figure(String),
    /// A parenthesised expression, kept so the printed form shows it as written.
    Group(Box<Expr>),
    /// Two operands and their operator.
    Op(Box<Expr>, Op, Box<Expr>),
}

/// An operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`, printed `x` as the other bounds print it.
    Mul,
    /// `/`, by a number only.
    Div,
}

/// Why an expression was refused, at a 1-based character position.
#[derive(Debug, Clone, PartialEq)]
pub enum ParseError {
    /// A figure no summary has.
    Unknown {
        /// The path as written.
        path: String,
        /// Where it starts.
        at: usize,
    },
    /// Anything else.
    Syntax {
        /// What was expected and what was found.
        problem: String,
        /// Where.
        at: usize,
    },
}

/// An expression evaluated on one summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    /// Its value.
    pub value: f64,
    /// The expression with each figure's value after its path
    /// (`timing.controller_phase_us 200.00 + 2 x floor.wake_latency_us.p99 31.200`).
    pub shown: String,
}

/// Parses `text`, whose figures must be among `known`.
pub fn parse(text: &str, known: &[String]) -> Result<Expr, ParseError> {
    let mut p = Parser {
        chars: text.chars().collect(),
        at: 0,
        depth: 0,
        known,
    };
    if p.chars.len() > MAX_CHARS {
        p.at = MAX_CHARS;
        return Err(p.syntax(format!("an expression has at most {MAX_CHARS} characters")));
    }
    let e = p.sum()?;
    match p.peek() {
        None => Ok(e),
        Some(_) => Err(p.unexpected("expected `+`, `-`, `*` or `/`")),
    }
}

impl Expr {
    /// The figures it names, in order.
    pub fn figures(&self) -> Vec<&str> {
        match self {
            Expr::Number(_) => Vec::new(),
            Expr::Figure(p) => vec![p.as_str()],
            Expr::Group(e) => e.figures(),
            Expr::Op(l, _, r) => [l.figures(), r.figures()].concat(),
        }
    }

    /// Its value with `figure` giving each path's; every path it lacks, when any.
    pub fn evaluate(&self, figure: Figures<'_>) -> Result<Evaluated, Vec<String>> {
        let (mut shown, mut missing) = (String::new(), Vec::new());
        let value = self.walk(Some(figure), &mut shown, &mut missing);
        if missing.is_empty() {
            Ok(Evaluated { value, shown })
        } else {
            Err(missing)
        }
    }

    fn walk(
        &self,
        figure: Option<Figures<'_>>,
        shown: &mut String,
        missing: &mut Vec<String>,
    ) -> f64 {
        match self {
            Expr::Number(x) => {
                shown.push_str(&exact(*x));
                *x
            }
            Expr::Figure(p) => {
                shown.push_str(p);
                match figure.map(|f| f(p)) {
                    Some(Some(v)) => {
                        shown.push(' ');
                        shown.push_str(&significant(v));
                        v
                    }
                    Some(None) => {
                        if !missing.contains(p) {
                            missing.push(p.clone());
                        }
                        f64::NAN
                    }
                    None => f64::NAN,
                }
            }
            Expr::Group(e) => {
                shown.push('(');
                let v = e.walk(figure, shown, missing);
                shown.push(')');
                v
            }
            Expr::Op(l, op, r) => {
                let a = l.walk(figure, shown, missing);
                shown.push_str(match op {
                    Op::Add => " + ",
                    Op::Sub => " - ",
                    Op::Mul => " x ",
                    Op::Div => " / ",
                });
                let b = r.walk(figure, shown, missing);
                match op {
                    Op::Add => a + b,
                    Op::Sub => a - b,
                    Op::Mul => a * b,
                    Op::Div => a / b,
                }
            }
        }
    }
}

/// The expression as it prints without values (`2 x floor.wake_latency_us.p99`).
impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut shown = String::new();
        self.walk(None, &mut shown, &mut Vec::new());
        f.write_str(&shown)
    }
}

struct Parser<'a> {
    chars: Vec<char>,
    at: usize,
    depth: usize,
    known: &'a [String],
}

impl Parser<'_> {
    fn sum(&mut self) -> Result<Expr, ParseError> {
        let mut e = self.term()?;
        while let Some(op) = self.eat(&[('+', Op::Add), ('-', Op::Sub)]) {
            e = Expr::Op(Box::new(e), op, Box::new(self.term()?));
        }
        Ok(e)
    }

    fn term(&mut self) -> Result<Expr, ParseError> {
        let mut e = self.factor()?;
        while let Some(op) = self.eat(&[('*', Op::Mul), ('/', Op::Div)]) {
            let r = if op == Op::Mul {
                self.factor()?
            } else if self.peek().is_some_and(|c| c.is_ascii_digit() || c == '.') {
                let at = self.at;
                let n = self.number()?;
                if n == Expr::Number(0.0) {
                    self.at = at;
                    return Err(self.syntax("divides by zero".into()));
                }
                n
            } else {
                return Err(self.unexpected("`/` divides by a number only"));
            };
            e = Expr::Op(Box::new(e), op, Box::new(r));
        }
        Ok(e)
    }

    fn factor(&mut self) -> Result<Expr, ParseError> {
        match self.peek() {
            Some('(') => {
                if self.depth == MAX_DEPTH {
                    return Err(self.syntax(format!("at most {MAX_DEPTH} nested parentheses")));
                }
                let open = self.at;
                self.at += 1;
                self.depth += 1;
                let e = self.sum()?;
                self.depth -= 1;
                if self.peek() != Some(')') {
                    let expected =
                        format!("expected `)` closing the `(` at character {}", open + 1);
                    return Err(self.unexpected(&expected));
                }
                self.at += 1;
                Ok(Expr::Group(Box::new(e)))
            }
            Some(c) if c.is_ascii_digit() || c == '.' => self.number(),
            Some(c) if c.is_ascii_alphabetic() || c == '_' => {
                let (at, path) = (self.at, self.word());
                if self.known.contains(&path) {
                    Ok(Expr::Figure(path))
                } else {
                    Err(ParseError::Unknown { path, at: at + 1 })
                }
            }
            _ => Err(self.unexpected("expected a number, a figure or `(`")),
        }
    }

    fn number(&mut self) -> Result<Expr, ParseError> {
        let at = self.at;
        let word = self.word();
        match word.parse::<f64>() {
            Ok(x) if word.bytes().all(|b| b.is_ascii_digit() || b == b'.') && x <= MAX_LITERAL => {
                Ok(Expr::Number(x))
            }
            _ => {
                self.at = at;
                Err(self.syntax(format!(
                    "`{}` is no number (digits, a point, digits; at most 1e15)",
                    echo(&word)
                )))
            }
        }
    }

    /// The next operator among `ops`, consumed.
    fn eat(&mut self, ops: &[(char, Op)]) -> Option<Op> {
        let c = self.peek()?;
        let op = ops.iter().find(|(s, _)| *s == c)?.1;
        self.at += 1;
        Some(op)
    }

    /// The next non-blank character, skipping the blanks before it.
    fn peek(&mut self) -> Option<char> {
        while self.chars.get(self.at).is_some_and(|c| c.is_whitespace()) {
            self.at += 1;
        }
        self.chars.get(self.at).copied()
    }

    /// A run of path or number characters, consumed.
    fn word(&mut self) -> String {
        let start = self.at;
        while self
            .chars
            .get(self.at)
            .is_some_and(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '.')
        {
            self.at += 1;
        }
        self.chars[start..self.at].iter().collect()
    }

    /// `expected`, and what is at the position instead: a word, one character, or the end.
    fn unexpected(&mut self, expected: &str) -> ParseError {
        let next = self.peek();
        let at = self.at;
        let found = match next {
            None => "the end".into(),
            Some(c) if c.is_ascii_alphanumeric() || c == '_' || c == '.' => {
                format!("`{}`", echo(&self.word()))
            }
            Some(c) => format!("`{c}`"),
        };
        self.at = at;
        self.syntax(format!("{expected}, found {found}"))
    }

    fn syntax(&self, problem: String) -> ParseError {
        ParseError::Syntax {
            problem,
            at: self.at + 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn known() -> Vec<String> {
        ["a.x", "b.y", "c.z"].map(String::from).to_vec()
    }

    fn value(text: &str) -> f64 {
        let figures = |p: &str| match p {
            "a.x" => Some(10.0),
            "b.y" => Some(3.0),
            _ => None,
        };
        parse(text, &known())
            .unwrap()
            .evaluate(&figures)
            .unwrap()
            .value
    }

    #[test]
    fn products_bind_tighter_than_sums() {
        assert_eq!(value("a.x + 2 * b.y"), 16.0);
        assert_eq!(value("a.x - b.y - 1"), 6.0, "left to right");
        assert_eq!(value("2*b.y*a.x"), 60.0);
        assert_eq!(value("a.x / 4 + 1"), 3.5);
        assert_eq!(value("7"), 7.0);
    }

    #[test]
    fn parentheses_group_and_print_as_written() {
        assert_eq!(value("(a.x + 2) * b.y"), 36.0);
        assert_eq!(value(" ( ( a.x ) ) "), 10.0);
        let e = parse("(a.x+2)*b.y", &known()).unwrap();
        assert_eq!(e.to_string(), "(a.x + 2) x b.y");
        assert_eq!(e.figures(), ["a.x", "b.y"]);
    }

    #[test]
    fn evaluation_shows_each_figure_and_names_the_missing() {
        let figures = |p: &str| (p == "a.x").then_some(12.5);
        let e = parse("a.x + 1.5 * a.x", &known()).unwrap();
        let v = e.evaluate(&figures).unwrap();
        assert_eq!(v.shown, "a.x 12.500 + 1.5 x a.x 12.500");
        assert_eq!(v.value, 31.25);
        let e = parse("a.x + c.z * b.y", &known()).unwrap();
        assert_eq!(e.evaluate(&figures), Err(vec!["c.z".into(), "b.y".into()]));
    }

    #[test]
    fn an_unknown_figure_is_refused_naming_it_and_where_it_starts() {
        assert_eq!(
            parse("a.x + 2 * b.why", &known()),
            Err(ParseError::Unknown {
                path: "b.why".into(),
                at: 11
            })
        );
    }

    #[test]
    fn syntax_errors_name_the_position_and_what_was_found() {
        let syntax = |text: &str| match parse(text, &known()) {
            Err(ParseError::Syntax { problem, at }) => format!("{at}: {problem}"),
            other => panic!("{text}: {other:?}"),
        };
        assert_eq!(
            syntax("a.x + * 2"),
            "7: expected a number, a figure or `(`, found `*`"
        );
        assert_eq!(
            syntax("a.x +"),
            "6: expected a number, a figure or `(`, found the end"
        );
        assert_eq!(
            syntax("a.x b.y"),
            "5: expected `+`, `-`, `*` or `/`, found `b.y`"
        );
        assert_eq!(
            syntax("(a.x + 1"),
            "9: expected `)` closing the `(` at character 1, found the end"
        );
        assert_eq!(
            syntax("a.x )"),
            "5: expected `+`, `-`, `*` or `/`, found `)`"
        );
        assert_eq!(
            syntax("a.x / b.y"),
            "7: `/` divides by a number only, found `b.y`"
        );
        assert_eq!(syntax("a.x / 0"), "7: divides by zero");
        assert!(syntax("1.2.3").starts_with("1: `1.2.3` is no number"));
        assert!(syntax("2e3").starts_with("1: `2e3` is no number"));
        assert!(syntax("-a.x").starts_with("1: expected a number"));
        assert!(syntax("").starts_with("1: expected a number"));
        assert!(syntax(&"(".repeat(9)).contains("at most 8 nested"));
        assert!(syntax(&"1+".repeat(300)).contains("at most 400 characters"));
    }
}
