//! Bond graph structural analysis: the seed paper's Table 1 and eqs. (5), (6)
//! derived from the shipped wheel model, textbook causality cases, errors,
//! the body model, and the relations beyond the paper.

use platoon::bondgraph::{
    assign_causality, diagnose, fault_signature_matrix, fsm_command, load_model, mso, parse_model,
    state_equations, Arr, BondGraph, FsmRequest, Preference, StorageCausality, ROBUCAR_WHEEL,
};
use platoon::Error;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

fn model(text: &str) -> BondGraph {
    parse_model(text, Path::new("test.bg")).expect("test model parses")
}

/// Deterministic pseudo-random values for every symbol, in (0.5, 2.5).
fn values(names: &[&str], seed: u64) -> HashMap<String, f64> {
    let mut s = seed;
    names
        .iter()
        .map(|n| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (
                n.to_string(),
                0.5 + 2.0 * ((s >> 11) as f64 / (1u64 << 53) as f64),
            )
        })
        .collect()
}

fn eval(a: &Arr, v: &HashMap<String, f64>) -> f64 {
    let r = a.residual.as_ref().expect("explicit relation");
    r.eval(&|n| v.get(n).copied())
        .unwrap_or_else(|| panic!("cannot evaluate {r}"))
}

/// `a` equals `want` up to sign, at several random points.
fn same_up_to_sign(a: &Arr, names: &[&str], want: impl Fn(&HashMap<String, f64>) -> f64) {
    let mut sign = 0.0;
    for seed in 1..6 {
        let v = values(names, seed);
        let (got, w) = (eval(a, &v), want(&v));
        assert!(w.abs() > 1e-6, "degenerate test point");
        let s = got / w;
        assert!(
            (s.abs() - 1.0).abs() < 1e-9,
            "{} = {got}, expected ±{w}",
            a.equation()
        );
        if sign == 0.0 {
            sign = s.signum();
        }
        assert_eq!(
            sign,
            s.signum(),
            "sign changes between points: not the same relation"
        );
    }
}

// ---------------------------------------------------------------- Table 1

const TABLE_1: [(&str, [u8; 2]); 9] = [
    ("U_m", [1, 0]),
    ("R_m", [1, 0]),
    ("D_f:i", [1, 1]),
    ("L_m", [1, 0]),
    ("k", [1, 1]),
    ("D_f:w", [1, 1]),
    ("R_a", [0, 1]),
    ("J_a", [0, 1]),
    ("tau", [0, 1]),
];

#[test]
fn shipped_wheel_model_is_the_file_in_models() {
    let on_disk = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/robucar_wheel.bg"),
    )
    .unwrap();
    assert_eq!(on_disk, ROBUCAR_WHEEL);
}

#[test]
fn wheel_fsm_equals_table_1_cell_by_cell() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/robucar_wheel.bg");
    let g = parse_model(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    let f = fault_signature_matrix(&g, false).unwrap();
    assert_eq!(f.residuals, ["r1", "r2"]);
    let names: Vec<&str> = TABLE_1.iter().map(|(n, _)| *n).collect();
    assert_eq!(f.components, names);
    for (i, (name, row)) in TABLE_1.iter().enumerate() {
        assert_eq!(f.matrix[i], row.to_vec(), "row {name}");
    }
    // Mb: every fault is monitorable; Ib: none is isolable with r1, r2 alone
    assert!(f.monitorable().iter().all(|&m| m));
    assert!(f.isolable().iter().all(|&i| !i));
}

#[test]
fn wheel_arrs_are_the_papers_eqs_5_and_6() {
    let d = diagnose(&load_model(None).unwrap()).unwrap();
    assert_eq!(d.arrs.len(), 2);
    let names = [
        "U_m", "R_m", "L_m", "k", "R_a", "J_a", "tau", "i", "w", "d(i)/dt", "d(w)/dt",
    ];
    // (5): U_m - R_m i - L_m di/dt - k w = 0
    same_up_to_sign(&d.arrs[0], &names, |v| {
        v["U_m"] - v["R_m"] * v["i"] - v["L_m"] * v["d(i)/dt"] - v["k"] * v["w"]
    });
    // (6): k i - R_a w - J_a dw/dt - tau = 0
    same_up_to_sign(&d.arrs[1], &names, |v| {
        v["k"] * v["i"] - v["R_a"] * v["w"] - v["J_a"] * v["d(w)/dt"] - v["tau"]
    });
    // and they read like the paper
    assert_eq!(d.arrs[0].equation(), "U_m - R_m*i - L_m*d(i)/dt - k*w = 0");
    assert_eq!(d.arrs[1].equation(), "k*i - R_a*w - J_a*d(w)/dt - tau = 0");
}

#[test]
fn fsm_json_has_the_interface_shape() {
    let out = fsm_command(&FsmRequest {
        json: true,
        ..Default::default()
    })
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    let mut want = [
        "model",
        "residuals",
        "components",
        "matrix",
        "monitorable",
        "isolable",
        "arrs",
    ];
    let mut keys_sorted = keys.clone();
    keys_sorted.sort_unstable();
    want.sort_unstable();
    assert_eq!(keys_sorted, want);
    assert_eq!(v["model"], "robucar_wheel");
    assert_eq!(v["residuals"], serde_json::json!(["r1", "r2"]));
    assert_eq!(
        v["components"],
        serde_json::json!(["U_m", "R_m", "D_f:i", "L_m", "k", "D_f:w", "R_a", "J_a", "tau"])
    );
    let rows: Vec<Vec<u8>> = TABLE_1.iter().map(|(_, r)| r.to_vec()).collect();
    assert_eq!(v["matrix"], serde_json::json!(rows));
    assert_eq!(v["monitorable"], serde_json::json!(vec![true; 9]));
    assert_eq!(v["isolable"], serde_json::json!(vec![false; 9]));
    let arrs = v["arrs"].as_array().unwrap();
    assert_eq!(arrs.len(), 2);
    assert_eq!(arrs[0]["name"], "r1");
    assert_eq!(arrs[0]["equation"], "U_m - R_m*i - L_m*d(i)/dt - k*w = 0");
    assert_eq!(
        arrs[0]["components"],
        serde_json::json!(["U_m", "R_m", "D_f:i", "L_m", "k", "D_f:w"])
    );
    assert_eq!(
        arrs[1]["components"],
        serde_json::json!(["D_f:i", "k", "D_f:w", "R_a", "J_a", "tau"])
    );
}

#[test]
fn fsm_text_table_is_like_table_1() {
    let out = fsm_command(&FsmRequest::default()).unwrap();
    let lines: Vec<&str> = out.lines().collect();
    let head = lines
        .iter()
        .position(|l| l.starts_with("Components"))
        .unwrap();
    let cells = |l: &str| {
        l.split('|')
            .map(|c| c.trim().to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(cells(lines[head]), ["Components", "r1", "r2", "Mb", "Ib"]);
    for (k, (name, row)) in TABLE_1.iter().enumerate() {
        let c = cells(lines[head + 2 + k]);
        assert_eq!(
            c,
            [
                name.to_string(),
                row[0].to_string(),
                row[1].to_string(),
                "1".into(),
                "0".into()
            ]
        );
    }
    assert!(out.contains("r1: U_m - R_m*i - L_m*d(i)/dt - k*w = 0"));
}

// ---------------------------------------------------- beyond the paper

#[test]
fn all_relations_isolate_the_sensors_and_the_torque_constant() {
    let f = fault_signature_matrix(&load_model(None).unwrap(), true).unwrap();
    assert_eq!(f.residuals.len(), 4);
    // the paper's two come first
    assert_eq!(f.arrs[0].equation(), "U_m - R_m*i - L_m*d(i)/dt - k*w = 0");
    let iso: Vec<&str> = f
        .components
        .iter()
        .zip(f.isolable())
        .filter(|(_, i)| *i)
        .map(|(c, _)| c.as_str())
        .collect();
    assert_eq!(iso, ["D_f:i", "k", "D_f:w"]);
    // each extra relation does without one sensor and is still an ARR of the plant
    let names = [
        "U_m",
        "R_m",
        "L_m",
        "k",
        "R_a",
        "J_a",
        "tau",
        "i",
        "w",
        "d(i)/dt",
        "d(w)/dt",
        "d^2(i)/dt^2",
        "d^2(w)/dt^2",
        "d(U_m)/dt",
        "d(tau)/dt",
    ];
    let no_w = f
        .arrs
        .iter()
        .find(|a| !a.components.iter().any(|c| c == "D_f:w"))
        .unwrap();
    // from (5), w = (U - R i - L di/dt)/k; into (6)
    same_up_to_sign(no_w, &names, |v| {
        let w = (v["U_m"] - v["R_m"] * v["i"] - v["L_m"] * v["d(i)/dt"]) / v["k"];
        let dw = (v["d(U_m)/dt"] - v["R_m"] * v["d(i)/dt"] - v["L_m"] * v["d^2(i)/dt^2"]) / v["k"];
        v["k"] * v["i"] - v["R_a"] * w - v["J_a"] * dw - v["tau"]
    });
}

#[test]
fn json_all_relations_cover_every_minimal_relation() {
    let out = fsm_command(&FsmRequest {
        json: true,
        all_relations: true,
        ..Default::default()
    })
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["residuals"].as_array().unwrap().len(), 4);
    assert_eq!(v["arrs"].as_array().unwrap().len(), 4);
    for row in v["matrix"].as_array().unwrap() {
        assert_eq!(row.as_array().unwrap().len(), 4);
    }
    assert_eq!(
        v["isolable"],
        serde_json::json!([false, false, true, false, true, true, false, false, false])
    );
}

#[test]
fn removing_the_speed_sensor_leaves_one_relation() {
    let f = fsm_command(&FsmRequest {
        json: true,
        remove_sensor: vec!["w".into()],
        ..Default::default()
    })
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&f).unwrap();
    assert_eq!(v["residuals"], serde_json::json!(["r1"]));
    let comps = v["components"].as_array().unwrap();
    assert_eq!(comps.len(), 8);
    assert!(!comps.iter().any(|c| c == "D_f:w"));
    // every remaining component is in the one relation, none isolable
    assert_eq!(v["monitorable"], serde_json::json!(vec![true; 8]));
    assert_eq!(v["isolable"], serde_json::json!(vec![false; 8]));
}

#[test]
fn adding_a_second_speed_sensor_isolates_it() {
    let mut req = FsmRequest {
        add_sensor: vec!["Df:v@mechanical".into()],
        ..Default::default()
    };
    let mut g = load_model(None).unwrap();
    platoon::bondgraph::apply_sensor_changes(&mut g, &req.add_sensor, &[]).unwrap();
    let f = fault_signature_matrix(&g, false).unwrap();
    assert_eq!(f.residuals.len(), 3);
    assert_eq!(f.components.last().unwrap(), "D_f:v");
    let i = f.components.iter().position(|c| c == "D_f:v").unwrap();
    assert!(f.isolable()[i]);
    assert_eq!(f.arrs[2].equation(), "v - w = 0");
    // bad what-ifs are usage errors (exit code 2)
    req.add_sensor = vec!["Df:v@nowhere".into()];
    let e = fsm_command(&req).unwrap_err();
    assert!(matches!(e, Error::Usage(_)) && e.exit_code() == 2, "{e}");
    req.add_sensor = vec!["Df:v".into()];
    assert_eq!(fsm_command(&req).unwrap_err().exit_code(), 2);
    req.add_sensor.clear();
    req.remove_sensor = vec!["x".into()];
    let e = fsm_command(&req).unwrap_err();
    assert!(e.to_string().contains("'x'"), "{e}");
    assert_eq!(e.exit_code(), 2);
}

// ----------------------------------------------------- textbook graphs

#[test]
fn rlc_circuit_causality_and_state_equations() {
    let g = model("1 loop\nSe V -> loop\nR R <- loop\nI L <- loop\nC C <- loop\n");
    let ca = assign_causality(&g, Preference::Integral).unwrap();
    let c = |n: &str| ca.storage_causality(g.node(n).unwrap()).unwrap();
    assert_eq!(c("L"), StorageCausality::Integral);
    assert_eq!(c("C"), StorageCausality::Integral);
    let ca = assign_causality(&g, Preference::Derivative).unwrap();
    let c = |n: &str| ca.storage_causality(g.node(n).unwrap()).unwrap();
    assert_eq!(c("L"), StorageCausality::Derivative);
    assert_eq!(c("C"), StorageCausality::Derivative);
    let se = state_equations(&g).unwrap();
    assert_eq!(se.states, ["p_L", "q_C"]);
    let v = values(&["V", "R", "L", "C", "p_L", "q_C"], 7);
    let ev = |k: usize| se.derivatives[k].eval(&|n| v.get(n).copied()).unwrap();
    // dp/dt = V - R p/L - q/C ; dq/dt = p/L
    let want0 = v["V"] - v["R"] * v["p_L"] / v["L"] - v["q_C"] / v["C"];
    assert!((ev(0) - want0).abs() < 1e-12, "{se}");
    assert!((ev(1) - v["p_L"] / v["L"]).abs() < 1e-12, "{se}");
}

#[test]
fn mass_spring_damper_causality_and_state_equations() {
    let g = model("1 v\nSe F -> v\nI m <- v\nC C_s <- v\nR b <- v\n");
    let se = state_equations(&g).unwrap();
    assert!(se
        .storage
        .iter()
        .all(|(_, c)| *c == StorageCausality::Integral));
    let v = values(&["F", "m", "C_s", "b", "p_m", "q_C_s"], 3);
    let ev = |k: usize| se.derivatives[k].eval(&|n| v.get(n).copied()).unwrap();
    let want = v["F"] - v["q_C_s"] / v["C_s"] - v["b"] * v["p_m"] / v["m"];
    assert!((ev(0) - want).abs() < 1e-12, "{se}");
    assert!((ev(1) - v["p_m"] / v["m"]).abs() < 1e-12, "{se}");
    let ca = assign_causality(&g, Preference::Derivative).unwrap();
    assert!(ca
        .storage
        .iter()
        .all(|(_, c)| *c == StorageCausality::Derivative));
}

#[test]
fn dc_motor_causality_and_state_equations() {
    // the wheel's bond graph is a DC motor driving an inertia
    let g = load_model(Some("robucar_wheel")).unwrap();
    let se = state_equations(&g).unwrap();
    assert_eq!(se.states, ["p_L_m", "p_J_a"]);
    let v = values(
        &[
            "U_m", "R_m", "L_m", "k", "R_a", "J_a", "tau", "p_L_m", "p_J_a",
        ],
        11,
    );
    let ev = |k: usize| se.derivatives[k].eval(&|n| v.get(n).copied()).unwrap();
    let (i, w) = (v["p_L_m"] / v["L_m"], v["p_J_a"] / v["J_a"]);
    // docs/model.md, "One wheel drive": L di/dt = U - R i - k w ; J dw/dt = k i - R_a w - tau
    assert!(
        (ev(0) - (v["U_m"] - v["R_m"] * i - v["k"] * w)).abs() < 1e-12,
        "{se}"
    );
    assert!(
        (ev(1) - (v["k"] * i - v["R_a"] * w - v["tau"])).abs() < 1e-12,
        "{se}"
    );
    let ca = assign_causality(&g, Preference::Derivative).unwrap();
    assert!(ca
        .storage
        .iter()
        .all(|(_, c)| *c == StorageCausality::Derivative));
}

#[test]
fn causal_conflict_is_an_error_naming_the_elements() {
    let g = model("1 j\nSf F1 -> j\nSf F2 -> j\nR R <- j\nDf:v@j\n");
    let e = assign_causality(&g, Preference::Integral).unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("causal conflict") && s.contains("F1") && s.contains("F2") && s.contains("'j'"),
        "{s}"
    );
    // bad input: exit code 2, located at the second source
    assert_eq!(e.exit_code(), 2);
    assert!(s.starts_with("test.bg:3:4: "), "{s}");
    // the FSM refuses the model with the same message
    let e = fault_signature_matrix(&g, false).unwrap_err();
    assert!(e.to_string().contains("F2"), "{e}");
}

#[test]
fn algebraic_loop_is_an_error_naming_the_resistors() {
    let g = model("1 a c\n0 b\nSe E -> a\nR R1 <- a\nbond a -> b\nR R2 <- b\nbond b -> c\nR R3 <- c\nC C <- c\n");
    let s = state_equations(&g).unwrap_err().to_string();
    assert!(
        s.contains("algebraic loop") && s.contains("R1") && s.contains("R2"),
        "{s}"
    );
}

// --------------------------------------------------------------- errors

#[test]
fn malformed_model_file_is_an_input_error_with_its_line() {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    write!(f, "model broken\n1 j\nSe U -> j\nR R_m <- jj\n").unwrap();
    let path = f.path().to_string_lossy().into_owned();
    let e = fsm_command(&FsmRequest {
        model: Some(path.clone()),
        ..Default::default()
    })
    .unwrap_err();
    match &e {
        Error::Input {
            path: p,
            line,
            column,
            message,
        } => {
            assert_eq!(p, f.path());
            assert_eq!(*line, 4);
            assert_eq!(*column, 10);
            assert!(message.contains("'jj'"), "{message}");
        }
        other => panic!("expected Error::Input, got {other:?}"),
    }
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().starts_with(&format!("{path}:4:10:")), "{e}");
}

#[test]
fn model_file_errors_give_their_line() {
    let cases = [
        ("1 j\nSe U -> j\nR R <- j\nFoo x\n", 4),
        ("1 j\nSe U -> j\nGY k j -> \n", 3),
        ("0 j\nSe U -> j\nR R <- j\nDf:i@j\n", 4),
        ("1 j\nSe U -> j\nR R = 1/ <- j\n", 3),
        ("1 j\nSe U -> j\nR U <- j\n", 3),
    ];
    for (text, line) in cases {
        match parse_model(text, Path::new("m.bg")) {
            Err(Error::Input { line: l, .. }) => assert_eq!(l, line, "{text}"),
            other => panic!("{text}: expected an input error, got {other:?}"),
        }
    }
}

#[test]
fn missing_model_file_is_a_usage_error() {
    let e = fsm_command(&FsmRequest {
        model: Some("/nonexistent/model.bg".into()),
        ..Default::default()
    })
    .unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("robucar_wheel"), "{e}");
}

// ---------------------------------------------------------- body model

#[test]
fn body_arrs_are_the_body_dynamics_and_kinematics() {
    let d = diagnose(&load_model(Some("robucar_body")).unwrap()).unwrap();
    assert_eq!(d.arrs.len(), 5);
    let mut names = vec![
        "m", "J", "R_res", "a", "b", "c", "theta", "vx", "vy", "r", "Xd", "Yd", "d(vx)/dt",
        "d(vy)/dt", "d(r)/dt",
    ];
    let forces: Vec<String> = (1..=4)
        .flat_map(|j| [format!("F_x{j}"), format!("F_y{j}")])
        .collect();
    names.extend(forces.iter().map(String::as_str));
    let sum =
        |v: &HashMap<String, f64>, x: char| (1..=4).map(|j| v[&format!("F_{x}{j}")]).sum::<f64>();
    // docs/model.md, "The body": m (dvx/dt - vy r) = sum F_x - F_res ; m (dvy/dt + vx r) = sum F_y
    same_up_to_sign(&d.arrs[0], &names, |v| {
        v["m"] * (v["d(vx)/dt"] - v["vy"] * v["r"]) - sum(v, 'x') + v["R_res"] * v["vx"]
    });
    same_up_to_sign(&d.arrs[1], &names, |v| {
        v["m"] * (v["d(vy)/dt"] + v["vx"] * v["r"]) - sum(v, 'y')
    });
    // J dr/dt = sum_j px_j F_yj - py_j F_xj, wheels at (a, c), (a, -c), (-b, c), (-b, -c)
    same_up_to_sign(&d.arrs[2], &names, |v| {
        let p = [
            (v["a"], v["c"]),
            (v["a"], -v["c"]),
            (-v["b"], v["c"]),
            (-v["b"], -v["c"]),
        ];
        let m: f64 = (1..=4)
            .map(|j| p[j - 1].0 * v[&format!("F_y{j}")] - p[j - 1].1 * v[&format!("F_x{j}")])
            .sum();
        v["J"] * v["d(r)/dt"] - m
    });
    // road-frame kinematics
    same_up_to_sign(&d.arrs[3], &names, |v| {
        v["Xd"] - v["vx"] * v["theta"].cos() + v["vy"] * v["theta"].sin()
    });
    same_up_to_sign(&d.arrs[4], &names, |v| {
        v["Yd"] - v["vx"] * v["theta"].sin() - v["vy"] * v["theta"].cos()
    });
    let f = fault_signature_matrix(&load_model(Some("robucar_body")).unwrap(), false).unwrap();
    assert!(f.monitorable().iter().all(|&m| m));
}

#[test]
fn body_minimal_relations_agree_with_exhaustive_search() {
    let g = load_model(Some("robucar_body")).unwrap();
    let d = diagnose(&g).unwrap();
    let fast = mso::find_msos(&d.system);
    assert!(fast.len() > d.arrs.len());
    assert_eq!(fast, mso::find_msos_exhaustive(&d.system));
    // more relations isolate more faults
    let f5 = fault_signature_matrix(&g, false).unwrap();
    let fa = fault_signature_matrix(&g, true).unwrap();
    let count = |v: Vec<bool>| v.into_iter().filter(|&b| b).count();
    assert!(count(fa.isolable()) > count(f5.isolable()));
}

#[test]
fn body_what_if_without_the_yaw_rate_sensor() {
    let f = fsm_command(&FsmRequest {
        model: Some("robucar_body".into()),
        json: true,
        remove_sensor: vec!["Df:r".into()],
        ..Default::default()
    })
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&f).unwrap();
    // vx, vy, Xd, Yd remain: four relations, the yaw junction gives none
    assert_eq!(v["residuals"].as_array().unwrap().len(), 4);
    assert!(!v["components"]
        .as_array()
        .unwrap()
        .iter()
        .any(|c| c == "D_f:r"));
}

/// The platoon level's link model (Fig. 5): the broadcast signals' own
/// relation, the range rate against the two speeds, and the follower's
/// dynamics under the law; a fault of the broadcast speed, of the range
/// sensor and of the own speed sensor have signatures of their own.
#[test]
fn link_relations_tell_v2v_range_and_speed_sensor_faults_apart() {
    let g = load_model(Some("robucar_link")).unwrap();
    let d = diagnose(&g).unwrap();
    assert_eq!(d.arrs.len(), 3);
    let names = [
        "F_pred",
        "m_pred",
        "R_pred",
        "v_pred",
        "K_s",
        "B_s",
        "s_rate",
        "m",
        "R_res",
        "v",
        "d(v_pred)/dt",
        "d(s_rate)/dt",
        "int(s_rate)",
    ];
    // the predecessor's dynamics from its broadcast drive and speed
    same_up_to_sign(&d.arrs[0], &names, |v| {
        v["F_pred"] - v["m_pred"] * v["d(v_pred)/dt"] - v["R_pred"] * v["v_pred"]
    });
    // the gap's rate is the speed difference
    same_up_to_sign(&d.arrs[1], &names, |v| v["s_rate"] - (v["v_pred"] - v["v"]));
    // the follower's dynamics under the law, its speed v_pred - s_rate:
    // m dv/dt + R_res v = K_s (s - s0) + B_s ds/dt
    same_up_to_sign(&d.arrs[2], &names, |v| {
        let (dv, speed) = (
            v["d(v_pred)/dt"] - v["d(s_rate)/dt"],
            v["v_pred"] - v["s_rate"],
        );
        v["m"] * dv + v["R_res"] * speed - v["K_s"] * v["int(s_rate)"] - v["B_s"] * v["s_rate"]
    });
    let f = fault_signature_matrix(&g, false).unwrap();
    let sig = |c: &str| f.signature(c).unwrap().to_vec();
    assert_eq!(sig("D_f:v_pred"), [1, 1, 1]);
    assert_eq!(sig("D_f:s_rate"), [0, 1, 1]);
    assert_eq!(sig("D_f:v"), [0, 1, 0]);
    assert_eq!(sig("F_pred"), [1, 0, 0]);
    assert!(f.monitorable().iter().all(|&m| m));
    let json = f.to_json();
    let isolable: Vec<&str> = json
        .components
        .iter()
        .zip(f.isolable())
        .filter(|(_, i)| *i)
        .map(|(c, _)| c.as_str())
        .collect();
    assert_eq!(isolable, ["D_f:v_pred", "D_f:s_rate", "D_f:v"]);
}
