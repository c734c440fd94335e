//! The equations of a bond graph as a structural model (equations x
//! unknowns), their orientation by a causal assignment, and elimination of
//! unknowns along causal paths.
//!
//! Unknowns: the effort `e#k` and flow `f#k` of every bond `k` (1-based) and
//! the common variable `v#J` of every junction `J`. Equations:
//! - constitutive laws: `Se: e = U`, `Sf: f = F`, `R: e = R f`,
//!   `I: e = I df/dt`, `C: f = C de/dt` (a passive element's law changes sign
//!   when its bond points out of it); `TF m: e1 = m e2, f2 = m f1`;
//!   `GY r: e1 = r f2, e2 = r f1`;
//! - a 1-junction `J`: `f_k = v#J` for each bond and `sum(+-e_k) = 0`; a
//!   0-junction the dual; an activated bond leaving `J` reads `v#J`;
//! - in the diagnostic form, each detector: `y = v#J` (`y` known).
//!
//! In the simulation form a storage element in integral causality has its
//! state (`p_NAME` for an I, `q_NAME` for a C) as a known signal:
//! `f = p/I` with `dp/dt = e`, `e = q/C` with `dq/dt = f`.
//!
//! A causal assignment is a matching of this bipartite graph: each
//! equation computes the unknown its element's causality gives it
//! ([`Matching::causal`]); equations left over are redundant (the ARR
//! generators), unknowns left over undetermined. [`Expander`] follows the
//! causal paths from unknowns back to known variables, reporting algebraic
//! loops.

use super::causality::{assign_causality, CausalAssignment, Preference, StorageCausality};
use super::expr::{Expr, Solvability, SymKind};
use super::graph::{BondGraph, BondId, BondKind, ComponentRef, ElementKind, NodeId};
use std::collections::{BTreeSet, HashMap};
use std::fmt;

/// Which equations to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// States of integral-causality storage are known; detectors add nothing.
    Simulation,
    /// Storage laws in derivative form; each detector adds a measurement equation.
    Diagnosis,
}

/// Where an equation comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EquationOrigin {
    Element(NodeId),
    Junction(NodeId),
    Detector(usize),
}

/// What an equation says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EquationRole {
    /// A constitutive law (port 1 or 2 of a two-port, else 1).
    Law(u8),
    /// A junction's common variable equals this bond's variable.
    Equality(BondId),
    /// A junction's effort (1) or flow (0) sum.
    Sum,
    /// An activated bond reads the junction's variable.
    Tap(BondId),
    /// A detector's measurement.
    Measurement,
}

#[derive(Debug, Clone)]
pub struct Equation {
    /// The equation is `residual = 0`.
    pub residual: Expr,
    pub origin: EquationOrigin,
    pub role: EquationRole,
    /// The unknowns it contains and how it can be solved for each.
    pub vars: Vec<(usize, Solvability)>,
    /// The unknown the causal assignment makes it compute, if any.
    pub target: Option<usize>,
}

/// A state of the simulation form.
#[derive(Debug, Clone)]
pub struct State {
    pub element: NodeId,
    pub name: String,
    /// `d(state)/dt` in terms of unknowns, before elimination.
    pub derivative: Expr,
}

#[derive(Debug, Clone)]
pub struct EquationSystem {
    pub unknowns: Vec<String>,
    pub equations: Vec<Equation>,
    pub states: Vec<State>,
    index: HashMap<String, usize>,
}

fn e_var(b: BondId) -> usize {
    2 * b
}
fn f_var(b: BondId) -> usize {
    2 * b + 1
}

impl EquationSystem {
    /// Writes the equations of `g`, oriented by the causal assignment `ca`.
    pub fn build(g: &BondGraph, ca: &CausalAssignment, form: Form) -> EquationSystem {
        let nb = g.bonds.len();
        let mut unknowns = Vec::new();
        for b in 0..nb {
            unknowns.push(format!("e#{}", b + 1));
            unknowns.push(format!("f#{}", b + 1));
        }
        let mut jvar = vec![usize::MAX; g.elements.len()];
        for (n, el) in g.elements.iter().enumerate() {
            if el.kind.is_junction() {
                jvar[n] = unknowns.len();
                unknowns.push(format!("v#{}", el.name));
            }
        }
        let index = unknowns
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i))
            .collect();
        let mut sys = EquationSystem {
            unknowns,
            equations: Vec::new(),
            states: Vec::new(),
            index,
        };
        let u = |sys: &EquationSystem, i: usize| Expr::unknown(&sys.unknowns[i]);
        let ef = |b: BondId| ca.effort_from[b];

        for (n, el) in g.elements.iter().enumerate() {
            if el.kind.is_junction() {
                continue;
            }
            let p = g.classified_param(n);
            let origin = EquationOrigin::Element(n);
            if el.kind.is_two_port() {
                let (pa, pb) = g.ports(n);
                let (ea, fa, eb, fb) = (e_var(pa), f_var(pa), e_var(pb), f_var(pb));
                let a_from_me = ef(pa).map(|x| x == n);
                let b_from_me = ef(pb).map(|x| x == n);
                if el.kind.is_transformer() {
                    // e1 = m e2 ; f2 = m f1
                    let t1 = match (a_from_me, b_from_me) {
                        (Some(true), _) => Some(ea),
                        (_, Some(true)) => Some(eb),
                        _ => None,
                    };
                    let t2 = match (a_from_me, b_from_me) {
                        (Some(true), _) => Some(fb),
                        (_, Some(true)) => Some(fa),
                        _ => None,
                    };
                    let r1 = u(&sys, ea).sub(&p.mul(&u(&sys, eb)));
                    let r2 = u(&sys, fb).sub(&p.mul(&u(&sys, fa)));
                    sys.push(r1, origin, EquationRole::Law(1), t1);
                    sys.push(r2, origin, EquationRole::Law(2), t2);
                } else {
                    // e1 = r f2 ; e2 = r f1
                    let t1 = a_from_me.map(|m| if m { ea } else { fb });
                    let t2 = b_from_me.map(|m| if m { eb } else { fa });
                    let r1 = u(&sys, ea).sub(&p.mul(&u(&sys, fb)));
                    let r2 = u(&sys, eb).sub(&p.mul(&u(&sys, fa)));
                    sys.push(r1, origin, EquationRole::Law(1), t1);
                    sys.push(r2, origin, EquationRole::Law(2), t2);
                }
                continue;
            }
            let b = g.bonds_at(n)[0];
            let sigma = if g.bonds[b].to == n { 1.0 } else { -1.0 };
            let (e, f) = (e_var(b), f_var(b));
            let from_me = ef(b).map(|x| x == n);
            let (res, target) = match el.kind {
                k if k.is_effort_source() => (u(&sys, e).sub(&p), Some(e)),
                k if k.is_flow_source() => (u(&sys, f).sub(&p), Some(f)),
                ElementKind::R => (
                    u(&sys, e).sub(&p.mul(&u(&sys, f)).scale(sigma)),
                    from_me.map(|m| if m { e } else { f }),
                ),
                ElementKind::I => {
                    let integral = ca.storage_causality(n) == Some(StorageCausality::Integral);
                    if form == Form::Simulation && integral {
                        let state = format!("p_{}", el.name);
                        sys.states.push(State {
                            element: n,
                            name: state.clone(),
                            derivative: u(&sys, e).scale(sigma),
                        });
                        let s = Expr::sym(&state, SymKind::Signal);
                        (u(&sys, f).sub(&s.div(&p)), Some(f))
                    } else {
                        (
                            u(&sys, e).sub(&p.mul(&u(&sys, f).der()).scale(sigma)),
                            from_me.map(|m| if m { e } else { f }),
                        )
                    }
                }
                ElementKind::C => {
                    let integral = ca.storage_causality(n) == Some(StorageCausality::Integral);
                    if form == Form::Simulation && integral {
                        let state = format!("q_{}", el.name);
                        sys.states.push(State {
                            element: n,
                            name: state.clone(),
                            derivative: u(&sys, f).scale(sigma),
                        });
                        let s = Expr::sym(&state, SymKind::Signal);
                        (u(&sys, e).sub(&s.div(&p)), Some(e))
                    } else {
                        (
                            u(&sys, f).sub(&p.mul(&u(&sys, e).der()).scale(sigma)),
                            from_me.map(|m| if m { e } else { f }),
                        )
                    }
                }
                _ => unreachable!("one-ports are sources, R, C, I"),
            };
            sys.push(res, origin, EquationRole::Law(1), target);
        }

        for (j, el) in g.elements.iter().enumerate() {
            if !el.kind.is_junction() {
                continue;
            }
            let zero = el.kind == ElementKind::Zero;
            let v = jvar[j];
            let own = |b: BondId| if zero { e_var(b) } else { f_var(b) };
            let dual = |b: BondId| if zero { f_var(b) } else { e_var(b) };
            let counted = g.counted_bonds_at(j);
            // bonds that impose the common variable on the junction
            let strong: Vec<BondId> = counted
                .iter()
                .copied()
                .filter(|&b| match ef(b) {
                    Some(x) => (x != j) == zero,
                    None => false,
                })
                .collect();
            let origin = EquationOrigin::Junction(j);
            for &b in &counted {
                let target = if strong.first() == Some(&b) {
                    Some(v)
                } else if strong.contains(&b) || ef(b).is_none() {
                    None
                } else {
                    Some(own(b))
                };
                let r = u(&sys, own(b)).sub(&u(&sys, v));
                sys.push(r, origin, EquationRole::Equality(b), target);
            }
            let mut sum = Expr::zero();
            for &b in &counted {
                let s = if g.bonds[b].to == j { 1.0 } else { -1.0 };
                sum = sum.add(&u(&sys, dual(b)).scale(s));
            }
            let target = strong.first().map(|&b| dual(b));
            sys.push(sum, origin, EquationRole::Sum, target);
            for (b, bond) in g.bonds.iter().enumerate() {
                if bond.from == j && bond.kind != BondKind::Power {
                    let read = if bond.kind == BondKind::FlowActivated {
                        f_var(b)
                    } else {
                        e_var(b)
                    };
                    let r = u(&sys, read).sub(&u(&sys, v));
                    sys.push(r, origin, EquationRole::Tap(b), Some(read));
                }
            }
            if form == Form::Diagnosis {
                for (k, d) in g.detectors_at(j).into_iter().enumerate() {
                    let y = Expr::sym(&g.detectors[d].name, SymKind::Signal);
                    let target = (strong.is_empty() && k == 0).then_some(v);
                    let r = y.sub(&u(&sys, v));
                    sys.push(
                        r,
                        EquationOrigin::Detector(d),
                        EquationRole::Measurement,
                        target,
                    );
                }
            }
        }
        sys
    }

    fn push(
        &mut self,
        residual: Expr,
        origin: EquationOrigin,
        role: EquationRole,
        target: Option<usize>,
    ) {
        let vars = residual
            .symbols(SymKind::Unknown)
            .into_iter()
            .filter_map(|n| {
                let i = self.index[&n];
                residual.solve_for(&n).map(|(_, s)| (i, s))
            })
            .collect();
        self.equations.push(Equation {
            residual,
            origin,
            role,
            vars,
            target,
        });
    }

    pub fn unknown_index(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// The component (element or detector) an equation belongs to; junction
    /// equations belong to none.
    pub fn component(&self, eq: usize) -> Option<ComponentRef> {
        match self.equations[eq].origin {
            EquationOrigin::Element(n) => Some(ComponentRef::Element(n)),
            EquationOrigin::Detector(d) => Some(ComponentRef::Detector(d)),
            EquationOrigin::Junction(_) => None,
        }
    }

    /// A readable description of an unknown, for messages.
    pub fn describe_unknown(&self, g: &BondGraph, x: usize) -> String {
        let nb = g.bonds.len();
        if x < 2 * nb {
            let b = &g.bonds[x / 2];
            let what = if x.is_multiple_of(2) {
                "effort"
            } else {
                "flow"
            };
            format!(
                "the {what} of the bond {} -> {}",
                g.name_of(b.from),
                g.name_of(b.to)
            )
        } else {
            let name = &self.unknowns[x][2..];
            format!("the common variable of junction '{name}'")
        }
    }

    /// The names of the components owning a set of equations, deduplicated,
    /// in component order.
    pub fn component_names(&self, g: &BondGraph, eqs: &BTreeSet<usize>) -> Vec<String> {
        let owned: BTreeSet<(u8, usize)> = eqs
            .iter()
            .filter_map(|&e| self.component(e))
            .map(key)
            .collect();
        g.components()
            .into_iter()
            .filter(|(_, r)| owned.contains(&key(*r)))
            .map(|(n, _)| n)
            .collect()
    }

    /// Components of the elements in a set of equations (for loop messages).
    pub fn element_names(&self, g: &BondGraph, eqs: &[usize]) -> Vec<String> {
        let set: BTreeSet<usize> = eqs.iter().copied().collect();
        self.component_names(g, &set)
    }
}

fn key(r: ComponentRef) -> (u8, usize) {
    match r {
        ComponentRef::Element(n) => (0, n),
        ComponentRef::Detector(d) => (1, d),
    }
}

/// A matching of equations to the unknowns they compute.
#[derive(Debug, Clone)]
pub struct Matching {
    pub eq_var: Vec<Option<usize>>,
    pub var_eq: Vec<Option<usize>>,
}

impl Matching {
    pub fn empty(sys: &EquationSystem) -> Matching {
        Matching {
            eq_var: vec![None; sys.equations.len()],
            var_eq: vec![None; sys.unknowns.len()],
        }
    }

    /// The matching the causal assignment gives: each equation computes its
    /// causal target.
    pub fn causal(sys: &EquationSystem) -> Matching {
        let mut m = Matching::empty(sys);
        for (i, eq) in sys.equations.iter().enumerate() {
            if let Some(x) = eq.target {
                if m.var_eq[x].is_none() && eq.vars.iter().any(|(v, _)| *v == x) {
                    m.eq_var[i] = Some(x);
                    m.var_eq[x] = Some(i);
                }
            }
        }
        m
    }

    /// Completes the matching by augmenting paths (re-orienting causal paths),
    /// first through algebraic solutions only, then allowing integration.
    /// Only equations for which `allowed` holds are used; only unknowns for
    /// which `wanted` holds are matched.
    pub fn augment(
        &mut self,
        sys: &EquationSystem,
        allowed: &dyn Fn(usize) -> bool,
        wanted: &dyn Fn(usize) -> bool,
    ) {
        let mut adj: Vec<Vec<(usize, Solvability)>> = vec![Vec::new(); sys.unknowns.len()];
        for (i, eq) in sys.equations.iter().enumerate() {
            if allowed(i) {
                for &(x, s) in &eq.vars {
                    adj[x].push((i, s));
                }
            }
        }
        for pass in [Solvability::Direct, Solvability::Integral] {
            for x in 0..sys.unknowns.len() {
                if self.var_eq[x].is_none() && wanted(x) && !adj[x].is_empty() {
                    let mut seen = vec![false; sys.equations.len()];
                    self.try_augment(x, &adj, pass, &mut seen);
                }
            }
        }
    }

    fn try_augment(
        &mut self,
        x: usize,
        adj: &[Vec<(usize, Solvability)>],
        pass: Solvability,
        seen: &mut [bool],
    ) -> bool {
        for &(eq, s) in &adj[x] {
            if s > pass || seen[eq] {
                continue;
            }
            seen[eq] = true;
            let free = match self.eq_var[eq] {
                None => true,
                Some(y) => self.try_augment(y, adj, pass, seen),
            };
            if free {
                self.eq_var[eq] = Some(x);
                self.var_eq[x] = Some(eq);
                return true;
            }
        }
        false
    }

    pub fn unmatched_equations(&self) -> Vec<usize> {
        (0..self.eq_var.len())
            .filter(|&i| self.eq_var[i].is_none())
            .collect()
    }
}

/// Why an unknown could not be expressed in known variables.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ExpandError {
    /// No equation computes this unknown.
    Undetermined(usize),
    /// These equations compute each other's unknowns (an algebraic or
    /// differential loop).
    Loop(Vec<usize>),
}

/// Follows causal paths: expresses unknowns in known variables by
/// substituting, recursively, the equation that computes each.
pub struct Expander<'s> {
    sys: &'s EquationSystem,
    m: &'s Matching,
    memo: HashMap<usize, (Expr, BTreeSet<usize>)>,
    stack: Vec<usize>,
}

impl<'s> Expander<'s> {
    pub fn new(sys: &'s EquationSystem, m: &'s Matching) -> Self {
        Expander {
            sys,
            m,
            memo: HashMap::new(),
            stack: Vec::new(),
        }
    }

    /// Unknown `x` in known variables, with the equations used.
    pub fn unknown(&mut self, x: usize) -> Result<(Expr, BTreeSet<usize>), ExpandError> {
        if let Some(r) = self.memo.get(&x) {
            return Ok(r.clone());
        }
        let Some(eq) = self.m.var_eq[x] else {
            return Err(ExpandError::Undetermined(x));
        };
        if let Some(pos) = self.stack.iter().position(|&y| y == x) {
            let eqs = self.stack[pos..]
                .iter()
                .filter_map(|&y| self.m.var_eq[y])
                .collect();
            return Err(ExpandError::Loop(eqs));
        }
        self.stack.push(x);
        let (sol, _) = self.sys.equations[eq]
            .residual
            .solve_for(&self.sys.unknowns[x])
            .expect("matched equations are solvable for their unknown");
        let mut support = BTreeSet::from([eq]);
        let r = self.substitute(&sol, &mut support);
        self.stack.pop();
        let e = r?;
        self.memo.insert(x, (e.clone(), support.clone()));
        Ok((e, support))
    }

    /// The residual of equation `eq` in known variables, with the equations used.
    pub fn residual(&mut self, eq: usize) -> Result<(Expr, BTreeSet<usize>), ExpandError> {
        let mut support = BTreeSet::from([eq]);
        let res = self.sys.equations[eq].residual.clone();
        let e = self.substitute(&res, &mut support)?;
        Ok((e, support))
    }

    fn substitute(&mut self, e: &Expr, support: &mut BTreeSet<usize>) -> Result<Expr, ExpandError> {
        e.try_map(&mut |name, kind| {
            if kind != SymKind::Unknown {
                return Ok(None);
            }
            let x = self.sys.index[name];
            let (ex, sup) = self.unknown(x)?;
            support.extend(sup);
            Ok(Some(ex))
        })
    }
}

/// State equations of the simulation model, from SCAP in preferred integral
/// causality: `d(p)/dt` of every I and `d(q)/dt` of every C in integral
/// causality, in the states and inputs.
#[derive(Debug, Clone)]
pub struct StateEquations {
    pub states: Vec<String>,
    /// `d(state)/dt`, one per state.
    pub derivatives: Vec<Expr>,
    /// Every storage element with its causality (derivative = dependent).
    pub storage: Vec<(String, StorageCausality)>,
}

impl fmt::Display for StateEquations {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (s, d) in self.states.iter().zip(&self.derivatives) {
            writeln!(f, "d({s})/dt = {d}")?;
        }
        Ok(())
    }
}

/// Derives the state equations of `g` (SCAP in preferred integral causality,
/// then elimination along causal paths). A causal conflict or an algebraic
/// loop is an [`Error::Analysis`] naming the elements involved.
pub fn state_equations(g: &BondGraph) -> crate::Result<StateEquations> {
    let ca = assign_causality(g, Preference::Integral)?;
    let sys = EquationSystem::build(g, &ca, Form::Simulation);
    let mut m = Matching::causal(&sys);
    m.augment(&sys, &|_| true, &|_| true);
    let mut ex = Expander::new(&sys, &m);
    let mut derivatives = Vec::new();
    for st in &sys.states {
        let mut support = BTreeSet::new();
        let d = ex
            .substitute(&st.derivative, &mut support)
            .map_err(|e| match e {
                ExpandError::Loop(eqs) => {
                    let names = sys.element_names(g, &eqs);
                    g.error_at_name(
                        &names,
                        format!(
                            "algebraic loop through {} (while deriving d({})/dt)",
                            names.join(", "),
                            st.name
                        ),
                    )
                }
                ExpandError::Undetermined(x) => g.analysis_error(format!(
                    "{} is not determined by the model (while deriving d({})/dt)",
                    sys.describe_unknown(g, x),
                    st.name
                )),
            })?;
        derivatives.push(d);
    }
    Ok(StateEquations {
        states: sys.states.iter().map(|s| s.name.clone()).collect(),
        derivatives,
        storage: ca
            .storage
            .iter()
            .map(|&(n, c)| (g.name_of(n).to_string(), c))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bondgraph::parse::parse_model;
    use std::path::Path;

    fn g(s: &str) -> BondGraph {
        parse_model(s, Path::new("t.bg")).unwrap()
    }

    fn eval(e: &Expr, vals: &[(&str, f64)]) -> f64 {
        e.eval(&|n| vals.iter().find(|(k, _)| *k == n).map(|(_, v)| *v))
            .unwrap_or_else(|| panic!("cannot evaluate {e}"))
    }

    #[test]
    fn series_rlc_state_equations() {
        let m = g("1 j\nSe V -> j\nR R <- j\nI L <- j\nC C <- j\n");
        let se = state_equations(&m).unwrap();
        assert_eq!(se.states, ["p_L", "q_C"]);
        let v = [
            ("V", 2.0),
            ("R", 3.0),
            ("L", 5.0),
            ("C", 7.0),
            ("p_L", 11.0),
            ("q_C", 13.0),
        ];
        let (u, r, l, c, p, q) = (2.0, 3.0, 5.0, 7.0, 11.0, 13.0);
        assert!((eval(&se.derivatives[0], &v) - (u - r * p / l - q / c)).abs() < 1e-12);
        assert!((eval(&se.derivatives[1], &v) - p / l).abs() < 1e-12);
    }

    #[test]
    fn ladder_with_resistive_loop_reports_an_algebraic_loop() {
        let m = g("1 a c\n0 b\nSe E -> a\nR R1 <- a\nbond a -> b\nR R2 <- b\nbond b -> c\nR R3 <- c\nC C <- c\n");
        let e = state_equations(&m).unwrap_err().to_string();
        assert!(e.contains("algebraic loop") && e.contains("R1"), "{e}");
    }
}
