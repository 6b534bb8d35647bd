"""What a mesh costs: a hopper discharging through its mesh against the settled bed of the speed
benchmark (zbgym.dem.scenes.bed_simulation), per particle-step, the two taking turns in one run.

The hopper is the shipped example's (6 144 triangles) filled with N granules, settled on its
gate and opened; each round times a stretch of its discharge (outlet removals and probes
included: what `zbgym run` pays) and then the same number of steps of a settled bed of N
granules. The machine's speed drifts, so each round's ratio is reported and the range over
rounds, not the best.

    python scripts/bench_scene.py [--granules 10000] [--steps 1500] [--rounds 3] [--stiffness-scale 1] [--json]
"""
from __future__ import annotations

import time

from ..dem.scenes import bed_simulation
from ..scene.examples import hopper_scene
from ..scene.probes import Sampler


def race(granules: int = 10000, steps: int = 1500, rounds: int = 3, orifice: float = 0.04,
         stiffness_scale: float = 1.0) -> dict:
    """Each round: `steps` steps of the discharge and as many of the bed, taking turns a sample
    interval at a time (so that the machine's drift falls on both alike), each timed apart.
    stiffness_scale 1 is the bed's granule and time step (the bed is the study's granule), so a
    particle-step means the same in both; the hopper example's default of 0.1 takes steps
    sqrt(10) times as long, in which the granules move sqrt(10) times as far (more list builds
    per step, fewer steps per simulated second)."""
    scene = hopper_scene(orifice_diameter=orifice, count=granules, settle=0.25, duration=10.0,
                         stiffness_scale=stiffness_scale)
    sim = scene.build()
    sampler = Sampler(scene, sim)
    settle_steps = int(round(scene.settle / sim.dt))
    sim.run(settle_steps)
    scene._start_motions(sim)
    sampler.opened(sim)
    sim.run(int(round(0.05 / sim.dt)))  # the gate clear and the flow started
    bed = bed_simulation(granules)
    bed.run_for(0.3)  # settled, as the engine benchmark's bed
    chunk = max(1, int(round(scene.sample_every / sim.dt)))
    out = []
    for _ in range(rounds):
        r0, n_steps, particle_steps, hopper_s, bed_s = sim.n_rebuilds, 0, 0, 0.0, 0.0
        while n_steps < steps:
            t0 = time.perf_counter()
            sim.run(chunk)
            particle_steps += chunk * sim.n_bodies
            sampler.outlets(sim)
            sampler.sample(sim)
            t1 = time.perf_counter()
            bed.run(chunk)
            bed_s += time.perf_counter() - t1
            hopper_s += t1 - t0
            n_steps += chunk
        hopper_rate = particle_steps / hopper_s
        bed_rate = bed.n_bodies * n_steps / bed_s
        out.append({"hopper_particle_steps_per_s": hopper_rate, "bed_particle_steps_per_s": bed_rate,
                    "cost_ratio": bed_rate / hopper_rate, "hopper_granules": sim.n_bodies, "steps": n_steps,
                    "hopper_rebuilds": sim.n_rebuilds - r0})
    ratios = [r["cost_ratio"] for r in out]
    return {"granules": granules, "triangles": int(len(sim._mesh["tri"])), "time_step_s": sim.dt,
            "bed_time_step_s": bed.dt, "stiffness_scale": stiffness_scale, "rounds": out,
            "cost_ratio_range": [min(ratios), max(ratios)]}
