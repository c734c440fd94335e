//! The bond graph data model: elements (sources, R, C, I, TF, GY and their
//! modulated forms, 0- and 1-junctions), power and activated bonds, and
//! detectors (De, Df) attached to junctions.
//!
//! Conventions (Karnopp, Margolis and Rosenberg): a bond's half-arrow points
//! from `from` to `to` (the direction of positive power). A two-port's first
//! port is the bond pointing into it, its second port the bond pointing out:
//! `TF m`: `e1 = m e2`, `f2 = m f1`; `GY r`: `e1 = r f2`, `e2 = r f1`.
//! A 0-junction has a common effort and its flows sum to zero, a 1-junction a
//! common flow and its efforts sum to zero, each bond signed `+` when it points
//! into the junction. A `De` detector measures a 0-junction's effort, a `Df`
//! detector a 1-junction's flow.

use super::expr::{Expr, SymKind};
use std::collections::BTreeSet;

pub type NodeId = usize;
pub type BondId = usize;

/// The kind of a bond graph node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ElementKind {
    Se,
    Sf,
    MSe,
    MSf,
    R,
    C,
    I,
    TF,
    GY,
    MTF,
    MGY,
    /// 0-junction (common effort).
    Zero,
    /// 1-junction (common flow).
    One,
}

impl ElementKind {
    pub fn keyword(self) -> &'static str {
        match self {
            ElementKind::Se => "Se",
            ElementKind::Sf => "Sf",
            ElementKind::MSe => "MSe",
            ElementKind::MSf => "MSf",
            ElementKind::R => "R",
            ElementKind::C => "C",
            ElementKind::I => "I",
            ElementKind::TF => "TF",
            ElementKind::GY => "GY",
            ElementKind::MTF => "MTF",
            ElementKind::MGY => "MGY",
            ElementKind::Zero => "0",
            ElementKind::One => "1",
        }
    }

    pub fn from_keyword(s: &str) -> Option<ElementKind> {
        Some(match s {
            "Se" => ElementKind::Se,
            "Sf" => ElementKind::Sf,
            "MSe" => ElementKind::MSe,
            "MSf" => ElementKind::MSf,
            "R" => ElementKind::R,
            "C" => ElementKind::C,
            "I" => ElementKind::I,
            "TF" => ElementKind::TF,
            "GY" => ElementKind::GY,
            "MTF" => ElementKind::MTF,
            "MGY" => ElementKind::MGY,
            "0" => ElementKind::Zero,
            "1" => ElementKind::One,
            _ => return None,
        })
    }

    pub fn is_junction(self) -> bool {
        matches!(self, ElementKind::Zero | ElementKind::One)
    }

    pub fn is_effort_source(self) -> bool {
        matches!(self, ElementKind::Se | ElementKind::MSe)
    }

    pub fn is_flow_source(self) -> bool {
        matches!(self, ElementKind::Sf | ElementKind::MSf)
    }

    pub fn is_source(self) -> bool {
        self.is_effort_source() || self.is_flow_source()
    }

    pub fn is_storage(self) -> bool {
        matches!(self, ElementKind::C | ElementKind::I)
    }

    pub fn is_transformer(self) -> bool {
        matches!(self, ElementKind::TF | ElementKind::MTF)
    }

    pub fn is_gyrator(self) -> bool {
        matches!(self, ElementKind::GY | ElementKind::MGY)
    }

    pub fn is_two_port(self) -> bool {
        self.is_transformer() || self.is_gyrator()
    }

    pub fn is_one_port(self) -> bool {
        !self.is_junction() && !self.is_two_port()
    }

    pub fn is_modulated(self) -> bool {
        matches!(
            self,
            ElementKind::MSe | ElementKind::MSf | ElementKind::MTF | ElementKind::MGY
        )
    }
}

/// A node of the graph: an element or a junction.
#[derive(Debug, Clone)]
pub struct Element {
    pub name: String,
    pub kind: ElementKind,
    /// The parameter (R, C, I), modulus (TF, GY) or value (sources); every
    /// identifier in it is a [`SymKind::Param`] as parsed. Zero for junctions.
    pub param: Expr,
    /// Whether `param` was given explicitly (`= EXPR`) rather than defaulting
    /// to the element's name.
    pub explicit_param: bool,
    /// 1-based line of the declaration (0 when built in code).
    pub line: usize,
    /// 1-based column of the name in its declaration (0 when built in code).
    pub column: usize,
    /// Declaration order among elements and detectors (component order).
    pub seq: usize,
}

/// Power bond, or an activated bond that carries only one of its variables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BondKind {
    Power,
    /// Carries the effort of the 0-junction at its tail; no flow back.
    EffortActivated,
    /// Carries the flow of the 1-junction at its tail; no effort back.
    FlowActivated,
}

#[derive(Debug, Clone)]
pub struct Bond {
    pub from: NodeId,
    pub to: NodeId,
    pub kind: BondKind,
    pub line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DetectorKind {
    De,
    Df,
}

impl DetectorKind {
    pub fn keyword(self) -> &'static str {
        match self {
            DetectorKind::De => "De",
            DetectorKind::Df => "Df",
        }
    }
}

/// A sensor of a junction's common variable. In the diagnosis it is dualized
/// into a signal source (SSe / SSf) of that variable.
#[derive(Debug, Clone)]
pub struct Detector {
    pub kind: DetectorKind,
    /// The measured signal's name (a symbol in the ARRs).
    pub name: String,
    pub junction: NodeId,
    pub line: usize,
    pub seq: usize,
}

impl Detector {
    /// The component name used in the fault signature matrix: `D_f:i`, `D_e:p`.
    pub fn component_name(&self) -> String {
        match self.kind {
            DetectorKind::De => format!("D_e:{}", self.name),
            DetectorKind::Df => format!("D_f:{}", self.name),
        }
    }
}

/// What a row of the fault signature matrix refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ComponentRef {
    Element(NodeId),
    Detector(usize),
}

#[derive(Debug, Clone, Default)]
pub struct BondGraph {
    pub name: String,
    /// The model file it was parsed from (empty when built in code): errors
    /// about a declared element name it, the line and the column.
    pub path: std::path::PathBuf,
    pub elements: Vec<Element>,
    pub bonds: Vec<Bond>,
    pub detectors: Vec<Detector>,
    /// Declared time-varying known signals (e.g. a modulating angle).
    pub signals: Vec<String>,
    next_seq: usize,
}

impl BondGraph {
    pub fn new(name: &str) -> BondGraph {
        BondGraph {
            name: name.to_string(),
            ..Default::default()
        }
    }

    /// An error about node `n`: located at its declaration
    /// ([`crate::Error::Input`], exit code 2) when the graph was parsed from
    /// a file, else [`crate::Error::Analysis`] naming the model.
    pub fn error_at(&self, n: NodeId, message: String) -> crate::Error {
        match self.elements.get(n) {
            Some(e) if e.line > 0 && !self.path.as_os_str().is_empty() => crate::Error::Input {
                path: self.path.clone(),
                line: e.line,
                column: e.column.max(1),
                message,
            },
            _ => self.analysis_error(message),
        }
    }

    /// An error of the analysis that no element locates:
    /// [`crate::Error::Analysis`] naming this model.
    pub fn analysis_error(&self, message: String) -> crate::Error {
        crate::Error::Analysis {
            model: self.name.clone(),
            message,
        }
    }

    /// [`BondGraph::error_at`] the first of `names` that is a node.
    pub fn error_at_name(&self, names: &[String], message: String) -> crate::Error {
        match names.iter().find_map(|n| self.node(n)) {
            Some(n) => self.error_at(n, message),
            None => self.analysis_error(message),
        }
    }

    pub fn node(&self, name: &str) -> Option<NodeId> {
        self.elements.iter().position(|e| e.name == name)
    }

    pub fn kind(&self, n: NodeId) -> ElementKind {
        self.elements[n].kind
    }

    pub fn name_of(&self, n: NodeId) -> &str {
        &self.elements[n].name
    }

    /// Adds an element or junction; `param` defaults to the element's name.
    pub fn add_element(
        &mut self,
        name: &str,
        kind: ElementKind,
        param: Option<Expr>,
    ) -> Result<NodeId, crate::Invalid> {
        if self.node(name).is_some() {
            return Err(crate::Invalid::new(
                name,
                format!("'{name}' is already declared"),
            ));
        }
        let explicit_param = param.is_some();
        let param = if kind.is_junction() {
            Expr::zero()
        } else {
            param.unwrap_or_else(|| Expr::sym(name, SymKind::Param))
        };
        let seq = self.next_seq;
        self.next_seq += 1;
        self.elements.push(Element {
            name: name.to_string(),
            kind,
            param,
            explicit_param,
            line: 0,
            column: 0,
            seq,
        });
        Ok(self.elements.len() - 1)
    }

    pub fn add_bond(&mut self, from: NodeId, to: NodeId, kind: BondKind) -> BondId {
        self.bonds.push(Bond {
            from,
            to,
            kind,
            line: 0,
        });
        self.bonds.len() - 1
    }

    /// Attaches a detector; checks the junction kind (`De` on a 0-junction,
    /// `Df` on a 1-junction) and that the name is new.
    pub fn add_detector(
        &mut self,
        kind: DetectorKind,
        name: &str,
        junction: NodeId,
    ) -> Result<usize, crate::Invalid> {
        if self.detectors.iter().any(|d| d.name == name) {
            return Err(crate::Invalid::new(
                name,
                format!("a detector named '{name}' already exists"),
            ));
        }
        let jk = self.kind(junction);
        let jname = self.name_of(junction).to_string();
        match (kind, jk) {
            (DetectorKind::De, ElementKind::Zero) | (DetectorKind::Df, ElementKind::One) => {}
            (DetectorKind::De, _) => {
                return Err(crate::Invalid::new(name, format!(
                    "De:{name} measures a common effort and must be attached to a 0-junction; '{jname}' is not one"
                )))
            }
            (DetectorKind::Df, _) => {
                return Err(crate::Invalid::new(name, format!(
                    "Df:{name} measures a common flow and must be attached to a 1-junction; '{jname}' is not one"
                )))
            }
        }
        if self.constant_parameter_names().contains(name) {
            return Err(crate::Invalid::new(name, format!(
                "detector name '{name}' is already a parameter or source name; the measured signal needs its own name"
            )));
        }
        let seq = self.next_seq;
        self.next_seq += 1;
        self.detectors.push(Detector {
            kind,
            name: name.to_string(),
            junction,
            line: 0,
            seq,
        });
        Ok(self.detectors.len() - 1)
    }

    /// Removes a detector by name (`i`, `Df:i` or `D_f:i`); false if none.
    pub fn remove_detector(&mut self, name: &str) -> bool {
        let bare = name
            .strip_prefix("Df:")
            .or_else(|| name.strip_prefix("De:"))
            .or_else(|| name.strip_prefix("D_f:"))
            .or_else(|| name.strip_prefix("D_e:"))
            .unwrap_or(name);
        let before = self.detectors.len();
        self.detectors.retain(|d| d.name != bare);
        self.detectors.len() != before
    }

    /// Renumbers the declaration order of elements and detectors by source
    /// line (elements first on a shared line), so that components follow the
    /// model file; later additions go after them.
    pub(super) fn order_by_lines(&mut self) {
        let mut keys: Vec<(usize, usize, usize)> = self
            .elements
            .iter()
            .enumerate()
            .map(|(i, e)| (e.line, 0, i))
            .chain(
                self.detectors
                    .iter()
                    .enumerate()
                    .map(|(i, d)| (d.line, 1, i)),
            )
            .collect();
        keys.sort();
        for (seq, (_, what, i)) in keys.into_iter().enumerate() {
            if what == 0 {
                self.elements[i].seq = seq;
            } else {
                self.detectors[i].seq = seq;
            }
        }
        self.next_seq = self.elements.len() + self.detectors.len();
    }

    /// The node at the other end of bond `b` from `n`.
    pub fn other_end(&self, b: BondId, n: NodeId) -> NodeId {
        let bond = &self.bonds[b];
        if bond.from == n {
            bond.to
        } else {
            bond.from
        }
    }

    /// Every bond touching `n`, in bond order.
    pub fn bonds_at(&self, n: NodeId) -> Vec<BondId> {
        (0..self.bonds.len())
            .filter(|&b| self.bonds[b].from == n || self.bonds[b].to == n)
            .collect()
    }

    /// The bonds that take part in `n`'s own equations: all its bonds except
    /// activated bonds whose tail is `n` (they only read `n`'s variable).
    pub fn counted_bonds_at(&self, n: NodeId) -> Vec<BondId> {
        self.bonds_at(n)
            .into_iter()
            .filter(|&b| self.bonds[b].kind == BondKind::Power || self.bonds[b].to == n)
            .collect()
    }

    /// The two ports of a two-port: (bond into it, bond out of it).
    pub fn ports(&self, n: NodeId) -> (BondId, BondId) {
        let bs = self.bonds_at(n);
        let a = bs.iter().copied().find(|&b| self.bonds[b].to == n);
        let z = bs.iter().copied().find(|&b| self.bonds[b].from == n);
        (
            a.expect("validated two-port"),
            z.expect("validated two-port"),
        )
    }

    /// Detectors attached to junction `n`.
    pub fn detectors_at(&self, n: NodeId) -> Vec<usize> {
        (0..self.detectors.len())
            .filter(|&d| self.detectors[d].junction == n)
            .collect()
    }

    /// Every identifier in the parameters of unmodulated elements, and the
    /// names of sources: the symbols a measured signal must not reuse.
    pub fn constant_parameter_names(&self) -> BTreeSet<String> {
        self.elements
            .iter()
            .filter(|e| !e.kind.is_modulated())
            .flat_map(|e| e.param.symbols(SymKind::Param))
            .collect()
    }

    /// Names of the known time-varying signals: declared signals, measured
    /// signals (detectors) and the values of sources given without `= EXPR`.
    pub fn signal_names(&self) -> BTreeSet<String> {
        let mut s: BTreeSet<String> = self.signals.iter().cloned().collect();
        s.extend(self.detectors.iter().map(|d| d.name.clone()));
        s.extend(
            self.elements
                .iter()
                .filter(|e| e.kind.is_source() && !e.explicit_param)
                .map(|e| e.name.clone()),
        );
        s
    }

    /// `n`'s parameter with signals classified as [`SymKind::Signal`].
    pub fn classified_param(&self, n: NodeId) -> Expr {
        let sig = self.signal_names();
        self.elements[n].param.map(&mut |name, kind| {
            (kind == SymKind::Param && sig.contains(name)).then(|| Expr::sym(name, SymKind::Signal))
        })
    }

    /// The components of the fault signature matrix, in declaration order:
    /// every element that is not a junction, and every detector.
    pub fn components(&self) -> Vec<(String, ComponentRef)> {
        let mut v: Vec<(usize, String, ComponentRef)> = self
            .elements
            .iter()
            .enumerate()
            .filter(|(_, e)| !e.kind.is_junction())
            .map(|(i, e)| (e.seq, e.name.clone(), ComponentRef::Element(i)))
            .chain(
                self.detectors
                    .iter()
                    .enumerate()
                    .map(|(i, d)| (d.seq, d.component_name(), ComponentRef::Detector(i))),
            )
            .collect();
        v.sort_by_key(|(s, _, _)| *s);
        v.into_iter().map(|(_, n, r)| (n, r)).collect()
    }

    /// Structural checks: arity of every element, orientation of two-ports,
    /// activated bonds leaving a junction of the right kind. Returns the
    /// offending node (or bond) with a message.
    pub fn check(&self) -> Result<(), (Option<NodeId>, Option<BondId>, String)> {
        for (b, bond) in self.bonds.iter().enumerate() {
            if bond.from == bond.to {
                return Err((
                    None,
                    Some(b),
                    format!("bond from '{}' to itself", self.name_of(bond.from)),
                ));
            }
            let tail = self.kind(bond.from);
            match bond.kind {
                BondKind::Power => {}
                BondKind::EffortActivated if tail != ElementKind::Zero => {
                    return Err((
                        None,
                        Some(b),
                        format!(
                            "an effort-activated bond must leave a 0-junction; '{}' is not one",
                            self.name_of(bond.from)
                        ),
                    ))
                }
                BondKind::FlowActivated if tail != ElementKind::One => {
                    return Err((
                        None,
                        Some(b),
                        format!(
                            "a flow-activated bond must leave a 1-junction; '{}' is not one",
                            self.name_of(bond.from)
                        ),
                    ))
                }
                _ => {}
            }
            if bond.kind != BondKind::Power && self.kind(bond.to).is_source() {
                return Err((
                    None,
                    Some(b),
                    format!(
                        "an activated bond cannot end on the source '{}'",
                        self.name_of(bond.to)
                    ),
                ));
            }
        }
        for (n, e) in self.elements.iter().enumerate() {
            let bs = self.bonds_at(n);
            let what = format!("{} '{}'", e.kind.keyword(), e.name);
            if e.kind.is_junction() {
                if bs.is_empty() {
                    return Err((Some(n), None, format!("junction '{}' has no bonds", e.name)));
                }
            } else if e.kind.is_two_port() {
                let ins = bs.iter().filter(|&&b| self.bonds[b].to == n).count();
                let outs = bs.len() - ins;
                if bs.len() != 2 || ins != 1 || outs != 1 {
                    return Err((
                        Some(n),
                        None,
                        format!(
                            "{what} needs exactly two bonds, one pointing into it and one out of it (has {ins} in, {outs} out)"
                        ),
                    ));
                }
            } else if bs.len() != 1 {
                return Err((
                    Some(n),
                    None,
                    format!(
                        "{what} is a one-port and needs exactly one bond (has {})",
                        bs.len()
                    ),
                ));
            }
        }
        if !self.elements.iter().any(|e| !e.kind.is_junction()) {
            return Err((None, None, "the model has no elements".into()));
        }
        Ok(())
    }

    /// A modulated element given an explicit expression must name a signal
    /// (a model-file check: a what-if that removes a detector may leave a
    /// modulus naming the no longer measured signal, which is then constant).
    pub fn check_modulations(&self) -> Result<(), (NodeId, String)> {
        let sig = self.signal_names();
        for (n, e) in self.elements.iter().enumerate() {
            if e.kind.is_modulated()
                && e.explicit_param
                && !e
                    .param
                    .symbols(SymKind::Param)
                    .iter()
                    .any(|s| sig.contains(s))
            {
                return Err((
                    n,
                    format!(
                        "{} '{}' is modulated but its expression '{}' names no signal (declare it with `signal`)",
                        e.kind.keyword(),
                        e.name,
                        e.param
                    ),
                ));
            }
        }
        Ok(())
    }
}
