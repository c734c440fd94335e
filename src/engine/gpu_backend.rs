//! The GPU backend: `shaders/kernel.wgsl` over wgpu, one invocation per lane
//! (`run_lanes`) or per vehicle with the platoon in a workgroup
//! (`run_vehicles`), as [`GpuOptions::mapping`] says; both give the same bits.
//!
//! The kernel mirrors `sim::PlatoonSim<f32>` function by function (model,
//! fault injection, residuals, thresholds, policies and mission monitors all
//! run on the device); the host only encodes the lanes, dispatches and
//! decodes the per-lane metrics ([`super::layout`]).
//!
//! - **Source.** The platoon size is baked into the WGSL source (the host
//!   rewrites the `const` lines between the `@host-constants` markers,
//!   [`KernelSource`]), so arrays and workgroups have their real size; every other
//!   constant travels in the campaign buffer, bit for bit as the Rust model
//!   rounds it. One compiled kernel per platoon size is cached (and drivers
//!   with a shader cache, such as Mesa's, keep it across processes).
//! - **Chunks.** Lanes are split into chunks whose buffers fit the adapter's
//!   storage-binding limit (and [`GpuOptions::chunk_lanes`]), so any
//!   campaign runs in bounded memory.
//! - **Dispatches.** Each dispatch advances every lane of a chunk by a number
//!   of steps, the lane state staying in a storage buffer in between (the
//!   lane mapping steps its vehicles there; the vehicle mapping holds each
//!   vehicle in its invocation for the dispatch);
//!   nothing is read back until the chunk is done. The step count per
//!   dispatch is measured: a short first dispatch, then enough steps for
//!   about [`GpuOptions::target_dispatch_s`] each. On software adapters it is
//!   also capped by the loop budget of an invocation
//!   ([`loop_iterations_per_step`]). The results depend on neither, nor on
//!   the chunk size.
//! - **Checks.** At the end of a chunk every lane must have reached the
//!   horizon (or diverged); a driver that cut a shader short is an error,
//!   never a silently wrong metric.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::gpu::{DeviceInfo, Gpu, Kernel};
use super::layout;
pub use super::wgsl::{KernelSource, DEFAULT_WORKGROUP_SIZE};
use super::{Backend, BatchConfig, Lane, LaneMetrics};
use crate::{Error, GpuFailure, Result};
use bytemuck::Zeroable;

/// Tuning of the GPU backend (the defaults suit any adapter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuOptions {
    /// Most lanes per chunk (`None`: as many as the adapter's buffers allow,
    /// up to [`GpuBackend::preferred_batch`]).
    pub chunk_lanes: Option<usize>,
    /// Fixed steps per dispatch (`None`: measured, see `target_dispatch_s`),
    /// within the loop budget.
    pub steps_per_dispatch: Option<u32>,
    /// Wall time aimed at per dispatch [s].
    pub target_dispatch_s: f64,
    /// Loop iterations one invocation may run (`None`: [`SOFTWARE_LOOP_BUDGET`]
    /// on software adapters, unlimited on hardware).
    pub loop_budget: Option<u64>,
    /// Invocations per workgroup (the vehicle mapping rounds it down to
    /// whole platoons, at least one).
    pub workgroup_size: u32,
    /// What one invocation simulates.
    pub mapping: GpuMapping,
}

/// What one invocation of the campaign kernel simulates (`--gpu-mapping`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GpuMapping {
    /// One lane (a whole platoon): `run_lanes`; its vehicles and wheels
    /// stay in the state buffer during the dispatch.
    #[default]
    Lane,
    /// One vehicle, the platoon in a workgroup: `run_vehicles`; the
    /// vehicle's state in the invocation for the whole dispatch, the
    /// predecessor's through workgroup memory, a barrier per step.
    Vehicle,
}

impl GpuMapping {
    pub const ALL: [GpuMapping; 2] = [GpuMapping::Lane, GpuMapping::Vehicle];

    /// The kernel's entry point.
    pub fn entry_point(self) -> &'static str {
        match self {
            GpuMapping::Lane => "run_lanes",
            GpuMapping::Vehicle => "run_vehicles",
        }
    }

    /// The flag's value (`lane`, `vehicle`).
    pub fn name(self) -> &'static str {
        match self {
            GpuMapping::Lane => "lane",
            GpuMapping::Vehicle => "vehicle",
        }
    }

    /// Invocations per lane of `n` vehicles.
    pub fn invocations_per_lane(self, n: usize) -> usize {
        match self {
            GpuMapping::Lane => 1,
            GpuMapping::Vehicle => n,
        }
    }
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            chunk_lanes: None,
            steps_per_dispatch: None,
            target_dispatch_s: 0.15,
            loop_budget: None,
            workgroup_size: DEFAULT_WORKGROUP_SIZE,
            mapping: GpuMapping::Lane,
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
    /// Time the device spent in the kernel, from timestamp queries (`None`
    /// where the adapter has none) [s].
    pub kernel_s: Option<f64>,
}

pub struct GpuBackend {
    gpu: Gpu,
    options: GpuOptions,
    kernel: Mutex<Option<(String, Arc<Kernel>)>>,
    stats: Mutex<RunStats>,
    /// The most faults of a lane in the last run (what each step scans).
    faults_per_lane: Mutex<usize>,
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
            faults_per_lane: Mutex::new(0),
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

    fn kernel_for(&self, n: usize, roc_levels: usize) -> Result<Arc<Kernel>> {
        let source = KernelSource::campaign_roc(n, self.options.workgroup_size, roc_levels)?;
        let entry = self.options.mapping.entry_point();
        let key = format!("{entry}\n{}", source.text());
        let mut cache = self
            .kernel
            .lock()
            .map_err(|_| Error::gpu(GpuFailure::Kernel, "the GPU kernel cache is poisoned"))?;
        if let Some((k, kernel)) = cache.as_ref() {
            if *k == key {
                return Ok(Arc::clone(kernel));
            }
        }
        let program = self.gpu.compile("platoon campaign", &source.files())?;
        let kernel = Arc::new(self.gpu.kernel(&program, entry)?);
        self.warm_up(&kernel, n, roc_levels)?;
        *cache = Some((key, Arc::clone(&kernel)));
        Ok(kernel)
    }

    /// One dispatch over no lane: drivers that compile a pipeline at its
    /// first use (lavapipe: tens of seconds for this kernel) do it here, not
    /// in the first timed dispatch of a batch.
    fn warm_up(&self, kernel: &Kernel, n: usize, roc_levels: usize) -> Result<()> {
        let gpu = &self.gpu;
        let words = |w: usize| 4 * w as u64;
        let dispatch = gpu.uniform_buffer("dispatch", &layout::GpuDispatch::zeroed())?;
        let campaign = gpu.storage_buffer_zeroed(
            "campaign",
            std::mem::size_of::<layout::GpuCampaign>() as u64,
        )?;
        let input = gpu.storage_buffer_zeroed("lane inputs", words(layout::lane_input_words(n)))?;
        let state = gpu.storage_buffer_zeroed("lane states", words(layout::lane_state_words(n)))?;
        let output =
            gpu.storage_buffer_zeroed("lane outputs", words(layout::lane_output_words(n)))?;
        let roc = gpu.storage_buffer_zeroed("roc", words(layout::roc_words(n, roc_levels, 1)))?;
        gpu.dispatch(
            kernel,
            &[&dispatch, &campaign, &input, &state, &output, &roc],
            [1, 1, 1],
        )?;
        gpu.wait()
    }

    /// The vehicle mapping's workgroup (whole platoons of `n`) within the
    /// adapter's limits.
    fn check_vehicle_workgroup(&self, n: usize) -> Result<()> {
        let invocations = vehicle_workgroup_invocations(self.options.workgroup_size, n);
        let bytes = WORKGROUP_BYTES_PER_VEHICLE * u64::from(invocations);
        let l = self.gpu.limits();
        if invocations > l.max_compute_invocations_per_workgroup
            || bytes > u64::from(l.max_compute_workgroup_storage_size)
        {
            return Err(Error::gpu(
                GpuFailure::Batch,
                format!(
                    "the vehicle mapping's workgroup of {invocations} invocations ({} platoons of \
                     {n}, from a workgroup size of {}) needs {bytes} bytes of workgroup memory; \
                     {} allows {} invocations and {} bytes: use a smaller --workgroup-size",
                    invocations as usize / n,
                    self.options.workgroup_size,
                    self.gpu.info().name,
                    l.max_compute_invocations_per_workgroup,
                    l.max_compute_workgroup_storage_size
                ),
            ));
        }
        Ok(())
    }

    /// Lanes per chunk for a platoon of `n` vehicles.
    fn chunk_lanes(&self, n: usize, roc_levels: usize) -> usize {
        let limits = self.gpu.limits();
        let mut by_storage =
            limits.max_storage_elements(layout::max_lane_binding_bytes(n)) as usize;
        if roc_levels > 0 {
            // the roc buffer: each lane's thresholds and shadow state
            let lane = 4 * layout::roc_lane_words(n, roc_levels) as u64;
            by_storage = by_storage.min((limits.max_storage_buffer_binding_size / lane) as usize);
        }
        let wanted = self
            .options
            .chunk_lanes
            .unwrap_or_else(|| self.preferred_batch());
        wanted.min(by_storage).max(1)
    }

    #[allow(clippy::too_many_arguments)]
    fn run_chunk(
        &self,
        kernel: &Kernel,
        cfg: &BatchConfig,
        campaign: &wgpu::Buffer,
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
        let levels = cfg.roc_scales.len();
        let thresholds: Vec<_> = lanes
            .iter()
            .map(|l| cfg.lane_inputs(l).thresholds)
            .collect();
        let roc_buf =
            gpu.storage_buffer("roc", &layout::initial_roc(&cfg.roc_scales, n, &thresholds))?;
        let dispatch_buf = gpu.uniform_buffer("dispatch", &layout::GpuDispatch::zeroed())?;
        let per_lane = self.options.mapping.invocations_per_lane(n) as u64;
        let grid = gpu.dispatch_size_1d(kernel, lanes.len() as u64 * per_lane)?;
        // steps within the loop budget of an invocation
        let budget = self.options.loop_budget.unwrap_or(if gpu.info().hardware {
            u64::MAX
        } else {
            SOFTWARE_LOOP_BUDGET
        });
        let faults = lanes.iter().map(|l| l.draw.faults.len()).max().unwrap_or(0);
        let noise = cfg.noise_std.0 > 0.0 || cfg.noise_std.1 > 0.0;
        let per_step = match self.options.mapping {
            GpuMapping::Lane => loop_iterations_per_step(n, faults, noise, levels),
            GpuMapping::Vehicle => vehicle_loop_iterations_per_step(n, faults, noise, levels),
        };
        let cap = (budget / per_step).clamp(1, u64::from(u32::MAX)) as u32;
        // at least one dispatch, which writes the outputs (a horizon of 0 steps too)
        let mut done = 0u32;
        let mut first = true;
        while first || done < total_steps {
            first = false;
            let now = (*steps).min(cap).max(1).min(total_steps - done);
            let d = layout::GpuDispatch {
                lanes: lanes.len() as u32,
                steps: now,
                k0: done,
                ..Zeroable::zeroed()
            };
            gpu.write_buffer(&dispatch_buf, 0, &[d])?;
            let started = Instant::now();
            gpu.dispatch(
                kernel,
                &[
                    &dispatch_buf,
                    campaign,
                    &input_buf,
                    &state_buf,
                    &output_buf,
                    &roc_buf,
                ],
                grid,
            )?;
            gpu.wait()?;
            let took = started.elapsed().as_secs_f64();
            if let Some(k) = gpu.last_kernel_seconds()? {
                *stats.kernel_s.get_or_insert(0.0) += k;
            }
            stats.dispatches += 1;
            stats.dispatch_s += took;
            stats.longest_dispatch_s = stats.longest_dispatch_s.max(took);
            done += now;
            if self.options.steps_per_dispatch.is_none() {
                // aim at the target time, growing at most 8x per dispatch
                let per_step = took.max(1e-6) / f64::from(now.max(1));
                let want = (self.options.target_dispatch_s / per_step).floor();
                *steps = want
                    .clamp(1.0, 8.0 * f64::from(now.max(1)))
                    .min(f64::from(total_steps)) as u32;
            }
        }
        let out: Vec<u32> = gpu.read_buffer(&output_buf, wo * lanes.len())?;
        for (w, lane) in out.chunks_exact(wo).zip(lanes) {
            let head = layout::lane_output_head(w);
            let diverged = head.flags & layout::flags::DIVERGED != 0;
            let reached = head.steps;
            if reached != total_steps && !diverged {
                return Err(Error::gpu(
                    GpuFailure::Dispatch,
                    format!(
                    "{}: the lane of run {} stopped at step {reached} of {total_steps} without \
                     diverging: the driver cut the kernel short",
                    gpu.info().name,
                    lane.draw.run
                ),
                ));
            }
        }
        let dt = cfg.template.dt;
        let mut metrics: Vec<LaneMetrics> = out
            .chunks_exact(wo)
            .map(|w| layout::decode_lane_output(w, x0, dt))
            .collect();
        if levels > 0 {
            let roc: Vec<u32> =
                gpu.read_buffer(&roc_buf, layout::roc_words(n, levels, lanes.len()))?;
            for (m, w) in metrics
                .iter_mut()
                .zip(roc.chunks_exact(layout::roc_lane_words(n, levels)))
            {
                m.roc_declared_t = layout::decode_roc_lane(w, n, levels, dt);
            }
        }
        Ok(metrics)
    }
}

/// Bytes of the buffers one vehicle-step reads and writes beside the
/// per-dispatch state load and store, at most `faults` faults per lane:
/// both mappings read the vehicle's 4 drive parameter sets and scan the
/// lane's faults every step; the lane mapping also reads its vehicle state
/// and 4 wheel states from `lane_states` and writes them back (the vehicle
/// mapping keeps them in the invocation). Caches may serve part of it.
pub fn step_bytes_per_vehicle(mapping: GpuMapping, faults: usize) -> u64 {
    use std::mem::size_of;
    let f = faults.min(layout::MAX_FAULTS) as u64;
    let inputs = 4 * size_of::<layout::GpuWheelDrive>() as u64
        + f * size_of::<layout::GpuFault>() as u64
        + 4;
    let state =
        size_of::<layout::GpuVehicleState>() as u64 + 4 * size_of::<layout::GpuWheelState>() as u64;
    match mapping {
        GpuMapping::Lane => inputs + 2 * state,
        GpuMapping::Vehicle => inputs,
    }
}

/// Invocations of a `run_vehicles` workgroup for a workgroup size of
/// `workgroup_size` and platoons of `n`: whole platoons, at least one
/// (kernel.wgsl's `WG_VEHICLES`).
pub fn vehicle_workgroup_invocations(workgroup_size: u32, n: usize) -> u32 {
    let n = n.max(1) as u32;
    (workgroup_size / n).max(1) * n
}

/// Bytes of workgroup memory `run_vehicles` uses per invocation (what the
/// vehicle shows the range sensors before the step, `PreStep`, twice, a
/// flag word, a pose; checked against the compiled kernel by
/// `engine::wgsl`'s tests).
pub const WORKGROUP_BYTES_PER_VEHICLE: u64 = 4 * (2 * 6 + 1 + 7);

/// The platoon sizes the kernel is built for.
pub const MAX_VEHICLES: usize = crate::model::MAX_VEHICLES;

fn check_batch(cfg: &BatchConfig) -> Result<(usize, u32)> {
    let n = cfg.template.params.platoon.vehicles;
    if n == 0 || n > MAX_VEHICLES {
        return Err(Error::gpu(
            GpuFailure::Batch,
            format!("the GPU backend runs platoons of 1 to {MAX_VEHICLES} vehicles, not {n}"),
        ));
    }
    if cfg.template.params.platoon.initial_gaps.len() + 1 != n {
        return Err(Error::gpu(
            GpuFailure::Batch,
            format!(
                "{} initial gaps for a platoon of {n}",
                cfg.template.params.platoon.initial_gaps.len()
            ),
        ));
    }
    let total = cfg.template.total_steps();
    let total = u32::try_from(total)
        .ok()
        .filter(|&t| t < layout::NEVER)
        .ok_or_else(|| {
            Error::gpu(
                GpuFailure::Batch,
                format!("{total} steps: the GPU backend counts steps in 32 bits"),
            )
        })?;
    Ok((n, total))
}

impl Backend for GpuBackend {
    fn kind(&self) -> &'static str {
        "gpu"
    }

    fn software(&self) -> bool {
        !self.gpu.info().hardware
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
        if cfg.track_false_alarm_scale {
            return Err(crate::Error::usage(
                "the false-alarm scale (campaign calibrate) is computed on the CPU backend only",
            ));
        }
        let started = Instant::now();
        let (n, total_steps) = check_batch(cfg)?;
        let mut stats = RunStats {
            lanes: lanes.len(),
            steps: u64::from(total_steps),
            ..Default::default()
        };
        if self.options.mapping == GpuMapping::Vehicle {
            self.check_vehicle_workgroup(n)?;
        }
        let mut out = Vec::with_capacity(lanes.len());
        if !lanes.is_empty() {
            let kernel = self.kernel_for(n, cfg.roc_scales.len())?;
            let campaign = self
                .gpu
                .storage_buffer("campaign", &[layout::encode_campaign(cfg, total_steps)])?;
            let x0 = layout::initial_positions(cfg);
            let chunk = self.chunk_lanes(n, cfg.roc_scales.len());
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
                    &campaign,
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
        if let Ok(mut f) = self.faults_per_lane.lock() {
            *f = lanes.iter().map(|l| l.draw.faults.len()).max().unwrap_or(0);
        }
        Ok(out)
    }

    fn per_lane_settings(&self) -> bool {
        // thresholds and noise deviations are in each lane's LaneInput
        true
    }

    fn bytes_per_vehicle_step(&self, vehicles: usize) -> Option<f64> {
        let st = self.last_run();
        if st.dispatches == 0 || st.lanes == 0 || vehicles == 0 {
            return None;
        }
        // per lane and dispatch: the state read and written, the inputs
        // read, the outputs written; over the lane-steps of the run
        let words = 2 * layout::lane_state_words(vehicles)
            + layout::lane_input_words(vehicles)
            + layout::lane_output_words(vehicles);
        let lane_dispatches = st.dispatches as f64 * st.lanes as f64 / st.chunks.max(1) as f64;
        let vehicle_steps = st.lanes as f64 * st.steps as f64 * vehicles as f64;
        let faults = self.faults_per_lane.lock().map(|f| *f).unwrap_or(0);
        Some(
            4.0 * words as f64 * lane_dispatches / vehicle_steps
                + step_bytes_per_vehicle(self.options.mapping, faults) as f64,
        )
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

/// Loop iterations a software adapter lets one invocation run, all loops
/// together (gallivm's `LP_MAX_TGSI_LOOP_ITERATIONS`: llvmpipe and lavapipe
/// end every loop of an invocation past it).
pub const SOFTWARE_LOOP_BUDGET: u64 = 65_535;

/// An upper bound on the loop iterations of one step of `run_lanes` for `n`
/// vehicles, at most `faults` faults per lane and `roc_levels` threshold ROC
/// levels, counting every loop of kernel.wgsl and of the library functions
/// it calls that is not written out at bake time (`// @unroll`), and every
/// step as a diagnosis sample.
pub fn loop_iterations_per_step(n: usize, faults: usize, noise: bool, roc_levels: usize) -> u64 {
    let (n, f) = (n as u64, faults.min(layout::MAX_FAULTS) as u64);
    let the_step_loop = 1;
    // per vehicle: the vehicle loop, its scan of the lane's faults, the 4
    // RK4 stages, and philox4x32_10's 9 rounds for each wheel's noise
    let per_vehicle = 1 + f + 4 + if noise { 4 * 9 } else { 0 };
    // intermittent_on's two loops of at most 8, once per fault
    let severities = 16 * f;
    // the offers and the commands (each vehicle's range sensor over every
    // vehicle)
    let commands = n + n + n * n;
    // the divergence check, diagnose, the collision pairs (the outer loop
    // and the pairs), the members and each one's range sensor
    let diagnosis = n + n + n + n * n.saturating_sub(1) / 2 + n + n * n;
    the_step_loop
        + commands
        + n * per_vehicle
        + severities
        + diagnosis
        + n * shadow_iterations(roc_levels)
}

/// Loop iterations of `shadow_diagnose` over one vehicle's 4 wheels at a
/// diagnosis sample: its two loops over the levels, each at most
/// `roc_levels` iterations and the exit test.
fn shadow_iterations(roc_levels: usize) -> u64 {
    if roc_levels == 0 {
        0
    } else {
        4 * 2 * (roc_levels as u64 + 1)
    }
}

/// The same bound for one invocation of `run_vehicles` (the first vehicle
/// of a platoon, which also watches the mission): the step loop, its range
/// sensor over every vehicle, its own vehicle's loops as in
/// [`loop_iterations_per_step`], the divergence flags, the mission.
pub fn vehicle_loop_iterations_per_step(
    n: usize,
    faults: usize,
    noise: bool,
    roc_levels: usize,
) -> u64 {
    let (n, f) = (n as u64, faults.min(layout::MAX_FAULTS) as u64);
    let own = 1 + f + 4 + if noise { 4 * 9 } else { 0 } + 16 * f + shadow_iterations(roc_levels);
    // the collision pairs, the members and each one's range sensor
    let mission = n + n * n.saturating_sub(1) / 2 + n + n * n;
    1 + n + own + n + mission
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loop_bound_leaves_room_for_dispatches() {
        // that the bound holds on lavapipe is checked there
        // (gpu_parity::the_loop_bound_holds_on_a_software_adapter)
        let b = loop_iterations_per_step(4, 1, false, 0);
        assert!(SOFTWARE_LOOP_BUDGET / b >= 32, "{b}");
        assert!(loop_iterations_per_step(4, 1, true, 0) > b);
        assert!(loop_iterations_per_step(8, 16, true, 0) < SOFTWARE_LOOP_BUDGET);
        let roc = loop_iterations_per_step(8, 16, true, crate::sim::platoon_sim::MAX_ROC_LEVELS);
        assert!(roc < SOFTWARE_LOOP_BUDGET, "{roc}");
        assert!(
            vehicle_loop_iterations_per_step(8, 16, true, 33)
                > vehicle_loop_iterations_per_step(8, 16, true, 0)
        );
    }
}
