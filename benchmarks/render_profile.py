"""Where a render's time goes, stage by stage, in one process (the profile the data-speed issue asks for first).

Renders ``--n`` samples of one configuration with the renderer's own :class:`Worker` in
this process, under :mod:`cProfile`, after ``--warmup`` samples that build the people
and the scene, and writes one shard of them as the runner does. Prints, for each stage
of a sample, the seconds it took in all (cumulative, its callees included), a pair's
milliseconds and its share of the loop; the stages are functions of render/worker.py,
render/scene.py and render/sensor.py, and the shard writer (one shard of the warm-up and
profiled samples, its time counted in proportion). cProfile slows the Python
stages a little and the renders not at all (their time is in Dr.Jit), so the Python
shares are upper bounds.

    python benchmarks/render_profile.py [--n 20] [--window head] [--resolution 640x480] [--threads 2]
        [--camera ideal] [--spp 16] [--emitter-samples E] [--denoise oidn] [--identities 0:80]
        [--scenario portrait,robot] [--lighting daylight] [--lux 230,35] [--seed S] [--window-lead head]
        [--top 0] [--out SCRATCH]

``mi.render`` is split by Dr.Jit's kernel history into the kernels' run time, their code
generation, and the rest: Mitsuba tracing the integrator into a kernel on every call, which
grows with the number of BSDF instances in the scene and does not shrink with the image, and
compiling the kernels of window sizes met for the first time (none once the kernel cache
holds them: run a configuration twice to see the steady state).
With ``--identities`` of a few people every head is built during the warm-up, so the figures
are the steady state of a long run.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time

from stereohead.data.renders import DatasetWriter, write_shard
from stereohead.heads.assemble import LANDMARK_NAMES
from stereohead.render.config import load_config
from stereohead.render.recipe import sample_spec
from stereohead.render.runner import resolved_config
from stereohead.render.shard import init_process

#: Stage -> (file suffix, function name) of the function whose cumulative time it is.
STAGES = {
    "layout: person, pose, room, lights": ("render/worker.py", "layout"),
    "scene: surfaces, lights, cameras": ("render/worker.py", "_scene_for"),
    "scene update: surfaces": ("render/scene.py", "update_surfaces"),
    "scene update: lights": ("render/scene.py", "update_lights"),
    "scene commit": ("render/scene.py", "commit"),
    "mi.render (metering and pair)": ("render/scene.py", "render"),
    "ground truth ray cast": ("render/scene.py", "cast_ground_truth"),
    "sensor model": ("render/sensor.py", "capture_pair"),
    "camera model (real)": ("render/camera_effects.py", "capture_real"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20, help="profiled samples")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--window", default="head", help="head (windowed renders) or none (full frames)")
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--threads", type=int, default=2, help="Dr.Jit threads")
    ap.add_argument("--camera", default="ideal")
    ap.add_argument("--identities", default="0:80")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--emitter-samples", type=int, default=None)
    ap.add_argument("--denoise", default=None)
    ap.add_argument("--scenario", default=None, help="scenarios, comma-separated (default: the renderer's)")
    ap.add_argument("--lighting", default=None, help="lighting presets, comma-separated (default: all)")
    ap.add_argument("--lux", default=None, help="illuminances, comma-separated (default: the renderer's)")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--window-lead", default=None, help="head or search (render/window.py LEADS)")
    ap.add_argument("--top", type=int, default=0, help="also print the N functions of most own time")
    ap.add_argument("--out", default=None, help="scratch folder for the shard (default: a temporary one)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or scratch
        window = None if args.window == "none" else args.window
        total = args.n + args.warmup
        config = resolved_config(load_config(None, window=window, resolution=args.resolution, camera=args.camera,
                                             identities=args.identities, n=total, shard_size=total, out=out,
                                             spp=args.spp, emitter_samples=args.emitter_samples,
                                             denoise=args.denoise, scenario=args.scenario,
                                             lighting=args.lighting, lux=args.lux, seed=args.seed,
                                             window_lead=args.window_lead))
        DatasetWriter(config.out, config.settings(), config.rig(), config.n, config.shard_size,
                      extra_meta={"landmark_names": list(LANDMARK_NAMES)},
                      window=None if config.window is None else config.window_plan().to_dict())
        init_process(config, args.threads)
        import drjit as dr

        from stereohead.render import shard

        worker = shard._worker
        samples = [worker.render_sample(sample_spec(config, i)) for i in range(args.warmup)]
        pair_before = worker.timing.render
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history_clear()
        profile = cProfile.Profile()
        t0 = time.perf_counter()
        profile.enable()
        history, by_scenario = [], {}
        for i in range(args.warmup, total):
            spec = sample_spec(config, i)
            samples.append(worker.render_sample(spec))
            launched = dr.kernel_history()  # ms of each kernel launched: run time and code generation
            dr.kernel_history_clear()
            history += launched
            by_scenario.setdefault(spec.scenario, []).append(sum(k.get("execution_time", 0.0) for k in launched))
        # One shard of all of them, as the runner writes it; its time is counted for the profiled share.
        write_started = time.perf_counter()
        write_shard(out, 0, 0, total, samples)
        write_seconds = (time.perf_counter() - write_started) * args.n / total
        profile.disable()
        kernel_seconds = sum(k.get("execution_time", 0.0) for k in history) / 1e3
        codegen_seconds = sum(k.get("codegen_time", 0.0) for k in history) / 1e3
        pair_seconds = worker.timing.render - pair_before  # the pair's own render (and denoising), not the metering
        wall = time.perf_counter() - t0 - (time.perf_counter() - write_started) + write_seconds
    stats = pstats.Stats(profile)
    cumulative = {}
    for (filename, _, name), (_, _, _, cum, _) in stats.stats.items():
        for stage, (suffix, function) in STAGES.items():
            if name == function and filename.endswith(suffix):
                cumulative[stage] = cumulative.get(stage, 0.0) + cum
    print(f"{args.n} samples, {args.resolution}, window {args.window}, camera {args.camera}, "
          f"{args.threads} Dr.Jit threads: {wall:.1f} s, {args.n / wall:.2f} pairs/s")
    print(f"{'stage':<40}{'s':>8}{'ms a pair':>11}{'share':>8}")
    for stage in STAGES:
        if stage in cumulative:
            seconds = cumulative[stage]
            print(f"{stage:<40}{seconds:>8.2f}{1e3 * seconds / args.n:>11.1f}{seconds / wall:>8.0%}")
    render_seconds = cumulative.get("mi.render (metering and pair)", 0.0)
    split = (("  of it kernels running", kernel_seconds), ("  of it kernel code generation", codegen_seconds),
             ("  of it tracing, compiling (the rest)", render_seconds - kernel_seconds - codegen_seconds))
    for label, seconds in split:
        print(f"{label:<40}{seconds:>8.2f}{1e3 * seconds / args.n:>11.1f}{seconds / wall:>8.0%}")
    print(f"{'  of it the pair (no metering render)':<40}{pair_seconds:>8.2f}{1e3 * pair_seconds / args.n:>11.1f}"
          f"{pair_seconds / wall:>8.0%}")
    print(f"{'shard encode and write':<40}{write_seconds:>8.2f}{1e3 * write_seconds / args.n:>11.1f}"
          f"{write_seconds / wall:>8.0%}")
    if len(by_scenario) > 1:
        print("kernels running, ms a pair by scenario: " + ", ".join(
            f"{scenario} {sum(ms) / len(ms):.0f} ({len(ms)})" for scenario, ms in sorted(by_scenario.items())))
    windows = [s["window"] for s in samples[args.warmup:] if "window" in s]
    if windows:
        pixels = [(int(w[2]) - int(w[0])) * (int(w[3]) - int(w[1])) for w in windows]
        mean, frame = sum(pixels) / len(pixels), config.rig().width * config.rig().height
        print(f"windows: {mean:,.0f} pixels a view on average ({min(pixels):,}-{max(pixels):,}), "
              f"{mean / frame:.0%} of the frame")
    if args.top:
        stats.sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
