//! The line-based text format of bond graph models (documented in
//! `docs/bondgraph.md`). One statement per line, `#` starts a comment:
//!
//! ```text
//! model robucar_wheel
//! 1 electrical mechanical            # junctions: `0 NAME...` / `1 NAME...`
//! signal theta                       # known time-varying signals
//! Se U_m -> electrical               # one-port: KIND NAME [= EXPR] [(->|<-) NODE]
//! R R_m <- electrical
//! GY k electrical -> mechanical      # two-port: KIND NAME [= EXPR] [A (->|<-) B]
//! bond a -> b                        # bond between declared nodes (-> <- -f> <f- -e> <e-)
//! Df:i@electrical                    # detector: (Df|De):NAME@JUNCTION
//! ```
//!
//! Names may be used before they are declared. Every error is an
//! [`crate::Error::Input`] with the file, the 1-based line and column.

use super::expr::parse_expr;
use super::graph::{BondGraph, BondKind, DetectorKind, ElementKind, NodeId};
use crate::Error;
use std::path::Path;

/// A detector written as `Df:NAME@JUNCTION` or `De:NAME@JUNCTION`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DetectorSpec {
    pub kind: DetectorKind,
    pub name: String,
    pub junction: String,
}

/// Parses `Df:NAME@JUNCTION` / `De:NAME@JUNCTION`. The error carries the
/// 0-based character offset of the problem.
pub fn parse_detector_spec(spec: &str) -> Result<DetectorSpec, (usize, String)> {
    let kind = if spec.starts_with("Df:") {
        DetectorKind::Df
    } else if spec.starts_with("De:") {
        DetectorKind::De
    } else {
        return Err((
            0,
            format!("a detector is written Df:NAME@JUNCTION or De:NAME@JUNCTION, not '{spec}'"),
        ));
    };
    let rest = &spec[3..];
    let Some(at) = rest.find('@') else {
        return Err((
            spec.chars().count(),
            format!(
                "detector '{spec}' needs '@JUNCTION' (e.g. {}:{rest}@j1)",
                kind.keyword()
            ),
        ));
    };
    let name = &rest[..at];
    let junction = &rest[at + 1..];
    if !is_ident(name) {
        return Err((3, format!("bad detector name '{name}'")));
    }
    if !is_ident(junction) {
        return Err((
            3 + name.chars().count() + 1,
            format!("bad junction name '{junction}'"),
        ));
    }
    Ok(DetectorSpec {
        kind,
        name: name.to_string(),
        junction: junction.to_string(),
    })
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

struct Tok<'a> {
    text: &'a str,
    col: usize,
}

fn tokenize(line: &str) -> Vec<Tok<'_>> {
    let code = match line.find('#') {
        Some(i) => &line[..i],
        None => line,
    };
    let mut out = Vec::new();
    let mut start: Option<(usize, usize)> = None; // (byte, col)
    let mut col = 0;
    for (i, ch) in code.char_indices() {
        col += 1;
        if ch.is_whitespace() {
            if let Some((b, c)) = start.take() {
                out.push(Tok {
                    text: &code[b..i],
                    col: c,
                });
            }
        } else if start.is_none() {
            start = Some((i, col));
        }
    }
    if let Some((b, c)) = start {
        out.push(Tok {
            text: &code[b..],
            col: c,
        });
    }
    out
}

/// Direction and kind of a bond written between two names.
fn arrow(s: &str) -> Option<(bool, BondKind)> {
    Some(match s {
        "->" => (true, BondKind::Power),
        "<-" => (false, BondKind::Power),
        "-f>" => (true, BondKind::FlowActivated),
        "<f-" => (false, BondKind::FlowActivated),
        "-e>" => (true, BondKind::EffortActivated),
        "<e-" => (false, BondKind::EffortActivated),
        _ => return None,
    })
}

struct Pending {
    from: (String, usize),
    to: (String, usize),
    kind: BondKind,
    line: usize,
}

struct Parser<'p> {
    path: &'p Path,
    g: BondGraph,
    decl: Vec<(usize, usize)>, // per node: (line, col of its name)
    bonds: Vec<Pending>,
    detectors: Vec<(DetectorSpec, usize, usize)>,
    model_seen: bool,
}

impl Parser<'_> {
    fn err(&self, line: usize, column: usize, message: impl Into<String>) -> Error {
        Error::Input {
            path: self.path.to_path_buf(),
            line,
            column,
            message: message.into(),
        }
    }

    fn name<'t>(&self, t: &Tok<'t>, line: usize, what: &str) -> crate::Result<&'t str> {
        if is_ident(t.text) {
            Ok(t.text)
        } else {
            Err(self.err(
                line,
                t.col,
                format!(
                    "'{}' is not a valid {what} name (letters, digits, '_')",
                    t.text
                ),
            ))
        }
    }

    fn declare(
        &mut self,
        name: &str,
        kind: ElementKind,
        param: Option<super::expr::Expr>,
        line: usize,
        col: usize,
    ) -> crate::Result<NodeId> {
        let n = self
            .g
            .add_element(name, kind, param)
            .map_err(|e| self.err(line, col, e.message))?;
        self.g.elements[n].line = line;
        self.g.elements[n].column = col;
        self.decl.push((line, col));
        Ok(n)
    }

    fn statement(&mut self, toks: &[Tok<'_>], line: usize) -> crate::Result<()> {
        let head = &toks[0];
        let extra = |p: &Self, i: usize| -> crate::Result<()> {
            match toks.get(i) {
                Some(t) => Err(p.err(line, t.col, format!("unexpected '{}'", t.text))),
                None => Ok(()),
            }
        };
        match head.text {
            "model" => {
                if self.model_seen {
                    return Err(self.err(line, head.col, "`model` given twice"));
                }
                let Some(t) = toks.get(1) else {
                    return Err(self.err(line, head.col + 5, "`model` needs a name"));
                };
                self.g.name = self.name(t, line, "model")?.to_string();
                self.model_seen = true;
                extra(self, 2)
            }
            "signal" => {
                if toks.len() < 2 {
                    return Err(self.err(line, head.col + 6, "`signal` needs at least one name"));
                }
                for t in &toks[1..] {
                    let n = self.name(t, line, "signal")?.to_string();
                    if self.g.signals.contains(&n) {
                        return Err(self.err(line, t.col, format!("signal '{n}' declared twice")));
                    }
                    self.g.signals.push(n);
                }
                Ok(())
            }
            "0" | "1" => {
                let kind = ElementKind::from_keyword(head.text).expect("junction keyword");
                if toks.len() < 2 {
                    return Err(self.err(line, head.col + 1, "a junction needs a name"));
                }
                for t in &toks[1..] {
                    let n = self.name(t, line, "junction")?;
                    self.declare(n, kind, None, line, t.col)?;
                }
                Ok(())
            }
            "bond" => {
                let (Some(a), Some(ar), Some(b)) = (toks.get(1), toks.get(2), toks.get(3)) else {
                    return Err(self.err(line, head.col, "a bond is written `bond A -> B`"));
                };
                let Some((fwd, kind)) = arrow(ar.text) else {
                    return Err(self.err(
                        line,
                        ar.col,
                        format!("'{}' is not a bond arrow (-> <- -f> <f- -e> <e-)", ar.text),
                    ));
                };
                let an = (self.name(a, line, "node")?.to_string(), a.col);
                let bn = (self.name(b, line, "node")?.to_string(), b.col);
                let (from, to) = if fwd { (an, bn) } else { (bn, an) };
                self.bonds.push(Pending {
                    from,
                    to,
                    kind,
                    line,
                });
                extra(self, 4)
            }
            t if t.starts_with("Df:") || t.starts_with("De:") => {
                let spec =
                    parse_detector_spec(t).map_err(|(off, m)| self.err(line, head.col + off, m))?;
                self.detectors.push((spec, line, head.col));
                extra(self, 1)
            }
            kw => {
                let Some(kind) = ElementKind::from_keyword(kw) else {
                    return Err(self.err(
                        line,
                        head.col,
                        format!(
                            "unknown statement '{kw}': expected model, signal, 0, 1, bond, Se, Sf, MSe, MSf, R, C, I, TF, GY, MTF, MGY, Df:NAME@JUNCTION or De:NAME@JUNCTION"
                        ),
                    ));
                };
                self.element(kind, toks, line)
            }
        }
    }

    fn element(&mut self, kind: ElementKind, toks: &[Tok<'_>], line: usize) -> crate::Result<()> {
        let kw = toks[0].text;
        let Some(nt) = toks.get(1) else {
            return Err(self.err(line, toks[0].col + kw.len(), format!("{kw} needs a name")));
        };
        let name = self.name(nt, line, "element")?.to_string();
        let mut i = 2;
        let mut param = None;
        if toks.get(i).map(|t| t.text) == Some("=") {
            let Some(et) = toks.get(i + 1) else {
                return Err(self.err(
                    line,
                    toks[i].col + 1,
                    "'=' needs an expression (written without spaces)",
                ));
            };
            let e = parse_expr(et.text).map_err(|(off, m)| self.err(line, et.col + off, m))?;
            param = Some(e);
            i += 2;
        } else if kind.is_modulated() && !kind.is_source() {
            return Err(self.err(
                line,
                nt.col + name.len(),
                format!("{kw} '{name}' needs its modulus: {kw} {name} = EXPR ..."),
            ));
        }
        self.declare(&name, kind, param, line, nt.col)?;
        let rest = &toks[i..];
        if rest.is_empty() {
            return Ok(());
        }
        let arrow_at = |p: &Self, t: &Tok<'_>| -> crate::Result<bool> {
            match arrow(t.text) {
                Some((fwd, BondKind::Power)) => Ok(fwd),
                Some(_) => Err(p.err(
                    line,
                    t.col,
                    "activated bonds are written with `bond`, not on an element's line",
                )),
                None => Err(p.err(
                    line,
                    t.col,
                    format!("expected -> or <-, found '{}'", t.text),
                )),
            }
        };
        if kind.is_two_port() {
            let (Some(a), Some(ar), Some(b)) = (rest.first(), rest.get(1), rest.get(2)) else {
                return Err(self.err(
                    line,
                    rest[0].col,
                    format!("a two-port is connected as `{kw} {name} A -> B`"),
                ));
            };
            let fwd = arrow_at(self, ar)?;
            let an = (self.name(a, line, "node")?.to_string(), a.col);
            let bn = (self.name(b, line, "node")?.to_string(), b.col);
            let me = (name.clone(), nt.col);
            let (first, second) = if fwd { (an, bn) } else { (bn, an) };
            self.bonds.push(Pending {
                from: first,
                to: me.clone(),
                kind: BondKind::Power,
                line,
            });
            self.bonds.push(Pending {
                from: me,
                to: second,
                kind: BondKind::Power,
                line,
            });
            if let Some(t) = rest.get(3) {
                return Err(self.err(line, t.col, format!("unexpected '{}'", t.text)));
            }
        } else {
            let (Some(ar), Some(b)) = (rest.first(), rest.get(1)) else {
                return Err(self.err(
                    line,
                    rest[0].col,
                    format!(
                        "a one-port is connected as `{kw} {name} -> NODE` or `{kw} {name} <- NODE`"
                    ),
                ));
            };
            let fwd = arrow_at(self, ar)?;
            let bn = (self.name(b, line, "node")?.to_string(), b.col);
            let me = (name.clone(), nt.col);
            let (from, to) = if fwd { (me, bn) } else { (bn, me) };
            self.bonds.push(Pending {
                from,
                to,
                kind: BondKind::Power,
                line,
            });
            if let Some(t) = rest.get(2) {
                return Err(self.err(line, t.col, format!("unexpected '{}'", t.text)));
            }
        }
        Ok(())
    }

    fn finish(mut self) -> crate::Result<BondGraph> {
        let mut bond_pos = Vec::new();
        for p in std::mem::take(&mut self.bonds) {
            let resolve = |s: &Self, (n, c): &(String, usize)| {
                s.g.node(n)
                    .ok_or_else(|| s.err(p.line, *c, format!("'{n}' is not declared")))
            };
            let from = resolve(&self, &p.from)?;
            let to = resolve(&self, &p.to)?;
            let b = self.g.add_bond(from, to, p.kind);
            self.g.bonds[b].line = p.line;
            bond_pos.push((p.line, p.from.1.min(p.to.1)));
        }
        for (spec, line, col) in std::mem::take(&mut self.detectors) {
            let jcol = col + 3 + spec.name.chars().count() + 1;
            let Some(j) = self.g.node(&spec.junction) else {
                return Err(self.err(
                    line,
                    jcol,
                    format!("junction '{}' is not declared", spec.junction),
                ));
            };
            let d = self
                .g
                .add_detector(spec.kind, &spec.name, j)
                .map_err(|e| self.err(line, col, e.message))?;
            self.g.detectors[d].line = line;
        }
        self.g.order_by_lines();
        if let Err((node, bond, msg)) = self.g.check() {
            let (line, col) = match (node, bond) {
                (Some(n), _) => self.decl[n],
                (None, Some(b)) => bond_pos[b],
                (None, None) => (1, 1),
            };
            return Err(self.err(line, col, msg));
        }
        if let Err((n, msg)) = self.g.check_modulations() {
            let (line, col) = self.decl[n];
            return Err(self.err(line, col, msg));
        }
        Ok(self.g)
    }
}

/// Parses a model file's text; `path` names it in errors and gives the
/// default model name (its file stem).
pub fn parse_model(text: &str, path: &Path) -> crate::Result<BondGraph> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    let mut g = BondGraph::new(&stem);
    g.path = path.to_path_buf();
    let mut p = Parser {
        path,
        g,
        decl: Vec::new(),
        bonds: Vec::new(),
        detectors: Vec::new(),
        model_seen: false,
    };
    for (i, raw) in text.lines().enumerate() {
        let toks = tokenize(raw);
        if toks.is_empty() {
            continue;
        }
        p.statement(&toks, i + 1)?;
    }
    p.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> crate::Result<BondGraph> {
        parse_model(s, Path::new("t.bg"))
    }

    fn input_err(s: &str) -> (usize, usize, String) {
        match parse(s) {
            Err(Error::Input {
                line,
                column,
                message,
                ..
            }) => (line, column, message),
            other => panic!("expected an input error, got {other:?}"),
        }
    }

    #[test]
    fn parses_a_small_graph_with_forward_references() {
        let g = parse("Se U -> j\nR R <- j\n1 j\nDf:i@j\n").unwrap();
        assert_eq!(g.name, "t");
        assert_eq!(g.elements.len(), 3);
        assert_eq!(g.bonds.len(), 2);
        assert_eq!(g.detectors.len(), 1);
        let names: Vec<_> = g.components().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["U", "R", "D_f:i"]);
    }

    #[test]
    fn detector_order_follows_the_file() {
        let g = parse("1 j\nSe U -> j\nDf:i@j\nR R <- j\n").unwrap();
        let names: Vec<_> = g.components().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["U", "D_f:i", "R"]);
    }

    #[test]
    fn errors_point_at_line_and_column() {
        assert_eq!(input_err("1 j\nR R <- k\n").0, 2);
        assert_eq!(input_err("1 j\nR R <- k\n").1, 8);
        let (l, c, m) = input_err("1 j\nQ x\n");
        assert_eq!((l, c), (2, 1));
        assert!(m.contains("unknown statement"), "{m}");
        let (l, c, _) = input_err("1 j\n  R R <= j\n");
        assert_eq!((l, c), (2, 7));
        let (l, _, m) = input_err("0 j\nSe U -> j\nDf:x@j\n");
        assert_eq!(l, 3);
        assert!(m.contains("1-junction"), "{m}");
        let (l, c, m) = input_err("1 j\nR R = 2*+ <- j\n");
        assert_eq!(l, 2);
        assert!(c >= 7, "{c}");
        assert!(!m.is_empty());
    }

    #[test]
    fn arity_errors_name_the_element() {
        let (l, c, m) = input_err("1 a b\nR R <- a\nbond b -> R\n");
        assert_eq!((l, c), (2, 3));
        assert!(m.contains("'R'") && m.contains("one-port"), "{m}");
        let (l, _, m) = input_err("1 a b\nTF t\nbond a -> t\nbond b -> t\n");
        assert_eq!(l, 2);
        assert!(m.contains("two bonds"), "{m}");
    }

    #[test]
    fn modulated_elements_need_a_signal() {
        let (l, _, m) = input_err("1 a b\nMTF t = cos(q) a -> b\nSe U -> a\nR R <- b\n");
        assert_eq!(l, 2);
        assert!(m.contains("signal"), "{m}");
        assert!(parse("signal q\n1 a b\nMTF t = cos(q) a -> b\nSe U -> a\nR R <- b\n").is_ok());
    }

    #[test]
    fn detector_spec_syntax() {
        let s = parse_detector_spec("Df:v@mechanical").unwrap();
        assert_eq!(s.kind, DetectorKind::Df);
        assert_eq!(s.name, "v");
        assert_eq!(s.junction, "mechanical");
        assert!(parse_detector_spec("Df:v").is_err());
        assert!(parse_detector_spec("Dx:v@j").is_err());
        assert!(parse_detector_spec("De:1v@j").is_err());
    }
}
