//! The GPU backend: the closed loop of [`crate::sim`] in WGSL (f32) on a wgpu Vulkan
//! device, with its step code generated from the Rust equations.
//!
//! - [`context`]: adapter choice (discrete, integrated, then CPU Vulkan), the adapter's
//!   own limits, typed errors.
//! - [`codegen`]: the WGSL of the closed loop, traced from the generic Rust code.
//! - [`pack`]: per-plant parameters flattened from `ClosedLoop::<f32>`, the layouts of the
//!   accumulator, status and trace buffers, the dispatch uniform.
//! - [`kernel`]: the shader pieces, the generated header, the pipeline of each variant.
//!
//! Two mappings ([`GpuConfig::lanes`]): one invocation per plant (`lanes = 1`, the plant
//! in registers; the default on CPU Vulkan devices) or a plant spread over `lanes`
//! invocations of a workgroup that exchange partial products through workgroup memory
//! (the default on hardware GPUs; see `docs/performance.md` for why).
//!
//! A chunk of plants lives on the device in structure-of-arrays storage buffers (state,
//! memories, metric accumulators, status) across dispatches. Each dispatch advances every
//! running plant by a bounded number of samples, so no dispatch runs long enough for a
//! driver watchdog; plants are processed in device-sized chunks, so any number of plants
//! runs in bounded memory. Only metrics (and, for a traced run, the decimated trace and
//! the final state) are read back.
//!
//! Plants in a chunk may differ in every parameter, including dt, T, t_settle and the
//! number of disturbance windows (the kernel reads them per plant and is compiled for the
//! chunk's largest window count; the chunk runs as many dispatches as its longest plant
//! needs). Unsupported: more than [`pack::MAX_DIST`] disturbance windows, or 2^24 steps
//! or more. The device integrates in f32 only: Vulkan offers no 64-bit exp, sin or cos,
//! and f64 arithmetic is slow or absent on most GPUs.

pub mod codegen;
pub mod context;
pub mod fpenv;
pub mod kernel;
pub mod pack;

use super::{Backend, BackendError, Precision};
use crate::layout::{MEM_LEN, NA_W, NE_W, NR_W, N_JOINTS, OFF_GHAT, OFF_I, OFF_Q, OFF_QM};
use crate::layout::{OFF_WA, OFF_WE, OFF_WR, STATE_LEN};
use crate::model::params::RunParams;
use crate::sim::metrics::RunMetrics;
use crate::sim::run::{RunOutput, TraceRow};
use codegen::Variant;
use context::GpuContext;
use kernel::Kernel;
use pack::*;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Bytes of one buffer word (every buffer holds 32-bit floats or integers).
pub const WORD_BYTES: u64 = 4;
/// Trip count of the kernel's canary loop (a uniform, so that no compiler unrolls it).
const CANARY_ITERS: u32 = 2;
/// llvmpipe (Mesa's lavapipe) caps the loop iterations of one shader invocation at this,
/// in all loops together (its gallivm loop limiter), and silently leaves the loops beyond.
pub const LLVMPIPE_LOOP_CAP: usize = 65_535;
/// Loop iterations llvmpipe charges per sample, at most, in either mapping: in the lanes
/// mapping the sample loop, the 4 RK4 stages and the stage loop's exit (gallivm's limiter
/// also counts the iteration in which a loop exits; measured: 5 per sample gets cut by the
/// canary); the `N = 1` mapping, whose stages are unrolled, charges one.
pub const LOOP_ITERS_PER_SAMPLE: usize = 6;
/// Loop iterations left for the loops outside the step loop (the per-dispatch coefficient
/// load of the lanes mapping, the canary).
const LOOP_ITERS_RESERVED: usize = 512;
/// Invocations per plant that the lanes mapping supports (dividing [`WG_SIZE`]).
pub const LANE_COUNTS: &[usize] = &[1, 2, 4, 8, 16, 32, 64];

/// Sizes of the work the backend hands the device at once, and the mapping.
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
    /// Invocations per plant: 1 (the plant in one invocation's registers) or more (a plant
    /// spread over a workgroup); one of [`LANE_COUNTS`].
    pub lanes: usize,
}

impl GpuConfig {
    /// Defaults for a real GPU (dispatches of about 2^27 plant-steps, well under a second
    /// on a current discrete GPU) or for a CPU Vulkan device, where the loop cap of
    /// llvmpipe bounds the samples per dispatch ([`LLVMPIPE_LOOP_CAP`] /
    /// [`LOOP_ITERS_PER_SAMPLE`], less the canary). The kernel's canary loop turns a cut
    /// into an error rather than a wrong result.
    pub fn for_device(cpu: bool) -> Self {
        if cpu {
            Self {
                max_chunk: 1 << 14,
                plant_steps_per_dispatch: 1 << 24,
                max_steps_per_dispatch: (LLVMPIPE_LOOP_CAP - LOOP_ITERS_RESERVED)
                    / LOOP_ITERS_PER_SAMPLE,
                lanes: 1,
            }
        } else {
            Self {
                max_chunk: 1 << 17,
                plant_steps_per_dispatch: 1 << 27,
                max_steps_per_dispatch: 1 << 14,
                lanes: 16,
            }
        }
    }

    /// Samples per dispatch for a chunk of `n` plants whose longest run has `iters`
    /// samples.
    pub fn steps_per_dispatch(&self, n: usize, iters: usize) -> usize {
        (self.plant_steps_per_dispatch / n.max(1))
            .clamp(1, self.max_steps_per_dispatch.max(1))
            .min(iters.max(1))
    }
}

/// Checks a `--gpu-lanes` value.
pub fn check_lanes(lanes: usize) -> Result<(), BackendError> {
    if LANE_COUNTS.contains(&lanes) {
        Ok(())
    } else {
        Err(BackendError::Unsupported(format!(
            "--gpu-lanes {lanes}: the kernel supports {LANE_COUNTS:?} invocations per plant"
        )))
    }
}

/// Device buffers of a chunk of up to `cap` plants.
struct Buffers {
    cap: usize,
    param_len: usize,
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
    cfg: GpuConfig,
    kernels: Mutex<HashMap<Variant, Arc<Kernel>>>,
    bufs: Mutex<Option<Buffers>>,
    /// The lanes mapping's slot table (uniform), written once.
    slots: wgpu::Buffer,
}

impl GpuBackend {
    /// Opens the adapter whose name contains `adapter_name` (case-insensitive), or the best
    /// one (discrete GPU, then integrated, then a CPU Vulkan device), with the default
    /// mapping of its device type.
    pub fn new(adapter_name: Option<&str>) -> Result<Self, BackendError> {
        Self::with_lanes(adapter_name, None)
    }

    /// As [`GpuBackend::new`] with `lanes` invocations per plant (`None`: the device's
    /// default).
    pub fn with_lanes(
        adapter_name: Option<&str>,
        lanes: Option<usize>,
    ) -> Result<Self, BackendError> {
        let ctx = GpuContext::new(adapter_name)?;
        let mut cfg = GpuConfig::for_device(ctx.is_cpu());
        if let Some(l) = lanes {
            cfg.lanes = l;
        }
        Self::with_config(ctx, cfg)
    }

    /// As [`GpuBackend::new`] with explicit work sizes and mapping. Kernels are compiled
    /// when first needed ([`GpuBackend::kernel`]).
    pub fn with_config(ctx: GpuContext, cfg: GpuConfig) -> Result<Self, BackendError> {
        check_lanes(cfg.lanes)?;
        let wg = codegen::lanes::workgroup_size(cfg.lanes) as u32;
        if wg > ctx.limits.max_compute_invocations_per_workgroup
            || wg > ctx.limits.max_compute_workgroup_size_x
        {
            return Err(BackendError::Unsupported(format!(
                "--gpu-lanes {}: {wg} invocations per workgroup exceed {}'s limit of {}",
                cfg.lanes, ctx.info.name, ctx.limits.max_compute_invocations_per_workgroup
            )));
        }
        let table = codegen::lanes::slot_table();
        let slots = ctx.scoped("allocating the slot table", || {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("slot table"),
                size: (table.len() as u64) * WORD_BYTES,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?;
        ctx.queue
            .write_buffer(&slots, 0, bytemuck::cast_slice(&table));
        Ok(Self {
            ctx,
            cfg,
            kernels: Mutex::new(HashMap::new()),
            bufs: Mutex::new(None),
            slots,
        })
    }

    /// The device context.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The work sizes and mapping in use.
    pub fn config(&self) -> &GpuConfig {
        &self.cfg
    }

    /// The pipeline of variant `v`, compiled on first use.
    pub fn kernel(&self, v: Variant) -> Result<Arc<Kernel>, BackendError> {
        let mut k = self.kernels.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(kern) = k.get(&v) {
            return Ok(kern.clone());
        }
        let kern = Arc::new(
            self.ctx
                .scoped("compiling the kernel", || Kernel::new(&self.ctx.device, v))?,
        );
        k.insert(v, kern.clone());
        Ok(kern)
    }

    /// Plants per device chunk under `cfg`.
    pub fn chunk_capacity(&self, cfg: &GpuConfig) -> usize {
        let per_plant = (param_len(MAX_DIST).max(STATE_LEN) as u64) * WORD_BYTES;
        let by_binding = (self.ctx.limits.max_storage_buffer_binding_size / per_plant) as usize;
        let per_group = codegen::lanes::workgroup_size(cfg.lanes) / cfg.lanes.max(1);
        let by_dispatch = self.ctx.limits.max_compute_workgroups_per_dimension as usize * per_group;
        cfg.max_chunk.min(by_binding).min(by_dispatch).max(1)
    }

    /// [`Backend::run_chunk`] with explicit work sizes and mapping (results do not depend
    /// on the work sizes).
    pub fn run_chunk_with(
        &self,
        plants: &[RunParams],
        cfg: &GpuConfig,
    ) -> Result<Vec<RunMetrics>, BackendError> {
        check_lanes(cfg.lanes)?;
        let mut out = Vec::with_capacity(plants.len());
        for chunk in plants.chunks(self.chunk_capacity(cfg)) {
            out.extend(self.run_device_chunk(chunk, None, cfg)?.metrics);
        }
        Ok(out)
    }

    fn buffer(&self, label: &str, words: usize, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (words.max(1) as u64) * WORD_BYTES,
            usage,
            mapped_at_creation: false,
        })
    }

    fn make_buffers(&self, cap: usize, param_len: usize) -> Result<Buffers, BackendError> {
        use wgpu::BufferUsages as U;
        let st = U::STORAGE | U::COPY_DST | U::COPY_SRC;
        let uniform_words = std::mem::size_of::<DispatchUniform>() / WORD_BYTES as usize;
        self.ctx
            .scoped(&format!("allocating buffers for {cap} plants"), || {
                Buffers {
                    cap,
                    param_len,
                    uniform: self.buffer("dispatch", uniform_words, U::UNIFORM | U::COPY_DST),
                    params: self.buffer("params", param_len * cap, st),
                    iparams: self.buffer("iparams", IPARAM_LEN * cap, st),
                    state: self.buffer("state", STATE_LEN * cap, st),
                    mem: self.buffer("memory", MEM_LEN * cap, st),
                    acc: self.buffer("acc", ACC_LEN * cap, st),
                    stat: self.buffer("status", ST_LEN * cap, st),
                    no_trace: self.buffer("no trace", TRACE_ROW_LEN, st),
                }
            })
    }

    fn bind_group(
        &self,
        kern: &Kernel,
        b: &Buffers,
        trace: &wgpu::Buffer,
    ) -> Result<wgpu::BindGroup, BackendError> {
        self.ctx.scoped("binding", || {
            fn e(i: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
                wgpu::BindGroupEntry {
                    binding: i,
                    resource: buf.as_entire_binding(),
                }
            }
            let mut entries = vec![
                e(0, &b.uniform),
                e(1, &b.params),
                e(2, &b.iparams),
                e(3, &b.state),
                e(4, &b.mem),
                e(5, &b.acc),
                e(6, &b.stat),
                e(7, trace),
            ];
            if kern.variant.lanes > 1 {
                entries.push(e(8, &self.slots));
            }
            self.ctx
                .device
                .create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("edfj closed loop"),
                    layout: &kern.layout,
                    entries: &entries,
                })
        })
    }

    /// Runs the dispatches of one chunk (`n` plants, `iters` samples for the longest).
    fn dispatch_all(
        &self,
        kern: &Kernel,
        bind: &wgpu::BindGroup,
        b: &Buffers,
        n: usize,
        n_disp: usize,
    ) -> Result<(), BackendError> {
        let dev = &self.ctx.device;
        let q = &self.ctx.queue;
        let groups = (n * kern.variant.lanes).div_ceil(kernel::workgroup_size(kern.variant)) as u32;
        let mut prev: Option<wgpu::SubmissionIndex> = None;
        for d in 0..n_disp {
            let mut enc = dev.create_command_encoder(&Default::default());
            if d == 0 {
                // FLAG_FRESH = 0: the kernel builds each plant's initial state.
                enc.clear_buffer(&b.stat, 0, Some((ST_LEN * n) as u64 * WORD_BYTES));
            }
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("steps"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&kern.pipeline);
                pass.set_bind_group(0, bind, &[]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            let idx = q.submit([enc.finish()]);
            // At most two submissions in flight: the device stays busy, the queue bounded.
            if let Some(p) = prev.take() {
                self.ctx.wait(Some(p))?;
            }
            prev = Some(idx);
        }
        Ok(())
    }

    /// Copies `(buffer, first word, words)` ranges into one readback buffer and returns
    /// its words.
    fn read_back(
        &self,
        ranges: &[(&wgpu::Buffer, usize, usize)],
    ) -> Result<Vec<u32>, BackendError> {
        use wgpu::BufferUsages as U;
        let total: usize = ranges.iter().map(|r| r.2).sum();
        let rb = self.ctx.scoped("allocating the readback", || {
            self.buffer("readback", total, U::MAP_READ | U::COPY_DST)
        })?;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let mut off = 0u64;
        for &(src, first, words) in ranges {
            if words > 0 {
                let bytes = words as u64 * WORD_BYTES;
                enc.copy_buffer_to_buffer(src, first as u64 * WORD_BYTES, &rb, off, bytes);
            }
            off += words as u64 * WORD_BYTES;
        }
        let idx = self.ctx.queue.submit([enc.finish()]);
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
        Ok(words)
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
        let variant = Variant {
            lanes: cfg.lanes,
            n_dist: packed.n_dist,
            traced: trace.is_some(),
            flush: self.ctx.is_cpu() && !self.ctx.flushes_subnormals,
        };
        let kern = self.kernel(variant)?;
        let plen = param_len(packed.n_dist);
        let mut guard = self.bufs.lock().unwrap_or_else(|e| e.into_inner());
        if guard
            .as_ref()
            .is_none_or(|b| b.cap < n || b.param_len < plen)
        {
            *guard = None;
            *guard = Some(self.make_buffers(n.max(64), param_len(MAX_DIST))?);
        }
        let b = guard.as_ref().expect("allocated above");
        let (every, rows) = trace.unwrap_or((0, 0));
        let trace_buf = match trace {
            Some(_) => Some(self.ctx.scoped("allocating the trace", || {
                self.buffer("trace", rows * TRACE_ROW_LEN, U::STORAGE | U::COPY_SRC)
            })?),
            None => None,
        };
        let iters = packed.max_steps + 1;
        let spd = cfg.steps_per_dispatch(n, iters);
        let uni = DispatchUniform {
            n_plants: n as u32,
            steps_per_dispatch: spd as u32,
            trace_every: every as u32,
            trace_rows: rows as u32,
            canary: CANARY_ITERS,
            pad: [0; 3],
        };
        let q = &self.ctx.queue;
        q.write_buffer(&b.uniform, 0, bytemuck::bytes_of(&uni));
        q.write_buffer(&b.params, 0, bytemuck::cast_slice(&packed.f));
        q.write_buffer(&b.iparams, 0, bytemuck::cast_slice(&packed.u));
        let bind = self.bind_group(&kern, b, trace_buf.as_ref().unwrap_or(&b.no_trace))?;
        self.dispatch_all(&kern, &bind, b, n, iters.div_ceil(spd))?;

        // Read back: accumulators, status, ĝ rows, then the trace and plant 0's state.
        let (acc_w, st_w, gh_w) = (ACC_LEN * n, ST_LEN * n, N_JOINTS * n);
        let tr_w = rows * TRACE_ROW_LEN;
        let s0_w = if trace.is_some() { STATE_LEN * n } else { 0 };
        let mut ranges = vec![
            (&b.acc, 0, acc_w),
            (&b.stat, 0, st_w),
            (&b.state, OFF_GHAT * n, gh_w),
        ];
        if let Some(t) = &trace_buf {
            ranges.push((t, 0, tr_w));
        }
        ranges.push((&b.state, 0, s0_w));
        let words = self.read_back(&ranges)?;
        drop(guard);
        let metrics = decode_metrics(plants, &words[..acc_w + st_w + gh_w], spd)?;
        let fl = |w: &u32| f32::from_bits(*w);
        let rest = &words[acc_w + st_w + gh_w..];
        Ok(ChunkOut {
            metrics,
            trace: rest[..tr_w].iter().map(fl).collect(),
            state0: rest[tr_w..].iter().map(fl).collect(),
        })
    }
}

/// The metrics of a chunk from its accumulator, status and ĝ words.
fn decode_metrics(
    plants: &[RunParams],
    words: &[u32],
    spd: usize,
) -> Result<Vec<RunMetrics>, BackendError> {
    let n = plants.len();
    let fl = |w: u32| f32::from_bits(w);
    let acc = &words[..ACC_LEN * n];
    let st = &words[ACC_LEN * n..(ACC_LEN + ST_LEN) * n];
    let gh = &words[(ACC_LEN + ST_LEN) * n..];
    let mut metrics = Vec::with_capacity(n);
    for (i, p) in plants.iter().enumerate() {
        let a3 =
            |k: usize| -> [f64; 3] { std::array::from_fn(|j| fl(acc[(k + j) * n + i]) as f64) };
        let flag = st[ST_FLAG * n + i] as usize;
        if flag == FLAG_CUT {
            return Err(BackendError::Gpu(format!(
                "plant {i}: the driver cut the kernel's loops short (llvmpipe caps a \
                 shader invocation at {LLVMPIPE_LOOP_CAP} loop iterations); lower \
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
    Ok(metrics)
}

/// A trace row from the kernel's row (t, the state, u, the network outputs, q_d); e and
/// the weight norms in f64 from the widened values, as `run.rs` computes them.
fn trace_row(row: &[f32]) -> TraceRow {
    let g = |o: usize| -> [f64; 3] { std::array::from_fn(|j| row[o + j] as f64) };
    let x = &row[TR_X..TR_X + STATE_LEN];
    let norm = |o: usize, len: usize| -> f64 {
        x[o..o + len]
            .iter()
            .map(|&v| (v as f64) * (v as f64))
            .sum::<f64>()
            .sqrt()
    };
    let q = g(TR_X + OFF_Q);
    let qd = g(TR_QD);
    TraceRow {
        t: row[TR_T] as f64,
        q,
        qd,
        e: std::array::from_fn(|i| q[i] - qd[i]),
        qm: g(TR_X + OFF_QM),
        i: g(TR_X + OFF_I),
        u: g(TR_U),
        xi_r: g(TR_XI_R),
        xi_a: g(TR_XI_A),
        xi_e: g(TR_XI_E),
        g_hat: g(TR_X + OFF_GHAT),
        wr_norm: std::array::from_fn(|i| norm(OFF_WR + i * NR_W, NR_W)),
        wa_norm: std::array::from_fn(|i| norm(OFF_WA + i * NA_W, NA_W)),
        we_norm: std::array::from_fn(|i| norm(OFF_WE + i * NE_W, NE_W)),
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
        self.simulate_traced_with(plant, trace_every, &self.cfg)
    }
}

impl GpuBackend {
    /// [`Backend::simulate_traced`] with an explicit mapping and work sizes.
    pub fn simulate_traced_with(
        &self,
        plant: &RunParams,
        trace_every: usize,
        cfg: &GpuConfig,
    ) -> Result<RunOutput, BackendError> {
        check_lanes(cfg.lanes)?;
        let every = trace_every.max(1);
        let n_steps = plant.simulation.n_steps();
        let rows = n_steps / every + 2;
        if (rows * TRACE_ROW_LEN) as u64 * WORD_BYTES
            > self.ctx.limits.max_storage_buffer_binding_size
        {
            return Err(BackendError::Unsupported(format!(
                "a trace of {rows} rows exceeds the device's storage binding size; trace \
                 less often (larger trace_every)"
            )));
        }
        let out = self.run_device_chunk(std::slice::from_ref(plant), Some((every, rows)), cfg)?;
        let m = out.metrics.into_iter().next().expect("one plant");
        // Samples taken: 0..=n_steps, or 0..steps-1 when the state diverged after step `steps`.
        let last = if m.diverged { m.steps - 1 } else { n_steps };
        let mut n_rows = last / every + 1;
        if !m.diverged && !n_steps.is_multiple_of(every) {
            n_rows += 1;
        }
        let trace = (0..n_rows)
            .map(|r| trace_row(&out.trace[r * TRACE_ROW_LEN..(r + 1) * TRACE_ROW_LEN]))
            .collect();
        Ok(RunOutput {
            metrics: m,
            trace,
            final_state: out.state0.iter().map(|&v| v as f64).collect(),
        })
    }
}
