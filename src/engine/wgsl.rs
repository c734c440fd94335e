//! The WGSL sources (compiled into the binary), their baking into a kernel's
//! source ([`KernelSource`]: the platoon size and workgroup size written into
//! the `@host-constants` blocks) and their validation by naga.
//!
//! A kernel is one WGSL module made by concatenating files of `shaders/`:
//! library files (functions, structs, constants; no bindings, no entry point)
//! and one kernel file (bindings and `@compute` entry points). WGSL
//! module-scope declarations may appear in any order, so the order of the
//! library files does not matter; names must be unique across files.

use crate::model::MAX_VEHICLES;
use crate::{Error, GpuFailure, Result};
use std::collections::{BTreeMap, BTreeSet};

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
        Error::gpu(
            GpuFailure::Shader,
            format!(
                "{}: WGSL parse error in {}: {}\n{}",
                source.where_(e.location(&source.text)),
                source.label(),
                e.message(),
                e.emit_to_string_with_path(&source.text, CONCATENATION)
            ),
        )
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
        Error::gpu(
            GpuFailure::Shader,
            format!(
                "{}: WGSL validation error in {}: {}\n{}",
                source.where_(loc.or_else(|| e.location(&source.text))),
                source.label(),
                e,
                e.emit_to_string_with_path(&source.text, CONCATENATION)
            ),
        )
    })?;
    Ok(Validated {
        source,
        module,
        info,
    })
}

// ---- baking: the platoon size and workgroup size written into a kernel's source ----

/// A value the host writes into a shader's `@host-constants` block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HostConst {
    F32(f32),
    U32(u32),
}

impl HostConst {
    fn wgsl(self, name: &str, ty: &str) -> Result<String> {
        match (self, ty) {
            (HostConst::U32(x), "u32") => Ok(format!("{x}u")),
            (HostConst::F32(x), "f32") if x.is_finite() => Ok(format!("{x:e}f")),
            (HostConst::F32(x), "f32") => Err(Error::gpu(
                GpuFailure::Shader,
                format!("shader constant {name} = {x}: not a finite number"),
            )),
            _ => Err(Error::gpu(
                GpuFailure::Shader,
                format!("shader constant {name}: declared {ty}, the host has {self:?}"),
            )),
        }
    }
}

const BLOCK_BEGIN: &str = "// @host-constants-begin";
const BLOCK_END: &str = "// @host-constants-end";

/// The values of the `@host-constants` blocks of `shaders/` for platoons of
/// `n` vehicles.
pub fn host_constants(n: usize) -> Result<BTreeMap<&'static str, HostConst>> {
    host_constants_with(n, DEFAULT_WORKGROUP_SIZE)
}

/// The host constants for platoons of `n` vehicles and `workgroup_size`
/// invocations per workgroup.
pub fn host_constants_with(
    n: usize,
    workgroup_size: u32,
) -> Result<BTreeMap<&'static str, HostConst>> {
    if n == 0 || n > MAX_VEHICLES {
        return Err(Error::gpu(
            GpuFailure::Batch,
            format!("the GPU backend runs platoons of 1 to {MAX_VEHICLES} vehicles, not {n}"),
        ));
    }
    if workgroup_size == 0 || workgroup_size > 1024 {
        return Err(Error::gpu(
            GpuFailure::Shader,
            format!("a workgroup of {workgroup_size} invocations: expected 1 to 1024"),
        ));
    }
    Ok(BTreeMap::from([
        ("NV", HostConst::U32(n as u32)),
        ("WORKGROUP_SIZE", HostConst::U32(workgroup_size)),
    ]))
}

/// Invocations per workgroup unless `gpu_backend::GpuOptions::workgroup_size` says otherwise.
pub const DEFAULT_WORKGROUP_SIZE: u32 = 64;

/// `text` with the `const` lines of its `@host-constants` blocks rewritten
/// from `values`; every constant of a block must have a value.
pub fn bake_constants(
    file: &WgslFile<'_>,
    values: &BTreeMap<&'static str, HostConst>,
) -> Result<String> {
    let mut out = String::with_capacity(file.text.len() + 256);
    let mut in_block = false;
    for (no, line) in file.text.lines().enumerate() {
        let trimmed = line.trim();
        if trimmed.starts_with(BLOCK_BEGIN) {
            in_block = true;
        } else if trimmed.starts_with(BLOCK_END) {
            in_block = false;
        } else if in_block && trimmed.starts_with("const ") {
            let (name, ty) = parse_const(trimmed).ok_or_else(|| {
                Error::gpu(
                    GpuFailure::Shader,
                    format!(
                        "{}:{}: a host constant must read `const NAME: TYPE = VALUE;`",
                        file.name,
                        no + 1
                    ),
                )
            })?;
            let value = values.get(name).ok_or_else(|| {
                Error::gpu(
                    GpuFailure::Shader,
                    format!(
                        "{}:{}: no host value for the shader constant {name}",
                        file.name,
                        no + 1
                    ),
                )
            })?;
            out.push_str(&format!(
                "const {name}: {ty} = {};\n",
                value.wgsl(name, ty)?
            ));
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    if in_block {
        return Err(Error::gpu(
            GpuFailure::Shader,
            format!("{}: a host-constants block is not closed", file.name),
        ));
    }
    Ok(out)
}

fn parse_const(line: &str) -> Option<(&str, &str)> {
    let rest = line.strip_prefix("const ")?;
    let (name, rest) = rest.split_once(':')?;
    let (ty, _) = rest.split_once('=')?;
    Some((name.trim(), ty.trim()))
}

/// The names of the constants of every `@host-constants` block in `files`.
pub fn declared_host_constants(files: &[WgslFile<'_>]) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    for f in files {
        let mut in_block = false;
        for line in f.text.lines().map(str::trim) {
            if line.starts_with(BLOCK_BEGIN) {
                in_block = true;
            } else if line.starts_with(BLOCK_END) {
                in_block = false;
            } else if in_block {
                if let Some((name, _)) = parse_const(line) {
                    names.insert(name.to_string());
                }
            }
        }
    }
    names
}

/// A kernel's WGSL files with the campaign's constants baked in.
#[derive(Debug, Clone)]
pub struct KernelSource {
    files: Vec<(&'static str, String)>,
}

impl KernelSource {
    fn baked(n: usize, workgroup_size: u32, files: &[WgslFile<'static>]) -> Result<Self> {
        let values = host_constants_with(n, workgroup_size)?;
        Ok(KernelSource {
            files: files
                .iter()
                .map(|f| Ok((f.name, bake_constants(f, &values)?)))
                .collect::<Result<_>>()?,
        })
    }

    /// The campaign kernel (`run_lanes`) for platoons of `n` vehicles.
    pub fn campaign(n: usize) -> Result<Self> {
        Self::campaign_with(n, DEFAULT_WORKGROUP_SIZE)
    }

    /// The campaign kernel with `workgroup_size` invocations per workgroup.
    pub fn campaign_with(n: usize, workgroup_size: u32) -> Result<Self> {
        let mut files = LIBRARY.to_vec();
        files.push(KERNEL);
        Self::baked(n, workgroup_size, &files)
    }

    /// The parity test kernel (`shaders/parity_kernel.wgsl`).
    pub fn parity() -> Result<Self> {
        let mut files = LIBRARY.to_vec();
        files.push(PARITY_KERNEL);
        Self::baked(4, DEFAULT_WORKGROUP_SIZE, &files)
    }

    pub fn files(&self) -> Vec<WgslFile<'_>> {
        self.files
            .iter()
            .map(|(name, text)| WgslFile { name, text })
            .collect()
    }

    /// All files concatenated (the key of a compiled kernel).
    pub fn text(&self) -> String {
        self.files.iter().map(|(_, t)| t.as_str()).collect()
    }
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

    #[test]
    fn every_block_constant_has_a_host_value_and_back() {
        let values = host_constants(4).unwrap();
        let mut files = LIBRARY.to_vec();
        files.push(KERNEL);
        files.push(PARITY_KERNEL);
        let declared = declared_host_constants(&files);
        let given: BTreeSet<String> = values.keys().map(|s| s.to_string()).collect();
        assert_eq!(declared, given);
        assert!(host_constants(0).is_err());
        assert!(host_constants(MAX_VEHICLES + 1).is_err());
    }

    #[test]
    fn the_platoon_size_is_baked_in() {
        for n in [1usize, 4, 9] {
            let src = KernelSource::campaign(n).unwrap();
            assert!(src.text().contains(&format!("const NV: u32 = {n}u;")));
            let v = validate(&src.files()).unwrap();
            let (_, c) = v
                .module
                .constants
                .iter()
                .find(|(_, c)| c.name.as_deref() == Some("NV"))
                .unwrap();
            assert!(matches!(
                v.module.global_expressions[c.init],
                naga::Expression::Literal(naga::Literal::U32(x)) if x as usize == n
            ));
        }
    }

    #[test]
    fn a_missing_constant_is_an_error() {
        let err = bake_constants(&KERNEL, &BTreeMap::new())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("NV") && err.starts_with("kernel.wgsl:"),
            "{err}"
        );
    }
}
