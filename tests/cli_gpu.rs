//! The GPU backend through the command line: `validate` on a randomised campaign with
//! diverging plants, and what a user sees without any Vulkan adapter.

mod common;

use common::{bin, gpu_required, skip_without_gpu};
use std::process::Command;

/// Hides every Vulkan driver from the loader.
fn without_vulkan(c: &mut Command) -> &mut Command {
    c.env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
}

fn have_adapter() -> bool {
    match edfj_mc::backend::gpu::GpuBackend::new(None) {
        Ok(_) => true,
        Err(e) if !gpu_required() => {
            skip_without_gpu(&e);
            false
        }
        Err(e) => panic!("EDFJ_REQUIRE_GPU is set but the GPU backend cannot start: {e}"),
    }
}

#[test]
fn validate_agrees_on_a_randomised_campaign_with_diverging_plants() {
    if !have_adapter() {
        return;
    }
    let o = bin()
        .args(["validate", "scenarios/paper-mc.toml", "--plants", "64"])
        .args(["--set", "simulation.t_end=0.1", "--set", "simulation.t_settle=0.05"])
        // Ξ̂a gains above ≈ 0.3 diverge within milliseconds: divergence must match too.
        .args([
            "--set",
            "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.0, high = 0.6, shared = true }",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(0),
        "validate failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("all 64 plants agree"), "{stdout}");
}

#[test]
fn validate_agrees_with_a_plant_over_16_lanes() {
    if !have_adapter() {
        return;
    }
    let o = bin()
        .args([
            "validate",
            "scenarios/paper-mc.toml",
            "--plants",
            "8",
            "--gpu-lanes",
            "16",
        ])
        .args([
            "--set",
            "simulation.t_end=0.05",
            "--set",
            "simulation.t_settle=0.02",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(0),
        "validate failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("all 8 plants agree"), "{stdout}");
    assert!(stderr.contains("16 invocation(s) per plant"), "{stderr}");
    // A lane count the kernel does not support is bad input.
    let o = bin()
        .args(["validate", "scenarios/paper.toml", "--gpu-lanes", "3"])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn gpu_without_an_adapter_exits_1_and_says_how_to_get_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = without_vulkan(&mut bin())
        .args([
            "simulate",
            "scenarios/paper.toml",
            "--out",
            out.to_str().unwrap(),
            "--backend",
            "gpu",
        ])
        .args([
            "--set",
            "simulation.t_end=0.01",
            "--set",
            "simulation.t_settle=0.005",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("no Vulkan adapter"), "{stderr}");
    assert!(
        stderr.contains("mesa-vulkan-drivers") && stderr.contains("--backend cpu"),
        "{stderr}"
    );
    assert!(!out.exists());

    // `auto` falls back to the CPU.
    let o = without_vulkan(&mut bin())
        .args([
            "simulate",
            "scenarios/paper.toml",
            "--out",
            out.to_str().unwrap(),
            "--backend",
            "auto",
        ])
        .args([
            "--set",
            "simulation.t_end=0.01",
            "--set",
            "simulation.t_settle=0.005",
        ])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["backend"], "cpu");
}
