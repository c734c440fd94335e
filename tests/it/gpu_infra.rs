//! The wgpu infrastructure: adapters, buffers, kernels, dispatch.
//!
//! Tests that need an adapter fail when the environment variable `CI` is set
//! (CI installs lavapipe, the software Vulkan driver) and print a notice and
//! pass when it is not.
#![cfg(feature = "gpu")]

use platoon::engine::gpu::{self, BindingKind, Gpu};
use platoon::engine::wgsl::WgslFile;

use crate::common;

fn gpu_or_skip(test: &str) -> Option<Gpu> {
    common::adapter_or_skip(test, || Gpu::new(false))
}

const DOUBLE_KERNEL: WgslFile<'static> = WgslFile {
    name: "double_kernel.wgsl",
    text: r#"
struct Params { n: u32, add: u32, _p0: u32, _p1: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs: array<u32>;
@group(0) @binding(2) var<storage, read_write> ys: array<u32>;
// Unused by `double_it`: the layout still has it.
@group(0) @binding(3) var<storage, read_write> spare: array<u32>;

@compute @workgroup_size(1)
fn double_it(@builtin(global_invocation_id) gid: vec3<u32>,
             @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 1u;
    if (i >= params.n) {
        return;
    }
    ys[i] = 2u * xs[i] + params.add + i;
}

@compute @workgroup_size(32)
fn fill_spare(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x < arrayLength(&spare)) {
        spare[gid.x] = 7u;
    }
}
"#,
};

#[test]
fn list_devices_finds_an_adapter_under_ci() {
    let devices = gpu::list_devices().expect("list_devices");
    for d in &devices {
        eprintln!("adapter: {d:?}");
        assert!(!d.name.is_empty() && !d.backend.is_empty(), "{d:?}");
        // software: typed Cpu, or a known software rasteriser's name (GL llvmpipe)
        if d.device_type == "Cpu" || d.name.to_lowercase().contains("llvmpipe") {
            assert!(!d.hardware, "{d:?}");
        }
    }
    if common::ci() {
        assert!(!devices.is_empty(), "CI is set but no adapter was found");
    }
}

#[test]
fn select_adapter_finds_a_listed_adapter() {
    match gpu::select_adapter(false) {
        Ok(adapter) => {
            let info = gpu::DeviceInfo::from(&adapter.get_info());
            let listed = gpu::list_devices().unwrap();
            assert!(
                listed
                    .iter()
                    .any(|d| d.name == info.name && d.backend == info.backend),
                "{info:?} not in {listed:?}"
            );
        }
        Err(e) if common::ci() => panic!("CI is set but select_adapter(false) failed: {e}"),
        Err(e) => {
            assert!(e.to_string().starts_with("no GPU adapter found"), "{e}");
            eprintln!("skipped: {e}");
        }
    }
}

#[test]
fn requiring_hardware_never_gives_a_software_adapter() {
    match gpu::select_adapter(true) {
        Ok(adapter) => {
            let info = adapter.get_info();
            assert_ne!(info.device_type, wgpu::DeviceType::Cpu, "{info:?}");
            assert!(!gpu::is_software(&info.name, info.device_type), "{info:?}");
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.starts_with("no GPU adapter found (hardware required)"),
                "{msg}"
            );
            assert_eq!(e.exit_code(), 1);
        }
    }
}

#[test]
fn limits_are_reported_for_chunking() {
    let Some(gpu) = gpu_or_skip("limits_are_reported_for_chunking") else {
        return;
    };
    let l = *gpu.limits();
    eprintln!("{}: {l:?}", gpu.info().name);
    assert!(l.max_storage_buffer_binding_size >= 1 << 20, "{l:?}");
    assert!(l.max_buffer_size >= l.max_storage_bytes(), "{l:?}");
    assert!(l.max_compute_workgroups_per_dimension >= 1 << 10, "{l:?}");
    assert_eq!(l.max_storage_elements(4), l.max_storage_bytes() / 4);
    // Too large a buffer is an error, not an allocation attempt or a panic.
    let err = gpu
        .storage_buffer_zeroed("too big", l.max_storage_buffer_binding_size + 4)
        .unwrap_err();
    assert!(
        err.to_string().contains("max_storage_buffer_binding_size"),
        "{err}"
    );
}

#[test]
fn buffer_round_trip() {
    let Some(gpu) = gpu_or_skip("buffer_round_trip") else {
        return;
    };
    let data: Vec<u32> = (0..10_000u32)
        .map(|i| i.wrapping_mul(0x9E37_79B9))
        .collect();
    let buf = gpu.storage_buffer("data", &data).unwrap();
    assert_eq!(gpu.read_buffer::<u32>(&buf, data.len()).unwrap(), data);
    assert_eq!(
        gpu.read_buffer_range::<u32>(&buf, 1234, 100).unwrap(),
        &data[1234..1334]
    );
    gpu.write_buffer(&buf, 8, &[1u32, 2, 3]).unwrap();
    assert_eq!(
        gpu.read_buffer::<u32>(&buf, 6).unwrap(),
        [data[0], data[1], 1, 2, 3, data[5]]
    );
    let floats: Vec<f32> = (0..257).map(|i| i as f32 * -0.37).collect();
    let fbuf = gpu.storage_buffer("floats", &floats).unwrap();
    let back: Vec<f32> = gpu.read_buffer(&fbuf, floats.len()).unwrap();
    assert!(back
        .iter()
        .zip(&floats)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // Sizes that are not a multiple of 4 bytes are padded.
    let bytes = gpu.storage_buffer("bytes", &[1u8, 2, 3, 4, 5]).unwrap();
    assert_eq!(gpu.read_buffer::<u8>(&bytes, 5).unwrap(), [1, 2, 3, 4, 5]);
    assert!(gpu.read_buffer::<u32>(&buf, data.len() + 1).is_err());
    assert!(gpu.write_buffer(&buf, 2, &[1u32]).is_err());
}

#[test]
fn a_kernel_runs_over_a_2d_grid() {
    let Some(gpu) = gpu_or_skip("a_kernel_runs_over_a_2d_grid") else {
        return;
    };
    let program = gpu.compile("double", &[DOUBLE_KERNEL]).unwrap();
    assert_eq!(program.entry_points(), ["double_it", "fill_spare"]);
    let kernel = gpu.kernel(&program, "double_it").unwrap();
    assert_eq!(kernel.workgroup_size, [1, 1, 1]);
    let kinds: Vec<BindingKind> = kernel.bindings.iter().map(|b| b.kind).collect();
    assert_eq!(
        kinds,
        [
            BindingKind::Uniform,
            BindingKind::StorageRead,
            BindingKind::StorageReadWrite,
            BindingKind::StorageReadWrite
        ]
    );

    // More workgroups than one dimension allows: spread over y.
    let max = u64::from(gpu.limits().max_compute_workgroups_per_dimension);
    let n = (max + 1000) as usize;
    let grid = gpu.dispatch_size_1d(&kernel, n as u64).unwrap();
    assert_eq!(grid, [max as u32, 2, 1]);
    let xs: Vec<u32> = (0..n as u32).map(|i| i ^ 0x5555).collect();
    let params = gpu.uniform_buffer("params", &[n as u32, 11, 0, 0]).unwrap();
    let xb = gpu.storage_buffer("xs", &xs).unwrap();
    let yb = gpu.storage_buffer_zeroed("ys", 4 * n as u64).unwrap();
    let spare = gpu.storage_buffer_zeroed("spare", 4 * 64).unwrap();
    gpu.dispatch(&kernel, &[&params, &xb, &yb, &spare], grid)
        .unwrap();
    let ys: Vec<u32> = gpu.read_buffer(&yb, n).unwrap();
    for (i, (x, y)) in xs.iter().zip(&ys).enumerate() {
        assert_eq!(*y, 2 * x + 11 + i as u32, "item {i}");
    }

    let fill = gpu.kernel(&program, "fill_spare").unwrap();
    assert_eq!(gpu.dispatch_size_1d(&fill, 64).unwrap(), [2, 1, 1]);
    gpu.dispatch(&fill, &[&params, &xb, &yb, &spare], [2, 1, 1])
        .unwrap();
    assert_eq!(gpu.read_buffer::<u32>(&spare, 64).unwrap(), vec![7u32; 64]);
}

#[test]
fn misuse_is_an_error_not_a_panic() {
    let Some(gpu) = gpu_or_skip("misuse_is_an_error_not_a_panic") else {
        return;
    };
    let program = gpu.compile("double", &[DOUBLE_KERNEL]).unwrap();
    let err = gpu.kernel(&program, "no_such_entry").unwrap_err();
    assert!(err.to_string().contains("double_it"), "{err}");
    let kernel = gpu.kernel(&program, "double_it").unwrap();
    let b = gpu.storage_buffer("b", &[0u32; 16]).unwrap();
    let err = gpu.dispatch(&kernel, &[&b, &b], [1, 1, 1]).unwrap_err();
    assert!(
        err.to_string().contains("2 buffers given for 4 bindings"),
        "{err}"
    );
    let too_many = gpu.limits().max_compute_workgroups_per_dimension + 1;
    let params = gpu.uniform_buffer("params", &[0u32; 4]).unwrap();
    assert!(gpu
        .dispatch(&kernel, &[&params, &b, &b, &b], [too_many, 1, 1])
        .is_err());
    // A storage buffer where the uniform goes: caught by wgpu's validation
    // inside an error scope.
    let err = gpu
        .dispatch(&kernel, &[&b, &b, &b, &b], [1, 1, 1])
        .unwrap_err();
    assert!(err.to_string().starts_with("dispatching"), "{err}");
    let err = gpu
        .compile(
            "broken",
            &[WgslFile {
                name: "broken.wgsl",
                text: "@compute @workgroup_size(1)\nfn main() {\n    let x: u32 = 1.5;\n}\n",
            }],
        )
        .unwrap_err();
    assert!(err.to_string().starts_with("broken.wgsl:3:"), "{err}");
    // The device still works after the errors.
    let ok = gpu.storage_buffer("ok", &[5u32, 6]).unwrap();
    assert_eq!(gpu.read_buffer::<u32>(&ok, 2).unwrap(), [5, 6]);
}
