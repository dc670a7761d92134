#!/usr/bin/env python3
"""How fast this core runs straight-line AVX2 code that does not fit its op cache.

A measurement aid for docs/performance.md ("Sixteenth pass"), not part of the tool or its
tests. It writes an x86-64 assembly loop whose body is B copies of a 20-instruction block
with roughly the f64 lane loop's mix (8 loads: 3 moves, 4 memory operands and a broadcast;
4 stores, 4 multiplications, 4 fused multiply-adds, 3 additions, a blend; the chains
inside a block are 3-4 deep and blocks are independent), compiles it with `cc`, runs it
for the same number of instructions at each body size on one core, and prints the
instructions per cycle at the clock given (default 3.0 GHz, what a dependent-add loop
measures on the AMD EPYC machines of these passes).

A body that fits the op cache (Zen 3: 4 096 operations) is fed from it; a larger one is
decoded again every iteration, as the code of the lane loop that runs a few times a step
is. With `short` as the third argument every memory operand has a one-byte displacement
(offsets 0-96) instead of a four-byte one (0-16 352), so the same instructions take about
4.9 bytes each instead of 6.8: what the decoders' bytes a cycle limit, rather than their
instructions a cycle (docs/performance.md, "Seventeenth pass"). Usage:

    python3 scripts/frontend-probe.py [GHZ] [CPU] [short]
"""

import os
import random
import subprocess
import sys
import tempfile

BLOCK = """  vmovapd ymm0, [rsi+{r0}]
  vmovapd ymm1, [rsi+{r1}]
  vmulpd ymm2, ymm0, [rsi+{r2}]
  vfmadd231pd ymm2, ymm1, [rsi+{r3}]
  vmovapd ymm3, [rsi+{r4}]
  vaddpd ymm4, ymm3, [rsi+{r5}]
  vmulpd ymm5, ymm0, ymm1
  vfmadd231pd ymm5, ymm3, [rsi+{r6}]
  vbroadcastsd ymm6, qword ptr [rsi+{r7}]
  vfmadd213pd ymm6, ymm2, ymm4
  vmovapd [rdx+{w0}], ymm2
  vmulpd ymm7, ymm4, ymm5
  vaddpd ymm8, ymm7, ymm6
  vfmadd231pd ymm8, ymm0, ymm3
  vmovapd [rdx+{w1}], ymm5
  vblendvpd ymm9, ymm8, ymm7, ymm1
  vaddpd ymm10, ymm9, ymm2
  vmovapd [rdx+{w2}], ymm10
  vmulpd ymm11, ymm10, ymm4
  vmovapd [rdx+{w3}], ymm11
"""
PER_BLOCK = 20

MAIN_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
void run(long iters, double *r, double *w);
int main(int argc, char **argv) {
  long per_iter = atol(argv[1]), total = atol(argv[2]);
  long iters = total / per_iter;
  double *r = aligned_alloc(64, 1 << 16), *w = aligned_alloc(64, 1 << 16);
  for (int i = 0; i < (1 << 13); i++) { r[i] = 1.0 + 1e-9 * i; w[i] = 0.0; }
  run(iters / 10 + 1, r, w);
  struct timespec a, b;
  clock_gettime(CLOCK_MONOTONIC, &a);
  run(iters, r, w);
  clock_gettime(CLOCK_MONOTONIC, &b);
  double s = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
  printf("%.6f %ld\n", s, iters * per_iter);
  return 0;
}
"""


def body(blocks: int, short: bool) -> str:
    rnd = random.Random(1)
    lines = [
        ".intel_syntax noprefix",
        ".text",
        ".globl run",
        "run:",
        ".p2align 6",
        "1:",
    ]
    for _ in range(blocks):
        # Loads from a 16 KB region, stores to a separate 8 KB one: both stay in L1D and no
        # load depends on a store. Short: the first 128 bytes of each, one-byte offsets.
        reads, writes = (4, 4) if short else (512, 256)
        offs = {f"r{i}": rnd.randrange(reads) * 32 for i in range(8)}
        offs.update({f"w{i}": rnd.randrange(writes) * 32 for i in range(4)})
        lines.append(BLOCK.format(**offs).rstrip("\n"))
    lines += ["  dec rdi", "  jnz 1b", "  vzeroupper", "  ret", ""]
    return "\n".join(lines)


def main() -> None:
    ghz = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
    cpu = sys.argv[2] if len(sys.argv) > 2 else "0"
    short = len(sys.argv) > 3 and sys.argv[3] == "short"
    total = 3_000_000_000
    with tempfile.TemporaryDirectory() as d:
        c = os.path.join(d, "main.c")
        with open(c, "w") as f:
            f.write(MAIN_C)
        print(
            f"{'body (instructions)':>20} {'bytes':>8} {'bytes each':>11}"
            f" {'IPC at %.1f GHz' % ghz:>16} {'bytes a cycle':>14}"
        )
        for blocks in (25, 100, 200, 400, 680):
            s = os.path.join(d, f"body{blocks}.S")
            exe = os.path.join(d, f"probe{blocks}")
            with open(s, "w") as f:
                f.write(body(blocks, short))
            subprocess.run(["cc", "-O2", "-o", exe, c, s], check=True, capture_output=True)
            size = subprocess.run(["size", "-A", exe], capture_output=True, text=True).stdout
            text = next(int(l.split()[1]) for l in size.splitlines() if l.startswith(".text"))
            out = subprocess.run(
                ["taskset", "-c", cpu, exe, str(blocks * PER_BLOCK), str(total)],
                check=True,
                capture_output=True,
                text=True,
            ).stdout.split()
            secs, instrs = float(out[0]), int(out[1])
            ipc = instrs / secs / (ghz * 1e9)
            each = text / (blocks * PER_BLOCK)
            print(
                f"{blocks * PER_BLOCK:>20} {text:>8} {each:>11.2f} {ipc:>16.2f} {ipc * each:>14.1f}"
            )


if __name__ == "__main__":
    main()
