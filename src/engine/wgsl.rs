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
    host_constants_roc(n, workgroup_size, 0)
}

/// The host constants with `roc_levels` threshold ROC levels (0: none; at
/// most [`crate::sim::platoon_sim::MAX_ROC_LEVELS`]).
pub fn host_constants_roc(
    n: usize,
    workgroup_size: u32,
    roc_levels: usize,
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
    if roc_levels > crate::sim::platoon_sim::MAX_ROC_LEVELS {
        return Err(Error::gpu(
            GpuFailure::Batch,
            format!(
                "{roc_levels} threshold ROC levels: the kernel takes at most {}",
                crate::sim::platoon_sim::MAX_ROC_LEVELS
            ),
        ));
    }
    Ok(BTreeMap::from([
        ("NV", HostConst::U32(n as u32)),
        ("WORKGROUP_SIZE", HostConst::U32(workgroup_size)),
        ("ROC_LEVELS", HostConst::U32(roc_levels as u32)),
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

// ---- written-out loops: `for` loops marked `// @unroll`, expanded at bake time ----

/// The marker, in a `//` comment on a `for` line, of a loop to write out.
const UNROLL: &str = "@unroll";

/// The `const NAME: u32 = <digits>u;` declarations of `texts` (module-scope
/// constants such as `NS`, and the baked `NV`): what an unrolled loop's bound
/// may name.
pub fn u32_constants<'a>(texts: impl Iterator<Item = &'a str>) -> BTreeMap<String, u32> {
    let mut out = BTreeMap::new();
    for line in texts.flat_map(str::lines) {
        let code = line.split("//").next().unwrap_or("").trim();
        let Some((name, ty)) = parse_const(code) else {
            continue;
        };
        if ty != "u32" || line.starts_with(char::is_whitespace) {
            continue;
        }
        let value = code
            .split_once('=')
            .map(|(_, v)| v.trim().trim_end_matches(';').trim());
        if let Some(x) = value
            .and_then(|v| v.strip_suffix('u'))
            .and_then(|v| v.parse::<u32>().ok())
        {
            out.insert(name.to_string(), x);
        }
    }
    out
}

fn is_ident_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// `code` with the identifier `name` (not a member after `.`) replaced by `with`.
fn substitute(code: &str, name: &str, with: &str) -> String {
    let mut out = String::with_capacity(code.len() + 16);
    let chars: Vec<char> = code.chars().collect();
    let pat: Vec<char> = name.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let starts = chars[i..].starts_with(&pat)
            && (i == 0 || !(is_ident_char(chars[i - 1]) || chars[i - 1] == '.'))
            && chars.get(i + pat.len()).is_none_or(|&c| !is_ident_char(c));
        if starts {
            out.push_str(with);
            i += pat.len();
        } else {
            out.push(chars[i]);
            i += 1;
        }
    }
    out
}

/// Whether `code` has the keyword `word`.
fn has_word(code: &str, word: &str) -> bool {
    substitute(code, word, "\u{1}").contains('\u{1}')
}

/// The loop variable and trip count of a marked `for` line:
/// `for (var NAME = 0u; NAME < BOUND; NAME = NAME + 1u) { // @unroll`, BOUND
/// a literal (`4u`) or a constant of `bounds`.
fn unroll_header(code: &str, bounds: &BTreeMap<String, u32>) -> Option<(String, u32)> {
    let rest = code
        .trim()
        .strip_prefix("for")?
        .trim_start()
        .strip_prefix('(')?;
    let rest = rest.trim_start().strip_prefix("var ")?;
    let (name, rest) = rest.split_once('=')?;
    let name = name.trim();
    let (init, rest) = rest.split_once(';')?;
    let (cond, rest) = rest.split_once(';')?;
    let (incr, rest) = rest.split_once(')')?;
    if init.trim() != "0u" || rest.trim() != "{" {
        return None;
    }
    let bound = cond
        .trim()
        .strip_prefix(name)?
        .trim_start()
        .strip_prefix('<')?
        .trim();
    let n = match bound.strip_suffix('u').and_then(|b| b.parse::<u32>().ok()) {
        Some(n) => n,
        None => *bounds.get(bound)?,
    };
    let step = format!("{name} = {name} + 1u");
    (incr.trim() == step).then(|| (name.to_string(), n))
}

/// `file`'s text with every `for` loop marked `// @unroll` written out: its
/// body once per value of the loop variable, each copy in its own block
/// with the variable replaced by the literal (`j` -> `2u`), so every index
/// it computes is a constant. A marked loop must count up from `0u` by
/// `1u` to a literal or a `u32` constant of `bounds`, end at a `}` line
/// indented as its `for`, and have no `break` or `continue` of its own.
/// Marked loops nest. Shader errors then name lines of the written-out text.
pub fn unroll_loops(file: &WgslFile<'_>, bounds: &BTreeMap<String, u32>) -> Result<String> {
    let lines: Vec<&str> = file.text.lines().collect();
    let mut out = String::with_capacity(file.text.len() * 2);
    unroll_lines(file.name, &lines, 0, bounds, &mut out)?;
    Ok(out)
}

fn unroll_lines(
    name: &str,
    lines: &[&str],
    first_line: usize,
    bounds: &BTreeMap<String, u32>,
    out: &mut String,
) -> Result<()> {
    let fail = |no: usize, what: &str| {
        Err(Error::gpu(
            GpuFailure::Shader,
            format!("{name}:{}: {what}", first_line + no + 1),
        ))
    };
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let (code, comment) = line.split_once("//").unwrap_or((line, ""));
        if !comment.trim_start().starts_with(UNROLL) {
            out.push_str(line);
            out.push('\n');
            i += 1;
            continue;
        }
        let Some((var, n)) = unroll_header(code, bounds) else {
            return fail(
                i,
                "`// @unroll` marks `for (var NAME = 0u; NAME < BOUND; NAME = NAME + 1u) {`, \
                 BOUND a literal or a u32 constant",
            );
        };
        let indent = &line[..line.len() - line.trim_start().len()];
        let close = format!("{indent}}}");
        let Some(end) = (i + 1..lines.len()).find(|&e| lines[e].trim_end() == close) else {
            return fail(
                i,
                "an unrolled loop must end at a `}` line indented as its `for`",
            );
        };
        let body = &lines[i + 1..end];
        if let Some(b) = body.iter().position(|l| {
            let c = l.split("//").next().unwrap_or("");
            has_word(c, "break") || has_word(c, "continue")
        }) {
            return fail(i + 1 + b, "an unrolled loop cannot `break` or `continue`");
        }
        for value in 0..n {
            out.push_str(&format!("{indent}{{ // {var} = {value}u\n"));
            let lit = format!("{value}u");
            let copy: Vec<String> = body.iter().map(|l| substitute(l, &var, &lit)).collect();
            let copy: Vec<&str> = copy.iter().map(String::as_str).collect();
            unroll_lines(name, &copy, first_line + i + 1, bounds, out)?;
            out.push_str(&close);
            out.push('\n');
        }
        i = end + 1;
    }
    Ok(())
}

/// A kernel's WGSL files with the campaign's constants baked in.
#[derive(Debug, Clone)]
pub struct KernelSource {
    files: Vec<(&'static str, String)>,
}

impl KernelSource {
    fn baked(
        n: usize,
        workgroup_size: u32,
        roc_levels: usize,
        files: &[WgslFile<'static>],
    ) -> Result<Self> {
        let values = host_constants_roc(n, workgroup_size, roc_levels)?;
        let baked: Vec<(&'static str, String)> = files
            .iter()
            .map(|f| Ok((f.name, bake_constants(f, &values)?)))
            .collect::<Result<_>>()?;
        let bounds = u32_constants(baked.iter().map(|(_, t)| t.as_str()));
        Ok(KernelSource {
            files: baked
                .into_iter()
                .map(|(name, text)| {
                    let file = WgslFile { name, text: &text };
                    Ok((name, unroll_loops(&file, &bounds)?))
                })
                .collect::<Result<_>>()?,
        })
    }

    /// The campaign kernel (`run_lanes`) for platoons of `n` vehicles.
    pub fn campaign(n: usize) -> Result<Self> {
        Self::campaign_with(n, DEFAULT_WORKGROUP_SIZE)
    }

    /// The campaign kernel with `workgroup_size` invocations per workgroup.
    pub fn campaign_with(n: usize, workgroup_size: u32) -> Result<Self> {
        Self::campaign_roc(n, workgroup_size, 0)
    }

    /// The campaign kernel with `roc_levels` shadow diagnosers of a
    /// threshold ROC (`ROC_LEVELS`; 0: none, the kernel of
    /// [`KernelSource::campaign_with`]).
    pub fn campaign_roc(n: usize, workgroup_size: u32, roc_levels: usize) -> Result<Self> {
        let mut files = LIBRARY.to_vec();
        files.push(KERNEL);
        Self::baked(n, workgroup_size, roc_levels, &files)
    }

    /// The parity test kernel (`shaders/parity_kernel.wgsl`).
    pub fn parity() -> Result<Self> {
        let mut files = LIBRARY.to_vec();
        files.push(PARITY_KERNEL);
        Self::baked(4, DEFAULT_WORKGROUP_SIZE, 0, &files)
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

// ---- what the compiled kernel keeps in function and private memory (SPIR-V) ----

/// What one entry point's SPIR-V (naga's, with the bounds checks wgpu asks
/// for) keeps in function and private memory: the register-residency check
/// and the live-value counts of BENCHMARKS.md.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpirvStorage {
    /// Every access chain into Function or Private storage with an index
    /// that is not a constant, in a function reachable from the entry point:
    /// "function: storage class" (empty: register-resident by construction).
    pub dynamic_indices: Vec<String>,
    /// Functions reachable from the entry point, itself included.
    pub functions: usize,
    /// 32-bit words of the entry function's own function variables: what an
    /// invocation carries across its step loop.
    pub entry_words: u64,
    /// 32-bit words of the private variables the entry point uses.
    pub private_words: u64,
    /// 32-bit words of function variables along the deepest call chain from
    /// the entry point (each function's own variables plus its deepest
    /// callee's): the most that is live in function variables at once.
    pub peak_function_words: u64,
    /// 32-bit words of the workgroup variables the entry point uses, per workgroup.
    pub workgroup_words: u64,
}

/// Compiles `source` to SPIR-V for `entry_point` and reports its function,
/// private and workgroup storage ([`SpirvStorage`]).
pub fn spirv_storage(source: &KernelSource, entry_point: &str) -> Result<SpirvStorage> {
    let v = validate(&source.files())?;
    let options = naga::back::spv::Options {
        bounds_check_policies: naga::proc::BoundsCheckPolicies {
            index: naga::proc::BoundsCheckPolicy::Restrict,
            buffer: naga::proc::BoundsCheckPolicy::Restrict,
            image_load: naga::proc::BoundsCheckPolicy::Restrict,
            binding_array: naga::proc::BoundsCheckPolicy::Restrict,
        },
        ..Default::default()
    };
    let pipeline = naga::back::spv::PipelineOptions {
        shader_stage: naga::ShaderStage::Compute,
        entry_point: entry_point.to_string(),
    };
    let words =
        naga::back::spv::write_vec(&v.module, &v.info, &options, Some(&pipeline)).map_err(|e| {
            Error::gpu(
                GpuFailure::Shader,
                format!("{entry_point}: SPIR-V output failed: {e}"),
            )
        })?;
    spirv_analyse(&words, entry_point)
}

mod op {
    pub const NAME: u32 = 5;
    pub const ENTRY_POINT: u32 = 15;
    pub const TYPE_BOOL: u32 = 20;
    pub const TYPE_INT: u32 = 21;
    pub const TYPE_FLOAT: u32 = 22;
    pub const TYPE_VECTOR: u32 = 23;
    pub const TYPE_ARRAY: u32 = 28;
    pub const TYPE_STRUCT: u32 = 30;
    pub const TYPE_POINTER: u32 = 32;
    pub const CONSTANTS: [u32; 9] = [41, 42, 43, 44, 46, 48, 49, 50, 51];
    pub const CONSTANT: u32 = 43;
    pub const FUNCTION: u32 = 54;
    pub const FUNCTION_END: u32 = 56;
    pub const FUNCTION_CALL: u32 = 57;
    pub const VARIABLE: u32 = 59;
    pub const ACCESS_CHAIN: u32 = 65;
    pub const IN_BOUNDS_ACCESS_CHAIN: u32 = 66;
    pub const PTR_ACCESS_CHAIN: u32 = 67;
    pub const IN_BOUNDS_PTR_ACCESS_CHAIN: u32 = 70;
    pub const PRIVATE: u32 = 6;
    pub const FUNCTION_STORAGE: u32 = 7;
    pub const WORKGROUP: u32 = 4;
}

fn spirv_string(words: &[u32]) -> String {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

#[derive(Default)]
struct SpirvFunction {
    calls: BTreeSet<u32>,
    /// (storage class, index operands) of each access chain.
    chains: Vec<(u32, Vec<u32>)>,
    local_words: u64,
}

fn spirv_analyse(words: &[u32], entry_point: &str) -> Result<SpirvStorage> {
    let bad = |what: &str| Error::gpu(GpuFailure::Shader, format!("SPIR-V: {what}"));
    if words.len() < 5 || words[0] != 0x0723_0203 {
        return Err(bad("not a SPIR-V module"));
    }
    let mut names: BTreeMap<u32, String> = BTreeMap::new();
    let mut entry = None;
    let mut pointers: BTreeMap<u32, (u32, u32)> = BTreeMap::new(); // type -> (class, pointee)
    let mut sizes: BTreeMap<u32, u64> = BTreeMap::new(); // type -> words
    let mut constants: BTreeMap<u32, Option<u32>> = BTreeMap::new(); // id -> scalar value
    let mut globals: Vec<(u32, u32, u32)> = Vec::new(); // (id, class, pointer type)
    let mut functions: BTreeMap<u32, SpirvFunction> = BTreeMap::new();
    let mut current: Option<u32> = None;
    let mut uses: BTreeMap<u32, BTreeSet<u32>> = BTreeMap::new(); // function -> ids used
    let mut at = 5;
    while at < words.len() {
        let count = (words[at] >> 16) as usize;
        let opcode = words[at] & 0xffff;
        if count == 0 || at + count > words.len() {
            return Err(bad("a truncated instruction"));
        }
        let w = &words[at + 1..at + count];
        match opcode {
            op::NAME => {
                names.insert(w[0], spirv_string(&w[1..]));
            }
            op::ENTRY_POINT if spirv_string(&w[2..]) == entry_point => entry = Some(w[1]),
            op::TYPE_BOOL | op::TYPE_INT | op::TYPE_FLOAT => {
                sizes.insert(w[0], 1);
            }
            op::TYPE_VECTOR => {
                let s = sizes.get(&w[1]).copied().unwrap_or(1) * u64::from(w[2]);
                sizes.insert(w[0], s);
            }
            op::TYPE_ARRAY => {
                let n = constants.get(&w[2]).copied().flatten().unwrap_or(0);
                let s = sizes.get(&w[1]).copied().unwrap_or(0) * u64::from(n);
                sizes.insert(w[0], s);
            }
            op::TYPE_STRUCT => {
                let s = w[1..]
                    .iter()
                    .map(|m| sizes.get(m).copied().unwrap_or(0))
                    .sum();
                sizes.insert(w[0], s);
            }
            op::TYPE_POINTER => {
                pointers.insert(w[0], (w[1], w[2]));
            }
            _ if op::CONSTANTS.contains(&opcode) => {
                let value = (opcode == op::CONSTANT && w.len() == 3).then(|| w[2]);
                constants.insert(w[1], value);
            }
            op::FUNCTION => {
                current = Some(w[1]);
                functions.entry(w[1]).or_default();
            }
            op::FUNCTION_END => current = None,
            _ => {}
        }
        if let (Some(f), true) = (current, opcode != op::FUNCTION) {
            let func = functions.entry(f).or_default();
            match opcode {
                op::FUNCTION_CALL => {
                    func.calls.insert(w[2]);
                }
                op::VARIABLE => {
                    let pointee = pointers.get(&w[0]).map(|p| p.1).unwrap_or(0);
                    func.local_words += sizes.get(&pointee).copied().unwrap_or(0);
                }
                op::ACCESS_CHAIN
                | op::IN_BOUNDS_ACCESS_CHAIN
                | op::PTR_ACCESS_CHAIN
                | op::IN_BOUNDS_PTR_ACCESS_CHAIN => {
                    let class = pointers.get(&w[0]).map(|p| p.0).unwrap_or(u32::MAX);
                    func.chains.push((class, w[3..].to_vec()));
                }
                _ => {}
            }
            // every id an instruction of f names (for the globals it uses)
            uses.entry(f).or_default().extend(w.iter().copied());
        } else if current.is_none() && opcode == op::VARIABLE {
            globals.push((w[1], w[2], w[0]));
        }
        at += count;
    }
    let entry = entry.ok_or_else(|| bad(&format!("no entry point `{entry_point}`")))?;
    // the call graph from the entry point
    let mut reach = BTreeSet::new();
    let mut todo = vec![entry];
    while let Some(f) = todo.pop() {
        if reach.insert(f) {
            if let Some(func) = functions.get(&f) {
                todo.extend(func.calls.iter().copied());
            }
        }
    }
    let name_of = |id: u32| names.get(&id).cloned().unwrap_or_else(|| format!("%{id}"));
    let mut report = SpirvStorage {
        functions: reach.len(),
        ..Default::default()
    };
    for &f in &reach {
        for (class, indices) in &functions[&f].chains {
            if (*class == op::FUNCTION_STORAGE || *class == op::PRIVATE)
                && indices.iter().any(|i| !constants.contains_key(i))
            {
                let storage = if *class == op::PRIVATE {
                    "Private"
                } else {
                    "Function"
                };
                report
                    .dynamic_indices
                    .push(format!("{}: {storage}", name_of(f)));
            }
        }
    }
    report.entry_words = functions[&entry].local_words;
    fn peak(f: u32, functions: &BTreeMap<u32, SpirvFunction>) -> u64 {
        let func = &functions[&f];
        func.local_words
            + func
                .calls
                .iter()
                .map(|&c| peak(c, functions))
                .max()
                .unwrap_or(0)
    }
    report.peak_function_words = peak(entry, &functions);
    let used: BTreeSet<u32> = reach
        .iter()
        .flat_map(|f| uses.get(f).into_iter().flatten().copied())
        .collect();
    for (id, class, ty) in globals {
        if !used.contains(&id) {
            continue;
        }
        let pointee = pointers.get(&ty).map(|p| p.1).unwrap_or(0);
        let size = sizes.get(&pointee).copied().unwrap_or(0);
        match class {
            op::PRIVATE => report.private_words += size,
            op::WORKGROUP => report.workgroup_words += size,
            _ => {}
        }
    }
    report.dynamic_indices.dedup();
    Ok(report)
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
    fn the_kernels_are_register_resident() {
        // every platoon size and a few workgroup sizes, as the backend bakes them
        for n in [1usize, 2, 4, 9, MAX_VEHICLES] {
            for wg in [1u32, 64, 256] {
                let src = KernelSource::campaign_with(n, wg).unwrap();
                for entry in ["run_lanes", "run_vehicles"] {
                    let r = spirv_storage(&src, entry).unwrap();
                    assert!(r.functions > 10, "{entry}: {r:?}");
                    if wg == 64 {
                        // the live-value figures of BENCHMARKS.md (--nocapture)
                        eprintln!("{n} vehicles, workgroup {wg}, {entry}: {r:?}");
                    }
                    if entry == "run_vehicles" {
                        let invocations =
                            crate::engine::gpu_backend::vehicle_workgroup_invocations(wg, n);
                        assert_eq!(
                            4 * r.workgroup_words,
                            crate::engine::gpu_backend::WORKGROUP_BYTES_PER_VEHICLE
                                * u64::from(invocations),
                            "{n} vehicles, workgroup {wg}"
                        );
                    } else {
                        assert_eq!(r.workgroup_words, 0);
                    }
                    assert!(
                        r.dynamic_indices.is_empty(),
                        "{n} vehicles, workgroup {wg}, {entry}: a non-constant index into \
                         function or private storage in {:?}",
                        r.dynamic_indices
                    );
                }
            }
        }
    }

    /// The threshold ROC's shadow state lives in the `roc` storage buffer:
    /// with levels baked in, the kernels stay register-resident and use the
    /// same workgroup memory.
    #[test]
    fn the_roc_kernels_are_register_resident() {
        let most = crate::sim::platoon_sim::MAX_ROC_LEVELS;
        assert!(KernelSource::campaign_roc(4, 64, most + 1).is_err());
        for n in [1usize, 4, MAX_VEHICLES] {
            for levels in [2usize, 17, most] {
                let src = KernelSource::campaign_roc(n, 64, levels).unwrap();
                assert!(src
                    .text()
                    .contains(&format!("const ROC_LEVELS: u32 = {levels}u;")));
                for entry in ["run_lanes", "run_vehicles"] {
                    let r = spirv_storage(&src, entry).unwrap();
                    let off =
                        spirv_storage(&KernelSource::campaign_with(n, 64).unwrap(), entry).unwrap();
                    assert_eq!(r.workgroup_words, off.workgroup_words, "{entry}");
                    assert!(
                        r.dynamic_indices.is_empty(),
                        "{n} vehicles, {levels} levels, {entry}: {:?}",
                        r.dynamic_indices
                    );
                }
            }
        }
    }

    #[test]
    fn the_register_check_sees_a_dynamic_index() {
        // the check itself: a loop-indexed function array and a private one
        // are found, constant indices and storage buffers are not
        let text = "var<private> p: array<f32, 4>;\n\
            @group(0) @binding(0) var<storage, read_write> buf: array<f32>;\n\
            fn f(n: u32) -> f32 {\n    var a: array<f32, 4>;\n    a[n] = 1.0;\n    return a[2];\n}\n\
            fn g(n: u32) -> f32 {\n    var a: array<f32, 4>;\n    a[1u + 2u] = 1.0;\n    buf[n] = a[3];\n    return p[1];\n}\n\
            @compute @workgroup_size(1)\nfn e(@builtin(global_invocation_id) id: vec3<u32>) {\n    buf[0] = f(id.x) + g(id.x);\n}\n\
            @compute @workgroup_size(1)\nfn h(@builtin(global_invocation_id) id: vec3<u32>) {\n    p[id.x] = 1.0;\n    buf[0] = g(id.x);\n}\n";
        let src = KernelSource {
            files: vec![("check.wgsl", text.to_string())],
        };
        let e = spirv_storage(&src, "e").unwrap();
        assert_eq!(e.dynamic_indices, vec!["f: Function".to_string()], "{e:?}");
        assert_eq!(e.private_words, 4);
        assert_eq!(e.peak_function_words, 4);
        let h = spirv_storage(&src, "h").unwrap();
        assert_eq!(h.dynamic_indices, vec!["h: Private".to_string()], "{h:?}");
        // unrolled at bake time: constant indices
        let looped = WgslFile {
            name: "u.wgsl",
            text: "fn f() -> f32 {\n    var a: array<f32, 4>;\n    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll\n        a[j] = f32(j);\n    }\n    return a[3];\n}\n",
        };
        let text = unroll_loops(&looped, &BTreeMap::new()).unwrap();
        assert!(!text.contains("for ("), "{text}");
        assert!(text.contains("a[3u] = f32(3u);"), "{text}");
        assert!(validate(&[WgslFile {
            name: "u.wgsl",
            text: &text
        }])
        .is_ok());
    }

    #[test]
    fn unrolling_refuses_what_it_cannot_write_out() {
        let cases = [
            (
                "for (var j = 0u; j < 4u; j = j + 1u) { // @unroll\n    if (x) { break; }\n}\n",
                "break",
            ),
            (
                "for (var j = 0u; j < 4u; j = j + 1u) { // @unroll\n    continue;\n}\n",
                "continue",
            ),
            (
                "for (var j = 1u; j < 4u; j = j + 1u) { // @unroll\n}\n",
                "@unroll",
            ),
            (
                "for (var j = 0u; j < M; j = j + 1u) { // @unroll\n}\n",
                "@unroll",
            ),
            (
                "for (var j = 0u; j < 4u; j = j + 2u) { // @unroll\n}\n",
                "@unroll",
            ),
            (
                "    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll\n}\n",
                "indented",
            ),
        ];
        for (text, says) in cases {
            let err = unroll_loops(
                &WgslFile {
                    name: "u.wgsl",
                    text,
                },
                &BTreeMap::new(),
            )
            .unwrap_err()
            .to_string();
            assert!(
                err.contains("u.wgsl:") && err.contains(says),
                "{text}: {err}"
            );
        }
        // a bound named by a constant, nested loops
        let text = "for (var a = 0u; a < N; a = a + 1u) { // @unroll\n    for (var b = 0u; b < 2u; b = b + 1u) { // @unroll\n        x[a][b] = a.b;\n    }\n}\n";
        let bounds = BTreeMap::from([("N".to_string(), 3u32)]);
        let out = unroll_loops(
            &WgslFile {
                name: "u.wgsl",
                text,
            },
            &bounds,
        )
        .unwrap();
        assert_eq!(out.matches("x[").count(), 6, "{out}");
        assert!(out.contains("x[2u][1u] = 2u.b;"), "{out}");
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
