//! A small symbolic algebra for the equations of a bond graph.
//!
//! Every constitutive and junction equation of a bond graph is linear in the
//! bond variables (with parameter or modulated coefficients), so an [`Expr`] is
//! a sum of [`Term`]s, each a numeric coefficient times a product of
//! [`Factor`]s raised to integer powers. Time derivatives and integrals are
//! opaque factors (`d(i)/dt`, `int(e)`), distributed over sums and constant
//! coefficients. That is all the ARR elimination of the Ould-Bouamama et al.
//! (2003) procedure needs: substitute unknowns along causal paths, differentiate
//! known signals, and print the result like the seed paper's eqs. (5) and (6).

use std::collections::BTreeSet;
use std::fmt;

/// What a symbol stands for. Parameters are constant in time; signals (inputs,
/// measurements, declared modulating signals, states) are known functions of
/// time; unknowns are the bond variables still to be eliminated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SymKind {
    Param,
    Signal,
    Unknown,
}

/// One factor of a term.
#[derive(Debug, Clone)]
pub enum Factor {
    /// A named symbol.
    Sym(String, SymKind),
    /// A function of one argument, e.g. `cos(theta)`.
    Call(String, Expr),
    /// A parenthesised sum (only produced for `1/(a + b)`).
    Group(Expr),
    /// `d^n(arg)/dt^n`; `arg` is a single time-varying monomial with coefficient 1.
    Der(Expr, u32),
    /// `int(arg)`: the time integral of a time-varying monomial (integral causality).
    Int(Expr),
}

/// `coef * prod(factor^exponent)`, the factors kept in a canonical order.
#[derive(Debug, Clone)]
pub struct Term {
    pub coef: f64,
    pub factors: Vec<(Factor, i32)>,
}

/// A sum of terms, in insertion order (like terms merged), so that a junction
/// equation prints its terms in the order of the junction's bonds.
#[derive(Debug, Clone, Default)]
pub struct Expr {
    pub terms: Vec<Term>,
}

/// A substitution of symbols for [`Expr::try_map`]: `Some(e)` replaces the
/// symbol by `e`, `None` keeps it.
pub type SymbolMap<'a, E> = dyn FnMut(&str, SymKind) -> Result<Option<Expr>, E> + 'a;

/// How an equation can be solved for one of its unknowns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Solvability {
    /// Algebraically (the unknown appears linearly, outside derivatives).
    Direct,
    /// Only by integrating in time (the unknown appears only as `d^n(x)/dt^n`).
    Integral,
}

const EPS: f64 = 1e-12;

impl Factor {
    fn rank(&self) -> u8 {
        match self {
            Factor::Sym(_, SymKind::Param) => 0,
            Factor::Call(..) => 1,
            Factor::Sym(_, SymKind::Signal) => 2,
            Factor::Sym(_, SymKind::Unknown) => 3,
            Factor::Group(_) => 4,
            Factor::Der(..) => 5,
            Factor::Int(_) => 6,
        }
    }

    /// Canonical text of the factor, used for ordering and for like terms.
    pub fn key(&self) -> String {
        self.to_string()
    }

    /// Whether the factor changes in time.
    pub fn is_varying(&self) -> bool {
        match self {
            Factor::Sym(_, k) => *k != SymKind::Param,
            Factor::Call(_, a) | Factor::Group(a) => a.is_varying(),
            Factor::Der(..) | Factor::Int(_) => true,
        }
    }

    fn is_dynamic(&self) -> bool {
        matches!(self, Factor::Der(..) | Factor::Int(_))
    }
}

impl fmt::Display for Factor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Factor::Sym(n, _) => write!(f, "{n}"),
            Factor::Call(n, a) => write!(f, "{n}({a})"),
            Factor::Group(a) => write!(f, "({a})"),
            Factor::Der(a, 1) => write!(f, "d({a})/dt"),
            Factor::Der(a, n) => write!(f, "d^{n}({a})/dt^{n}"),
            Factor::Int(a) => write!(f, "int({a})"),
        }
    }
}

impl Term {
    fn one() -> Term {
        Term {
            coef: 1.0,
            factors: Vec::new(),
        }
    }

    fn from_factor(f: Factor, exp: i32) -> Term {
        Term {
            coef: 1.0,
            factors: vec![(f, exp)],
        }
    }

    /// Canonical text of the monomial (without the coefficient).
    fn monomial_key(&self) -> String {
        let mut s = String::new();
        for (f, e) in &self.factors {
            s.push_str(&f.key());
            s.push('^');
            s.push_str(&e.to_string());
            s.push(';');
        }
        s
    }

    fn mul(&self, other: &Term) -> Term {
        let mut t = self.clone();
        t.coef *= other.coef;
        for (f, e) in &other.factors {
            let k = f.key();
            if let Some(slot) = t.factors.iter_mut().find(|(g, _)| g.key() == k) {
                slot.1 += e;
            } else {
                t.factors.push((f.clone(), *e));
            }
        }
        t.factors.retain(|(_, e)| *e != 0);
        t.factors.sort_by_key(|(f, _)| (f.rank(), f.key()));
        t
    }

    fn powi(&self, n: i32) -> Term {
        Term {
            coef: self.coef.powi(n),
            factors: self
                .factors
                .iter()
                .map(|(f, e)| (f.clone(), e * n))
                .collect(),
        }
    }

    /// The term with the factor `x` (exponent 1) removed, if it has one.
    fn without_unknown(&self, x: &str) -> Option<Term> {
        let i = self.factors.iter().position(|(f, e)| {
            *e == 1 && matches!(f, Factor::Sym(n, SymKind::Unknown) if n == x)
        })?;
        let mut t = self.clone();
        t.factors.remove(i);
        Some(t)
    }

    /// The term with a factor `d^n(x)/dt^n` removed, and `n`, if it has one.
    fn without_derivative_of(&self, x: &str) -> Option<(Term, u32)> {
        let (i, n) = self
            .factors
            .iter()
            .enumerate()
            .find_map(|(i, (f, e))| match f {
                Factor::Der(a, n) if *e == 1 && a.is_unknown(x) => Some((i, *n)),
                _ => None,
            })?;
        let mut t = self.clone();
        t.factors.remove(i);
        Some((t, n))
    }

    fn collect_symbols(&self, out: &mut BTreeSet<(SymKind, String)>) {
        for (f, _) in &self.factors {
            match f {
                Factor::Sym(n, k) => {
                    out.insert((*k, n.clone()));
                }
                Factor::Call(_, a) | Factor::Group(a) | Factor::Der(a, _) | Factor::Int(a) => {
                    a.collect_symbols(out)
                }
            }
        }
    }

    /// Splits the term into its constant part (coefficient and parameters) and
    /// its time-varying factors.
    fn split_varying(&self) -> (Term, Term) {
        let mut c = Term {
            coef: self.coef,
            factors: Vec::new(),
        };
        let mut v = Term::one();
        for (f, e) in &self.factors {
            if f.is_varying() {
                v.factors.push((f.clone(), *e));
            } else {
                c.factors.push((f.clone(), *e));
            }
        }
        (c, v)
    }

    fn fmt_abs(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let coef = self.coef.abs();
        let mut plain = Vec::new();
        let mut dynamic = Vec::new();
        let mut denom = Vec::new();
        for (fac, e) in &self.factors {
            let s = |p: i32| {
                if p == 1 {
                    fac.to_string()
                } else if fac.is_dynamic() {
                    format!("({fac})^{p}")
                } else {
                    format!("{fac}^{p}")
                }
            };
            if *e < 0 {
                denom.push(s(-e));
            } else if fac.is_dynamic() {
                dynamic.push(s(*e));
            } else {
                plain.push(s(*e));
            }
        }
        let mut head = Vec::new();
        if (coef - 1.0).abs() > EPS {
            head.push(fmt_number(coef));
        }
        head.extend(plain);
        let mut out = head.join("*");
        if !denom.is_empty() {
            if out.is_empty() {
                out.push('1');
            }
            out.push('/');
            if denom.len() == 1 {
                out.push_str(&denom[0]);
            } else {
                out.push('(');
                out.push_str(&denom.join("*"));
                out.push(')');
            }
        }
        for d in dynamic {
            if !out.is_empty() {
                out.push('*');
            }
            out.push_str(&d);
        }
        if out.is_empty() {
            out.push('1');
        }
        f.write_str(&out)
    }
}

fn fmt_number(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{}", x as i64)
    } else {
        format!("{x}")
    }
}

impl Expr {
    pub fn zero() -> Expr {
        Expr { terms: Vec::new() }
    }

    pub fn num(x: f64) -> Expr {
        let mut e = Expr::zero();
        e.push(Term {
            coef: x,
            factors: Vec::new(),
        });
        e
    }

    pub fn sym(name: &str, kind: SymKind) -> Expr {
        Expr::factor(Factor::Sym(name.to_string(), kind))
    }

    pub fn unknown(name: &str) -> Expr {
        Expr::sym(name, SymKind::Unknown)
    }

    pub fn factor(f: Factor) -> Expr {
        let mut e = Expr::zero();
        e.push(Term::from_factor(f, 1));
        e
    }

    pub fn call(func: &str, arg: Expr) -> Expr {
        Expr::factor(Factor::Call(func.to_string(), arg))
    }

    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }

    /// Whether this is exactly the unknown `x`.
    fn is_unknown(&self, x: &str) -> bool {
        self.terms.len() == 1
            && (self.terms[0].coef - 1.0).abs() < EPS
            && self.terms[0].factors.len() == 1
            && matches!(&self.terms[0].factors[0], (Factor::Sym(n, SymKind::Unknown), 1) if n == x)
    }

    fn push(&mut self, t: Term) {
        if t.coef.abs() < EPS {
            return;
        }
        let k = t.monomial_key();
        if let Some(i) = self.terms.iter().position(|u| u.monomial_key() == k) {
            self.terms[i].coef += t.coef;
            let scale = t.coef.abs().max(1.0);
            if self.terms[i].coef.abs() < EPS * scale {
                self.terms.remove(i);
            }
        } else {
            self.terms.push(t);
        }
    }

    fn from_terms(terms: impl IntoIterator<Item = Term>) -> Expr {
        let mut e = Expr::zero();
        for t in terms {
            e.push(t);
        }
        e
    }

    pub fn add(&self, other: &Expr) -> Expr {
        let mut e = self.clone();
        for t in &other.terms {
            e.push(t.clone());
        }
        e
    }

    pub fn sub(&self, other: &Expr) -> Expr {
        self.add(&other.neg())
    }

    pub fn neg(&self) -> Expr {
        self.scale(-1.0)
    }

    pub fn scale(&self, c: f64) -> Expr {
        Expr::from_terms(self.terms.iter().map(|t| Term {
            coef: t.coef * c,
            factors: t.factors.clone(),
        }))
    }

    pub fn mul(&self, other: &Expr) -> Expr {
        let mut e = Expr::zero();
        for a in &self.terms {
            for b in &other.terms {
                e.push(a.mul(b));
            }
        }
        e
    }

    /// `self^n` for an integer `n`; a sum to a negative power becomes a group.
    pub fn powi(&self, n: i32) -> Expr {
        match n {
            0 => Expr::num(1.0),
            1 => self.clone(),
            _ if self.terms.len() == 1 => Expr::from_terms([self.terms[0].powi(n)]),
            _ if n > 1 => (1..n).fold(self.clone(), |acc, _| acc.mul(self)),
            _ => Expr::from_terms([Term::from_factor(Factor::Group(self.clone()), n)]),
        }
    }

    pub fn div(&self, other: &Expr) -> Expr {
        self.mul(&other.powi(-1))
    }

    pub fn is_varying(&self) -> bool {
        self.terms
            .iter()
            .any(|t| t.factors.iter().any(|(f, _)| f.is_varying()))
    }

    /// The time derivative: distributed over sums and constant coefficients;
    /// `d(int(x))/dt = x`; anything else stays an opaque `d(.)/dt` factor.
    pub fn der(&self) -> Expr {
        let mut out = Expr::zero();
        for t in &self.terms {
            let (c, v) = t.split_varying();
            if v.factors.is_empty() {
                continue;
            }
            let c = Expr::from_terms([c]);
            let d = match v.factors.as_slice() {
                [(Factor::Der(a, n), 1)] => Expr::factor(Factor::Der(a.clone(), n + 1)),
                [(Factor::Int(a), 1)] => a.clone(),
                _ => Expr::factor(Factor::Der(Expr::from_terms([v]), 1)),
            };
            out = out.add(&c.mul(&d));
        }
        out
    }

    /// The time integral (integral causality), the dual of [`Expr::der`].
    pub fn int(&self) -> Expr {
        let mut out = Expr::zero();
        for t in &self.terms {
            let (c, v) = t.split_varying();
            let c = Expr::from_terms([c]);
            let i = match v.factors.as_slice() {
                [(Factor::Der(a, 1), 1)] => a.clone(),
                [(Factor::Der(a, n), 1)] => Expr::factor(Factor::Der(a.clone(), n - 1)),
                _ => Expr::factor(Factor::Int(Expr::from_terms([v]))),
            };
            out = out.add(&c.mul(&i));
        }
        out
    }

    /// Rebuilds the expression with every symbol passed to `f`: `Some(e)`
    /// replaces it by `e`, `None` keeps it. Derivatives and integrals of
    /// replaced symbols are re-evaluated with [`Expr::der`] / [`Expr::int`].
    pub fn try_map<E>(&self, f: &mut SymbolMap<'_, E>) -> Result<Expr, E> {
        let mut out = Expr::zero();
        for t in &self.terms {
            let mut acc = Expr::from_terms([Term {
                coef: t.coef,
                factors: Vec::new(),
            }]);
            for (fac, e) in &t.factors {
                let m = match fac {
                    Factor::Sym(n, k) => match f(n, *k)? {
                        Some(r) => r,
                        None => Expr::factor(fac.clone()),
                    },
                    Factor::Call(n, a) => Expr::call(n, a.try_map(f)?),
                    Factor::Group(a) => {
                        let m = a.try_map(f)?;
                        if m.terms.len() == 1 {
                            m
                        } else {
                            Expr::factor(Factor::Group(m))
                        }
                    }
                    Factor::Der(a, n) => {
                        let mut d = a.try_map(f)?;
                        for _ in 0..*n {
                            d = d.der();
                        }
                        d
                    }
                    Factor::Int(a) => a.try_map(f)?.int(),
                };
                acc = acc.mul(&m.powi(*e));
            }
            out = out.add(&acc);
        }
        Ok(out)
    }

    /// Replaces symbols by name (infallible form of [`Expr::try_map`]).
    pub fn map(&self, f: &mut dyn FnMut(&str, SymKind) -> Option<Expr>) -> Expr {
        self.try_map::<()>(&mut |n, k| Ok(f(n, k)))
            .expect("infallible")
    }

    /// Every symbol of the given kind, sorted.
    pub fn symbols(&self, kind: SymKind) -> Vec<String> {
        let mut all = BTreeSet::new();
        self.collect_symbols(&mut all);
        all.into_iter()
            .filter(|(k, _)| *k == kind)
            .map(|(_, n)| n)
            .collect()
    }

    fn collect_symbols(&self, out: &mut BTreeSet<(SymKind, String)>) {
        for t in &self.terms {
            t.collect_symbols(out);
        }
    }

    fn mentions(&self, x: &str) -> bool {
        let mut s = BTreeSet::new();
        self.collect_symbols(&mut s);
        s.contains(&(SymKind::Unknown, x.to_string()))
    }

    /// Solves `self = 0` for the unknown `x`: algebraically when `x` appears
    /// linearly, by time integration when it appears only as `d^n(x)/dt^n`
    /// (a storage element in integral causality); `None` otherwise.
    pub fn solve_for(&self, x: &str) -> Option<(Expr, Solvability)> {
        let mut lin = Vec::new();
        let mut der = Vec::new();
        let mut rest = Expr::zero();
        for t in &self.terms {
            if let Some(c) = t.without_unknown(x) {
                lin.push(c);
            } else if let Some((c, n)) = t.without_derivative_of(x) {
                der.push((c, n));
            } else {
                rest.push(t.clone());
            }
        }
        let clean = |ts: &[Term]| {
            ts.iter()
                .all(|t| !Expr::from_terms([t.clone()]).mentions(x))
        };
        if rest.mentions(x) {
            return None;
        }
        if !lin.is_empty() && der.is_empty() && clean(&lin) {
            let c = Expr::from_terms(lin);
            return Some((rest.neg().div(&c), Solvability::Direct));
        }
        if lin.is_empty() && !der.is_empty() {
            let n = der[0].1;
            if der.iter().any(|(_, m)| *m != n) {
                return None;
            }
            let cs: Vec<Term> = der.into_iter().map(|(c, _)| c).collect();
            if !clean(&cs) {
                return None;
            }
            let mut sol = rest.neg().div(&Expr::from_terms(cs));
            for _ in 0..n {
                sol = sol.int();
            }
            return Some((sol, Solvability::Integral));
        }
        None
    }

    /// Evaluates numerically: `env` gives the value of a symbol, or of a
    /// derivative/integral/unknown function by its printed text (`"d(i)/dt"`).
    pub fn eval(&self, env: &dyn Fn(&str) -> Option<f64>) -> Option<f64> {
        let mut sum = 0.0;
        for t in &self.terms {
            let mut p = t.coef;
            for (f, e) in &t.factors {
                let v = match f {
                    Factor::Sym(n, _) => env(n)?,
                    Factor::Group(a) => a.eval(env)?,
                    Factor::Call(n, a) => {
                        let x = a.eval(env);
                        match (n.as_str(), x) {
                            ("cos", Some(x)) => x.cos(),
                            ("sin", Some(x)) => x.sin(),
                            ("tan", Some(x)) => x.tan(),
                            ("tanh", Some(x)) => x.tanh(),
                            ("exp", Some(x)) => x.exp(),
                            ("sqrt", Some(x)) => x.sqrt(),
                            ("abs", Some(x)) => x.abs(),
                            _ => env(&f.key())?,
                        }
                    }
                    Factor::Der(..) | Factor::Int(_) => env(&f.key())?,
                };
                p *= v.powi(*e);
            }
            sum += p;
        }
        Some(sum)
    }

    /// Makes the first term's coefficient positive (an ARR is defined up to sign).
    pub fn normalized_sign(&self) -> Expr {
        match self.terms.first() {
            Some(t) if t.coef < 0.0 => self.neg(),
            _ => self.clone(),
        }
    }
}

impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.terms.is_empty() {
            return f.write_str("0");
        }
        for (i, t) in self.terms.iter().enumerate() {
            match (i, t.coef < 0.0) {
                (0, true) => f.write_str("-")?,
                (0, false) => {}
                (_, true) => f.write_str(" - ")?,
                (_, false) => f.write_str(" + ")?,
            }
            t.fmt_abs(f)?;
        }
        Ok(())
    }
}

/// Parses a modulus or value expression (`k`, `-c`, `m*r`, `cos(theta)`,
/// `2*a/b`): numbers, identifiers, `+ - * /`, parentheses and one-argument
/// function calls. Every identifier is returned as a [`SymKind::Param`]; the
/// caller reclassifies signals. Errors carry the 0-based character offset.
pub fn parse_expr(src: &str) -> Result<Expr, (usize, String)> {
    let chars: Vec<char> = src.chars().collect();
    let mut p = ExprParser {
        c: &chars,
        i: 0,
        depth: 0,
    };
    let e = p.sum()?;
    p.skip_ws();
    if p.i < chars.len() {
        return Err((p.i, format!("unexpected '{}' in expression", chars[p.i])));
    }
    Ok(e)
}

/// The functions an expression may call (those [`Expr::eval`] knows).
pub const FUNCTIONS: [&str; 7] = ["cos", "sin", "tan", "tanh", "exp", "sqrt", "abs"];

/// Deepest nesting of parentheses, calls and unary minus signs in one
/// expression (the parser recurses on each).
pub const MAX_DEPTH: usize = 64;

struct ExprParser<'a> {
    c: &'a [char],
    i: usize,
    depth: usize,
}

impl ExprParser<'_> {
    /// Enters one nesting level at the current offset.
    fn enter(&mut self) -> Result<(), (usize, String)> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err((
                self.i,
                format!("expression nested deeper than {MAX_DEPTH} levels"),
            ));
        }
        Ok(())
    }

    fn skip_ws(&mut self) {
        while self.i < self.c.len() && self.c[self.i].is_whitespace() {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<char> {
        self.skip_ws();
        self.c.get(self.i).copied()
    }

    fn sum(&mut self) -> Result<Expr, (usize, String)> {
        let mut e = self.product()?;
        while let Some(op @ ('+' | '-')) = self.peek() {
            self.i += 1;
            let r = self.product()?;
            e = if op == '+' { e.add(&r) } else { e.sub(&r) };
        }
        Ok(e)
    }

    fn product(&mut self) -> Result<Expr, (usize, String)> {
        let mut e = self.unary()?;
        while let Some(op @ ('*' | '/')) = self.peek() {
            let at = self.i;
            self.i += 1;
            let r = self.unary()?;
            if op == '/' {
                if r.is_zero() {
                    return Err((at, "division by zero".into()));
                }
                e = e.div(&r);
            } else {
                e = e.mul(&r);
            }
        }
        Ok(e)
    }

    fn unary(&mut self) -> Result<Expr, (usize, String)> {
        if self.peek() == Some('-') {
            self.enter()?;
            self.i += 1;
            let e = self.unary()?.neg();
            self.depth -= 1;
            return Ok(e);
        }
        self.atom()
    }

    fn atom(&mut self) -> Result<Expr, (usize, String)> {
        let start = self.i;
        match self.peek() {
            None => Err((self.i, "expression ends too early".into())),
            Some('(') => {
                self.enter()?;
                self.i += 1;
                let e = self.sum()?;
                if self.peek() != Some(')') {
                    return Err((self.i, "expected ')'".into()));
                }
                self.i += 1;
                self.depth -= 1;
                Ok(e)
            }
            Some(ch) if ch.is_ascii_digit() || ch == '.' => {
                let s0 = self.i;
                while self.i < self.c.len()
                    && (self.c[self.i].is_ascii_digit()
                        || self.c[self.i] == '.'
                        || self.c[self.i] == 'e'
                        || ((self.c[self.i] == '-' || self.c[self.i] == '+')
                            && self.c[self.i - 1] == 'e'))
                {
                    self.i += 1;
                }
                let s: String = self.c[s0..self.i].iter().collect();
                s.parse::<f64>()
                    .map(Expr::num)
                    .map_err(|_| (s0, format!("bad number '{s}'")))
            }
            Some(ch) if ch.is_ascii_alphabetic() || ch == '_' => {
                let s0 = self.i;
                while self.i < self.c.len()
                    && (self.c[self.i].is_ascii_alphanumeric() || self.c[self.i] == '_')
                {
                    self.i += 1;
                }
                let name: String = self.c[s0..self.i].iter().collect();
                if self.peek() == Some('(') {
                    if !FUNCTIONS.contains(&name.as_str()) {
                        return Err((
                            s0,
                            format!(
                                "unknown function '{name}': expected one of {}",
                                FUNCTIONS.join(", ")
                            ),
                        ));
                    }
                    self.enter()?;
                    self.i += 1;
                    let a = self.sum()?;
                    if self.peek() != Some(')') {
                        return Err((self.i, "expected ')'".into()));
                    }
                    self.i += 1;
                    self.depth -= 1;
                    Ok(Expr::call(&name, a))
                } else {
                    Ok(Expr::sym(&name, SymKind::Param))
                }
            }
            Some(ch) => Err((
                start.max(self.i),
                format!("unexpected '{ch}' in expression"),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(n: &str) -> Expr {
        Expr::sym(n, SymKind::Param)
    }
    fn s(n: &str) -> Expr {
        Expr::sym(n, SymKind::Signal)
    }

    #[test]
    fn prints_like_the_paper() {
        let i = s("i");
        let e = s("U_m")
            .sub(&p("R_m").mul(&i))
            .sub(&p("L_m").mul(&i.der()))
            .sub(&p("k").mul(&s("w")));
        assert_eq!(e.to_string(), "U_m - R_m*i - L_m*d(i)/dt - k*w");
    }

    #[test]
    fn derivative_is_linear_and_keeps_constants_out() {
        let e = p("k").mul(&s("i")).add(&Expr::num(3.0)).der();
        assert_eq!(e.to_string(), "k*d(i)/dt");
        assert_eq!(s("i").der().der().to_string(), "d^2(i)/dt^2");
        assert_eq!(s("x").int().der().to_string(), "x");
        assert!(p("k").der().is_zero());
    }

    #[test]
    fn solves_linear_and_integral_forms() {
        // e - R*f = 0
        let eq = Expr::unknown("e").sub(&p("R").mul(&Expr::unknown("f")));
        let (f, how) = eq.solve_for("f").unwrap();
        assert_eq!(how, Solvability::Direct);
        assert_eq!(f.to_string(), "e/R");
        // e - I*d(f)/dt = 0 solved for f needs an integral
        let eq = Expr::unknown("e").sub(&p("I").mul(&Expr::unknown("f").der()));
        let (f, how) = eq.solve_for("f").unwrap();
        assert_eq!(how, Solvability::Integral);
        assert_eq!(f.to_string(), "1/I*int(e)");
        let (e, how) = eq.solve_for("e").unwrap();
        assert_eq!(how, Solvability::Direct);
        assert_eq!(e.to_string(), "I*d(f)/dt");
    }

    #[test]
    fn like_terms_cancel() {
        let e = p("a").mul(&s("x")).sub(&s("x").mul(&p("a")));
        assert!(e.is_zero());
        assert_eq!(e.to_string(), "0");
    }

    #[test]
    fn parses_and_evaluates_moduli() {
        let e = parse_expr("-2*a/b + cos(theta)").unwrap();
        let v = e
            .eval(&|n| match n {
                "a" => Some(3.0),
                "b" => Some(4.0),
                "theta" => Some(0.0),
                _ => None,
            })
            .unwrap();
        assert!((v - (-1.5 + 1.0)).abs() < 1e-12);
        assert!(parse_expr("a*").is_err());
        assert_eq!(parse_expr("a $ b").unwrap_err().0, 2);
    }

    #[test]
    fn nesting_is_limited_at_every_depth_and_kind() {
        // (((x))), -(-(x)), cos(cos(x)), ---x: accepted up to MAX_DEPTH, refused above
        type Nest = fn(usize) -> String;
        let kinds: [(&str, Nest); 4] = [
            ("parens", |n| format!("{}x{}", "(".repeat(n), ")".repeat(n))),
            ("minus", |n| format!("{}x", "-".repeat(n))),
            ("calls", |n| {
                format!("{}x{}", "cos(".repeat(n), ")".repeat(n))
            }),
            ("mixed", |n| {
                format!("{}x{}", "-(".repeat(n / 2), ")".repeat(n / 2))
            }),
        ];
        for (what, nest) in kinds {
            for n in [1, 2, MAX_DEPTH - 1, MAX_DEPTH] {
                assert!(parse_expr(&nest(n)).is_ok(), "{what} {n}");
            }
            for n in [MAX_DEPTH + 2, 1000, 200_000] {
                let (at, m) = parse_expr(&nest(n)).unwrap_err();
                assert!(m.contains("nested deeper"), "{what} {n}: {m}");
                // at the opener of level MAX_DEPTH + 1
                let src: Vec<char> = nest(n).chars().collect();
                let depth = src[..at].iter().filter(|&&c| c == '(' || c == '-').count();
                assert!(matches!(src[at], '(' | '-'), "{what} {n}: offset {at}");
                assert_eq!(depth, MAX_DEPTH, "{what} {n}: offset {at}");
            }
        }
    }

    #[test]
    fn only_known_functions_are_accepted() {
        for f in FUNCTIONS {
            assert!(parse_expr(&format!("2*{f}(x)")).is_ok(), "{f}");
        }
        for (src, at) in [
            ("foo(x)", 0),
            ("2*bar(x)", 2),
            ("a + cosh(x)", 4),
            ("d(x)", 0),
        ] {
            let (off, m) = parse_expr(src).unwrap_err();
            assert_eq!(off, at, "{src}: {m}");
            assert!(m.contains("unknown function"), "{src}: {m}");
        }
    }
}
