//! burn's wgpu backend against its CPU backend on the operations and networks the project
//! trains with (`--features gpu`; run on SwiftShader without a GPU, see crates/ug-cli/tests/gpu.rs).
#![cfg(feature = "gpu")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::tensor::{Device, DeviceKind, Int, Tensor, TensorData};
use ug_models::burn;
use ug_models::fk::TensorFk;

const SWIFTSHADER: &str = "/usr/lib/chromium/vk_swiftshader_icd.json";

/// Whether a Vulkan device can be reached (the loader and a driver); without one the tests skip
/// with a printed reason, or fail when `UNIGESTURE_REQUIRE_GPU` is set.
fn have_gpu() -> bool {
    let loader =
        ["/lib/x86_64-linux-gnu/libvulkan.so.1", "/usr/lib/x86_64-linux-gnu/libvulkan.so.1", "/usr/lib/libvulkan.so.1"];
    let icds = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d"];
    let driver = std::env::var_os("VK_ICD_FILENAMES").is_some()
        || std::path::Path::new(SWIFTSHADER).is_file()
        || icds.iter().any(|d| std::fs::read_dir(d).is_ok_and(|mut e| e.next().is_some()));
    let found = loader.iter().any(|p| std::path::Path::new(p).exists()) && driver;
    if !found {
        assert!(std::env::var_os("UNIGESTURE_REQUIRE_GPU").is_none(), "no Vulkan loader or driver");
        println!("skipped: no Vulkan loader (libvulkan.so.1) or driver");
    }
    found
}

fn gpu() -> Device {
    if std::env::var_os("VK_ICD_FILENAMES").is_none() && std::path::Path::new(SWIFTSHADER).is_file() {
        // SAFETY: set before the first device is opened; the tests that read it run after.
        #[allow(unsafe_code)]
        unsafe {
            std::env::set_var("VK_ICD_FILENAMES", SWIFTSHADER);
        }
    }
    Device::wgpu(DeviceKind::DefaultDevice)
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn close(name: &str, a: &[f32], b: &[f32], tol: f32) {
    assert_eq!(a.len(), b.len(), "{name}");
    let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs() / x.abs().max(1.0)).fold(0.0f32, f32::max);
    println!("{name}: {worst:.2e}");
    if std::env::var_os("GPU_OPS_ALL").is_none() {
        assert!(worst <= tol, "{name}: {worst} (cpu {:?} gpu {:?})", &a[..a.len().min(6)], &b[..b.len().min(6)]);
    }
}

fn data(n: usize, seed: u32) -> Vec<f32> {
    (0..n).map(|i| ((i as u32 * 2654435761 ^ seed) % 1000) as f32 / 500.0 - 1.0).collect()
}

#[test]
fn elementary_operations_match_the_cpu() {
    if !have_gpu() {
        return;
    }
    let (cpu, gpu) = (Device::flex(), gpu());
    let on = |d: &Device, shape: [usize; 4], seed| {
        Tensor::<4>::from_data(TensorData::new(data(shape.iter().product(), seed), shape), d)
    };
    let idx = |d: &Device| Tensor::<1, Int>::from_data(TensorData::new(vec![2i64, 0, 1, 2], [4]), d);
    let both = |f: &dyn Fn(&Device) -> Tensor<4>| (values(f(&cpu)), values(f(&gpu)));
    let (a, b) = both(&|d| on(d, [2, 3, 4, 5], 1));
    close("from_data", &a, &b, 0.0);
    let (a, b) = both(&|d| on(d, [2, 3, 3, 5], 1).select(2, idx(d)));
    close("select", &a, &b, 0.0);
    // Products of the shapes forward kinematics and the networks use, broadcast and not.
    for n in [1, 3, 4, 7, 9, 16, 33] {
        let (a, b) = both(&|d| on(d, [1, 1, n, n], 2).matmul(on(d, [2, 5, n, 3], 3)));
        close(&format!("broadcast matmul {n}×{n} · {n}×3"), &a, &b, 1e-5);
        let (a, b) = both(&|d| on(d, [2, 3, 5, n], 2).matmul(on(d, [2, 3, n, 6], 3)));
        close(&format!("batched matmul 5×{n} · {n}×6"), &a, &b, 1e-5);
    }
    let (a, b) = both(&|d| on(d, [1, 1, 64, 96], 2).matmul(on(d, [1, 1, 96, 48], 3)));
    close("matmul 64×96 · 96×48", &a, &b, 1e-4);
    let (a, b) = both(&|d| on(d, [2, 5, 4, 3], 4) + on(d, [2, 5, 1, 3], 5));
    close("broadcast add", &a, &b, 1e-6);
    let (a, b) = both(&|d| on(d, [2, 3, 4, 5], 1).permute([3, 0, 1, 2]).narrow(0, 1, 2));
    close("permute narrow", &a, &b, 0.0);
    let (a, b) = both(&|d| Tensor::cat(vec![on(d, [2, 3, 1, 5], 1), on(d, [2, 3, 2, 5], 2)], 2));
    close("cat", &a, &b, 0.0);
    let (a, b) = both(&|d| {
        Tensor::stack::<4>(
            vec![on(d, [2, 3, 4, 5], 1).reshape([2, 3, 20]), on(d, [2, 3, 4, 5], 2).reshape([2, 3, 20])],
            3,
        )
    });
    close("stack", &a, &b, 0.0);
    let (a, b) = both(&|d| on(d, [2, 3, 4, 5], 1).square().sum_dim(0).add_scalar(1e-8).sqrt());
    close("sum_dim sqrt", &a, &b, 1e-6);
    let (a, b) = both(&|d| on(d, [2, 3, 4, 5], 1).swap_dims(1, 2).reshape([2, 4, 15]).unsqueeze_dim::<4>(2));
    close("swap reshape", &a, &b, 0.0);
}

#[test]
fn forward_kinematics_matches_the_cpu() {
    if !have_gpu() {
        return;
    }
    let (cpu, gpu) = (Device::flex(), gpu());
    let parents = [-1i64, 0, 1, 2, 1, 4, 0, 6];
    let offsets: Vec<[f64; 3]> = (0..8).map(|j| [0.1 * j as f64, 1.0, -0.2 * j as f64]).collect();
    let fk = TensorFk::new(&parents, &offsets);
    let (b, t, c) = (2, 5, 4 * 7 + 3);
    let motion = |d: &Device| Tensor::<3>::from_data(TensorData::new(data(b * c * t, 7), [b, c, t]), d);
    let (x, y) = (fk.forward(motion(&cpu)), fk.forward(motion(&gpu)));
    close("fk local", &values(x.local), &values(y.local), 1e-5);
    close("fk global", &values(x.global), &values(y.global), 1e-5);
    close("fk root-relative", &values(x.root_relative), &values(y.root_relative), 1e-5);
}
