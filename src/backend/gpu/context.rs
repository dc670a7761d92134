//! Adapter choice, device creation with explicit limits, and the translation of wgpu
//! failures (no adapter, device lost, out of memory, validation) into [`BackendError`]s
//! that say what to do.

use crate::backend::BackendError;
use std::sync::{Arc, Mutex};

/// What to tell a user without a usable adapter.
pub const NO_ADAPTER_HELP: &str = "install a Vulkan driver for your GPU, or \
    mesa-vulkan-drivers and libvulkan1 for a CPU Vulkan device (lavapipe), or use --backend cpu";

/// A device, its queue and what is known about the adapter.
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter's description.
    pub info: wgpu::AdapterInfo,
    /// The limits the device was created with.
    pub limits: wgpu::Limits,
    /// True for a CPU device whose compute threads were verified to flush f32 subnormals
    /// to zero (created under [`super::fpenv::FlushNewThreads`], checked by
    /// [`super::fpenv::device_flushes`]): the kernel then needs no flushed weights.
    pub flushes_subnormals: bool,
    lost: Arc<Mutex<Option<String>>>,
    uncaptured: Arc<Mutex<Option<String>>>,
}

/// Preference order of device types: discrete, integrated, virtual, CPU, other.
fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// Cap on the storage binding and buffer sizes requested (the chunk size follows).
const MAX_BINDING: u64 = 1 << 30;

impl GpuContext {
    /// Picks an adapter (by case-insensitive name substring when given, else the best
    /// type) and creates a device on it.
    pub fn new(adapter_name: Option<&str>) -> Result<Self, BackendError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        let names: Vec<String> = adapters
            .iter()
            .map(|a| {
                let i = a.get_info();
                format!("{} ({:?})", i.name, i.device_type)
            })
            .collect();
        if adapters.is_empty() {
            return Err(BackendError::NoAdapter(format!(
                "no Vulkan adapter; {NO_ADAPTER_HELP}"
            )));
        }
        if let Some(want) = adapter_name {
            let w = want.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&w));
            if adapters.is_empty() {
                return Err(BackendError::NoAdapter(format!(
                    "no adapter name contains `{want}`; available: {}",
                    names.join(", ")
                )));
            }
        }
        adapters.sort_by_key(|a| rank(a.get_info().device_type));
        let adapter = adapters.remove(0);
        let info = adapter.get_info();
        let al = adapter.limits();
        // The adapter's own limits (workgroup storage, invocations per workgroup, storage
        // buffers per stage, …) rather than wgpu's portable defaults; only the binding and
        // buffer sizes are capped (the chunk size follows from them).
        let mut limits = al.clone();
        limits.max_storage_buffer_binding_size =
            al.max_storage_buffer_binding_size.min(MAX_BINDING);
        limits.max_buffer_size = al.max_buffer_size.min(MAX_BINDING);
        let storage = super::kernel::BINDINGS as u32 - 3;
        if al.max_storage_buffers_per_shader_stage < storage
            || al.max_uniform_buffers_per_shader_stage < 2
            || al.max_compute_invocations_per_workgroup < super::kernel::WG_SIZE as u32
            || al.max_compute_workgroup_size_x < super::kernel::WG_SIZE as u32
        {
            return Err(BackendError::NoAdapter(format!(
                "{} lacks {storage} storage and 2 uniform buffers per stage or {} invocations \
                 per workgroup; {NO_ADAPTER_HELP}",
                info.name,
                super::kernel::WG_SIZE
            )));
        }
        // A CPU driver's compute threads are created with the device and inherit the
        // flush-to-zero mode set here (see fpenv.rs); the mode is restored right after, and
        // the probe below checks that the threads flush.
        let flush =
            (info.device_type == wgpu::DeviceType::Cpu).then(super::fpenv::FlushNewThreads::new);
        let created = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("edfj-mc"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: Default::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: Default::default(),
        }));
        let guarded = flush.is_some();
        drop(flush);
        let (device, queue) = created.map_err(|e| {
            BackendError::NoAdapter(format!(
                "cannot open a device on {}: {e}; {NO_ADAPTER_HELP}",
                info.name
            ))
        })?;
        // Where the probe cannot run, the flushed-weights kernel is the safe choice.
        let flushes_subnormals =
            guarded && super::fpenv::device_flushes(&device, &queue).unwrap_or(false);
        let lost = Arc::new(Mutex::new(None));
        let l2 = lost.clone();
        device.set_device_lost_callback(move |reason, msg| {
            *l2.lock().unwrap() = Some(format!("{reason:?}: {msg}"));
        });
        let uncaptured = Arc::new(Mutex::new(None));
        let u2 = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut g = u2.lock().unwrap();
            if g.is_none() {
                *g = Some(e.to_string());
            }
        }));
        Ok(Self {
            device,
            queue,
            info,
            limits,
            flushes_subnormals,
            lost,
            uncaptured,
        })
    }

    /// The adapter, its backend and driver, in words (for manifest.json).
    pub fn describe(&self) -> String {
        let i = &self.info;
        format!(
            "{} ({:?}, {:?}, driver {} {}, vendor 0x{:04x} device 0x{:04x})",
            i.name, i.backend, i.device_type, i.driver, i.driver_info, i.vendor, i.device
        )
    }

    /// True for a CPU implementation (lavapipe, SwiftShader).
    pub fn is_cpu(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// A pending device loss or uncaptured error, as a [`BackendError`].
    pub fn check(&self) -> Result<(), BackendError> {
        if let Some(m) = self.lost.lock().unwrap().clone() {
            return Err(BackendError::DeviceLost(format!(
                "{m}; a driver watchdog or reset may have fired: retry with a smaller \
                 chunk (fewer plants or steps per dispatch), or use --backend cpu"
            )));
        }
        if let Some(m) = self.uncaptured.lock().unwrap().take() {
            return Err(classify(&m));
        }
        Ok(())
    }

    /// Waits for all submitted work, then reports any loss or error.
    pub fn wait(&self, idx: Option<wgpu::SubmissionIndex>) -> Result<(), BackendError> {
        let r = self.device.poll(wgpu::PollType::Wait {
            submission_index: idx,
            timeout: None,
        });
        self.check()?;
        r.map(|_| ())
            .map_err(|e| BackendError::Gpu(format!("waiting for the device: {e}")))
    }

    /// Runs `f` inside out-of-memory and validation error scopes.
    pub fn scoped<R>(&self, what: &str, f: impl FnOnce() -> R) -> Result<R, BackendError> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let r = f();
        let v = pollster::block_on(val.pop());
        let o = pollster::block_on(oom.pop());
        if let Some(e) = o {
            return Err(BackendError::OutOfMemory(format!(
                "{what}: {e}; run fewer plants per chunk (GpuConfig::max_chunk) or use \
                 --backend cpu"
            )));
        }
        if let Some(e) = v {
            return Err(BackendError::Gpu(format!("{what}: {e}")));
        }
        self.check()?;
        Ok(r)
    }
}

fn classify(m: &str) -> BackendError {
    if m.to_lowercase().contains("out of memory") {
        BackendError::OutOfMemory(format!(
            "{m}; run fewer plants per chunk or use --backend cpu"
        ))
    } else {
        BackendError::Gpu(m.to_string())
    }
}
