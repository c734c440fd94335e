//! The Fault Signature Matrix (the seed paper's Table 1): one row per
//! component, one column per residual, `1` where the residual's ARR involves
//! the component. A component is monitorable (`Mb`) when its row has a `1`,
//! isolable (`Ib`) when it is monitorable and its row differs from every other
//! component's row.

use super::arr::Arr;
use serde::Serialize;
use std::fmt::Write as _;

#[derive(Debug, Clone)]
pub struct FaultSignatureMatrix {
    pub model: String,
    pub components: Vec<String>,
    pub residuals: Vec<String>,
    /// `matrix[component][residual]`, 0 or 1.
    pub matrix: Vec<Vec<u8>>,
    /// The relations behind the columns, in column order.
    pub arrs: Vec<Arr>,
}

/// The `platoon fsm --json` document (docs/interface.md).
#[derive(Debug, Serialize)]
pub struct FsmJson {
    pub model: String,
    pub residuals: Vec<String>,
    pub components: Vec<String>,
    pub matrix: Vec<Vec<u8>>,
    pub monitorable: Vec<bool>,
    pub isolable: Vec<bool>,
    pub arrs: Vec<ArrJson>,
}

#[derive(Debug, Serialize)]
pub struct ArrJson {
    pub name: String,
    pub equation: String,
    pub components: Vec<String>,
}

impl FaultSignatureMatrix {
    /// Builds the matrix of `components` against the given relations.
    pub fn new(model: &str, components: Vec<String>, arrs: Vec<Arr>) -> Self {
        let matrix = components
            .iter()
            .map(|c| {
                arrs.iter()
                    .map(|a| u8::from(a.components.contains(c)))
                    .collect()
            })
            .collect();
        FaultSignatureMatrix {
            model: model.to_string(),
            residuals: arrs.iter().map(|a| a.name.clone()).collect(),
            components,
            matrix,
            arrs,
        }
    }

    /// The row of a component.
    pub fn signature(&self, component: &str) -> Option<&[u8]> {
        let i = self.components.iter().position(|c| c == component)?;
        Some(&self.matrix[i])
    }

    /// `Mb`: the component's fault affects at least one residual.
    pub fn monitorable(&self) -> Vec<bool> {
        self.matrix.iter().map(|r| r.contains(&1)).collect()
    }

    /// `Ib`: monitorable, with a signature no other component shares.
    pub fn isolable(&self) -> Vec<bool> {
        self.matrix
            .iter()
            .enumerate()
            .map(|(i, r)| {
                r.contains(&1)
                    && self
                        .matrix
                        .iter()
                        .enumerate()
                        .all(|(j, s)| j == i || s != r)
            })
            .collect()
    }

    /// `(monitorable, isolable)` of a component, `None` for a component the
    /// matrix does not have.
    pub fn structure(&self, component: &str) -> Option<(bool, bool)> {
        let i = self.components.iter().position(|c| c == component)?;
        Some((self.monitorable()[i], self.isolable()[i]))
    }

    pub fn to_json(&self) -> FsmJson {
        FsmJson {
            model: self.model.clone(),
            residuals: self.residuals.clone(),
            components: self.components.clone(),
            matrix: self.matrix.clone(),
            monitorable: self.monitorable(),
            isolable: self.isolable(),
            arrs: self
                .arrs
                .iter()
                .map(|a| ArrJson {
                    name: a.name.clone(),
                    equation: a.equation(),
                    components: a.components.clone(),
                })
                .collect(),
        }
    }

    /// The JSON document as text: one line per key, per matrix row and per ARR.
    pub fn to_json_string(&self) -> String {
        fn c<T: Serialize + ?Sized>(v: &T) -> String {
            serde_json::to_string(v).expect("plain data serialises")
        }
        let j = self.to_json();
        let block = |rows: Vec<String>| {
            if rows.is_empty() {
                "[]".to_string()
            } else {
                format!("[\n    {}\n  ]", rows.join(",\n    "))
            }
        };
        let mut s = String::from("{\n");
        let _ = writeln!(s, "  \"model\": {},", c(&j.model));
        let _ = writeln!(s, "  \"residuals\": {},", c(&j.residuals));
        let _ = writeln!(s, "  \"components\": {},", c(&j.components));
        let _ = writeln!(
            s,
            "  \"matrix\": {},",
            block(j.matrix.iter().map(c).collect())
        );
        let _ = writeln!(s, "  \"monitorable\": {},", c(&j.monitorable));
        let _ = writeln!(s, "  \"isolable\": {},", c(&j.isolable));
        let _ = writeln!(s, "  \"arrs\": {}", block(j.arrs.iter().map(c).collect()));
        s.push_str("}\n");
        s
    }

    /// A text table like the paper's Table 1, followed by the relations.
    pub fn to_table(&self) -> String {
        let head = "Components";
        let w0 = self
            .components
            .iter()
            .map(|c| c.chars().count())
            .chain([head.len()])
            .max()
            .unwrap_or(0);
        let cols: Vec<&str> = self
            .residuals
            .iter()
            .map(String::as_str)
            .chain(["Mb", "Ib"])
            .collect();
        let widths: Vec<usize> = cols.iter().map(|c| c.chars().count().max(1)).collect();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Fault signature matrix of {} ({} residual{})",
            self.model,
            self.residuals.len(),
            if self.residuals.len() == 1 { "" } else { "s" }
        );
        let _ = writeln!(s);
        let mut line = format!("{head:<w0$}");
        for (c, w) in cols.iter().zip(&widths) {
            let _ = write!(line, " | {c:>w$}");
        }
        let _ = writeln!(s, "{line}");
        let mut rule = "-".repeat(w0);
        for w in &widths {
            rule.push_str("-+-");
            rule.push_str(&"-".repeat(*w));
        }
        let _ = writeln!(s, "{rule}");
        let mb = self.monitorable();
        let ib = self.isolable();
        for (i, c) in self.components.iter().enumerate() {
            let mut line = format!("{c:<w0$}");
            let cells = self.matrix[i]
                .iter()
                .copied()
                .chain([u8::from(mb[i]), u8::from(ib[i])]);
            for (v, w) in cells.zip(&widths) {
                let _ = write!(line, " | {v:>w$}");
            }
            let _ = writeln!(s, "{line}");
        }
        let _ = writeln!(s);
        for a in &self.arrs {
            let _ = writeln!(s, "{}: {}", a.name, a.equation());
            let _ = writeln!(s, "    components: {}", a.components.join(", "));
        }
        let nm = mb.iter().filter(|&&b| b).count();
        let ni = ib.iter().filter(|&&b| b).count();
        let n = self.components.len();
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "Monitorable: {nm} of {n} components; isolable: {ni} of {n}."
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bondgraph::arr::ArrOrigin;

    fn arr(name: &str, comps: &[&str]) -> Arr {
        Arr {
            name: name.into(),
            residual: None,
            support: Default::default(),
            components: comps.iter().map(|s| s.to_string()).collect(),
            origin: ArrOrigin::Mso,
        }
    }

    #[test]
    fn monitorability_and_isolability() {
        let comps: Vec<String> = ["a", "b", "c", "d"].iter().map(|s| s.to_string()).collect();
        let f = FaultSignatureMatrix::new(
            "m",
            comps,
            vec![arr("r1", &["a", "b"]), arr("r2", &["b", "c"])],
        );
        assert_eq!(
            f.matrix,
            vec![vec![1, 0], vec![1, 1], vec![0, 1], vec![0, 0]]
        );
        assert_eq!(f.monitorable(), [true, true, true, false]);
        assert_eq!(f.isolable(), [true, true, true, false]);
        assert_eq!(f.structure("b"), Some((true, true)));
        assert_eq!(f.structure("d"), Some((false, false)));
        assert_eq!(f.structure("e"), None);
        let comps: Vec<String> = ["a", "b"].iter().map(|s| s.to_string()).collect();
        let f = FaultSignatureMatrix::new("m", comps, vec![arr("r1", &["a", "b"])]);
        assert_eq!(f.isolable(), [false, false]);
    }

    #[test]
    fn the_wheel_matrix_covers_every_fault_component() {
        // what a campaign report sets beside each component's detection
        let f = crate::bondgraph::wheel_fsm().unwrap();
        for c in crate::faults::Component::ALL {
            assert_eq!(f.structure(c.name()), Some((true, false)), "{}", c.name());
        }
    }

    #[test]
    fn json_text_parses_back() {
        let comps: Vec<String> = ["a", "b"].iter().map(|s| s.to_string()).collect();
        let f = FaultSignatureMatrix::new("m", comps, vec![arr("r1", &["a"])]);
        let v: serde_json::Value = serde_json::from_str(&f.to_json_string()).unwrap();
        assert_eq!(v["matrix"], serde_json::json!([[1], [0]]));
        assert_eq!(v["isolable"], serde_json::json!([true, false]));
        assert_eq!(v["arrs"][0]["components"], serde_json::json!(["a"]));
    }
}
