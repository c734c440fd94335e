//! The WGSL sources (compiled into the binary) and their validation by naga.
//!
//! A kernel is one WGSL module made by concatenating files of `shaders/`:
//! library files (functions, structs, constants; no bindings, no entry point)
//! and one kernel file (bindings and `@compute` entry points). WGSL
//! module-scope declarations may appear in any order, so the order of the
//! library files does not matter; names must be unique across files.

use crate::{Error, Result};

/// One shader file: its name (for messages) and its text.
#[derive(Debug, Clone, Copy)]
pub struct WgslFile<'a> {
    pub name: &'a str,
    pub text: &'a str,
}

/// `shaders/rng.wgsl`: Philox4x32-10 and `RunRng`, mirroring `crate::rng`.
pub const RNG: WgslFile<'static> = WgslFile {
    name: "rng.wgsl",
    text: include_str!("../../shaders/rng.wgsl"),
};

/// `shaders/rng_test_kernel.wgsl`: entry points that evaluate `rng.wgsl`
/// for the parity tests (compile it after [`RNG`]).
pub const RNG_TEST_KERNEL: WgslFile<'static> = WgslFile {
    name: "rng_test_kernel.wgsl",
    text: include_str!("../../shaders/rng_test_kernel.wgsl"),
};

/// `shaders/model.wgsl`: the wheel, body, split-state RK4 and interdistance
/// law, mirroring `crate::model` and `crate::sim::integrator`.
pub const MODEL: WgslFile<'static> = WgslFile {
    name: "model.wgsl",
    text: include_str!("../../shaders/model.wgsl"),
};

/// `shaders/faults.wgsl`: fault severities and effects, mirroring `crate::faults`.
pub const FAULTS: WgslFile<'static> = WgslFile {
    name: "faults.wgsl",
    text: include_str!("../../shaders/faults.wgsl"),
};

/// `shaders/fdi.wgsl`: ARR windows, coherence, decisions and sensor noise,
/// mirroring `crate::fdi`.
pub const FDI: WgslFile<'static> = WgslFile {
    name: "fdi.wgsl",
    text: include_str!("../../shaders/fdi.wgsl"),
};

/// `shaders/policy.wgsl`: the reconfiguration policies, mirroring `crate::reconfig`.
pub const POLICY: WgslFile<'static> = WgslFile {
    name: "policy.wgsl",
    text: include_str!("../../shaders/policy.wgsl"),
};

/// `shaders/kernel.wgsl`: the campaign kernel (`run_lanes`), mirroring
/// `crate::sim::PlatoonSim::step`.
pub const KERNEL: WgslFile<'static> = WgslFile {
    name: "kernel.wgsl",
    text: include_str!("../../shaders/kernel.wgsl"),
};

/// `shaders/parity_kernel.wgsl`: entry points evaluating single functions of
/// the library files for the parity tests.
pub const PARITY_KERNEL: WgslFile<'static> = WgslFile {
    name: "parity_kernel.wgsl",
    text: include_str!("../../shaders/parity_kernel.wgsl"),
};

/// The library files every campaign kernel is compiled from (before its
/// kernel file).
pub const LIBRARY: [WgslFile<'static>; 5] = [RNG, MODEL, FAULTS, FDI, POLICY];

/// True when `text` declares an entry point (`@compute`, `@vertex` or
/// `@fragment` outside `//` comments): the rule that tells kernel files from
/// library files.
pub fn has_entry_point(text: &str) -> bool {
    text.lines().any(|line| {
        let code = line.split("//").next().unwrap_or("");
        ["@compute", "@vertex", "@fragment"]
            .iter()
            .any(|attr| code.contains(attr))
    })
}

/// Several files concatenated into one WGSL module, remembering where each
/// file starts so that naga's line numbers can be mapped back.
#[derive(Debug, Clone)]
pub struct Concatenated {
    pub text: String,
    /// (file name, first line in `text`, 1-based; number of lines).
    spans: Vec<(String, u32, u32)>,
}

impl Concatenated {
    pub fn new(files: &[WgslFile<'_>]) -> Self {
        let mut text = String::new();
        let mut spans = Vec::with_capacity(files.len());
        let mut line = 1u32;
        for f in files {
            text.push_str("// ---- ");
            text.push_str(f.name);
            text.push_str(" ----\n");
            line += 1;
            let n = f.text.lines().count() as u32;
            spans.push((f.name.to_string(), line, n));
            text.push_str(f.text);
            if !f.text.ends_with('\n') {
                text.push('\n');
            }
            line += n;
        }
        Concatenated { text, spans }
    }

    /// The file and 1-based line of line `line` of the concatenation.
    pub fn locate(&self, line: u32) -> Option<(&str, u32)> {
        self.spans
            .iter()
            .find(|(_, first, n)| line >= *first && line < first + n)
            .map(|(name, first, _)| (name.as_str(), line - first + 1))
    }

    fn where_(&self, loc: Option<naga::SourceLocation>) -> String {
        match loc.and_then(|l| {
            self.locate(l.line_number)
                .map(|(f, line)| (f, line, l.line_position))
        }) {
            Some((file, line, col)) => format!("{file}:{line}:{col}"),
            None => "<wgsl>".to_string(),
        }
    }

    fn label(&self) -> String {
        let names: Vec<&str> = self.spans.iter().map(|s| s.0.as_str()).collect();
        names.join(" + ")
    }
}

/// How naga's annotated reports name the concatenated text (their line
/// numbers count from the first file).
const CONCATENATION: &str = "<concatenation>";

/// A parsed and validated module.
#[derive(Debug)]
pub struct Validated {
    pub source: Concatenated,
    pub module: naga::Module,
    pub info: naga::valid::ModuleInfo,
}

/// Parses and validates the concatenation of `files` with naga, with every
/// validation check on and the capabilities of a plain WebGPU device. Errors
/// name the file, line and column, followed by naga's annotated report.
pub fn validate(files: &[WgslFile<'_>]) -> Result<Validated> {
    let source = Concatenated::new(files);
    let module = naga::front::wgsl::parse_str(&source.text).map_err(|e| {
        Error::Other(format!(
            "{}: WGSL parse error in {}: {}\n{}",
            source.where_(e.location(&source.text)),
            source.label(),
            e.message(),
            e.emit_to_string_with_path(&source.text, CONCATENATION)
        ))
    })?;
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    );
    let info = validator.validate(&module).map_err(|e| {
        // The innermost span (an expression, say) rather than the first
        // (its whole function).
        let loc = e
            .spans()
            .filter(|(span, _)| span.is_defined())
            .last()
            .map(|(span, _)| span.location(&source.text));
        Error::Other(format!(
            "{}: WGSL validation error in {}: {}\n{}",
            source.where_(loc.or_else(|| e.location(&source.text))),
            source.label(),
            e,
            e.emit_to_string_with_path(&source.text, CONCATENATION)
        ))
    })?;
    Ok(Validated {
        source,
        module,
        info,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entry_points_are_told_from_library_files() {
        assert!(has_entry_point(RNG_TEST_KERNEL.text));
        assert!(!has_entry_point(RNG.text));
        assert!(!has_entry_point("// @compute in a comment\nfn f() {}\n"));
    }

    #[test]
    fn errors_name_the_right_file_and_line() {
        let lib = WgslFile {
            name: "lib.wgsl",
            text: "fn one() -> u32 {\n    return 1u;\n}\n",
        };
        let bad = WgslFile {
            name: "bad.wgsl",
            text: "fn two() -> u32 {\n    return one() + 1.5;\n}\n",
        };
        let err = validate(&[lib, bad]).unwrap_err().to_string();
        assert!(err.starts_with("bad.wgsl:2:"), "{err}");
        let err = validate(&[WgslFile {
            name: "syntax.wgsl",
            text: "fn f() {\n  let x = ;\n}\n",
        }])
        .unwrap_err()
        .to_string();
        assert!(err.starts_with("syntax.wgsl:2:"), "{err}");
        assert!(validate(&[lib]).is_ok());
    }
}
