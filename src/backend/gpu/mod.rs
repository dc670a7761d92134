//! The GPU backend: the closed loop of [`crate::sim`] in WGSL (f32), one invocation per
//! plant, on a wgpu Vulkan device.
//!
//! - [`context`]: adapter choice (discrete, integrated, then CPU Vulkan), device limits,
//!   typed errors.
//! - [`pack`]: per-plant parameters flattened from `ClosedLoop::<f32>`, and the layouts of
//!   the accumulator, status and trace buffers.
//! - [`kernel`]: the WGSL pieces in `shaders/`, the generated header, the pipeline.
//!
//! A chunk of plants lives on the device in structure-of-arrays storage buffers (state,
//! memories, metric accumulators, status) across dispatches. Each dispatch advances every
//! running plant by a bounded number of samples, so no dispatch runs long enough for a
//! driver watchdog; plants are processed in device-sized chunks, so any number of plants
//! runs in bounded memory. Only metrics (and, for a traced run, the decimated trace and
//! the final state) are read back.
//!
//! Plants in a chunk may differ in every parameter, including dt, T and t_settle (the
//! kernel reads them per plant; the chunk runs as many dispatches as its longest plant
//! needs). Unsupported: more than [`pack::MAX_DIST`] disturbance windows, or 2^24 steps
//! or more. The device integrates in f32 only: Vulkan offers no 64-bit exp, sin or cos, and
//! f64 arithmetic is slow or absent on most GPUs.

pub mod context;
pub mod kernel;
pub mod pack;

use super::{Backend, BackendError, Precision};
use crate::layout::{OFF_GHAT, STATE_LEN};
use crate::model::params::RunParams;
use crate::sim::metrics::RunMetrics;
use crate::sim::run::{RunOutput, TraceRow};
use context::GpuContext;
use kernel::{Kernel, WG_SIZE};
use pack::*;
use std::sync::Mutex;

/// Sizes of the work the backend hands the device at once.
#[derive(Clone, Debug)]
pub struct GpuConfig {
    /// Most plants per device chunk (also capped by the storage binding size and the
    /// dispatch limit).
    pub max_chunk: usize,
    /// Target plant-steps per dispatch: steps per dispatch = this / plants in the chunk,
    /// within [1, `max_steps_per_dispatch`].
    pub plant_steps_per_dispatch: usize,
    /// Most steps one dispatch advances a plant by.
    pub max_steps_per_dispatch: usize,
}

impl GpuConfig {
    /// Defaults for a real GPU (a dispatch of about 4·10^6 plant-steps, well under 0.1 s on
    /// a current discrete GPU) or for a CPU Vulkan device. llvmpipe (Mesa's lavapipe) caps
    /// the loop iterations of one shader invocation at 65535 in all (its gallivm loop
    /// limiter) and silently leaves the loops beyond; one sample costs about 3300 of them,
    /// so a CPU device advances a plant by 12 samples per dispatch. The kernel's canary
    /// loop turns a cut into an error rather than a wrong result.
    pub fn for_device(cpu: bool) -> Self {
        if cpu {
            Self {
                max_chunk: 1 << 14,
                plant_steps_per_dispatch: 1 << 24,
                max_steps_per_dispatch: 12,
            }
        } else {
            Self {
                max_chunk: 1 << 16,
                plant_steps_per_dispatch: 1 << 22,
                max_steps_per_dispatch: 2048,
            }
        }
    }
}

/// Device buffers of a chunk of up to `cap` plants.
struct Buffers {
    cap: usize,
    uniform: wgpu::Buffer,
    params: wgpu::Buffer,
    iparams: wgpu::Buffer,
    state: wgpu::Buffer,
    mem: wgpu::Buffer,
    acc: wgpu::Buffer,
    stat: wgpu::Buffer,
    /// A one-row trace buffer bound when no trace is recorded.
    no_trace: wgpu::Buffer,
}

/// What one device chunk returns.
struct ChunkOut {
    metrics: Vec<RunMetrics>,
    trace: Vec<f32>,
    state0: Vec<f32>,
}

/// The GPU backend.
pub struct GpuBackend {
    ctx: GpuContext,
    kernel: Kernel,
    cfg: GpuConfig,
    bufs: Mutex<Option<Buffers>>,
}

const F: u64 = 4;
/// Words of the `Dispatch` uniform (common.wgsl), padded to 32 bytes.
const UNIFORM_WORDS: usize = 8;
/// Trip count of the kernel's canary loop (a uniform, so that no compiler unrolls it).
const CANARY_ITERS: u32 = 2;

impl GpuBackend {
    /// Opens the adapter whose name contains `adapter_name` (case-insensitive), or the best
    /// one (discrete GPU, then integrated, then a CPU Vulkan device), and compiles the
    /// kernel.
    pub fn new(adapter_name: Option<&str>) -> Result<Self, BackendError> {
        let ctx = GpuContext::new(adapter_name)?;
        let cfg = GpuConfig::for_device(ctx.is_cpu());
        Self::with_config(ctx, cfg)
    }

    /// As [`GpuBackend::new`] with explicit work sizes.
    pub fn with_config(ctx: GpuContext, cfg: GpuConfig) -> Result<Self, BackendError> {
        let kernel = ctx.scoped("compiling the kernel", || Kernel::new(&ctx.device))?;
        Ok(Self {
            ctx,
            kernel,
            cfg,
            bufs: Mutex::new(None),
        })
    }

    /// The device context.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The work sizes in use.
    pub fn config(&self) -> &GpuConfig {
        &self.cfg
    }

    /// Plants per device chunk under `cfg`.
    pub fn chunk_capacity(&self, cfg: &GpuConfig) -> usize {
        let per_plant = (STATE_LEN as u64) * F;
        let by_binding = (self.ctx.limits.max_storage_buffer_binding_size / per_plant) as usize;
        let by_dispatch = self.ctx.limits.max_compute_workgroups_per_dimension as usize * WG_SIZE;
        cfg.max_chunk.min(by_binding).min(by_dispatch).max(1)
    }

    /// [`Backend::run_chunk`] with explicit work sizes (results do not depend on them).
    pub fn run_chunk_with(
        &self,
        plants: &[RunParams],
        cfg: &GpuConfig,
    ) -> Result<Vec<RunMetrics>, BackendError> {
        let mut out = Vec::with_capacity(plants.len());
        for chunk in plants.chunks(self.chunk_capacity(cfg)) {
            out.extend(self.run_device_chunk(chunk, None, cfg)?.metrics);
        }
        Ok(out)
    }

    fn buffer(&self, label: &str, words: usize, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (words.max(1) as u64) * F,
            usage,
            mapped_at_creation: false,
        })
    }

    fn make_buffers(&self, cap: usize) -> Result<Buffers, BackendError> {
        use wgpu::BufferUsages as U;
        let st = U::STORAGE | U::COPY_DST | U::COPY_SRC;
        self.ctx
            .scoped(&format!("allocating buffers for {cap} plants"), || {
                Buffers {
                    cap,
                    uniform: self.buffer("dispatch", UNIFORM_WORDS, U::UNIFORM | U::COPY_DST),
                    params: self.buffer("params", PARAM_LEN * cap, st),
                    iparams: self.buffer("iparams", IPARAM_LEN * cap, st),
                    state: self.buffer("state", STATE_LEN * cap, st),
                    mem: self.buffer("memory", crate::layout::MEM_LEN * cap, st),
                    acc: self.buffer("acc", ACC_LEN * cap, st),
                    stat: self.buffer("status", ST_LEN * cap, st),
                    no_trace: self.buffer("no trace", TRACE_ROW_LEN, st),
                }
            })
    }

    /// Runs one device chunk (`plants.len() <= chunk_capacity()`); with `trace =
    /// Some((every, rows))` (one plant) it records the trace and reads back the state.
    fn run_device_chunk(
        &self,
        plants: &[RunParams],
        trace: Option<(usize, usize)>,
        cfg: &GpuConfig,
    ) -> Result<ChunkOut, BackendError> {
        use wgpu::BufferUsages as U;
        let n = plants.len();
        let packed = pack_chunk(plants)?;
        let mut guard = self.bufs.lock().unwrap_or_else(|e| e.into_inner());
        if guard.as_ref().is_none_or(|b| b.cap < n) {
            *guard = None;
            *guard = Some(self.make_buffers(n.max(64))?);
        }
        let b = guard.as_ref().unwrap();
        let dev = &self.ctx.device;
        let q = &self.ctx.queue;

        let trace_buf = match trace {
            Some((_, rows)) => Some(self.ctx.scoped("allocating the trace", || {
                self.buffer("trace", rows * TRACE_ROW_LEN, U::STORAGE | U::COPY_SRC)
            })?),
            None => None,
        };
        let iters = packed.max_steps + 1;
        let spd = (cfg.plant_steps_per_dispatch / n)
            .clamp(1, cfg.max_steps_per_dispatch.max(1))
            .min(iters);
        let (every, rows) = trace.unwrap_or((0, 0));
        // Dispatch: n_plants, steps_per_dispatch, trace_every, trace_rows, canary, padding.
        let uni: [u32; UNIFORM_WORDS] = [
            n as u32,
            spd as u32,
            every as u32,
            rows as u32,
            CANARY_ITERS,
            0,
            0,
            0,
        ];
        q.write_buffer(&b.uniform, 0, bytemuck::cast_slice(&uni));
        q.write_buffer(&b.params, 0, bytemuck::cast_slice(&packed.f));
        q.write_buffer(&b.iparams, 0, bytemuck::cast_slice(&packed.u));

        let bind = self.ctx.scoped("binding", || {
            fn e(i: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
                wgpu::BindGroupEntry {
                    binding: i,
                    resource: buf.as_entire_binding(),
                }
            }
            dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("edfj closed loop"),
                layout: &self.kernel.layout,
                entries: &[
                    e(0, &b.uniform),
                    e(1, &b.params),
                    e(2, &b.iparams),
                    e(3, &b.state),
                    e(4, &b.mem),
                    e(5, &b.acc),
                    e(6, &b.stat),
                    e(7, trace_buf.as_ref().unwrap_or(&b.no_trace)),
                ],
            })
        })?;

        let groups = n.div_ceil(WG_SIZE) as u32;
        let n_disp = iters.div_ceil(spd);
        let mut prev: Option<wgpu::SubmissionIndex> = None;
        for d in 0..n_disp {
            let mut enc = dev.create_command_encoder(&Default::default());
            if d == 0 {
                // FLAG_FRESH = 0: the kernel builds each plant's initial state.
                enc.clear_buffer(&b.stat, 0, Some((ST_LEN * n) as u64 * F));
            }
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("steps"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.kernel.pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            let idx = q.submit([enc.finish()]);
            // At most two submissions in flight: the device stays busy, the queue bounded.
            if let Some(p) = prev.take() {
                self.ctx.wait(Some(p))?;
            }
            prev = Some(idx);
        }

        // Read back: accumulators, status, ĝ rows, then the trace and plant 0's state.
        let acc_w = ACC_LEN * n;
        let st_w = ST_LEN * n;
        let gh_w = 3 * n;
        let tr_w = rows * TRACE_ROW_LEN;
        let s0_w = if trace.is_some() { STATE_LEN * n } else { 0 };
        let total = acc_w + st_w + gh_w + tr_w + s0_w;
        let rb = self.ctx.scoped("allocating the readback", || {
            self.buffer("readback", total, U::MAP_READ | U::COPY_DST)
        })?;
        let mut enc = dev.create_command_encoder(&Default::default());
        let mut off = 0u64;
        let mut copy = |src: &wgpu::Buffer, src_off: usize, words: usize| {
            if words > 0 {
                enc.copy_buffer_to_buffer(src, src_off as u64 * F, &rb, off, words as u64 * F);
            }
            off += words as u64 * F;
        };
        copy(&b.acc, 0, acc_w);
        copy(&b.stat, 0, st_w);
        copy(&b.state, OFF_GHAT * n, gh_w);
        if let Some(t) = &trace_buf {
            copy(t, 0, tr_w);
        }
        copy(&b.state, 0, s0_w);
        let idx = q.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        rb.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx.wait(Some(idx))?;
        rx.recv()
            .map_err(|e| BackendError::Gpu(format!("readback callback lost: {e}")))?
            .map_err(|e| BackendError::Gpu(format!("mapping the readback: {e}")))?;
        let words: Vec<u32> = {
            let view = rb
                .slice(..)
                .get_mapped_range()
                .map_err(|e| BackendError::Gpu(format!("reading the readback: {e}")))?;
            bytemuck::pod_collect_to_vec(&view[..])
        };
        rb.unmap();
        drop(guard);

        let fl = |w: u32| f32::from_bits(w);
        let acc = &words[..acc_w];
        let st = &words[acc_w..acc_w + st_w];
        let gh = &words[acc_w + st_w..acc_w + st_w + gh_w];
        let rest = &words[acc_w + st_w + gh_w..];
        let mut metrics = Vec::with_capacity(n);
        for (i, p) in plants.iter().enumerate() {
            let a3 =
                |k: usize| -> [f64; 3] { std::array::from_fn(|j| fl(acc[(k + j) * n + i]) as f64) };
            let flag = st[ST_FLAG * n + i] as usize;
            if flag == FLAG_CUT {
                return Err(BackendError::Gpu(format!(
                    "plant {i}: the driver cut the kernel's loops short (llvmpipe caps a \
                     shader invocation at 65535 loop iterations); lower \
                     GpuConfig::max_steps_per_dispatch (now {spd}) or use --backend cpu"
                )));
            }
            if flag != FLAG_DONE && flag != FLAG_DIVERGED {
                return Err(BackendError::Gpu(format!(
                    "plant {i} did not finish (status flag {flag}, sample {} of {})",
                    st[ST_N * n + i],
                    p.simulation.n_steps()
                )));
            }
            let count = st[ST_COUNT * n + i] as f64;
            let sum = a3(ACC_SUM);
            let comp = a3(ACC_COMP);
            let diverged = flag == FLAG_DIVERGED;
            metrics.push(RunMetrics {
                e_max: a3(ACC_E_MAX),
                e_ult: a3(ACC_E_ULT),
                e_rms: std::array::from_fn(|j| ((sum[j] - comp[j]) / count).sqrt()),
                u_max: a3(ACC_U_MAX),
                i_max: a3(ACC_I_MAX),
                g_hat_end: std::array::from_fn(|j| fl(gh[j * n + i]) as f64),
                diverged,
                t_diverged: diverged.then(|| fl(acc[ACC_T_DIV * n + i]) as f64),
                steps: st[ST_STEPS * n + i] as usize,
            });
        }
        Ok(ChunkOut {
            metrics,
            trace: rest[..tr_w].iter().map(|&w| fl(w)).collect(),
            state0: rest[tr_w..].iter().map(|&w| fl(w)).collect(),
        })
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> &'static str {
        "gpu"
    }
    fn device(&self) -> String {
        self.ctx.describe()
    }
    fn precision(&self) -> Precision {
        Precision::F32
    }
    fn preferred_chunk(&self) -> usize {
        self.chunk_capacity(&self.cfg)
    }
    fn run_chunk(&self, plants: &[RunParams]) -> Result<Vec<RunMetrics>, BackendError> {
        self.run_chunk_with(plants, &self.cfg)
    }
    fn simulate_traced(
        &self,
        plant: &RunParams,
        trace_every: usize,
    ) -> Result<RunOutput, BackendError> {
        let every = trace_every.max(1);
        let n_steps = plant.simulation.n_steps();
        let rows = n_steps / every + 2;
        if (rows * TRACE_ROW_LEN) as u64 * F > self.ctx.limits.max_storage_buffer_binding_size {
            return Err(BackendError::Unsupported(format!(
                "a trace of {rows} rows exceeds the device's storage binding size; trace \
                 less often (larger trace_every)"
            )));
        }
        let out =
            self.run_device_chunk(std::slice::from_ref(plant), Some((every, rows)), &self.cfg)?;
        let m = out.metrics.into_iter().next().expect("one plant");
        // Samples taken: 0..=n_steps, or 0..steps-1 when the state diverged after step `steps`.
        let last = if m.diverged { m.steps - 1 } else { n_steps };
        let mut n_rows = last / every + 1;
        if !m.diverged && !n_steps.is_multiple_of(every) {
            n_rows += 1;
        }
        let trace = (0..n_rows)
            .map(|r| {
                let row = &out.trace[r * TRACE_ROW_LEN..(r + 1) * TRACE_ROW_LEN];
                let g = |o: usize| -> [f64; 3] { std::array::from_fn(|j| row[o + j] as f64) };
                TraceRow {
                    t: row[TR_T] as f64,
                    q: g(TR_Q),
                    qd: g(TR_QD),
                    e: g(TR_E),
                    qm: g(TR_QM),
                    i: g(TR_I),
                    u: g(TR_U),
                    xi_r: g(TR_XI_R),
                    xi_a: g(TR_XI_A),
                    xi_e: g(TR_XI_E),
                    g_hat: g(TR_G_HAT),
                    wr_norm: g(TR_WR_NORM),
                    wa_norm: g(TR_WA_NORM),
                    we_norm: g(TR_WE_NORM),
                }
            })
            .collect();
        Ok(RunOutput {
            metrics: m,
            trace,
            final_state: out.state0.iter().map(|&v| v as f64).collect(),
        })
    }
}
