//! Causality assignment: the Sequential Causality Assignment Procedure (SCAP,
//! Karnopp and Rosenberg), in preferred integral causality (the simulation
//! model) or preferred derivative causality, and the diagnostic variant of
//! Ould-Bouamama et al. (2003) used by the seed paper's section 3.5, where
//! every detector is dualized into a signal source (SSe on a 0-junction, SSf
//! on a 1-junction) that imposes its junction's common variable.
//!
//! SCAP, as implemented by [`assign_causality`]:
//! 1. fixed causalities: sources (Se imposes effort, Sf imposes flow) and
//!    activated bonds; in the diagnostic variant the dualized detectors next;
//!    each followed by propagation through junctions and two-ports;
//! 2. storage elements (C, I) in their preferred causality, with propagation;
//!    one forced the other way by propagation is a dependent storage;
//! 3. resistors, not yet causal, in resistance causality (`e = R f`), with
//!    propagation;
//! 4. any bond still open (e.g. between junctions), arbitrarily, with propagation.
//!
//! Constraints: a 0-junction has exactly one bond imposing its effort, a
//! 1-junction exactly one bond imposing its flow; a TF passes effort through
//! (one port receives it, the other imposes it); a GY imposes effort on both
//! ports or on neither. A violation is a causal conflict: an error naming the
//! elements in the physical model, a recorded over/under-determination in the
//! diagnostic one (where a junction with a dualized detector and no other
//! determiner is exactly where an ARR comes from).

use super::graph::{BondGraph, BondId, BondKind, ElementKind, NodeId};
use crate::Error;
use std::collections::{BTreeSet, VecDeque};

/// Which causality storage elements should get when free to choose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preference {
    Integral,
    Derivative,
}

/// The causality a storage element ended with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageCausality {
    /// `I`: flow from momentum, `C`: effort from displacement (a state).
    Integral,
    /// `I`: `e = I df/dt`, `C`: `f = C de/dt`.
    Derivative,
}

/// A causally augmented bond graph.
#[derive(Debug, Clone)]
pub struct CausalAssignment {
    pub preference: Preference,
    /// Whether detectors were dualized into signal sources.
    pub dualized: bool,
    /// Per bond, the node that imposes its effort (the other end imposes the
    /// flow). Only the diagnostic variant may leave a bond open (`None`).
    pub effort_from: Vec<Option<NodeId>>,
    /// Every storage element with its final causality, in declaration order.
    pub storage: Vec<(NodeId, StorageCausality)>,
    /// Diagnostic variant only: junctions or two-ports that ended over- or
    /// under-determined, described in words.
    pub notes: Vec<String>,
}

impl CausalAssignment {
    /// The causality of storage element `n`, if it is one.
    pub fn storage_causality(&self, n: NodeId) -> Option<StorageCausality> {
        self.storage.iter().find(|(m, _)| *m == n).map(|(_, c)| *c)
    }

    /// Whether node `n` imposes the effort of bond `b`.
    pub fn imposes_effort(&self, b: BondId, n: NodeId) -> bool {
        self.effort_from[b] == Some(n)
    }
}

/// SCAP on the physical model (detectors are passive taps). A causal conflict
/// is an error naming the elements involved, located at the element or
/// junction where it shows ([`BondGraph::error_at`]: file, line and column
/// for a parsed model).
pub fn assign_causality(g: &BondGraph, preference: Preference) -> crate::Result<CausalAssignment> {
    Scap::new(g, preference, false).run()
}

/// SCAP in preferred derivative causality with every detector dualized into
/// a signal source (the diagnostic bond graph of the seed paper's Fig. 7).
/// Over- and under-determined junctions are recorded in `notes`, not errors.
pub fn assign_diagnostic_causality(g: &BondGraph) -> crate::Result<CausalAssignment> {
    Scap::new(g, Preference::Derivative, true).run()
}

struct Scap<'a> {
    g: &'a BondGraph,
    pref: Preference,
    dual: bool,
    ef: Vec<Option<NodeId>>,
    /// Number of dualized detectors at each node.
    sensors: Vec<usize>,
    counted: Vec<Vec<BondId>>,
    queue: VecDeque<NodeId>,
    notes: Vec<String>,
    noted: BTreeSet<NodeId>,
}

enum Outcome {
    Ok,
    Conflict(String),
}

impl<'a> Scap<'a> {
    fn new(g: &'a BondGraph, pref: Preference, dual: bool) -> Self {
        let n = g.elements.len();
        let mut sensors = vec![0; n];
        if dual {
            for d in &g.detectors {
                sensors[d.junction] += 1;
            }
        }
        Scap {
            g,
            pref,
            dual,
            ef: vec![None; g.bonds.len()],
            sensors,
            counted: (0..n).map(|i| g.counted_bonds_at(i)).collect(),
            queue: VecDeque::new(),
            notes: Vec::new(),
            noted: BTreeSet::new(),
        }
    }

    fn name(&self, n: NodeId) -> &str {
        self.g.name_of(n)
    }

    fn set(&mut self, b: BondId, n: NodeId) {
        if self.ef[b].is_none() {
            self.ef[b] = Some(n);
            self.queue.push_back(self.g.bonds[b].from);
            self.queue.push_back(self.g.bonds[b].to);
        }
    }

    fn conflict(&mut self, at: NodeId, msg: String) -> crate::Result<()> {
        if self.dual {
            if self.noted.insert(at) {
                self.notes.push(msg);
            }
            Ok(())
        } else {
            Err(self.g.error_at(at, msg))
        }
    }

    fn propagate(&mut self) -> crate::Result<()> {
        while let Some(n) = self.queue.pop_front() {
            if let Outcome::Conflict(m) = self.rule(n) {
                self.conflict(n, m)?;
            }
        }
        Ok(())
    }

    /// Whether bond `b` imposes the common variable of junction `j`.
    fn imposes_common(&self, j: NodeId, b: BondId) -> Option<bool> {
        let from = self.ef[b]?;
        Some(match self.g.kind(j) {
            ElementKind::Zero => from != j,
            _ => from == j,
        })
    }

    fn rule(&mut self, n: NodeId) -> Outcome {
        let kind = self.g.kind(n);
        match kind {
            k if k.is_source() => {
                let b = self.g.bonds_at(n)[0];
                let want = if k.is_effort_source() {
                    n
                } else {
                    self.g.other_end(b, n)
                };
                match self.ef[b] {
                    None => {
                        self.set(b, want);
                        Outcome::Ok
                    }
                    Some(x) if x == want => Outcome::Ok,
                    Some(_) => {
                        let other = self.g.other_end(b, n);
                        let var = if k.is_effort_source() {
                            "effort"
                        } else {
                            "flow"
                        };
                        let by = self.determiners(other, b);
                        Outcome::Conflict(format!(
                            "causal conflict: {} '{}' must impose the {var} on '{}', which is already imposed by {}",
                            k.keyword(),
                            self.name(n),
                            self.name(other),
                            by
                        ))
                    }
                }
            }
            k if k.is_two_port() => {
                let (pa, pb) = self.g.ports(n);
                let through = k.is_transformer();
                match (self.ef[pa], self.ef[pb]) {
                    (Some(a), None) => {
                        let a_from_me = a == n;
                        // TF: exactly one port gets its effort from the TF; GY: both or none.
                        let b_from_me = if through { !a_from_me } else { a_from_me };
                        let v = if b_from_me {
                            n
                        } else {
                            self.g.other_end(pb, n)
                        };
                        self.set(pb, v);
                        Outcome::Ok
                    }
                    (None, Some(b)) => {
                        let b_from_me = b == n;
                        let a_from_me = if through { !b_from_me } else { b_from_me };
                        let v = if a_from_me {
                            n
                        } else {
                            self.g.other_end(pa, n)
                        };
                        self.set(pa, v);
                        Outcome::Ok
                    }
                    (Some(a), Some(b)) => {
                        let (am, bm) = (a == n, b == n);
                        let ok = if through { am != bm } else { am == bm };
                        if ok {
                            Outcome::Ok
                        } else {
                            let (x, y) = (self.g.other_end(pa, n), self.g.other_end(pb, n));
                            let how = match (through, am) {
                                (true, true) => "would impose the effort on both ports",
                                (true, false) => "would receive the effort on both ports",
                                (false, true) => {
                                    "would impose the effort on port 1 but not on port 2"
                                }
                                (false, false) => {
                                    "would impose the effort on port 2 but not on port 1"
                                }
                            };
                            Outcome::Conflict(format!(
                                "causal conflict at {} '{}' (between '{}' and '{}'): it {how}",
                                k.keyword(),
                                self.name(n),
                                self.name(x),
                                self.name(y)
                            ))
                        }
                    }
                    (None, None) => Outcome::Ok,
                }
            }
            ElementKind::Zero | ElementKind::One => self.junction_rule(n),
            _ => Outcome::Ok,
        }
    }

    /// The neighbours of junction `j` that impose its common variable (except via `skip`).
    fn determiners(&self, j: NodeId, skip: BondId) -> String {
        if !self.g.kind(j).is_junction() {
            return format!("'{}'", self.name(j));
        }
        let mut v: Vec<String> = self.counted[j]
            .iter()
            .filter(|&&b| b != skip && self.imposes_common(j, b) == Some(true))
            .map(|&b| format!("'{}'", self.name(self.g.other_end(b, j))))
            .collect();
        if self.sensors[j] > 0 {
            v.push("a detector".into());
        }
        if v.is_empty() {
            "its neighbours".into()
        } else {
            v.join(" and ")
        }
    }

    fn junction_rule(&mut self, j: NodeId) -> Outcome {
        let bonds = self.counted[j].clone();
        let mut imposers = Vec::new();
        let mut open = Vec::new();
        for &b in &bonds {
            match self.imposes_common(j, b) {
                Some(true) => imposers.push(b),
                Some(false) => {}
                None => open.push(b),
            }
        }
        let zero = self.g.kind(j) == ElementKind::Zero;
        let (var, jk) = if zero {
            ("effort", "0-junction")
        } else {
            ("flow", "1-junction")
        };
        let receive = |s: &Self, b: BondId| if zero { j } else { s.g.other_end(b, j) };
        let impose = |s: &Self, b: BondId| if zero { s.g.other_end(b, j) } else { j };
        let det = imposers.len() + self.sensors[j];
        if det >= 1 {
            for b in open {
                let v = receive(self, b);
                self.set(b, v);
            }
            if det >= 2 {
                let names: Vec<String> = imposers
                    .iter()
                    .map(|&b| format!("'{}'", self.name(self.g.other_end(b, j))))
                    .collect();
                let who = match (names.len(), self.sensors[j]) {
                    (_, 0) => names.join(" and "),
                    (0, _) => "several detectors".into(),
                    _ => format!("{} and a detector", names.join(" and ")),
                };
                return Outcome::Conflict(format!(
                    "causal conflict at {jk} '{}': {who} all impose its {var}",
                    self.name(j)
                ));
            }
            return Outcome::Ok;
        }
        match open.len() {
            1 => {
                let v = impose(self, open[0]);
                self.set(open[0], v);
                Outcome::Ok
            }
            0 => {
                let names: Vec<String> = bonds
                    .iter()
                    .map(|&b| format!("'{}'", self.name(self.g.other_end(b, j))))
                    .collect();
                let why = if names.is_empty() {
                    "it has no bond that could: an activated bond leaving it only reads it".into()
                } else {
                    format!("every neighbour, {}, needs it imposed", names.join(", "))
                };
                Outcome::Conflict(format!(
                    "causal conflict at {jk} '{}': nothing can impose its {var} ({why})",
                    self.name(j),
                ))
            }
            _ => Outcome::Ok,
        }
    }

    fn run(mut self) -> crate::Result<CausalAssignment> {
        let g = self.g;
        // a graph built in code may not have been through the parser's checks
        g.check().map_err(|(_, _, m)| Error::Analysis {
            model: g.name.clone(),
            message: m,
        })?;
        // 1. fixed causalities
        for (b, bond) in g.bonds.iter().enumerate() {
            match bond.kind {
                BondKind::Power => {}
                BondKind::FlowActivated => self.set(b, bond.to),
                BondKind::EffortActivated => self.set(b, bond.from),
            }
        }
        self.propagate()?;
        for n in 0..g.elements.len() {
            if g.kind(n).is_source() {
                self.queue.push_back(n);
                self.propagate()?;
            }
        }
        if self.dual {
            for d in &g.detectors {
                self.queue.push_back(d.junction);
                self.propagate()?;
            }
        }
        // 2. storage elements in preferred causality
        for n in 0..g.elements.len() {
            let k = g.kind(n);
            if !k.is_storage() {
                continue;
            }
            let b = g.bonds_at(n)[0];
            if self.ef[b].is_some() {
                continue;
            }
            let other = g.other_end(b, n);
            // I in integral causality receives effort; C in integral causality imposes it.
            let from_me = match (k, self.pref) {
                (ElementKind::I, Preference::Integral) => false,
                (ElementKind::I, Preference::Derivative) => true,
                (_, Preference::Integral) => true,
                (_, Preference::Derivative) => false,
            };
            self.set(b, if from_me { n } else { other });
            self.propagate()?;
        }
        // 3. resistors in resistance causality
        for n in 0..g.elements.len() {
            if g.kind(n) == ElementKind::R {
                let b = g.bonds_at(n)[0];
                if self.ef[b].is_none() {
                    self.set(b, n);
                    self.propagate()?;
                }
            }
        }
        // 4. anything left open
        if !self.dual {
            for b in 0..g.bonds.len() {
                if self.ef[b].is_none() {
                    self.set(b, g.bonds[b].from);
                    self.propagate()?;
                }
            }
        }
        // final check of every constraint
        for n in 0..g.elements.len() {
            if let Outcome::Conflict(m) = self.rule(n) {
                self.conflict(n, m)?;
            }
        }
        let storage = (0..g.elements.len())
            .filter(|&n| g.kind(n).is_storage())
            .filter_map(|n| {
                let b = g.bonds_at(n)[0];
                let from_me = self.ef[b]? == n;
                let integral = match g.kind(n) {
                    ElementKind::I => !from_me,
                    _ => from_me,
                };
                Some((
                    n,
                    if integral {
                        StorageCausality::Integral
                    } else {
                        StorageCausality::Derivative
                    },
                ))
            })
            .collect();
        Ok(CausalAssignment {
            preference: self.pref,
            dualized: self.dual,
            effort_from: self.ef,
            storage,
            notes: self.notes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bondgraph::parse::parse_model;
    use std::path::Path;

    fn g(s: &str) -> BondGraph {
        parse_model(s, Path::new("t.bg")).unwrap()
    }

    fn storage(ca: &CausalAssignment, g: &BondGraph, name: &str) -> StorageCausality {
        ca.storage_causality(g.node(name).unwrap()).unwrap()
    }

    const RLC: &str = "1 j\nSe V -> j\nR R <- j\nI L <- j\nC C <- j\n";

    #[test]
    fn series_rlc_integral_and_derivative() {
        let m = g(RLC);
        let ca = assign_causality(&m, Preference::Integral).unwrap();
        assert_eq!(storage(&ca, &m, "L"), StorageCausality::Integral);
        assert_eq!(storage(&ca, &m, "C"), StorageCausality::Integral);
        // the inductor imposes the loop current
        let j = m.node("j").unwrap();
        let lb = m.bonds_at(m.node("L").unwrap())[0];
        assert!(ca.imposes_effort(lb, j));
        let ca = assign_causality(&m, Preference::Derivative).unwrap();
        assert_eq!(storage(&ca, &m, "L"), StorageCausality::Derivative);
        assert_eq!(storage(&ca, &m, "C"), StorageCausality::Derivative);
    }

    #[test]
    fn rigidly_coupled_inertias_give_one_dependent_storage() {
        let m = g("1 j\nSe F -> j\nI m1 <- j\nI m2 <- j\n");
        let ca = assign_causality(&m, Preference::Integral).unwrap();
        assert_eq!(storage(&ca, &m, "m1"), StorageCausality::Integral);
        assert_eq!(storage(&ca, &m, "m2"), StorageCausality::Derivative);
    }

    #[test]
    fn two_effort_sources_on_a_zero_junction_conflict() {
        let m = g("0 j\nSe E1 -> j\nSe E2 -> j\nR R <- j\n");
        let e = assign_causality(&m, Preference::Integral).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("E1") && s.contains("E2") && s.contains("'j'"),
            "{s}"
        );
    }

    #[test]
    fn dualized_detectors_fix_their_junctions() {
        let m = g(&format!("{RLC}Df:i@j\n"));
        let ca = assign_diagnostic_causality(&m).unwrap();
        // every bond of j receives the measured flow: none imposes it
        let j = m.node("j").unwrap();
        for b in m.bonds_at(j) {
            assert!(!ca.imposes_effort(b, j));
        }
        assert!(ca.notes.is_empty());
    }
}
