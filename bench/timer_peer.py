"""Peers for the dry run's cycle figures: do-nothing loops paced like the control loop.

A deadline miss of the dry run is a cycle whose work ends after its deadline (its start tick
plus one period). The same count for a loop that does no work at all tells what the machine
and its scheduler alone cost: a shared VM that stops a process for milliseconds now and then
makes misses no control code can avoid. Two peers, each run for the same duration as the dry
run and counted by the same rule:

- ``python_timer_loop``: this interpreter, ``time.sleep`` to each deadline (as the dry run);
- ``c_timer_loop``: a C program built here with the system's C compiler, ``clock_nanosleep``
  to absolute deadlines, ``mlockall``, optionally SCHED_FIFO (as cyclictest does); skipped
  with a reason when no compiler is found.
"""

from __future__ import annotations

import gc
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

C_SOURCE = r"""
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <time.h>
static double sec(struct timespec t) { return t.tv_sec + t.tv_nsec * 1e-9; }
static void add(struct timespec *t, long ns) {
  t->tv_nsec += ns;
  while (t->tv_nsec >= 1000000000L) { t->tv_nsec -= 1000000000L; t->tv_sec++; }
}
int main(int argc, char **argv) {
  double duration = atof(argv[1]);
  long period = atol(argv[2]);
  int prio = atoi(argv[3]);
  const char *sched = "normal";
  if (prio > 0) {
    struct sched_param p = {.sched_priority = prio};
    sched = sched_setscheduler(0, SCHED_FIFO, &p) == 0 ? "SCHED_FIFO" : "normal (SCHED_FIFO refused)";
  }
  mlockall(MCL_CURRENT | MCL_FUTURE);
  struct timespec tick, now;
  clock_gettime(CLOCK_MONOTONIC, &tick);
  double t0 = sec(tick), worst = 0.0, p = period * 1e-9;
  long cycles = 0, misses = 0, skipped = 0;
  for (;;) {
    add(&tick, period);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &tick, NULL);
    clock_gettime(CLOCK_MONOTONIC, &now);
    double late = sec(now) - sec(tick);
    cycles++;
    if (late > worst) worst = late;
    if (late > p) {
      misses++;
      while (sec(tick) + p < sec(now)) { add(&tick, period); skipped++; }
    }
    if (sec(now) - t0 > duration) break;
  }
  printf("{\"cycles\": %ld, \"deadline_misses\": %ld, \"skipped_ticks\": %ld, \"max_wake_latency_ms\": %.4f, "
         "\"scheduling\": \"%s\"}\n", cycles, misses, skipped, worst * 1e3, sched);
  return 0;
}
"""


def python_timer_loop(rate_hz: float, duration_s: float) -> dict:
    """Sleep to each deadline for ``duration_s`` and count misses by the dry run's rule.

    Returns:
        cycles, deadline_misses, skipped_ticks, wake latency p50/p99/max [ms].
    """
    period = 1.0 / rate_hz
    late = np.empty(int(duration_s * rate_hz) + 16)
    misses = skipped = n = 0
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        t0 = time.monotonic()
        tick = t0
        while n < late.size:
            tick += period
            now = time.monotonic()
            if now < tick:
                time.sleep(tick - now)
            now = time.monotonic()
            late[n] = now - tick
            n += 1
            if now > tick + period:
                misses += 1
                while tick + period < now:
                    tick += period
                    skipped += 1
            if now - t0 > duration_s:
                break
    finally:
        if was_enabled:
            gc.enable()
    ms = late[:n] * 1e3
    return {
        "cycles": n,
        "deadline_misses": misses,
        "skipped_ticks": skipped,
        "wake_latency_p50_ms": round(float(np.percentile(ms, 50)), 4),
        "wake_latency_p99_ms": round(float(np.percentile(ms, 99)), 4),
        "max_wake_latency_ms": round(float(ms.max()), 4),
    }


def c_timer_loop(rate_hz: float, duration_s: float, rt_priority: int = 0) -> dict:
    """Build and run the C peer; returns its figures, or ``{"skipped": reason}``."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return {"skipped": "no C compiler (cc, gcc) on PATH"}
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = Path(tmp) / "timer_peer.c", Path(tmp) / "timer_peer"
        src.write_text(C_SOURCE)
        built = subprocess.run([cc, "-O2", "-o", str(exe), str(src)], capture_output=True, text=True)
        if built.returncode != 0:
            return {"skipped": f"{cc} failed: {built.stderr.strip()[:200]}"}
        period_ns = str(round(1e9 / rate_hz))
        out = subprocess.run(
            [str(exe), str(duration_s), period_ns, str(rt_priority)], capture_output=True, text=True, check=True
        )
    return json.loads(out.stdout)
