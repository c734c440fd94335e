//! wgpu compute infrastructure: adapters, a device, WGSL kernels, storage
//! buffers, dispatch and read-back, in the style of wgpu's `hello_compute`
//! example, with every wgpu failure turned into a [`crate::Error`] rather
//! than a panic.
//!
//! A kernel is made from WGSL files concatenated (see [`super::wgsl`]), its
//! bindings all in `@group(0)`; [`Gpu::dispatch`] binds the buffers given to
//! them in increasing binding order. Buffers are limited in size
//! ([`ComputeLimits`]): callers split their batch into chunks that fit.

use std::sync::{Arc, Mutex};

use super::wgsl::{self, WgslFile};
use crate::{Error, GpuFailure, Result};

/// One compute adapter found on this machine.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DeviceInfo {
    pub name: String,
    /// "DiscreteGpu", "IntegratedGpu", "Cpu" (software, e.g. lavapipe), ...
    pub device_type: String,
    pub backend: String,
    pub driver: String,
    /// True for real hardware, false for a software rasteriser ([`is_software`]).
    pub hardware: bool,
}

impl From<&wgpu::AdapterInfo> for DeviceInfo {
    fn from(info: &wgpu::AdapterInfo) -> Self {
        let driver = format!("{} {}", info.driver, info.driver_info);
        DeviceInfo {
            name: info.name.clone(),
            device_type: format!("{:?}", info.device_type),
            backend: info.backend.to_string(),
            driver: driver.trim().to_string(),
            hardware: !is_software(&info.name, info.device_type),
        }
    }
}

/// Names of software rasterisers, which do not always say so in their
/// device type (Mesa's llvmpipe through GL can report `Other`).
const SOFTWARE_NAMES: [&str; 5] = [
    "llvmpipe",
    "lavapipe",
    "softpipe",
    "swiftshader",
    "microsoft basic render",
];

/// True for a software adapter: device type `Cpu`, or a name of a known
/// software rasteriser (lavapipe, llvmpipe, softpipe, SwiftShader, WARP).
pub fn is_software(name: &str, device_type: wgpu::DeviceType) -> bool {
    let name = name.to_lowercase();
    device_type == wgpu::DeviceType::Cpu || SOFTWARE_NAMES.iter().any(|s| name.contains(s))
}

/// What adapter choice looks at.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterDesc {
    pub name: String,
    pub device_type: wgpu::DeviceType,
    pub backend: wgpu::Backend,
    /// The adapter runs compute shaders.
    pub compute: bool,
}

/// Preference among adapters, smaller first: hardware before software;
/// then Vulkan, then the other native APIs (Metal, DX12), then GL (whose
/// compute path is slower, and on Mesa's llvmpipe slower by far than the CPU
/// backend); then discrete, integrated, virtual, other GPUs.
pub fn rank(d: &AdapterDesc) -> (u8, u8, u8) {
    let software = u8::from(is_software(&d.name, d.device_type));
    let backend = match d.backend {
        wgpu::Backend::Vulkan => 0,
        wgpu::Backend::Metal | wgpu::Backend::Dx12 => 1,
        wgpu::Backend::Gl => 2,
        _ => 3,
    };
    let device = match d.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    (software, backend, device)
}

/// The index of the adapter to use among `all`: the best by [`rank`] of
/// those that run compute shaders, are hardware when `require_hardware`, and
/// whose name contains `wanted_name` (lowercase) when given; the first of
/// equals.
pub fn choose_adapter(
    all: &[AdapterDesc],
    require_hardware: bool,
    wanted_name: Option<&str>,
) -> Option<usize> {
    all.iter()
        .enumerate()
        .filter(|(_, d)| {
            d.compute
                && (!require_hardware || !is_software(&d.name, d.device_type))
                && wanted_name.is_none_or(|w| d.name.to_lowercase().contains(w))
        })
        .min_by_key(|(k, d)| (rank(d), *k))
        .map(|(k, _)| k)
}

/// The adapters of every backend compiled in (`WGPU_BACKEND` narrows them,
/// as in wgpu's examples), Vulkan's first.
///
/// On Linux the Vulkan instance is made here, without the window-system
/// surface extensions (see [`vulkan_adapters`]); the other backends come
/// from an ordinary wgpu instance without a display handle.
fn adapters() -> Vec<wgpu::Adapter> {
    let desc = wgpu::InstanceDescriptor::new_without_display_handle().with_env();
    #[cfg(target_os = "linux")]
    if desc.backends.contains(wgpu::Backends::VULKAN) {
        let mut all = vulkan_adapters(&desc);
        let others = wgpu::InstanceDescriptor {
            backends: desc.backends - wgpu::Backends::VULKAN,
            ..desc
        };
        let instance = wgpu::Instance::new(others);
        all.extend(pollster::block_on(
            instance.enumerate_adapters(wgpu::Backends::all()),
        ));
        return all;
    }
    let instance = wgpu::Instance::new(desc);
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
}

/// Instance extensions that only create presentation surfaces for a window
/// system, which a compute-only program never does.
#[cfg(target_os = "linux")]
const WINDOW_SURFACE_EXTENSIONS: [&std::ffi::CStr; 3] = [
    c"VK_KHR_wayland_surface",
    c"VK_KHR_xcb_surface",
    c"VK_KHR_xlib_surface",
];

/// The Vulkan adapters, from an instance made without
/// [`WINDOW_SURFACE_EXTENSIONS`]; none when there is no Vulkan loader or
/// driver.
///
/// Why: wgpu enables every surface extension the loader offers, and Mesa's
/// implicit `VK_LAYER_MESA_device_select` layer (Mesa 22.3, Debian 12's;
/// later versions first look at `WAYLAND_DISPLAY`) then connects to the
/// Wayland compositor in `vkEnumeratePhysicalDevices`, to find the
/// display's GPU, whenever the instance has `VK_KHR_wayland_surface`;
/// libwayland-client prints `error: XDG_RUNTIME_DIR is invalid or not set in
/// the environment.` on stderr (fd 2) when it is not, once per call, so twice
/// per probe, in a root shell, a container or a batch job. Without the
/// surface extensions the layer asks no window system. wgpu's public
/// `InstanceDescriptor` has no option for that, so the instance is made
/// through wgpu-hal's instance callback, which sees the extension list.
#[cfg(target_os = "linux")]
fn vulkan_adapters(desc: &wgpu::InstanceDescriptor) -> Vec<wgpu::Adapter> {
    use wgpu::hal;
    let hal_desc = hal::InstanceDescriptor {
        name: "wgpu",
        flags: desc.flags,
        memory_budget_thresholds: desc.memory_budget_thresholds,
        backend_options: desc.backend_options.clone(),
        telemetry: None,
        display: None,
    };
    let drop_surfaces: Box<hal::vulkan::CreateInstanceCallback> = Box::new(|args| {
        args.extensions
            .retain(|e| !WINDOW_SURFACE_EXTENSIONS.contains(e));
    });
    // SAFETY: no display handle is given and no surface is ever created from
    // this instance. The callback only removes window-system surface
    // extensions (wgpu-hal asks for them "if available", and checks that they
    // were enabled before it creates a surface of their kind: its only use of
    // them); the list it leaves is the one wgpu-hal records as enabled, so
    // the instance is made with exactly the extensions wgpu-hal believes it
    // has. (wgpu-hal's documentation of the callback asks callers not to
    // remove extensions in general; these three gate nothing but surfaces.)
    let hal_instance = match unsafe {
        hal::vulkan::Instance::init_with_callback(&hal_desc, Some(drop_surfaces))
    } {
        Ok(i) => i,
        Err(_) => return Vec::new(),
    };
    // SAFETY: a valid Vulkan instance, owned by wgpu from here on.
    let instance = unsafe { wgpu::Instance::from_hal::<hal::api::Vulkan>(hal_instance) };
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN))
}

/// Lists the compute adapters wgpu can see.
pub fn list_devices() -> crate::Result<Vec<DeviceInfo>> {
    Ok(adapters()
        .iter()
        .map(|a| DeviceInfo::from(&a.get_info()))
        .collect())
}

/// The best adapter able to run compute shaders ([`choose_adapter`]); with
/// `require_hardware`, software adapters (lavapipe, llvmpipe, WARP) are
/// refused. `WGPU_ADAPTER_NAME` (a case-insensitive substring of the name,
/// as in wgpu's examples) picks one by name.
pub fn select_adapter(require_hardware: bool) -> Result<wgpu::Adapter> {
    let mut all = adapters();
    let wanted_name = std::env::var("WGPU_ADAPTER_NAME")
        .ok()
        .map(|s| s.to_lowercase());
    let descs: Vec<AdapterDesc> = all
        .iter()
        .map(|a| {
            let info = a.get_info();
            AdapterDesc {
                name: info.name,
                device_type: info.device_type,
                backend: info.backend,
                compute: a
                    .get_downlevel_capabilities()
                    .flags
                    .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS),
            }
        })
        .collect();
    match choose_adapter(&descs, require_hardware, wanted_name.as_deref()) {
        Some(k) => Ok(all.swap_remove(k)),
        None => {
            let what = if require_hardware {
                "no GPU adapter found (hardware required)"
            } else {
                "no GPU adapter found"
            };
            let seen = if descs.is_empty() {
                "none".to_string()
            } else {
                descs
                    .iter()
                    .map(|d| format!("{} ({:?}, {})", d.name, d.device_type, d.backend))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            let name = match &wanted_name {
                Some(w) => format!("; WGPU_ADAPTER_NAME={w}"),
                None => String::new(),
            };
            Err(Error::gpu(
                GpuFailure::Adapter,
                format!(
                    "{what}: adapters seen: {seen}{name}; install a Vulkan driver \
                 (e.g. mesa-vulkan-drivers for the lavapipe software adapter) \
                 or use the CPU backend"
                ),
            ))
        }
    }
}

/// The device limits that decide how a batch is chunked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct ComputeLimits {
    /// Bytes one storage-buffer binding may cover.
    pub max_storage_buffer_binding_size: u64,
    /// Bytes one buffer may hold.
    pub max_buffer_size: u64,
    pub max_uniform_buffer_binding_size: u64,
    pub max_storage_buffers_per_shader_stage: u32,
    /// Workgroups per dispatch, in each dimension.
    pub max_compute_workgroups_per_dimension: u32,
    pub max_compute_invocations_per_workgroup: u32,
    pub max_compute_workgroup_size_x: u32,
    /// Bytes of workgroup memory a workgroup may use.
    pub max_compute_workgroup_storage_size: u32,
}

impl ComputeLimits {
    fn of(l: &wgpu::Limits) -> Self {
        ComputeLimits {
            max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
            max_buffer_size: l.max_buffer_size,
            max_uniform_buffer_binding_size: l.max_uniform_buffer_binding_size,
            max_storage_buffers_per_shader_stage: l.max_storage_buffers_per_shader_stage,
            max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
            max_compute_invocations_per_workgroup: l.max_compute_invocations_per_workgroup,
            max_compute_workgroup_size_x: l.max_compute_workgroup_size_x,
            max_compute_workgroup_storage_size: l.max_compute_workgroup_storage_size,
        }
    }

    /// Bytes of the largest storage buffer a kernel can bind whole.
    pub fn max_storage_bytes(&self) -> u64 {
        self.max_storage_buffer_binding_size
            .min(self.max_buffer_size)
    }

    /// Elements of `elem_bytes` bytes that fit in one storage binding (how
    /// many platoons a chunk may hold, given the bytes per platoon).
    pub fn max_storage_elements(&self, elem_bytes: u64) -> u64 {
        self.max_storage_bytes() / elem_bytes.max(1)
    }
}

/// How a kernel sees one binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BindingKind {
    Uniform,
    StorageRead,
    StorageReadWrite,
}

#[derive(Debug, Clone)]
pub struct KernelBinding {
    pub binding: u32,
    /// The WGSL variable's name.
    pub name: String,
    pub kind: BindingKind,
}

/// A compiled WGSL module (possibly several files) and its naga reflection.
#[derive(Debug)]
pub struct ShaderProgram {
    label: String,
    module: wgpu::ShaderModule,
    validated: wgsl::Validated,
}

impl ShaderProgram {
    /// The `@compute` entry points.
    pub fn entry_points(&self) -> Vec<&str> {
        self.validated
            .module
            .entry_points
            .iter()
            .filter(|e| e.stage == naga::ShaderStage::Compute)
            .map(|e| e.name.as_str())
            .collect()
    }
}

/// One compute entry point ready to dispatch.
#[derive(Debug)]
pub struct Kernel {
    pub label: String,
    pub entry_point: String,
    /// `@workgroup_size` of the entry point.
    pub workgroup_size: [u32; 3],
    /// The module's `@group(0)` bindings, in increasing binding order.
    pub bindings: Vec<KernelBinding>,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

/// A device and its queue on the selected adapter.
#[derive(Debug)]
pub struct Gpu {
    adapter: wgpu::Adapter,
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: DeviceInfo,
    limits: ComputeLimits,
    /// Errors no error scope caught (wgpu's default is to panic on them).
    uncaptured: Arc<Mutex<Vec<String>>>,
    /// Timestamp queries around each dispatch, where the adapter has them.
    timestamps: Option<Timestamps>,
}

/// Two timestamps (start and end of the compute pass) and where they resolve.
#[derive(Debug)]
struct Timestamps {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
}

fn wgpu_err(kind: GpuFailure, context: &str, e: impl std::fmt::Display) -> Error {
    Error::gpu(kind, format!("{context}: {e}"))
}

/// Buffer sizes rounded up to `COPY_BUFFER_ALIGNMENT`, and never empty
/// (a binding may not be zero-sized).
fn padded_size(bytes: u64) -> u64 {
    let a = wgpu::COPY_BUFFER_ALIGNMENT;
    bytes.div_ceil(a).max(4) * a
}

impl Gpu {
    /// A device on [`select_adapter`]'s choice.
    pub fn new(require_hardware: bool) -> Result<Self> {
        Self::from_adapter(select_adapter(require_hardware)?)
    }

    /// A device on `adapter`, with the adapter's own limits (so buffers can
    /// be as large as it allows) and one optional feature: timestamp queries,
    /// where the adapter has them.
    pub fn from_adapter(adapter: wgpu::Adapter) -> Result<Self> {
        let info = DeviceInfo::from(&adapter.get_info());
        let features = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("platoon"),
            required_features: features,
            required_limits: adapter.limits(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| {
            wgpu_err(
                GpuFailure::Device,
                &format!("cannot open a device on {}", info.name),
                e,
            )
        })?;
        let uncaptured = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&uncaptured);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let limits = ComputeLimits::of(&device.limits());
        let timestamps = features
            .contains(wgpu::Features::TIMESTAMP_QUERY)
            .then(|| Timestamps {
                queries: device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("dispatch timestamps"),
                    ty: wgpu::QueryType::Timestamp,
                    count: 2,
                }),
                resolved: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("resolved timestamps"),
                    size: 16,
                    usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                }),
                period_ns: f64::from(queue.get_timestamp_period()),
            });
        Ok(Gpu {
            adapter,
            device,
            queue,
            info,
            limits,
            uncaptured,
            timestamps,
        })
    }

    /// Whether dispatches are timed on the device.
    pub fn has_timestamps(&self) -> bool {
        self.timestamps.is_some()
    }

    /// Device time of the last [`Gpu::dispatch`] from its timestamps [s]
    /// (`None` without timestamp queries); waits for it.
    pub fn last_kernel_seconds(&self) -> Result<Option<f64>> {
        let Some(ts) = &self.timestamps else {
            return Ok(None);
        };
        let t: Vec<u64> = self.read_buffer(&ts.resolved, 2)?;
        Ok(Some(t[1].saturating_sub(t[0]) as f64 * ts.period_ns * 1e-9))
    }

    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    pub fn limits(&self) -> &ComputeLimits {
        &self.limits
    }

    pub fn adapter(&self) -> &wgpu::Adapter {
        &self.adapter
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// Runs `f` inside validation and out-of-memory error scopes, then
    /// reports what they, or the uncaptured-error handler, caught.
    fn scoped<T>(&self, kind: GpuFailure, context: &str, f: impl FnOnce() -> T) -> Result<T> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let value = f();
        let validation = pollster::block_on(validation.pop());
        let oom = pollster::block_on(oom.pop());
        if let Some(e) = validation.or(oom) {
            return Err(wgpu_err(kind, context, e));
        }
        self.take_uncaptured(kind, context)?;
        Ok(value)
    }

    fn take_uncaptured(&self, kind: GpuFailure, context: &str) -> Result<()> {
        let errors: Vec<String> = match self.uncaptured.lock() {
            Ok(mut v) => std::mem::take(&mut *v),
            Err(_) => Vec::new(),
        };
        if errors.is_empty() {
            Ok(())
        } else {
            Err(wgpu_err(kind, context, errors.join("; ")))
        }
    }

    /// Validates the concatenation of `files` with naga (errors name file,
    /// line and column) and compiles it.
    pub fn compile(&self, label: &str, files: &[WgslFile<'_>]) -> Result<ShaderProgram> {
        let validated = wgsl::validate(files)?;
        let module = self.scoped(GpuFailure::Shader, &format!("compiling {label}"), || {
            self.device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(label),
                    source: wgpu::ShaderSource::Wgsl(validated.source.text.clone().into()),
                })
        })?;
        Ok(ShaderProgram {
            label: label.to_string(),
            module,
            validated,
        })
    }

    /// The compute pipeline of `entry_point`, with a bind-group layout made
    /// from the module's `@group(0)` bindings (all of them, used by this
    /// entry point or not, so one set of buffers serves every entry point).
    pub fn kernel(&self, program: &ShaderProgram, entry_point: &str) -> Result<Kernel> {
        let module = &program.validated.module;
        let ep = module
            .entry_points
            .iter()
            .find(|e| e.name == entry_point && e.stage == naga::ShaderStage::Compute)
            .ok_or_else(|| {
                Error::gpu(
                    GpuFailure::Kernel,
                    format!(
                        "{}: no @compute entry point `{entry_point}` (has: {})",
                        program.label,
                        program.entry_points().join(", ")
                    ),
                )
            })?;
        let mut bindings = Vec::new();
        for (_, var) in module.global_variables.iter() {
            let Some(rb) = &var.binding else { continue };
            let name = var.name.clone().unwrap_or_default();
            if rb.group != 0 {
                return Err(Error::gpu(
                    GpuFailure::Kernel,
                    format!(
                        "{}: binding `{name}` is in @group({}); kernels use @group(0) only",
                        program.label, rb.group
                    ),
                ));
            }
            let kind = match var.space {
                naga::AddressSpace::Uniform => BindingKind::Uniform,
                naga::AddressSpace::Storage { access } => {
                    if access.contains(naga::StorageAccess::STORE) {
                        BindingKind::StorageReadWrite
                    } else {
                        BindingKind::StorageRead
                    }
                }
                _ => {
                    return Err(Error::gpu(
                        GpuFailure::Kernel,
                        format!(
                            "{}: binding `{name}` is not a buffer; kernels bind buffers only",
                            program.label
                        ),
                    ))
                }
            };
            bindings.push(KernelBinding {
                binding: rb.binding,
                name,
                kind,
            });
        }
        bindings.sort_by_key(|b| b.binding);
        let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .map(|b| wgpu::BindGroupLayoutEntry {
                binding: b.binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match b.kind {
                        BindingKind::Uniform => wgpu::BufferBindingType::Uniform,
                        BindingKind::StorageRead => {
                            wgpu::BufferBindingType::Storage { read_only: true }
                        }
                        BindingKind::StorageReadWrite => {
                            wgpu::BufferBindingType::Storage { read_only: false }
                        }
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let label = format!("{}::{entry_point}", program.label);
        let (layout, pipeline) = self.scoped(
            GpuFailure::Kernel,
            &format!("creating kernel {label}"),
            || {
                let layout =
                    self.device
                        .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                            label: Some(&label),
                            entries: &entries,
                        });
                let pipeline_layout =
                    self.device
                        .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                            label: Some(&label),
                            bind_group_layouts: &[Some(&layout)],
                            immediate_size: 0,
                        });
                let pipeline =
                    self.device
                        .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                            label: Some(&label),
                            layout: Some(&pipeline_layout),
                            module: &program.module,
                            entry_point: Some(entry_point),
                            compilation_options: Default::default(),
                            cache: None,
                        });
                (layout, pipeline)
            },
        )?;
        Ok(Kernel {
            label,
            entry_point: entry_point.to_string(),
            workgroup_size: ep.workgroup_size,
            bindings,
            pipeline,
            layout,
        })
    }

    fn check_size(&self, what: &str, bytes: u64, limit: u64, limit_name: &str) -> Result<()> {
        if bytes > limit {
            Err(Error::gpu(
                GpuFailure::Buffer,
                format!(
                "{what}: {bytes} bytes exceed the adapter's {limit_name} ({limit} bytes) on {}; \
                 use smaller chunks",
                self.info.name
            ),
            ))
        } else {
            Ok(())
        }
    }

    fn buffer(&self, label: &str, bytes: u64, usage: wgpu::BufferUsages) -> Result<wgpu::Buffer> {
        self.check_size(label, bytes, self.limits.max_buffer_size, "max_buffer_size")?;
        self.scoped(
            GpuFailure::Buffer,
            &format!("creating buffer {label}"),
            || {
                self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: padded_size(bytes),
                    usage,
                    mapped_at_creation: false,
                })
            },
        )
    }

    /// A storage buffer (readable and writable by kernels, copyable both
    /// ways) holding `data`.
    pub fn storage_buffer<T: bytemuck::Pod>(
        &self,
        label: &str,
        data: &[T],
    ) -> Result<wgpu::Buffer> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let buffer = self.storage_buffer_zeroed(label, bytes.len() as u64)?;
        self.write_buffer(&buffer, 0, data)?;
        Ok(buffer)
    }

    /// A zero-filled storage buffer of `bytes` bytes (rounded up to 16).
    pub fn storage_buffer_zeroed(&self, label: &str, bytes: u64) -> Result<wgpu::Buffer> {
        self.check_size(
            label,
            bytes,
            self.limits.max_storage_buffer_binding_size,
            "max_storage_buffer_binding_size",
        )?;
        self.buffer(
            label,
            bytes,
            wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        )
    }

    /// A uniform buffer holding `value`.
    pub fn uniform_buffer<T: bytemuck::Pod>(&self, label: &str, value: &T) -> Result<wgpu::Buffer> {
        let bytes = std::mem::size_of::<T>() as u64;
        self.check_size(
            label,
            bytes,
            self.limits.max_uniform_buffer_binding_size,
            "max_uniform_buffer_binding_size",
        )?;
        let buffer = self.buffer(
            label,
            bytes,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        )?;
        self.write_buffer(&buffer, 0, std::slice::from_ref(value))?;
        Ok(buffer)
    }

    /// Writes `data` at byte `offset` (a multiple of 4) of `buffer`.
    pub fn write_buffer<T: bytemuck::Pod>(
        &self,
        buffer: &wgpu::Buffer,
        offset: u64,
        data: &[T],
    ) -> Result<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if bytes.is_empty() {
            return Ok(());
        }
        let end = offset + bytes.len() as u64;
        if !offset.is_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT) || end > buffer.size() {
            return Err(Error::gpu(
                GpuFailure::Buffer,
                format!(
                    "writing bytes {offset}..{end} of a {}-byte buffer: out of range or misaligned",
                    buffer.size()
                ),
            ));
        }
        let label = "writing a buffer";
        if (bytes.len() as u64).is_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT) {
            self.scoped(GpuFailure::Buffer, label, || {
                self.queue.write_buffer(buffer, offset, bytes)
            })
        } else {
            let mut padded = bytes.to_vec();
            padded.resize(padded_size(bytes.len() as u64) as usize, 0);
            padded.truncate((buffer.size() - offset) as usize);
            self.scoped(GpuFailure::Buffer, label, || {
                self.queue.write_buffer(buffer, offset, &padded)
            })
        }
    }

    /// Workgroup counts covering `items` invocations of `kernel`, spread over
    /// x then y when x alone would exceed the per-dimension limit. The kernel
    /// recovers its item index as
    /// `gid.x + gid.y * num_workgroups.x * workgroup_size_x` and returns when
    /// it is `>= items`.
    pub fn dispatch_size_1d(&self, kernel: &Kernel, items: u64) -> Result<[u32; 3]> {
        let wg = u64::from(kernel.workgroup_size[0].max(1));
        let groups = items.div_ceil(wg).max(1);
        let max = u64::from(self.limits.max_compute_workgroups_per_dimension);
        if groups <= max {
            return Ok([groups as u32, 1, 1]);
        }
        let y = groups.div_ceil(max);
        if y > max {
            return Err(Error::gpu(
                GpuFailure::Dispatch,
                format!(
                    "{}: {items} invocations exceed one dispatch; use smaller chunks",
                    kernel.label
                ),
            ));
        }
        Ok([max as u32, y as u32, 1])
    }

    /// Dispatches `kernel` over `workgroups`, binding `buffers` to the
    /// kernel's bindings in increasing binding order. Does not wait: a
    /// following [`Gpu::read_buffer`] does.
    pub fn dispatch(
        &self,
        kernel: &Kernel,
        buffers: &[&wgpu::Buffer],
        workgroups: [u32; 3],
    ) -> Result<()> {
        if buffers.len() != kernel.bindings.len() {
            let names: Vec<&str> = kernel.bindings.iter().map(|b| b.name.as_str()).collect();
            return Err(Error::gpu(
                GpuFailure::Dispatch,
                format!(
                    "{}: {} buffers given for {} bindings ({})",
                    kernel.label,
                    buffers.len(),
                    kernel.bindings.len(),
                    names.join(", ")
                ),
            ));
        }
        let max = self.limits.max_compute_workgroups_per_dimension;
        if workgroups.iter().any(|&n| n > max) {
            return Err(Error::gpu(
                GpuFailure::Dispatch,
                format!(
                "{}: {workgroups:?} workgroups exceed max_compute_workgroups_per_dimension ({max})",
                kernel.label
            ),
            ));
        }
        for (b, buf) in kernel.bindings.iter().zip(buffers) {
            let (limit, name) = match b.kind {
                BindingKind::Uniform => (
                    self.limits.max_uniform_buffer_binding_size,
                    "max_uniform_buffer_binding_size",
                ),
                _ => (
                    self.limits.max_storage_buffer_binding_size,
                    "max_storage_buffer_binding_size",
                ),
            };
            self.check_size(
                &format!("{}: `{}`", kernel.label, b.name),
                buf.size(),
                limit,
                name,
            )?;
        }
        self.scoped(
            GpuFailure::Dispatch,
            &format!("dispatching {}", kernel.label),
            || {
                let entries: Vec<wgpu::BindGroupEntry> = kernel
                    .bindings
                    .iter()
                    .zip(buffers)
                    .map(|(b, buf)| wgpu::BindGroupEntry {
                        binding: b.binding,
                        resource: buf.as_entire_binding(),
                    })
                    .collect();
                let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some(&kernel.label),
                    layout: &kernel.layout,
                    entries: &entries,
                });
                let mut encoder =
                    self.device
                        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                            label: Some(&kernel.label),
                        });
                {
                    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some(&kernel.label),
                        timestamp_writes: self.timestamps.as_ref().map(|ts| {
                            wgpu::ComputePassTimestampWrites {
                                query_set: &ts.queries,
                                beginning_of_pass_write_index: Some(0),
                                end_of_pass_write_index: Some(1),
                            }
                        }),
                    });
                    pass.set_pipeline(&kernel.pipeline);
                    pass.set_bind_group(0, &bind_group, &[]);
                    pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
                }
                if let Some(ts) = &self.timestamps {
                    encoder.resolve_query_set(&ts.queries, 0..2, &ts.resolved, 0);
                }
                self.queue.submit([encoder.finish()]);
            },
        )
    }

    /// Blocks until the queue is idle.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| wgpu_err(GpuFailure::Dispatch, "waiting for the GPU", e))?;
        self.take_uncaptured(GpuFailure::Dispatch, "waiting for the GPU")
    }

    /// The first `count` elements of `buffer` (waits for pending work).
    pub fn read_buffer<T: bytemuck::Pod>(
        &self,
        buffer: &wgpu::Buffer,
        count: usize,
    ) -> Result<Vec<T>> {
        self.read_buffer_range(buffer, 0, count)
    }

    /// Elements `first..first + count` of `buffer` (the byte offset must be a
    /// multiple of 4): copies them into a staging buffer, maps it and waits.
    pub fn read_buffer_range<T: bytemuck::Pod>(
        &self,
        buffer: &wgpu::Buffer,
        first: usize,
        count: usize,
    ) -> Result<Vec<T>> {
        let elem = std::mem::size_of::<T>() as u64;
        let offset = first as u64 * elem;
        let bytes = count as u64 * elem;
        if count == 0 {
            return Ok(Vec::new());
        }
        let copy = bytes.div_ceil(wgpu::COPY_BUFFER_ALIGNMENT) * wgpu::COPY_BUFFER_ALIGNMENT;
        if !offset.is_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT) || offset + copy > buffer.size() {
            return Err(Error::gpu(
                GpuFailure::Readback,
                format!(
                    "reading bytes {offset}..{} of a {}-byte buffer: out of range or misaligned",
                    offset + bytes,
                    buffer.size()
                ),
            ));
        }
        let staging = self.buffer(
            "staging",
            copy,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        )?;
        self.scoped(
            GpuFailure::Readback,
            "copying to the staging buffer",
            || {
                let mut encoder =
                    self.device
                        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                            label: Some("read back"),
                        });
                encoder.copy_buffer_to_buffer(buffer, offset, &staging, 0, copy);
                self.queue.submit([encoder.finish()]);
            },
        )?;
        let slice = staging.slice(..copy);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|e| wgpu_err(GpuFailure::Readback, "mapping the staging buffer", e))?
            .map_err(|e| wgpu_err(GpuFailure::Readback, "mapping the staging buffer", e))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| wgpu_err(GpuFailure::Readback, "reading the staging buffer", e))?;
            bytemuck::pod_collect_to_vec::<u8, T>(&view[..bytes as usize])
        };
        staging.unmap();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_padded_and_never_empty() {
        assert_eq!(padded_size(0), 16);
        assert_eq!(padded_size(1), 16);
        assert_eq!(padded_size(17), 20);
        assert_eq!(padded_size(64), 64);
    }

    #[test]
    fn adapter_choice_prefers_hardware_then_vulkan_and_auto_never_takes_software() {
        use wgpu::{Backend as B, DeviceType as T};
        let a = |name: &str, device_type, backend| AdapterDesc {
            name: name.into(),
            device_type,
            backend,
            compute: true,
        };
        let lavapipe = a("llvmpipe (LLVM 15.0.6, 256 bits)", T::Cpu, B::Vulkan);
        // Mesa's GL llvmpipe, as GL may report it: not typed Cpu
        let gl_llvmpipe = a("llvmpipe (LLVM 15.0.6, 256 bits)", T::Other, B::Gl);
        let gl_llvmpipe_cpu = a("llvmpipe (LLVM 15.0.6, 256 bits)", T::Cpu, B::Gl);
        let swiftshader = a("SwiftShader Device (Subzero)", T::Other, B::Vulkan);
        let warp = a("Microsoft Basic Render Driver", T::IntegratedGpu, B::Dx12);
        let nv_vk = a("NVIDIA H100 80GB HBM3", T::DiscreteGpu, B::Vulkan);
        let nv_gl = a("NVIDIA H100 80GB HBM3/PCIe/SSE2", T::DiscreteGpu, B::Gl);
        let intel_vk = a("Intel(R) UHD Graphics 630", T::IntegratedGpu, B::Vulkan);
        let intel_gl = a("Mesa Intel(R) UHD Graphics 630", T::IntegratedGpu, B::Gl);
        let mut no_compute = a("NVIDIA old", T::DiscreteGpu, B::Vulkan);
        no_compute.compute = false;
        for d in [
            &lavapipe,
            &gl_llvmpipe,
            &gl_llvmpipe_cpu,
            &swiftshader,
            &warp,
        ] {
            assert!(is_software(&d.name, d.device_type), "{d:?}");
        }
        for d in [&nv_vk, &nv_gl, &intel_vk, &intel_gl] {
            assert!(!is_software(&d.name, d.device_type), "{d:?}");
        }
        // (adapters in enumeration order, pick for --backend gpu, pick for auto)
        let cases: Vec<(
            Vec<&AdapterDesc>,
            Option<&AdapterDesc>,
            Option<&AdapterDesc>,
        )> = vec![
            // the reported case: GL llvmpipe listed first, lavapipe after
            (vec![&gl_llvmpipe, &lavapipe], Some(&lavapipe), None),
            (vec![&gl_llvmpipe_cpu, &lavapipe], Some(&lavapipe), None),
            (vec![&lavapipe, &gl_llvmpipe], Some(&lavapipe), None),
            // only GL software: --backend gpu may take it, auto never
            (vec![&gl_llvmpipe], Some(&gl_llvmpipe), None),
            (vec![&swiftshader, &gl_llvmpipe], Some(&swiftshader), None),
            (vec![&warp], Some(&warp), None),
            // hardware beats software whatever the API
            (vec![&lavapipe, &intel_gl], Some(&intel_gl), Some(&intel_gl)),
            (
                vec![&gl_llvmpipe, &lavapipe, &nv_gl],
                Some(&nv_gl),
                Some(&nv_gl),
            ),
            // Vulkan beats GL on the same hardware
            (vec![&nv_gl, &nv_vk, &lavapipe], Some(&nv_vk), Some(&nv_vk)),
            (vec![&intel_gl, &intel_vk], Some(&intel_vk), Some(&intel_vk)),
            // discrete before integrated under one API
            (vec![&intel_vk, &nv_vk], Some(&nv_vk), Some(&nv_vk)),
            // no compute, no choice
            (vec![&no_compute], None, None),
            (vec![&no_compute, &lavapipe], Some(&lavapipe), None),
            (vec![], None, None),
        ];
        for (list, gpu, auto) in cases {
            let all: Vec<AdapterDesc> = list.iter().map(|d| (*d).clone()).collect();
            let pick = |hw| choose_adapter(&all, hw, None).map(|k| &all[k]);
            assert_eq!(pick(false), gpu, "--backend gpu over {list:?}");
            assert_eq!(pick(true), auto, "auto over {list:?}");
        }
        // a name filter narrows the choice, still never to software for auto
        let all = vec![nv_vk.clone(), lavapipe.clone(), intel_gl.clone()];
        assert_eq!(choose_adapter(&all, false, Some("llvmpipe")), Some(1));
        assert_eq!(choose_adapter(&all, true, Some("llvmpipe")), None);
        assert_eq!(choose_adapter(&all, true, Some("intel")), Some(2));
    }

    #[test]
    fn limits_give_chunk_sizes() {
        let l = ComputeLimits::of(&wgpu::Limits::default());
        assert_eq!(l.max_storage_bytes(), 128 << 20);
        assert_eq!(l.max_storage_elements(1024), 128 << 10);
    }
}
