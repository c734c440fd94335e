//! Beyond the paper: every minimal redundant relation of the model.
//!
//! The structural model is the bipartite graph of the diagnostic equations
//! ([`EquationSystem`], known variables = inputs and measured signals) and
//! their unknowns. A set of equations `M` is structurally overdetermined when
//! its overdetermined part `M+` (Dulmage-Mendelsohn) is not empty; its
//! structural redundancy is `phi(M) = |M| - nu(M)` (`nu`: size of a maximum
//! matching). A minimal structurally overdetermined (MSO) set has `phi = 1`
//! and no overdetermined proper subset: each is one minimal ARR. The ARRs of
//! the causal procedure are MSO sets; combinations of them that eliminate a
//! measured variable are the others, and they can isolate more faults.
//!
//! [`find_msos`] implements the algorithm of Krysander, Aslund and Nyberg
//! (2008), "An efficient algorithm for finding minimal overconstrained
//! subsystems for model-based diagnosis": remove one equation at a time from a
//! proper overdetermined set, keep the overdetermined part, and lump
//! equivalence classes of equations (those that leave the overdetermined part
//! together) so that each MSO set is found once.

use super::arr::{derive_from_support, Arr, ArrOrigin, Diagnosis};
use super::equations::EquationSystem;
use super::graph::BondGraph;
use std::collections::{BTreeSet, HashMap};

/// A (possibly lumped) equation: original equation indices and unknowns.
#[derive(Debug, Clone)]
struct LEq {
    members: Vec<usize>,
    vars: Vec<usize>,
}

impl LEq {
    fn key(&self) -> usize {
        self.members[0]
    }
}

/// Maximum matching (Kuhn): size and, per unknown, its matched equation.
fn max_matching(eqs: &[LEq]) -> (usize, HashMap<usize, usize>) {
    fn aug(
        e: usize,
        eqs: &[LEq],
        var_eq: &mut HashMap<usize, usize>,
        seen: &mut BTreeSet<usize>,
    ) -> bool {
        for &x in &eqs[e].vars {
            if !seen.insert(x) {
                continue;
            }
            let free = match var_eq.get(&x).copied() {
                None => true,
                Some(e2) => aug(e2, eqs, var_eq, seen),
            };
            if free {
                var_eq.insert(x, e);
                return true;
            }
        }
        false
    }
    let mut var_eq = HashMap::new();
    let mut size = 0;
    for e in 0..eqs.len() {
        let mut seen = BTreeSet::new();
        if aug(e, eqs, &mut var_eq, &mut seen) {
            size += 1;
        }
    }
    (size, var_eq)
}

/// Structural redundancy `phi(M) = |M| - nu(M)`.
fn redundancy(eqs: &[LEq]) -> usize {
    eqs.len() - max_matching(eqs).0
}

/// Indices of the overdetermined part `M+`: equations reachable from an
/// unmatched equation by alternating paths.
fn plus(eqs: &[LEq]) -> Vec<usize> {
    let (_, var_eq) = max_matching(eqs);
    let matched: BTreeSet<usize> = var_eq.values().copied().collect();
    let mut seen: BTreeSet<usize> = (0..eqs.len()).filter(|e| !matched.contains(e)).collect();
    let mut stack: Vec<usize> = seen.iter().copied().collect();
    while let Some(e) = stack.pop() {
        for x in &eqs[e].vars {
            if let Some(&e2) = var_eq.get(x) {
                if seen.insert(e2) {
                    stack.push(e2);
                }
            }
        }
    }
    seen.into_iter().collect()
}

fn pick(eqs: &[LEq], idx: &[usize]) -> Vec<LEq> {
    idx.iter().map(|&i| eqs[i].clone()).collect()
}

fn singletons(sys: &EquationSystem) -> Vec<LEq> {
    sys.equations
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let mut vars: Vec<usize> = e.vars.iter().map(|(x, _)| *x).collect();
            vars.sort_unstable();
            vars.dedup();
            LEq {
                members: vec![i],
                vars,
            }
        })
        .collect()
}

/// Every MSO set of the structural model, as sorted equation indices, sorted
/// by size and then lexicographically.
pub fn find_msos(sys: &EquationSystem) -> Vec<Vec<usize>> {
    let all = singletons(sys);
    let m0 = pick(&all, &plus(&all));
    let mut out = BTreeSet::new();
    if !m0.is_empty() {
        let r: BTreeSet<usize> = m0.iter().map(LEq::key).collect();
        krysander(m0, r, &mut out);
    }
    let mut v: Vec<Vec<usize>> = out.into_iter().collect();
    v.sort_by(|a, b| (a.len(), a).cmp(&(b.len(), b)));
    v
}

/// The recursive subroutine: `m` is a proper overdetermined set, `r` the keys
/// of the equations that may still be removed.
fn krysander(m: Vec<LEq>, r: BTreeSet<usize>, out: &mut BTreeSet<Vec<usize>>) {
    if redundancy(&m) == 1 {
        let mut s: Vec<usize> = m.iter().flat_map(|e| e.members.iter().copied()).collect();
        s.sort_unstable();
        out.insert(s);
        return;
    }
    // lumping: [e] = { e' in M : e' not in (M \ {e})+ }
    let mut in_class = vec![false; m.len()];
    let mut lumped = Vec::new();
    let mut removable = Vec::new();
    for i in 0..m.len() {
        if in_class[i] || !r.contains(&m[i].key()) {
            continue;
        }
        let others: Vec<usize> = (0..m.len()).filter(|&j| j != i).collect();
        let rest = pick(&m, &others);
        let keep: BTreeSet<usize> = plus(&rest).into_iter().map(|k| others[k]).collect();
        let class: Vec<usize> = (0..m.len()).filter(|j| !keep.contains(j)).collect();
        let inside: BTreeSet<usize> = class
            .iter()
            .flat_map(|&j| m[j].vars.iter().copied())
            .collect();
        let outside: BTreeSet<usize> = (0..m.len())
            .filter(|j| !class.contains(j))
            .flat_map(|j| m[j].vars.iter().copied())
            .collect();
        let mut members: Vec<usize> = class
            .iter()
            .flat_map(|&j| m[j].members.iter().copied())
            .collect();
        members.sort_unstable();
        let eq = LEq {
            members,
            vars: inside.intersection(&outside).copied().collect(),
        };
        if class.iter().all(|&j| r.contains(&m[j].key())) {
            removable.push(eq.key());
        }
        for &j in &class {
            in_class[j] = true;
        }
        lumped.push(eq);
    }
    for (j, e) in m.iter().enumerate() {
        if !in_class[j] {
            lumped.push(e.clone());
        }
    }
    let mut r_cur: BTreeSet<usize> = removable.iter().copied().collect();
    for e in removable {
        r_cur.remove(&e);
        let sub: Vec<LEq> = lumped.iter().filter(|x| x.key() != e).cloned().collect();
        let p = pick(&sub, &plus(&sub));
        let r_sub = p
            .iter()
            .map(LEq::key)
            .filter(|k| r_cur.contains(k))
            .collect();
        krysander(p, r_sub, out);
    }
}

/// The same sets by plain exhaustive descent (remove every equation, keep
/// the overdetermined part, recurse), for checking [`find_msos`] on small models.
pub fn find_msos_exhaustive(sys: &EquationSystem) -> Vec<Vec<usize>> {
    fn rec(m: Vec<LEq>, seen: &mut BTreeSet<Vec<usize>>, out: &mut BTreeSet<Vec<usize>>) {
        let mut key: Vec<usize> = m.iter().map(LEq::key).collect();
        key.sort_unstable();
        if !seen.insert(key.clone()) {
            return;
        }
        if redundancy(&m) == 1 {
            out.insert(key);
            return;
        }
        for i in 0..m.len() {
            let others: Vec<LEq> = m
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, e)| e.clone())
                .collect();
            let p = pick(&others, &plus(&others));
            rec(p, seen, out);
        }
    }
    let all = singletons(sys);
    let m0 = pick(&all, &plus(&all));
    let mut out = BTreeSet::new();
    if !m0.is_empty() {
        rec(m0, &mut BTreeSet::new(), &mut out);
    }
    let mut v: Vec<Vec<usize>> = out.into_iter().collect();
    v.sort_by(|a, b| (a.len(), a).cmp(&(b.len(), b)));
    v
}

/// The diagnosis's causal ARRs followed by every other minimal relation (MSO
/// set) of the model, each with its symbolic form where a loop-free
/// elimination exists. Names continue after the causal ones.
pub fn all_relations(g: &BondGraph, d: &Diagnosis) -> Vec<Arr> {
    let mut out = d.arrs.clone();
    let known: Vec<BTreeSet<usize>> = d.arrs.iter().map(|a| a.support.clone()).collect();
    for set in find_msos(&d.system) {
        let set: BTreeSet<usize> = set.into_iter().collect();
        if known.contains(&set) {
            continue;
        }
        let (residual, support) = match derive_from_support(&d.system, &set, None) {
            Ok((_, r, s)) => (Some(r.normalized_sign()), s),
            Err(_) => (None, set),
        };
        out.push(Arr {
            name: format!("r{}", out.len() + 1),
            residual,
            components: d.system.component_names(g, &support),
            support,
            origin: ArrOrigin::Mso,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bondgraph::arr::diagnose;
    use crate::bondgraph::parse::parse_model;
    use std::path::Path;

    fn wheel() -> (BondGraph, Diagnosis) {
        let g = parse_model(crate::bondgraph::ROBUCAR_WHEEL, Path::new("w.bg")).unwrap();
        let d = diagnose(&g).unwrap();
        (g, d)
    }

    #[test]
    fn every_set_found_is_minimal_and_overdetermined() {
        let (_, d) = wheel();
        let all = singletons(&d.system);
        let msos = find_msos(&d.system);
        assert_eq!(msos.len(), 4);
        for m in &msos {
            let set = pick(&all, m);
            assert_eq!(redundancy(&set), 1, "{m:?}");
            for i in 0..set.len() {
                let rest: Vec<LEq> = set
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, e)| e.clone())
                    .collect();
                assert_eq!(redundancy(&rest), 0, "{m:?} minus {i}");
            }
        }
    }

    #[test]
    fn krysander_agrees_with_exhaustive_search() {
        let (_, d) = wheel();
        assert_eq!(find_msos(&d.system), find_msos_exhaustive(&d.system));
    }

    #[test]
    fn causal_arrs_are_among_the_msos() {
        let (g, d) = wheel();
        let rel = all_relations(&g, &d);
        assert_eq!(rel.len(), 4);
        assert_eq!(rel[0].equation(), d.arrs[0].equation());
        assert_eq!(rel[1].equation(), d.arrs[1].equation());
        let msos: Vec<BTreeSet<usize>> = find_msos(&d.system)
            .into_iter()
            .map(|v| v.into_iter().collect())
            .collect();
        for a in &d.arrs {
            assert!(msos.contains(&a.support), "{}", a.name);
        }
        // the two extra relations each do without one of the sensors
        assert!(
            !rel[2].components.contains(&"D_f:w".to_string())
                || !rel[3].components.contains(&"D_f:w".to_string())
        );
        assert!(
            !rel[2].components.contains(&"D_f:i".to_string())
                || !rel[3].components.contains(&"D_f:i".to_string())
        );
    }
}
