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
//! Why this is sound: MXCSR is per thread, so no other thread of the process changes mode;
//! inside the scope the calling thread runs wgpu's and the driver's device creation, which
//! computes nothing in floating point that a flush could change (and a flushed subnormal
//! is a value, not undefined behaviour of the Rust program: the asm blocks are ordinary
//! memory barriers, and no Rust floating-point operation of ours lies between them); the
//! CPU backend's threads (rayon) are created elsewhere and keep IEEE mode; the saved word
//! is restored on every path out, a panic included (`Drop`). On other architectures, or
//! where the driver creates its threads elsewhere, the guard changes nothing that matters:
//! the kernel is then only slower on subnormals, never different beyond them.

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

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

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
