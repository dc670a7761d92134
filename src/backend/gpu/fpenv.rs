//! Flush-to-zero for the compute threads of a CPU Vulkan driver (lavapipe).
//!
//! f32 subnormals cost x86 a microcode assist per operation, and the kernel's network
//! weights and memories settle in or near the subnormal range (docs/performance.md).
//! lavapipe runs compute shaders on a thread pool that it creates when the device is
//! created (Mesa 22.3: `lvp_CreateDevice` → the queue's gallium context →
//! `llvmpipe_screen_late_init` → `lp_cs_tpool_create`), and its workers never set the
//! floating-point mode (its rasterizer threads do). A new thread starts with a copy of its
//! creator's floating-point environment (POSIX; on Linux x86-64 `clone` copies MXCSR). So
//! [`FlushNewThreads`] sets MXCSR's flush-to-zero and denormals-are-zero bits on the
//! calling thread for the duration of `request_device` on a CPU adapter and restores the
//! saved word when dropped: the driver's workers are born flushing, and nothing else is.
//!
//! The mode is verified, not assumed: [`device_flushes`] runs `shaders/ftz_probe.wgsl`
//! (a subnormal square in every one of many workgroups) on the new device, and only when
//! every result comes back flushed does the backend use the plain kernel on the CPU
//! device; otherwise (another driver or Mesa version that creates its threads elsewhere,
//! another architecture) it keeps the flushed-weights variant (`Variant::flush`).
//!
//! What this changes and what it risks: MXCSR is per thread, so no other thread of the
//! process changes mode. Inside the scope the calling thread runs wgpu's and the driver's
//! device creation; Rust (and C) compilers assume the default floating-point environment,
//! so formally this code runs outside their model; but device creation does no floating-point
//! work that we know of that could produce or read a subnormal (which is all the mode
//! changes), and the asm blocks are ordinary memory barriers with no Rust floating-point
//! operation of ours between them. The CPU backend's
//! threads (rayon) are created elsewhere and keep IEEE mode; the saved word is restored on
//! every path out, a panic included (`Drop`). The driver's compute threads then flush f32
//! subnormals to zero, as many hardware GPUs do: the kernel's results differ from
//! IEEE ones only where a value underflows, and the GPU validation (tests/gpu_validation.rs,
//! against the CPU reference) covers that.

/// MXCSR's flush-to-zero bit (results that would be subnormal become 0).
pub const MXCSR_FTZ: u32 = 1 << 15;
/// MXCSR's denormals-are-zero bit (subnormal operands read as 0).
pub const MXCSR_DAZ: u32 = 1 << 6;

/// The calling thread's MXCSR (0 on architectures without one).
pub fn mxcsr() -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        let mut v = 0u32;
        // SAFETY: stmxcsr stores the 32-bit control word into `v`, which we own.
        unsafe {
            std::arch::asm!("stmxcsr [{}]", in(reg) &mut v as *mut u32, options(nostack, preserves_flags));
        }
        v
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        0
    }
}

#[cfg(target_arch = "x86_64")]
fn set_mxcsr(v: u32) {
    // SAFETY: ldmxcsr loads a control word read from `v`; only the caller's own values
    // (the saved word, or it with FTZ|DAZ added) are ever loaded, none with reserved bits.
    unsafe {
        std::arch::asm!("ldmxcsr [{}]", in(reg) &v as *const u32, options(nostack, preserves_flags, readonly));
    }
}

/// While alive, the calling thread (and every thread it creates) flushes f32/f64
/// subnormals to zero; dropping it restores the calling thread's previous MXCSR.
pub struct FlushNewThreads {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushNewThreads {
    /// Sets FTZ and DAZ on the calling thread.
    #[allow(clippy::new_without_default)]
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let saved = mxcsr();
            set_mxcsr(saved | MXCSR_FTZ | MXCSR_DAZ);
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Self {}
        }
    }
}

impl Drop for FlushNewThreads {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        set_mxcsr(self.saved);
    }
}

/// `shaders/ftz_probe.wgsl`.
pub const PROBE: &str = include_str!("../../../shaders/ftz_probe.wgsl");

/// The probe's input, 2^-70: its square 2^-140 is an f32 subnormal.
pub const PROBE_INPUT: f32 = 1.0 / (1u128 << 70) as f32;

/// Workgroups of the probe (one invocation each; many more than a CPU driver has threads,
/// so that every thread runs some).
pub const PROBE_WORKGROUPS: u32 = 256;

/// Runs the probe on `device`: true when every invocation flushed the subnormal square to
/// zero (the driver's compute threads run in flush-to-zero mode), false when any kept it.
pub fn device_flushes(device: &wgpu::Device, queue: &wgpu::Queue) -> Result<bool, String> {
    use wgpu::util::DeviceExt;
    use wgpu::BufferUsages as U;
    let n = PROBE_WORKGROUPS as usize;
    let bytes = (n * std::mem::size_of::<f32>()) as u64;
    let label = Some("edfj flush-to-zero probe");
    let buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label,
        contents: bytemuck::cast_slice(&vec![PROBE_INPUT; n]),
        usage: U::STORAGE | U::COPY_SRC,
    });
    let rb = device.create_buffer(&wgpu::BufferDescriptor {
        label,
        size: bytes,
        usage: U::MAP_READ | U::COPY_DST,
        mapped_at_creation: false,
    });
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label,
        source: wgpu::ShaderSource::Wgsl(PROBE.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label,
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: buf.as_entire_binding(),
        }],
    });
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(PROBE_WORKGROUPS, 1, 1);
    }
    enc.copy_buffer_to_buffer(&buf, 0, &rb, 0, bytes);
    let idx = queue.submit([enc.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    rb.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(idx),
            timeout: None,
        })
        .map_err(|e| format!("waiting for the probe: {e}"))?;
    rx.recv()
        .map_err(|e| format!("probe callback lost: {e}"))?
        .map_err(|e| format!("mapping the probe: {e}"))?;
    let out: Vec<f32> = {
        let view = rb
            .slice(..)
            .get_mapped_range()
            .map_err(|e| format!("reading the probe: {e}"))?;
        bytemuck::pod_collect_to_vec(&view[..])
    };
    rb.unmap();
    Ok(out.iter().all(|&v| v == 0.0))
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn probe_input_squares_to_a_subnormal() {
        let sq = PROBE_INPUT * PROBE_INPUT;
        assert!(sq > 0.0 && sq < f32::MIN_POSITIVE, "{sq:e}");
    }

    #[test]
    fn threads_created_in_the_scope_flush_and_the_caller_is_restored() {
        let before = mxcsr();
        assert_eq!(
            before & (MXCSR_FTZ | MXCSR_DAZ),
            0,
            "Rust threads start in IEEE mode"
        );
        let worker = {
            let _g = FlushNewThreads::new();
            assert_ne!(mxcsr() & MXCSR_FTZ, 0);
            std::thread::spawn(|| {
                let tiny = std::hint::black_box(f32::MIN_POSITIVE);
                let half = std::hint::black_box(0.5f32);
                (mxcsr(), tiny * half)
            })
        };
        assert_eq!(mxcsr(), before, "the calling thread's MXCSR is restored");
        let (m, product) = worker.join().unwrap();
        assert_eq!(m & (MXCSR_FTZ | MXCSR_DAZ), MXCSR_FTZ | MXCSR_DAZ);
        assert_eq!(
            product, 0.0,
            "a subnormal result is flushed in the new thread"
        );
        let ieee = std::thread::spawn(|| {
            std::hint::black_box(f32::MIN_POSITIVE) * std::hint::black_box(0.5f32)
        })
        .join()
        .unwrap();
        assert!(
            ieee > 0.0,
            "a thread created after the scope keeps subnormals"
        );
    }
}
