//! The GPU backend: `shaders/kernel.wgsl` over wgpu, one invocation per lane.
//!
//! The kernel mirrors `sim::PlatoonSim<f32>` function by function (model,
//! fault injection, residuals, thresholds, policies and mission monitors all
//! run on the device); the host only encodes the lanes, dispatches and
//! decodes the per-lane metrics ([`super::layout`]).
//!
//! - **Constants.** The campaign's parameters are baked into the WGSL source:
//!   the host rewrites the `const` lines between the `@host-constants`
//!   markers of each shader file ([`KernelSource`]), printing every `f32` so
//!   that it parses to the exact value the Rust model rounds (`x as f32`).
//!   The platoon size is one of them, so private arrays have their real size.
//!   A compiled kernel is cached per source.
//! - **Chunks.** Lanes are split into chunks whose buffers fit the adapter's
//!   storage-binding limit (and [`GpuOptions::chunk_lanes`]), so any
//!   campaign runs in bounded memory.
//! - **Dispatches.** Each dispatch advances every lane of a chunk by a number
//!   of steps, the lane state staying in a storage buffer in between (loaded
//!   to private memory at the start of a dispatch and stored at its end);
//!   nothing is read back until the chunk is done. The step count per
//!   dispatch is measured: a short first dispatch, then enough steps for
//!   about [`GpuOptions::target_dispatch_s`] each. The results do not depend
//!   on it, nor on the chunk size.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::gpu::{DeviceInfo, Gpu, Kernel};
use super::layout;
use super::wgsl::{self, WgslFile};
use super::{Backend, BatchConfig, Lane, LaneMetrics};
use crate::model::platoon::Interdistance;
use crate::model::vehicle::VehicleConsts;
use crate::model::wheel::WheelDrive;
use crate::{Error, Result};

/// Tuning of the GPU backend (the defaults suit any adapter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuOptions {
    /// Most lanes per chunk (`None`: as many as the adapter's buffers allow,
    /// up to [`GpuBackend::preferred_batch`]).
    pub chunk_lanes: Option<usize>,
    /// Fixed steps per dispatch (`None`: measured, see `target_dispatch_s`).
    pub steps_per_dispatch: Option<u32>,
    /// Wall time aimed at per dispatch [s].
    pub target_dispatch_s: f64,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            chunk_lanes: None,
            steps_per_dispatch: None,
            target_dispatch_s: 0.15,
        }
    }
}

/// Timing of the last [`Backend::run_lanes`] call.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunStats {
    pub lanes: usize,
    pub chunks: usize,
    pub dispatches: usize,
    /// Integration steps per lane.
    pub steps: u64,
    /// Wall time in dispatches (waiting for the device included) [s].
    pub dispatch_s: f64,
    /// Longest single dispatch [s].
    pub longest_dispatch_s: f64,
    /// Wall time of the whole call, compilation included [s].
    pub total_s: f64,
}

pub struct GpuBackend {
    gpu: Gpu,
    options: GpuOptions,
    kernel: Mutex<Option<(String, Arc<Kernel>)>>,
    stats: Mutex<RunStats>,
}

impl GpuBackend {
    /// A backend on the best adapter; `require_hardware` refuses software
    /// adapters (lavapipe), as `--backend auto` wants.
    pub fn new(require_hardware: bool) -> Result<Self> {
        Ok(Self::with_gpu(Gpu::new(require_hardware)?))
    }

    /// A backend on an opened device.
    pub fn with_gpu(gpu: Gpu) -> Self {
        GpuBackend {
            gpu,
            options: GpuOptions::default(),
            kernel: Mutex::new(None),
            stats: Mutex::new(RunStats::default()),
        }
    }

    pub fn with_options(mut self, options: GpuOptions) -> Self {
        self.options = options;
        self
    }

    pub fn options(&self) -> GpuOptions {
        self.options
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    pub fn info(&self) -> &DeviceInfo {
        self.gpu.info()
    }

    /// Timing of the last `run_lanes` call.
    pub fn last_run(&self) -> RunStats {
        self.stats.lock().map(|s| *s).unwrap_or_default()
    }

    fn kernel_for(&self, cfg: &BatchConfig) -> Result<Arc<Kernel>> {
        let source = KernelSource::campaign(cfg)?;
        let key = source.text();
        let mut cache = self
            .kernel
            .lock()
            .map_err(|_| Error::Other("the GPU kernel cache is poisoned".into()))?;
        if let Some((k, kernel)) = cache.as_ref() {
            if *k == key {
                return Ok(Arc::clone(kernel));
            }
        }
        let program = self.gpu.compile("platoon campaign", &source.files())?;
        let kernel = Arc::new(self.gpu.kernel(&program, "run_lanes")?);
        *cache = Some((key, Arc::clone(&kernel)));
        Ok(kernel)
    }

    /// Lanes per chunk for a platoon of `n` vehicles.
    fn chunk_lanes(&self, n: usize) -> usize {
        let by_storage =
            self.gpu
                .limits()
                .max_storage_elements(layout::max_lane_binding_bytes(n)) as usize;
        let wanted = self
            .options
            .chunk_lanes
            .unwrap_or_else(|| self.preferred_batch());
        wanted.min(by_storage).max(1)
    }

    fn run_chunk(
        &self,
        kernel: &Kernel,
        cfg: &BatchConfig,
        lanes: &[Lane],
        x0: &[f64],
        total_steps: u32,
        steps: &mut u32,
        stats: &mut RunStats,
    ) -> Result<Vec<LaneMetrics>> {
        let n = x0.len();
        let (wi, ws, wo) = (
            layout::lane_input_words(n),
            layout::lane_state_words(n),
            layout::lane_output_words(n),
        );
        let mut inputs = vec![0u32; wi * lanes.len()];
        for (lane, out) in lanes.iter().zip(inputs.chunks_exact_mut(wi)) {
            layout::encode_lane_input(cfg, lane, out)?;
        }
        let mut states = vec![0u32; ws * lanes.len()];
        for out in states.chunks_exact_mut(ws) {
            layout::initial_lane_state(x0, out);
        }
        let gpu = &self.gpu;
        let input_buf = gpu.storage_buffer("lane inputs", &inputs)?;
        let state_buf = gpu.storage_buffer("lane states", &states)?;
        let output_buf =
            gpu.storage_buffer_zeroed("lane outputs", 4 * (wo * lanes.len()) as u64)?;
        let dispatch_buf = gpu.uniform_buffer("dispatch", &[0u32; layout::DISPATCH_WORDS])?;
        let grid = gpu.dispatch_size_1d(kernel, lanes.len() as u64)?;
        let mut done = 0u32;
        while done < total_steps {
            let now = (*steps).clamp(1, total_steps - done);
            gpu.write_buffer(&dispatch_buf, 0, &[lanes.len() as u32, now, 0, 0])?;
            let started = Instant::now();
            gpu.dispatch(
                kernel,
                &[&dispatch_buf, &input_buf, &state_buf, &output_buf],
                grid,
            )?;
            gpu.wait()?;
            let took = started.elapsed().as_secs_f64();
            stats.dispatches += 1;
            stats.dispatch_s += took;
            stats.longest_dispatch_s = stats.longest_dispatch_s.max(took);
            done += now;
            if self.options.steps_per_dispatch.is_none() {
                // aim at the target time, growing at most 8x per dispatch
                let per_step = took.max(1e-6) / f64::from(now);
                let want = (self.options.target_dispatch_s / per_step).floor();
                *steps = want
                    .clamp(1.0, 8.0 * f64::from(now))
                    .min(f64::from(total_steps)) as u32;
            }
        }
        let out: Vec<u32> = gpu.read_buffer(&output_buf, wo * lanes.len())?;
        Ok(out
            .chunks_exact(wo)
            .map(|w| layout::decode_lane_output(w, x0, cfg.template.dt))
            .collect())
    }
}

/// The platoon sizes the kernel is built for.
pub const MAX_VEHICLES: usize = crate::model::MAX_VEHICLES;

fn check_batch(cfg: &BatchConfig) -> Result<(usize, u32)> {
    let n = cfg.template.params.platoon.vehicles;
    if n == 0 || n > MAX_VEHICLES {
        return Err(Error::Other(format!(
            "the GPU backend runs platoons of 1 to {MAX_VEHICLES} vehicles, not {n}"
        )));
    }
    if cfg.template.params.platoon.initial_gaps.len() + 1 != n {
        return Err(Error::Other(format!(
            "{} initial gaps for a platoon of {n}",
            cfg.template.params.platoon.initial_gaps.len()
        )));
    }
    let total = cfg.template.total_steps();
    let total = u32::try_from(total)
        .ok()
        .filter(|&t| t < layout::NEVER)
        .ok_or_else(|| {
            Error::Other(format!(
                "{total} steps: the GPU backend counts steps in 32 bits"
            ))
        })?;
    Ok((n, total))
}

impl Backend for GpuBackend {
    fn kind(&self) -> &'static str {
        "gpu"
    }

    fn adapter(&self) -> String {
        let i = self.gpu.info();
        if i.driver.is_empty() {
            format!("{} ({}, {})", i.name, i.backend, i.device_type)
        } else {
            format!(
                "{} ({}, {}, {})",
                i.name, i.backend, i.device_type, i.driver
            )
        }
    }

    fn run_lanes(&self, cfg: &BatchConfig, lanes: &[Lane]) -> Result<Vec<LaneMetrics>> {
        let started = Instant::now();
        let (n, total_steps) = check_batch(cfg)?;
        let mut stats = RunStats {
            lanes: lanes.len(),
            steps: u64::from(total_steps),
            ..Default::default()
        };
        let mut out = Vec::with_capacity(lanes.len());
        if !lanes.is_empty() {
            let kernel = self.kernel_for(cfg)?;
            let x0 = layout::initial_positions(cfg);
            let chunk = self.chunk_lanes(n);
            // a short first dispatch (one diagnosis sample) measures the pace
            let mut steps = self
                .options
                .steps_per_dispatch
                .unwrap_or_else(|| (cfg.template.steps_per_sample() as u32).clamp(1, 100));
            for part in lanes.chunks(chunk) {
                stats.chunks += 1;
                out.extend(self.run_chunk(
                    &kernel,
                    cfg,
                    part,
                    &x0,
                    total_steps,
                    &mut steps,
                    &mut stats,
                )?);
            }
        }
        stats.total_s = started.elapsed().as_secs_f64();
        if let Ok(mut s) = self.stats.lock() {
            *s = stats;
        }
        Ok(out)
    }

    fn preferred_batch(&self) -> usize {
        // enough lanes to fill a GPU; a software adapter gains nothing from more
        let wanted = if self.gpu.info().hardware {
            32_768
        } else {
            2_048
        };
        let by_storage = self
            .gpu
            .limits()
            .max_storage_elements(layout::max_lane_binding_bytes(MAX_VEHICLES))
            as usize;
        wanted.min(by_storage).max(1)
    }
}

// ---- the kernel's source, with the campaign's constants baked in ----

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
            (HostConst::F32(x), "f32") => Err(Error::Other(format!(
                "shader constant {name} = {x}: the GPU backend needs finite parameters"
            ))),
            _ => Err(Error::Other(format!(
                "shader constant {name}: declared {ty}, the host has {self:?}"
            ))),
        }
    }
}

const BLOCK_BEGIN: &str = "// @host-constants-begin";
const BLOCK_END: &str = "// @host-constants-end";

/// Every value of the `@host-constants` blocks of `shaders/` for a campaign.
pub fn host_constants(cfg: &BatchConfig) -> Result<BTreeMap<&'static str, HostConst>> {
    use HostConst::{F32, U32};
    let (n, total_steps) = check_batch(cfg)?;
    let spec = &cfg.template;
    let p = &spec.params;
    let vc = VehicleConsts::<f32>::from_params(&p.vehicle);
    let nominal = WheelDrive::<f32>::from_params(&p.vehicle.motor);
    let law = Interdistance::<f32>::from_params(&p.platoon);
    let alpha_e = p.platoon.alpha_e as f32;
    let r = 2.0 * (0.5 * p.vehicle.length).hypot(0.5 * p.vehicle.width);
    let mut c: BTreeMap<&'static str, HostConst> = BTreeMap::new();
    for (name, v) in [
        // model.wgsl
        ("NV", U32(n as u32)),
        ("VC_MASS", F32(vc.mass)),
        ("VC_YAW_INERTIA", F32(vc.yaw_inertia)),
        ("VC_A", F32(vc.px[0])),
        ("VC_B", F32(-vc.px[2])),
        ("VC_C", F32(vc.py[0])),
        ("VC_RAD", F32(vc.rad)),
        ("VC_FMAX", F32(vc.fmax)),
        ("VC_C_X", F32(vc.c_x)),
        ("VC_C_Y", F32(vc.c_y)),
        ("VC_F_ROLL", F32(vc.f_roll)),
        ("VC_C_AERO", F32(vc.c_aero)),
        ("VC_V_EPS", F32(vc.v_eps)),
        ("NOMINAL_R_M", F32(nominal.r_m)),
        ("NOMINAL_L_M", F32(nominal.l_m)),
        ("NOMINAL_K", F32(nominal.k)),
        ("NOMINAL_R_A", F32(nominal.r_a)),
        ("NOMINAL_J_A", F32(nominal.j_a)),
        ("LAW_S_REF", F32(law.s_ref)),
        ("LAW_K_S", F32(law.k_s)),
        ("LAW_B_S", F32(law.b_s)),
        ("LAW_U_MIN", F32(law.u_min)),
        ("LAW_U_MAX", F32(law.u_max)),
        // fdi.wgsl
        ("TH_R1", F32(layout::round_down_f32(spec.thresholds.r1))),
        ("TH_R2", F32(layout::round_down_f32(spec.thresholds.r2))),
        ("TH_DEBOUNCE", U32(spec.thresholds.debounce.max(1))),
        (
            "STEPS_PER_SAMPLE",
            U32(u32::try_from(spec.steps_per_sample()).unwrap_or(u32::MAX)),
        ),
        ("NOISE_STD_I", F32(cfg.noise_std.0 as f32)),
        ("NOISE_STD_W", F32(cfg.noise_std.1 as f32)),
        // kernel.wgsl
        ("DT", F32(spec.dt as f32)),
        ("TOTAL_STEPS", U32(total_steps)),
        ("SEED_LO", U32(cfg.seed as u32)),
        ("SEED_HI", U32((cfg.seed >> 32) as u32)),
        ("ALPHA_E", F32(alpha_e)),
        ("COS_ALPHA_E", F32(alpha_e.cos())),
        ("SIN_ALPHA_E", F32(alpha_e.sin())),
        ("HALF_LENGTH", F32((0.5 * p.vehicle.length) as f32)),
        ("HALF_WIDTH", F32((0.5 * p.vehicle.width) as f32)),
        ("HALF_LANE_WIDTH", F32((0.5 * p.platoon.lane_width) as f32)),
        ("FOOTPRINT_R2", F32((r * r) as f32)),
    ] {
        c.insert(name, v);
    }
    const LEAD_K: [&str; 8] = [
        "LEAD_K0", "LEAD_K1", "LEAD_K2", "LEAD_K3", "LEAD_K4", "LEAD_K5", "LEAD_K6", "LEAD_K7",
    ];
    const LEAD_U: [&str; 8] = [
        "LEAD_U0", "LEAD_U1", "LEAD_U2", "LEAD_U3", "LEAD_U4", "LEAD_U5", "LEAD_U6", "LEAD_U7",
    ];
    let points: Vec<(f64, f64)> = spec.lead.points().collect();
    c.insert("LEAD_N", U32(points.len() as u32));
    for k in 0..8 {
        let (t, u) = points.get(k).copied().unwrap_or((f64::INFINITY, 0.0));
        if k > 0 {
            c.insert(LEAD_K[k], U32(layout::first_step_at(t, spec.dt)));
        }
        c.insert(LEAD_U[k], F32(u as f32));
    }
    Ok(c)
}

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
                Error::Other(format!(
                    "{}:{}: a host constant must read `const NAME: TYPE = VALUE;`",
                    file.name,
                    no + 1
                ))
            })?;
            let value = values.get(name).ok_or_else(|| {
                Error::Other(format!(
                    "{}:{}: no host value for the shader constant {name}",
                    file.name,
                    no + 1
                ))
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
        return Err(Error::Other(format!(
            "{}: a host-constants block is not closed",
            file.name
        )));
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
    fn baked(cfg: &BatchConfig, files: &[WgslFile<'static>]) -> Result<Self> {
        let values = host_constants(cfg)?;
        Ok(KernelSource {
            files: files
                .iter()
                .map(|f| Ok((f.name, bake_constants(f, &values)?)))
                .collect::<Result<_>>()?,
        })
    }

    /// The campaign kernel (`run_lanes`).
    pub fn campaign(cfg: &BatchConfig) -> Result<Self> {
        let mut files = wgsl::LIBRARY.to_vec();
        files.push(wgsl::KERNEL);
        Self::baked(cfg, &files)
    }

    /// The parity test kernel (`shaders/parity_kernel.wgsl`).
    pub fn parity(cfg: &BatchConfig) -> Result<Self> {
        let mut files = wgsl::LIBRARY.to_vec();
        files.push(wgsl::PARITY_KERNEL);
        Self::baked(cfg, &files)
    }

    pub fn files(&self) -> Vec<WgslFile<'_>> {
        self.files
            .iter()
            .map(|(name, text)| WgslFile { name, text })
            .collect()
    }

    /// All files concatenated (the cache key of a compiled kernel).
    pub fn text(&self) -> String {
        self.files.iter().map(|(_, t)| t.as_str()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Params;
    use crate::sim::RunSpec;

    fn config(params: Params) -> BatchConfig {
        BatchConfig {
            template: RunSpec {
                params,
                plant: None,
                dt: 1e-3,
                diag_period: 0.01,
                duration: 30.0,
                thresholds: Default::default(),
                policy: crate::reconfig::Policy::None,
                lead: crate::model::platoon::LeadProfile::steps(&[(0.0, 60.0), (12.5, 30.0)])
                    .unwrap(),
                faults: Vec::new(),
                noise: None,
            },
            seed: 0x1234_5678_9abc_def0,
            noise_std: (0.1, 0.05),
        }
    }

    #[test]
    fn every_block_constant_has_a_host_value_and_back() {
        let cfg = config(Params::default());
        let values = host_constants(&cfg).unwrap();
        let mut files = wgsl::LIBRARY.to_vec();
        files.push(wgsl::KERNEL);
        files.push(wgsl::PARITY_KERNEL);
        let declared = declared_host_constants(&files);
        let given: BTreeSet<String> = values.keys().map(|s| s.to_string()).collect();
        // LEAD_K0 is always step 0 and not declared
        let given: BTreeSet<String> = given.into_iter().filter(|n| n != "LEAD_K0").collect();
        assert_eq!(declared, given);
    }

    /// The f32 value naga gives a module constant.
    fn constant_f32(module: &naga::Module, name: &str) -> Option<f32> {
        let (_, c) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))?;
        match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::F32(x)) => Some(x),
            _ => None,
        }
    }

    #[test]
    fn baked_constants_parse_to_the_exact_f32() {
        let mut params = Params::default();
        // awkward values: not short decimals, negative, tiny
        params.vehicle.mass = 351.123_456_789;
        params.vehicle.c_aero = 0.1 + 0.2;
        params.platoon.u_min = -71.987_654_321;
        params.vehicle.v_eps = 1.0e-7 / 3.0;
        let cfg = config(params);
        let values = host_constants(&cfg).unwrap();
        let src = KernelSource::campaign(&cfg).unwrap();
        let v = wgsl::validate(&src.files()).unwrap();
        let mut checked = 0;
        for (name, value) in &values {
            if let HostConst::F32(x) = value {
                let got = constant_f32(&v.module, name)
                    .unwrap_or_else(|| panic!("{name} is not an f32 literal"));
                assert_eq!(got.to_bits(), x.to_bits(), "{name}: {got} vs {x}");
                checked += 1;
            }
        }
        assert!(checked > 30, "{checked}");
        assert_eq!(constant_f32(&v.module, "VC_MASS"), Some(351.123_456_789f32));
    }

    #[test]
    fn a_missing_constant_is_an_error() {
        let mut values = host_constants(&config(Params::default())).unwrap();
        values.remove("VC_MASS");
        let err = bake_constants(&wgsl::MODEL, &values)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("VC_MASS") && err.starts_with("model.wgsl:"),
            "{err}"
        );
    }

    /// (struct name, words per vehicle count `n`).
    fn wgsl_struct_words(module: &naga::Module, name: &str) -> usize {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name}"));
        match &ty.inner {
            naga::TypeInner::Struct { span, .. } => *span as usize / 4,
            other => panic!("{name}: {other:?}"),
        }
    }

    fn member_word(module: &naga::Module, st: &str, member: &str) -> usize {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(st))
            .unwrap();
        match &ty.inner {
            naga::TypeInner::Struct { members, .. } => {
                members
                    .iter()
                    .find(|m| m.name.as_deref() == Some(member))
                    .unwrap_or_else(|| panic!("{st}.{member}"))
                    .offset as usize
                    / 4
            }
            _ => unreachable!(),
        }
    }

    #[test]
    fn sizes_match_the_wgsl_structs() {
        for n in [1usize, 4, 7] {
            let mut params = Params::default();
            params.platoon.vehicles = n;
            params.platoon.initial_gaps = vec![6.0; n - 1];
            let src = KernelSource::campaign(&config(params)).unwrap();
            let m = wgsl::validate(&src.files()).unwrap().module;
            assert_eq!(
                wgsl_struct_words(&m, "LaneInput"),
                layout::lane_input_words(n)
            );
            assert_eq!(
                wgsl_struct_words(&m, "LaneState"),
                layout::lane_state_words(n)
            );
            assert_eq!(
                wgsl_struct_words(&m, "LaneOutput"),
                layout::lane_output_words(n)
            );
            assert_eq!(wgsl_struct_words(&m, "Fault"), layout::FAULT_WORDS);
            assert_eq!(
                wgsl_struct_words(&m, "WheelDrive"),
                layout::WHEEL_DRIVE_WORDS
            );
            assert_eq!(
                wgsl_struct_words(&m, "VehicleState"),
                layout::VEHICLE_STATE_WORDS
            );
            assert_eq!(
                wgsl_struct_words(&m, "WheelState"),
                layout::WHEEL_STATE_WORDS
            );
            assert_eq!(wgsl_struct_words(&m, "Dispatch"), layout::DISPATCH_WORDS);
            use layout::{fault, input, output, state};
            for (st, member, word) in [
                ("LaneInput", "run_lo", input::RUN_LO),
                ("LaneInput", "run_hi", input::RUN_HI),
                ("LaneInput", "policy", input::POLICY),
                ("LaneInput", "noise", input::NOISE),
                ("LaneInput", "n_faults", input::N_FAULTS),
                ("LaneInput", "plant", layout::LANE_INPUT_HEADER_WORDS),
                ("LaneState", "k", state::K),
                ("LaneState", "diverged", state::DIVERGED),
                ("LaneState", "collision_k", state::COLLISION_K),
                ("LaneState", "departure_k", state::DEPARTURE_K),
                ("LaneState", "cases", state::CASES),
                ("LaneState", "min_gap", state::MIN_GAP),
                ("LaneState", "max_abs_y", state::MAX_ABS_Y),
                ("LaneState", "vehicles", layout::LANE_STATE_HEADER_WORDS),
                ("WheelState", "declared", state::DECLARED),
                ("LaneOutput", "leader", output::LEADER),
                ("LaneOutput", "leader_x_hi", output::LEADER_X_HI),
                ("LaneOutput", "leader_x_lo", output::LEADER_X_LO),
                ("LaneOutput", "flags", output::FLAGS),
                ("LaneOutput", "vehicles_removed", output::VEHICLES_REMOVED),
                ("LaneOutput", "wheels_freed", output::WHEELS_FREED),
                ("LaneOutput", "cases", output::CASES),
                ("LaneOutput", "steps", output::STEPS),
                ("LaneOutput", "collision_k", output::COLLISION_K),
                ("LaneOutput", "departure_k", output::DEPARTURE_K),
                ("LaneOutput", "min_gap", output::MIN_GAP),
                ("LaneOutput", "max_abs_y", output::MAX_ABS_Y),
                ("LaneOutput", "declared", layout::LANE_OUTPUT_HEADER_WORDS),
                ("Fault", "vehicle", fault::VEHICLE),
                ("Fault", "wheel", fault::WHEEL),
                ("Fault", "component", fault::COMPONENT),
                ("Fault", "sensor_mode", fault::SENSOR_MODE),
                ("Fault", "profile", fault::PROFILE),
                ("Fault", "k_on", fault::K_ON),
                ("Fault", "full", fault::FULL),
                ("Fault", "magnitude", fault::MAGNITUDE),
                ("Fault", "ramp_off", fault::RAMP_OFF),
                ("Fault", "ramp_s", fault::RAMP_S),
                ("Fault", "e0_int", fault::E0),
                ("Fault", "p_int", fault::PERIOD),
                ("Fault", "d_int", fault::DUTY),
            ] {
                assert_eq!(member_word(&m, st, member), word, "{st}.{member} (n = {n})");
            }
            let wheels = layout::LANE_STATE_HEADER_WORDS + n * layout::VEHICLE_STATE_WORDS;
            assert_eq!(member_word(&m, "LaneState", "wheels"), wheels);
            assert_eq!(
                member_word(&m, "LaneInput", "faults"),
                layout::LANE_INPUT_HEADER_WORDS + 4 * n * layout::WHEEL_DRIVE_WORDS
            );
            // hi[X] in VehicleState.split
            assert_eq!(member_word(&m, "VehicleState", "split"), 0);
            assert_eq!(member_word(&m, "SplitState", "hi"), 0);
        }
    }
}
