//! Analytical Redundancy Relations from the bond graph, by the procedure of
//! Ould-Bouamama et al. (2003) that the seed paper applies in section 3.5:
//!
//! 1. check the physical model's causality (SCAP, preferred integral);
//! 2. dualize every detector into a signal source and assign preferred
//!    derivative causality ([`assign_diagnostic_causality`]);
//! 3. write the junction and constitutive equations, oriented by that
//!    causality; at a junction carrying a dualized detector, the junction's
//!    own equation (its effort or flow sum, or the detector's equality when a
//!    bond also imposes the variable) computes nothing: it is a candidate ARR;
//! 4. eliminate its unknowns by following the causal paths back to known
//!    variables (sources, measured signals, their derivatives).
//!
//! Where the diagnostic causality is incomplete (a junction left without a
//! determiner), the orientation is completed by augmenting paths, which is the
//! re-orientation of causal strokes along a path. Where following the causal
//! paths meets a loop, the relation is re-derived within the same equations
//! with another choice of the residual equation and orientation; only when no
//! choice is free of loops is it an error.
//!
//! For the RobuCar wheel this gives the paper's (5) and (6):
//! `U_m - R_m*i - L_m*d(i)/dt - k*w = 0` and `k*i - R_a*w - J_a*d(w)/dt - tau = 0`.

use super::causality::{
    assign_causality, assign_diagnostic_causality, CausalAssignment, Preference,
};
use super::equations::{
    EquationOrigin, EquationRole, EquationSystem, ExpandError, Expander, Form, Matching,
};
use super::expr::Expr;
use super::graph::BondGraph;
use std::collections::{BTreeSet, VecDeque};

/// Where a relation comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArrOrigin {
    /// The causal procedure, at this junction.
    Junction(String),
    /// A minimal structurally overdetermined set found by [`super::mso`].
    Mso,
}

/// One analytical redundancy relation.
#[derive(Debug, Clone)]
pub struct Arr {
    pub name: String,
    /// `residual = 0`, in known variables; `None` when no loop-free
    /// elimination exists (an implicit, differential relation).
    pub residual: Option<Expr>,
    /// The equations it uses (indices into [`Diagnosis::system`]).
    pub support: BTreeSet<usize>,
    /// The components it involves (its structural form), in component order.
    pub components: Vec<String>,
    pub origin: ArrOrigin,
}

impl Arr {
    /// The relation as text: `U_m - R_m*i - L_m*d(i)/dt - k*w = 0`.
    pub fn equation(&self) -> String {
        match &self.residual {
            Some(r) => format!("{r} = 0"),
            None => format!(
                "implicit relation among {} (no loop-free elimination)",
                self.components.join(", ")
            ),
        }
    }
}

/// The result of the diagnostic analysis of a bond graph.
#[derive(Debug, Clone)]
pub struct Diagnosis {
    pub model: String,
    /// Components of the fault signature matrix, in the model's order.
    pub components: Vec<String>,
    pub causality: CausalAssignment,
    pub system: EquationSystem,
    /// The ARRs of the causal procedure, named `r1`, `r2`, ...
    pub arrs: Vec<Arr>,
    /// Candidates that did not give a relation, and causality notes.
    pub notes: Vec<String>,
}

/// Runs the ARR derivation on `g`. A causal conflict in the physical model
/// or an algebraic loop that no orientation avoids is an [`Error::Analysis`]
/// naming the elements.
pub fn diagnose(g: &BondGraph) -> crate::Result<Diagnosis> {
    assign_causality(g, Preference::Integral)?;
    let ca = assign_diagnostic_causality(g)?;
    let sys = EquationSystem::build(g, &ca, Form::Diagnosis);
    let mut m = Matching::causal(&sys);
    m.augment(&sys, &|_| true, &|_| true);
    let mut notes = ca.notes.clone();
    let mut arrs = Vec::new();
    let mut ex = Expander::new(&sys, &m);
    for c in m.unmatched_equations() {
        let at = site(&sys, g, c);
        let place = format!("'{at}'");
        match ex.residual(c) {
            Ok((r, support)) => {
                if r.is_zero() {
                    notes.push(format!("the equation at {place} holds identically"));
                    continue;
                }
                arrs.push(make_arr(g, &sys, r.normalized_sign(), support, &at));
            }
            Err(ExpandError::Undetermined(x)) => notes.push(format!(
                "no ARR at {place}: {} is not determined",
                sys.describe_unknown(g, x)
            )),
            Err(ExpandError::Loop(_)) => {
                let support = match closure(&sys, &m, c) {
                    Some(s) => s,
                    None => {
                        notes.push(format!("no ARR at {place}: an unknown is not determined"));
                        continue;
                    }
                };
                match derive_from_support(&sys, &support, Some(c)) {
                    Ok((_, r, support)) => {
                        arrs.push(make_arr(g, &sys, r.normalized_sign(), support, &at))
                    }
                    Err(eqs) => {
                        let names = sys.element_names(g, &eqs);
                        return Err(g.error_at_name(
                            &names,
                            format!(
                                "algebraic loop through {} while deriving the ARR at {place}",
                                names.join(", ")
                            ),
                        ));
                    }
                }
            }
        }
    }
    for (i, a) in arrs.iter_mut().enumerate() {
        a.name = format!("r{}", i + 1);
    }
    Ok(Diagnosis {
        model: g.name.clone(),
        components: g.components().into_iter().map(|(n, _)| n).collect(),
        causality: ca,
        system: sys,
        arrs,
        notes,
    })
}

fn make_arr(
    g: &BondGraph,
    sys: &EquationSystem,
    r: Expr,
    support: BTreeSet<usize>,
    at: &str,
) -> Arr {
    Arr {
        name: String::new(),
        components: sys.component_names(g, &support),
        residual: Some(r),
        support,
        origin: ArrOrigin::Junction(at.to_string()),
    }
}

/// The node where a candidate equation sits (its junction, or the element).
fn site(sys: &EquationSystem, g: &BondGraph, eq: usize) -> String {
    match sys.equations[eq].origin {
        EquationOrigin::Junction(j) => g.name_of(j).to_string(),
        EquationOrigin::Detector(d) => g.name_of(g.detectors[d].junction).to_string(),
        EquationOrigin::Element(n) => g.name_of(n).to_string(),
    }
}

/// The equations reachable from `eq` along the matching (its support), or
/// `None` if an unknown on the way is undetermined.
fn closure(sys: &EquationSystem, m: &Matching, eq: usize) -> Option<BTreeSet<usize>> {
    let mut s = BTreeSet::from([eq]);
    let mut q = VecDeque::from([eq]);
    while let Some(e) = q.pop_front() {
        for &(x, _) in &sys.equations[e].vars {
            if m.eq_var[e] == Some(x) {
                continue;
            }
            let d = m.var_eq[x]?;
            if s.insert(d) {
                q.push_back(d);
            }
        }
    }
    Some(s)
}

/// Derives one relation from a set of equations with one more equation than
/// unknowns (an MSO set, or a causal ARR's support): tries each residual
/// equation in turn (`preferred` first, then junction sums, then
/// measurements) with a fresh orientation of the others, and returns the
/// first elimination free of loops: (residual equation, relation, support).
/// On failure, the equations of the last loop met.
pub fn derive_from_support(
    sys: &EquationSystem,
    support: &BTreeSet<usize>,
    preferred: Option<usize>,
) -> Result<(usize, Expr, BTreeSet<usize>), Vec<usize>> {
    let vars: BTreeSet<usize> = support
        .iter()
        .flat_map(|&e| sys.equations[e].vars.iter().map(|(x, _)| *x))
        .collect();
    let rank = |e: usize| match sys.equations[e].role {
        _ if Some(e) == preferred => 0,
        EquationRole::Sum => 1,
        EquationRole::Measurement => 2,
        _ => 3,
    };
    let mut order: Vec<usize> = support.iter().copied().collect();
    order.sort_by_key(|&e| (rank(e), e));
    let mut last_loop = Vec::new();
    for r in order {
        let mut m = Matching::empty(sys);
        m.augment(sys, &|e| e != r && support.contains(&e), &|x| {
            vars.contains(&x)
        });
        if vars.iter().any(|&x| m.var_eq[x].is_none()) {
            continue;
        }
        let mut ex = Expander::new(sys, &m);
        match ex.residual(r) {
            Ok((e, sup)) if !e.is_zero() => return Ok((r, e, sup)),
            Ok(_) => {}
            Err(ExpandError::Loop(l)) => last_loop = l,
            Err(ExpandError::Undetermined(_)) => {}
        }
    }
    Err(last_loop)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bondgraph::parse::parse_model;
    use std::path::Path;

    fn g(s: &str) -> BondGraph {
        parse_model(s, Path::new("t.bg")).unwrap()
    }

    fn eval(a: &Arr, vals: &[(&str, f64)]) -> f64 {
        let r = a.residual.as_ref().expect("explicit relation");
        r.eval(&|n| vals.iter().find(|(k, _)| *k == n).map(|(_, v)| *v))
            .unwrap_or_else(|| panic!("cannot evaluate {r}"))
    }

    #[test]
    fn measured_flow_source_gives_an_equality_relation() {
        let m = g("1 j\nSf F -> j\nR R <- j\nDf:y@j\n");
        let d = diagnose(&m).unwrap();
        assert_eq!(d.arrs.len(), 1);
        assert_eq!(d.arrs[0].equation(), "y - F = 0");
        assert_eq!(d.arrs[0].components, ["F", "D_f:y"]);
    }

    #[test]
    fn effort_detector_on_a_zero_junction() {
        // parallel RC fed by a current source, voltage measured: I_s - u/R - C du/dt = 0
        let m = g("0 j\nSf I_s -> j\nR R <- j\nC C <- j\nDe:u@j\n");
        let d = diagnose(&m).unwrap();
        assert_eq!(d.arrs.len(), 1);
        let v = [
            ("I_s", 2.0),
            ("u", 3.0),
            ("R", 5.0),
            ("C", 7.0),
            ("d(u)/dt", 11.0),
        ];
        let want: f64 = 2.0 - 3.0 / 5.0 - 7.0 * 11.0;
        let got = eval(&d.arrs[0], &v);
        assert!(
            (got.abs() - want.abs()).abs() < 1e-12,
            "{}",
            d.arrs[0].equation()
        );
        assert_eq!(d.arrs[0].components, ["I_s", "R", "C", "D_e:u"]);
    }

    #[test]
    fn kinematic_junction_needs_reoriented_causality() {
        // two measured masses whose weighted speeds add up at a 0-junction
        // measured through a 1-junction: the diagnostic causality leaves the
        // 0-junction without an effort; augmenting paths complete it.
        let m = g(
            "1 a b xd\n0 x\nSe Fa -> a\nI ma <- a\nDf:va@a\nSe Fb -> b\nI mb <- b\nDf:vb@b\n\
                   TF ta = 2 a -> x\nTF tb = 3 b -> x\nbond x -> xd\nDf:s@xd\n",
        );
        let d = diagnose(&m).unwrap();
        let eqs: Vec<String> = d.arrs.iter().map(Arr::equation).collect();
        assert_eq!(d.arrs.len(), 3, "{eqs:?}");
        let v = [
            ("va", 1.5),
            ("vb", -0.5),
            ("s", 7.0),
            ("Fa", 1.0),
            ("Fb", 2.0),
            ("ma", 3.0),
            ("mb", 4.0),
            ("d(va)/dt", 0.25),
            ("d(vb)/dt", 0.75),
        ];
        let kin = d
            .arrs
            .iter()
            .find(|a| a.components.contains(&"D_f:s".to_string()))
            .unwrap();
        let want: f64 = 7.0 - 2.0 * 1.5 - 3.0 * -0.5;
        assert!(
            (eval(kin, &v).abs() - want.abs()).abs() < 1e-12,
            "{}",
            kin.equation()
        );
        let dyn_a = d
            .arrs
            .iter()
            .find(|a| a.components.contains(&"ma".to_string()))
            .unwrap();
        assert!(
            (eval(dyn_a, &v).abs() - (1.0 - 3.0 * 0.25f64).abs()).abs() < 1e-12,
            "{}",
            dyn_a.equation()
        );
    }

    #[test]
    fn flow_activated_bond_is_one_way() {
        // leader a drives a virtual spring on follower b (Fig. 5): the
        // follower never appears in the leader's relation.
        let m = g(
            "1 a b\n0 s\nSe U1 -> a\nI m1 <- a\nDf:v1@a\nSe U2 -> b\nI m2 <- b\nDf:v2@b\n\
                   bond a -f> s\nbond s -> b\nC k_s <- s\n",
        );
        let d = diagnose(&m).unwrap();
        assert_eq!(d.arrs.len(), 2);
        assert_eq!(d.arrs[0].components, ["U1", "m1", "D_f:v1"]);
        assert_eq!(d.arrs[0].equation(), "U1 - m1*d(v1)/dt = 0");
        for c in ["U2", "m2", "D_f:v2", "k_s", "D_f:v1"] {
            assert!(
                d.arrs[1].components.iter().any(|x| x == c),
                "{c} in {:?}",
                d.arrs[1].components
            );
        }
    }
}
