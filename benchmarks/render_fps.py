"""Frames per second of the twin's video at 640x480, against a bare frame in the same run.

    python -m benchmarks.render_fps [--frames 60]

Times `EpisodeVideo.capture` on the hardware twin's room view for a stream of states
of a running SN-CBF episode: (a) the bare scene, (b) with path, goal and text, (c) with
the aggregated barrier's level sets too (the video's full frame). Goal: (c) >= 20 fps.
Writes results/render_fps.json.
"""
from __future__ import annotations

import argparse
import time

import torch

import sncbf_mj  # noqa: F401
from experiments.hardware_twin import Args as TwinArgs, controller_specs, shipped_barrier
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.evaluation.specs import ScenarioSpec
from sncbf_mj.render.level_sets import level_set_overlay
from sncbf_mj.render.video import EpisodeVideo


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(RESULTS_DIR / "render_fps.json"))
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    twin = TwinArgs(floor=False)
    scenario = ScenarioSpec(arena_half_size=twin.room_half_size)
    spec = controller_specs(twin, str(REPO_DIR / "checkpoints" / "dynamics_car.pt"), shipped_barrier(twin))[0]
    env = scenario.make(spec.history_len("car"))
    ctrl = spec.build(env, a.seed)
    obs = env.reset(seed=a.seed)
    states = []
    for _ in range(a.frames):
        states.append((env.get_world_state(), obs))
        obs, info = env.step(ctrl.decide(obs).action)
        if info.collision or info.goal_reached:
            obs = env.reset(seed=a.seed + len(states))
    video = EpisodeVideo(env.model, RESULTS_DIR / "render_fps.mp4", view="room")
    timings = {}
    for mode in ("bare", "path_goal_text", "full"):
        t0 = time.perf_counter()
        for world, o in states:
            env.set_world_state(world)
            if mode == "bare":
                video.capture(env.data, o.ego[:2], o.goal)
            else:
                overlays = (level_set_overlay(ctrl, o),) if mode == "full" else ()
                video.capture(env.data, o.ego[:2], o.goal, overlays, ["t = 1.0 s", "controller: SN-CBF", "aggregated B = 0.50"])
        timings[mode] = len(states) / (time.perf_counter() - t0)
    video.close(write=False)
    for mode, fps in timings.items():
        print(f"{mode:15s} {fps:6.1f} fps  ({fps / timings['bare']:.2f} of bare)")
    result = {"benchmark": "render_fps", "git": git_hash(), "width": 640, "height": 480,
              "fps": timings, "goal": "full frame >= 20 fps"}
    write_json_atomic(a.out, result)
    print(f"wrote {a.out}")
    return result


if __name__ == "__main__":
    main()
