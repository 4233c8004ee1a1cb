"""On-policy episodes (the shipped DP executes, the expert labels) with each tick's privileged world state beside
them: where the named object and its place are now, their yaws, and the finger gap. `rover-drake collect
--policy-checkpoint` records only where things started; these say whether the DP has pushed or lifted the object,
which the expert's label depends on. Training-side data for the locator's head only (prototype, not library).

    python collect_priv.py TASK SEED EPISODES OUT     (resumes: an episode's .priv.npz is written before it)

OUT/episode_i/ is the library's episode format (rover_drake/data/README.md); OUT/episode_i.priv.npz holds
object_xyz, object_yaw, place_xyz, place_yaw [T, 3 | T] and gripper_width [T], T the episode's ticks.
"""
import os, sys
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np
from tqdm import tqdm

from rover_drake.data.writer import done_indices, open_dataset, write_episode
from rover_drake.policies.diffusion import DiffusionPolicy
from rover_drake.rollout.collect import episode_meta
from rover_drake.rollout.episode import run_episode
from rover_drake.station import load_scenario
from rover_drake.systems.loop import build_loop
from rover_drake.tasks import get_task
from locator import target_name

DP = "models/checkpoints/dp"


def main(task_name, seed, episodes, out):
    task, scenario = get_task(task_name), load_scenario()
    policy = DiffusionPolicy.from_pretrained(DP)
    cam = scenario.cameras["overhead"]
    root = open_dataset(out, {"task": task_name, "condition": "seen", "seed": seed, "executor": "policy",
                              "image_size": [int(cam.height), int(cam.width)], "privileged_beside": True})
    done = done_indices(root)
    for i in tqdm([i for i in range(episodes) if i not in done], desc=f"collect_priv {task_name}", unit="ep"):
        scene = task.sample_scene(seed + i, "seen")
        loop = build_loop(task, scene, policy=policy, rover=False, scenario=scenario, privileged=True)
        port = loop.diagram.GetOutputPort("observation")
        rows = {k: [] for k in ("object_xyz", "object_yaw", "place_xyz", "place_yaw", "gripper_width")}

        def on_tick(k, loop, context):
            priv = port.Eval(context)["privileged"]
            for role in ("object", "place"):
                st = priv["objects"][target_name(scene, role)]
                rows[f"{role}_xyz"].append(np.asarray(st["position"], np.float32))
                rows[f"{role}_yaw"].append(np.float32(st["rpy"][2]))
            rows["gripper_width"].append(np.float32(priv["gripper_width"]))

        result = run_episode(loop, seed=seed + i, record=True, expert_labels=True, on_tick=on_tick)
        arrays = {k: np.stack(v) for k, v in rows.items()}
        assert len(arrays["gripper_width"]) == result.steps == len(result.record["state"])
        tmp = os.path.join(root, f".episode_{i:06d}.priv.tmp.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, os.path.join(root, f"episode_{i:06d}.priv.npz"))
        write_episode(root, i, episode_meta(result, i, scenario.control_period), result.record)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
